"""Jüttler's algebraic fitting (AF), eq. (5) of the paper.

Minimise::

    sum_k f(P_k)^2 + w1 sum_k |grad f(P_k) - n_k|^2
        + w2 * integral over the domain of (f_xx^2 + 2 f_xy^2 + f_yy^2)

a linear least-squares problem in the coefficients.  The normal equations couple
two coefficients only where their supports overlap; they are assembled and
solved in banded tensor form (:mod:`abff_vtk.fitting._kernels.algebraic`): the
point terms point by point (``K^2`` basis functions each), the thin-plate energy
from the Kronecker products of exact 1-D Gram matrices,
``E = G_y^0 (x) G_x^2 + 2 G_y^1 (x) G_x^1 + G_y^2 (x) G_x^0``, and the system by
Cholesky in its envelope.  Wider grids (more than :data:`BANDED_MAX_WIDTH`
coefficients along x) and ``w2 = 0`` (whose matrix may be singular) use the same
terms as SciPy sparse matrices (:func:`point_design`, :func:`thin_plate_energy`)
and SciPy's sparse LU.

The paper does not say whether the point sums are divided by ``N``.  Here
``normalize_sums=False`` (plain sums, as printed in eq. (5)) is the default;
``True`` divides both point sums by ``N``.  The weights refer to the
normalised frame (the points' bounding box has size 1).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator, Sequence
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .._native import kernel
from ..basis import gram_matrix, knot_spans, local_basis, uniform_knots
from ..errors import FitError
from ..points import outward_normals
from .layout import GridLayout

if TYPE_CHECKING:
    import scipy.sparse as sp

# SciPy's sparse package is imported where a wide grid or w2 = 0 needs it, not with the
# module: a fit in banded form (and every ABFF fit) does without it.

__all__ = ["algebraic_fits", "fit_algebraic", "point_design", "thin_plate_energy"]


#: Largest grid (``m * n``) for AF, whose sparse direct solve fills in: measured
#: on this project's machine, 257 x 257 took 1.1 GB and 2 minutes, 363 x 363
#: 2.7 GB and 4 minutes (ABFF and DFF: 1025 x 1025 in 1.1 and 0.5 GB).
MAX_AF_COEFFICIENTS = 1 << 16

#: Widest grid (coefficients along x, the inner index) solved in banded tensor form:
#: its envelope Cholesky costs about ``m n (K n)^2``, SciPy's sparse LU with minimum
#: degree ordering grows more slowly, and ``benchmarks/af_solve.py`` puts the
#: crossover near n = 50 (17 x 17: 0.27 ms against 1.4; 65 x 65: 79 against 40).
BANDED_MAX_WIDTH = 48


def point_design(points: np.ndarray, layout: GridLayout):
    """Sparse matrices of ``f``, ``f_x`` and ``f_y`` at the points (``N x mn``)."""
    import scipy.sparse as sp

    m, n = layout.size
    k = layout.order
    hx, hy = layout.spacing
    fx0, tx = knot_spans(points[:, 0], layout.knots_x[0], hx, n, k)
    fy0, ty = knot_spans(points[:, 1], layout.knots_y[0], hy, m, k)
    bx, by = local_basis(tx, k), local_basis(ty, k)
    dbx, dby = local_basis(tx, k, 1) / hx, local_basis(ty, k, 1) / hy
    rows = np.repeat(np.arange(len(points)), k * k)
    cols = ((fy0[:, None, None] + np.arange(k)[None, :, None]) * n
            + fx0[:, None, None] + np.arange(k)[None, None, :]).ravel()  # fmt: skip

    def mat(vy, vx):
        vals = (vy[:, :, None] * vx[:, None, :]).ravel()
        return sp.csr_matrix((vals, (rows, cols)), shape=(len(points), m * n))

    return mat(by, bx), mat(by, dbx), mat(dby, bx)


@lru_cache(maxsize=32)
def _unit_thin_plate_terms(order: int, m: int, n: int) -> tuple[sp.csr_matrix, ...]:
    """The three Kronecker terms of the thin-plate energy for unit knot spacing.

    For uniform knots of spacing ``h`` the Gram matrix of the ``d``-th
    derivatives is ``h^(1 - 2d)`` times its unit-spacing value, so the terms
    depend on the order and the grid size only (cached: the size search and
    the algebraic start solve on the same grids again and again).
    """
    import scipy.sparse as sp

    unit_x = uniform_knots(0.0, float(n - order + 1), n, order)
    unit_y = uniform_knots(0.0, float(m - order + 1), m, order)
    gx = [sp.csr_matrix(gram_matrix(unit_x, order, d)) for d in range(3)]
    gy = [sp.csr_matrix(gram_matrix(unit_y, order, d)) for d in range(3)]
    terms = (sp.kron(gy[0], gx[2]), sp.kron(gy[1], gx[1]), sp.kron(gy[2], gx[0]))
    return tuple(t.tocsr() for t in terms)


def thin_plate_energy(layout: GridLayout) -> sp.csr_matrix:
    """The ``mn x mn`` matrix of the thin-plate energy on the domain.

    Examples
    --------
    The energy vanishes on linear functions (here ``f = x``, whose B-spline
    coefficients are the Greville abscissae):

    >>> import numpy as np
    >>> from abff_vtk.basis import greville_abscissae
    >>> layout = GridLayout(order=3, size=(6, 7), domain=(0.0, 1.0, 0.0, 1.0))
    >>> x = np.tile(greville_abscissae(layout.knots_x, 3), 6)
    >>> bool(abs(x @ thin_plate_energy(layout) @ x) < 1e-9)
    True
    """
    m, n = layout.size
    hx, hy = layout.spacing
    yy_xx, xy_xy, xx_yy = _unit_thin_plate_terms(layout.order, m, n)
    return (hy / hx**3) * yy_xx + (2.0 / (hx * hy)) * xy_xy + (hx / hy**3) * xx_yy


@lru_cache(maxsize=32)
def _unit_thin_plate_bands(order: int, m: int, n: int) -> tuple[np.ndarray, ...]:
    """The three terms of :func:`_unit_thin_plate_terms` in banded tensor form.

    Each is ``(m n, (2K-1)^2)``: entry ``[s n + t, (a + K - 1)(2K - 1) + b + K - 1]``
    couples coefficient ``(s, t)`` with ``(s + a, t + b)``.  Read-only (cached).
    """
    w = 2 * order - 1
    unit_x = uniform_knots(0.0, float(n - order + 1), n, order)
    unit_y = uniform_knots(0.0, float(m - order + 1), m, order)

    def bands(gram: np.ndarray) -> np.ndarray:
        size = gram.shape[0]
        out = np.zeros((size, w))
        for col, offset in enumerate(range(-order + 1, order)):
            rows = np.arange(max(0, -offset), min(size, size - offset))
            out[rows, col] = gram[rows, rows + offset]
        return out

    gx = [bands(gram_matrix(unit_x, order, d)) for d in range(3)]
    gy = [bands(gram_matrix(unit_y, order, d)) for d in range(3)]
    terms = []
    for dy, dx in ((0, 2), (1, 1), (2, 0)):
        term = np.einsum("sa,tb->stab", gy[dy], gx[dx]).reshape(m * n, w * w)
        term.setflags(write=False)
        terms.append(term)
    return tuple(terms)


def _thin_plate_band(layout: GridLayout) -> np.ndarray:
    """:func:`thin_plate_energy` in banded tensor form (``(m n, (2K-1)^2)``)."""
    m, n = layout.size
    hx, hy = layout.spacing
    yy_xx, xy_xy, xx_yy = _unit_thin_plate_bands(layout.order, m, n)
    return (hy / hx**3) * yy_xx + (2.0 / (hx * hy)) * xy_xy + (hx / hy**3) * xx_yy


def _point_band(points: np.ndarray, normals: np.ndarray, layout: GridLayout, omega1: float):
    """The point terms of the normal equations in banded tensor form, and their right side."""
    m, n = layout.size
    k = layout.order
    hx, hy = layout.spacing
    fx0, tx = knot_spans(points[:, 0], layout.knots_x[0], hx, n, k)
    fy0, ty = knot_spans(points[:, 1], layout.knots_y[0], hy, m, k)
    w = 2 * k - 1
    normal = np.zeros((m * n, w * w))
    rhs = np.zeros(m * n)
    kernel("point_terms")(
        fy0.astype(np.int64), fx0.astype(np.int64), local_basis(ty, k), local_basis(tx, k),
        local_basis(ty, k, 1) / hy, local_basis(tx, k, 1) / hx, n, k, float(omega1),
        np.ascontiguousarray(normals, dtype=float), normal, rhs,
    )  # fmt: skip
    return normal, rhs


def _solve_normal_equations(h: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """``h c = rhs`` for the symmetric normal matrix ``h`` (SciPy's sparse LU).

    The column ordering is minimum degree on ``h^T + h``, the one for
    symmetric matrices: in the runs of ``benchmarks/af_solve.py`` it solved
    the 65 x 65 grid 2.5-4.5 times faster than the default ordering.  LAPACK's
    banded Cholesky was faster still with one BLAS thread, but its threads
    made it unpredictable on busy cores (up to 0.5 s for a 17 x 17 grid while
    two other processes kept both cores busy), so it is not used.

    A singular ``h`` (``w2 = 0`` leaves the coefficients no point reaches free)
    raises :class:`~abff_vtk.errors.FitError` instead of SciPy's warning and NaNs.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            solved = spla.spsolve(sp.csc_matrix(h), rhs, permc_spec="MMD_AT_PLUS_A")
        except spla.MatrixRankWarning:
            raise FitError(
                "the af fit's normal equations are singular: coefficients that no "
                "point reaches are free without the thin-plate term; give omega2 > 0 "
                "(default 1e-6) or a smaller grid"
            ) from None
    return np.asarray(solved)


def algebraic_fits(
    contours: Sequence[np.ndarray],
    layout: GridLayout,
    tensions: Iterable[float],
    *,
    omega1: float = 1e-4,
    normalize_sums: bool = False,
    holes: Sequence[bool] | None = None,
) -> Iterator[tuple[float, np.ndarray]]:
    """AF coefficients for each thin-plate weight ``w2`` in ``tensions``, lazily.

    The point terms are assembled once and only the solve is repeated, so a
    ladder of weights (the algebraic start) costs little more than one fit.
    Yields ``(w2, coefficients)`` with ``(m, n)`` coefficients (normalised
    frame); see :func:`fit_algebraic` for the rest.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> circle = [0.4 * np.c_[np.cos(t), np.sin(t)]]
    >>> layout = GridLayout.around(circle, order=3, size=(9, 9), margin=0.1)
    >>> [(w2, c.shape) for w2, c in algebraic_fits(circle, layout, (1e-6, 1e-3))]
    [(1e-06, (9, 9)), (0.001, (9, 9))]
    """
    if holes is None:
        holes = _hole_flags(contours)
    points = np.concatenate(contours)
    normals = np.concatenate(
        [outward_normals(c, hole=h) for c, h in zip(contours, holes, strict=True)]
    )
    scale = 1.0 / len(points) if normalize_sums else 1.0
    m, n = layout.size
    banded = n <= BANDED_MAX_WIDTH
    if banded:
        normal, rhs = _point_band(points, normals, layout, omega1)
        normal *= scale
        rhs *= scale
    else:
        a, dx, dy = point_design(points, layout)
        normal = scale * ((a.T @ a) + omega1 * (dx.T @ dx + dy.T @ dy))
        rhs = scale * omega1 * (dx.T @ normals[:, 0] + dy.T @ normals[:, 1])
    energy = sparse = None
    for omega2 in tensions:
        if banded and omega2 > 0:
            energy = _thin_plate_band(layout) if energy is None else energy
            coef = kernel("banded_solve")(normal + omega2 * energy, rhs, m, n, layout.order)
        elif banded:  # no energy: coefficients the points do not reach make it singular
            if sparse is None:
                a, dx, dy = point_design(points, layout)
                sparse = scale * ((a.T @ a) + omega1 * (dx.T @ dx + dy.T @ dy))
            coef = _solve_normal_equations(sparse, rhs)
        else:
            h = normal
            if omega2:
                energy = thin_plate_energy(layout) if energy is None else energy
                h = normal + omega2 * energy
            coef = _solve_normal_equations(h, rhs)
        yield omega2, coef.reshape(layout.size)


def fit_algebraic(
    contours: Sequence[np.ndarray],
    layout: GridLayout,
    *,
    omega1: float = 1e-4,
    omega2: float = 1e-6,
    normalize_sums: bool = False,
    holes: Sequence[bool] | None = None,
) -> np.ndarray:
    """AF coefficients for closed contours (normalised frame).

    Normals are estimated from the neighbouring points of each contour and
    oriented out of the region (into a hole for contours flagged as holes; by
    default, a contour inside an odd number of others is a hole).

    Returns
    -------
    numpy.ndarray
        ``(m, n)`` coefficients.
    """
    fits = algebraic_fits(
        contours, layout, (omega2,), omega1=omega1, normalize_sums=normalize_sums, holes=holes
    )
    return next(iter(fits))[1]


def _hole_flags(contours: Sequence[np.ndarray]) -> list[bool]:
    from ..distance import inside_grid

    flags = []
    for i, c in enumerate(contours):
        p = c[0]
        depth = 0
        for j, other in enumerate(contours):
            if j != i and inside_grid(np.array([p[0]]), np.array([p[1]]), [other])[0, 0]:
                depth += 1
        flags.append(depth % 2 == 1)
    return flags
