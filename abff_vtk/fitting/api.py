"""``fit``: points in, implicit B-spline curve and report out."""

from __future__ import annotations

import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import FitError, InputError
from ..measures import BranchReport, GeometricError, branch_report, geometric_error
from ..points import Frame, _contours_with_notes, check_flag, check_integer, check_real
from ..spline import (
    MAX_GRID_SIDE,
    ImplicitBSpline,
    _json_safe,
    check_grid,
)
from ..spline import check_order as _check_order_value
from ..zeroset import zero_set
from .af import fit_algebraic
from .calibration import RoundReport, calibrate
from .dff import field_sampling, fit_distance_field
from .layout import GridLayout
from .strategy import Strategy, get_strategy

__all__ = [
    "fit",
    "FitResult",
    "FitReport",
    "METHODS",
    "parse_size",
    "check_fit_options",
    "MAX_AF_COEFFICIENTS",
]

METHODS = ("abff", "af", "dff")
#: Default margin around the points' bounding box (fraction of its larger side).
DEFAULT_MARGIN = 0.1
#: Largest grid (``m * n``) for AF, whose sparse direct solve fills in: measured
#: on this project's machine, 257 x 257 took 1.1 GB and 2 minutes, 363 x 363
#: 2.7 GB and 4 minutes (ABFF and DFF: 1025 x 1025 in 1.1 and 0.5 GB).
MAX_AF_COEFFICIENTS = 1 << 16


@dataclass(frozen=True)
class FitReport:
    """Everything a fit measured and decided.

    Attributes
    ----------
    method, order, size : the fit's settings (``size`` is ``(m, n)``).
    strategy : Strategy or None
        The calibration strategy (ABFF only).
    rounds : tuple of RoundReport
        Per calibration round: counts of accepted/discarded/modified steps and
        errors (ABFF only).
    stop_reason : str or None
        ``"converged"`` (a cycle improved less than the strategy's
        ``stop_ratio``), ``"max_rounds"``, or ``"topology"`` (rounds were rolled
        back because they would have added a branch).
    error : GeometricError or None
        Geometric error of the raw points, in input units.
    branches : BranchReport or None
        Branch count of the returned curve.
    initial_branches : int or None
        Components of the DFF start (ABFF and DFF).
    max_abs_coefficient : float
        Largest ``|c|`` of the returned curve (normalised frame).
    timings : dict
        Seconds per stage.
    sizes_tried : tuple
        ``(m, n)`` sizes tried by ``size="auto"``.
    notes : tuple of str
        Warnings for the user, e.g. a grid too coarse for the shape.
    """

    method: str
    order: int
    size: tuple[int, int]
    strategy: Strategy | None
    rounds: tuple[RoundReport, ...]
    stop_reason: str | None
    error: GeometricError | None
    branches: BranchReport | None
    initial_branches: int | None
    max_abs_coefficient: float
    timings: dict = field(default_factory=dict)
    sizes_tried: tuple = ()
    notes: tuple[str, ...] = ()
    rolled_back_rounds: int = 0

    @property
    def has_additional_branches(self) -> bool:
        return bool(self.branches is not None and self.branches.additional > 0)


@dataclass(frozen=True)
class FitResult:
    """A fitted curve (in the input's coordinates) and its :class:`FitReport`."""

    curve: ImplicitBSpline
    report: FitReport

    def __iter__(self):  # allows ``curve, report = fit(...)``
        yield self.curve
        yield self.report


_SIZE_TEXT = re.compile(r"\s*(\d{1,9})\s*(?:x\s*(\d{1,9})\s*)?", re.ASCII)


def parse_size(size) -> tuple[int, int] | str:
    """``17`` -> ``(17, 17)``; ``"17x21"`` -> ``(17, 21)`` (m rows/y, n columns/x); ``"auto"``.

    The sides must be integers (Python or NumPy; not floats, bools or infinity);
    their range is checked by :func:`fit` (which knows the order).
    """
    if isinstance(size, str):
        text = size.strip().lower()
        if text == "auto":
            return "auto"
        match = _SIZE_TEXT.fullmatch(text)
        if match is None:
            raise InputError(f"size must be N, MxN or 'auto', got {size!r}")
        m, n = match.group(1), match.group(2) or match.group(1)
        return (int(m), int(n))
    if isinstance(size, (int, np.integer)) and not isinstance(size, (bool, np.bool_)):
        side = check_integer(size, "size")
        return (side, side)
    if isinstance(size, (bool, np.bool_, float, np.floating)) or size is None:
        raise InputError(f"size must be an int, an (m, n) pair, 'MxN' or 'auto'; got {size!r}")
    try:
        m, n = size
    except (TypeError, ValueError):
        raise InputError(
            f"size must be an int, an (m, n) pair, 'MxN' or 'auto'; got {size!r}"
        ) from None
    hint = "; give the grid as an (m, n) pair of integers"
    return (
        check_integer(m, "size (rows m)", hint=hint),
        check_integer(n, "size (columns n)", hint=hint),
    )


