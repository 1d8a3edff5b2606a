"""Exact polyline distances and the signed distance field, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from abff_vtk.distance import (
    closed_segments,
    inside_grid,
    min_curvature_radius,
    nearest_on_segments,
    signed_distance_grid,
)


def point_in_polygons(points, contours):
    """Even-odd rule by casting a ray to +x (plain numpy, every edge of every contour)."""
    inside = np.zeros(len(points), dtype=bool)
    x, y = points[:, 0:1], points[:, 1:2]
    for c in contours:
        a, b = c, np.roll(c, -1, axis=0)
        ay, by = a[:, 1][None, :], b[:, 1][None, :]
        spans = (ay > y) != (by > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a[:, 0][None, :] + (y - ay) * (b[:, 0] - a[:, 0])[None, :] / (by - ay)
        inside ^= (np.sum(spans & (xc > x), axis=1) % 2).astype(bool)
    return inside


def check_nearest(queries, starts, ends, brute_segments):
    dist, foot, seg = nearest_on_segments(queries, starts, ends)
    ref, _ = brute_segments(queries, starts, ends)
    np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-12)
    # the foot is a point of the reported segment, at the reported distance
    np.testing.assert_allclose(np.hypot(*(queries - foot).T), dist, atol=1e-12)
    a, b = starts[seg], ends[seg]
    ab = b - a
    cross = ab[:, 0] * (foot - a)[:, 1] - ab[:, 1] * (foot - a)[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    t = np.einsum("ij,ij->i", foot - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    assert np.all((t >= -1e-12) & (t <= 1 + 1e-12))


@pytest.mark.parametrize("count", [1, 7, 50, 900])
def test_nearest_on_random_segments_equals_brute_force(count, rng, brute_segments):
    starts = rng.uniform(-1, 1, (count, 2))
    ends = starts + rng.normal(0, 0.3, (count, 2))
    queries = rng.uniform(-2, 2, (1500, 2))
    check_nearest(queries, starts, ends, brute_segments)


def test_nearest_on_grid_queries_and_closed_polyline(make_circle, rng, brute_segments):
    # grid order is the use case of the first-guess heuristic; shuffled order must agree
    pts = make_circle(333, radius=0.4) + rng.normal(0, 0.01, (333, 2))
    starts, ends = closed_segments([pts])
    xs = np.linspace(-0.1, 1.1, 61)
    X, Y = np.meshgrid(xs, xs)
    queries = np.c_[X.ravel(), Y.ravel()]
    check_nearest(queries, starts, ends, brute_segments)
    check_nearest(queries[rng.permutation(len(queries))], starts, ends, brute_segments)


def test_query_at_the_centre_of_a_dense_circle(make_circle, brute_segments):
    # every segment is (almost) equally far: the bound pruning must not lose the minimum
    pts = make_circle(4000, radius=0.3)
    starts, ends = closed_segments([pts])
    queries = np.array([[0.5, 0.5], [0.5 + 1e-9, 0.5], [0.5, 0.5 - 1e-7]])
    check_nearest(queries, starts, ends, brute_segments)
    dist, _, _ = nearest_on_segments(queries[:1], starts, ends)
    # distance from the centre to a chord of the inscribed 4000-gon
    assert dist[0] == pytest.approx(0.3 * np.cos(np.pi / 4000), abs=1e-14)


coords = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=60, deadline=None)
@given(
    segments=arrays(np.float64, st.tuples(st.integers(1, 40), st.just(4)), elements=coords),
    queries=arrays(np.float64, st.tuples(st.integers(1, 30), st.just(2)), elements=coords),
)
def test_nearest_on_segments_property(segments, queries, brute_segments):
    # any segment soup, degenerate and repeated segments included
    starts, ends = segments[:, :2], segments[:, 2:]
    ends[::3] = starts[::3]  # every third segment is a single point
    dist, foot, seg = nearest_on_segments(queries, starts, ends)
    ref, _ = brute_segments(queries, starts, ends)
    np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.hypot(*(queries - foot).T), dist, atol=1e-9)
    assert np.all((seg >= 0) & (seg < len(starts)))


def test_queries_on_segments_and_degenerate_segments(rng, brute_segments):
    starts = rng.uniform(0, 1, (20, 2))
    ends = starts.copy()
    ends[10:] += rng.normal(0, 0.2, (10, 2))  # the first ten are single points
    t = rng.uniform(0, 1, 10)[:, None]
    on = starts[10:] + t * (ends[10:] - starts[10:])
    queries = np.r_[on, starts[:10], rng.uniform(-1, 2, (200, 2))]
    dist, _, _ = nearest_on_segments(queries, starts, ends)
    np.testing.assert_allclose(dist[:20], 0.0, atol=1e-15)
    check_nearest(queries, starts, ends, brute_segments)


@pytest.mark.parametrize("count", [12, 200])
def test_signed_distance_of_a_circle(make_circle, count, brute_segments):
    r0, centre = 0.3, np.array([0.5, 0.5])
    pts = make_circle(count, radius=r0)
    xs = np.linspace(0.0, 1.0, 53) + 0.0031  # off the symmetry axes
    ys = np.linspace(0.0, 1.0, 47) - 0.0017
    field = signed_distance_grid([pts], xs, ys)
    assert field.shape == (47, 53)
    X, Y = np.meshgrid(xs, ys)
    q = np.c_[X.ravel(), Y.ravel()]
    # exactly: brute-force distance to the polygon, negative inside (convex polygon test)
    dist, _ = brute_segments(q, *closed_segments([pts]))
    inside = point_in_polygons(q, [pts])
    np.testing.assert_allclose(field.ravel(), np.where(inside, -dist, dist), atol=1e-12)
    # approximately |r| - R: the inscribed polygon is within its sagitta of the circle
    r = np.hypot(*(q - centre).T)
    sagitta = r0 * (1 - np.cos(np.pi / count))
    assert np.max(np.abs(field.ravel() - (r - r0))) <= sagitta + 1e-12
    assert np.all(field.ravel()[r < r0 - sagitta] < 0)
    assert np.all(field.ravel()[r > r0] > 0)


def test_signed_distance_of_a_square():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    field = signed_distance_grid([square], np.array([0.5, 0.9, 2.0, -1.0]), np.array([0.5, 3.0]))
    corner = np.hypot(1.0, 2.0)
    np.testing.assert_allclose(field, [[-0.5, -0.1, 1.0, 1.0], [2.0, 2.0, corner, corner]])


def concave_polygon():
    # a "C" shape with a deep notch (concave), counter-clockwise
    return np.array([
        [0.1, 0.1], [0.9, 0.1], [0.9, 0.35], [0.4, 0.35], [0.4, 0.65],
        [0.9, 0.65], [0.9, 0.9], [0.1, 0.9],
    ])  # fmt: skip


@pytest.mark.parametrize("reverse", [False, True])
def test_inside_grid_of_a_concave_polygon(reverse, rng):
    poly = concave_polygon()
    if reverse:
        poly = poly[::-1]
    xs = np.sort(rng.uniform(0, 1, 71))
    ys = np.sort(rng.uniform(0, 1, 59))
    X, Y = np.meshgrid(xs, ys)
    expected = point_in_polygons(np.c_[X.ravel(), Y.ravel()], [poly]).reshape(X.shape)
    got = inside_grid(xs, ys, [poly])
    np.testing.assert_array_equal(got, expected)
    # the notch is outside, the back of the C inside
    assert not inside_grid(np.array([0.7]), np.array([0.5]), [poly])[0, 0]
    assert inside_grid(np.array([0.2]), np.array([0.5]), [poly])[0, 0]


def test_inside_grid_with_a_hole_is_even_odd(rng):
    outer = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    hole = np.array([[0.3, 0.3], [0.3, 0.7], [0.7, 0.7], [0.7, 0.3]])  # either orientation
    xs = np.sort(rng.uniform(-0.2, 1.2, 67))
    ys = np.sort(rng.uniform(-0.2, 1.2, 61))
    X, Y = np.meshgrid(xs, ys)
    in_outer = (X > 0) & (X < 1) & (Y > 0) & (Y < 1)
    in_hole = (X > 0.3) & (X < 0.7) & (Y > 0.3) & (Y < 0.7)
    np.testing.assert_array_equal(inside_grid(xs, ys, [outer, hole]), in_outer & ~in_hole)
    np.testing.assert_array_equal(inside_grid(xs, ys, [outer, hole[::-1]]), in_outer & ~in_hole)
    # and the signed field: positive in the hole, distances to the nearer contour
    field = signed_distance_grid([outer, hole], xs, ys)
    assert np.all(field[in_hole] > 0)
    assert np.all(field[in_outer & ~in_hole] < 0)
    assert np.all(field[~in_outer] > 0)


def test_inside_grid_at_vertex_rows(rng):
    # grid rows through polygon vertices: each vertex must be counted once
    diamond = np.array([[0.5, 0.0], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5]])
    xs = np.linspace(-0.05, 1.05, 45) + 1e-3
    ys = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    got = inside_grid(xs, ys, [diamond])
    X, Y = np.meshgrid(xs, ys)
    expected = np.abs(X - 0.5) + np.abs(Y - 0.5) < 0.5
    np.testing.assert_array_equal(got[1:4], expected[1:4])  # interior rows, incl. the vertex row
    assert not got[0].any() and not got[4].any()  # rows touching a vertex: outside


def test_min_curvature_radius():
    # the circumradius of three consecutive vertices of a regular polygon is its radius
    t = 2 * np.pi * np.arange(30) / 30
    poly = np.c_[2.5 * np.cos(t), 2.5 * np.sin(t)]
    assert min_curvature_radius([poly]) == pytest.approx(2.5, rel=1e-12)
    # a right-angle corner with neighbours at distance d: circumradius d / sqrt(2)
    square = np.array([[0.0, 0.0], [0.1, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.1]])
    assert min_curvature_radius([square]) == pytest.approx(0.1 / np.sqrt(2), rel=1e-12)
    assert min_curvature_radius([poly, square]) == pytest.approx(0.1 / np.sqrt(2), rel=1e-12)
