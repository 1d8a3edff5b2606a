"""The compiled Newton iteration for footpoints on ``f = 0`` (numba, nopython).

Private to :mod:`abff_vtk.measures`.  For each point ``p`` and a seed ``q`` on
(or near) the curve, Newton's method solves the two footpoint conditions

* ``f(q) = 0`` (``q`` on the curve) and
* ``(p - q) x grad f(q) = 0`` (``p - q`` along the normal),

with steps of at most half a knot interval, until a step is below
``1e-15`` of the knot spacing (and a few ulps of ``|q|``).  ``f`` and its first
and second derivatives come from the uniform basis in monomial form, point by
point, so nothing of size ``N x K x K`` is ever built; the polynomial pieces
at the domain's edges extend outside it, as in :meth:`ImplicitBSpline.jet`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["newton_footpoints"]


@njit(cache=True, inline="always")
def _basis(u, count, order, monomial, value, slope, curve):
    """First basis index at knot coordinate ``u``; values, first and second ``d/du``."""
    span = min(max(np.floor(u), order - 1.0), count - 1.0)
    t = u - span
    for b in range(order):
        v = d1 = d2 = 0.0
        power = 1.0
        for p in range(order):
            v += monomial[p, b] * power
            if p + 1 < order:
                d1 += (p + 1) * monomial[p + 1, b] * power
            if p + 2 < order:
                d2 += (p + 2) * (p + 1) * monomial[p + 2, b] * power
            power *= t
        value[b] = v
        slope[b] = d1
        curve[b] = d2
    return int(span) - order + 1


@njit(cache=True)
def newton_footpoints(coef, order, origin, spacing, monomial, pts, seed, iterations, out):
    """Footpoints of ``pts`` from ``seed``, with ``f`` and ``|grad f|`` there.

    Parameters
    ----------
    coef : ``(m, n)`` coefficients; ``order``: ``K``; ``origin``, ``spacing``:
        ``(x0, y0)`` (the first knots) and ``(hx, hy)``; ``monomial``: the
        ``(K, K)`` uniform basis in monomial form; ``pts``, ``seed``: ``(N, 2)``;
        ``iterations``: Newton steps at most; ``out``: ``(N, 5)`` written with
        the footpoint ``x, y``, whether its last step met the tolerance
        (1.0 or 0.0), ``|f|`` and ``|grad f|`` at it.
    """
    m, n = coef.shape
    x0, y0 = origin
    hx, hy = spacing
    scale = max(hx, hy)
    limit = 0.5 * scale
    floor = 1e-15 * max(1.0, scale)
    wx = np.empty(order)
    dx = np.empty(order)
    cx = np.empty(order)
    wy = np.empty(order)
    dy = np.empty(order)
    cy = np.empty(order)
    for p in range(pts.shape[0]):
        px, py = pts[p, 0], pts[p, 1]
        x, y = seed[p, 0], seed[p, 1]
        converged = False
        for it in range(iterations + 1):
            i0 = _basis((x - x0) / hx, n, order, monomial, wx, dx, cx)
            j0 = _basis((y - y0) / hy, m, order, monomial, wy, dy, cy)
            f = fx = fy = fxx = fxy = fyy = 0.0
            for a in range(order):
                va = vxa = vxxa = 0.0
                for b in range(order):
                    c = coef[j0 + a, i0 + b]
                    va += c * wx[b]
                    vxa += c * dx[b]
                    vxxa += c * cx[b]
                f += wy[a] * va
                fx += wy[a] * vxa
                fy += dy[a] * va
                fxx += wy[a] * vxxa
                fxy += dy[a] * vxa
                fyy += cy[a] * va
            fx /= hx
            fy /= hy
            fxx /= hx * hx
            fxy /= hx * hy
            fyy /= hy * hy
            if converged or it == iterations:
                out[p, 3] = abs(f)
                out[p, 4] = np.sqrt(fx * fx + fy * fy)
                break
            ex = px - x
            ey = py - y
            f2 = ex * fy - ey * fx
            j21 = -fy + ex * fxy - ey * fxx
            j22 = fx + ex * fyy - ey * fxy
            det = fx * j22 - fy * j21
            if abs(det) > 1e-300:
                sx = -(j22 * f - fy * f2) / det
                sy = -(-j21 * f + fx * f2) / det
            else:
                sx = sy = 0.0
            step = np.sqrt(sx * sx + sy * sy)
            if step > limit:
                sx *= limit / step
                sy *= limit / step
            x += sx
            y += sy
            converged = step <= floor + 4e-16 * np.sqrt(x * x + y * y)
        out[p, 0] = x
        out[p, 1] = y
        out[p, 2] = 1.0 if converged else 0.0
