"""Point rounds: one round of local topology-preserving calibration, point by point.

Every raw point in the round's order (an indexed max-heap of the residuals,
or a fixed sort) selects a few coefficients, and a damped Gauss–Newton step
of its local least-squares problem is kept, modified or discarded by the
sign rule and the local topology guard.  Everything here is numba-compiled
and works on plain arrays; the documented side is
:func:`abff_vtk.fitting.calibration.calibrate`.  Coefficients are flattened
as ``j = s * n + t`` (``s`` the y index).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .bundles import ACCEPTED, ATTEMPTED, DISCARDED, MODIFIED, SKIPPED
from .dense import cholesky_solve
from .select import select
from .topology import components, patch_values

#: Step halvings tried before a step on distance residuals that does not help is dropped.
BACKTRACKS = 4


@njit(cache=True, inline="always")
def _key(f, gx, gy, distance_residuals, floor):
    if distance_residuals:
        g = max(np.sqrt(gx * gx + gy * gy), floor)
        return abs(f) / g
    return abs(f)


@njit(cache=True)
def _local_objective(union, npt, sel, count, delta, jet, point_basis, n, order, floor):
    """Sum of squared first-order distances of the points after the step ``delta``."""
    fval, gxv, gyv = jet
    fy0, fx0, by, bx, dby, dbx = point_basis
    total = 0.0
    for r in range(npt):
        p = union[r]
        f, gx, gy = fval[p], gxv[p], gyv[p]
        for q in range(count):
            j = sel[q]
            a = j // n - fy0[p]
            b = j % n - fx0[p]
            if a < 0 or a >= order or b < 0 or b >= order:
                continue
            f += delta[q] * by[p, a] * bx[p, b]
            gx += delta[q] * by[p, a] * dbx[p, b]
            gy += delta[q] * dby[p, a] * bx[p, b]
        g = max(np.sqrt(gx * gx + gy * gy), floor)
        total += (f / g) ** 2
    return total


# ------------------------------------------------------------ indexed max-heap
@njit(cache=True)
def _sift_up(heap, pos, keys, i):
    item = heap[i]
    while i > 0:
        parent = (i - 1) >> 1
        if keys[heap[parent]] >= keys[item]:
            break
        heap[i] = heap[parent]
        pos[heap[i]] = i
        i = parent
    heap[i] = item
    pos[item] = i


@njit(cache=True)
def _sift_down(heap, pos, keys, i, size):
    item = heap[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[heap[child + 1]] > keys[heap[child]]:
            child += 1
        if keys[heap[child]] <= keys[item]:
            break
        heap[i] = heap[child]
        pos[heap[i]] = i
        i = child
    heap[i] = item
    pos[item] = i


@njit(cache=True)
def point_round(
    coef, ref_sign, m, n, order, coords, point_basis, jet, incidence, greville, settings,
    samples, rng, frozen, stats, stop_sel,
):  # fmt: skip
    """One point round on ``coef`` (flattened, in place); ``jet`` follows each step.

    The points are given by their coordinates (:class:`~.bundles.PointCoordinates`),
    basis (:class:`~.bundles.PointBasis`), ``f`` and ``grad f`` there
    (:class:`~.bundles.Jet`) and the coefficient -> points
    :class:`~.bundles.Incidence`; ``greville`` (:class:`~.bundles.Greville`) and
    ``rng`` serve the selection methods; ``settings`` is a
    :class:`~.bundles.PointSettings`; ``samples`` holds the basis rows of the
    local guard's samples on a knot interval; a step that touches a ``frozen``
    coefficient is skipped.  ``stats`` gets the counts of :mod:`.bundles`; at
    most ``settings.max_attempts`` steps are attempted, and ``stop_sel`` gets
    the selection of the first step not attempted because of that limit.
    """
    px, py, ux, uy = coords
    fy0, fx0, by, bx, dby, dbx = point_basis
    fval, gxv, gyv = jet
    cp_ptr, cp_pt, cp_a, cp_b = incidence
    gvx, gvy = greville
    method, influenced = settings.method, settings.influenced
    distance_residuals, modify = settings.distance_residuals, settings.modify
    dynamic, skip_accepted = settings.dynamic, settings.skip_accepted
    damping, floor, guard = settings.damping, settings.floor, settings.guard
    max_attempts = settings.max_attempts
    npts = px.shape[0]
    per = samples.shape[0] - 1
    patch_cap = ((3 * order) * per + 1) ** 2
    pvalues = np.empty(patch_cap)
    pafter = np.empty(patch_cap)
    pstack = np.empty(patch_cap, dtype=np.int64)
    plabel = np.empty(patch_cap, dtype=np.int8)
    oldc = np.empty(16)
    ncoef = m * n
    done_coef = np.zeros(ncoef, dtype=np.bool_)
    stamp = np.zeros(npts, dtype=np.int64)
    maxc = 0
    for j in range(ncoef):
        maxc = max(maxc, cp_ptr[j + 1] - cp_ptr[j])
    cap = min(npts, 16 * maxc + 1)
    union = np.empty(cap, dtype=np.int64)
    jac = np.empty((cap, 16))
    res = np.empty(cap)
    sel = np.empty(16, dtype=np.int64)
    normal = np.empty((16, 16))
    rhs = np.empty(16)
    newc = np.empty(16)
    keys = np.empty(npts)
    for p in range(npts):
        keys[p] = _key(fval[p], gxv[p], gyv[p], distance_residuals, floor)
    # processing order: indexed max-heap (dynamic) or a fixed sort (static)
    heap = np.empty(npts, dtype=np.int64)
    pos = np.full(npts, -1, dtype=np.int64)
    if dynamic:
        for p in range(npts):
            heap[p] = p
            pos[p] = p
        for i in range(npts // 2 - 1, -1, -1):
            _sift_down(heap, pos, keys, i, npts)
    else:
        order_static = np.argsort(-keys)
        for i in range(npts):
            heap[i] = order_static[i]
    size = npts
    cursor = 0
    tick = 0
    while True:
        if dynamic:
            if size == 0:
                break
            k = heap[0]
            size -= 1
            pos[k] = -1
            if size > 0:
                heap[0] = heap[size]
                pos[heap[0]] = 0
                _sift_down(heap, pos, keys, 0, size)
        else:
            if cursor >= npts:
                break
            k = heap[cursor]
            cursor += 1
        # every method selects inside the influence block: if the whole block
        # was calibrated this round, the point is skipped without selecting
        block_done = True
        for a in range(order):
            row = (fy0[k] + a) * n + fx0[k]
            for b in range(order):
                if not done_coef[row + b]:
                    block_done = False
        if block_done:
            stats[SKIPPED] += 1
            continue
        count = select(
            method, k, px[k], py[k], gxv[k], gyv[k], fy0[k], fx0[k], by[k], bx[k],
            coef, m, n, order, gvx, gvy, ux[k], uy[k], rng, sel,
        )  # fmt: skip
        all_done = True
        for q in range(count):
            if not done_coef[sel[q]]:
                all_done = False
        if all_done:
            stats[SKIPPED] += 1
            continue
        touches_frozen = False
        for q in range(count):
            if frozen[sel[q]]:
                touches_frozen = True
        if touches_frozen:
            stats[SKIPPED] += 1
            continue
        if stats[ATTEMPTED] >= max_attempts:
            # report the selection of the step not taken
            stop_sel[:] = -1
            for q in range(count):
                stop_sel[q] = sel[q]
            break
        stats[ATTEMPTED] += 1
        # the points entering the local objective
        tick += 1
        npt = 0
        if influenced:
            for q in range(count):
                j = sel[q]
                for e in range(cp_ptr[j], cp_ptr[j + 1]):
                    p = cp_pt[e]
                    if stamp[p] != tick:
                        stamp[p] = tick
                        union[npt] = p
                        npt += 1
        else:
            union[0] = k
            npt = 1
        for r in range(npt):
            p = union[r]
            g = 1.0
            gx, gy = gxv[p], gyv[p]
            if distance_residuals:
                g = max(np.sqrt(gx * gx + gy * gy), floor)
            res[r] = fval[p] / g
            for q in range(count):
                j = sel[q]
                a = j // n - fy0[p]
                b = j % n - fx0[p]
                if a < 0 or a >= order or b < 0 or b >= order:
                    jac[r, q] = 0.0
                    continue
                basis = by[p, a] * bx[p, b]
                if distance_residuals:
                    dgb = gx * by[p, a] * dbx[p, b] + gy * dby[p, a] * bx[p, b]
                    jac[r, q] = basis / g - fval[p] * dgb / (g * g * g)
                else:
                    jac[r, q] = basis
        for q1 in range(count):
            acc = 0.0
            for r in range(npt):
                acc += jac[r, q1] * res[r]
            rhs[q1] = -acc
            for q2 in range(q1 + 1):
                acc = 0.0
                for r in range(npt):
                    acc += jac[r, q1] * jac[r, q2]
                normal[q1, q2] = acc
                normal[q2, q1] = acc
            normal[q1, q1] += damping
        # not positive definite (no damping): the step is dropped
        solved = cholesky_solve(normal, rhs, count, False)
        if solved and distance_residuals:
            # f / |grad f| is not linear in the coefficients: backtrack until the
            # step lowers the local objective, else drop it
            before_obj = 0.0
            for r in range(npt):
                before_obj += res[r] * res[r]
            solved = False
            for _ in range(BACKTRACKS):
                if _local_objective(union, npt, sel, count, rhs, jet, point_basis, n, order,
                                    floor) < before_obj:  # fmt: skip
                    solved = True
                    break
                for q in range(count):
                    rhs[q] *= 0.5
        if not solved:
            stats[DISCARDED] += 1
            if not skip_accepted:
                for q in range(count):
                    done_coef[sel[q]] = True
            continue
        flipped = 0
        for q in range(count):
            j = sel[q]
            newc[q] = coef[j] + rhs[q]
            if newc[q] * ref_sign[j] < 0.0:
                flipped += 1
        if flipped and not modify:
            stats[DISCARDED] += 1
            if not skip_accepted:
                for q in range(count):
                    done_coef[sel[q]] = True
            continue
        for q in range(count):
            if newc[q] * ref_sign[sel[q]] < 0.0:
                newc[q] = 0.0
        if guard:
            # local topology guard: sign components on the touched intervals
            smin, smax, tmin, tmax = m, -1, n, -1
            for q in range(count):
                smin = min(smin, sel[q] // n)
                smax = max(smax, sel[q] // n)
                tmin = min(tmin, sel[q] % n)
                tmax = max(tmax, sel[q] % n)
            iy0, iy1 = max(0, smin - order + 1), min(m - order, smax)
            ix0, ix1 = max(0, tmin - order + 1), min(n - order, tmax)
            ny, nx = patch_values(coef, n, order, iy0, iy1, ix0, ix1, samples, pvalues)
            for q in range(count):
                oldc[q] = coef[sel[q]]
                coef[sel[q]] = newc[q]
            patch_values(coef, n, order, iy0, iy1, ix0, ix1, samples, pafter)
            for q in range(count):
                coef[sel[q]] = oldc[q]
            # the same sign at every sample means the same components: count
            # them only when some sample changed sign
            changed = False
            for i in range(ny * nx):
                if (pvalues[i] > 0.0) != (pafter[i] > 0.0):
                    changed = True
                    break
            if changed and (
                components(pvalues, ny, nx, pstack, plabel)
                != components(pafter, ny, nx, pstack, plabel)
            ):
                stats[DISCARDED] += 1
                if not skip_accepted:
                    for q in range(count):
                        done_coef[sel[q]] = True
                continue
        if flipped:
            stats[MODIFIED] += 1
        else:
            stats[ACCEPTED] += 1
        for q in range(count):
            j = sel[q]
            delta = newc[q] - coef[j]
            done_coef[j] = True
            if delta == 0.0:
                continue
            coef[j] = newc[q]
            for e in range(cp_ptr[j], cp_ptr[j + 1]):
                p = cp_pt[e]
                a = cp_a[e]
                b = cp_b[e]
                fval[p] += delta * by[p, a] * bx[p, b]
                gxv[p] += delta * by[p, a] * dbx[p, b]
                gyv[p] += delta * dby[p, a] * bx[p, b]
        if dynamic:
            # refresh the keys of every point the change touched
            tick += 1
            for q in range(count):
                j = sel[q]
                for e in range(cp_ptr[j], cp_ptr[j + 1]):
                    p = cp_pt[e]
                    if stamp[p] == tick:
                        continue
                    stamp[p] = tick
                    old = keys[p]
                    keys[p] = _key(fval[p], gxv[p], gyv[p], distance_residuals, floor)
                    i = pos[p]
                    if i >= 0:
                        if keys[p] > old:
                            _sift_up(heap, pos, keys, i)
                        else:
                            _sift_down(heap, pos, keys, i, size)
