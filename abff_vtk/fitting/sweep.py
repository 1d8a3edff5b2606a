"""The compiled sweep round: one Gauss–Newton model, solved one coefficient at a time.

A *sweep round* linearises the residuals of all raw points once, at the
round's starting coefficients, and solves the damped Gauss–Newton model

.. math:: \\min_\\delta \\tfrac12 \\lVert r + J \\delta \\rVert^2 + \\tfrac{\\lambda}{2} \\lVert \\delta \\rVert^2

by projected, over-relaxed Gauss–Seidel: one coefficient at a time, a step that would give
a coefficient the opposite of its reference sign is set to zero ("modify") or
dropped ("discard"), exactly the paper's rule for local steps.  The model's
normal matrix ``J^T J`` is kept in banded tensor form: ``(m n, (2K-1)^2)``, one
column per offset between two coefficients whose supports overlap, so a
sweep costs ``O(m n (2K-1)^2)`` whatever the number of points, and the points
are visited once per round (``O(N K^4)``) instead of once per step.

The model step is scaled back until the true objective falls, then applied
under a topology guard.  First as a whole: kept if the connected components
of ``f > 0`` and ``f <= 0`` sampled on the calibration's probe grid are still
those at the start.  Else coefficient by coefficient under the local guard of
the point rounds of :mod:`abff_vtk.fitting.engine` (the components sampled on
the knot intervals a coefficient touches must not change in number); a
coefficient whose change is refused is held, and the model is solved again
from zero around the held coefficients (at most ``GUARD_PASSES`` times).  A
round whose result, after all that, is no better than its start is undone.

The over-relaxed Gauss–Seidel sweeps stop early (``tolerance``, at most
``max_sweeps``): the model is nearly singular along the curve, and a cut-off
solve is a well-damped step.  It converges slowly, though: on a smooth shape
each round gains a few per cent.

*Exact steps* (``exact_damping > 0``; the default strategy) go for the
model's minimiser instead, a Levenberg–Marquardt step:

* **Solve.**  ``(J^T J + lambda) delta = -J^T r`` on the active coefficients by
  Cholesky in the envelope of the banded matrix (:func:`_envelope_factor`),
  never a dense ``(m n)^2`` one; a coefficient that would change sign is held
  and the rest solved again (:func:`_exact_start`); the Gauss–Seidel sweeps
  then start from that solution and apply the round's decision.
* **Trust.**  The step is tried only if the first-order objective falls by at
  least ``MIN_AGREEMENT`` of what the model predicts.  Where the model is no
  guide (sharp corners: large residuals, strong nonlinearity), this round
  sweeps from zero instead, and the calibration raises ``lambda``.
* **Judge by distance.**  Its line search and its acceptance use
  :func:`projected_error`, the distance along Newton steps to ``f = 0``: an
  exact step can make ``|grad f|`` steep at the points and flat at the curve,
  which lowers ``f / |grad f|`` but not the distance.

The calibration lowers ``lambda`` tenfold after a whole exact step (down to
``1e-8``), raises it after a cut-back one, and ends exact steps when one
fails at the strategy's damping
(:func:`abff_vtk.fitting.calibration.calibrate`).  On smooth shapes a few
exact rounds reach what the sweeps reach in sixty, and go further; on sharp
ones the trust test sends the rounds back to sweeps, which fit them better.

Coefficients are flattened as ``j = s * n + t`` (``s`` the y index), as in the
engine.  Everything here is numba-compiled and works on plain arrays; the
documented side is :func:`abff_vtk.fitting.calibration.calibrate`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .engine import ACCEPTED, ATTEMPTED, DISCARDED, MODIFIED, TRIED, _components

__all__ = [
    "SWEEP", "sweep_round", "point_jet", "mean_errors", "projected_error", "sample_rows",
    "sample_grid", "grid_components",
]  # fmt: skip

#: Name of the sweep round in a strategy's ``selection``.
SWEEP = "SWEEP"
#: Step halvings tried before a model step that does not lower the objective is dropped.
LINE_SEARCH = 6
#: Times a round solves its model again around coefficients the guard refused to change.
GUARD_PASSES = 8
#: Active-set passes of the exact model solve at most.
ACTIVE_SET_PASSES = 6
#: Coefficients an exact solve holds at most (each costs one more substitution).
MAX_HOLDS = 64
#: Newton steps of the projection onto ``f = 0`` in :func:`projected_error` at most.
PROJECTION_STEPS = 1
#: An exact step is tried only if the objective falls by at least this share of
#: what the model predicts (the trust-region ratio).
MIN_AGREEMENT = 0.75


@njit(cache=True)
def point_jet(coef, n, order, fy0, fx0, by, bx, dby, dbx, fval, gxv, gyv):
    """``f`` and ``grad f`` at every point, in place."""
    for p in range(fy0.shape[0]):
        f = gx = gy = 0.0
        for a in range(order):
            row = (fy0[p] + a) * n + fx0[p]
            fa = gxa = 0.0
            for b in range(order):
                c = coef[row + b]
                fa += c * bx[p, b]
                gxa += c * dbx[p, b]
            f += by[p, a] * fa
            gx += by[p, a] * gxa
            gy += dby[p, a] * fa
        fval[p], gxv[p], gyv[p] = f, gx, gy


@njit(cache=True)
def mean_errors(fval, gxv, gyv, floor):
    """Mean of ``f^2`` and of ``(f / max(|grad f|, floor))^2`` over the points."""
    algebraic = first_order = 0.0
    for p in range(fval.shape[0]):
        f = fval[p]
        g = max(np.sqrt(gxv[p] * gxv[p] + gyv[p] * gyv[p]), floor)
        algebraic += f * f
        first_order += (f / g) ** 2
    count = max(fval.shape[0], 1)
    return algebraic / count, first_order / count


@njit(cache=True)
def _local_jet(u, count, order, monomial, value, slope):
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
def _value_gradient(coef, m, n, order, x, y, origin_x, origin_y, hx, hy, monomial, wx, dx, wy, dy):
    """``f``, ``df/dx``, ``df/dy`` at one point (extrapolated outside the domain)."""
    fx0 = _local_jet((x - origin_x) / hx, n, order, monomial, wx, dx)
    fy0 = _local_jet((y - origin_y) / hy, m, order, monomial, wy, dy)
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
    return f, gx / hx, gy / hy


@njit(cache=True)
def projected_error(coef, m, n, order, px, py, fval, gxv, gyv, dfv, dgxv, dgyv, t, origin_x,
                    origin_y, hx, hy, monomial, floor):  # fmt: skip
    """Mean squared distance from the points to ``f = 0`` along Newton steps on ``grad f``.

    ``coef`` are the coefficients judged; ``f`` and ``grad f`` at the points
    are ``fval + t * dfv`` etc. (known to the caller, so the first step costs
    nothing).  From each point, ``x <- x - f grad f / |grad f|^2`` (at most half
    a knot interval), ``PROJECTION_STEPS`` times or until ``|f| / |grad f|`` is
    below ``1e-9`` of a knot interval; the distance is the path's chord plus
    what is left of ``|f| / |grad f|``.  Unlike ``f / |grad f|`` at the point,
    it cannot be fooled by a gradient that is steep at the points and flat at
    the curve, which an exact model step finds.  A path that ends where
    ``|grad f|`` is below ``floor`` counts at least half a knot interval.
    """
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
            f, gx, gy = _value_gradient(coef, m, n, order, x, y, origin_x, origin_y, hx, hy,
                                        monomial, wx, dx, wy, dy)  # fmt: skip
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


@njit(cache=True)
def _normal_equations(n, order, fy0, fx0, by, bx, dby, dbx, fval, gxv, gyv, geometric, floor,
                      normal, rhs):  # fmt: skip
    """Accumulate ``J^T J`` (banded) and ``J^T r``; return ``sum r^2``."""
    w = 2 * order - 1
    kk = order * order
    jrow = np.empty(kk)
    total = 0.0
    for p in range(fy0.shape[0]):
        f, gx, gy = fval[p], gxv[p], gyv[p]
        g, slope = 1.0, False
        if geometric:
            norm = np.sqrt(gx * gx + gy * gy)
            slope = norm > floor
            g = norm if slope else floor
        r = f / g
        total += r * r
        for a in range(order):
            for b in range(order):
                basis = by[p, a] * bx[p, b]
                if slope:
                    # d(f / |grad f|) = B / g - f (grad f . grad B) / g^3
                    dgb = gx * by[p, a] * dbx[p, b] + gy * dby[p, a] * bx[p, b]
                    jrow[a * order + b] = basis / g - f * dgb / (g * g * g)
                else:
                    jrow[a * order + b] = basis / g
        base = fy0[p] * n + fx0[p]
        for a in range(order):
            for b in range(order):
                v = jrow[a * order + b]
                j = base + a * n + b
                rhs[j] += v * r
                for a2 in range(order):
                    o = (a2 - a + order - 1) * w + order - 1 - b
                    for b2 in range(order):
                        normal[j, o + b2] += v * jrow[a2 * order + b2]
    return total


@njit(cache=True)
def _objective(fval, gxv, gyv, dfv, dgxv, dgyv, t, geometric, floor):
    """``sum r^2`` at the coefficients ``c + t delta`` (``df`` etc. the change at ``t = 1``)."""
    total = 0.0
    for p in range(fval.shape[0]):
        f = fval[p] + t * dfv[p]
        if geometric:
            gx = gxv[p] + t * dgxv[p]
            gy = gyv[p] + t * dgyv[p]
            g = max(np.sqrt(gx * gx + gy * gy), floor)
            f /= g
        total += f * f
    return total


@njit(cache=True)
def sample_rows(count, order, per):
    """Knot interval and local sample row of every sample along one axis."""
    intervals = count - order + 1
    size = intervals * per + 1
    interval = np.empty(size, dtype=np.int64)
    local = np.empty(size, dtype=np.int64)
    for r in range(size):
        i = min(r // per, intervals - 1)
        interval[r] = i
        local[r] = r - i * per
    return interval, local


@njit(cache=True)
def sample_grid(coef, m, n, order, samples, iy, ly, ix, lx):
    """``f`` on the whole guard grid (``per`` samples per knot interval), axis by axis."""
    nx = ix.shape[0]
    rows = np.empty((m, nx))
    for s in range(m):
        for c in range(nx):
            acc = 0.0
            base = s * n + ix[c]
            for b in range(order):
                acc += coef[base + b] * samples[lx[c], b]
            rows[s, c] = acc
    grid = np.empty((iy.shape[0], nx))
    for r in range(iy.shape[0]):
        for c in range(nx):
            acc = 0.0
            for a in range(order):
                acc += rows[iy[r] + a, c] * samples[ly[r], a]
            grid[r, c] = acc
    return grid


@njit(cache=True)
def grid_components(grid):
    """Sign components ``(f > 0, f <= 0)`` of a whole sample grid."""
    ny, nx = grid.shape
    size = ny * nx
    return _components(
        grid.ravel(), ny, nx, np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int8)
    )


@njit(cache=True, inline="always")
def _positive_at(signs, r, c):
    return 1 if signs[r, c] else 0


@njit(cache=True)
def is_simple(signs, r, c):
    """Whether flipping sample ``(r, c)`` keeps the sign regions (an interior sample).

    ``signs`` is ``f > 0`` on a grid; the regions are those of :func:`grid_components`
    (``f > 0`` 8-connected, ``f <= 0`` 4-connected).  The sample is *simple*
    (Rosenfeld) when Yokoi's 8-connectivity number of its neighbourhood is 1:
    flipping it then changes no region count, whatever the rest of the grid.
    """
    x = np.empty(9, dtype=np.int64)  # E, NE, N, NW, W, SW, S, SE, E
    x[0] = _positive_at(signs, r, c + 1)
    x[1] = _positive_at(signs, r - 1, c + 1)
    x[2] = _positive_at(signs, r - 1, c)
    x[3] = _positive_at(signs, r - 1, c - 1)
    x[4] = _positive_at(signs, r, c - 1)
    x[5] = _positive_at(signs, r + 1, c - 1)
    x[6] = _positive_at(signs, r + 1, c)
    x[7] = _positive_at(signs, r + 1, c + 1)
    x[8] = x[0]
    number = 0
    for k in range(0, 8, 2):
        a = 1 - x[k]
        b = 1 - x[k + 1]
        d = 1 - x[(k + 2) % 8]
        number += a - a * b * d
    return number == 1


@njit(cache=True)
def flips_are_simple(before, after):
    """Whether the sign changes from ``before`` to ``after`` keep the sign regions, by a local test.

    The changed samples are flipped one by one; ``True`` when each is simple
    (:func:`is_simple`) when its turn comes, so the region counts of
    ``after`` are those of ``before``.  ``False`` means "cannot tell here" (a
    flip that is not simple, or one on the grid's edge): count the regions.
    """
    ny, nx = before.shape
    signs = before > 0.0
    for r in range(ny):
        for c in range(nx):
            now = after[r, c] > 0.0
            if now == signs[r, c]:
                continue
            if r == 0 or c == 0 or r == ny - 1 or c == nx - 1 or not is_simple(signs, r, c):
                return False
            signs[r, c] = now
    return True


@njit(cache=True)
def _weight(index, first, local, samples, order):
    """Value of basis function ``index`` at a sample (interval ``first``, row ``local``)."""
    a = index - first
    if a < 0 or a >= order:
        return 0.0
    return samples[local, a]


@njit(cache=True)
def _active_couplings(normal, active, count, m, n, order):
    """The banded normal matrix restricted to the active coefficients, as CSR.

    Row ``q`` (the ``q``-th active coefficient) lists the active coefficients
    whose supports overlap its own, itself included, by position in
    ``active``, with their entries of ``J^T J``.
    """
    w = 2 * order - 1
    where = np.full(m * n, -1, dtype=np.int64)
    for q in range(count):
        where[active[q]] = q
    ptr = np.zeros(count + 1, dtype=np.int64)
    cols = np.empty(count * w * w, dtype=np.int64)
    vals = np.empty(count * w * w)
    e = 0
    for q in range(count):
        j = active[q]
        s, t = j // n, j % n
        for da in range(max(-order + 1, -s), min(order, m - s)):
            row = (s + da) * n + t
            o = (da + order - 1) * w + order - 1
            for db in range(max(-order + 1, -t), min(order, n - t)):
                other = where[row + db]
                if other >= 0:
                    cols[e] = other
                    vals[e] = normal[j, o + db]
                    e += 1
        ptr[q + 1] = e
    return ptr, cols, vals


@njit(cache=True)
def _gauss_seidel(start, ref_sign, m, n, order, normal, rhs, damping, modify, active, count,
                  held, delta, max_sweeps, tolerance, relaxation):  # fmt: skip
    """Projected, over-relaxed Gauss–Seidel sweeps on the damped model, ``delta`` in place.

    A coefficient that would take the opposite of its reference sign is set
    to zero ("modify") or left as it is ("discard").  Stops when a sweep gains
    less than ``tolerance`` times the model decrease so far; returns the
    number of sweeps.  The sweeps run on the active coefficients only, in
    their own compact numbering (an inactive coefficient never moves, so its
    gradient is never needed).
    """
    w = 2 * order - 1
    centre = (order - 1) * w + order - 1
    full = np.empty(m * n)
    _model_gradient(m, n, order, normal, rhs, damping, delta, full)
    ptr, cols, vals = _active_couplings(normal, active, count, m, n, order)
    grad = np.empty(count)
    step_of = np.empty(count)  # the compact delta
    diag = np.empty(count)
    base = np.empty(count)
    sign = np.empty(count)
    free = np.empty(count, dtype=np.bool_)
    for q in range(count):
        j = active[q]
        grad[q] = full[j]
        step_of[q] = delta[j]
        diag[q] = normal[j, centre] + damping
        base[q] = start[j]
        sign[q] = ref_sign[j]
        free[q] = not held[j]
    # the model decrease the starting step already brings (zero from zero)
    gained = 0.0
    for j in range(m * n):
        gained -= 0.5 * (rhs[j] + full[j]) * delta[j]
    sweeps = 0
    for _ in range(max_sweeps):
        sweeps += 1
        gain = 0.0
        for q in range(count):
            if not free[q]:
                continue
            new = step_of[q] - relaxation * grad[q] / diag[q]
            if (base[q] + new) * sign[q] < 0.0:
                if not modify:
                    continue
                new = -base[q]
            step = new - step_of[q]
            if step == 0.0:
                continue
            gain -= grad[q] * step + 0.5 * diag[q] * step * step
            step_of[q] = new
            grad[q] += damping * step
            for e in range(ptr[q], ptr[q + 1]):
                grad[cols[e]] += vals[e] * step
        gained += gain
        if gain <= tolerance * gained:
            break
    for q in range(count):
        delta[active[q]] = step_of[q]
    return sweeps


@njit(cache=True)
def _envelope_factor(ptr, cols, vals, damping, free):
    """Cholesky factor of ``A + damping I`` on the ``free`` rows, in its envelope.

    ``A`` is the CSR ``(ptr, cols, vals)`` of :func:`_active_couplings` (columns
    ascending, compact numbering).  The compact numbering follows the
    coefficient grid row by row, so the envelope of a row reaches back at most
    ``2K - 2`` grid rows of active coefficients: the factor costs about
    ``count * band^2``, never ``count^3``.  Returns ``(where, order, first,
    start, env)``: the position of each compact row among the free ones (-1:
    not free) and back, and row ``i`` of the factor, columns ``first[i]`` to
    ``i``, at ``env[start[i]:start[i + 1]]``.
    """
    count = free.shape[0]
    where = np.full(count, -1, dtype=np.int64)
    order = np.empty(count, dtype=np.int64)
    size = 0
    for q in range(count):
        if free[q]:
            where[q] = size
            order[size] = q
            size += 1
    first = np.empty(size, dtype=np.int64)
    start = np.zeros(size + 1, dtype=np.int64)
    for i in range(size):
        q = order[i]
        lo = i
        for e in range(ptr[q], ptr[q + 1]):
            wc = where[cols[e]]
            if 0 <= wc < lo:
                lo = wc
        first[i] = lo
        start[i + 1] = start[i] + i - lo + 1
    env = np.zeros(start[size])
    for i in range(size):
        q = order[i]
        for e in range(ptr[q], ptr[q + 1]):
            wc = where[cols[e]]
            if 0 <= wc <= i:
                env[start[i] + wc - first[i]] += vals[e]
        env[start[i] + i - first[i]] += damping
    # row-oriented Cholesky inside the envelope
    for i in range(size):
        fi = first[i]
        si = start[i] - fi
        for j in range(fi, i):
            fj = first[j]
            sj = start[j] - fj
            acc = env[si + j]
            for k in range(max(fi, fj), j):
                acc -= env[si + k] * env[sj + k]
            env[si + j] = acc / env[sj + j]
        acc = env[si + i]
        for k in range(fi, i):
            acc -= env[si + k] * env[si + k]
        env[si + i] = np.sqrt(max(acc, 1e-300))
    return where, order[:size], first, start, env


@njit(cache=True)
def _envelope_substitute(first, start, env, b):
    """Solve ``L L^T x = b`` in place with the factor of :func:`_envelope_factor`."""
    size = first.shape[0]
    for i in range(size):  # L y = b
        fi = first[i]
        si = start[i] - fi
        acc = b[i]
        for k in range(fi, i):
            acc -= env[si + k] * b[k]
        b[i] = acc / env[si + i]
    for i in range(size - 1, -1, -1):  # L^T x = y
        si = start[i] - first[i]
        b[i] /= env[si + i]
        v = b[i]
        for k in range(first[i], i):
            b[k] -= env[si + k] * v


@njit(cache=True)
def _small_spd_solve(mat, rhs):
    """``mat^{-1} rhs`` for a small symmetric positive definite ``mat`` (Cholesky, in place)."""
    k = rhs.shape[0]
    for i in range(k):
        for j in range(i + 1):
            acc = mat[i, j]
            for p in range(j):
                acc -= mat[i, p] * mat[j, p]
            if i == j:
                mat[i, i] = np.sqrt(max(acc, 1e-300))
            else:
                mat[i, j] = acc / mat[j, j]
    y = rhs.copy()
    for i in range(k):
        for p in range(i):
            y[i] -= mat[i, p] * y[p]
        y[i] /= mat[i, i]
    for i in range(k - 1, -1, -1):
        for p in range(i + 1, k):
            y[i] -= mat[p, i] * y[p]
        y[i] /= mat[i, i]
    return y


@njit(cache=True)
def _exact_start(start, ref_sign, m, n, order, normal, rhs, damping, active, count, held, delta):
    """The damped model's minimiser with the coefficients that would change sign held.

    Solves ``(J^T J + damping) delta = -J^T r`` on the active coefficients not
    ``held``; a coefficient whose solution takes the opposite of its reference
    sign is held at its value and the rest solved again, at most
    ``ACTIVE_SET_PASSES`` times.  One factor serves the passes while few are
    held: holding the set ``H`` is solving ``A x = b + E_H y`` with ``y``
    chosen so that ``x_H = 0``, a ``|H| x |H|`` positive definite system on the columns
    ``A^{-1} E_H``; past ``MAX_HOLDS`` the held ones leave the factor.
    ``delta`` (full numbering) gets the result; the projected Gauss–Seidel
    sweeps that follow apply the round's decision ("modify" sets such a
    coefficient to zero) and release a hold that should not be one.  Returns
    the number of passes.
    """
    ptr, cols, vals = _active_couplings(normal, active, count, m, n, order)
    free = np.empty(count, dtype=np.bool_)
    for q in range(count):
        free[q] = not held[active[q]]
    passes = 0
    x = np.zeros(0)
    rows = np.zeros(0, dtype=np.int64)
    while passes < ACTIVE_SET_PASSES:
        where, rows, first, offsets, env = _envelope_factor(ptr, cols, vals, damping, free)
        size = first.shape[0]
        base = np.empty(size)
        for i in range(size):
            base[i] = -rhs[active[rows[i]]]
        _envelope_substitute(first, offsets, env, base)
        x = base.copy()
        passes += 1
        columns = np.empty((MAX_HOLDS, size))  # A^{-1} e_h for the held rows h
        hold = np.empty(MAX_HOLDS, dtype=np.int64)
        is_held = np.zeros(size, dtype=np.bool_)
        k = 0
        refactor = False
        while True:
            fresh = 0
            for i in range(size):
                j = active[rows[i]]
                if not is_held[i] and (start[j] + x[i]) * ref_sign[j] < 0.0:
                    fresh += 1
                    if k + fresh > MAX_HOLDS:
                        refactor = True
                    else:
                        hold[k + fresh - 1] = i
            if fresh == 0 or passes >= ACTIVE_SET_PASSES:
                break
            if refactor:
                # too many to hold with one factor: they leave it
                for i in range(size):
                    j = active[rows[i]]
                    if is_held[i] or (start[j] + x[i]) * ref_sign[j] < 0.0:
                        free[rows[i]] = False
                break
            for a in range(k, k + fresh):
                i = hold[a]
                is_held[i] = True
                columns[a, :] = 0.0
                columns[a, i] = 1.0
                _envelope_substitute(first, offsets, env, columns[a])
            k += fresh
            passes += 1
            # y from (E^T A^{-1} E) y = -E^T A^{-1} b, then x = A^{-1} b + A^{-1} E y
            capacitance = np.empty((k, k))
            target = np.empty(k)
            for a in range(k):
                target[a] = -base[hold[a]]
                for b in range(k):
                    capacitance[a, b] = columns[b, hold[a]]
            y = _small_spd_solve(capacitance, target)
            for i in range(size):
                acc = base[i]
                for b in range(k):
                    acc += columns[b, i] * y[b]
                x[i] = acc
            for a in range(k):
                x[hold[a]] = 0.0  # exactly, not up to rounding
        if not refactor:
            break
    for q in range(count):
        delta[active[q]] = 0.0
    for i in range(rows.shape[0]):
        delta[active[rows[i]]] = x[i]
    return passes


@njit(cache=True)
def _model_gradient(m, n, order, normal, rhs, damping, delta, grad):
    """``grad = rhs + (J^T J + damping) delta`` from scratch."""
    w = 2 * order - 1
    for j in range(m * n):
        acc = rhs[j] + damping * delta[j]
        s, t = j // n, j % n
        for da in range(max(-order + 1, -s), min(order, m - s)):
            row = (s + da) * n + t
            o = (da + order - 1) * w + order - 1
            for db in range(max(-order + 1, -t), min(order, n - t)):
                acc += normal[j, o + db] * delta[row + db]
        grad[j] = acc


@njit(cache=True)
def _patch_rows(s, count, order, per):
    """First and last guard sample (one axis) where coefficient ``s`` has influence."""
    return max(0, s - order + 1) * per, (min(count - order, s) + 1) * per


@njit(cache=True)
def _breaks_topology(grid, j, step, m, n, order, samples, iy, ly, ix, lx, pbefore, pafter,
                     pstack, plabel):  # fmt: skip
    """Whether changing coefficient ``j`` by ``step`` changes the sign components near it."""
    per = samples.shape[0] - 1
    s, t = j // n, j % n
    r0, r1 = _patch_rows(s, m, order, per)
    c0, c1 = _patch_rows(t, n, order, per)
    ny, nx = r1 - r0 + 1, c1 - c0 + 1
    changed = False
    for r in range(r0, r1 + 1):
        wy = _weight(s, iy[r], ly[r], samples, order)
        for c in range(c0, c1 + 1):
            old = grid[r, c]
            new = old + step * wy * _weight(t, ix[c], lx[c], samples, order)
            i = (r - r0) * nx + c - c0
            pbefore[i] = old
            pafter[i] = new
            if (old > 0.0) != (new > 0.0):
                changed = True
    # the same sign at every sample means the same components: count them
    # only when some sample changed sign
    return changed and (
        _components(pbefore, ny, nx, pstack, plabel) != _components(pafter, ny, nx, pstack, plabel)
    )


@njit(cache=True)
def _add_to_grid(grid, j, step, m, n, order, samples, iy, ly, ix, lx):
    per = samples.shape[0] - 1
    s, t = j // n, j % n
    r0, r1 = _patch_rows(s, m, order, per)
    c0, c1 = _patch_rows(t, n, order, per)
    for r in range(r0, r1 + 1):
        wy = _weight(s, iy[r], ly[r], samples, order)
        if wy == 0.0:
            continue
        for c in range(c0, c1 + 1):
            grid[r, c] += step * wy * _weight(t, ix[c], lx[c], samples, order)


@njit(cache=True)
def sweep_round(
    coef, ref_sign, m, n, order,
    fy0, fx0, by, bx, dby, dbx, px, py,
    fval, gxv, gyv, frame,
    geometric, modify, damping, exact_damping, floor, guard, samples,
    max_attempts, max_sweeps, tolerance, relaxation,
    frozen, resting, regions, grid, ready, at_reference,
    stats, stop_sel, outcome,
):  # fmt: skip
    """One sweep round on ``coef`` (flattened, in place); ``fval`` etc. are refreshed.

    The points are given by their knot spans and basis values (``fy0`` to
    ``dbx``, as in :mod:`abff_vtk.fitting.engine`) and coordinates ``px, py``;
    ``frame`` is ``(origin_x, origin_y, hx, hy, monomial)``: the first knots,
    the knot spacing and ``UNIFORM_BASIS[order]``.  With ``exact_damping > 0``
    the round first tries the exact model step at that damping (see the
    module's notes), else it runs Gauss–Seidel sweeps at ``damping``.

    ``stats`` gets the counts of :mod:`abff_vtk.fitting.engine`; at most
    ``max_attempts`` coefficient changes are applied, and ``stop_sel[0]`` is
    the coefficient of the first change not applied because of that limit.
    ``resting`` (in and out) marks coefficients the guard held earlier in the
    cycle; ``regions`` holds the numbers of sign regions ``f > 0`` and
    ``f <= 0`` on the guard grid at the start (in) and after the round (out);
    ``grid`` is ``f`` on the guard grid when ``ready[0]`` (in and out), and
    ``at_reference`` says the regions at the start are the reference ones.
    ``outcome`` (in and out): ``[0]`` the projected error of ``coef``
    (:func:`projected_error`) when known, else ``-1``; out, ``[1]`` the
    line-search scale of the step taken (0: none), ``[2]`` 1 if the exact
    step was taken, ``[3]`` 1 if no guard sample changed sign.
    """
    origin_x, origin_y, hx, hy, monomial = frame
    ncoef = m * n
    w = 2 * order - 1
    centre = (order - 1) * w + order - 1
    normal = np.zeros((ncoef, w * w))
    rhs = np.zeros(ncoef)
    before = _normal_equations(n, order, fy0, fx0, by, bx, dby, dbx, fval, gxv, gyv,
                               geometric, floor, normal, rhs)  # fmt: skip
    # coefficients whose change the guard refused (here or earlier in the cycle) stay put
    held = frozen | resting
    active = np.empty(ncoef, dtype=np.int64)
    count = 0
    for j in range(ncoef):
        if normal[j, centre] > 0.0 and not held[j]:
            active[count] = j
            count += 1
    npts = fy0.shape[0]
    dfv = np.empty(npts)
    dgxv = np.empty(npts)
    dgyv = np.empty(npts)
    per = samples.shape[0] - 1
    iy, ly = sample_rows(m, order, per)
    ix, lx = sample_rows(n, order, per)
    patch_cap = (order * per + 1) ** 2
    pbefore = np.empty(patch_cap)
    pafter = np.empty(patch_cap)
    pstack = np.empty(patch_cap, dtype=np.int64)
    plabel = np.empty(patch_cap, dtype=np.int8)
    start = coef.copy()
    whole = True  # the last attempt went in as one step that kept the sign regions
    delta = np.zeros(ncoef)  # the model step, relative to ``start``
    base_accepted, base_modified = stats[ACCEPTED], stats[MODIFIED]
    exact = exact_damping > 0.0
    lam = exact_damping if exact else damping
    taken = 0.0
    quiet = True  # no guard sample changed sign
    trial = np.empty(ncoef)
    full = np.empty(ncoef)
    before_distance = outcome[0]
    if exact and before_distance < 0.0:
        before_distance = projected_error(start, m, n, order, px, py, fval, gxv, gyv, fval, gxv,
                                          gyv, 0.0, origin_x, origin_y, hx, hy, monomial,
                                          floor)  # fmt: skip
    after_distance = before_distance
    for attempt in range(GUARD_PASSES + 1):
        if exact:
            _exact_start(start, ref_sign, m, n, order, normal, rhs, lam, active, count, held,
                         delta)  # fmt: skip
        _gauss_seidel(start, ref_sign, m, n, order, normal, rhs, lam, modify, active, count, held,
                      delta, max_sweeps, tolerance, relaxation)  # fmt: skip
        point_jet(delta, n, order, fy0, fx0, by, bx, dby, dbx, dfv, dgxv, dgyv)
        if exact:
            # the ratio of the objective's decrease to the model's: far from 1,
            # the model is no guide to large steps, so this round only sweeps
            _model_gradient(m, n, order, normal, rhs, lam, delta, full)
            predicted = 0.0
            for j in range(ncoef):
                predicted -= (rhs[j] + full[j]) * delta[j]  # twice the model's decrease
            actual = before - _objective(fval, gxv, gyv, dfv, dgxv, dgyv, 1.0, geometric, floor)
            if actual < MIN_AGREEMENT * predicted:
                exact = False
                lam = damping
                delta[:] = 0.0
                continue
        # the objective is not linear in the coefficients: halve until it falls
        scale = 1.0
        found = False
        for _ in range(LINE_SEARCH):
            if exact:
                # judged by the distance along the gradient, which a steep
                # gradient at the points cannot fool (an exact step finds such
                # gradients; the sweeps are too short to)
                for j in range(ncoef):
                    trial[j] = start[j] + scale * delta[j]
                after_distance = projected_error(trial, m, n, order, px, py, fval, gxv, gyv, dfv,
                                                 dgxv, dgyv, scale, origin_x, origin_y, hx, hy,
                                                 monomial, floor)  # fmt: skip
                found = after_distance < before_distance
            else:
                found = _objective(fval, gxv, gyv, dfv, dgxv, dgyv, scale, geometric, floor) < before
            if found:
                break
            scale *= 0.5
        if not found:
            after_distance = before_distance
            if exact:  # the exact step does not help: this round only sweeps
                exact = False
                lam = damping
                delta[:] = 0.0
                continue
            coef[:] = start  # no step helps: the round changes nothing
            stats[ACCEPTED], stats[MODIFIED] = base_accepted, base_modified
            taken = 0.0
            break
        taken = scale
        refused, stopped, at_once, flipped = _apply(
            coef, start, delta, scale, active, count, held, guard, grid, ready, regions,
            m, n, order, samples, iy, ly, ix, lx, pbefore, pafter, pstack, plabel, stats,
            max_attempts, stop_sel, at_reference,
        )  # fmt: skip
        quiet = quiet and not flipped
        whole = at_once
        if stopped or refused == 0 or attempt >= GUARD_PASSES - 1:
            break
        # the guard held some coefficients: start over and solve the model around them
        coef[:] = start
        ready[0] = False
        stats[ACCEPTED], stats[MODIFIED] = base_accepted, base_modified
        delta[:] = 0.0  # from zero, every model step is a descent direction
    resting |= held & ~frozen
    point_jet(coef, n, order, fy0, fx0, by, bx, dby, dbx, fval, gxv, gyv)
    if exact and not whole and taken > 0.0:
        # went in coefficient by coefficient: measure what went in
        after_distance = projected_error(coef, m, n, order, px, py, fval, gxv, gyv, fval, gxv,
                                         gyv, 0.0, origin_x, origin_y, hx, hy, monomial,
                                         floor)  # fmt: skip
    if (
        after_distance >= before_distance
        if exact
        else _objective(fval, gxv, gyv, fval, gxv, gyv, 0.0, geometric, floor) >= before
    ) and taken > 0.0:
        # what the guard let through no longer helps: undo the round
        coef[:] = start
        ready[0] = False
        taken = 0.0
        after_distance = before_distance
        stats[DISCARDED] += stats[ACCEPTED] - base_accepted + stats[MODIFIED] - base_modified
        stats[ACCEPTED], stats[MODIFIED] = base_accepted, base_modified
        point_jet(coef, n, order, fy0, fx0, by, bx, dby, dbx, fval, gxv, gyv)
    # every coefficient counts once: changed, set to zero, or refused (held or undone)
    stats[ATTEMPTED] = stats[ACCEPTED] + stats[MODIFIED] + stats[DISCARDED]
    changed = np.any(coef != start)
    if not whole and changed:
        # changed coefficient by coefficient: count the sign regions of the result
        if not ready[0]:
            grid[:] = sample_grid(coef, m, n, order, samples, iy, ly, ix, lx)
            ready[0] = True
        regions[0], regions[1] = grid_components(grid)
    outcome[0] = after_distance if exact else -1.0
    outcome[1] = taken
    outcome[2] = 1.0 if exact and taken > 0.0 else 0.0
    outcome[3] = 1.0 if quiet or not changed else 0.0


@njit(cache=True)
def _apply(coef, start, delta, scale, active, count, held, guard, grid, ready, regions, m, n,
           order, samples, iy, ly, ix, lx, pbefore, pafter, pstack, plabel, stats, max_attempts,
           stop_sel, at_reference):  # fmt: skip
    """Apply ``start + scale * delta`` under the topology guard.

    First as one step, kept if the sign regions of the guard grid are still
    ``regions``; else one coefficient at a time, a change the guard refuses
    dropped and its coefficient held.  ``grid`` holds ``f`` on the guard grid once
    ``ready[0]``.  Returns ``(refused, stopped, at_once, flipped)``; ``flipped``:
    some guard sample may have changed sign.
    """
    refused = 0
    if guard and max_attempts >= stats[TRIED] + count:
        # the whole step at once, if the sign components of the guard grid stay the same
        trial = coef.copy()
        for q in range(count):
            j = active[q]
            if not held[j]:
                trial[j] = start[j] + scale * delta[j]
        after = sample_grid(trial, m, n, order, samples, iy, ly, ix, lx)
        if not ready[0]:
            grid[:] = sample_grid(coef, m, n, order, samples, iy, ly, ix, lx)
            ready[0] = True
        # no sample changed sign: the same regions, without counting them
        same = not np.any((grid > 0.0) != (after > 0.0))
        flipped = not same
        if not same and at_reference:
            # samples changed sign one at a time without changing the regions
            same = flips_are_simple(grid, after)
        if not same:
            positive, other = grid_components(after)
            same = positive == regions[0] and other == regions[1]
        if same:
            for q in range(count):
                j = active[q]
                if held[j] or trial[j] == coef[j]:
                    continue
                stats[TRIED] += 1
                if trial[j] == 0.0 and coef[j] != 0.0:
                    stats[MODIFIED] += 1
                else:
                    stats[ACCEPTED] += 1
            coef[:] = trial
            grid[:] = after
            ready[0] = True
            return 0, False, True, flipped
    if guard and not ready[0]:
        grid[:] = sample_grid(coef, m, n, order, samples, iy, ly, ix, lx)
        ready[0] = True
    for q in range(count):
        j = active[q]
        step = start[j] + scale * delta[j] - coef[j]
        if held[j] or step == 0.0:
            continue
        if stats[TRIED] >= max_attempts:
            stop_sel[:] = -1
            stop_sel[0] = j
            return refused, True, False, True
        stats[TRIED] += 1
        if guard and _breaks_topology(grid, j, step, m, n, order, samples, iy, ly, ix, lx,
                                      pbefore, pafter, pstack, plabel):  # fmt: skip
            # refused: hold the coefficient; the next attempt solves the model around it
            stats[DISCARDED] += 1
            held[j] = True
            refused += 1
            continue
        if coef[j] + step == 0.0 and coef[j] != 0.0:
            stats[MODIFIED] += 1
        else:
            stats[ACCEPTED] += 1
        coef[j] += step
        if guard:
            _add_to_grid(grid, j, step, m, n, order, samples, iy, ly, ix, lx)
    return refused, False, False, True
