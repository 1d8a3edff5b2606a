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
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from ..points import Frame, outward_normals
from ..spline import MAX_COEFFICIENTS, ImplicitBSpline
from ..zeroset import zero_set
from .dff import field_sampling, fit_distance_field
from .layout import GridLayout

__all__ = [
    "feature_width",
    "size_for_spacing",
    "representable_size",
    "fit_auto",
    "MIN_RELATIVE_TOLERANCE",
    "MAX_TRIES",
    "WORK_LIMIT",
    "TIME_LIMIT",
]

#: Knot intervals across the thinnest part that the first size allows.
INTERVALS_PER_FEATURE = 1.0
#: Factor by which the grid grows between tries.
GROWTH = 1.25
#: Fraction of the raw points whose balls must be at least the feature width.
WIDTH_FRACTION = 0.2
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


def _shrinking_balls(points: np.ndarray, normals: np.ndarray, arc: np.ndarray, perimeter: float):
    """Radius of the empty ball tangent at each point on the side of ``-normals``."""
    tree = cKDTree(points)
    n = len(points)
    radius = np.full(n, 0.5 * np.ptp(points, axis=0).max())
    touch = np.full(n, -1)
    for _ in range(30):
        centre = points - radius[:, None] * normals
        dist, idx = tree.query(centre, k=2)
        # the nearest other point (the ball's own point is at distance radius)
        q = np.where(idx[:, 0] == np.arange(n), idx[:, 1], idx[:, 0])
        dq = np.where(idx[:, 0] == np.arange(n), dist[:, 1], dist[:, 0])
        inside = dq < radius * (1 - 1e-9)
        if not np.any(inside):
            break
        d = points[q] - points
        denom = 2.0 * np.einsum("ij,ij->i", d, -normals)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(denom > 0, np.einsum("ij,ij->i", d, d) / denom, radius)
        radius = np.where(inside, np.minimum(new, radius), radius)
        touch = np.where(inside, q, touch)
    along = np.abs(arc[np.maximum(touch, 0)] - arc)
    along = np.minimum(along, perimeter - along)
    far = (touch >= 0) & (along > np.pi * radius)
    return radius, far


def feature_width(contours: Sequence[np.ndarray]) -> float:
    """Width of the thinnest part or narrowest gap of the outline(s).

    The width is the diameter of the "far" balls (see the module notes) at a
    low quantile: :data:`WIDTH_FRACTION` of all raw points have thinner ones.
    Returns ``inf`` when fewer balls than that span a part (a convex outline).
    """
    pts, nrm, arc, owner = [], [], [], []
    for i, c in enumerate(contours):
        seg = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
        pts.append(c)
        nrm.append(outward_normals(c))
        arc.append(np.r_[0.0, np.cumsum(seg)[:-1]] + i * 1e9)  # contours far apart in arc
        owner.append(np.full(len(c), np.sum(seg)))
    pts, nrm, arc = np.concatenate(pts), np.concatenate(nrm), np.concatenate(arc)
    perimeter = float(np.max(np.concatenate(owner))) + 2e9 * len(contours)
    widths = []
    for side in (1.0, -1.0):  # inner balls (thickness), outer balls (gaps)
        r, far = _shrinking_balls(pts, side * nrm, arc, perimeter)
        widths.append(2.0 * r[far])
    widths = np.concatenate(widths)
    if widths.size < max(3, WIDTH_FRACTION * len(pts)):
        return float("inf")
    # a low percentile, not the minimum: the tips of sharp spikes are thin too
    # but only over a few points, and they do not break the topology
    return float(np.quantile(widths, WIDTH_FRACTION * len(pts) / widths.size))


def size_for_spacing(layout_domain, spacing: float, order: int) -> tuple[int, int]:
    """``(m, n)`` giving knot spacing at most ``spacing`` over the domain."""
    x0, x1, y0, y1 = layout_domain
    n = int(np.ceil((x1 - x0) / spacing)) + order - 1
    m = int(np.ceil((y1 - y0) / spacing)) + order - 1
    return (max(m, 2 * order - 1), max(n, 2 * order - 1))


def _dff_components(local, order, size, margin) -> int:
    layout = GridLayout.around(local, order=order, size=size, margin=margin)
    coef = fit_distance_field(local, layout, field_sampling(local, layout))
    return zero_set(ImplicitBSpline(order, layout.knots_x, layout.knots_y, coef)).count


def _sizes(contours, order, margin, max_size):
    """Candidate sizes: from the feature width (at least 8 intervals), growing by GROWTH."""
    frame = Frame.of(contours)
    local = [frame.to_normalised(c) for c in contours]
    probe = GridLayout.around(local, order=order, size=(2 * order, 2 * order), margin=margin)
    extent = max(probe.domain[1] - probe.domain[0], probe.domain[3] - probe.domain[2])
    width = feature_width(local)
    spacing = min(max(width / INTERVALS_PER_FEATURE, extent / 60.0), extent / 8.0)
    size = size_for_spacing(probe.domain, spacing, order)
    while True:
        size = (min(size[0], max_size), min(size[1], max_size))
        yield local, size
        if max(size) >= max_size:
            return
        size = (int(np.ceil(size[0] * GROWTH)), int(np.ceil(size[1] * GROWTH)))