def _check_grid_for(method: str, order: int, size: tuple[int, int]) -> None:
    m, n = size
    try:
        check_grid(m, n, least=2 * order - 1, what=f"grid for order {order}")
    except InputError as exc:
        raise InputError(f"size {m}x{n}: {exc}") from None
    if method == "af" and m * n > MAX_AF_COEFFICIENTS:
        side = int(np.sqrt(MAX_AF_COEFFICIENTS))
        raise InputError(
            f"size {m}x{n}: a {m} x {n} grid is too large for method 'af': its sparse direct solve allows "
            f"at most {MAX_AF_COEFFICIENTS:,} coefficients (e.g. {side} x {side}); use a "
            "smaller size, or method 'abff' or 'dff'"
        )


def check_fit_options(
    *,
    method="abff",
    order=3,
    size=(17, 17),
    strategy=None,
    omega1=1e-4,
    omega2=1e-6,
    normalize_sums=False,
    margin=DEFAULT_MARGIN,
    seed=0,
    tolerance=None,
    max_size=65,
    track_error=False,
    measure=True,
    check_order=True,
    metadata=None,
) -> dict:
    """Validate the options of :func:`fit` (everything but the points); return them normalised.

    One check per kind of value, each raising an :class:`InputError` that names
    the option and says what it accepts: integers (``order``, ``seed``,
    ``max_size``, the sides of ``size``) are Python or NumPy integers, never
    floats such as ``3.0``, bools or text; real numbers (``omega1``,
    ``omega2``, ``margin``, ``tolerance``) are finite ints or floats, never
    text; flags are ``True`` or ``False``.  Callers that queue fits (a batch)
    can use it to refuse bad options before any work.

    Raises
    ------
    InputError
    """
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    method = method.lower()
    order = _check_order_value(order)
    size = parse_size(size)
    if size != "auto":
        _check_grid_for(method, order, size)
    if strategy is not None:
        strategy = get_strategy(strategy)
    # without the normal term AF's solution is f = 0
    omega1 = check_real(omega1, "omega1", minimum=0.0, exclusive_minimum=True,
                        hint="; it is the AF weight of the normal term (default 1e-4)")  # fmt: skip
    omega2 = check_real(omega2, "omega2", minimum=0.0,
                        hint="; it is the AF thin-plate weight (default 1e-6)")  # fmt: skip
    margin = check_real(margin, "margin", minimum=0.0, exclusive_minimum=True, maximum=1.0,
                        hint="; it is a fraction of the points' extent, in (0, 1]")  # fmt: skip
    seed = check_integer(seed, "seed", minimum=0, maximum=2**64 - 1)
    if tolerance is not None:
        tolerance = check_real(tolerance, "tolerance", minimum=0.0, exclusive_minimum=True,
                               hint="; it is the target RMS distance of size='auto', in input units")  # fmt: skip
    least = 2 * order - 1
    max_size = check_integer(
        max_size, "max_size", minimum=least, maximum=MAX_GRID_SIDE,
        hint=f"; it is the largest grid side size='auto' tries, {least} to {MAX_GRID_SIDE}",
    )  # fmt: skip
    flags = {
        name: check_flag(value, name)
        for name, value in (
            ("normalize_sums", normalize_sums), ("track_error", track_error),
            ("measure", measure), ("check_order", check_order),
        )
    }  # fmt: skip
    if metadata is not None:
        if not isinstance(metadata, Mapping):
            raise InputError(f"metadata must be a dict, got {type(metadata).__name__}")
        metadata = _json_safe(metadata, "metadata", InputError)
    return dict(
        method=method, order=order, size=size, strategy=strategy, omega1=omega1,
        omega2=omega2, margin=margin, seed=seed, tolerance=tolerance, max_size=max_size,
        metadata=metadata, **flags,
    )  # fmt: skip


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


