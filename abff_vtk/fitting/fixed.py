"""A fit at a fixed grid size: the start (DFF) or AF, then ABFF's calibration, then the report.

The fit runs in a normalised frame (the points' bounding box centred, its
larger side 1) and the curve is mapped back to the input's units at the end.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import FitError
from ..measures import branch_report, geometric_error
from ..points import Frame
from ..spline import ImplicitBSpline
from ..zeroset import zero_set
from .af import fit_algebraic
from .calibration import RoundReport, calibrate
from .dff import field_sampling, fit_distance_field
from .layout import GridLayout
from .result import FitReport, FitResult
from .sizing import representable_size
from .strategy import get_strategy

__all__ = ["fit_fixed_size"]


def _to_input(
    curve_coef: np.ndarray, layout: GridLayout, frame: Frame, metadata=None
) -> ImplicitBSpline:
    kx = layout.knots_x * frame.scale + frame.centre[0]
    ky = layout.knots_y * frame.scale + frame.centre[1]
    return ImplicitBSpline(layout.order, kx, ky, curve_coef * frame.scale, metadata or {})


def _zeros(coef: np.ndarray, layout: GridLayout):
    # the layout's knots are uniform by construction; a fit calls this once per cycle
    kx, ky = layout.knots_x, layout.knots_y
    spacing = ((kx[-1] - kx[0]) / (kx.size - 1), (ky[-1] - ky[0]) / (ky.size - 1))
    return zero_set(ImplicitBSpline._unchecked(layout.order, kx, ky, coef, spacing))


def _keeps(coef: np.ndarray, layout: GridLayout, target: int, need_certified: bool) -> bool:
    """At most ``target`` components, certified if the start was."""
    zs = _zeros(coef, layout)
    return zs.count <= target and (zs.certified or not need_certified)


def _spurious_coefficients(
    good: np.ndarray, bad: np.ndarray, layout: GridLayout, target: int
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

    zb = _zeros(bad, layout)
    if zb.count <= target:
        return None
    zg = _zeros(good, layout)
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


def fit_fixed_size(
    contours, *, method, order, size, strategy, omega1, omega2, normalize_sums, margin, seed,
    track_error, measure, metadata, sizes_tried=(), extra_notes=(),
) -> FitResult:  # fmt: skip
    timings: dict[str, float] = {}
    frame = Frame.of(contours)
    local = [frame.to_normalised(c) for c in contours]
    allpts = np.concatenate(local)
    layout = GridLayout.around(local, order=order, size=size, margin=margin)
    rounds: tuple[RoundReport, ...] = ()
    stop_reason = None
    initial = None
    notes = list(extra_notes)
    rolled_back = 0
    strat = None
    t0 = time.perf_counter()
    if method == "af":
        coef = fit_algebraic(
            local, layout, omega1=omega1, omega2=omega2, normalize_sums=normalize_sums
        )
        timings["af"] = time.perf_counter() - t0
    else:
        coef = fit_distance_field(local, layout, field_sampling(local, layout))
        timings["dff"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        start_zeros = _zeros(coef, layout)
        initial = start_zeros.count
        timings["initial_branches"] = time.perf_counter() - t1
        if initial != len(contours) and not sizes_tried:
            better, _ = representable_size(contours, order=order, margin=margin)
            hint = (
                f"size {better[0]}x{better[1]} would represent it"
                if better
                else "no size up to 65 does"
            )
            notes.append(
                f"the {size[0]} x {size[1]} grid is too coarse for this shape: its distance-field "
                f"fit already has {initial} zero-set component(s) where {len(contours)} "
                f"expected; {hint} (or use size='auto')"
            )
        if method == "abff":
            strat = get_strategy(strategy)
            track = None
            if track_error:

                def track(c):
                    return (
                        geometric_error(
                            ImplicitBSpline(order, layout.knots_x, layout.knots_y, c), allpts
                        ).G
                        * frame.scale**2
                    )

            t1 = time.perf_counter()
            target = max(initial, len(contours))

            def certify(c):
                return _keeps(c, layout, target, start_zeros.certified)

            def locate(good, bad):
                return _spurious_coefficients(good, bad, layout, target)

            cal = calibrate(
                coef, layout, allpts, strat, seed=seed, track=track, certify=certify, locate=locate
            )
            timings["calibration"] = time.perf_counter() - t1
            rounds, stop_reason = cal.rounds, cal.stop_reason
            t1 = time.perf_counter()
            if cal.certified:
                coef, rolled_back = cal.coefficients, 0
            else:
                coef, rolled_back = _last_good(
                    cal.coefficients, cal.snapshots, coef, layout, certify
                )
            if rolled_back:
                stop_reason = "topology"
                notes.append(f"{rolled_back} calibration round(s) rolled back to keep the topology")
            timings["topology_check"] = time.perf_counter() - t1
    if not np.all(np.isfinite(coef)):
        raise FitError(
            f"the {method} fit produced non-finite coefficients; try another size or method"
        )
    if float(np.max(np.abs(coef))) * frame.scale > np.finfo(float).max:
        raise FitError(
            f"the {method} fit's coefficients overflow in the input's units; rescale the points"
        )
    curve = _to_input(coef, layout, frame, metadata)
    error = branches = None
    if measure:
        t1 = time.perf_counter()
        zeros = zero_set(curve)
        timings["zero_set"] = time.perf_counter() - t1
        allin = np.concatenate(contours)
        t1 = time.perf_counter()
        branches = branch_report(curve, expected=len(contours), points=allin, zeros=zeros)
        if zeros.count:
            error = geometric_error(curve, allin, zeros=zeros)
        timings["measure"] = time.perf_counter() - t1
        if branches.additional:
            notes.append(f"the curve has {branches.additional} additional branch(es)")
        if zeros.count == 0:
            notes.append("the curve has no zero set in its domain")
    report = FitReport(
        method, order, tuple(size), strat, rounds, stop_reason, error, branches, initial,
        float(np.max(np.abs(coef))), timings, tuple(sizes_tried), tuple(notes), rolled_back,
    )  # fmt: skip
    return FitResult(curve, report)
