"""Local topology-preserving calibration (sections 3.2 to 3.4 of the paper).

Starting from the DFF coefficients, every *point round* visits the raw points
in the round's order; for each it selects a few coefficients, computes a
damped Gauss–Newton step of the local least-squares problem (normal equation
(11)), and keeps, modifies or discards the step depending on whether a
coefficient would change sign (:mod:`abff_vtk.fitting._kernels.point_round`).
A *sweep round* (not in the paper, :mod:`abff_vtk.fitting._kernels.sweep_round`)
linearises all points once and calibrates every coefficient in turn on that
one model, under the same sign rule.  Signs are judged against the *reference
sign*, the sign of each coefficient when calibration starts, so a coefficient
that "modify" set to zero can later grow back only with its original sign.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..basis import UNIFORM_BASIS, greville_abscissae, knot_spans, local_basis
from ._kernels import bundles
from ._kernels.bundles import (
    Greville,
    Incidence,
    Jet,
    KnotFrame,
    PointBasis,
    PointCoordinates,
    PointSettings,
    ProbeGrid,
    Sampling,
    SweepSettings,
)
from ._kernels.evaluation import mean_errors, point_jet, projected_error
from ._kernels.point_round import point_round
from ._kernels.sweep_round import SWEEP, sweep_round
from ._kernels.topology import grid_components, sample_grid, sample_rows
from .layout import GridLayout
from .selection import method_code
from .strategy import Strategy

__all__ = ["RoundReport", "CalibrationResult", "calibrate"]

#: |grad f| below this (normalised frame) is floored in geometric residuals.
GRADIENT_FLOOR = 1e-2
_NO_LIMIT = np.iinfo(np.int64).max
#: Coefficient sets frozen at most per round before the round is undone.
MAX_FREEZES = 3
#: Samples per knot interval of the local topology guard.
GUARD_SAMPLES = 4
#: Gauss–Seidel sweeps of a sweep round at most, the relative model gain that stops
#: them, and their over-relaxation factor.
MAX_SWEEPS = 50
SWEEP_TOLERANCE = 1e-2
SWEEP_RELAXATION = 1.5
#: Exact sweep steps (Levenberg–Marquardt): the damping falls by this factor after
#: a whole exact step, rises by its inverse after a cut-back one, and stays
#: above the floor; an exact step that fails at the strategy's damping ends them.
EXACT_DAMPING_FACTOR = 0.1
EXACT_DAMPING_FLOOR = 1e-8


@dataclass(frozen=True)
class RoundReport:
    """What one calibration round did.

    ``first_order_error`` is the mean of ``(f / |grad f|)^2`` over the raw
    points (normalised frame), a cheap stand-in for the geometric error that is
    exact to first order; ``distance_error`` the mean squared distance along
    a Newton step on ``grad f`` to ``f = 0`` (normalised frame,
    :func:`abff_vtk.fitting._kernels.evaluation.projected_error`), closer to
    ``G`` where the gradient varies, and what picks the result; ``geometric_error`` is the
    true ``G`` when the fit was asked to track it, else ``None``.
    ``reverted`` says the round was undone because it changed the topology of
    the zero set.
    """

    index: int
    selection: str
    decision: str
    attempted: int
    accepted: int
    discarded: int
    modified: int
    skipped: int
    algebraic_error: float
    first_order_error: float
    geometric_error: float | None
    seconds: float
    reverted: bool = False
    #: mean squared distance from the points to ``f = 0`` along Newton steps on ``grad f``
    #: (:func:`abff_vtk.fitting._kernels.evaluation.projected_error`); it picks the result
    distance_error: float = float("nan")


@dataclass(frozen=True)
class CalibrationResult:
    coefficients: np.ndarray
    rounds: tuple[RoundReport, ...]
    snapshots: tuple[np.ndarray, ...]
    stop_reason: str
    #: ``certify`` already passed on exactly these coefficients
    certified: bool = False


class _PointTable:
    """The raw points as the kernels take them: coordinates, basis, incidence (CSR)."""

    def __init__(self, points: np.ndarray, layout: GridLayout):
        m, n = layout.size
        k = layout.order
        kx, ky = layout.knots_x, layout.knots_y
        hx, hy = layout.spacing
        px = np.ascontiguousarray(points[:, 0])
        py = np.ascontiguousarray(points[:, 1])
        fx0, tx = knot_spans(px, kx[0], hx, n, k)
        fy0, ty = knot_spans(py, ky[0], hy, m, k)
        self.coords = PointCoordinates(px, py, (px - kx[0]) / hx, (py - ky[0]) / hy)
        self.basis = PointBasis(
            fy0.astype(np.int64),
            fx0.astype(np.int64),
            np.ascontiguousarray(local_basis(ty, k)),
            np.ascontiguousarray(local_basis(tx, k)),
            np.ascontiguousarray(local_basis(ty, k, 1) / hy),
            np.ascontiguousarray(local_basis(tx, k, 1) / hx),
        )
        self.greville = Greville(greville_abscissae(kx, k), greville_abscissae(ky, k))
        self.size = (m, n)

    @cached_property
    def incidence(self) -> Incidence:
        """Coefficient -> points (CSR); only point rounds need it."""
        m, n = self.size
        fy0, fx0 = self.basis.fy0, self.basis.fx0
        k = self.basis.bx.shape[1]
        npts = len(fy0)
        a = np.repeat(np.arange(k), k)
        b = np.tile(np.arange(k), k)
        j = ((fy0[:, None] + a) * n + fx0[:, None] + b).ravel()
        p = np.repeat(np.arange(npts), k * k)
        order = np.argsort(j, kind="stable")
        return Incidence(
            np.r_[0, np.cumsum(np.bincount(j, minlength=m * n))].astype(np.int64),
            p[order].astype(np.int64),
            np.tile(a, npts)[order].astype(np.int64),
            np.tile(b, npts)[order].astype(np.int64),
        )

    def jet(self, coef: np.ndarray, m: int, n: int, k: int) -> Jet:
        """``f`` and ``grad f`` at the points (compiled, one pass)."""
        jet = Jet(*(np.empty(len(self.coords.x)) for _ in range(3)))
        point_jet(np.ascontiguousarray(coef, dtype=float).ravel(), n, k, self.basis, jet)
        return jet


class _SignRegions:
    """Cheap topology probe: connected regions of f > 0 and f < 0 on a sampled grid.

    Sampled at ``PROBE_NODES`` nodes per knot interval (fewer on large grids,
    so that a side has about ``PROBE_MAX`` nodes); a change in either count
    means the zero set changed topology.  It can miss ovals smaller than the
    sampling step; the certified count after the fit catches those.
    """

    PROBE_NODES = 8
    PROBE_MAX = 200

    def __init__(self, layout: GridLayout):
        m, n = layout.size
        k = layout.order
        # at most about PROBE_MAX nodes a side: a large grid is probed more coarsely
        self.per = max(2, min(self.PROBE_NODES, self.PROBE_MAX // max(m, n)))
        #: the ``K`` basis values at the ``per + 1`` nodes of a knot interval, and
        #: the knot interval and node of every probe row and column
        self.sampling = Sampling(
            local_basis(np.linspace(0.0, 1.0, self.per + 1), k),
            *sample_rows(m, k, self.per),
            *sample_rows(n, k, self.per),
        )
        self.shape = (m, n)
        self.order = k

    def __call__(self, coef: np.ndarray) -> tuple[int, int]:
        m, n = self.shape
        grid = sample_grid(
            np.ascontiguousarray(coef, dtype=float).ravel(), m, n, self.order, self.sampling
        )
        # 8-connected f > 0 against 4-connected f <= 0: the dual pair of digital
        # topology, so a curve passing between diagonal nodes does not flicker
        positive, other = grid_components(grid)
        return int(positive), int(other)

    def grid(self) -> ProbeGrid:
        """Room for ``f`` on the probe grid and its regions, kept between sweep rounds."""
        shape = (len(self.sampling.iy), len(self.sampling.ix))
        return ProbeGrid(
            self.sampling, np.empty(shape), np.zeros(1, dtype=np.bool_), np.zeros(2, dtype=np.int64)
        )


def _errors(jet: Jet) -> tuple[float, float]:
    """Mean squared algebraic and first-order geometric residuals (compiled, one pass)."""
    algebraic, first_order = mean_errors(jet, GRADIENT_FLOOR)
    return float(algebraic), float(first_order)


def _next_exact_damping(damping: float, taken: bool, whole: bool, start: float) -> float:
    """Levenberg–Marquardt: lower after a whole exact step, higher after a cut-back one.

    An exact step that was not taken at all at the ``start`` damping ends them (0).
    """
    if taken and whole:
        return max(damping * EXACT_DAMPING_FACTOR, EXACT_DAMPING_FLOOR)
    if taken or damping < start:
        return min(damping / EXACT_DAMPING_FACTOR, start)
    return 0.0


def _best_of(rounds, snapshots, start_error, start):
    """The kept snapshot with the smallest error (or the start)."""
    best_error, best = start_error, np.ascontiguousarray(start, dtype=float).ravel().copy()
    for r, snap in zip(rounds, snapshots, strict=True):
        if not r.reverted and r.distance_error < best_error:
            best_error, best = r.distance_error, snap.ravel().copy()
    return best_error, best


def calibrate(
    coefficients: np.ndarray,
    layout: GridLayout,
    points: np.ndarray,
    strategy: Strategy,
    *,
    seed: int = 0,
    track: Callable[[np.ndarray], float] | None = None,
    certify: Callable[[np.ndarray], bool] | None = None,
    locate: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None = None,
) -> CalibrationResult:
    """Run a calibration strategy on a coefficient grid (normalised frame).

    Parameters
    ----------
    coefficients : numpy.ndarray
        ``(m, n)`` starting grid (DFF); not modified.
    layout : GridLayout
        Knots of the grid.
    points : numpy.ndarray
        ``(N, 2)`` raw points, all contours together.
    strategy : Strategy
        What to run.
    seed : int
        Seed of the random selection method (``1R``).
    track : callable, optional
        ``track(coefficients) -> G`` evaluated after every round, recorded as
        :attr:`RoundReport.geometric_error` (costly; for studies).
    certify : callable, optional
        ``certify(coefficients) -> bool`` run after every cycle in which some
        probe sample changed sign (for example a certified branch count); a
        failure undoes the rounds since the last state that passed and replays
        them with every round certified.  The result is certified only if
        :attr:`CalibrationResult.certified` says so (else the caller checks it).
    locate : callable, optional
        ``locate(good, bad) -> mask or None``: for coefficients ``bad`` that
        failed ``certify`` after ``good`` passed, the (flattened) coefficients
        to freeze so that the failure cannot recur; ``None`` if it cannot tell.
        Used for sweep rounds before the general bisection.

    Returns
    -------
    CalibrationResult
        Final coefficients (the kept round with the smallest projected distance
        error, :attr:`RoundReport.distance_error`), per-round reports, per-round
        coefficient snapshots and why it stopped.

    Notes
    -----
    After every round a sampled probe compares the connected sign regions of
    ``f`` with those at the start; a round that changed them is undone
    (reported with ``reverted=True``), and a whole cycle of undone rounds
    stops the calibration (``stop_reason="topology"``).  The probe's regions
    are counted by runs, and a step whose changed samples are each *simple*
    (Rosenfeld: flipping it keeps the regions) is judged without counting.
    With ``certify``, a cycle in which no probe sample changed sign is not
    certified on its own: the next check (or the caller) covers it.  A check
    that fails undoes the rounds since the last certified state (the start of
    the failing cycle when that still passes) and replays them certified; a
    round that fails is cut back to its steps before the first that broke the
    topology, whose coefficients are frozen for the rest of the calibration,
    and run again (at most ``MAX_FREEZES`` times, then undone).  With
    ``strategy.guard``, every single step is also checked before it is applied:
    the connected components of ``f > 0`` and ``f <= 0`` sampled on the knot
    intervals the step touches (``GUARD_SAMPLES`` per interval) must not change
    in number, else the step is discarded.  A sweep round guards its whole
    step on the probe's own grid (and reports the regions it leaves, so the
    probe is not run again); when a sweep round or a cycle of them fails
    ``certify``, ``locate`` names the coefficients under the new component,
    which are frozen before the round or cycle runs again.  With
    ``strategy.exact_steps`` sweep rounds try exact model steps first
    (:mod:`abff_vtk.fitting._kernels.exact`), with a damping that falls after a whole
    step and rises after a cut-back one (:func:`_next_exact_damping`); a cycle
    of exact steps that lowers neither error by ``strategy.exact_stop_ratio`` ends the
    calibration (``stop_reason="converged"``).
    """
    m, n = layout.size
    k = layout.order
    table = _PointTable(points, layout)
    coef = np.ascontiguousarray(coefficients, dtype=float).ravel().copy()
    ref_sign = np.sign(coef)
    jet = table.jet(coef, m, n, k)
    rng = np.array([(int(seed) * 0x9E3779B97F4A7C15 + 1) % 2**64], dtype=np.uint64)
    rounds: list[RoundReport] = []
    snapshots: list[np.ndarray] = []
    # projected error of ``coef`` when known (else -1), and the last sweep round's outcome
    known_distance = [-1.0]
    outcome = [None]

    frame = KnotFrame(
        float(layout.knots_x[0]), float(layout.knots_y[0]), *map(float, layout.spacing),
        UNIFORM_BASIS[k],
    )  # fmt: skip

    def distance_of() -> float:
        if known_distance[0] >= 0.0:  # the sweep round measured it
            return float(known_distance[0])
        return float(projected_error(
            coef, m, n, k, table.coords.x, table.coords.y, jet, jet, 0.0, frame, GRADIENT_FLOOR,
        ))  # fmt: skip

    _, start_first_order = _errors(jet)
    start_error = distance_of()
    best_error, best_coef = start_error, coef.copy()
    # a cycle must lower one of the two errors by ``stop_ratio`` to go on
    cycle_start_errors = (start_first_order, start_error)
    stop_reason = "max_rounds"
    geometric = strategy.distance == "geometric"
    probe = _SignRegions(layout)
    samples = local_basis(np.linspace(0.0, 1.0, GUARD_SAMPLES + 1), k)
    regions = probe(coef)
    reverted_in_row = 0
    careful = False  # certify every round while replaying a cycle that failed certification
    passed = None  # coefficients that last passed ``certify``
    safe_coef, safe_rounds = coef.copy(), 0  # the last certified state (the start passes)
    safe_errors = cycle_start_errors  # and the stop rule's reference there
    cycle_quiet = [True]  # no probe sample changed sign in this cycle's sweep rounds
    frozen = np.zeros(m * n, dtype=np.bool_)  # coefficients whose step broke the topology
    stop_sel = np.full(16, -1, dtype=np.int64)
    resting = np.zeros(m * n, dtype=np.bool_)  # held by the guard for the rest of a cycle

    # a sweep round guards its whole step on the probe's own grid: ``f`` there, kept
    # from one sweep round to the next while valid, and the regions it leaves
    probe_grid = probe.grid()
    at_reference = [True]  # the probe regions of ``coef`` are the start's
    swept = [False]  # the last round was a sweep round: its regions are known
    # damping of the exact model steps of sweep rounds (Levenberg–Marquardt); 0: off
    exact_damping = [float(strategy.damping) if strategy.exact_steps else 0.0]
    all_exact = [False]  # every round of the cycle took its exact model step

    def run_round(r: int, limit: int) -> np.ndarray:
        stats = np.zeros(6, dtype=np.int64)
        swept[0] = False
        if strategy.selection[r] == SWEEP:
            probe_grid.regions[:] = regions  # the round starts with the reference regions
            settings = SweepSettings(
                geometric, strategy.decision[r] == "modify", float(strategy.damping),
                # a replay cut at ``limit`` changes must follow the sweeps' order
                exact_damping[0] if limit == _NO_LIMIT else 0.0,
                GRADIENT_FLOOR, bool(strategy.guard), limit, MAX_SWEEPS, SWEEP_TOLERANCE,
                SWEEP_RELAXATION,
            )  # fmt: skip
            outcome[0] = sweep_round(
                coef, ref_sign, m, n, k, table.coords, table.basis, jet, frame, settings,
                probe_grid, frozen, resting, at_reference[0], known_distance[0], stats, stop_sel,
            )  # fmt: skip
            known_distance[0] = outcome[0].distance
            swept[0] = True
            cycle_quiet[0] &= outcome[0].quiet
            return stats
        known_distance[0] = -1.0  # point rounds do not measure it, nor keep the guard grid
        cycle_quiet[0] = False
        probe_grid.ready[0] = False
        settings = PointSettings(
            method_code(strategy.selection[r]),
            strategy.objective[r] == "influenced",
            geometric,
            strategy.decision[r] == "modify",
            strategy.order[r] == "dynamic",
            strategy.skip == "accepted",
            float(strategy.damping), GRADIENT_FLOOR, bool(strategy.guard), limit,
        )  # fmt: skip
        point_round(
            coef, ref_sign, m, n, k, table.coords, table.basis, jet, table.incidence,
            table.greville, settings, samples, rng, frozen, stats, stop_sel,
        )  # fmt: skip
        stats[bundles.TRIED] = stats[bundles.ATTEMPTED]
        return stats

    def topology_kept(careful: bool) -> bool:
        now = tuple(int(v) for v in probe_grid.regions) if swept[0] else probe(coef)
        changed = now != regions
        at_reference[0] = not changed  # (the round is undone if this is not kept)
        if certify is not None and (changed or careful):
            # the sampled probe can be fooled by slivers thinner than
            # its step: let the certified count decide
            return certify(coef.reshape(m, n))
        return not changed

    def restart(before: np.ndarray, rng_before: np.ndarray) -> None:
        nonlocal jet
        coef[:] = before
        known_distance[0] = -1.0
        probe_grid.ready[0] = False
        at_reference[0] = False  # not known: count the regions
        rng[:] = rng_before
        resting[:] = resting_before
        jet = table.jet(coef, m, n, k)

    index = 0
    for cycle in range(int(strategy.cycles)):
        cycle_quiet[0] = True
        cycle_coef, cycle_rounds = coef.copy(), len(rounds)
        all_exact[0] = exact_damping[0] > 0.0
        resting[:] = False
        for r in range(strategy.rounds):
            t0 = time.perf_counter()
            before = coef.copy()
            rng_before = rng.copy()
            resting_before = resting.copy()

            stats = run_round(r, _NO_LIMIT)
            reverted = not topology_kept(careful)
            sweeping = strategy.selection[r] == SWEEP
            for _ in range(MAX_FREEZES if sweeping and locate is not None else 0):
                if not reverted:
                    break
                # freeze the coefficients under the new component and run the round again
                mask = locate(before.reshape(m, n), coef.reshape(m, n))
                if mask is None or not np.any(mask & ~frozen):
                    break
                frozen |= mask
                restart(before, rng_before)
                stats = run_round(r, _NO_LIMIT)
                reverted = not topology_kept(careful)
            for _ in range(MAX_FREEZES if strategy.guard else 0):
                if not reverted:
                    break
                # find the first step that broke the topology (bisection over
                # the number of attempted steps), freeze its coefficients for
                # the rest of the calibration, and run the round again
                lo, hi = 0, int(stats[bundles.TRIED])
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    restart(before, rng_before)
                    run_round(r, mid)
                    if topology_kept(careful):
                        lo = mid
                    else:
                        hi = mid
                restart(before, rng_before)
                stop_sel[:] = -1
                run_round(r, lo)
                frozen[stop_sel[stop_sel >= 0]] = True
                restart(before, rng_before)
                stats = run_round(r, _NO_LIMIT)
                reverted = not topology_kept(careful)
            if reverted:
                restart(before, rng_before)
            if exact_damping[0] > 0.0 and sweeping:
                exact_damping[0] = _next_exact_damping(
                    exact_damping[0],
                    not reverted and outcome[0].exact,
                    outcome[0].scale == 1.0,
                    float(strategy.damping),
                )
                all_exact[0] &= not reverted and outcome[0].exact
            if reverted:
                reverted_in_row += 1
            else:
                reverted_in_row = 0
            if reverted or r == strategy.rounds - 1:
                # re-evaluate from the coefficients (the rounds update f and
                # grad f incrementally; once a cycle this also clears any drift)
                jet = table.jet(coef, m, n, k)
            algebraic, first_order = _errors(jet)
            distance = distance_of()
            known_distance[0] = distance
            seconds = time.perf_counter() - t0
            tracked = track(coef.reshape(m, n).copy()) if track is not None else None
            rounds.append(
                RoundReport(
                    index,
                    strategy.selection[r],
                    strategy.decision[r],
                    int(stats[bundles.ATTEMPTED]),
                    int(stats[bundles.ACCEPTED]),
                    int(stats[bundles.DISCARDED]),
                    int(stats[bundles.MODIFIED]),
                    int(stats[bundles.SKIPPED]),
                    algebraic,
                    first_order,
                    tracked,
                    seconds,
                    bool(reverted),
                    distance,
                )  # fmt: skip
            )
            snapshots.append(coef.reshape(m, n).copy())
            if distance < best_error and not reverted:
                best_error, best_coef = distance, coef.copy()
            index += 1
            if reverted_in_row >= strategy.rounds:
                stop_reason = "topology"
                break
        # a cycle in which no probe sample changed sign is certified with a later one
        # (the result is always certified: here, or by ``fit`` at the end)
        checked = certify is not None and not careful and not cycle_quiet[0]
        if checked and not certify(coef.reshape(m, n)):
            passed = None
            if safe_rounds < cycle_rounds and certify(cycle_coef.reshape(m, n)):
                # the uncertified cycles before this one were fine: undo this one only
                safe_coef, safe_rounds, safe_errors = cycle_coef, cycle_rounds, cycle_start_errors
            if locate is not None and all(s == SWEEP for s in strategy.selection):
                mask = locate(safe_coef.reshape(m, n), coef.reshape(m, n))
                if mask is not None:
                    frozen |= mask
            # undo the cycles since the last certified state and replay, certifying every round
            coef[:] = safe_coef
            cycle_start_errors = safe_errors
            known_distance[0] = -1.0
            probe_grid.ready[0] = False
            at_reference[0] = False
            rounds[safe_rounds:] = [
                RoundReport(**{**r.__dict__, "reverted": True}) for r in rounds[safe_rounds:]
            ]
            for i in range(safe_rounds, len(snapshots)):
                snapshots[i] = safe_coef.reshape(m, n).copy()
            best_error, best_coef = _best_of(rounds, snapshots, start_error, coefficients)
            jet = table.jet(coef, m, n, k)
            careful = True
            reverted_in_row = 0
            continue
        if checked or careful:
            # certified now (a careful cycle certified every round it kept)
            passed = coef.copy()
            safe_coef, safe_rounds = coef.copy(), len(rounds)
            safe_errors = None  # this cycle's errors, set below
        careful = False  # the replayed cycle passed round by round: back to cycle checks
        if stop_reason == "topology":
            break
        cycle_errors = (rounds[-1].first_order_error, rounds[-1].distance_error)
        if strategy.stop_ratio is not None and cycle < strategy.cycles - 1:
            # exact rounds solve their models: gaining less than exact_stop_ratio
            # in a cycle of them is a (local) optimum, not a slow descent
            ratio = strategy.stop_ratio
            if all_exact[0]:
                ratio = max(ratio, strategy.exact_stop_ratio)
            if all(
                now <= 0 or was / max(now, 1e-300) < ratio
                for was, now in zip(cycle_start_errors, cycle_errors, strict=True)
            ):
                stop_reason = "converged"
                break
        cycle_start_errors = tuple(map(min, cycle_start_errors, cycle_errors))
        if safe_errors is None:
            safe_errors = cycle_start_errors
    certified = passed is not None and np.array_equal(passed, best_coef)
    return CalibrationResult(
        best_coef.reshape(m, n), tuple(rounds), tuple(snapshots), stop_reason, certified
    )
