"""Jüttler's algebraic fitting (AF), eq. (5) of the paper.

Minimise::

    sum_k f(P_k)^2 + w1 sum_k |grad f(P_k) - n_k|^2
        + w2 * integral over the domain of (f_xx^2 + 2 f_xy^2 + f_yy^2)

a linear least-squares problem in the coefficients.  The normal equations are
assembled sparsely: the point terms from sparse collocation matrices (``K^2``
entries a row), the thin-plate energy as Kronecker products of exact 1-D Gram
matrices, ``E = G_y^0 (x) G_x^2 + 2 G_y^1 (x) G_x^1 + G_y^2 (x) G_x^0``.

The paper does not say whether the point sums are divided by ``N``.  Here
``normalize_sums=False`` (plain sums, as printed in eq. (5)) is the default;
``True`` divides both point sums by ``N``.  The weights refer to the
normalised frame (the points' bounding box has size 1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..basis import gram_matrix, knot_spans, local_basis
from ..points import outward_normals
from .layout import GridLayout

__all__ = ["fit_algebraic", "point_design"]


#: Largest grid (``m * n``) for AF, whose sparse direct solve fills in: measured
#: on this project's machine, 257 x 257 took 1.1 GB and 2 minutes, 363 x 363
#: 2.7 GB and 4 minutes (ABFF and DFF: 1025 x 1025 in 1.1 and 0.5 GB).
MAX_AF_COEFFICIENTS = 1 << 16


def point_design(points: np.ndarray, layout: GridLayout):
    """Sparse matrices of ``f``, ``f_x`` and ``f_y`` at the points (``N x mn``)."""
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


def thin_plate_energy(layout: GridLayout) -> sp.csr_matrix:
    """The ``mn x mn`` matrix of the thin-plate energy on the domain."""
    k = layout.order
    gx = [sp.csr_matrix(gram_matrix(layout.knots_x, k, d)) for d in range(3)]
    gy = [sp.csr_matrix(gram_matrix(layout.knots_y, k, d)) for d in range(3)]
    return (sp.kron(gy[0], gx[2]) + 2 * sp.kron(gy[1], gx[1]) + sp.kron(gy[2], gx[0])).tocsr()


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
    if holes is None:
        holes = _hole_flags(contours)
    points = np.concatenate(contours)
    normals = np.concatenate(
        [outward_normals(c, hole=h) for c, h in zip(contours, holes, strict=True)]
    )
    a, dx, dy = point_design(points, layout)
    scale = 1.0 / len(points) if normalize_sums else 1.0
    h = scale * ((a.T @ a) + omega1 * (dx.T @ dx + dy.T @ dy))
    if omega2:
        h = h + omega2 * thin_plate_energy(layout)
    rhs = scale * omega1 * (dx.T @ normals[:, 0] + dy.T @ normals[:, 1])
    coef = spla.spsolve(sp.csc_matrix(h), rhs)
    return np.asarray(coef).reshape(layout.size)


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
