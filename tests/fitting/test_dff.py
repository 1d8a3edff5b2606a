"""Direct distance-field fitting (DFF): sampling rule, exact least-squares solve, a circle."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from abff_vtk import fit, zero_set
from abff_vtk.distance import signed_distance_grid
from abff_vtk.fitting.dff import MAX_NODES_PER_INTERVAL, field_sampling, fit_distance_field
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.shapes import load_shape


def test_layout_domain_and_knots(make_circle):
    pts = make_circle(50, radius=0.5, centre=(0.0, 0.0))
    layout = GridLayout.around([pts], order=4, size=(9, 12), margin=0.1)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.1 * np.max(hi - lo)
    assert layout.domain == pytest.approx((lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad))
    assert layout.knots_x.size == 12 + 4 and layout.knots_y.size == 9 + 4
    assert layout.knots_x[3] == pytest.approx(layout.domain[0])
    assert layout.knots_x[12] == pytest.approx(layout.domain[1])
    assert layout.knots_y[9] == pytest.approx(layout.domain[3])
    hx, hy = layout.spacing
    np.testing.assert_allclose(np.diff(layout.knots_x), hx)
    np.testing.assert_allclose(np.diff(layout.knots_y), hy)


@pytest.mark.parametrize("name", ["circle", "crown1", "cncv1"])
@pytest.mark.parametrize("order", [3, 4])
def test_field_sampling_rule(name, order):
    from abff_vtk.distance import min_curvature_radius

    pts = load_shape(name).points
    layout = GridLayout.around([pts], order=order, size=(17, 17), margin=0.1)
    s = field_sampling([pts], layout)
    hx, hy = layout.spacing
    radius = min_curvature_radius([pts])
    assert s.curvature_radius == pytest.approx(radius)
    for nodes, h, (lo, hi) in ((s.xs, hx, layout.domain[:2]), (s.ys, hy, layout.domain[2:])):
        step = np.diff(nodes)
        np.testing.assert_allclose(step, step[0], rtol=1e-9)  # regular
        assert lo < nodes[0] and nodes[-1] < hi  # inside the domain, covering it
        assert nodes[0] - lo == pytest.approx(0.5 * step[0])
        assert hi - nodes[-1] == pytest.approx(0.5 * step[0])
        assert step[0] <= 0.5 * h * (1 + 1e-9)  # at least two nodes per knot interval
        # at most half the curvature radius, unless floored at 1/MAX_NODES of an interval
        assert step[0] <= max(0.5 * radius, h / MAX_NODES_PER_INTERVAL) * (1 + 1e-9)
        assert step[0] >= h / MAX_NODES_PER_INTERVAL * (1 - 1e-9)


@pytest.mark.parametrize("order,size", [(3, (6, 7)), (4, (8, 6))])
def test_dff_is_the_exact_least_squares_solution(order, size, make_circle):
    # the one place where a dense (mn x mn) system is fine: as the reference
    outer = make_circle(80, radius=0.5, centre=(0.0, 0.0))
    blob = outer * [1.0, 0.6] + 0.1 * np.c_[np.sin(3 * np.arctan2(*outer.T[::-1])), np.zeros(80)]
    contours = [blob]
    layout = GridLayout.around(contours, order=order, size=size, margin=0.15)
    sampling = field_sampling(contours, layout)
    coef = fit_distance_field(contours, layout, sampling)
    assert coef.shape == size
    field = signed_distance_grid(contours, sampling.xs, sampling.ys)
    ax = BSpline.design_matrix(sampling.xs, layout.knots_x, order - 1).toarray()
    ay = BSpline.design_matrix(sampling.ys, layout.knots_y, order - 1).toarray()
    design = np.kron(ay, ax)  # row = (iy, ix), column = (s, t)
    ref = np.linalg.lstsq(design, field.ravel(), rcond=None)[0].reshape(size)
    np.testing.assert_allclose(coef, ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))
    # and it is a least-squares stationary point: the normal equations hold
    residual = design @ coef.ravel() - field.ravel()
    grad = design.T @ residual
    assert np.max(np.abs(grad)) <= 1e-10 * np.max(np.abs(design.T @ field.ravel()))


@pytest.mark.parametrize("order", [3, 4])
def test_dff_of_a_circle_recovers_it(order, make_circle):
    # Tolerance: the fitted f approximates the signed distance d = r - R.  In the
    # normalised frame (bounding box 1, so R = 1/2) the knot spacing is
    # h = 1.2 / (17 - K + 1).  Even the crude second-order bound for a spline
    # approximation, |e| <= h^2 max|d''| / 8 with max|d''| = 1/R near the circle,
    # and |grad f| ~ 1, bound the radial error of the zero set by h^2 / (8 R);
    # the polygon of the points is inside the circle by at most its sagitta.
    count, radius = 200, 0.3
    pts = make_circle(count, radius=radius)
    result = fit(pts, method="dff", order=order, size=17)
    scale = 2 * radius  # input units per normalised unit
    h = 1.2 / (17 - order + 1)
    tol = (h**2 / (8 * 0.5)) * scale + radius * (1 - np.cos(np.pi / count))
    zs = zero_set(result.curve)
    assert zs.count == 1 and zs.certified and zs.closed == (True,)
    r = np.hypot(*(zs.components[0] - 0.5).T)
    assert np.max(np.abs(r - radius)) <= tol
    # zero-set vertices go all the way round
    angles = np.sort(np.arctan2(*(zs.components[0] - 0.5).T[::-1]))
    assert np.max(np.diff(np.r_[angles, angles[0] + 2 * np.pi])) < 0.2
    assert result.report.error.rms <= tol
    assert result.report.branches.additional == 0
    # f approximates the signed distance: negative inside, |grad f| ~ 1 on the curve
    assert result.curve([[0.5, 0.5]])[0] < 0
    assert result.curve([[0.16, 0.16]])[0] > 0  # the domain is [0.14, 0.86]^2
    grad = result.curve.gradient(zs.components[0])
    np.testing.assert_allclose(np.hypot(*grad.T), 1.0, atol=0.05)


def test_dff_of_a_circle_is_much_better_than_the_tolerance(make_circle):
    # the observed accuracy on 200 points of a circle of radius 0.3, order 3
    result = fit(make_circle(200, radius=0.3), method="dff", order=3, size=17)
    assert result.report.error.G < 1e-8
    assert result.report.rounds == ()  # no calibration in DFF
