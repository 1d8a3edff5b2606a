"""Automatic grid size: fit the grid to the shape, then to the tolerance.

The smallest feature of an outline is its thinnest part or narrowest gap.  It
is measured with *shrinking balls* (Ma et al.): at each raw point, the largest
disc tangent to the outline there (on the inner side, then on the outer side)
that holds no other raw point.  A ball that touches the outline again far away
along it (more than a half-turn of its own circumference) spans a thin part or
a gap; one that touches it nearby is only following curvature or a corner and
is ignored.  The knot spacing starts at a fraction of the smallest such width,
grows until the distance-field fit (the ABFF start) has exactly the expected
number of zero-set components, then the grid grows until the fit's RMS
distance meets the tolerance or ``max_size`` is reached.

The search is bounded: the tolerance is at least :data:`MIN_RELATIVE_TOLERANCE`
of the shape's size (below it double precision is the limit, not the grid),
and at most :data:`MAX_TRIES` sizes and :data:`WORK_LIMIT` coefficients in all
(summed over every distance-field fit and fit it makes) are tried, none started
after :data:`TIME_LIMIT` seconds.  A search that stops short of the tolerance
says so in the report's notes, with the size that came closest.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..errors import InputError
from ..points import Frame
from ..spline import MAX_COEFFICIENTS
from .af import MAX_AF_COEFFICIENTS
from .fixed import fit_fixed_size
from .options import ABFFOptions, AFOptions, AutoSize
from .result import FitResult
from .sizing import candidate_sizes, distance_start
from .starts import starts_of

__all__ = [
    "fit_auto",
    "MIN_RELATIVE_TOLERANCE",
    "MAX_TRIES",
    "WORK_LIMIT",
    "TIME_LIMIT",
]

#: Default RMS tolerance, as a fraction of the larger side of the bounding box.
DEFAULT_RELATIVE_TOLERANCE = 1e-3
#: Smallest tolerance accepted, as a fraction of the larger side of the bounding box.
MIN_RELATIVE_TOLERANCE = 1e-12
#: Most sizes tried (from 9 x 9, growth by 1.25 reaches 1025 x 1025 in 22 steps).
MAX_TRIES = 24
#: Most coefficients (``m * n`` summed over every distance-field fit and fit tried)
#: of one search: it reaches about 215 x 215.  With ``max_size=1025`` and an
#: unreachable tolerance, 2**20 took 160 s on 5000 points (reaching 422 x 422).
WORK_LIMIT = MAX_COEFFICIENTS // 4
#: Seconds after which a search tries no further size (a safety net for many
#: points, whose fits cost more than their grids say; the note then says so).
TIME_LIMIT = 60.0


def check_tolerance(tolerance: float, scale: float) -> float:
    """Refuse a tolerance below :data:`MIN_RELATIVE_TOLERANCE` of the shape's size ``scale``."""
    floor = MIN_RELATIVE_TOLERANCE * scale
    if tolerance < floor:
        raise InputError(
            f"tolerance {tolerance:.3g} is below {MIN_RELATIVE_TOLERANCE:g} of the shape's size "
            f"({scale:.3g}): no grid can fit that closely in double precision; use a tolerance "
            f"of at least {floor:.3g}"
        )
    return tolerance


