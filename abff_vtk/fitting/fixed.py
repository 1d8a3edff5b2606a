"""A fit at a fixed grid size: the start (DFF) or AF, then ABFF's calibration, then the report.

The fit runs in a normalised frame (the points' bounding box centred, its
larger side 1) and the curve is mapped back to the input's units at the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ..errors import FitError
from ..measures import _measure, geometric_error
from ..points import Frame, thinned
from ..spline import ImplicitBSpline
from ..zeroset import ZeroSet
from .af import fit_algebraic
from .calibration import Calibration, RoundReport, distance_error, gradient_scale
from .layout import GridLayout
from .options import DEFAULT_MAX_SIZE, ABFFOptions, AFOptions
from .result import FitReport, FitResult
from .sizing import CalibrationStart, distance_start, layout_zeros, representable_size
from .starts import starts_of

__all__ = [
    "CALIBRATION_CELLS",
    "RACE_CYCLES",
    "THIN_ABOVE",
    "calibration_points",
    "fit_fixed_size",
    "gradient_spread",
]

#: Above this many points, calibration runs on a thinned set: the first point of each
#: square cell of a ``1 / CALIBRATION_CELLS`` knot interval (:func:`calibration_points`).
#: A round's normal equations visit every point, so at 10^5 points calibration cost
#: 5.1 s on all and 0.26 s on the 3 572 thinned ones, with G at the precision floor
#: either way (6.3e-17 against 2.5e-17); with noise of 1e-3 of the box, 0.93 s on 17 142
#: points against 5.8 s, G 0.2 % higher (``benchmarks/thinning_study.py``).  At 10^4
#: noisy points on 17 x 17 thinning cost 5.5 % of G for 0.06 s: not worth it there.
THIN_ABOVE = 20_000

#: Points :func:`gradient_spread` evaluates at most (evenly spaced along the input).
SPREAD_POINTS = 4096

#: Cells per knot interval (on each axis) of the thinned calibration points.
CALIBRATION_CELLS = 16

#: Calibration cycles every start runs before only the one in the lead goes on
#: (``ABFFOptions(start="best")``): measured on the precision benchmark's 96 shapes
#: (``benchmarks/start_race.py``).
RACE_CYCLES = 4


def _to_input(
    curve_coef: np.ndarray, layout: GridLayout, frame: Frame, metadata=None
) -> ImplicitBSpline:
    kx = layout.knots_x * frame.scale + frame.centre[0]
    ky = layout.knots_y * frame.scale + frame.centre[1]
    return ImplicitBSpline(layout.order, kx, ky, curve_coef * frame.scale, metadata or {})


_zeros = layout_zeros  # the zero set of coefficients on a layout (its former name here)


class _ZeroSets:
    """Zero sets of coefficient grids on one layout, the last few remembered.

    The topology checks compute the zero set of the coefficients a fit ends
    with; the report reuses it instead of computing it again.
    """

    _KEEP = 4

    def __init__(self, layout: GridLayout) -> None:
        self.layout = layout
        self._known: list[tuple[np.ndarray, ZeroSet]] = []

    def remember(self, coef: np.ndarray, zeros: ZeroSet) -> ZeroSet:
        self._known = [(np.array(coef, copy=True), zeros), *self._known[: self._KEEP - 1]]
        return zeros

    def __call__(self, coef: np.ndarray) -> ZeroSet:
        for known, zeros in self._known:
            if np.array_equal(known, coef):
                return zeros
        return self.remember(coef, layout_zeros(coef, self.layout))


def _keeps(zeros: ZeroSet, target: int, need_certified: bool) -> bool:
    """At most ``target`` components, certified if the start was."""
    return zeros.count <= target and (zeros.certified or not need_certified)


def _spurious_coefficients(
    good: np.ndarray, bad: np.ndarray, layout: GridLayout, target: int, zeros=None
) -> np.ndarray | None:
    """Coefficients under the zero-set components of ``bad`` that ``good`` does not have.

    Every component of ``good`` votes, vertex by vertex, for the nearest
    component of ``bad``; a component of ``bad`` that wins no vote is new.
    Returns a flattened mask of the coefficients whose support meets a new
    component's bounding box (grown by half a knot interval), or ``None`` when
    ``bad`` has no more than ``target`` components (it failed on being
    uncertified, which has no place).
    """
    from scipy.spatial import cKDTree

    zeros = zeros or (lambda c: layout_zeros(c, layout))
    zb = zeros(bad)
    if zb.count <= target:
        return None
    zg = zeros(good)
    labels = np.concatenate([np.full(len(c), i) for i, c in enumerate(zb.components)])
    tree = cKDTree(np.concatenate(zb.components))
    won = np.zeros(zb.count, dtype=bool)
    for comp in zg.components:
        _, nearest = tree.query(comp)
        won[np.bincount(labels[nearest], minlength=zb.count).argmax()] = True
    m, n = layout.size
    k = layout.order
    kx, ky = layout.knots_x, layout.knots_y
    hx, hy = layout.spacing
    mask = np.zeros((m, n), dtype=bool)
    for comp in (c for c, w in zip(zb.components, won, strict=True) if not w):
        x0, y0 = comp.min(axis=0) - 0.5 * np.array([hx, hy])
        x1, y1 = comp.max(axis=0) + 0.5 * np.array([hx, hy])
        cols = (kx[k : n + k] > x0) & (kx[:n] < x1)
        rows = (ky[k : m + k] > y0) & (ky[:m] < y1)
        mask |= rows[:, None] & cols[None, :]
    return mask.ravel()


def _last_good(best, snapshots, start, layout, keeps) -> tuple[np.ndarray, int]:
    """The calibrated coefficients if ``keeps(coefficients)`` (the topology test).

    Otherwise the latest round snapshot that keeps the count (found by
    galloping back then bisecting, assuming a broken topology stays broken),
    or the start; also returns how many rounds were given up.
    """
    if keeps(best):
        return best, 0
    good = lambda i: i < 0 or keeps(snapshots[i])  # noqa: E731
    hi = len(snapshots) - 1  # known bad or unknown
    step = 1
    lo = hi - step
    while lo >= 0 and not good(lo):
        hi, step = lo, step * 2
        lo = hi - step
    lo = max(lo, -1)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if good(mid):
            lo = mid
        else:
            hi = mid
    return (start if lo < 0 else snapshots[lo]), len(snapshots) - 1 - lo


class _Calibrated(NamedTuple):
    """The calibration of one start, topology checked."""

    coefficients: np.ndarray
    rounds: tuple[RoundReport, ...]
    stop_reason: str
    rolled_back: int
    start: str
    #: (has a component count other than the contours', projected distance error)
    rank: tuple[bool, float]


class _Run(NamedTuple):
    """A calibration of one start under way, with the topology it must keep."""

    start: CalibrationStart
    calibration: Calibration
    certify: Callable[[np.ndarray], bool]


def _run(
    start: CalibrationStart,
    layout: GridLayout,
    points: np.ndarray,
    options: ABFFOptions,
    frame: Frame,
    zeros: _ZeroSets,
    expected: int,
) -> _Run:
    """A calibration from ``start`` that may not add a branch to it (normalised frame).

    The topology to keep is the start's: at most its certified component
    count (and at least the contours').
    """
    order = layout.order
    zeros.remember(start.coefficients, start.zeros)
    target = max(start.zeros.count, expected)
    track = None
    if options.track_error:

        def track(c):
            curve = ImplicitBSpline(order, layout.knots_x, layout.knots_y, c)
            return geometric_error(curve, points).G * frame.scale**2

    def certify(c):
        return _keeps(zeros(c), target, start.zeros.certified)

    def locate(good, bad):
        return _spurious_coefficients(good, bad, layout, target, zeros)

    calibration = Calibration(
        start.coefficients, layout, points, options.strategy, seed=options.seed, track=track,
        certify=certify, locate=locate,
    )  # fmt: skip
    return _Run(start, calibration, certify)


def _finished(run: _Run, layout: GridLayout, points: np.ndarray, zeros, expected) -> _Calibrated:
    """Run ``run`` to its end, topology checked.

    A calibration whose last rounds cannot be certified is rolled back to the
    latest round that can.
    """
    run.calibration.advance()
    cal = run.calibration.result()
    stop_reason = cal.stop_reason
    if cal.certified:
        coef, rolled_back = cal.coefficients, 0
    else:
        coef, rolled_back = _last_good(
            cal.coefficients, cal.snapshots, run.start.coefficients, layout, run.certify
        )
    if rolled_back:
        stop_reason = "topology"
    rank = (zeros(coef).count != expected, distance_error(coef, layout, points))
    return _Calibrated(coef, cal.rounds, stop_reason, rolled_back, run.start.name, rank)


def _unconstrained(run: _Run, expected: int) -> bool:
    """Whether ``run``'s race cycles kept the expected topology with no constraint binding.

    True when its start has the expected certified component count and no
    step of its first :data:`RACE_CYCLES` cycles was set to zero by the sign
    rule or refused by the topology guard.  The algebraic start exists for
    calibrations the sign rule holds back (a tip the start cut off); a
    calibration that nothing held back gains little from it.
    """
    start = run.start.zeros
    rounds = run.calibration.rounds
    held = sum(r.modified + r.discarded for r in rounds)
    return start.count == expected and start.certified and held == 0 and bool(rounds)


def _raced(runs: Sequence[_Run], layout, points, zeros, expected) -> _Calibrated:
    """The best calibration of several starts, finishing only the one in the lead.

    Every start is calibrated for :data:`RACE_CYCLES` cycles; the one whose
    best round lies closest to the points (projected distance error) is run
    to its end.  Only if its result has a component count other than the
    contours' are the others finished too, and the best of all kept.
    """
    for run in runs:
        run.calibration.advance(max(RACE_CYCLES - run.calibration.cycles_run, 0))
    ordered = sorted(runs, key=lambda r: r.calibration.best_error)
    outcomes = [_finished(ordered[0], layout, points, zeros, expected)]
    if outcomes[0].rank[0]:
        outcomes += [_finished(r, layout, points, zeros, expected) for r in ordered[1:]]
    return min(outcomes, key=lambda o: o.rank)


def calibration_points(local: Sequence[np.ndarray], layout: GridLayout) -> list[np.ndarray]:
    """The contours calibration runs on: ``local`` itself, or thinned above :data:`THIN_ABOVE`.

    Thinned, each contour keeps its first point in every square cell of a
    ``1 / CALIBRATION_CELLS`` knot interval (:func:`abff_vtk.points.thinned`);
    a contour that would keep fewer than 16 points is kept whole.  The starts
    and the calibration see these points; G, the branch report and the
    field's scale use all of them.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    >>> circle = [0.4 * np.c_[np.cos(t), np.sin(t)]]
    >>> layout = GridLayout.around(circle, order=3, size=(33, 33), margin=0.1)
    >>> len(calibration_points(circle, layout)[0]) < 5_000
    True
    """
    if sum(len(c) for c in local) <= THIN_ABOVE:
        return list(local)
    cell = min(layout.spacing) / CALIBRATION_CELLS
    out = []
    for contour in local:
        few = thinned(contour, cell)
        out.append(few if len(few) >= 16 else contour)
    return out


def _start_topology_note(contours, order: int, margin: float, size, start) -> str:
    """What a fixed size's note says when its distance-field start has the wrong topology.

    Below :data:`DEFAULT_MAX_SIZE` it names the smallest size whose start has the
    expected components (or says none up to the limit has); at or above it, a
    search of sizes up to the limit would say nothing about this grid, so the note
    only states the count.
    """
    count, expected = start.zeros.count, len(contours)
    found = (
        f"its distance-field fit already has {count} zero-set component(s) where "
        f"{expected} expected"
    )
    limit = DEFAULT_MAX_SIZE
    if max(size) >= limit:
        return (
            f"at {size[0]} x {size[1]} the distance-field fit has {count} zero-set "
            f"component(s) where {expected} expected "
            "(size='auto' searches the sizes whose start has the expected topology)"
        )
    better, _ = representable_size(
        contours, order=order, margin=margin, max_size=limit, known={size: start}
    )
    if better is None:
        return (
            f"the {size[0]} x {size[1]} grid is too coarse for this shape: {found}; "
            f"no size up to {limit} does (or use size='auto')"
        )
    judged = "too coarse for" if better[0] * better[1] > size[0] * size[1] else "not suited to"
    return (
        f"the {size[0]} x {size[1]} grid is {judged} this shape: {found}; size "
        f"{better[0]}x{better[1]} would represent it (or use size='auto')"
    )


def gradient_spread(curve: ImplicitBSpline, points: np.ndarray) -> tuple[float, float, float]:
    """The 5th percentile, median and 95th percentile of ``|grad f|`` at ``points``.

    Of every ``len(points) // SPREAD_POINTS``-th point when there are more than
    :data:`SPREAD_POINTS`.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import fit, load_shape
    >>> result = fit(load_shape("circle").points, "dff", size=13)
    >>> lo, mid, hi = result.report.gradient_spread
    >>> bool(0.9 < lo <= mid <= hi < 1.1)
    True
    """
    step = max(1, len(points) // SPREAD_POINTS)  # percentiles need no more points than this
    norm = np.hypot(*curve.gradient(points[::step]).T)
    lo, mid, hi = np.percentile(norm, [5.0, 50.0, 95.0])
    return float(lo), float(mid), float(hi)


def fit_fixed_size(
    contours,
    *,
    method: str,
    order: int,
    size: tuple[int, int],
    options: ABFFOptions | AFOptions | None,
    margin: float,
    measure: bool,
    metadata,
    sizes_tried=(),
    extra_notes=(),
    start: CalibrationStart | None = None,
    starts: tuple[CalibrationStart, ...] | None = None,
) -> FitResult:
    """A fit at the grid ``size`` of checked contours, with checked options (see :func:`fit`).

    ``options`` is the method's option object (:class:`ABFFOptions`,
    :class:`AFOptions`, ``None`` for DFF).  ``start``, the distance-field fit
    at this size when the caller has it already (the size search), is used
    instead of being computed again; so are ``starts``, the starts ABFF
    calibrates (:func:`~abff_vtk.fitting.starts.starts_of` of ``start``).
    """
    timings: dict[str, float] = {}
    frame = Frame.of(contours)
    local = [frame.to_normalised(c) for c in contours]
    allpts = np.concatenate(local)
    rounds: tuple[RoundReport, ...] = ()
    stop_reason = None
    initial = None
    notes = list(extra_notes)
    rolled_back = 0
    strat = None
    final_zeros: ZeroSet | None = None  # of the returned coefficients, normalised frame
    started_from = None
    calibration_count = None
    t0 = time.perf_counter()
    if method == "af":
        layout = GridLayout.around(local, order=order, size=size, margin=margin)
        coef = fit_algebraic(
            local, layout, omega1=options.omega1, omega2=options.omega2,
            normalize_sums=options.normalize_sums,
        )  # fmt: skip
        timings["af"] = time.perf_counter() - t0
    else:
        if start is None:
            start = distance_start(local, order, size, margin)
        layout, coef, start_zeros = start.layout, start.coefficients, start.zeros
        timings.update(start.seconds)
        zeros = _ZeroSets(layout)
        zeros.remember(coef, start_zeros)
        initial = start_zeros.count
        if initial != len(contours) and not sizes_tried:
            notes.append(_start_topology_note(contours, order, margin, size, start))
        if method == "abff":
            strat = options.strategy
            t1 = time.perf_counter()
            expected = len(contours)
            used = calibration_points(local, layout)
            calibrated = np.concatenate(used)
            if starts is None and options.start == "best":
                # the distance start races first; the algebraic one joins if something held it
                lead = _run(start, layout, calibrated, options, frame, zeros, expected)
                lead.calibration.advance(RACE_CYCLES)
                starts = (start,)
                if not _unconstrained(lead, expected):
                    starts = starts_of(options.start, used, start)
                runs = [lead] + [
                    _run(c, layout, calibrated, options, frame, zeros, expected) for c in starts[1:]
                ]
            else:
                if starts is None:
                    starts = starts_of(options.start, used, start)
                runs = [_run(c, layout, calibrated, options, frame, zeros, expected) for c in starts]
            timings.update(dict(s for c in starts if c is not start for s in c.seconds))
            chosen = _raced(runs, layout, calibrated, zeros, expected)
            coef, rounds, stop_reason = chosen.coefficients, chosen.rounds, chosen.stop_reason
            # the scale calibration leaves free: |grad f| = 1 at the median point
            scale = gradient_scale(coef, layout, allpts)
            if np.isfinite(scale) and scale > 0.0:
                known = zeros(coef)
                coef = coef / scale
                zeros.remember(coef, known)  # the same zero set
            rolled_back, started_from = chosen.rolled_back, chosen.start
            if rolled_back:
                notes.append(f"{rolled_back} calibration round(s) rolled back to keep the topology")
            calibration_count = len(calibrated)
            timings["calibration"] = time.perf_counter() - t1
        if measure:
            final_zeros = zeros(coef)  # known already (the start, or the last checks)
    if not np.all(np.isfinite(coef)):
        raise FitError(
            f"the {method} fit produced non-finite coefficients; try another size or method"
        )
    if float(np.max(np.abs(coef))) * frame.scale > np.finfo(float).max:
        raise FitError(
            f"the {method} fit's coefficients overflow in the input's units; rescale the points"
        )
    curve = _to_input(coef, layout, frame, metadata)
    error = branches = spread = None
    if measure:
        t1 = time.perf_counter()
        if final_zeros is None:
            final_zeros = layout_zeros(coef, layout)
        zeros_in = final_zeros.mapped(frame.scale, frame.centre)
        timings["zero_set"] = time.perf_counter() - t1
        allin = np.concatenate(contours)
        t1 = time.perf_counter()
        branches, error = _measure(curve, allin, expected=len(contours), zeros=zeros_in)
        spread = gradient_spread(curve, allin)
        timings["measure"] = time.perf_counter() - t1
        if branches.additional:
            notes.append(f"the curve has {branches.additional} additional branch(es)")
        if zeros_in.count == 0:
            notes.append("the curve has no zero set in its domain")
    report = FitReport(
        method=method, order=order, size=tuple(size), strategy=strat, rounds=rounds,
        stop_reason=stop_reason, error=error, branches=branches, initial_branches=initial,
        max_abs_coefficient=float(np.max(np.abs(coef))), timings=timings,
        sizes_tried=tuple(sizes_tried), notes=tuple(notes), rolled_back_rounds=rolled_back,
        start=started_from, gradient_spread=spread, calibration_points=calibration_count,
    )  # fmt: skip
    return FitResult(curve, report)
