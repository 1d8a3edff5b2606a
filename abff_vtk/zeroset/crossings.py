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

The work is done by compiled (numba) kernels, one knot cell at a time.  Their
arithmetic is fixed operation by operation (nets and power forms as chains of
fused multiply-adds in the order of numpy's ``einsum`` / BLAS, each root by its
own 60-step bisection), so the result does not depend on how the work is
batched.  Work whose outcome is certain is skipped: an edge polynomial whose
Bernstein coefficients and end signs agree, clear of rounding, has no
crossing, and a knot cell whose net has one strict sign, clear of rounding,
with no crossing on its edges, is empty at every level.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from math import comb, factorial

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ..basis import local_basis
from ..spline import ImplicitBSpline

__all__ = ["ZeroSet", "zero_set"]

#: Pieces of the zero set whose ends lie within this fraction of a knot interval of
#: another piece are one branch (see :func:`_merge_touching`).
MERGE_TOLERANCE = 1e-6

_EMPTY, _GRAPH_X, _GRAPH_Y, _UNRESOLVED = 0, 1, 2, 3
_TINY = float(np.finfo(float).tiny)
# columns of a bisection task (one sign change of one edge polynomial): the
# bracket, the sign at its low end, where the root lands (point = BASE + (OFF +
# t) * STEP along AXIS, FIX across it) and the power coefficients from COEF on
_LO, _HI, _POS, _AXIS, _BASE, _OFF, _STEP, _FIX, _COEF = range(9)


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
    """``W[i, j, q]``: Bernstein coefficient q on sub-interval i of local basis j.

    The entries are rationals, computed exactly (:func:`_exact_bernstein_maps`)
    and each rounded once to the nearest float, so the maps do not depend on a
    linear solver (LAPACK) or on the machine.  Returns a new C-contiguous
    ``float64`` array of shape ``(pieces, order, order)``.
    """
    numerators, denominator = _exact_bernstein_maps(order, pieces)
    return np.array(
        [[[float(Fraction(n, denominator)) for n in row] for row in piece] for piece in numerators],
        dtype=np.float64,
    ).reshape(pieces, order, order)


def _exact_bernstein_maps(order: int, pieces: int) -> tuple[tuple, int]:
    """The maps of :func:`bernstein_maps` as integers over one common denominator.

    Local basis function ``j`` (``N_{i-K+1+j}`` on a knot interval) is the
    uniform cardinal B-spline ``M`` on its piece ``[r, r + 1]``, ``r = K - 1 - j``:
    ``d! M(r + tau) = sum_{l <= r} (-1)**l C(K, l) (tau + r - l)**d``, ``d = K - 1``.
    On sub-interval ``i`` of ``P`` pieces, ``tau = (i + s) / P`` gives its power
    coefficients in ``s`` over ``d! P**d``, and the power-to-Bernstein map
    ``beta_q = sum_{m <= q} C(q, m) / C(d, m) b_m`` multiplies the denominator by
    ``d!``.  Everything is integer arithmetic; returns the numerators
    ``N[i][j][q]`` and the denominator ``d!**2 P**d`` (uncached: its one caller is).
    """
    deg = order - 1
    fact = factorial(deg)
    # local[j][p]: d! times the coefficient of tau**p in local basis function j
    local = [
        [
            sum(
                (-1) ** l * comb(order, l) * comb(deg, p) * (r - l) ** (deg - p)
                for l in range(r + 1)
            )
            for p in range(order)
        ]
        for r in range(deg, -1, -1)  # r = d - j
    ]
    # to_bern[q][m]: d! C(q, m) / C(d, m) = C(q, m) m! (d - m)!
    to_bern = [
        [comb(q, m) * factorial(m) * factorial(deg - m) for m in range(order)] for q in range(order)
    ]
    maps = []
    for i in range(pieces):
        piece = []
        for a in local:
            # d! P**d times the coefficient of s**m
            power = [
                sum(a[p] * pieces ** (deg - p) * comb(p, m) * i ** (p - m) for p in range(m, order))
                for m in range(order)
            ]
            piece.append(
                tuple(sum(to_bern[q][m] * power[m] for m in range(q + 1)) for q in range(order))
            )
        maps.append(tuple(piece))
    return tuple(maps), fact * fact * pieces**deg