def fit_auto(
    contours,
    *,
    method: str,
    order: int,
    size: AutoSize,
    options: ABFFOptions | AFOptions | None,
    margin: float,
    measure: bool,
    metadata,
    extra_notes=(),
) -> FitResult:
    """``fit(size=AutoSize(...))``: see the module notes.

    Sizes where no calibration start (the distance-field fit, or the
    algebraic start of :mod:`abff_vtk.fitting.starts` when
    ``options.start`` allows it) has the right number of components are
    skipped (a thin part can vanish at one size and break up at the next); the
    first fit with a certified branch count whose RMS distance meets
    ``size.tolerance`` is returned, else the most precise one with the right
    topology, certified counts before sampled ones (or, failing that, the
    last), with a note.  The search stops at ``size.max_size``, after
    :data:`MAX_TRIES` sizes, when the next size would bring the work over
    :data:`WORK_LIMIT` coefficients, after :data:`TIME_LIMIT` seconds, or
    (AF) at :data:`abff_vtk.fitting.af.MAX_AF_COEFFICIENTS`.  The search
    always measures its fits (``measure`` is not used).  Each size's
    distance-field fit is computed once: the fit at that size starts from it.
    """
    frame = Frame.of(contours)
    tolerance = size.tolerance
    if tolerance is None:
        tolerance = DEFAULT_RELATIVE_TOLERANCE * frame.scale
    tolerance = check_tolerance(tolerance, frame.scale)
    max_size = size.max_size
    kwargs = dict(
        method=method, order=order, options=options, margin=margin, metadata=metadata,
        measure=True,
    )  # fmt: skip
    tried: list[tuple[int, int]] = []
    best = last = None
    work = 0
    started = time.perf_counter()
    stopped = None
    start = closest = None
    af_side = math.isqrt(MAX_AF_COEFFICIENTS)
    if method == "af" and max_size > af_side:
        max_size = af_side
        stopped = f"at {af_side} x {af_side}, the AF limit of {MAX_AF_COEFFICIENTS:,} coefficients"
    sizes = candidate_sizes(contours, order, margin, max_size, size.min_size, size.cell_aspect)
    for local, grid in sizes:
        cost = grid[0] * grid[1]
        if len(tried) >= MAX_TRIES:
            stopped = f"after {MAX_TRIES} sizes"
            break
        if tried and work + 2 * cost > WORK_LIMIT:  # a distance-field fit, then the fit
            stopped = f"at {grid[0]} x {grid[1]}, the work limit of {WORK_LIMIT:,} coefficients"
            break
        elapsed = time.perf_counter() - started
        if tried and elapsed > TIME_LIMIT:
            stopped = f"after {elapsed:.0f} s, over the time limit of {TIME_LIMIT:g} s"
            break
        tried.append(grid)
        work += cost
        start = distance_start(local, order, grid, margin)
        # the start closest to the expected topology (the finer on ties), for the fallback
        if closest is None or _off(start, contours) <= _off(closest, contours):
            closest = start
        # the algebraic start only where the distance field's topology is wrong; else the
        # fit decides whether it needs it (fit_fixed_size, with starts=None)
        starts = None
        if method == "abff" and start.zeros.count != len(contours):
            starts = starts_of(options.start, local, start)
        if all(s.zeros.count != len(contours) for s in (start, *(starts or ()))):
            continue
        work += cost
        result = fit_fixed_size(
            contours, size=grid, sizes_tried=tuple(tried), extra_notes=extra_notes,
            start=None if method == "af" else start, starts=starts, **kwargs,
        )  # fmt: skip
        last = result
        rank = _rank(result, tolerance, size.max_deviation)
        if rank is not None and (best is None or rank < _rank(best, tolerance, size.max_deviation)):
            best = result
        if rank is not None and not rank[0] and rank[1] <= 1.0:  # certified, on target
            return _with_notes(result, tried, ())
    limit = f"up to {max(s[0] for s in tried)} x {max(s[1] for s in tried)}"
    why = f" (the search stopped {stopped})" if stopped else ""
    if best is None and last is None:
        # fit at the size whose start came closest (its start is known: the fit starts from it)
        size = closest.layout.size if closest is not None else tried[-1]
        note = (
            f"no grid {limit} lets the distance-field fit represent this shape with the "
            f"expected number of branches{why}; raise max_size (fitted at {size[0]} x "
            f"{size[1]}, whose start came closest: {closest.zeros.count} component(s) for "
            f"{len(contours)})"
            if closest is not None
            else f"no grid {limit} lets the distance-field fit represent this shape with the "
            f"expected number of branches{why}; raise max_size"
        )
        result = fit_fixed_size(
            contours, size=size, sizes_tried=tuple(tried), extra_notes=extra_notes,
            start=None if method == "af" else closest, **kwargs,
        )  # fmt: skip
        branches = result.report.branches
        if branches is not None and branches.ok:  # the start was off, the fit is not: say both
            note += "; the fit from it has the expected branches nonetheless"
        return _with_notes(result, tried, (note,))
    chosen = best or last
    if best is not None and _score(best, tolerance, size.max_deviation) <= 1.0:
        # on target, but no size that was gave a certified branch count
        note = (
            f"the branch count of every fit {limit} that met the tolerance is sampled, "
            f"not certified{why}: this one ({best.report.size[0]} x {best.report.size[1]}) "
            "is the most precise"
        )
        return _with_notes(best, tried, (note,))
    rms = chosen.report.error.rms if chosen.report.error else float("nan")
    worst = chosen.report.error.max if chosen.report.error else float("nan")
    m, n = chosen.report.size
    asked = f"the tolerance {tolerance:.3g}"
    got = f"RMS {rms:.3g}"
    if size.max_deviation is not None:
        asked = (
            f"the RMS tolerance {tolerance:.3g} and the largest distance "
            f"{size.max_deviation:.3g} were not both reached"
        )
        got += f", largest distance {worst:.3g}"
    else:
        asked += " was not reached"
    note = f"{asked} {limit}{why}: the closest was {m} x {n}, with {got}"
    return _with_notes(chosen, tried, (note,))


def _rank(result, tolerance: float, max_deviation: float | None) -> tuple[bool, float] | None:
    """How a fit with the expected branches ranks: certified first, then by :func:`_score`.

    None for a fit whose branches are not the expected ones (it never ranks).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> def fitted(count, certified, rms):
    ...     branches = NS(ok=count == 1, certified=certified)
    ...     return NS(report=NS(branches=branches, error=NS(rms=rms, max=rms)))
    >>> _rank(fitted(1, True, 0.5), 1.0, None) < _rank(fitted(1, False, 0.1), 1.0, None)
    True
    >>> _rank(fitted(2, True, 0.1), 1.0, None) is None
    True
    """
    branches = result.report.branches
    if branches is None or not branches.ok:
        return None
    return (not branches.certified, _score(result, tolerance, max_deviation))


def _score(result, tolerance: float, max_deviation: float | None) -> float:
    """How far a fit is from the targets: at most 1 when the RMS (and largest) distance meet them."""
    error = result.report.error
    if error is None:
        return np.inf
    score = error.rms / tolerance
    if max_deviation is not None:
        score = max(score, error.max / max_deviation)
    return float(score)


def _off(start, contours) -> float:
    """How far a start's zero set is from the expected number of components.

    Missing components count half more than extra ones: a curve that loses
    an outline is worse than one with an extra branch (it can have none).
    """
    count, expected = start.zeros.count, len(contours)
    return abs(count - expected) + (0.5 if count < expected else 0.0)


def _with_notes(result, tried, notes):
    """``result`` with the sizes tried and more notes in its report (no fit is run again)."""
    report = dataclasses.replace(
        result.report, sizes_tried=tuple(tried), notes=(*result.report.notes, *notes)
    )
    return FitResult(result.curve, report)
