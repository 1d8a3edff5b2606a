"""Jüttler's algebraic fit (AF, eq. (5)) against dense normal equations built independently."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import AFOptions, fit
from abff_vtk.fitting.af import fit_algebraic
from abff_vtk.fitting.layout import GridLayout


def reference_normals(contour, hole=False):
    """Unit normals from the two neighbours, turned out of the region (shoelace orientation)."""
    tangent = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
    x, y = contour.T
    ccw = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    normal = np.c_[tangent[:, 1], -tangent[:, 0]] * (1 if ccw else -1) * (-1 if hole else 1)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def reference_af(contours, holes, layout, basis, *, omega1, omega2, normalize):
    """Dense normal equations of eq. (5): SciPy basis, thin-plate energy by 2-D quadrature."""
    m, n = layout.size
    k = layout.order
    kx, ky = layout.knots_x, layout.knots_y
    pts = np.concatenate(contours)
    pairs = zip(contours, holes, strict=True)
    normals = np.concatenate([reference_normals(c, h) for c, h in pairs])

    def tensor(vy, vx):
        return np.einsum("ps,pt->pst", vy, vx).reshape(len(vy), m * n)

    bx = [basis(pts[:, 0], kx, k, d) for d in (0, 1)]
    by = [basis(pts[:, 1], ky, k, d) for d in (0, 1)]
    a, dx, dy = tensor(by[0], bx[0]), tensor(by[0], bx[1]), tensor(by[1], bx[0])
    scale = 1.0 / len(pts) if normalize else 1.0
    h = scale * (a.T @ a + omega1 * (dx.T @ dx + dy.T @ dy))
    rhs = scale * omega1 * (dx.T @ normals[:, 0] + dy.T @ normals[:, 1])
    # integral over the domain of fxx^2 + 2 fxy^2 + fyy^2, 8 Gauss nodes per interval and axis
    g, w = np.polynomial.legendre.leggauss(8)

    def nodes(knots, count):
        edges = knots[k - 1 : count + 1]
        lo, hi = edges[:-1], edges[1:]
        q = np.concatenate([0.5 * (a + b) + 0.5 * (b - a) * g for a, b in zip(lo, hi, strict=True)])
        qw = np.concatenate([0.5 * (b - a) * w for a, b in zip(lo, hi, strict=True)])
        return q, qw

    qx, wx = nodes(kx, n)
    qy, wy = nodes(ky, m)
    X, Y = np.meshgrid(qx, qy)
    W = np.outer(wy, wx).ravel()
    px, py = X.ravel(), Y.ravel()
    bxq = [basis(px, kx, k, d) for d in range(3)]
    byq = [basis(py, ky, k, d) for d in range(3)]
    energy = np.zeros((m * n, m * n))
    for weight, dyo, dxo in ((1.0, 0, 2), (2.0, 1, 1), (1.0, 2, 0)):
        phi = tensor(byq[dyo], bxq[dxo])
        energy += weight * (phi * W[:, None]).T @ phi
    h = h + omega2 * energy
    return np.linalg.solve(h, rhs).reshape(m, n)


def blob(count, centre=(0.0, 0.0), scale=1.0, clockwise=False):
    t = 2 * np.pi * np.arange(count) / count
    if clockwise:
        t = -t
    r = 0.4 * (1 + 0.2 * np.cos(3 * t))
    return np.c_[centre[0] + scale * r * np.cos(t), centre[1] + scale * 0.8 * r * np.sin(t)]


@pytest.mark.parametrize("order,size", [(3, (6, 7)), (4, (7, 8)), (4, (10, 13))])
@pytest.mark.parametrize("normalize", [False, True])
@pytest.mark.parametrize("omega2", [1e-7, 1e-3])
def test_af_equals_dense_normal_equations(order, size, normalize, omega2, scipy_basis):
    contours = [blob(60)]
    layout = GridLayout.around(contours, order=order, size=size, margin=0.1)
    coef = fit_algebraic(contours, layout, omega1=1e-2, omega2=omega2, normalize_sums=normalize)
    ref = reference_af(contours, [False], layout, scipy_basis, omega1=1e-2, omega2=omega2,
                       normalize=normalize)  # fmt: skip
    assert coef.shape == size
    np.testing.assert_allclose(coef, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))


def test_af_with_a_hole_orients_the_inner_normals_into_the_hole(scipy_basis):
    outer = blob(70)
    inner = blob(40, scale=0.4, clockwise=True)
    contours = [outer, inner]
    layout = GridLayout.around(contours, order=3, size=(8, 8), margin=0.1)
    coef = fit_algebraic(contours, layout, omega1=1e-2, omega2=1e-4)
    ref = reference_af(contours, [False, True], layout, scipy_basis, omega1=1e-2, omega2=1e-4,
                       normalize=False)  # fmt: skip
    np.testing.assert_allclose(coef, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    explicit = fit_algebraic(contours, layout, omega1=1e-2, omega2=1e-4, holes=[False, True])
    np.testing.assert_allclose(explicit, coef, rtol=0, atol=1e-12 * np.max(np.abs(coef)))
    wrong = fit_algebraic(contours, layout, omega1=1e-2, omega2=1e-4, holes=[False, False])
    assert np.max(np.abs(wrong - coef)) > 1e-3 * np.max(np.abs(coef))


def test_normalize_sums_changes_the_result_as_documented():
    contours = [blob(120)]
    layout = GridLayout.around(contours, order=3, size=(9, 9), margin=0.1)
    plain = fit_algebraic(contours, layout, omega1=1e-4, omega2=1e-6)
    divided = fit_algebraic(contours, layout, omega1=1e-4, omega2=1e-6, normalize_sums=True)
    # dividing both point sums by N is the same as multiplying the smoothing weight by N
    same = fit_algebraic(contours, layout, omega1=1e-4, omega2=1e-6 * 120)
    np.testing.assert_allclose(divided, same, rtol=0, atol=1e-9 * np.max(np.abs(same)))
    assert np.max(np.abs(divided - plain)) > 1e-2 * np.max(np.abs(plain))
    # more smoothing: a worse fit of the points (sum of squared algebraic distances)
    from abff_vtk.fitting.af import point_design

    a, _, _ = point_design(contours[0], layout)
    assert np.sum((a @ divided.ravel()) ** 2) > np.sum((a @ plain.ravel()) ** 2)


@pytest.mark.filterwarnings("error::scipy.sparse.linalg.MatrixRankWarning")
def test_af_without_smoothing_is_refused_clearly(make_circle):
    # omega2 = 0 leaves the coefficients no point touches undetermined: a clear
    # error, not a curve of NaNs, nor SciPy's warning
    from abff_vtk import FitError

    with pytest.raises(FitError, match="af") as refused:
        fit(make_circle(100), method="af", options=AFOptions(omega2=0.0))
    assert "singular" in str(refused.value) and "omega2" in str(refused.value)


def test_af_sign_convention_and_circle_fit(make_circle):
    pts = make_circle(200, radius=0.3)
    result = fit(pts, method="af", order=3, size=17, options=AFOptions(omega2=1e-6))
    # outward normals: f < 0 inside, grad f points out
    assert result.curve([[0.5, 0.5]])[0] < 0
    assert result.curve([[0.15, 0.5]])[0] > 0
    g = result.curve.gradient(pts)
    assert np.all(np.einsum("ij,ij->i", g, pts - 0.5) > 0)
    assert result.report.branches.count == 1 and result.report.branches.certified
    # the polygon of 200 points lies within 3.7e-5 of the circle; AF gets close to that
    assert result.report.error.rms < 2e-5
    r = np.hypot(*(result.report.error.footpoints - 0.5).T)
    np.testing.assert_allclose(r, 0.3, atol=1e-4)


def test_af_weights_refer_to_the_normalised_frame(make_circle):
    pts = make_circle(150, radius=0.3)
    base = fit(pts, method="af", options=AFOptions(omega2=1e-5), measure=True)
    moved = fit(
        pts * 250.0 + [40.0, -7.0], method="af", options=AFOptions(omega2=1e-5), measure=True
    )
    assert moved.report.error.G == pytest.approx(base.report.error.G * 250.0**2, rel=1e-6)
    coef = moved.curve.coefficients
    np.testing.assert_allclose(coef, base.curve.coefficients * 250.0,
                               rtol=1e-8, atol=1e-10 * np.max(np.abs(coef)))  # fmt: skip


def test_smaller_smoothing_fits_closer(make_circle):
    from abff_vtk.shapes import load_shape

    pts = load_shape("cncv1").points
    errors = [
        fit(pts, method="af", options=AFOptions(omega2=w)).report.error.G
        for w in (1e-2, 1e-4, 1e-6)
    ]
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("order", [3, 4])
def test_banded_and_sparse_solves_agree(order, monkeypatch):
    # the banded tensor form (narrow grids) and SciPy's sparse LU (wide ones) solve
    # the same normal equations
    from abff_vtk.fitting import af

    contours = [blob(150), blob(60, scale=0.4, clockwise=True)]
    layout = GridLayout.around(contours, order=order, size=(11, 19), margin=0.1)
    tensions = (1e-6, 1e-3)
    banded = [c for _, c in af.algebraic_fits(contours, layout, tensions, omega1=1e-3)]
    monkeypatch.setattr(af, "BANDED_MAX_WIDTH", 0)
    sparse = [c for _, c in af.algebraic_fits(contours, layout, tensions, omega1=1e-3)]
    for b, s in zip(banded, sparse, strict=True):
        np.testing.assert_allclose(b, s, rtol=0, atol=1e-9 * np.max(np.abs(s)))
    assert np.max(np.abs(banded[0] - banded[1])) > 1e-3 * np.max(np.abs(banded[0]))