def _power_matrix(deg: int) -> np.ndarray:
    """``conv[q, p]``: power-basis coefficient ``p`` of the Bernstein polynomial ``q``."""
    conv = np.zeros((deg + 1, deg + 1))
    for q in range(deg + 1):
        for p in range(q, deg + 1):
            conv[q, p] = comb(deg, q) * comb(deg - q, p - q) * (-1) ** (p - q)
    return conv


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
    coef = curve.coefficients
    ci, cj = _undecided_cells(coef, k)
    if ci.size == 0:
        return ZeroSet((), (), True, min_level, 0)
    m, n = curve.shape
    kv = (_knot_values(n, k) @ (_knot_values(m, k) @ coef).T).T >= 0  # f at knot vertices
    x0, _, y0, _ = curve.domain
    m0, conv = _constants(k)
    maps = _level_maps(k, min_level, max(min_level, max_level))
    xy, nodes, bounds, closed, unresolved, top_level = _trace(
        coef, ci, cj, kv, m0, conv, maps, min_level, max_level, (x0, y0), curve.spacing
    )
    if xy.shape[0] == 0:
        return ZeroSet((), (), unresolved == 0, top_level, unresolved)
    bounds = bounds.tolist()
    comps = [xy[nodes[a:b]] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    # A branch that touches a knot edge tangentially is a double root there, located
    # only to about sqrt(eps) of the spacing (1.5e-8): its two halves must merge
    # whatever the rounding, so the tolerance sits well above that.
    comps, closed = _merge_touching(comps, closed.tolist(), MERGE_TOLERANCE * max(curve.spacing))
    return ZeroSet(tuple(comps), tuple(closed), unresolved == 0, top_level, unresolved)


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


@lru_cache(maxsize=32)
def _level_maps(order: int, first: int, last: int) -> np.ndarray:
    """``bernstein_maps(order, 2**L)`` for ``L = first..last``, zero-padded into one array."""
    maps = np.zeros((last - first + 1, 1 << last, order, order))
    for level in range(first, last + 1):
        maps[level - first, : 1 << level] = bernstein_maps(order, 1 << level)
    maps.setflags(write=False)
    return maps


@lru_cache(maxsize=8)
def _constants(order: int) -> tuple[np.ndarray, np.ndarray]:
    """The level-0 Bernstein map and the Bernstein-to-power matrix of one order."""
    conv = _power_matrix(order - 1)
    conv.setflags(write=False)
    return bernstein_maps(order, 1)[0], conv


# ----------------------------------------------------------------- compiled kernels
@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` with a single rounding (LLVM's ``fma``).

    The Bernstein nets and power forms are accumulated as chains of fused
    multiply-adds in a fixed order, the order of the BLAS kernels behind
    numpy's ``einsum`` / ``@`` on FMA hardware, so they are reproducible bit for
    bit.
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [dbl], ir.FunctionType(dbl, [dbl] * 3))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def _trace(coef, ci, cj, kv, m0, conv, maps, first_level, max_level, origin, spacing):
    """Crossings of the undecided cells ``(ci, cj)``, joined into ordered components.

    Returns the crossings ``xy``, their order along the components
    (``nodes[bounds[c]:bounds[c + 1]]`` is component ``c``), whether each
    component is closed, the unresolved sub-cell count and the last level used.
    """
    # --- knot-edge crossings, shared by the cells on both sides
    nets0 = _knot_cell_nets(coef, ci, cj, m0)
    # (np.bool_, np.int64: plain, not literal, types keep each helper to one compilation)
    h_xy, h_edges, cell_h = _knot_edges(nets0, ci, cj, kv, np.bool_(False), conv, origin, spacing)
    v_xy, v_edges, cell_v = _knot_edges(nets0, ci, cj, kv, np.bool_(True), conv, origin, spacing)
    # --- refine every undecided knot cell until resolved or at the floor
    knot = (nets0, kv, h_edges, v_edges, cell_h, cell_v)
    tasks, ranges, axis, unresolved, level = _refine(
        coef, ci, cj, knot, maps, first_level, max_level, conv, origin, spacing
    )
    xy = _task_points(h_xy, v_xy, tasks, _bisect(tasks))
    # --- arcs per sub-cell, joined into components
    adjacency, labels = _pair_and_join(xy, ranges, axis)
    nodes, bounds, closed = _component_chains(adjacency, labels)
    return xy, nodes, bounds, closed, unresolved, level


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


# --- arcs and components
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
    keys = np.empty(64)
    for c in range(ranges.shape[0]):
        total = 0
        for e in range(4):
            total += max(0, ranges[c, 2 * e + 1] - ranges[c, 2 * e])
        if total < 2:
            continue
        if total > ids.size:
            ids, keys = np.empty(2 * total, dtype=np.int64), np.empty(2 * total)
        total = 0
        for e in range(4):
            for i in range(ranges[c, 2 * e], ranges[c, 2 * e + 1]):
                ids[total], keys[total] = i, xy[i, key_axis[c]]
                total += 1
        _stable_sort(keys, ids, total)
        for i in range(0, total - 1, 2):
            a, b = ids[i], ids[i + 1]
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


@njit(cache=True, inline="always")
def _stable_sort(keys, ids, total):
    """Sort ``keys[:total]`` (and ``ids`` along) by insertion: stable, for a few items."""
    for i in range(1, total):
        key, item = keys[i], ids[i]
        j = i - 1
        while j >= 0 and keys[j] > key:
            keys[j + 1], ids[j + 1] = keys[j], ids[j]
            j -= 1
        keys[j + 1], ids[j + 1] = key, item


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


@njit(cache=True)
def _group_by_label(labels):
    """The nodes sorted by label, stably (a counting sort; labels are node indices)."""
    first = np.zeros(labels.size + 1, dtype=np.int64)
    for label in labels:
        first[label + 1] += 1
    for i in range(labels.size):
        first[i + 1] += first[i]
    order = np.empty(labels.size, dtype=np.int64)
    for i in range(labels.size):
        order[first[labels[i]]] = i
        first[labels[i]] += 1
    return order


@njit(cache=True)
def _component_chains(adjacency, labels):
    """Order the nodes of every component along its chain.

    Components come in order of their label.  Each is walked from its first
    end (from its first node if it has none: then it is a closed loop); the
    nodes off the walk (from rounding) follow.  Returns the nodes, the
    component bounds (component ``c`` is ``nodes[bounds[c]:bounds[c + 1]]``)
    and whether each component is closed.
    """
    count = labels.size
    order = _group_by_label(labels)
    seen = np.zeros(count, dtype=np.bool_)
    path = np.empty(count, dtype=np.int64)
    nodes = np.empty(count, dtype=np.int64)
    bounds = np.zeros(count + 1, dtype=np.int64)
    closed = np.empty(count, dtype=np.bool_)
    n_comp, used, a = np.int64(0), np.int64(0), np.int64(0)
    while a < count:
        b = a + 1
        while b < count and labels[order[b]] == labels[order[a]]:
            b += 1
        start = -1
        for s in range(a, b):
            if (adjacency[order[s], 0] >= 0) + (adjacency[order[s], 1] >= 0) < 2:
                start = order[s]
                break
        closed[n_comp] = start < 0
        length = _walk(adjacency, labels, order[a] if start < 0 else start, seen, path)
        for s in range(length):
            nodes[used + s] = path[s]
        used += length
        for s in range(a, b):
            if not seen[order[s]]:
                seen[order[s]] = True
                nodes[used] = order[s]
                used += 1
        n_comp += 1
        bounds[n_comp] = used
        a = b
    return nodes, bounds[: n_comp + 1], closed[:n_comp]
