"""AF's normal equations in banded tensor form, and their solve (numba, nopython).

The normal matrix of algebraic fitting couples two coefficients only where
their supports overlap, so it is held as the sweep rounds hold theirs:
``(m n, (2K-1)^2)``, one column per offset between two coefficients
(:mod:`.sweep_round`), and solved by Cholesky in its envelope
(:func:`.exact.envelope_factor`): about ``m n (K n)^2`` operations, never
``(m n)^3``, single-threaded and without SciPy's sparse bookkeeping, which cost
more than the solve on the small grids.  The documented side is
:func:`abff_vtk.fitting.af.algebraic_fits`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .exact import active_couplings, envelope_factor, envelope_substitute


@njit(cache=True)
def point_terms(fy0, fx0, by, bx, dby, dbx, n, order, omega1, normals, normal, rhs):
    """Add ``sum f^2 + omega1 sum |grad f - n|^2`` of the points to ``normal`` and ``rhs``.

    ``fy0, fx0``: first basis index of each point; ``by, bx`` (``dby, dbx``):
    its ``K`` basis values (slopes, per unit of ``y`` and ``x``); ``normals``:
    ``(N, 2)`` unit normals.  ``normal`` is ``(m n, (2K-1)^2)``, ``rhs`` ``(m n,)``.
    """
    w = 2 * order - 1
    kk = order * order
    value = np.empty(kk)
    slope_x = np.empty(kk)
    slope_y = np.empty(kk)
    for p in range(fy0.shape[0]):
        for a in range(order):
            for b in range(order):
                value[a * order + b] = by[p, a] * bx[p, b]
                slope_x[a * order + b] = by[p, a] * dbx[p, b]
                slope_y[a * order + b] = dby[p, a] * bx[p, b]
        nx, ny = normals[p, 0], normals[p, 1]
        base = fy0[p] * n + fx0[p]
        for a in range(order):
            for b in range(order):
                u = a * order + b
                j = base + a * n + b
                rhs[j] += omega1 * (slope_x[u] * nx + slope_y[u] * ny)
                for a2 in range(order):
                    o = (a2 - a + order - 1) * w + order - 1 - b
                    for b2 in range(order):
                        v = a2 * order + b2
                        normal[j, o + b2] += value[u] * value[v] + omega1 * (
                            slope_x[u] * slope_x[v] + slope_y[u] * slope_y[v]
                        )


@njit(cache=True)
def banded_solve(normal, rhs, m, n, order):
    """``x`` with ``H x = rhs`` for the positive definite ``H`` held as ``normal``."""
    count = m * n
    active = np.arange(count)
    ptr, cols, vals = active_couplings(normal, active, count, m, n, order)
    free = np.ones(count, dtype=np.bool_)
    _, rows, first, start, env = envelope_factor(ptr, cols, vals, 0.0, free)
    x = rhs.copy()  # every row is free and in order: rows[i] == i
    envelope_substitute(first, start, env, x)
    return x
