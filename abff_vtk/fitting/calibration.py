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
from typing import NamedTuple

import numpy as np

from .._native import kernel
from ._kernels import bundles
from ._kernels.bundles import ACCEPTED, ATTEMPTED, DISCARDED, MODIFIED, SKIPPED, SWEEP, TRIED
from ._kernels.inputs import (
    GRADIENT_FLOOR,
    PointTable,
    SignRegions,
    guard_samples,
    point_settings,
    sweep_settings,
)
from .layout import GridLayout
from .selection import PLUGIN_CODE_BASE, method_code
from .strategy import Strategy

__all__ = [
    "Calibration",
    "CalibrationResult",
    "RoundReport",
    "calibrate",
    "distance_error",
    "gradient_scale",
]

mean_errors = kernel("mean_errors")
projected_error = kernel("projected_error")
point_round = kernel("point_round")
sweep_round = kernel("sweep_round")

#: Exact sweep steps (Levenberg–Marquardt): the damping falls by this factor after
#: a whole exact step, rises by its inverse after a cut-back one, and stays
#: above the floor; an exact step that fails at the strategy's damping ends them.
EXACT_DAMPING_FACTOR = 0.1
EXACT_DAMPING_FLOOR = 1e-8


def next_exact_damping(damping: float, taken: bool, whole: bool, start: float) -> float:
    """Levenberg–Marquardt: lower after a whole exact step, higher after a cut-back one.

    An exact step that was not taken at all at the ``start`` damping ends them (0).
    """
    if taken and whole:
        return max(damping * EXACT_DAMPING_FACTOR, EXACT_DAMPING_FLOOR)
    if taken or damping < start:
        return min(damping / EXACT_DAMPING_FACTOR, start)
    return 0.0


_NO_LIMIT = np.iinfo(np.int64).max
#: Coefficient sets frozen at most per round before the round is undone.
MAX_FREEZES = 3
#: The ``stats`` slots a round reports, in :class:`RoundReport`'s order.
_REPORTED = (ATTEMPTED, ACCEPTED, DISCARDED, MODIFIED, SKIPPED)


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


def _errors(jet: bundles.Jet) -> tuple[float, float]:
    """Mean squared algebraic and first-order geometric residuals (compiled, one pass)."""
    algebraic, first_order = mean_errors(jet, GRADIENT_FLOOR)
    return float(algebraic), float(first_order)


def distance_error(coefficients: np.ndarray, layout: GridLayout, points: np.ndarray) -> float:
    """The projected distance error of ``coefficients``, as calibration judges its rounds.

    The mean squared distance from ``points`` to ``f = 0`` along Newton steps
    on ``grad f`` (:func:`~abff_vtk.fitting._kernels.evaluation.projected_error`;
    normalised frame), the measure :attr:`RoundReport.distance_error` gives.
    """
    m, n = layout.size
    table = PointTable(points, layout)
    coef = np.ascontiguousarray(coefficients, dtype=float).ravel()
    jet = table.jet(coef, m, n, layout.order)
    x, y = table.coords.x, table.coords.y
    return float(projected_error(
        coef, m, n, layout.order, x, y, jet, jet, 0.0, table.frame, GRADIENT_FLOOR
    ))  # fmt: skip


