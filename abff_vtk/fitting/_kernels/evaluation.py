"""Shared compiled evaluation: ``f`` and ``grad f`` of the spline at points, basis values.

Used by the point rounds, the sweep rounds and the calibration driver.  At the
raw points, ``f`` and ``grad f`` come from the per-point basis tables of
:class:`~.inputs.PointTable` (:func:`point_jet`); at any other point (the
Newton steps of :func:`projected_error`) from the uniform basis in monomial
form (:func:`basis_jet`); both contract the coefficients with
:func:`tensor_jet`.  The tables themselves come from
:func:`abff_vtk.basis.local_basis` (NumPy powers and a matrix product), whose
last bits differ from :func:`basis_jet`'s for ``K = 4``, so the points keep
their tables.  Coefficients are flattened as ``j = s * n + t`` (``s`` the y
index).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Newton steps of the projection onto ``f = 0`` in :func:`projected_error` at most.
PROJECTION_STEPS = 1


@njit(cache=True, inline="always")
def tensor_jet(coef, n, order, fy0, fx0, wy, dy, wx, dx):
    """``f`` and its two slopes from the ``K`` basis values and slopes along each axis.

    ``fy0, fx0``: the first coefficient row and column of the ``K x K`` block;
    ``wy, dy`` (``wx, dx``): values and slopes of its ``K`` y (x) basis
    functions.  Returns ``(f, sum wy dx c, sum dy wx c)``.  The one evaluator of
    :func:`point_jet` and :func:`value_gradient`, in one fixed operation order:
    along x first (``fa = sum_b c wx_b``), then along y.
    """
    f = gx = gy = 0.0
    for a in range(order):
        row = (fy0 + a) * n + fx0
        fa = ga = 0.0
        for b in range(order):
            c = coef[row + b]
            fa += c * wx[b]
            ga += c * dx[b]
        f += wy[a] * fa
        gx += wy[a] * ga
        gy += dy[a] * fa
    return f, gx, gy


@njit(cache=True)
def point_jet(coef, n, order, point_basis, jet):
    """``f`` and ``grad f`` at every point (:class:`~.bundles.PointBasis`) into ``jet``."""
    fy0, fx0, by, bx, dby, dbx = point_basis
    fval, gxv, gyv = jet
    for p in range(fy0.shape[0]):
        fval[p], gxv[p], gyv[p] = tensor_jet(
            coef, n, order, fy0[p], fx0[p], by[p], dby[p], bx[p], dbx[p]
        )


@njit(cache=True)
def mean_errors(jet, floor):
    """Mean of ``f^2`` and of ``(f / max(|grad f|, floor))^2`` over the points."""
    fval, gxv, gyv = jet
    algebraic = first_order = 0.0
    for p in range(fval.shape[0]):
        f = fval[p]
        g = max(np.sqrt(gxv[p] * gxv[p] + gyv[p] * gyv[p]), floor)
        algebraic += f * f
        first_order += (f / g) ** 2
    count = max(fval.shape[0], 1)
    return algebraic / count, first_order / count


@njit(cache=True)
def basis_jet(u, count, order, monomial, value, slope):
    """First basis index at knot coordinate ``u``, values and ``d/du`` of the ``K`` functions."""
    span = min(max(np.floor(u), order - 1.0), count - 1.0)
    t = u - span
    for b in range(order):
        v = d = 0.0
        power = 1.0
        for p in range(order):
            v += monomial[p, b] * power
            if p + 1 < order:
                d += (p + 1) * monomial[p + 1, b] * power
            power *= t
        value[b] = v
        slope[b] = d
    return int(span) - order + 1


@njit(cache=True)
def value_gradient(coef, m, n, order, x, y, frame, wx, dx, wy, dy):
    """``f``, ``df/dx``, ``df/dy`` at one point (extrapolated outside the domain).

    ``frame`` is a :class:`~.bundles.KnotFrame`; ``wx`` to ``dy`` (``K`` each)
    are scratch for the basis values and slopes.
    """
    origin_x, origin_y, hx, hy, monomial = frame
    fx0 = basis_jet((x - origin_x) / hx, n, order, monomial, wx, dx)
    fy0 = basis_jet((y - origin_y) / hy, m, order, monomial, wy, dy)
    f, gx, gy = tensor_jet(coef, n, order, fy0, fx0, wy, dy, wx, dx)
    # slopes in knot units, divided here (the point tables hold d/dx and d/dy already)
    return f, gx / hx, gy / hy


@njit(cache=True)
def projected_error(coef, m, n, order, px, py, jet, change, t, frame, floor):
    """Mean squared distance from the points to ``f = 0`` along Newton steps on ``grad f``.

    ``coef`` are the coefficients judged; ``f`` and ``grad f`` at the points
    ``px, py`` are ``jet + t * change`` (two :class:`~.bundles.Jet`, known to
    the caller, so the first step costs nothing; ``frame`` a
    :class:`~.bundles.KnotFrame`).  From each point,
    ``x <- x - f grad f / |grad f|^2`` (at most half a knot interval),
    ``PROJECTION_STEPS`` times or until ``|f| / |grad f|`` is
    below ``1e-9`` of a knot interval; the distance is the path's chord plus
    what is left of ``|f| / |grad f|``.  Unlike ``f / |grad f|`` at the point,
    it cannot be fooled by a gradient that is steep at the points and flat at
    the curve, which an exact model step finds.  A path that ends where
    ``|grad f|`` is below ``floor`` counts at least half a knot interval.
    """
    fval, gxv, gyv = jet
    dfv, dgxv, dgyv = change
    hx, hy = frame.hx, frame.hy
    wx = np.empty(order)
    dx = np.empty(order)
    wy = np.empty(order)
    dy = np.empty(order)
    limit = 0.5 * min(hx, hy)
    total = 0.0
    for p in range(px.shape[0]):
        f = fval[p] + t * dfv[p]
        gx = gxv[p] + t * dgxv[p]
        gy = gyv[p] + t * dgyv[p]
        x, y = px[p], py[p]
        g = max(np.sqrt(gx * gx + gy * gy), floor)
        rest = abs(f) / g
        for _ in range(PROJECTION_STEPS):
            if rest <= 1e-9 * limit:
                break
            step = min(rest, limit) * np.sign(f) / g
            x -= step * gx
            y -= step * gy
            f, gx, gy = value_gradient(coef, m, n, order, x, y, frame, wx, dx, wy, dy)
            g = max(np.sqrt(gx * gx + gy * gy), floor)
            rest = abs(f) / g
        ddx = x - px[p]
        ddy = y - py[p]
        d = np.sqrt(ddx * ddx + ddy * ddy) + rest
        if gx * gx + gy * gy < floor * floor:
            # f is flat where the path ends (as on a patch of zero coefficients,
            # where f = 0 is an area, not a curve): no curve to measure to
            d = max(d, limit)
        total += d * d
    return total / max(px.shape[0], 1)
