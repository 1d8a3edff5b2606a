"""Crossings of the zero set with cell edges: edge polynomials, brackets, bisection, points.

The restriction of ``f`` to a knot edge or a sub-cell edge is a univariate
polynomial; its sign-change roots in ``(0, 1)`` are bracketed between its
critical points (:func:`_brackets`) and each is found by its own 60-step
bisection (:func:`_bisect`), batched as rows of a task table.  Knot-edge
crossings are shared by the cells on both sides (:func:`_knot_edges`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .fused import fma as _fma

# columns of a bisection task (one sign change of one edge polynomial): the
# bracket, the sign at its low end, where the root lands (point = BASE + (OFF +
# t) * STEP along AXIS, FIX across it) and the power coefficients from COEF on
_LO, _HI, _POS, _AXIS, _BASE, _OFF, _STEP, _FIX, _COEF = range(9)


@njit(cache=True)
def _grow(buf, used, extra):
    """``buf`` (2-D) with room for ``extra`` more rows after its first ``used`` (doubled if full)."""
    if used + extra <= buf.shape[0]:
        return buf
    bigger = np.empty((max(2 * buf.shape[0], used + extra), buf.shape[1]), dtype=buf.dtype)
    zero = np.int64(0)
    _copy_rows(buf, zero, used, bigger, zero)
    return bigger


@njit(cache=True)
def _copy_rows(src, first, last, dst, to):
    """``dst[to:to + last - first] = src[first:last]`` (row by row: cheap to compile)."""
    for r in range(last - first):
        for c in range(src.shape[1]):
            dst[to + r, c] = src[first + r, c]


# --- edge polynomials: roots of univariate Bernstein polynomials on (0, 1)
@njit(cache=True, inline="always")
def _clear_of_zero(values, positive):
    """Whether all ``values`` have the sign ``positive`` by a margin rounding cannot cross.

    The margin is ``1e-12`` of their absolute sum, far above the rounding of
    the power conversion and Horner evaluations that would follow (at most
    about ``1.2e-14`` of it): a Bernstein polynomial with such coefficients
    evaluates to that strict sign everywhere on ``[0, 1]``, so it has no
    crossing (:func:`_brackets` would find none).
    """
    size, lo, hi = 0.0, np.inf, -np.inf
    for v in values:
        size += abs(v)
        lo = min(lo, v)
        hi = max(hi, v)
    if not 1e-280 < size < 1e300:  # keep clear of underflow and overflow
        return False
    return lo > 1e-12 * size if positive else hi < -1e-12 * size


@njit(cache=True, inline="always")
def _to_power(bern, conv, power):
    """Power-basis coefficients (ascending) of one Bernstein polynomial."""
    for p in range(bern.shape[0]):
        acc = 0.0
        for q in range(bern.shape[0]):
            acc = _fma(bern[q], conv[q, p], acc)
        power[p] = acc


@njit(cache=True, inline="always")
def _horner1(power, t):
    out = 0.0
    for c in range(power.shape[0] - 1, -1, -1):
        out = out * t + power[c]
    return out


@njit(cache=True)
def _brackets(c, pos0, pos1, brk, tasks, count):
    """Brackets of the sign-change roots in (0, 1) of one polynomial (``c`` ascending).

    The polynomial is split at its critical points into monotone pieces; a
    piece holds a root exactly when its end values differ in sign (the root is
    then found by bisection, :func:`_bisect`).  ``pos0`` / ``pos1`` give the
    signs (``f >= 0``) at the two ends, taken from one shared value per
    vertex, so neighbouring edges agree.  A tangential (double) root is not a
    crossing and is not reported.  Fills task rows from ``count`` in order
    (bracket, sign, coefficients; ``tasks`` must have room for ``deg`` rows);
    returns the new count.
    """
    deg = c.shape[0] - 1
    # critical points: roots of the derivative (degree <= 2) inside (0, 1)
    nb = 1
    brk[0] = 0.0
    d0 = c[1] if deg >= 1 else 0.0
    d1 = 2.0 * c[2] if deg >= 2 else 0.0
    d2 = 3.0 * c[3] if deg >= 3 else 0.0
    scale = abs(d0) + abs(d1) + abs(d2)
    if scale > 0.0:
        if abs(d2) > 1e-12 * scale:
            disc = d1 * d1 - 4.0 * d2 * d0
            if disc >= 0.0:
                sq = np.sqrt(disc)
                qq = -0.5 * (d1 + (sq if d1 >= 0.0 else -sq))
                for r in (qq / d2, d0 / qq if qq != 0.0 else -1.0):
                    if 0.0 < r < 1.0:
                        brk[nb] = r
                        nb += 1
        elif abs(d1) > 1e-14 * scale:
            r = -d0 / d1
            if 0.0 < r < 1.0:
                brk[nb] = r
                nb += 1
    brk[nb] = 1.0
    nb += 1
    if nb == 4 and brk[1] > brk[2]:
        brk[1], brk[2] = brk[2], brk[1]
    prev_pos = pos0
    for i in range(1, nb):
        cur_pos = pos1 if i == nb - 1 else _horner1(c, brk[i]) >= 0.0
        if cur_pos != prev_pos:
            tasks[count, _LO], tasks[count, _HI], tasks[count, _POS] = brk[i - 1], brk[i], prev_pos
            for d in range(deg + 1):
                tasks[count, _COEF + d] = c[d]
            count += 1
        prev_pos = cur_pos
    return count


@njit(cache=True)
def _edge_tasks(bern, conv, pos0, pos1, power, brk, tasks, count, geometry):
    """Bisection tasks for the crossings of one edge (Bernstein coefficients ``bern``).

    ``geometry`` (axis, base, offset, step, fixed) places the roots; returns
    ``tasks`` (grown if needed) and the new count.
    """
    if count + bern.shape[0] - 1 > tasks.shape[0]:
        tasks = _grow(tasks, count, bern.shape[0] - 1)
    _to_power(bern, conv, power)
    end = _brackets(power, pos0, pos1, brk, tasks, count)
    for t in range(count, end):
        tasks[t, _AXIS], tasks[t, _BASE], tasks[t, _OFF], tasks[t, _STEP], tasks[t, _FIX] = geometry
    return tasks, end


@njit(cache=True)
def _bisect(tasks):
    """The root of every task: 60 bisection steps, the tasks interleaved.

    Each task steps exactly as a lone bisection would (``mid = (lo + hi) / 2``,
    Horner's rule at ``mid``), so the roots do not depend on the batching.
    """
    n, deg = tasks.shape[0], tasks.shape[1] - _COEF - 1
    lo, hi = tasks[:, _LO].copy(), tasks[:, _HI].copy()
    pos = tasks[:, _POS] > 0.0
    coef = np.zeros((4, n))
    for d in range(deg + 1):
        for t in range(n):
            coef[d, t] = tasks[t, _COEF + d]
    c0, c1, c2, c3 = coef[0], coef[1], coef[2], coef[3]
    for _ in range(60):
        for t in range(n):
            mid = 0.5 * (lo[t] + hi[t])
            if deg == 3:
                val = (((0.0 * mid + c3[t]) * mid + c2[t]) * mid + c1[t]) * mid + c0[t]
            else:
                val = ((0.0 * mid + c2[t]) * mid + c1[t]) * mid + c0[t]
            keep = (val >= 0.0) == pos[t]
            lo[t] = mid if keep else lo[t]
            hi[t] = hi[t] if keep else mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def _task_points(h_xy, v_xy, tasks, roots):
    """All crossings: on horizontal and on vertical knot edges, then of every task."""
    nh, nv, zero = h_xy.shape[0], v_xy.shape[0], np.int64(0)
    xy = np.empty((nh + nv + roots.size, 2))
    _copy_rows(h_xy, zero, nh, xy, zero)
    _copy_rows(v_xy, zero, nv, xy, nh)
    for t in range(roots.size):
        axis = int(tasks[t, _AXIS])
        xy[nh + nv + t, axis] = tasks[t, _BASE] + (tasks[t, _OFF] + roots[t]) * tasks[t, _STEP]
        xy[nh + nv + t, 1 - axis] = tasks[t, _FIX]
    return xy


# --- knot edges
@njit(cache=True)
def _knot_edge_id(i, j, side, vertical, cx):
    """Index of the bottom/top (``vertical`` False) or left/right edge of knot cell (i, j)."""
    if vertical:
        return i * (cx + 1) + j + side
    return (i + side) * cx + j


@njit(cache=True)
def _knot_edges(nets0, ci, cj, kv, vertical, conv, origin, spacing):
    """Crossings on the knot edges (horizontal, or ``vertical``) of the undecided cells.

    An edge shared by two undecided cells takes its polynomial from the cell
    above it (right of it, if ``vertical``).  Returns the crossing points; the
    edges as ``(keys, start, first)``: the sorted keys ``edge + t`` (``t``
    pulled back from 1 by 1e-9 so that the sum does not round up to the next
    edge), each edge's first crossing and the sign of ``f`` at each edge's
    first vertex; and the edges of every cell (``(2, U)``: bottom/top, or
    left/right).
    """
    cy, cx = kv.shape[0] - 1, kv.shape[1] - 1
    k = nets0.shape[1]
    width = cx + 1 if vertical else cx
    source = np.full((cy + 1) * width, -1, dtype=np.int64)
    for side in range(2):  # all bottom (left) sides first: the first one found wins
        for u in range(ci.size):
            e = _knot_edge_id(ci[u], cj[u], side, vertical, cx)
            if source[e] < 0:
                source[e] = 2 * u + side
    index = np.full(source.size, -1, dtype=np.int64)
    count = 0
    for e in range(source.size):
        if source[e] >= 0:
            index[e] = count
            count += 1
    cells = np.empty((2, ci.size), dtype=np.int64)
    for side in range(2):
        for u in range(ci.size):
            cells[side, u] = index[_knot_edge_id(ci[u], cj[u], side, vertical, cx)]
    tasks = np.empty((count * (k - 1), _COEF + k))
    start = np.empty(count + 1, dtype=np.int64)
    first = np.empty(count, dtype=np.bool_)
    row = np.empty(count, dtype=np.int64)
    col = np.empty(count, dtype=np.int64)
    bern, power, brk = np.empty(k), np.empty(k), np.empty(4)
    total = np.int64(0)
    for e in range(source.size):
        edge = index[e]
        if edge < 0:
            continue
        u, side = source[e] // 2, source[e] % 2
        r, c = e // width, e % width
        for a in range(k):
            bern[a] = nets0[u, a, (k - 1) * side] if vertical else nets0[u, (k - 1) * side, a]
        p0, p1 = kv[r, c], kv[r + 1, c] if vertical else kv[r, c + 1]
        row[edge], col[edge], first[edge], start[edge] = r, c, p0, total
        if not (p0 == p1 and _clear_of_zero(bern, p0)):
            _to_power(bern, conv, power)
            total = _brackets(power, p0, p1, brk, tasks, total)
    start[count] = total
    roots = _bisect(tasks[:total])
    keys = np.empty(total)
    xy = np.empty((total, 2))
    for edge in range(count):
        for s in range(start[edge], start[edge + 1]):
            t = min(roots[s], 1.0 - 1e-9)
            keys[s] = edge + t
            if vertical:
                xy[s, 0] = origin[0] + col[edge] * spacing[0]
                xy[s, 1] = origin[1] + (row[edge] + t) * spacing[1]
            else:
                xy[s, 0] = origin[0] + (col[edge] + t) * spacing[0]
                xy[s, 1] = origin[1] + row[edge] * spacing[1]
    return xy, (keys, start, first), cells


@njit(cache=True)
def _knot_positions(h_edges, v_edges, sides, pieces, out):
    """``out[side, t]``: how many knot-edge keys lie below ``edge + t / S`` on each side.

    Sides are bottom, top (horizontal knot edges), left, right (vertical);
    ``t = 0..S``.  These counts give both the sign of ``f`` at the sub-grid
    vertices on the knot cell's boundary and the crossings on each boundary
    sub-edge.
    """
    for side in range(4):
        keys = h_edges[0] if side < 2 else v_edges[0]
        edge = sides[side]
        at = np.searchsorted(keys, edge + 0 / pieces)
        out[side, 0] = at
        for t in range(1, pieces + 1):
            value = edge + t / pieces
            while at < keys.size and keys[at] < value:
                at += 1
            out[side, t] = at


# --- inner sub-cell edges
@njit(cache=True)
def _inner_crossings(nets, pieces, want, vertical, conv, corner, width, tasks, count, node0,
                     start, scratch):  # fmt: skip
    """Bisection tasks for the crossings on the inner sub-edges of one knot cell.

    Horizontal sub-edges (line ``r = 1..S-1``, column ``j``) take the bottom
    row of the net above; vertical ones (row ``i``, line ``c = 1..S-1``) the
    left column of the net to the right.  Appends the tasks from ``count``;
    ``start[e]`` receives the node (``node0`` + task) of the first crossing of
    local edge ``e``.  Returns ``tasks`` (grown if needed) and the new count.
    """
    s, k = pieces, nets.shape[2]
    bern, power, brk = scratch
    e = 0
    for a in range(s if vertical else s - 1):
        for b in range(s - 1 if vertical else s):
            i, j = (a, b + 1) if vertical else (a + 1, b)  # sub-cell above / right of the edge
            for m in range(k):
                bern[m] = nets[i, j, m, 0] if vertical else nets[i, j, 0, m]
            p0 = want[i, j]
            p1 = want[i + 1, j] if vertical else want[i, j + 1]
            start[e] = node0 + count
            e += 1
            if p0 == p1 and _clear_of_zero(bern, p0):
                continue
            if vertical:  # x = x0 + c * wx, y = y0 + (i + t) * wy
                geometry = (1.0, corner[1], float(i), width[1], corner[0] + j * width[0])
            else:  # x = x0 + (j + t) * wx, y = y0 + r * wy
                geometry = (0.0, corner[0], float(j), width[0], corner[1] + i * width[1])
            tasks, count = _edge_tasks(bern, conv, p0, p1, power, brk, tasks, count, geometry)
    start[e] = node0 + count
    return tasks, count
