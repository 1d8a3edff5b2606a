"""Knot cells and their sub-cells: Bernstein nets, clear-of-zero tests, kinds, refinement.

A knot cell whose ``K x K`` coefficients share a strict sign holds no zero
(:func:`_undecided_cells`); the others are split into ``2**L x 2**L``
sub-cells whose Bernstein nets (:func:`_sub_nets`) classify them as empty, a
graph over x or y, or unresolved (:func:`_classify`).  :func:`_refine` raises
the level of a cell while it has unresolved sub-cells, up to the floor.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .crossings import _COEF, _copy_rows, _grow, _inner_crossings, _knot_positions
from .fused import fma as _fma

_EMPTY, _GRAPH_X, _GRAPH_Y, _UNRESOLVED = 0, 1, 2, 3
_TINY = float(np.finfo(float).tiny)


@njit(cache=True)
def _undecided_cells(coef, order):
    """Row and column of every knot cell whose ``K x K`` coefficients lack one strict sign."""
    cy, cx = coef.shape[0] - order + 1, coef.shape[1] - order + 1
    ci = np.empty(cy * cx, dtype=np.int64)
    cj = np.empty(cy * cx, dtype=np.int64)
    count = 0
    for i in range(cy):
        for j in range(cx):
            pos = neg = True
            for a in range(order):
                for b in range(order):
                    pos &= coef[i + a, j + b] > 0
                    neg &= coef[i + a, j + b] < 0
            if not (pos or neg):
                ci[count], cj[count] = i, j
                count += 1
    return ci[:count], cj[:count]


@njit(cache=True)
def _knot_cell_nets(coef, ci, cj, m0):
    """Bernstein net of ``f`` on each undecided knot cell, ``(U, K, K)``.

    Each entry sums over ``(a, b)`` in row-major order, as numpy's ``einsum`` does.
    """
    k = m0.shape[0]
    nets = np.zeros((ci.size, k, k))
    for u in range(ci.size):
        for p in range(k):
            for a in range(k):
                for b in range(k):
                    term = m0[a, p] * coef[ci[u] + a, cj[u] + b]
                    for q in range(k):
                        nets[u, p, q] += term * m0[b, q]
    return nets


# --- one knot cell, refined
@njit(cache=True)
def _refine(coef, ci, cj, knot, maps, first_level, max_level, conv, origin, spacing):
    """Refine every undecided knot cell until resolved or at the floor.

    A cell with an unresolved sub-cell is split again at the next level, up to
    ``max_level``.  The crossings on inner sub-edges become bisection tasks,
    numbered as nodes after the knot-edge crossings, level by level: per
    level, all horizontal ones, then all vertical ones.  ``knot`` holds the
    knot-cell nets, the knot-vertex signs and the knot edges.  Returns the
    tasks, the node ranges (``[a, b) x 4``: bottom, top, left, right) and
    pairing axis of every non-empty sub-cell, the unresolved count and the last
    level used.
    """
    nets0, kv, h_edges, v_edges, cell_h, cell_v = knot
    k = maps.shape[2]
    offset = h_edges[0].size + v_edges[0].size
    zero = np.int64(0)
    tasks = np.empty((64, _COEF + k))
    n_tasks = zero
    ranges = np.empty((64, 8), dtype=np.int64)
    extra = np.empty((64, 3), dtype=np.int64)  # pairing axis; left / right sub-edge inner
    n_ranges = zero
    pending = np.arange(ci.size)
    unresolved_total = zero
    level = first_level
    while True:
        s = 1 << level
        level_maps = maps[level - first_level]
        tmp, nets = np.empty((s, k, k)), np.empty((s, s, k, k))
        val, want = np.empty((s + 1, s + 1)), np.empty((s + 1, s + 1), dtype=np.bool_)
        kind = np.empty((s, s), dtype=np.int64)
        at_knot = np.empty((4, s + 1), dtype=np.int64)
        h_start = np.empty(s * (s - 1) + 1, dtype=np.int64)
        v_start = np.empty(s * (s - 1) + 1, dtype=np.int64)
        scratch = (np.empty(k), np.empty(k), np.empty(4))
        v_tasks = np.empty((16, _COEF + k))
        n_v = zero
        first_row = n_ranges
        deferred = 0
        can_refine = level < max_level
        width = (spacing[0] / s, spacing[1] / s)
        for u in pending:
            i, j = ci[u], cj[u]
            sides = (cell_h[0, u], cell_h[1, u], cell_v[0, u], cell_v[1, u])
            if level == first_level and _clear_cell(coef, i, j, nets0[u], kv, h_edges[1],
                                                    v_edges[1], sides):  # fmt: skip
                continue
            _sub_nets(coef, i, j, level_maps, s, tmp, nets)
            _knot_positions(h_edges, v_edges, sides, s, at_knot)
            _consistent_corners(nets, s, h_edges, v_edges, sides, at_knot, val, want)
            unresolved = _classify(nets, s, kind, can_refine)
            if unresolved and can_refine:
                pending[deferred] = u
                deferred += 1
                continue
            unresolved_total += unresolved
            corner = (origin[0] + j * spacing[0], origin[1] + i * spacing[1])
            tasks, n_tasks = _inner_crossings(nets, s, want, np.bool_(False), conv, corner,
                                              width, tasks, n_tasks, offset, h_start, scratch)  # fmt: skip
            v_tasks, n_v = _inner_crossings(nets, s, want, np.bool_(True), conv, corner, width,
                                            v_tasks, n_v, zero, v_start, scratch)  # fmt: skip
            ranges, extra, n_ranges = _cell_ranges(
                kind, s, h_start, v_start, at_knot, h_edges[0].size, ranges, extra, n_ranges
            )
        # the vertical inner crossings of this level follow its horizontal ones
        for r in range(first_row, n_ranges):
            for slot in range(2):
                if extra[r, 1 + slot]:
                    ranges[r, 4 + 2 * slot] += offset + n_tasks
                    ranges[r, 5 + 2 * slot] += offset + n_tasks
        tasks = _grow(tasks, n_tasks, n_v)
        _copy_rows(v_tasks, zero, n_v, tasks, n_tasks)
        n_tasks += n_v
        if deferred == 0:
            break
        pending = pending[:deferred].copy()
        level += 1
    return tasks[:n_tasks], ranges[:n_ranges], extra[:n_ranges, 0].copy(), unresolved_total, level


@njit(cache=True)
def _clear_cell(coef, i, j, net0, kv, h_start, v_start, sides):
    """Whether knot cell ``(i, j)`` is empty at every level, beyond doubt.

    So when its Bernstein net has one strict sign by a margin (``1e-12`` of its
    largest coefficient) far above the rounding of its sub-division nets (about
    ``1e-14`` of it), and the knot edges around it agree: no crossings, and
    that sign at its corners.  Its sub-cells would then all be empty, with no
    crossings on their edges, so it adds nothing; it is skipped.
    """
    k = net0.shape[0]
    size = 0.0
    for a in range(k):
        for b in range(k):
            size = max(size, abs(coef[i + a, j + b]))
    if not 1e-280 < size < 1e300:
        return False
    lo, hi = np.inf, -np.inf
    for p in range(k):
        for q in range(k):
            lo = min(lo, net0[p, q])
            hi = max(hi, net0[p, q])
    positive = lo > 1e-12 * size
    if not (positive or hi < -1e-12 * size):
        return False
    if not kv[i, j] == kv[i + 1, j] == kv[i, j + 1] == kv[i + 1, j + 1] == positive:
        return False
    bottom, top, left, right = sides
    return (h_start[bottom] == h_start[bottom + 1] and h_start[top] == h_start[top + 1]
            and v_start[left] == v_start[left + 1] and v_start[right] == v_start[right + 1])  # fmt: skip


@njit(cache=True)
def _sub_nets(coef, i, j, maps, pieces, tmp, nets):
    """Bernstein nets ``(S, S, K, K)`` of the ``S x S`` sub-cells of knot cell ``(i, j)``.

    ``tmp[y, p, b] = sum_a maps[y, a, p] c[i + a, j + b]``, then
    ``nets[y, x, p, q] = sum_b tmp[y, p, b] maps[x, b, q]``, each sum a chain
    of fused multiply-adds in ascending order (the independent outputs are the
    inner loops).
    """
    k = maps.shape[1]
    tmp.fill(0.0)
    nets.fill(0.0)
    for y in range(pieces):
        for a in range(k):
            for p in range(k):
                w = maps[y, a, p]
                for b in range(k):
                    tmp[y, p, b] = _fma(w, coef[i + a, j + b], tmp[y, p, b])
    for y in range(pieces):
        for p in range(k):
            for b in range(k):
                w = tmp[y, p, b]
                for x in range(pieces):
                    for q in range(k):
                        nets[y, x, p, q] = _fma(w, maps[x, b, q], nets[y, x, p, q])


@njit(cache=True)
def _consistent_corners(nets, pieces, h_edges, v_edges, sides, at_knot, val, want):
    """Give every sub-grid vertex one value, written into the nets of all its cells.

    The corner coefficient of a Bernstein net is the value of ``f`` at that
    corner, but the four cells around a vertex compute it with different
    rounding.  Near an exact zero those copies can disagree in sign, which
    would leave a crossing on one side of a vertex and none on the other.  So
    an inner vertex takes the value computed by the cell above and right of it,
    and a vertex on a knot-cell edge takes the sign the knot edge's own roots
    give it (its value is nudged to that sign if needed; ``at_knot`` from
    :func:`_knot_positions`).  Fills ``want`` with the signs ``f >= 0`` of all
    ``(S + 1) x (S + 1)`` vertices of the cell.
    """
    s, last = pieces, nets.shape[2] - 1
    for i in range(s + 1):
        for j in range(s + 1):
            val[i, j] = nets[min(i, s - 1), min(j, s - 1), last * (i == s), last * (j == s)]
            want[i, j] = val[i, j] >= 0
    for side in range(4):  # bottom and top rows, then left and right columns
        start, first = (h_edges[1], h_edges[2]) if side < 2 else (v_edges[1], v_edges[2])
        edge, line = sides[side], s * (side % 2)
        for t in range(s + 1):
            sign = first[edge] ^ ((at_knot[side, t] - start[edge]) % 2 == 1)
            if side < 2:
                want[line, t] = sign
            else:
                want[t, line] = sign
    for i in range(s + 1):
        for j in range(s + 1):
            if want[i, j] and val[i, j] < 0:
                val[i, j] = 0.0
            elif not want[i, j] and val[i, j] >= 0:
                val[i, j] = -_TINY
    for i in range(s):
        for j in range(s):
            nets[i, j, 0, 0] = val[i, j]
            nets[i, j, 0, last] = val[i, j + 1]
            nets[i, j, last, 0] = val[i + 1, j]
            nets[i, j, last, last] = val[i + 1, j + 1]


@njit(cache=True, inline="always")
def _one_sign(nets, y, x, dp, dq):
    """Whether all ``net[p + dp, q + dq] - net[p, q]`` share one strict sign (``net = nets[y, x]``).

    With ``dp = dq = 0``: whether all entries of the net do.
    """
    k = nets.shape[2]
    pos = neg = True
    for p in range(k - dp):
        for q in range(k - dq):
            v = nets[y, x, p + dp, q + dq] - nets[y, x, p, q] if dp or dq else nets[y, x, p, q]
            pos &= v > 0
            neg &= v < 0
    return pos or neg


@njit(cache=True)
def _classify(nets, pieces, kind, stop_early):
    """Kind of every sub-cell from its control net; returns the number unresolved.

    With ``stop_early`` it stops at the first unresolved sub-cell (the cell is
    then refined and its kinds are not needed).
    """
    unresolved = 0
    for y in range(pieces):
        for x in range(pieces):
            if _one_sign(nets, y, x, 0, 0):
                kind[y, x] = _EMPTY
            elif _one_sign(nets, y, x, 1, 0):  # df/dy has one sign
                kind[y, x] = _GRAPH_X
            elif _one_sign(nets, y, x, 0, 1):
                kind[y, x] = _GRAPH_Y
            else:
                kind[y, x] = _UNRESOLVED
                unresolved += 1
                if stop_early:
                    return unresolved
    return unresolved


@njit(cache=True)
def _cell_ranges(kind, pieces, h_start, v_start, at_knot, v_offset, ranges, extra, used):
    """Node ranges of the four edges of every non-empty sub-cell of one knot cell.

    A sub-cell edge on the knot cell's boundary takes the knot edge's crossings
    in its parameter span (``at_knot``, from :func:`_knot_positions`; the
    vertical knot-edge nodes follow the ``v_offset`` horizontal ones); an inner
    one the crossings of that sub-edge (``h_start`` absolute, ``v_start``
    local).  Appends rows ``[a, b) x 4`` (bottom, top, left, right) to
    ``ranges`` and ``(axis, left inner, right inner)`` to ``extra`` from
    ``used``: the pairing axis, and which vertical ranges are local (they get
    their offset once the level's horizontal crossings are all known).
    Returns the grown buffers and the new count.
    """
    s = pieces
    ranges = _grow(ranges, used, s * s)
    extra = _grow(extra, used, s * s)
    for i in range(s):
        for j in range(s):
            if kind[i, j] == _EMPTY:
                continue
            row = ranges[used]
            if i == 0:
                row[0], row[1] = at_knot[0, j], at_knot[0, j + 1]
            else:
                row[0], row[1] = h_start[(i - 1) * s + j], h_start[(i - 1) * s + j + 1]
            if i + 1 == s:
                row[2], row[3] = at_knot[1, j], at_knot[1, j + 1]
            else:
                row[2], row[3] = h_start[i * s + j], h_start[i * s + j + 1]
            if j == 0:
                row[4], row[5] = v_offset + at_knot[2, i], v_offset + at_knot[2, i + 1]
            else:
                row[4], row[5] = v_start[i * (s - 1) + j - 1], v_start[i * (s - 1) + j]
            if j + 1 == s:
                row[6], row[7] = v_offset + at_knot[3, i], v_offset + at_knot[3, i + 1]
            else:
                row[6], row[7] = v_start[i * (s - 1) + j], v_start[i * (s - 1) + j + 1]
            extra[used, 0] = 1 if kind[i, j] == _GRAPH_Y else 0
            extra[used, 1], extra[used, 2] = j > 0, j + 1 < s
            used += 1
    return ranges, extra, used