def representable_size(
    contours: Sequence[np.ndarray], *, order: int, margin: float, max_size: int = 65
) -> tuple[tuple[int, int] | None, list[tuple[int, int]]]:
    """Smallest candidate size whose distance-field fit has the expected topology.

    Returns that size (``None`` if none up to ``max_size``) and the sizes tried.
    """
    tried = []
    for local, size in _sizes(contours, order, margin, max_size):
        tried.append(size)
        if _dff_components(local, order, size, margin) == len(contours):
            return size, tried
    return None, tried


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


def fit_auto(contours, *, method, order, strategy, omega1, omega2, normalize_sums, margin, seed,
             tolerance, max_size, track_error, measure, metadata, extra_notes=()):  # fmt: skip
    """``fit(size="auto")``: see the module notes.

    Sizes whose distance-field fit has the wrong number of components are
    skipped (a thin part can vanish at one size and break up at the next); the
    first fit whose RMS distance meets ``tolerance`` is returned, else the most
    precise one with the right topology (or, failing that, the last), with a
    note.  The search stops at ``max_size``, after :data:`MAX_TRIES` sizes, when
    the next size would bring the work over :data:`WORK_LIMIT` coefficients,
    after :data:`TIME_LIMIT` seconds, or (AF) at
    :data:`abff_vtk.fitting.api.MAX_AF_COEFFICIENTS`.
    """
    from .api import MAX_AF_COEFFICIENTS, _fit_fixed

    frame = Frame.of(contours)
    if tolerance is None:
        tolerance = DEFAULT_RELATIVE_TOLERANCE * frame.scale
    tolerance = check_tolerance(tolerance, frame.scale)
    kwargs = dict(
        method=method, order=order, strategy=strategy, omega1=omega1, omega2=omega2,
        normalize_sums=normalize_sums, margin=margin, seed=seed, track_error=track_error,
        metadata=metadata, measure=True,
    )  # fmt: skip
    tried: list[tuple[int, int]] = []
    best = last = None
    work = 0
    started = time.perf_counter()
    stopped = None
    af_side = math.isqrt(MAX_AF_COEFFICIENTS)
    if method == "af" and max_size > af_side:
        max_size = af_side
        stopped = f"at {af_side} x {af_side}, the AF limit of {MAX_AF_COEFFICIENTS:,} coefficients"
    for local, size in _sizes(contours, order, margin, max_size):
        cost = size[0] * size[1]
        if len(tried) >= MAX_TRIES:
            stopped = f"after {MAX_TRIES} sizes"
            break
        if tried and work + 2 * cost > WORK_LIMIT:  # a distance-field fit, then the fit
            stopped = f"at {size[0]} x {size[1]}, the work limit of {WORK_LIMIT:,} coefficients"
            break
        elapsed = time.perf_counter() - started
        if tried and elapsed > TIME_LIMIT:
            stopped = f"after {elapsed:.0f} s, over the time limit of {TIME_LIMIT:g} s"
            break
        tried.append(size)
        work += cost
        if _dff_components(local, order, size, margin) != len(contours):
            continue
        work += cost
        result = _fit_fixed(
            contours, size=size, sizes_tried=tuple(tried), extra_notes=extra_notes, **kwargs
        )
        last = result
        ok = result.report.branches is not None and result.report.branches.ok
        rms = result.report.error.rms if result.report.error else np.inf
        if ok and (best is None or rms < best.report.error.rms):
            best = result
        if ok and rms <= tolerance:
            return _with_notes(result, tried, ())
    limit = f"up to {max(s[0] for s in tried)} x {max(s[1] for s in tried)}"
    why = f" (the search stopped {stopped})" if stopped else ""
    if best is None and last is None:
        note = (
            f"no grid {limit} lets the distance-field fit represent this shape with the "
            f"expected number of branches{why}; raise max_size"
        )
        return _fit_fixed(
            contours, size=tried[-1], sizes_tried=tuple(tried),
            extra_notes=(*extra_notes, note), **kwargs,
        )  # fmt: skip
    chosen = best or last
    rms = chosen.report.error.rms if chosen.report.error else float("nan")
    m, n = chosen.report.size
    note = (
        f"the tolerance {tolerance:.3g} was not reached {limit}{why}: the closest was "
        f"{m} x {n}, with RMS {rms:.3g}"
    )
    return _with_notes(chosen, tried, (note,))


def _with_notes(result, tried, notes):
    """``result`` with the sizes tried and more notes in its report."""
    from .api import FitResult

    report = dataclasses.replace(
        result.report, sizes_tried=tuple(tried), notes=(*result.report.notes, *notes)
    )
    return FitResult(result.curve, report)