def gradient_scale(coefficients: np.ndarray, layout: GridLayout, points: np.ndarray) -> float:
    """The median of ``|grad f|`` at ``points`` (normalised frame).

    Calibration minimises distances along ``f / |grad f|``, which leave the
    scale of ``f`` free: dividing the coefficients by this scale changes
    neither the zero set nor any distance, and gives ``|grad f| = 1`` at the
    median point, so that ``f`` reads as a signed distance there.
    """
    m, n = layout.size
    table = PointTable(points, layout)
    coef = np.ascontiguousarray(coefficients, dtype=float).ravel()
    _, gx, gy = table.jet(coef, m, n, layout.order)
    return float(np.median(np.hypot(gx, gy)))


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
    (:mod:`abff_vtk.fitting._kernels.exact`), with a damping that falls after a
    whole step and rises after a cut-back one
    (:func:`next_exact_damping`); a cycle
    of exact steps that lowers neither error by ``strategy.exact_stop_ratio`` ends the
    calibration (``stop_reason="converged"``).
    """
    return Calibration(coefficients, layout, points, strategy, seed, track, certify, locate).run()


class _RoundStart(NamedTuple):
    """What a round started from: a repair replays the round from here."""

    coef: np.ndarray
    rng: np.ndarray
    resting: np.ndarray


class Calibration:
    """A calibration in progress, advanced cycle by cycle (:func:`calibrate` in one go).

    Built with the arguments of :func:`calibrate`; :meth:`advance` runs
    cycles, :attr:`best_error` is the projected distance error of the best
    round so far, :meth:`result` the :class:`CalibrationResult` so far.  Fits
    that calibrate several starts run each a few cycles and finish only the
    one in the lead (:func:`abff_vtk.fitting.fixed.fit_fixed_size`).  Its state
    is held as attributes, one method per step.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.fitting.dff import fit_distance_field
    >>> from abff_vtk.fitting.layout import GridLayout
    >>> from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY
    >>> t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    >>> star = (0.4 + 0.1 * np.cos(5 * t))[:, None] * np.c_[np.cos(t), np.sin(t)]
    >>> layout = GridLayout.around([star], order=3, size=(9, 9), margin=0.1)
    >>> run = Calibration(fit_distance_field([star], layout), layout, star, GEOMETRIC_STRATEGY)
    >>> run.advance(1), run.cycles_run
    (False, 1)
    >>> first = run.best_error
    >>> run.advance()
    True
    >>> bool(run.best_error <= first)
    True
    """

    def __init__(
        self, coefficients, layout, points, strategy, seed=0, track=None, certify=None,
        locate=None,
    ):  # fmt: skip
        self._cycle = 0
        self._finished = False
        self.strategy, self.track, self.certify, self.locate = strategy, track, certify, locate
        self.start = coefficients
        self.m, self.n = layout.size
        self.k = layout.order
        self.table = PointTable(points, layout)
        self.coef = np.ascontiguousarray(coefficients, dtype=float).ravel().copy()
        self.ref_sign = np.sign(self.coef)
        self.jet = self.table.jet(self.coef, self.m, self.n, self.k)
        self.rng = np.array([(int(seed) * 0x9E3779B97F4A7C15 + 1) % 2**64], dtype=np.uint64)
        self.rounds: list[RoundReport] = []
        self.snapshots: list[np.ndarray] = []
        # the strategy's "geometric" distance: residuals f / |grad f|, first-order distances
        self.distance_residuals = strategy.distance == "geometric"
        self.samples = guard_samples(self.k)
        self.probe = SignRegions(layout)
        self.regions = self.probe(self.coef)  # the reference regions
        # a sweep round guards its whole step on the probe's own grid: ``f`` there, kept
        # from one sweep round to the next while valid, and the regions it leaves
        self.probe_grid = self.probe.grid()
        self.at_reference = True  # the probe regions of ``coef`` are the start's
        self.swept = False  # the last round was a sweep round: its regions are known
        self.known_distance = -1.0  # projected error of ``coef`` when known (else -1)
        self.outcome: bundles.SweepOutcome | None = None  # of the last sweep round
        self.frozen = np.zeros(self.m * self.n, dtype=np.bool_)  # broke the topology
        self.resting = np.zeros(self.m * self.n, dtype=np.bool_)  # held for the cycle
        self.stop_sel = np.full(16, -1, dtype=np.int64)
        # damping of the exact model steps of sweep rounds (Levenberg–Marquardt); 0: off
        self.exact_damping = float(strategy.damping) if strategy.exact_steps else 0.0
        self.all_exact = False  # every round of the cycle took its exact model step
        self.cycle_quiet = True  # no probe sample changed sign in this cycle's sweep rounds
        self.careful = False  # certify every round while replaying a cycle that failed
        self.passed = None  # coefficients that last passed ``certify``
        self.reverted_in_row = 0
        self.stop_reason = "max_rounds"
        _, first_order = _errors(self.jet)
        self.start_error = self.distance()
        self.best_error, self.best_coef = self.start_error, self.coef.copy()
        # a cycle must lower one of the two errors by ``stop_ratio`` to go on
        self.cycle_start_errors = (first_order, self.start_error)
        # the last certified state (the start passes) and the stop rule's reference there
        self.safe_coef, self.safe_rounds = self.coef.copy(), 0
        self.safe_errors = self.cycle_start_errors

    def distance(self) -> float:
        """The projected distance error of ``coef`` (measured by the sweep round if known)."""
        if self.known_distance >= 0.0:
            return float(self.known_distance)
        x, y = self.table.coords.x, self.table.coords.y
        return float(projected_error(
            self.coef, self.m, self.n, self.k, x, y, self.jet, self.jet, 0.0, self.table.frame,
            GRADIENT_FLOOR,
        ))  # fmt: skip

    def run_round(self, r: int, limit: int) -> np.ndarray:
        """Round ``r`` of the cycle, at most ``limit`` changes; returns its ``stats``."""
        s, table = self.strategy, self.table
        stats = np.zeros(6, dtype=np.int64)
        self.swept = False
        if s.selection[r] == SWEEP:
            self.probe_grid.regions[:] = self.regions  # it starts with the reference regions
            # a replay cut at ``limit`` changes must follow the sweeps' order: no exact step
            exact = self.exact_damping if limit == _NO_LIMIT else 0.0
            settings = sweep_settings(s, r, self.distance_residuals, limit, exact)
            self.outcome = sweep_round(
                self.coef, self.ref_sign, self.m, self.n, self.k, table.coords, table.basis,
                self.jet, table.frame, settings, self.probe_grid, self.frozen, self.resting,
                self.at_reference, self.known_distance, stats, self.stop_sel,
            )  # fmt: skip
            self.known_distance = self.outcome.distance
            self.swept = True
            self.cycle_quiet &= self.outcome.quiet
            return stats
        self.known_distance = -1.0  # point rounds do not measure it, nor keep the guard grid
        self.cycle_quiet = False
        self.probe_grid.ready[0] = False
        settings = point_settings(s, r, self.distance_residuals, limit)
        # a plugin's selection method runs in numba's object mode, which only the JIT has
        plugin = method_code(s.selection[r]) >= PLUGIN_CODE_BASE
        (point_round.jit if plugin else point_round)(
            self.coef, self.ref_sign, self.m, self.n, self.k, table.coords, table.basis,
            self.jet, table.incidence, table.greville, settings, self.samples, self.rng,
            self.frozen, stats, self.stop_sel,
        )  # fmt: skip
        stats[TRIED] = stats[ATTEMPTED]
        return stats

    def topology_kept(self) -> bool:
        """Whether the round kept the probe's regions (or, if told, the certificate)."""
        if self.swept:  # the sweep round counted them
            now = tuple(self.probe_grid.regions.tolist())
        else:
            now = self.probe(self.coef)
        changed = now != self.regions
        self.at_reference = not changed  # (the round is undone if this is not kept)
        if self.certify is not None and (changed or self.careful):
            # the sampled probe can be fooled by slivers thinner than
            # its step: let the certified count decide
            return self.certify(self.coef.reshape(self.m, self.n))
        return not changed

    def reset_to(self, coef: np.ndarray) -> None:
        """``coef`` set from outside a round: what the rounds knew of it is gone."""
        self.coef[:] = coef
        self.known_distance = -1.0
        self.probe_grid.ready[0] = False
        self.at_reference = False  # not known: count the regions
        self.jet = self.table.jet(self.coef, self.m, self.n, self.k)

    def restart(self, start: _RoundStart) -> None:
        """Back to where the round started."""
        self.reset_to(start.coef)
        self.rng[:] = start.rng
        self.resting[:] = start.resting

    def repaired(self, r: int, start: _RoundStart, stats, reverted: bool, freeze):
        """While the round broke the topology, ``freeze`` coefficients and run it again.

        At most ``MAX_FREEZES`` times; ``freeze(r, start, stats)`` is ``False``
        when it has nothing (new) to freeze.  Returns the last ``stats, reverted``.
        """
        for _ in range(MAX_FREEZES):
            if not reverted or not freeze(r, start, stats):
                break
            self.restart(start)
            stats = self.run_round(r, _NO_LIMIT)
            reverted = not self.topology_kept()
        return stats, reverted

    def freeze_located(self, r: int, start: _RoundStart, stats) -> bool:
        """Freeze the coefficients under the new component (``locate``)."""
        m, n = self.m, self.n
        mask = self.locate(start.coef.reshape(m, n), self.coef.reshape(m, n))
        if mask is None or not np.any(mask & ~self.frozen):
            return False
        self.frozen |= mask
        return True

    def freeze_bisected(self, r: int, start: _RoundStart, stats) -> bool:
        """Freeze the coefficients of the first step that broke the topology.

        Found by bisection over the number of attempted steps; they stay frozen
        for the rest of the calibration.
        """
        lo, hi = 0, int(stats[TRIED])
        while hi - lo > 1:
            mid = (lo + hi) // 2
            self.restart(start)
            self.run_round(r, mid)
            if self.topology_kept():
                lo = mid
            else:
                hi = mid
        self.restart(start)
        self.stop_sel[:] = -1
        self.run_round(r, lo)
        self.frozen[self.stop_sel[self.stop_sel >= 0]] = True
        return True

    def calibration_round(self, r: int) -> None:
        """Round ``r`` of the cycle with its repairs, reported."""
        s = self.strategy
        t0 = time.perf_counter()
        start = _RoundStart(self.coef.copy(), self.rng.copy(), self.resting.copy())
        stats = self.run_round(r, _NO_LIMIT)
        reverted = not self.topology_kept()
        sweeping = s.selection[r] == SWEEP
        if reverted and sweeping and self.locate is not None:
            stats, reverted = self.repaired(r, start, stats, reverted, self.freeze_located)
        if reverted and s.guard:
            stats, reverted = self.repaired(r, start, stats, reverted, self.freeze_bisected)
        if reverted:
            self.restart(start)
        if self.exact_damping > 0.0 and sweeping:
            exact = not reverted and self.outcome.exact
            self.exact_damping = next_exact_damping(
                self.exact_damping, exact, self.outcome.scale == 1.0, float(s.damping)
            )
            self.all_exact &= exact
        self.reverted_in_row = self.reverted_in_row + 1 if reverted else 0
        if reverted or r == s.rounds - 1:
            # re-evaluate from the coefficients (the rounds update f and
            # grad f incrementally; once a cycle this also clears any drift)
            self.jet = self.table.jet(self.coef, self.m, self.n, self.k)
        algebraic, first_order = _errors(self.jet)
        distance = self.distance()
        self.known_distance = distance
        seconds = time.perf_counter() - t0
        shaped = self.coef.reshape(self.m, self.n)
        tracked = self.track(shaped.copy()) if self.track is not None else None
        counts = [stats.item(i) for i in _REPORTED]  # Python ints
        self.rounds.append(RoundReport(
            len(self.rounds), s.selection[r], s.decision[r], *counts, algebraic, first_order,
            tracked, seconds, bool(reverted), distance,
        ))  # fmt: skip
        self.snapshots.append(shaped.copy())
        if distance < self.best_error and not reverted:
            self.best_error, self.best_coef = distance, self.coef.copy()

    def undo_uncertified(self, cycle_coef: np.ndarray, cycle_rounds: int) -> None:
        """Undo the cycles since the last certified state, to replay them certifying every round."""
        m, n = self.m, self.n
        self.passed = None
        if self.safe_rounds < cycle_rounds and self.certify(cycle_coef.reshape(m, n)):
            # the uncertified cycles before this one were fine: undo this one only
            self.safe_coef, self.safe_rounds = cycle_coef, cycle_rounds
            self.safe_errors = self.cycle_start_errors
        if self.locate is not None and all(x == SWEEP for x in self.strategy.selection):
            mask = self.locate(self.safe_coef.reshape(m, n), self.coef.reshape(m, n))
            if mask is not None:
                self.frozen |= mask
        self.reset_to(self.safe_coef)
        self.cycle_start_errors = self.safe_errors
        safe = self.safe_rounds
        self.rounds[safe:] = [
            RoundReport(**{**x.__dict__, "reverted": True}) for x in self.rounds[safe:]
        ]
        for i in range(safe, len(self.snapshots)):
            self.snapshots[i] = self.safe_coef.reshape(m, n).copy()
        self.best_error, self.best_coef = _best_of(
            self.rounds, self.snapshots, self.start_error, self.start
        )
        self.careful = True
        self.reverted_in_row = 0

    def converged(self, cycle: int) -> bool:
        """Whether the cycle gained too little to go on (and moves the stop rule's reference)."""
        s = self.strategy
        cycle_errors = (self.rounds[-1].first_order_error, self.rounds[-1].distance_error)
        if s.stop_ratio is not None and cycle < s.cycles - 1:
            # exact rounds solve their models: gaining less than exact_stop_ratio
            # in a cycle of them is a (local) optimum, not a slow descent
            ratio = max(s.stop_ratio, s.exact_stop_ratio) if self.all_exact else s.stop_ratio
            if all(
                now <= 0 or was / max(now, 1e-300) < ratio
                for was, now in zip(self.cycle_start_errors, cycle_errors, strict=True)
            ):
                return True
        self.cycle_start_errors = tuple(map(min, self.cycle_start_errors, cycle_errors))
        if self.safe_errors is None:
            self.safe_errors = self.cycle_start_errors
        return False

    @property
    def finished(self) -> bool:
        """Whether the strategy's cycles have stopped (or all ran)."""
        return self._finished

    @property
    def cycles_run(self) -> int:
        """How many cycles have run (a replayed cycle counts once)."""
        return self._cycle

    def advance(self, cycles: int | None = None) -> bool:
        """Run up to ``cycles`` more cycles (all that remain if ``None``); whether it finished.

        Running a calibration in several calls gives the same result as in
        one: the state between cycles is kept whole.
        """
        s, m, n = self.strategy, self.m, self.n
        todo = int(s.cycles) if cycles is None else int(cycles)
        while todo > 0 and not self._finished:
            cycle = self._cycle
            self._cycle += 1
            todo -= 1
            if self._cycle >= int(s.cycles):
                self._finished = True
            self.cycle_quiet = True
            cycle_coef, cycle_rounds = self.coef.copy(), len(self.rounds)
            self.all_exact = self.exact_damping > 0.0
            self.resting[:] = False
            for r in range(s.rounds):
                self.calibration_round(r)
                if self.reverted_in_row >= s.rounds:
                    self.stop_reason = "topology"
                    break
            # a cycle in which no probe sample changed sign is certified with a later one
            # (the result is always certified: here, or by ``fit`` at the end)
            checked = self.certify is not None and not self.careful and not self.cycle_quiet
            if checked and not self.certify(self.coef.reshape(m, n)):
                self.undo_uncertified(cycle_coef, cycle_rounds)
                continue
            if checked or self.careful:
                # certified now (a careful cycle certified every round it kept)
                self.passed = self.coef.copy()
                self.safe_coef, self.safe_rounds = self.coef.copy(), len(self.rounds)
                self.safe_errors = None  # this cycle's errors, set below
            self.careful = False  # the replayed cycle passed round by round: back to cycles
            if self.stop_reason == "topology":
                self._finished = True
                break
            if self.converged(cycle):
                self.stop_reason = "converged"
                self._finished = True
                break
        return self._finished

    def result(self) -> CalibrationResult:
        """The calibration so far: the best kept round (see :func:`calibrate`)."""
        m, n = self.m, self.n
        certified = self.passed is not None and np.array_equal(self.passed, self.best_coef)
        return CalibrationResult(
            self.best_coef.reshape(m, n).copy(), tuple(self.rounds), tuple(self.snapshots),
            self.stop_reason, certified,
        )  # fmt: skip

    def run(self) -> CalibrationResult:
        """The cycles of the strategy until they stop; the result."""
        self.advance()
        return self.result()
