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
from math import comb

import numpy as np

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
        for comp, closed in zip(self.components, self.closed):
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


def bernstein_maps(order: int, pieces: int) -> np.ndarray:
    """``W[i, j, q]``: Bernstein coefficient q on sub-interval i of local basis j."""
    deg = order - 1
    sigma = (np.arange(order) + 0.5) / order
    bern = np.array([[comb(deg, q) * s**q * (1 - s) ** (deg - q) for q in range(order)] for s in sigma])
    maps = np.empty((pieces, order, order))
    for i in range(pieces):
        tau = (i + sigma) / pieces
        vals = local_basis(tau, order)  # (order nodes, K basis)
        maps[i] = np.linalg.solve(bern, vals).T  # (K basis, K bernstein)
    return maps


def _power_basis(coefs: np.ndarray) -> np.ndarray:
    """Bernstein coefficients (rows) -> ascending power-basis coefficients."""
    deg = coefs.shape[1] - 1
    conv = np.zeros((deg + 1, deg + 1))
    for q in range(deg + 1):
        for p in range(q, deg + 1):
            conv[q, p] = comb(deg, q) * comb(deg - q, p - q) * (-1) ** (p - q)
    return coefs @ conv


def _horner(power: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros_like(t)
    for c in range(power.shape[-1] - 1, -1, -1):
        out = out * t + power[..., c]
    return out


def _critical_points(power: np.ndarray) -> np.ndarray:
    """Up to two roots in (0, 1) of the derivative of each polynomial (NaN if none)."""
    deg = power.shape[1] - 1
    d = power[:, 1:] * np.arange(1, deg + 1)  # derivative, ascending
    d = np.pad(d, ((0, 0), (0, 3 - d.shape[1])))
    c, b, a = d[:, 0], d[:, 1], d[:, 2]
    out = np.full((len(power), 2), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.maximum(np.abs(a) + np.abs(b) + np.abs(c), 1e-300)
        quad = np.abs(a) > 1e-12 * scale
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        qq = -0.5 * (b + np.copysign(sq, b))
        r1 = np.where(quad, qq / a, np.where(np.abs(b) > 1e-14 * scale, -c / b, np.nan))
        r2 = np.where(quad, c / qq, np.nan)
    out[:, 0], out[:, 1] = r1, r2
    out[~((out > 0) & (out < 1))] = np.nan
    return np.sort(out, axis=1)


def _edge_roots(coefs: np.ndarray, pos0: np.ndarray, pos1: np.ndarray) -> list[np.ndarray]:
    """Roots in (0, 1) of Bernstein polynomials (rows of ``coefs``), robustly.

    Each polynomial is split at its critical points into monotone pieces; a
    piece holds a root exactly when its end values differ in sign, and the
    root is found by bisection.  ``pos0`` / ``pos1`` give the signs
    (``f >= 0``) at the two ends, taken from one shared value per vertex, so
    neighbouring edges agree.  A tangential (double) root is not a crossing
    and is not reported.
    """
    power = _power_basis(coefs)
    crit = _critical_points(power)
    e = len(coefs)
    brk = np.concatenate([np.zeros((e, 1)), crit, np.ones((e, 1))], axis=1)
    brk = np.where(np.isnan(brk), 1.0, brk)
    brk.sort(axis=1)
    val = _horner(power[:, None, :], brk)
    pos = val >= 0
    pos[:, 0], pos[:, -1] = pos0, pos1
    change = pos[:, 1:] != pos[:, :-1]
    ei, ii = np.nonzero(change)
    lo, hi = brk[ei, ii].copy(), brk[ei, ii + 1].copy()
    lo_pos = pos[ei, ii]
    pw = power[ei]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        mpos = _horner(pw, mid) >= 0
        same = mpos == lo_pos
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
    roots = 0.5 * (lo + hi)
    split = np.searchsorted(ei, np.arange(e + 1))
    return [roots[split[i] : split[i + 1]] for i in range(e)]


def zero_set(
    curve: ImplicitBSpline, *, min_level: int = 2, max_level: int = 6
) -> ZeroSet:
    """Components of the zero set of ``curve`` in its domain, certified where possible.

    Parameters
    ----------
    curve : ImplicitBSpline
    min_level, max_level : int
        Sub-cells per knot interval are ``2**level``; the level is raised from
        ``min_level`` while unresolved sub-cells remain, up to ``max_level``.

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
    # K x K coefficient block of every knot cell
    offs = np.arange(k)
    blocks = coef[
        np.arange(cy)[:, None, None, None] + offs[None, None, :, None],
        np.arange(cx)[None, :, None, None] + offs[None, None, None, :],
    ]  # (cy, cx, K, K)
    undecided = ~(np.all(blocks > 0, axis=(2, 3)) | np.all(blocks < 0, axis=(2, 3)))
    level = min_level
    while True:
        result = _components_at_level(curve, blocks, undecided, level)
        if result[-1] == 0 or level >= max_level:
            comps, closed, unresolved = result
            return ZeroSet(tuple(comps), tuple(closed), unresolved == 0, level, unresolved)
        level += 1


def _components_at_level(curve, blocks, undecided, level):
    k = curve.order
    m, n = curve.shape
    cy, cx = m - k + 1, n - k + 1
    pieces = 1 << level
    maps = bernstein_maps(k, pieces)
    ci, cj = np.nonzero(undecided)
    if ci.size == 0:
        return [], [], 0
    # control nets of all sub-cells: (U, S, S, K, K) with [iy, ix, qy, qx]
    nets = np.einsum("yap,uab,xbq->uyxpq", maps, blocks[ci, cj], maps, optimize=True)
    nets = nets.reshape(ci.size * pieces * pieces, k, k)
    # global sub-cell indices
    sy = (ci[:, None, None] * pieces + np.arange(pieces)[None, :, None]) + 0 * np.arange(pieces)[None, None, :]
    sx = (cj[:, None, None] * pieces + np.arange(pieces)[None, None, :]) + 0 * np.arange(pieces)[None, :, None]
    sy, sx = sy.ravel(), sx.ravel()
    empty = np.all(nets > 0, axis=(1, 2)) | np.all(nets < 0, axis=(1, 2))
    dy = nets[:, 1:, :] - nets[:, :-1, :]
    dx = nets[:, :, 1:] - nets[:, :, :-1]
    graph_x = np.all(dy > 0, axis=(1, 2)) | np.all(dy < 0, axis=(1, 2))
    graph_y = np.all(dx > 0, axis=(1, 2)) | np.all(dx < 0, axis=(1, 2))
    kind = np.where(empty, _EMPTY, np.where(graph_x, _GRAPH_X, np.where(graph_y, _GRAPH_Y, _UNRESOLVED)))
    active = kind != _EMPTY
    unresolved = int(np.sum(kind == _UNRESOLVED))
    nets, sy, sx, kind = nets[active], sy[active], sx[active], kind[active]
    if nets.shape[0] == 0:
        return [], [], unresolved
    ny_sub, nx_sub = cy * pieces, cx * pieces
    x0, _, y0, _ = curve.domain
    hx, hy = curve.spacing
    wx, wy = hx / pieces, hy / pieces
    # edges of active cells; horizontal edge (r, c) lies at y-row r between columns c, c+1
    # vertical edge (r, c) at x-column c between rows r, r+1
    bottom = sy * nx_sub + sx
    top = (sy + 1) * nx_sub + sx
    left = sy * (nx_sub + 1) + sx
    right = sy * (nx_sub + 1) + sx + 1
    h_ids = np.concatenate([bottom, top])
    h_polys = np.concatenate([nets[:, 0, :], nets[:, -1, :]])
    v_ids = np.concatenate([left, right])
    v_polys = np.concatenate([nets[:, :, 0], nets[:, :, -1]])
    h_u, h_first = np.unique(h_ids, return_index=True)
    v_u, v_first = np.unique(v_ids, return_index=True)
    # one value per sub-grid vertex, shared by every edge that ends there
    vid = np.concatenate([
        sy * (nx_sub + 1) + sx, sy * (nx_sub + 1) + sx + 1,
        (sy + 1) * (nx_sub + 1) + sx, (sy + 1) * (nx_sub + 1) + sx + 1,
    ])  # fmt: skip
    vval = np.concatenate([nets[:, 0, 0], nets[:, 0, -1], nets[:, -1, 0], nets[:, -1, -1]])
    v_unique, v_pick = np.unique(vid, return_index=True)
    vertex_positive = vval[v_pick] >= 0

    def vertex_sign(ids):
        return vertex_positive[np.searchsorted(v_unique, ids)]

    hr, hc = np.divmod(h_u, nx_sub)
    h_roots = _edge_roots(
        h_polys[h_first], vertex_sign(hr * (nx_sub + 1) + hc), vertex_sign(hr * (nx_sub + 1) + hc + 1)
    )
    vr, vc = np.divmod(v_u, nx_sub + 1)
    v_roots = _edge_roots(
        v_polys[v_first], vertex_sign(vr * (nx_sub + 1) + vc), vertex_sign((vr + 1) * (nx_sub + 1) + vc)
    )
    # node table: (x, y) of every root, and per edge the node id range
    pts = []
    h_start = np.zeros(h_u.size + 1, dtype=np.intp)
    for e, roots in enumerate(h_roots):
        h_start[e + 1] = h_start[e] + roots.size
        if roots.size:
            r, c = divmod(int(h_u[e]), nx_sub)
            pts.append(np.c_[x0 + (c + roots) * wx, np.full(roots.size, y0 + r * wy)])
    nh = int(h_start[-1])
    v_start = np.zeros(v_u.size + 1, dtype=np.intp)
    for e, roots in enumerate(v_roots):
        v_start[e + 1] = v_start[e] + roots.size
        if roots.size:
            r, c = divmod(int(v_u[e]), nx_sub + 1)
            pts.append(np.c_[np.full(roots.size, x0 + c * wx), y0 + (r + roots) * wy])
    if not pts:
        return [], [], unresolved
    xy = np.concatenate(pts)
    v_start = v_start + nh
    parent = np.arange(len(xy))
    adjacency = [[] for _ in range(len(xy))]

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    h_index = {int(e): i for i, e in enumerate(h_u)}
    v_index = {int(e): i for i, e in enumerate(v_u)}
    for c in range(len(nets)):
        ids = []
        for eid, table, start in ((bottom[c], h_index, h_start), (top[c], h_index, h_start)):
            i = table[int(eid)]
            ids.extend(range(start[i], start[i + 1]))
        for eid in (left[c], right[c]):
            i = v_index[int(eid)]
            ids.extend(range(v_start[i], v_start[i + 1]))
        if not ids:
            continue
        ids = np.array(ids)
        axis = 1 if kind[c] == _GRAPH_Y else 0
        order = ids[np.argsort(xy[ids, axis], kind="stable")]
        for a, b in zip(order[0::2], order[1::2]):
            adjacency[a].append(b)
            adjacency[b].append(a)
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
    return _walk_components(xy, adjacency, find) + (unresolved,)


def _walk_components(xy, adjacency, find):
    roots = np.array([find(i) for i in range(len(xy))])
    comps, closed = [], []
    seen = np.zeros(len(xy), dtype=bool)
    for label in np.unique(roots):
        members = np.flatnonzero(roots == label)
        ends = [i for i in members if len(adjacency[i]) < 2]
        start = ends[0] if ends else members[0]
        path = [start]
        seen[start] = True
        prev, cur = -1, start
        while True:
            nxt = [j for j in adjacency[cur] if j != prev and not seen[j]]
            if not nxt:
                break
            prev, cur = cur, nxt[0]
            seen[cur] = True
            path.append(cur)
        # members not on the walk (branching from rounding) are appended
        rest = [i for i in members if not seen[i]]
        seen[rest] = True
        comps.append(xy[np.array(path + rest)])
        closed.append(not ends)
    return comps, closed
