"""The uniform B-spline basis and the curve's evaluation, against scipy.interpolate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from abff_vtk import ImplicitBSpline
from abff_vtk.basis import (
    collocation_array,
    collocation_matrix,
    gram_matrix,
    greville_abscissae,
    knot_spans,
    local_basis,
    uniform_knots,
)

ORDERS = (3, 4)
#: (m, n, domain): square and non-square grids on non-square, off-origin domains
GRIDS = [
    (7, 7, (0.0, 1.0, 0.0, 1.0)),
    (6, 11, (-1.3, 2.1, 0.4, 1.9)),
    (12, 5, (10.0, 10.5, -3.0, 4.0)),
]


def random_curve(rng, order, m, n, domain):
    kx = uniform_knots(domain[0], domain[1], n, order)
    ky = uniform_knots(domain[2], domain[3], m, order)
    return ImplicitBSpline(order, kx, ky, rng.normal(size=(m, n)))


def interior_points(rng, curve, count, margin=0.0):
    """Random points of the domain, at least ``margin`` knot intervals from any knot line."""
    x0, x1, y0, y1 = curve.domain
    hx, hy = curve.spacing
    nx, ny = round((x1 - x0) / hx), round((y1 - y0) / hy)
    ix, iy = rng.integers(0, nx, count), rng.integers(0, ny, count)
    tx = rng.uniform(margin, 1 - margin, count)
    ty = rng.uniform(margin, 1 - margin, count)
    return np.c_[x0 + (ix + tx) * hx, y0 + (iy + ty) * hy]


@pytest.mark.parametrize("order", ORDERS)
def test_uniform_knots_domain_and_spacing(order):
    knots = uniform_knots(-0.7, 2.3, 9, order)
    assert knots.size == 9 + order
    assert knots[order - 1] == pytest.approx(-0.7, abs=1e-14)
    assert knots[9] == pytest.approx(2.3, abs=1e-14)
    np.testing.assert_allclose(np.diff(knots), 3.0 / (9 - order + 1), rtol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_local_basis_matches_scipy_basis_element(order, derivative):
    # on knots 0, 1, ..., the non-zero functions on [i, i+1] are N_{i-K+1} .. N_i,
    # each a shifted copy of the cardinal B-spline on K+1 consecutive integer knots
    tau = np.linspace(0.0, 1.0, 41)[1:-1]
    ours = local_basis(tau, order, derivative)
    assert ours.shape == (tau.size, order)
    for j in range(order):
        element = BSpline.basis_element(np.arange(order + 1.0), extrapolate=False)
        if derivative:
            element = element.derivative(derivative)
        # N_{i-K+1+j} has support [i-K+1+j, i+1+j]; tau sits at i + tau
        np.testing.assert_allclose(ours[:, j], element(tau + order - 1 - j), atol=1e-13)


@pytest.mark.parametrize("order", ORDERS)
def test_local_basis_partition_of_unity(order):
    tau = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(local_basis(tau, order).sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(local_basis(tau, order, 1).sum(axis=1), 0.0, atol=1e-13)
    np.testing.assert_allclose(local_basis(tau, order, 2).sum(axis=1), 0.0, atol=1e-12)
    assert np.all(local_basis(tau, order) >= -1e-15)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_collocation_matrix_matches_scipy(order, derivative, rng, scipy_basis):
    knots = uniform_knots(-1.3, 2.1, 9, order)
    lo, hi = knots[order - 1], knots[9]
    h = knots[1] - knots[0]
    # inside the domain (second derivatives of order 3 jump at knots: stay off them),
    # and up to a knot interval outside it (extension of the boundary pieces)
    span = rng.integers(-1, 9 - order + 2, 400)
    x = lo + (span + rng.uniform(0.02, 0.98, span.size)) * h
    ours = collocation_matrix(x, knots, order, derivative)
    assert ours.shape == (x.size, 9)
    assert ours.nnz <= order * x.size
    np.testing.assert_allclose(ours.toarray(), scipy_basis(x, knots, order, derivative),
                               atol=1e-11 / h**derivative)  # fmt: skip
    assert np.any(x < lo) and np.any(x > hi)
    # the dense builder holds the same numbers
    np.testing.assert_array_equal(collocation_array(x, knots, order, derivative), ours.toarray())


@pytest.mark.parametrize("order", ORDERS)
def test_collocation_matrix_design_matrix_and_ends(order):
    knots = uniform_knots(0.0, 1.0, 8, order)
    lo, hi = knots[order - 1], knots[8]
    x = np.r_[lo, np.linspace(lo, hi, 37)[1:-1], hi]
    ours = collocation_matrix(x, knots, order).toarray()
    ref = BSpline.design_matrix(x, knots, order - 1).toarray()
    np.testing.assert_allclose(ours, ref, atol=1e-14)
    np.testing.assert_allclose(ours.sum(axis=1), 1.0, atol=1e-14)


@pytest.mark.parametrize("order", ORDERS)
def test_knot_spans_first_index_and_parameter(order):
    knots = uniform_knots(0.0, 1.0, 6, order)
    h = knots[1] - knots[0]
    x = np.array([0.0, 0.5 * h, h, 1.0 - 1e-12, 1.0])
    first, tau = knot_spans(x, knots[0], h, 6, order)
    # the last point of the domain belongs to the last interval, with tau = 1
    np.testing.assert_array_equal(first, [0, 0, 1, 6 - order, 6 - order])
    np.testing.assert_allclose(tau, [0.0, 0.5, 0.0, 1.0, 1.0], atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_greville_abscissae_are_knot_averages(order):
    knots = uniform_knots(-2.0, 3.0, 10, order)
    expected = [np.mean(knots[j + 1 : j + order]) for j in range(10)]
    np.testing.assert_allclose(greville_abscissae(knots, order), expected, atol=1e-13)
    # linear precision: sum_j g_j N_j(x) = x
    x = np.linspace(-2.0, 3.0, 23)
    np.testing.assert_allclose(
        collocation_matrix(x, knots, order) @ greville_abscissae(knots, order), x, atol=1e-12
    )


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_gram_matrix_against_quadrature(order, derivative, scipy_basis):
    knots = uniform_knots(-0.4, 1.7, 8, order)
    lo, hi = knots[order - 1], knots[8]
    # independent quadrature: 12-point Gauss-Legendre on each knot interval, SciPy basis
    nodes, weights = np.polynomial.legendre.leggauss(12)
    edges = knots[order - 1 : 9]
    pieces = list(zip(edges[:-1], edges[1:], strict=True))
    x = np.concatenate([0.5 * (a + b) + 0.5 * (b - a) * nodes for a, b in pieces])
    w = np.concatenate([0.5 * (b - a) * weights for a, b in pieces])
    values = scipy_basis(x, knots, order, derivative)
    expected = (values * w[:, None]).T @ values
    gram = gram_matrix(knots, order, derivative)
    np.testing.assert_allclose(gram, expected, atol=1e-12 * np.max(np.abs(expected)))
    np.testing.assert_allclose(gram, gram.T, rtol=0, atol=1e-14 * np.max(np.abs(gram)))
    if derivative == 0:  # partition of unity: the integral of (sum N)^2 is the length
        assert gram.sum() == pytest.approx(hi - lo, rel=1e-13)
    else:  # derivatives of a constant vanish
        np.testing.assert_allclose(gram @ np.ones(8), 0.0, atol=1e-10 * np.max(np.abs(gram)))


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("m,n,domain", GRIDS)
def test_curve_evaluation_matches_scipy(order, m, n, domain, rng, reference_eval):
    curve = random_curve(rng, order, m, n, domain)
    pts = interior_points(rng, curve, 500, margin=0.01)
    f, g, h = curve.jet(pts)
    np.testing.assert_allclose(curve.evaluate(pts), reference_eval(curve, pts), atol=1e-12)
    np.testing.assert_allclose(curve(pts), reference_eval(curve, pts), atol=1e-12)
    hx, hy = curve.spacing
    gref = np.c_[reference_eval(curve, pts, 1, 0), reference_eval(curve, pts, 0, 1)]
    np.testing.assert_allclose(curve.gradient(pts), gref, atol=1e-11 / min(hx, hy))
    href = np.empty((len(pts), 2, 2))
    href[:, 0, 0] = reference_eval(curve, pts, 2, 0)
    href[:, 0, 1] = href[:, 1, 0] = reference_eval(curve, pts, 1, 1)
    href[:, 1, 1] = reference_eval(curve, pts, 0, 2)
    np.testing.assert_allclose(curve.hessian(pts), href, atol=1e-10 / min(hx, hy) ** 2)
    # the jet is the same three things at once
    np.testing.assert_allclose(f, reference_eval(curve, pts), atol=1e-12)
    np.testing.assert_allclose(g, gref, atol=1e-11 / min(hx, hy))
    np.testing.assert_allclose(h, href, atol=1e-10 / min(hx, hy) ** 2)


@pytest.mark.parametrize("order", ORDERS)
def test_curve_evaluation_outside_domain_is_positive_and_grows(order, rng, reference_eval):
    """Outside the domain: the outside value plus the distance to the domain."""
    curve = random_curve(rng, order, 6, 9, (0.0, 2.0, -1.0, 1.0))
    x0, x1, y0, y1 = curve.domain
    pts = np.c_[rng.uniform(x0 - 0.3, x1 + 0.3, 300), rng.uniform(y0 - 0.3, y1 + 0.3, 300)]
    nearest = np.clip(pts, [x0, y0], [x1, y1])
    gap = np.hypot(*(pts - nearest).T)
    assert np.count_nonzero(gap > 0) > 50
    # the outside value bounds 0 and f on the boundary (checked densely here), not by much
    t = np.linspace(0.0, 1.0, 2001)
    ring = np.concatenate(
        [np.c_[x0 + (x1 - x0) * t, np.full_like(t, y)] for y in (y0, y1)]
        + [np.c_[np.full_like(t, x), y0 + (y1 - y0) * t] for x in (x0, x1)]
    )
    top = max(0.0, float(np.max(reference_eval(curve, ring))))
    assert top - 1e-12 <= curve.outside_value <= top + np.ptp(curve.coefficients)
    assert np.all(curve.outside_value >= reference_eval(curve, nearest[gap > 0]) - 1e-12)
    expected = np.where(gap > 0, curve.outside_value + gap, reference_eval(curve, pts))
    np.testing.assert_allclose(curve.evaluate(pts), expected, atol=1e-11)
    assert np.all(curve.evaluate(pts[gap > 0]) > 0)


@pytest.mark.parametrize("order", ORDERS)
def test_derivatives_against_finite_differences(order, rng):
    curve = random_curve(rng, order, 8, 10, (-1.0, 1.0, 0.0, 1.5))
    hx, hy = curve.spacing
    # keep every stencil inside one polynomial piece
    pts = interior_points(rng, curve, 200, margin=0.1)
    e = 1e-4 * min(hx, hy)
    ex, ey = np.array([e, 0.0]), np.array([0.0, e])
    fd_grad = np.c_[
        (curve.evaluate(pts + ex) - curve.evaluate(pts - ex)) / (2 * e),
        (curve.evaluate(pts + ey) - curve.evaluate(pts - ey)) / (2 * e),
    ]
    scale = np.max(np.abs(curve.coefficients))
    np.testing.assert_allclose(curve.gradient(pts), fd_grad, atol=1e-6 * scale / min(hx, hy))
    fd_hess = np.stack(
        [
            (curve.gradient(pts + ex) - curve.gradient(pts - ex)) / (2 * e),
            (curve.gradient(pts + ey) - curve.gradient(pts - ey)) / (2 * e),
        ],
        axis=1,
    )  # [:, d/dx or d/dy, component]
    np.testing.assert_allclose(curve.hessian(pts), fd_hess, atol=1e-5 * scale / min(hx, hy) ** 2)


@pytest.mark.parametrize("order", ORDERS)
def test_evaluate_grid_is_tensor_evaluation(order, rng, reference_eval):
    curve = random_curve(rng, order, 7, 9, (0.0, 3.0, 0.0, 1.0))
    xs = np.sort(rng.uniform(0.0, 3.0, 13))
    ys = np.sort(rng.uniform(0.0, 1.0, 5))
    X, Y = np.meshgrid(xs, ys)
    grid = curve.evaluate_grid(xs, ys)
    assert grid.shape == (5, 13)  # [len(ys), len(xs)]
    np.testing.assert_allclose(grid.ravel(), reference_eval(curve, np.c_[X.ravel(), Y.ravel()]),
                               atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("order", ORDERS)
def test_coefficient_rows_index_y(order):
    # c[s, t] = Greville abscissa of t (columns: x)  =>  f(x, y) = x, by linear precision
    kx = uniform_knots(0.0, 2.0, 9, order)
    ky = uniform_knots(-1.0, 1.0, 6, order)
    gx, gy = greville_abscissae(kx, order), greville_abscissae(ky, order)
    fx = ImplicitBSpline(order, kx, ky, np.tile(gx, (6, 1)))
    fy = ImplicitBSpline(order, kx, ky, np.tile(gy[:, None], (1, 9)))
    pts = np.array([[0.3, -0.8], [1.7, 0.25], [1.0, 0.9]])
    np.testing.assert_allclose(fx(pts), pts[:, 0], atol=1e-13)
    np.testing.assert_allclose(fy(pts), pts[:, 1], atol=1e-13)
    np.testing.assert_allclose(fx.gradient(pts), [[1.0, 0.0]] * 3, atol=1e-12)
    np.testing.assert_allclose(fy.gradient(pts), [[0.0, 1.0]] * 3, atol=1e-12)


def test_vectorised_evaluation_of_many_points(rng, reference_eval):
    # more points than one internal chunk: the chunks must join seamlessly
    curve = random_curve(rng, 4, 9, 9, (0.0, 1.0, 0.0, 1.0))
    pts = rng.uniform(0.0, 1.0, (70_001, 2))
    values = curve.evaluate(pts)
    assert values.shape == (70_001,)
    idx = rng.integers(0, len(pts), 500)
    np.testing.assert_allclose(values[idx], reference_eval(curve, pts[idx]), atol=1e-12)
    assert curve.evaluate(np.zeros((0, 2))).shape == (0,)


@pytest.mark.parametrize("order", [3, 4])
def test_banded_least_squares_agrees_with_lapack_on_wide_collocation(order):
    from abff_vtk.basis import QR_MAX_COLUMNS, banded_least_squares, tensor_least_squares

    rng = np.random.default_rng(7)
    n = 3 * QR_MAX_COLUMNS  # wide enough for the banded path
    knots = uniform_knots(0.0, 1.0, n, order)
    xs = np.sort(rng.random(4 * n))
    a = collocation_array(xs, knots, order)
    b = rng.normal(size=(len(xs), 5))
    reference = np.linalg.lstsq(a, b, rcond=None)[0]
    got = banded_least_squares(a, b)
    assert np.abs(got - reference).max() <= 1e-9 * np.abs(reference).max()
    # the tensor solve takes the banded path on both axes and still inverts the design
    ys = np.sort(rng.random(3 * n))
    ay = collocation_array(ys, knots, order)
    c = rng.normal(size=(n, n))
    assert np.allclose(tensor_least_squares(ay, a, ay @ c @ a.T), c, atol=1e-8)


@pytest.mark.parametrize("shape", [(), (3,)])
def test_banded_least_squares_takes_rows_in_any_order_and_one_or_many_right_sides(shape):
    # the right-hand side a^T b is summed by runs of equal columns: rows out of order
    # (unsorted points), repeated columns and a 1-D b must give LAPACK's solution
    from abff_vtk.basis import banded_least_squares

    rng = np.random.default_rng(11)
    n, order = 40, 3
    knots = uniform_knots(0.0, 1.0, n, order)
    xs = rng.permutation(np.r_[rng.random(150), np.full(5, 0.5)])
    a = collocation_array(xs, knots, order)
    b = rng.normal(size=(len(xs), *shape))
    reference = np.linalg.lstsq(a, b, rcond=None)[0]
    got = banded_least_squares(a, b)
    assert got.shape == reference.shape
    assert np.abs(got - reference).max() <= 1e-9 * np.abs(reference).max()
