"""Certified zero-set components: constructed curves with known branches, tiny ovals included."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from abff_vtk import ImplicitBSpline, zero_set

DOMAIN = (-1.0, 1.0, -1.0, 1.0)  # a domain of size 2
MAIN = (0.013, -0.021, 0.47)  # the main circle (centre, radius)
OVALS = {
    "big": (-0.55, 0.62, 0.1),
    "small": (-0.55, 0.62, 0.01),
    "tiny-a": (0.63, -0.41, 0.002),  # 0.002: 1/70 of a knot interval of 17 x 17, order 4
    "tiny-b": (-0.55, 0.62, 0.002),
    "small-b": (0.63, -0.41, 0.01),
}
CASES = {
    "no extra oval": (),
    "one big oval": ("big",),
    "one oval of radius 0.01": ("small-b",),
    "one oval of radius 0.002": ("tiny-a",),
    "two ovals, 0.1 and 0.01": ("big", "small-b"),
    "two ovals, 0.01 and 0.002": ("small", "tiny-a"),
    "two ovals of radius 0.002": ("tiny-b", "tiny-a"),
}


def circle(a, b, r):
    return lambda x, y: (x - a) ** 2 + (y - b) ** 2 - r**2


def product(*circles):
    funcs = [circle(*c) for c in circles]
    return lambda x, y: np.prod([f(x, y) for f in funcs], axis=0)


def make(ovals, order=4, size=(17, 17)):
    return ImplicitBSpline.from_function(
        product(MAIN, *[OVALS[o] for o in ovals]), order=order, size=size, domain=DOMAIN
    )


def enclosed_negative_region(curve, a, b, half, count=601):
    """Dense local sampling: does f < 0 form one region inside a box with f > 0 on its rim?"""
    xs = np.linspace(a - half, a + half, count)
    ys = np.linspace(b - half, b + half, count)
    grid = curve.evaluate_grid(xs, ys)
    rim = np.r_[grid[0], grid[-1], grid[:, 0], grid[:, -1]]
    return bool(np.all(rim > 0)) and ndimage.label(grid < 0)[1] == 1


def check_rest_of_domain(curve, boxes, count=1001):
    """Dense global sampling with the oval boxes blanked: one negative disc, one positive rest."""
    xs = np.linspace(*DOMAIN[:2], count)
    ys = np.linspace(*DOMAIN[2:], count)
    grid = curve.evaluate_grid(xs, ys)
    X, Y = np.meshgrid(xs, ys)
    for a, b, half in boxes:
        grid[(np.abs(X - a) <= half) & (np.abs(Y - b) <= half)] = 1.0
    assert ndimage.label(grid < 0)[1] == 1
    assert ndimage.label(grid > 0)[1] == 1


@pytest.mark.parametrize("case", list(CASES))
def test_branch_count_of_constructed_curves(case):
    ovals = CASES[case]
    curve = make(ovals)
    # independent evidence of what the spline holds (it only approximates the product)
    boxes = []
    for name in ovals:
        a, b, r = OVALS[name]
        half = min(5 * r, 2 * r + 0.01)
        assert enclosed_negative_region(curve, a, b, half), name
        boxes.append((a, b, half))
    check_rest_of_domain(curve, boxes)
    zs = zero_set(curve)
    assert zs.certified and zs.unresolved == 0
    assert zs.count == 1 + len(ovals)
    assert all(zs.closed)
    # each oval is one of the components, the main circle another
    centres = [np.mean(c, axis=0) for c in zs.components]
    for name in ovals:
        a, b, r = OVALS[name]
        near = [i for i, c in enumerate(centres) if np.hypot(c[0] - a, c[1] - b) < 2 * r + 1e-3]
        assert len(near) == 1, name
        comp = zs.components[near[0]]
        assert np.max(np.hypot(comp[:, 0] - a, comp[:, 1] - b)) < 3 * r
    main = [c for c in zs.components if len(c) > 20 and np.ptp(c[:, 0]) > 0.8]
    assert len(main) == 1
    r = np.hypot(main[0][:, 0] - MAIN[0], main[0][:, 1] - MAIN[1])
    np.testing.assert_allclose(r, MAIN[2], atol=5e-3)


@pytest.mark.parametrize("case", ["one oval of radius 0.002", "two ovals, 0.01 and 0.002"])
def test_tiny_ovals_are_invisible_to_a_knot_sampling(case):
    # why certification matters: 8 samples per knot interval miss the tiny oval
    curve = make(CASES[case])
    nodes = np.linspace(-1.0, 1.0, 8 * 14 + 1)
    grid = curve.evaluate_grid(nodes, nodes)
    sampled = ndimage.label(grid < 0)[1] + ndimage.label(grid > 0)[1] - 1
    assert sampled < zero_set(curve).count


@pytest.mark.parametrize("case", list(CASES))
def test_zero_set_vertices_are_zeros(case):
    curve = make(CASES[case])
    zs = zero_set(curve)
    pts = np.concatenate(zs.components)
    f = curve(pts)
    g = np.hypot(*curve.gradient(pts).T)
    assert np.max(np.abs(f) / g) < 1e-10  # first-order distance to the curve
    x0, x1, y0, y1 = curve.domain
    assert np.all((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))


def test_no_zero_set():
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 + 0.1, order=4, size=(9, 9),
                                          domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 0 and zs.certified
    assert zs.segments()[0].shape == (0, 2)


@pytest.mark.parametrize("order", [3, 4])
@pytest.mark.parametrize(
    "func,count",
    [
        (lambda x, y: x - 0.3, 1),  # a straight line across the domain
        (lambda x, y: (x - 1.0) ** 2 + y**2 - 0.25, 1),  # a half circle on the right edge
        (lambda x, y: (x + 1.0) ** 2 + (y + 1.0) ** 2 - 0.63**2, 1),  # a quarter circle at a corner
        (lambda x, y: (x - 0.3) * (x + 0.45), 2),  # two lines
    ],
    ids=["line", "half circle", "quarter circle", "two lines"],
)
def test_open_arcs_through_the_boundary(order, func, count):
    curve = ImplicitBSpline.from_function(func, order=order, size=(13, 11), domain=DOMAIN)
    zs = zero_set(curve)
    assert zs.count == count and zs.certified
    assert zs.closed == (False,) * count
    for comp in zs.components:
        # an open arc runs from the domain's edge to the domain's edge
        for end in (comp[0], comp[-1]):
            assert min(abs(end[0] - 1), abs(end[0] + 1), abs(end[1] - 1), abs(end[1] + 1)) < 1e-9
        np.testing.assert_allclose(func(comp[:, 0], comp[:, 1]), 0.0, atol=1e-9)


@pytest.mark.parametrize("radius", [0.8, 0.6])
def test_arc_through_a_knot_vertex_on_the_edge(radius):
    # the quarter circle meets the domain's edge x = -1 exactly at the knot y = -1 + radius
    # (knots every 0.2): still one open arc, with no lone extra vertex
    curve = ImplicitBSpline.from_function(lambda x, y: (x + 1.0) ** 2 + (y + 1.0) ** 2 - radius**2,
                                          order=4, size=(13, 11), domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 1, [c.tolist() for c in zs.components if len(c) < 3]
    assert zs.closed == (False,)


def test_arc_and_closed_oval_together():
    curve = ImplicitBSpline.from_function(
        product((1.0, 0.0, 0.5), (-0.4, 0.1, 0.2)), order=4, size=(17, 17), domain=DOMAIN
    )
    zs = zero_set(curve)
    assert zs.count == 2 and zs.certified
    assert sorted(zs.closed) == [False, True]


@pytest.mark.parametrize(
    "order,size,radius",
    [(3, (12, 12), 0.5), (4, (17, 17), 0.5), (3, (17, 17), 0.5), (4, (16, 16), 0.5)],
)
def test_exact_circle_is_one_closed_component(order, size, radius):
    # x^2 + y^2 - r^2 is held exactly; for some grids the circle touches sub-cell
    # edges tangentially (x = +-r, y = +-r lie on sub-cell lines), which must not
    # split it or add components
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - radius**2, order=order,
                                          size=size, domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 1, [len(c) for c in zs.components]
    assert zs.closed == (True,)
    np.testing.assert_allclose(np.hypot(*zs.components[0].T), radius, atol=1e-12)


def test_segments_are_chords_of_the_components():
    curve = make(("big",))
    zs = zero_set(curve)
    starts, ends = zs.segments()
    assert len(starts) == sum(len(c) for c in zs.components)  # closed: one chord per vertex
    chord = np.hypot(*(ends - starts).T)
    assert np.max(chord) < max(curve.spacing)  # vertices lie on sub-cell edges
