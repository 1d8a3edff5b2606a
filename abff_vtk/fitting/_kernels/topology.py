"""The topology guard: ``f`` sampled on knot intervals and the sign components there.

The sign regions of ``f`` are counted on samples (``per`` per knot interval),
``f > 0`` 8-connected against ``f <= 0`` 4-connected, the dual pair of digital
topology (:func:`components`).  The calibration's probe and the sweep rounds'
guard sample the whole grid (:func:`sample_grid`) and judge single flips
locally (:func:`is_simple`); a single coefficient change is judged on the
samples it reaches (:func:`breaks_topology` on the probe grid,
:func:`patch_values` for the point rounds' own patch).
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
def sample_grid(coef, m, n, order, sampling):
    """``f`` on the whole guard grid (:class:`~.bundles.Sampling`), axis by axis."""
    samples, iy, ly, ix, lx = sampling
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


@njit(cache=True, inline="always")
def _root(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def components(values, ny, nx, stack, label):
    """Connected components of f > 0 (8-connected) and f <= 0 (4-connected), the dual pair.

    Row by row in runs of one sign, each run joined (union-find) to the runs of
    the row above that touch it: sharing a column for ``f <= 0``, or a column
    or a corner for ``f > 0``.  ``stack`` (``ny * nx`` integers) holds the
    union-find parents and ``label`` (``ny * nx`` bytes) the runs' signs.
    """
    first = np.empty(ny * nx, dtype=np.int64)
    last = np.empty(ny * nx, dtype=np.int64)
    row_start = np.empty(ny + 1, dtype=np.int64)
    runs = 0
    for r in range(ny):
        row_start[r] = runs
        c = 0
        while c < nx:
            positive = values[r * nx + c] > 0.0
            e = c
            while e + 1 < nx and (values[r * nx + e + 1] > 0.0) == positive:
                e += 1
            first[runs] = c
            last[runs] = e
            label[runs] = 1 if positive else 0
            stack[runs] = runs
            runs += 1
            c = e + 1
    row_start[ny] = runs
    for r in range(1, ny):
        j0 = row_start[r - 1]
        for a in range(row_start[r], row_start[r + 1]):
            reach = 1 if label[a] else 0  # a corner joins f > 0
            while j0 < row_start[r] and last[j0] < first[a] - 1:
                j0 += 1
            b = j0
            while b < row_start[r] and first[b] <= last[a] + reach:
                if label[b] == label[a] and last[b] >= first[a] - reach:
                    ra, rb = _root(stack, a), _root(stack, b)
                    if ra != rb:
                        stack[ra] = rb
                b += 1
    positive_count = 0
    other_count = 0
    for a in range(runs):
        if stack[a] == a:
            if label[a]:
                positive_count += 1
            else:
                other_count += 1
    return positive_count, other_count


@njit(cache=True)
def grid_components(grid):
    """Sign components ``(f > 0, f <= 0)`` of a whole sample grid."""
    ny, nx = grid.shape
    size = ny * nx
    return components(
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
def _patch_rows(s, count, order, per):
    """First and last guard sample (one axis) where coefficient ``s`` has influence."""
    return max(0, s - order + 1) * per, (min(count - order, s) + 1) * per


@njit(cache=True)
def breaks_topology(grid, j, step, m, n, order, sampling, patch):
    """Whether changing coefficient ``j`` by ``step`` changes the sign components near it.

    ``grid`` is ``f`` on the samples of ``sampling``; ``patch`` (a
    :class:`~.bundles.Patch` of ``(K per + 1)^2`` samples) is scratch.
    """
    samples, iy, ly, ix, lx = sampling
    pbefore, pafter, pstack, plabel = patch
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
        components(pbefore, ny, nx, pstack, plabel) != components(pafter, ny, nx, pstack, plabel)
    )


@njit(cache=True)
def add_to_grid(grid, j, step, m, n, order, sampling):
    """Add the change ``step`` of coefficient ``j`` to ``f`` on the samples of ``sampling``."""
    samples, iy, ly, ix, lx = sampling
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
def patch_values(coef, n, order, iy0, iy1, ix0, ix1, samples, values):
    """f sampled on knot intervals ``iy0..iy1`` x ``ix0..ix1`` (``S`` samples each).

    ``samples`` holds the ``S + 1`` local basis rows.  Returns ``(ny, nx)``.
    One sum over the ``K x K`` products ``c * w_y * w_x`` per sample, unlike
    :func:`sample_grid`'s sums axis by axis: the point rounds' guard decides on
    the signs of these values, whose last bits the two orders round
    differently, so each keeps its own.
    """
    per = samples.shape[0] - 1
    ny = (iy1 - iy0 + 1) * per + 1
    nx = (ix1 - ix0 + 1) * per + 1
    for r in range(ny):
        iy = iy0 + min(r // per, iy1 - iy0)
        ry = r - (iy - iy0) * per
        for c in range(nx):
            ix = ix0 + min(c // per, ix1 - ix0)
            rx = c - (ix - ix0) * per
            acc = 0.0
            for a in range(order):
                row = (iy + a) * n + ix
                wa = samples[ry, a]
                for b in range(order):
                    acc += coef[row + b] * wa * samples[rx, b]
            values[r * nx + c] = acc
    return ny, nx
