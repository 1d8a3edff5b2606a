"""The zero set of an implicit B-spline: its branches, certified from the coefficients.

On each knot cell ``f`` is one polynomial, a convex combination of the
``K x K`` coefficients acting there, so a cell whose coefficients all share a
strict sign holds no zero.  The remaining cells are split into ``2^L x 2^L``
sub-cells, and ``f`` on each sub-cell is written in Bernstein form (its control
net), which bounds it more tightly.  A sub-cell is

* *empty* when its control net has one strict sign;
* *a graph over x* when the net of ``df/dy`` has one strict sign (then each
  vertical line meets the zero set at most once, so the zero set inside is a
  set of disjoint arcs, each a graph, and no closed component fits inside);
  likewise *a graph over y*;
* *unresolved* otherwise; then the level ``L`` is raised, up to a floor.

The crossings of the zero set with sub-cell edges are the exact roots of
univariate polynomials; in a graph cell, sorting its crossings along the graph
axis and pairing them in turn gives its arcs.  Joining arcs through shared
crossings gives the connected components.  The count is *certified* when no
unresolved sub-cell is left (up to floating-point rounding of the roots); it
is *sampled* otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np
from numba import njit

from .basis import local_basis
from .spline import ImplicitBSpline

__all__ = ["ZeroSet", "zero_set"]

_EMPTY, _GRAPH_X, _GRAPH_Y, _UNRESOLVED = 0, 1, 2, 3


@dataclass(frozen=True)
class ZeroSet:
    """Connected components of ``f = 0`` inside the curve's domain.

    Attributes
    ----------
    components : tuple of numpy.ndarray
        One ordered ``(M, 2)`` polyline per component, through exact zeros of
        ``f`` on sub-cell edges (closed components are not repeated at the end).
    closed : tuple of bool
        Whether each component is a closed loop (else it ends on the domain's edge).
    certified : bool
        True when every sub-cell was resolved (see the module notes).
    level : int
        Sub-cells per knot interval are ``2**level``.
    unresolved : int
        Sub-cells left unresolved at the final level.
    """

    components: tuple[np.ndarray, ...]
    closed: tuple[bool, ...]
    certified: bool
    level: int
    unresolved: int

    @property
    def count(self) -> int:
        """Number of connected components."""
        return len(self.components)

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points of all polyline segments (chords between zeros)."""
        starts, ends = [], []
        for comp, closed in zip(self.components, self.closed, strict=True):
            if len(comp) < 2:
                starts.append(comp)
                ends.append(comp)
                continue
            nxt = np.roll(comp, -1, axis=0) if closed else comp[1:]
            starts.append(comp if closed else comp[:-1])
            ends.append(nxt)
        if not starts:
            return np.zeros((0, 2)), np.zeros((0, 2))
        return np.concatenate(starts), np.concatenate(ends)


@lru_cache(maxsize=32)
def bernstein_maps(order: int, pieces: int) -> np.ndarray:
    """``W[i, j, q]``: Bernstein coefficient q on sub-interval i of local basis j."""
    deg = order - 1
    sigma = (np.arange(order) + 0.5) / order
    bern = np.array(
        [[comb(deg, q) * s**q * (1 - s) ** (deg - q) for q in range(order)] for s in sigma]
    )
    maps = np.empty((pieces, order, order))
    for i in range(pieces):
        tau = (i + sigma) / pieces
        vals = local_basis(tau, order)  # (order nodes, K basis)
        maps[i] = np.linalg.solve(bern, vals).T  # (K basis, K bernstein)
    return maps


def _power_matrix(deg: int) -> np.ndarray:
    """``conv[q, p]``: power-basis coefficient ``p`` of the Bernstein polynomial ``q``."""
    conv = np.zeros((deg + 1, deg + 1))
    for q in range(deg + 1):
        for p in range(q, deg + 1):
            conv[q, p] = comb(deg, q) * comb(deg - q, p - q) * (-1) ** (p - q)
    return conv


@njit(cache=True, inline="always")
def _horner1(power, t):
    out = 0.0
    for c in range(power.shape[0] - 1, -1, -1):
        out = out * t + power[c]
    return out


@njit(cache=True)
def _roots_kernel(power, pos0, pos1, out, start):
    """Sign-change roots of each polynomial (rows of ``power``, ascending) in (0, 1)."""
    deg = power.shape[1] - 1
    brk = np.empty(4)
    total = 0
    for e in range(power.shape[0]):
        start[e] = total
        c = power[e]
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
        prev_pos = pos0[e]
        for i in range(1, nb):
            cur_pos = pos1[e] if i == nb - 1 else _horner1(c, brk[i]) >= 0.0
            if cur_pos != prev_pos:
                lo, hi = brk[i - 1], brk[i]
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if (_horner1(c, mid) >= 0.0) == prev_pos:
                        lo = mid
                    else:
                        hi = mid
                out[total] = 0.5 * (lo + hi)
                total += 1
            prev_pos = cur_pos
    start[power.shape[0]] = total
    return total


def _edge_roots(coefs: np.ndarray, pos0: np.ndarray, pos1: np.ndarray):
    """Roots in (0, 1) of Bernstein polynomials (rows of ``coefs``), robustly.

    Each polynomial is split at its critical points into monotone pieces; a
    piece holds a root exactly when its end values differ in sign, and the
    root is found by bisection.  ``pos0`` / ``pos1`` give the signs
    (``f >= 0``) at the two ends, taken from one shared value per vertex, so
    neighbouring edges agree.  A tangential (double) root is not a crossing
    and is not reported.

    Returns the roots (sorted by edge, then position) and ``start`` with the
    roots of edge ``e`` at ``roots[start[e]:start[e + 1]]``.
    """
    power = np.ascontiguousarray(coefs @ _power_matrix(coefs.shape[1] - 1))
    out = np.empty(power.shape[0] * (power.shape[1] - 1))
    start = np.empty(power.shape[0] + 1, dtype=np.int64)
    total = _roots_kernel(power, np.ascontiguousarray(pos0, dtype=np.bool_),
                          np.ascontiguousarray(pos1, dtype=np.bool_), out, start)  # fmt: skip
    return out[:total], start


def zero_set(curve: ImplicitBSpline, *, min_level: int = 2, max_level: int = 7) -> ZeroSet:
    """Components of the zero set of ``curve`` in its domain, certified where possible.

    Parameters
    ----------
    curve : ImplicitBSpline
    min_level, max_level : int
        Each knot cell that may hold a zero is split into ``2**level`` sub-cells
        per side; a cell's level is raised from ``min_level`` while it has
        unresolved sub-cells, up to ``max_level`` (so the floor is a sub-cell of
        ``2**-max_level`` knot intervals).

    Notes
    -----
    Crossings on knot-cell edges are roots of one polynomial per edge, shared by
    the two cells whatever their levels, so cells refined to different levels
    join exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> two = lambda x, y: ((x - 0.3)**2 + y**2 - 0.04) * ((x + 0.3)**2 + y**2 - 0.04)
    >>> curve = ImplicitBSpline.from_function(two, order=4, size=(20, 20),
    ...                                       domain=(-1, 1, -1, 1))
    >>> zs = zero_set(curve)
    >>> zs.count, zs.certified
    (2, True)
    """
    k = curve.order
    m, n = curve.shape
    cy, cx = m - k + 1, n - k + 1
    coef = curve.coefficients
    offs = np.arange(k)
    blocks = coef[
        np.arange(cy)[:, None, None, None] + offs[None, None, :, None],
        np.arange(cx)[None, :, None, None] + offs[None, None, None, :],
    ]  # (cy, cx, K, K) B-spline coefficients acting on each knot cell
    undecided = ~(np.all(blocks > 0, axis=(2, 3)) | np.all(blocks < 0, axis=(2, 3)))
    ci, cj = np.nonzero(undecided)
    top_level = min_level
    if ci.size == 0:
        return ZeroSet((), (), True, top_level, 0)
    x0, _, y0, _ = curve.domain
    hx, hy = curve.spacing
    # --- knot-edge crossings, shared by the cells on both sides
    net0 = np.einsum(
        "ap,uab,bq->upq", bernstein_maps(k, 1)[0], blocks[ci, cj], bernstein_maps(k, 1)[0]
    )
    kv = (_knot_values(n, k) @ (_knot_values(m, k) @ coef).T).T >= 0  # f at knot vertices
    h_id = np.concatenate([ci * cx + cj, (ci + 1) * cx + cj])
    h_poly = np.concatenate([net0[:, 0, :], net0[:, -1, :]])
    h_u, h_first = np.unique(h_id, return_index=True)
    hr, hc = np.divmod(h_u, cx)
    h_root, h_start = _edge_roots(h_poly[h_first], kv[hr, hc], kv[hr, hc + 1])
    v_id = np.concatenate([ci * (cx + 1) + cj, ci * (cx + 1) + cj + 1])
    v_poly = np.concatenate([net0[:, :, 0], net0[:, :, -1]])
    v_u, v_first = np.unique(v_id, return_index=True)
    vr, vc = np.divmod(v_u, cx + 1)
    v_root, v_start = _edge_roots(v_poly[v_first], kv[vr, vc], kv[vr + 1, vc])
    h_edge = np.repeat(np.arange(h_u.size), np.diff(h_start))
    v_edge = np.repeat(np.arange(v_u.size), np.diff(v_start))
    # sorted keys "edge index + parameter"; a parameter within 1e-9 of 1 is
    # pulled back so that the sum does not round up to the next edge's index
    h_root = np.minimum(h_root, 1.0 - 1e-9)
    v_root = np.minimum(v_root, 1.0 - 1e-9)
    h_key = h_edge + h_root
    v_key = v_edge + v_root
    nodes = [
        np.c_[x0 + (hc[h_edge] + h_root) * hx, y0 + hr[h_edge] * hy],
        np.c_[x0 + vc[v_edge] * hx, y0 + (vr[v_edge] + v_root) * hy],
    ]
    v_offset = h_root.size
    total = h_root.size + v_root.size
    knot_v0 = np.concatenate([kv[hr, hc], kv[vr, vc]])  # sign at each knot edge's start

    def knot_sign(kind_v, edge, t):
        """Sign (f >= 0) on knot edge ``edge`` at parameter ``t``."""
        key, start = (v_key, v_start) if kind_v else (h_key, h_start)
        before = np.searchsorted(key, edge + t, side="left") - start[edge]
        first = knot_v0[edge + (h_u.size if kind_v else 0)]
        return first ^ (before % 2 == 1)

    def knot_range(kind_v, edge, a, b):
        key, off = (v_key, v_offset) if kind_v else (h_key, 0)
        return off + np.searchsorted(key, edge + a), off + np.searchsorted(key, edge + b)

    cell_h = np.searchsorted(h_u, np.stack([ci * cx + cj, (ci + 1) * cx + cj]))  # bottom, top
    cell_v = np.searchsorted(
        v_u, np.stack([ci * (cx + 1) + cj, ci * (cx + 1) + cj + 1])
    )  # left, right
    # --- refine every undecided knot cell until resolved or at the floor
    level = np.full(ci.size, min_level)
    pending = np.arange(ci.size)
    all_ranges, all_axis = [], []
    unresolved_total = 0
    while pending.size:
        lv = int(level[pending[0]])
        group = pending[level[pending] == lv]
        rest = pending[level[pending] != lv]
        pieces = 1 << lv
        maps = bernstein_maps(k, pieces)
        nets = np.einsum(
            "yap,uab,xbq->uyxpq", maps, blocks[ci[group], cj[group]], maps, optimize=True
        )
        vs = _consistent_corners(nets, group, cell_h, cell_v, knot_sign)
        kind = _classify(nets)
        bad = np.any(kind == _UNRESOLVED, axis=(1, 2))
        if lv < max_level and np.any(bad):
            level[group[bad]] = lv + 1
            pending = np.concatenate([rest, group[bad]])
            group, nets, kind, vs = group[~bad], nets[~bad], kind[~bad], vs[~bad]
        else:
            pending = rest
            unresolved_total += int(np.sum(kind == _UNRESOLVED))
        top_level = max(top_level, lv)
        if group.size == 0:
            continue
        ranges, axis, extra = _cell_ranges(
            group, nets, kind, vs, pieces, total, cell_h, cell_v, knot_range,
            x0 + cj[group] * hx, y0 + ci[group] * hy, hx / pieces, hy / pieces,
        )  # fmt: skip
        nodes.append(extra)
        total += extra.shape[0]
        all_ranges.append(ranges)
        all_axis.append(axis)
    xy = np.concatenate(nodes)
    if xy.shape[0] == 0 or not all_ranges:
        return ZeroSet((), (), unresolved_total == 0, top_level, unresolved_total)
    adjacency, labels = _pair_and_join(xy, np.concatenate(all_ranges), np.concatenate(all_axis))
    comps, closed = _walk_components(xy, adjacency, labels)
    comps, closed = _merge_touching(comps, closed, 1e-9 * max(hx, hy))
    return ZeroSet(tuple(comps), tuple(closed), unresolved_total == 0, top_level, unresolved_total)


def _merge_touching(comps, closed, tol):
    """Join open components whose ends touch another component (within ``tol``).

    An exact zero of ``f`` on a vertex or along an edge can leave a crossing
    counted on one side of the vertex only, which splits a branch into pieces
    that meet at one point (or leaves a lone node there).  Pieces that touch are
    one branch.
    """
    open_ids = [i for i, c in enumerate(closed) if not c]
    if len(comps) < 2 or not open_ids:
        return comps, closed
    from scipy.spatial import cKDTree

    owner = np.concatenate([np.full(len(c), i) for i, c in enumerate(comps)])
    tree = cKDTree(np.concatenate(comps))
    parent = list(range(len(comps)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i in open_ids:
        for end in (comps[i][0], comps[i][-1]):
            for j in owner[tree.query_ball_point(end, tol)]:
                if j != i:
                    parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(comps)):
        groups.setdefault(find(i), []).append(i)
    if len(groups) == len(comps):
        return comps, closed
    merged, flags = [], []
    for members in groups.values():
        merged.append(np.concatenate([comps[i] for i in members]))
        # a piece that closes up through the touching point is a closed loop
        flags.append(
            all(closed[i] for i in members)
            if len(members) == 1
            else len(members) > 1 and _ends_meet(comps, members, tol)
        )
    return merged, flags


def _ends_meet(comps, members, tol) -> bool:
    """Whether the open ends of the pieces pair up (the joined branch is a loop)."""
    ends = np.array([e for i in members for e in (comps[i][0], comps[i][-1])])
    from scipy.spatial import cKDTree

    pairs = cKDTree(ends).query_pairs(tol)
    return len(pairs) * 2 >= len(ends)


@lru_cache(maxsize=32)
def _knot_values(count: int, order: int) -> np.ndarray:
    """``A[v, t] = N_t`` at the ``v``-th knot of the domain (uniform knots)."""
    intervals = count - order + 1
    a = np.zeros((intervals + 1, count))
    a[:intervals, :] = 0.0
    first = local_basis(0.0, order)
    last = local_basis(1.0, order)
    for v in range(intervals):
        a[v, v : v + order] = first
    a[intervals, intervals - 1 : intervals - 1 + order] = last
    a.setflags(write=False)
    return a


def _classify(nets: np.ndarray) -> np.ndarray:
    """Kind of every sub-cell from its control net: (U, S, S, K, K) -> (U, S, S)."""
    empty = np.all(nets > 0, axis=(-2, -1)) | np.all(nets < 0, axis=(-2, -1))
    dy = nets[..., 1:, :] - nets[..., :-1, :]
    dx = nets[..., :, 1:] - nets[..., :, :-1]
    graph_x = np.all(dy > 0, axis=(-2, -1)) | np.all(dy < 0, axis=(-2, -1))
    graph_y = np.all(dx > 0, axis=(-2, -1)) | np.all(dx < 0, axis=(-2, -1))
    return np.where(
        empty, _EMPTY, np.where(graph_x, _GRAPH_X, np.where(graph_y, _GRAPH_Y, _UNRESOLVED))
    )


def _consistent_corners(nets, group, cell_h, cell_v, knot_sign) -> np.ndarray:
    """Give every sub-grid vertex one value, written into the nets of all its cells.

    The corner coefficient of a Bernstein net is the value of ``f`` at that
    corner, but the four cells around a vertex compute it with different
    rounding.  Near an exact zero those copies can disagree in sign, which
    would leave a crossing on one side of a vertex and none on the other.  So
    an inner vertex takes the value computed by the cell above and right of it,
    and a vertex on a knot-cell edge takes the sign the knot edge's own roots
    give it (its value is nudged to that sign if needed).  Returns the signs
    ``f >= 0`` of all ``(S + 1) x (S + 1)`` vertices of each cell.
    """
    g, S = nets.shape[0], nets.shape[1]
    val = np.empty((g, S + 1, S + 1))
    val[:, :S, :S] = nets[:, :, :, 0, 0]
    val[:, S, :S] = nets[:, S - 1, :, -1, 0]
    val[:, :S, S] = nets[:, :, S - 1, 0, -1]
    val[:, S, S] = nets[:, S - 1, S - 1, -1, -1]
    t = np.arange(S + 1) / S
    want = np.empty((g, S + 1, S + 1), dtype=bool)
    want[:, 1:S, 1:S] = val[:, 1:S, 1:S] >= 0
    for row, r in ((0, 0), (1, S)):
        want[:, r, :] = knot_sign(False, cell_h[row, group][:, None], t[None, :])
    for row, c in ((0, 0), (1, S)):
        want[:, :, c] = knot_sign(True, cell_v[row, group][:, None], t[None, :])
    val = np.where(want & (val < 0), 0.0, val)
    val = np.where(~want & (val >= 0), -np.finfo(float).tiny, val)
    nets[:, :, :, 0, 0] = val[:, :S, :S]
    nets[:, :, :, 0, -1] = val[:, :S, 1:]
    nets[:, :, :, -1, 0] = val[:, 1:, :S]
    nets[:, :, :, -1, -1] = val[:, 1:, 1:]
    return want


def _cell_ranges(
    group, nets, kind, vs, pieces, offset, cell_h, cell_v, knot_range, cx0, cy0, wx, wy
):
    """Crossings on the inner sub-edges of a group of knot cells, and node ranges per sub-cell."""
    g = group.size
    S = pieces
    # inner horizontal sub-edges (r = 1..S-1, column j) and vertical (row i, c = 1..S-1)
    hpoly = nets[:, 1:S, :, 0, :].reshape(-1, nets.shape[-1])
    h0 = vs[:, 1:S, 0:S].reshape(-1)
    h1 = vs[:, 1:S, 1 : S + 1].reshape(-1)
    vpoly = nets[:, :, 1:S, :, 0].reshape(-1, nets.shape[-1])
    v0 = vs[:, 0:S, 1:S].reshape(-1)
    v1 = vs[:, 1 : S + 1, 1:S].reshape(-1)
    hroot, hstart = _edge_roots(hpoly, h0, h1) if hpoly.size else (np.zeros(0), np.zeros(1, int))
    vroot, vstart = _edge_roots(vpoly, v0, v1) if vpoly.size else (np.zeros(0), np.zeros(1, int))
    he = np.repeat(np.arange(hstart.size - 1), np.diff(hstart))
    ve = np.repeat(np.arange(vstart.size - 1), np.diff(vstart))
    hu, hr, hj = np.unravel_index(he, (g, S - 1, S))
    vu, vi, vc = np.unravel_index(ve, (g, S, S - 1))
    extra = np.concatenate([
        np.c_[cx0[hu] + (hj + hroot) * wx, cy0[hu] + (hr + 1) * wy],
        np.c_[cx0[vu] + (vc + 1) * wx, cy0[vu] + (vi + vroot) * wy],
    ])  # fmt: skip
    h_off = offset
    v_off = offset + hroot.size
    # node ranges of the four edges of every sub-cell (g, S, S, 8)
    ii, jj = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    ranges = np.empty((g, S, S, 8), dtype=np.int64)
    uu = np.arange(g)[:, None, None]

    def inner_h(r):  # r in 1..S-1
        idx = (uu * (S - 1) + (r - 1)) * S + jj
        return h_off + hstart[idx], h_off + hstart[idx + 1]

    def inner_v(c):  # c in 1..S-1
        idx = (uu * S + ii) * (S - 1) + (c - 1)
        return v_off + vstart[idx], v_off + vstart[idx + 1]

    for slot, r in ((0, ii), (1, ii + 1)):  # bottom, top
        rr = np.clip(r, 1, S - 1)
        a_in, b_in = inner_h(rr)
        edge = cell_h[slot, group][:, None, None]
        a_kn, b_kn = knot_range(False, edge, jj / S, (jj + 1) / S)
        on_knot = (r == 0) | (r == S)
        ranges[..., 2 * slot] = np.where(on_knot, a_kn, a_in)
        ranges[..., 2 * slot + 1] = np.where(on_knot, b_kn, b_in)
    for slot, c in ((0, jj), (1, jj + 1)):  # left, right
        cc = np.clip(c, 1, S - 1)
        a_in, b_in = inner_v(cc)
        edge = cell_v[slot, group][:, None, None]
        a_kn, b_kn = knot_range(True, edge, ii / S, (ii + 1) / S)
        on_knot = (c == 0) | (c == S)
        ranges[..., 4 + 2 * slot] = np.where(on_knot, a_kn, a_in)
        ranges[..., 4 + 2 * slot + 1] = np.where(on_knot, b_kn, b_in)
    active = kind != _EMPTY
    axis = (kind == _GRAPH_Y).astype(np.int64)
    return ranges[active], axis[active], extra


@njit(cache=True)
def _pair_and_join(xy, ranges, key_axis):
    """Pair each cell's crossings along its graph axis; union-find the arcs.

    Returns the adjacency (two slots per node, -1 when unused) and a component
    label per node.
    """
    count = xy.shape[0]
    parent = np.arange(count)
    adjacency = np.full((count, 2), -1, dtype=np.int64)
    ids = np.empty(64, dtype=np.int64)
    for c in range(ranges.shape[0]):
        total = 0
        for e in range(4):
            for i in range(ranges[c, 2 * e], ranges[c, 2 * e + 1]):
                if total == ids.size:
                    bigger = np.empty(2 * ids.size, dtype=np.int64)
                    bigger[:total] = ids[:total]
                    ids = bigger
                ids[total] = i
                total += 1
        if total < 2:
            continue
        axis = key_axis[c]
        keys = np.empty(total)
        for i in range(total):
            keys[i] = xy[ids[i], axis]
        order = np.argsort(keys, kind="mergesort")
        for i in range(0, total - 1, 2):
            a, b = ids[order[i]], ids[order[i + 1]]
            slot = 0 if adjacency[a, 0] < 0 else 1
            adjacency[a, slot] = b
            slot = 0 if adjacency[b, 0] < 0 else 1
            adjacency[b, slot] = a
            ra, rb = a, b
            while parent[ra] != ra:
                parent[ra] = parent[parent[ra]]
                ra = parent[ra]
            while parent[rb] != rb:
                parent[rb] = parent[parent[rb]]
                rb = parent[rb]
            if ra != rb:
                parent[ra] = rb
    labels = np.empty(count, dtype=np.int64)
    for i in range(count):
        r = i
        while parent[r] != r:
            r = parent[r]
        labels[i] = r
    return adjacency, labels


@njit(cache=True)
def _walk(adjacency, labels, start, seen, path):
    """Follow the chain from ``start``; returns its length in ``path``."""
    length = 0
    prev, cur = -1, start
    while True:
        seen[cur] = True
        path[length] = cur
        length += 1
        nxt = -1
        for slot in range(2):
            j = adjacency[cur, slot]
            if j >= 0 and j != prev and not seen[j]:
                nxt = j
                break
        if nxt < 0:
            return length
        prev, cur = cur, nxt


def _walk_components(xy, adjacency, labels):
    comps, closed = [], []
    seen = np.zeros(len(xy), dtype=np.bool_)
    path = np.empty(len(xy), dtype=np.int64)
    degree = np.sum(adjacency >= 0, axis=1)
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    for members in np.split(order, bounds):
        ends = members[degree[members] < 2]
        start = ends[0] if ends.size else members[0]
        length = _walk(adjacency, labels, start, seen, path)
        chain = path[:length].copy()
        rest = members[~seen[members]]  # nodes off the walk (from rounding)
        seen[rest] = True
        comps.append(xy[np.concatenate([chain, rest])])
        closed.append(ends.size == 0)
    return comps, closed
