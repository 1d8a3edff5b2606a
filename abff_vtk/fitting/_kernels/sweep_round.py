"""Sweep rounds: one Gauss–Newton model of all points, solved one coefficient at a time.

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
the point rounds (:mod:`abff_vtk.fitting._kernels.topology`: the components
sampled on the knot intervals a coefficient touches must not change in
number); a coefficient whose change is refused is held, and the model is
solved again from zero around the held coefficients (at most
``GUARD_PASSES`` times).  A round whose result, after all that, is no better
than its start is undone.

The over-relaxed Gauss–Seidel sweeps stop early (``tolerance``, at most
``max_sweeps``): the model is nearly singular along the curve, and a cut-off
solve is a well-damped step.  It converges slowly, though: on a smooth shape
each round gains a few per cent.  *Exact steps* (``exact_damping > 0``; the
default strategy) go for the model's minimiser instead, a Levenberg–Marquardt
step (:mod:`abff_vtk.fitting._kernels.exact`).

Coefficients are flattened as ``j = s * n + t`` (``s`` the y index), as in the
point rounds.  Everything here is numba-compiled and works on plain arrays; the
documented side is :func:`abff_vtk.fitting.calibration.calibrate`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .bundles import (
    ACCEPTED,
    ATTEMPTED,
    DISCARDED,
    MODIFIED,
    TRIED,
    Jet,
    Model,
    Patch,
    SweepOutcome,
)
from .evaluation import point_jet, projected_error
from .exact import MIN_AGREEMENT, active_couplings, exact_start, model_gradient
from .topology import (
    add_to_grid,
    breaks_topology,
    flips_are_simple,
    grid_components,
    sample_grid,
)

#: Step halvings tried before a model step that does not lower the objective is dropped.
LINE_SEARCH = 6
#: Times a round solves its model again around coefficients the guard refused to change.
GUARD_PASSES = 8


@njit(cache=True)
def normal_equations(n, order, point_basis, jet, distance_residuals, floor, normal, rhs):
    """Accumulate ``J^T J`` (banded) and ``J^T r``; return ``sum r^2``."""
    fy0, fx0, by, bx, dby, dbx = point_basis
    fval, gxv, gyv = jet
    w = 2 * order - 1
    kk = order * order
    jrow = np.empty(kk)
    total = 0.0
    for p in range(fy0.shape[0]):
        f, gx, gy = fval[p], gxv[p], gyv[p]
        g, slope = 1.0, False
        if distance_residuals:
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
def objective(jet, change, t, distance_residuals, floor):
    """``sum r^2`` at the coefficients ``c + t delta`` (``change``: the jet's at ``t = 1``)."""
    fval, gxv, gyv = jet
    dfv, dgxv, dgyv = change
    total = 0.0
    for p in range(fval.shape[0]):
        f = fval[p] + t * dfv[p]
        if distance_residuals:
            gx = gxv[p] + t * dgxv[p]
            gy = gyv[p] + t * dgyv[p]
            g = max(np.sqrt(gx * gx + gy * gy), floor)
            f /= g
        total += f * f
    return total


@njit(cache=True)
def gauss_seidel(start, ref_sign, m, n, order, model, active, count, held, delta, settings):
    """Projected, over-relaxed Gauss–Seidel sweeps on the damped model, ``delta`` in place.

    ``model`` is a :class:`~.bundles.Model`, ``settings`` a
    :class:`~.bundles.SweepSettings` (its ``modify``, ``max_sweeps``,
    ``tolerance`` and ``relaxation``).  A coefficient that would take the
    opposite of its reference sign is set to zero ("modify") or left as it is
    ("discard").  Stops when a sweep gains less than ``tolerance`` times the
    model decrease so far; returns the number of sweeps.  The sweeps run on the
    ``count`` coefficients of ``active`` only, in their own compact numbering
    (an inactive coefficient never moves, so its gradient is never needed).
    """
    normal, rhs, damping = model
    modify, max_sweeps = settings.modify, settings.max_sweeps
    tolerance, relaxation = settings.tolerance, settings.relaxation
    w = 2 * order - 1
    centre = (order - 1) * w + order - 1
    full = np.empty(m * n)
    model_gradient(m, n, order, model, delta, full)
    ptr, cols, vals = active_couplings(normal, active, count, m, n, order)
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
def sweep_round(
    coef, ref_sign, m, n, order, coords, point_basis, jet, frame, settings, probe,
    frozen, resting, at_reference, known_distance, stats, stop_sel,
):  # fmt: skip
    """One sweep round on ``coef`` (flattened, in place); ``jet`` is refreshed.

    The points are given by their coordinates (:class:`~.bundles.PointCoordinates`,
    ``x`` and ``y``), basis (:class:`~.bundles.PointBasis`) and ``f`` and
    ``grad f`` there (:class:`~.bundles.Jet`); ``frame`` is a
    :class:`~.bundles.KnotFrame`.  With ``settings.exact_damping > 0`` (a
    :class:`~.bundles.SweepSettings`) the round first tries the exact model
    step at that damping (see the module's notes), else it runs Gauss–Seidel
    sweeps at ``settings.damping``.

    ``stats`` gets the counts of :mod:`.bundles`; at most
    ``settings.max_attempts`` coefficient changes are applied, and
    ``stop_sel[0]`` is the coefficient of the first change not applied
    because of that limit.  ``resting`` (in and out) marks coefficients the
    guard held earlier in the cycle.  ``probe`` (a :class:`~.bundles.ProbeGrid`,
    in and out) holds the numbers of sign regions on the guard grid at the
    start (in) and after the round (out) and ``f`` on that grid when ready;
    ``at_reference`` says the regions at the start are the reference ones.
    ``known_distance`` is the projected error of ``coef``
    (:func:`~.evaluation.projected_error`) when known, else ``-1``.  Returns a
    :class:`~.bundles.SweepOutcome`.
    """
    px, py = coords.x, coords.y
    fy0 = point_basis.fy0
    fval, gxv, gyv = jet
    sampling, grid, ready, regions = probe
    distance_residuals, floor = settings.distance_residuals, settings.floor
    damping, exact_damping = settings.damping, settings.exact_damping
    ncoef = m * n
    w = 2 * order - 1
    centre = (order - 1) * w + order - 1
    normal = np.zeros((ncoef, w * w))
    rhs = np.zeros(ncoef)
    before = normal_equations(n, order, point_basis, jet, distance_residuals, floor, normal, rhs)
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
    change = Jet(dfv, dgxv, dgyv)
    per = sampling.samples.shape[0] - 1
    patch_cap = (order * per + 1) ** 2
    patch = Patch(
        np.empty(patch_cap),
        np.empty(patch_cap),
        np.empty(patch_cap, dtype=np.int64),
        np.empty(patch_cap, dtype=np.int8),
    )
    start = coef.copy()
    whole = True  # the last attempt went in as one step that kept the sign regions
    delta = np.zeros(ncoef)  # the model step, relative to ``start``
    base_accepted, base_modified = stats[ACCEPTED], stats[MODIFIED]
    exact = exact_damping > 0.0
    model = Model(normal, rhs, exact_damping if exact else damping)
    taken = 0.0
    quiet = True  # no guard sample changed sign
    trial = np.empty(ncoef)
    full = np.empty(ncoef)
    before_distance = known_distance
    if exact and before_distance < 0.0:
        before_distance = projected_error(start, m, n, order, px, py, jet, jet, 0.0, frame, floor)
    after_distance = before_distance
    for attempt in range(GUARD_PASSES + 1):
        if exact:
            exact_start(start, ref_sign, m, n, order, model, active, count, held, delta)
        gauss_seidel(start, ref_sign, m, n, order, model, active, count, held, delta, settings)
        point_jet(delta, n, order, point_basis, change)
        if exact:
            # the ratio of the objective's decrease to the model's: far from 1,
            # the model is no guide to large steps, so this round only sweeps
            model_gradient(m, n, order, model, delta, full)
            predicted = 0.0
            for j in range(ncoef):
                predicted -= (rhs[j] + full[j]) * delta[j]  # twice the model's decrease
            actual = before - objective(jet, change, 1.0, distance_residuals, floor)
            if actual < MIN_AGREEMENT * predicted:
                exact = False
                model = Model(normal, rhs, damping)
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
                after_distance = projected_error(
                    trial, m, n, order, px, py, jet, change, scale, frame, floor
                )
                found = after_distance < before_distance
            else:
                found = objective(jet, change, scale, distance_residuals, floor) < before
            if found:
                break
            scale *= 0.5
        if not found:
            after_distance = before_distance
            if exact:  # the exact step does not help: this round only sweeps
                exact = False
                model = Model(normal, rhs, damping)
                delta[:] = 0.0
                continue
            coef[:] = start  # no step helps: the round changes nothing
            stats[ACCEPTED], stats[MODIFIED] = base_accepted, base_modified
            taken = 0.0
            break
        taken = scale
        refused, stopped, at_once, flipped = _apply(
            coef, start, delta, scale, active, count, held, m, n, order, probe, patch,
            settings, stats, stop_sel, at_reference,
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
    point_jet(coef, n, order, point_basis, jet)
    if exact and not whole and taken > 0.0:
        # went in coefficient by coefficient: measure what went in
        after_distance = projected_error(coef, m, n, order, px, py, jet, jet, 0.0, frame, floor)
    if (
        after_distance >= before_distance
        if exact
        else objective(jet, jet, 0.0, distance_residuals, floor) >= before
    ) and taken > 0.0:
        # what the guard let through no longer helps: undo the round
        coef[:] = start
        ready[0] = False
        taken = 0.0
        after_distance = before_distance
        stats[DISCARDED] += stats[ACCEPTED] - base_accepted + stats[MODIFIED] - base_modified
        stats[ACCEPTED], stats[MODIFIED] = base_accepted, base_modified
        point_jet(coef, n, order, point_basis, jet)
    # every coefficient counts once: changed, set to zero, or refused (held or undone)
    stats[ATTEMPTED] = stats[ACCEPTED] + stats[MODIFIED] + stats[DISCARDED]
    changed = np.any(coef != start)
    if not whole and changed:
        # changed coefficient by coefficient: count the sign regions of the result
        if not ready[0]:
            grid[:] = sample_grid(coef, m, n, order, sampling)
            ready[0] = True
        regions[0], regions[1] = grid_components(grid)
    return SweepOutcome(
        after_distance if exact else -1.0, taken, exact and taken > 0.0, quiet or not changed
    )


@njit(cache=True)
def _apply(coef, start, delta, scale, active, count, held, m, n, order, probe, patch, settings,
           stats, stop_sel, at_reference):  # fmt: skip
    """Apply ``start + scale * delta`` under the topology guard (``settings.guard``).

    First as one step, kept if the sign regions of the guard grid are still
    ``probe.regions``; else one coefficient at a time, a change the guard
    refuses dropped and its coefficient held.  ``probe.values`` holds ``f`` on
    the guard grid once ``probe.ready[0]``; ``patch`` is scratch.  Returns
    ``(refused, stopped, at_once, flipped)``; ``flipped``: some guard sample
    may have changed sign.
    """
    sampling, grid, ready, regions = probe
    guard, max_attempts = settings.guard, settings.max_attempts
    refused = 0
    if guard and max_attempts >= stats[TRIED] + count:
        # the whole step at once, if the sign components of the guard grid stay the same
        trial = coef.copy()
        for q in range(count):
            j = active[q]
            if not held[j]:
                trial[j] = start[j] + scale * delta[j]
        after = sample_grid(trial, m, n, order, sampling)
        if not ready[0]:
            grid[:] = sample_grid(coef, m, n, order, sampling)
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
        grid[:] = sample_grid(coef, m, n, order, sampling)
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
        if guard and breaks_topology(grid, j, step, m, n, order, sampling, patch):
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
            add_to_grid(grid, j, step, m, n, order, sampling)
    return refused, False, False, True