def fit(
    points,
    *,
    method: str = "abff",
    order: int = 3,
    size=(17, 17),
    strategy: Strategy | str | None = None,
    omega1: float = 1e-4,
    omega2: float = 1e-6,
    normalize_sums: bool = False,
    margin: float = DEFAULT_MARGIN,
    seed: int = 0,
    tolerance: float | None = None,
    max_size: int = 65,
    track_error: bool = False,
    measure: bool = True,
    check_order: bool = True,
    metadata: dict | None = None,
) -> FitResult:
    """Fit an algebraic B-spline curve ``f(x, y) = 0`` to closed contour points.

    Parameters
    ----------
    points : array_like or list of array_like
        ``(N, 2)`` points ordered along a closed outline, or a list of such
        contours to be fitted by one curve (an outline with holes); any units.
        Real numbers only (see :func:`abff_vtk.points.as_contours`: complex,
        text or object arrays are refused; the masked points of a masked array
        are dropped, with a note).  Each contour must be a simple closed
        outline and the contours disjoint (nested ones are holes).
    method : {"abff", "af", "dff"}
        ABFF (DFF start + topology-preserving calibration), Jüttler's AF, or
        the distance-field fit alone.
    order : {3, 4}
        B-spline order ``K``: the integer 3 or 4 (a NumPy integer will do; a
        float such as ``3.0`` is refused).
    size : int, (m, n), "MxN" or "auto"
        Coefficient grid: ``m`` rows (y) by ``n`` columns (x), integers from
        ``2K - 1`` to 1025 each and at most 2**20 coefficients in all (AF:
        :data:`MAX_AF_COEFFICIENTS`).  ``"auto"`` picks the size from the shape
        (see :func:`abff_vtk.fitting.autosize.fit_auto`).
    strategy : Strategy or str, optional
        ABFF calibration strategy (default ``"geometric"``; ``"paper"``
        reproduces the paper).
    omega1, omega2 : float
        AF weights of the normal and thin-plate terms (normalised frame):
        finite, ``omega1 > 0``, ``omega2 >= 0``.
    normalize_sums : bool
        AF: divide the point sums of eq. (5) by ``N``.
    margin : float
        Domain margin around the bounding box, as a fraction of its larger
        side, in ``(0, 1]``.
    seed : int
        Seed of random choices (the ``1R`` selection), a non-negative integer.
    tolerance : float, optional
        With ``size="auto"``: target RMS distance in input units, at least
        1e-12 of the shape's size.
    max_size : int
        With ``size="auto"``: largest ``m`` or ``n`` tried, ``2K - 1`` to 1025.
    track_error : bool
        Record the true geometric error after every calibration round (slow).
    measure : bool
        Compute the geometric error and branch report of the result.
    check_order : bool
        Refuse point lists that do not look ordered along an outline, and
        contours that cross or touch themselves or each other.
    metadata : dict, optional
        Stored in the curve (for example the coordinate system): JSON values
        only, finite numbers (no NaN).

    Raises
    ------
    InputError
        A bad option or bad points, naming what is wrong and what to change.
    FitError
        The fit could not produce a valid curve.

    Returns
    -------
    FitResult
        ``result.curve`` (in the input's coordinates; ``f`` approximates the
        signed distance, negative inside) and ``result.report``.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import fit
    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> result = fit(np.c_[3 + 2 * np.cos(t), 1 + np.sin(t)], size=(13, 13))
    >>> result.report.branches.count, result.report.error.rms < 1e-3
    (1, True)
    """
    options = check_fit_options(
        method=method, order=order, size=size, strategy=strategy, omega1=omega1,
        omega2=omega2, normalize_sums=normalize_sums, margin=margin, seed=seed,
        tolerance=tolerance, max_size=max_size, track_error=track_error, measure=measure,
        check_order=check_order, metadata=metadata,
    )  # fmt: skip
    contours, notes = _contours_with_notes(points, check_order=options.pop("check_order"))
    size = options.pop("size")
    if size == "auto":
        from .autosize import fit_auto

        return fit_auto(contours, extra_notes=tuple(notes), **options)
    options.pop("tolerance")
    options.pop("max_size")
    return _fit_fixed(contours, size=size, extra_notes=tuple(notes), **options)


def _fit_fixed(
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
            from .autosize import representable_size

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
