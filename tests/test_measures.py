"""Geometric error with true footpoints, and branch reports, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from abff_vtk import ImplicitBSpline, InputError, branch_report, geometric_error, zero_set
from abff_vtk.measures import footpoints


def dense_polyline_distance(points, curve_pts, closed=True):
    """Distance to a very dense polyline: nearest vertex by k-d tree, then its two chords."""
    tree = cKDTree(curve_pts)
    _, j = tree.query(points)
    n = len(curve_pts)
    best = np.full(len(points), np.inf)
    for step in (-1, 1):
        k = (j + step) % n if closed else np.clip(j + step, 0, n - 1)
        a, b = curve_pts[j], curve_pts[k]
        d = b - a
        dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
        t = np.clip(np.sum((points - a) * d, axis=1) / dd, 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(points - a - t[:, None] * d).T))
    return best


def test_g_of_the_unit_circle_is_analytic(unit_circle_curve, rng):
    # x^2 + y^2 - 1 is held exactly: the distance of P is | |P| - 1 |
    t = rng.uniform(0, 2 * np.pi, 500)
    r = rng.uniform(0.3, 1.7, 500)
    pts = np.c_[r * np.cos(t), r * np.sin(t)]
    err = geometric_error(unit_circle_curve, pts)
    np.testing.assert_allclose(err.distances, np.abs(r - 1.0), rtol=0, atol=1e-12)
    assert err.G == pytest.approx(np.mean((r - 1.0) ** 2), rel=1e-12)
    assert err.rms == pytest.approx(np.sqrt(np.mean((r - 1.0) ** 2)), rel=1e-12)
    assert err.max == pytest.approx(np.max(np.abs(r - 1.0)), rel=1e-12)
    np.testing.assert_allclose(err.footpoints, pts / r[:, None], atol=1e-12)
    assert err.unconverged == 0


def test_g_of_points_on_the_curve_is_tiny(unit_circle_curve, rng):
    t = rng.uniform(0, 2 * np.pi, 300)
    err = geometric_error(unit_circle_curve, np.c_[np.cos(t), np.sin(t)])
    assert err.G < 1e-28 and err.max < 1e-14


def test_g_of_an_ellipse_against_dense_sampling(rng):
    a, b = 0.7, 0.35
    curve = ImplicitBSpline.from_function(lambda x, y: (x / a) ** 2 + (y / b) ** 2 - 1.0, order=3,
                                          size=(10, 13), domain=(-1.0, 1.0, -0.6, 0.6))  # fmt: skip
    s = np.linspace(0, 2 * np.pi, 400_000, endpoint=False)
    dense = np.c_[a * np.cos(s), b * np.sin(s)]
    # points all over the domain, including near the centre where footpoints jump
    pts = np.c_[rng.uniform(-0.95, 0.95, 400), rng.uniform(-0.55, 0.55, 400)]
    err = geometric_error(curve, pts)
    ref = dense_polyline_distance(pts, dense)
    np.testing.assert_allclose(err.distances, ref, rtol=0, atol=1e-9)
    assert err.G == pytest.approx(np.mean(ref**2), rel=1e-7)
    np.testing.assert_allclose(curve(err.footpoints), 0.0, atol=1e-13)


def test_g_of_a_general_spline_against_a_dense_zero_set(rng):
    # a star-shaped curve the spline only approximates: sample its own zero set densely
    # along rays from the centre (bisection on the spline itself), brute-force the rest
    def func(x, y):
        a = np.arctan2(y, x)
        return np.hypot(x, y) - 0.5 - 0.12 * np.cos(3 * a) - 0.03 * np.sin(5 * a)

    curve = ImplicitBSpline.from_function(func, order=4, size=(15, 15),
                                          domain=(-1.0, 1.0, -1.0, 1.0))  # fmt: skip
    assert zero_set(curve).count == 1
    theta = np.linspace(0, 2 * np.pi, 80_000, endpoint=False)
    direction = np.c_[np.cos(theta), np.sin(theta)]
    lo, hi = np.full(theta.size, 0.2), np.full(theta.size, 0.9)
    assert np.all(curve(0.2 * direction) < 0) and np.all(curve(0.9 * direction) > 0)
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        neg = curve(mid[:, None] * direction) < 0
        lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
    dense = 0.5 * (lo + hi)[:, None] * direction
    t = rng.uniform(0, 2 * np.pi, 300)
    r = rng.uniform(0.25, 0.95, 300)
    pts = np.c_[r * np.cos(t), r * np.sin(t)]
    err = geometric_error(curve, pts)
    ref = dense_polyline_distance(pts, dense)
    # the dense polyline lies within (spacing^2 / 8) * curvature of the curve
    np.testing.assert_allclose(err.distances, ref, rtol=0, atol=1e-8)
    assert err.G == pytest.approx(np.mean(ref**2), rel=1e-6)
    assert err.unconverged == 0


def test_footpoints_are_stationary(unit_circle_curve, rng):
    # P - q is parallel to grad f(q) at a true footpoint
    curve = ImplicitBSpline.from_function(
        lambda x, y: x**2 / 0.5 + y**2 + 0.3 * x * y - 0.4,
        order=3, size=(12, 12), domain=(-1.5, 1.5, -1.5, 1.5),
    )  # fmt: skip
    pts = rng.uniform(-1.2, 1.2, (300, 2))
    foot, dist, converged = footpoints(curve, pts)
    assert converged.all()
    g = curve.gradient(foot)
    v = pts - foot
    cross = v[:, 0] * g[:, 1] - v[:, 1] * g[:, 0]
    assert np.max(np.abs(cross) / np.hypot(*g.T)) < 1e-12
    np.testing.assert_allclose(dist, np.hypot(*v.T), atol=0)


def test_no_zero_set_raises_input_error():
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 + 1.0, order=3, size=(6, 6),
                                          domain=(-1.0, 1.0, -1.0, 1.0))  # fmt: skip
    with pytest.raises(InputError, match="no zero set"):
        geometric_error(curve, [[0.0, 0.0]])


def circles_curve(main, extra):
    def f(x, y):
        return ((x - main[0]) ** 2 + (y - main[1]) ** 2 - main[2] ** 2) * (
            (x - extra[0]) ** 2 + (y - extra[1]) ** 2 - extra[2] ** 2
        )

    return ImplicitBSpline.from_function(f, order=4, size=(17, 17), domain=(-1.0, 1.0, -1.0, 1.0))


def test_branch_report_marks_the_extra_oval_using_data(make_circle):
    main, extra = (0.013, -0.021, 0.47), (0.7, 0.7, 0.12)
    curve = circles_curve(main, extra)
    on_main = make_circle(200, radius=main[2], centre=main[:2])
    report = branch_report(curve, expected=1, points=on_main)
    assert (report.count, report.expected, report.additional) == (2, 1, 1)
    assert report.certified and not report.ok
    extra_index = [i for i, c in enumerate(report.components)
                   if np.hypot(*(np.mean(c, axis=0) - extra[:2])) < extra[2]]  # fmt: skip
    assert len(extra_index) == 1
    assert report.is_additional[extra_index[0]]
    assert sum(report.is_additional) == 1
    assert report.footpoint_counts[extra_index[0]] == 0
    assert sum(report.footpoint_counts) == 200
    # the data decide, not the size: points on the small oval make the big circle additional
    on_extra = make_circle(60, radius=extra[2], centre=extra[:2])
    flipped = branch_report(curve, expected=1, points=on_extra)
    assert not flipped.is_additional[extra_index[0]]
    assert sum(flipped.is_additional) == 1
    # without data: the shortest branch is the additional one
    assert branch_report(curve, expected=1).is_additional == report.is_additional
    # two contours expected: nothing is additional
    both = branch_report(curve, expected=2, points=np.r_[on_main, on_extra])
    assert both.ok and both.additional == 0 and not any(both.is_additional)


def test_branch_report_of_a_single_curve(make_circle):
    curve = circles_curve((0.013, -0.021, 0.47), (5.0, 5.0, 0.1))  # the second circle is far away
    report = branch_report(curve, points=make_circle(50, radius=0.47, centre=(0.013, -0.021)))
    assert report.ok and report.count == 1 and report.is_additional == (False,)
    assert report.footpoint_counts == (50,)
