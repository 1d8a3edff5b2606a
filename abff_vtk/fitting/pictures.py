"""Fitting a picture's contours: thin parts simplified away until no additional branch is left.

A contour traced in a picture is fitted as points are (:func:`abff_vtk.fit`),
with the picture's defaults: the grid size is searched (``size="auto"``) from
17 x 17 up to :func:`~abff_vtk.fitting.sizing.pixel_max_size` of the contour,
until the RMS distance is within half the *fidelity tolerance*
``tolerance_px`` (pixels; default :data:`DEFAULT_TOLERANCE_PX`) and the
largest distance within it (:data:`TARGETS`; on a mask drawn anti-aliased,
whose sub-pixel outline is worth following closer, a tenth and 0.4 of it:
:data:`ANTI_ALIASED_TARGETS`).  The
extraction has already removed parts and gaps up to ``2 * tolerance_px``
pixels wide (its ``min_width``, see :mod:`abff_vtk.extraction.simplify`).

When the fit still has an additional branch (a neck a few pixels wide that
the grid cannot hold breaks the outline in two, a narrow crack closes into a
hole), the contour's own region is simplified again at wider widths
(:data:`WIDTH_STEPS` pixels more; at each, thin parts removed first, then
narrow gaps bridged first, then gaps bridged only) and the outline(s) left are fitted as one curve
expecting one branch each, until none is additional.  A neck that is
cut gives two branches, both expected; a part thinner than the width goes.
The widths used beyond the tolerance are said in the report's notes, so the
fit never silently follows less of the picture than was asked.

When the fit has no additional branch but stays farther than the largest
distance asked for (at every size up to the cap), the outline carries
features a pixel or two wide that no grid up to the cap follows: spurs,
cracks and bumps of pixel noise in a thresholded photograph.  The contour's
region is then opened and closed at :data:`FIDELITY_STEPS` pixels more and
refitted at the size already reached; a simplification that leaves one outline within :data:`FIDELITY_AREA` of its
area and brings the largest distance down is kept, and the note says how wide, and how far the fit is
from the outline left and was from the outline as traced.  An explicit
``tolerance`` or grid ``size`` fits the outline as traced.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import AbffError, InputError
from .result import FitResult

if TYPE_CHECKING:
    from .._types import SizeLike
    from ..extraction import ExtractionResult

__all__ = [
    "DEFAULT_TOLERANCE_PX",
    "WIDTH_STEPS",
    "FIDELITY_STEPS",
    "FIDELITY_AREA",
    "TARGETS",
    "ANTI_ALIASED_TARGETS",
    "PictureFit",
    "check_tolerance_px",
    "tolerance_px_arg",
    "picture_keywords",
    "fit_picture_contour",
    "fit_picture_curve",
]

#: Default fidelity tolerance of a picture's contours, in pixels: parts and gaps up to
#: twice as wide are simplified away, and the size search aims at an RMS of half of it.
DEFAULT_TOLERANCE_PX = 0.5

#: The size search's targets on a picture's contour, as fractions of ``tolerance_px``: RMS
#: distance and largest distance (a mask's staircase, a photograph's pixel noise).
TARGETS = (0.5, 1.0)

#: The same on a mask drawn anti-aliased, whose sub-pixel outline is worth following
#: closer (``0.05`` and ``0.2`` px at the default tolerance).
ANTI_ALIASED_TARGETS = (0.1, 0.4)

#: Pixels added to the extraction's ``min_width``, in turn, for a contour whose fit
#: keeps an additional branch.
WIDTH_STEPS = (1.0, 2.0, 3.0, 4.0, 6.0)


#: Pixels added to the extraction's ``min_width``, in turn, for a contour whose fit has
#: no additional branch but stays farther than the tolerance from its outline.
FIDELITY_STEPS = (1.0, 2.0)

#: Largest change of a contour's area, as a fraction, that such a simplification may make.
FIDELITY_AREA = 0.05


def check_tolerance_px(tolerance_px) -> float:
    """``tolerance_px`` as a float, or an :class:`~abff_vtk.errors.InputError` naming the problem."""
    from ..extraction.simplify import MAX_MIN_WIDTH

    if (
        isinstance(tolerance_px, bool)
        or not isinstance(tolerance_px, (int, float, np.integer, np.floating))
        or not math.isfinite(tolerance_px)
        or not 0 < tolerance_px <= MAX_MIN_WIDTH / 2
    ):
        raise InputError(
            f"the fidelity tolerance must be a number of pixels greater than 0 and at most "
            f"{MAX_MIN_WIDTH / 2:g}, got {tolerance_px!r} (default {DEFAULT_TOLERANCE_PX:g})"
        )
    return float(tolerance_px)


def tolerance_px_arg(text: str) -> float:
    """``--tolerance-px`` of the command lines (``fit``, ``batch``): an argparse type."""
    import argparse

    from ..extraction.simplify import MAX_MIN_WIDTH

    try:
        return check_tolerance_px(float(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"expected a number of pixels greater than 0 and at most {MAX_MIN_WIDTH / 2:g}, "
            f"got {text!r}"
        ) from None


@dataclass(frozen=True)
class PictureFit:
    """One contour of a picture, fitted.

    Attributes
    ----------
    result : FitResult
        The curve and its report (``expected`` is the number of outlines fitted).
    points : tuple of numpy.ndarray
        The outline(s) fitted: the contour itself, or what is left of it after
        the wider simplification (several when a neck was cut).
    min_width : float
        Pixels: parts and gaps up to this wide were removed from this contour.
    """

    result: FitResult
    points: tuple[np.ndarray, ...]
    min_width: float


def picture_keywords(
    contours: Sequence[np.ndarray],
    *,
    pixel_spacing: Sequence[float] = (1.0, 1.0),
    order: int = 3,
    size=None,
    tolerance: float | None = None,
    max_size: int | None = None,
    min_size: int | None = None,
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
    anti_aliased: bool = False,
) -> dict:
    """The size keywords of :func:`~abff_vtk.fitting.options.fit_arguments` for contours of a picture.

    ``size`` defaults to ``"auto"``; ``tolerance`` (contour units) to half of
    ``tolerance_px`` pixels; ``max_size`` to
    :func:`~abff_vtk.fitting.sizing.pixel_max_size` of ``contours``; the
    smallest size tried is 17 (or ``max_size`` when smaller).  The knot cells
    are square in pixels (``cell_aspect``: the pixel's height over its width),
    so that non-square pixels get as many knots per pixel along both axes.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.fitting.pictures import picture_keywords
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> picture_keywords([np.c_[200 * np.cos(t), 50 * np.sin(t)]])
    {'size': 'auto', 'tolerance': 0.25, 'max_size': 162, 'min_size': 17, 'max_deviation': 0.5, 'cell_aspect': 1.0}
    >>> picture_keywords([np.c_[200 * np.cos(t), 50 * np.sin(t)]], anti_aliased=True)['max_deviation']
    0.2
    """
    from .sizing import PICTURE_MIN_SIZE, pixel_max_size

    tolerance_px = check_tolerance_px(tolerance_px)
    spacing = tuple(float(v) for v in pixel_spacing)
    rms_fraction, max_fraction = ANTI_ALIASED_TARGETS if anti_aliased else TARGETS
    pixel = float(np.sqrt(abs(spacing[0] * spacing[1])))
    max_deviation = None
    if tolerance is None:
        tolerance = rms_fraction * tolerance_px * pixel
        max_deviation = max_fraction * tolerance_px * pixel
    if max_size is None:
        max_size = pixel_max_size(contours, pixel_spacing=spacing, order=order)
    return dict(
        size="auto" if size is None else size, tolerance=tolerance, max_size=max_size,
        min_size=min(PICTURE_MIN_SIZE, max_size) if min_size is None else min_size,
        max_deviation=max_deviation, cell_aspect=abs(spacing[1] / spacing[0]),
    )  # fmt: skip


def fit_picture_contour(
    extraction: ExtractionResult,
    index: int,
    *,
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
    size: SizeLike | None = None,
    tolerance: float | None = None,
    max_size: int | None = None,
    min_size: int | None = None,
    **options: Any,
) -> PictureFit:
    """Fit one contour of an extraction result, simplifying it until no branch is additional.

    Parameters
    ----------
    extraction : ExtractionResult
        From :func:`~abff_vtk.extraction.extract_contours` or
        :func:`~abff_vtk.extraction.contours_from_file`.
    index : int
        Which contour.
    tolerance_px : float
        The fidelity tolerance in pixels (see the module notes).
    size, tolerance, max_size, min_size :
        As :func:`~abff_vtk.fitting.options.fit_arguments` takes them; ``None``
        for the picture's defaults (:func:`picture_keywords`).
    **options
        The other keywords of :func:`~abff_vtk.fitting.options.fit_arguments`
        (``method``, ``order``, ``strategy``, ``seed`` ...).

    Returns
    -------
    PictureFit

    Raises
    ------
    InputError
        Invalid options or ``index``.

    Examples
    --------
    Two discs joined by a three-pixel neck: one contour, cut at the neck, two branches.

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
    >>> from abff_vtk.fitting.pictures import fit_picture_contour
    >>> y, x = np.mgrid[0:60, 0:120]
    >>> mask = (np.hypot(x - 30, y - 30) < 22) | (np.hypot(x - 90, y - 30) < 22)
    >>> mask |= (abs(y - 30) <= 1) & (x > 40) & (x < 80)
    >>> found = extract_contours(mask.astype(np.uint8) * 255)
    >>> fitted = fit_picture_contour(found, 0)
    >>> report = fitted.result.report
    >>> report.branches.additional, report.branches.expected >= 1
    (0, True)
    """
    from .options import fit_arguments

    tolerance_px = check_tolerance_px(tolerance_px)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise InputError(f"index must be an integer, got {index!r}")
    if not 0 <= int(index) < len(extraction):
        raise InputError(f"index {index} is out of range for {len(extraction)} contour(s)")
    metadata = extraction.metadata()
    sizes = dict(size=size, tolerance=tolerance, max_size=max_size, min_size=min_size)
    keywords_of, fitted = _fitters(extraction, tolerance_px, sizes, options)

    contour = np.asarray(extraction[int(index)].points)
    first = fitted([contour])
    base = float(getattr(extraction, "min_width", 0.0))
    if getattr(extraction, "field", None) is None:
        return PictureFit(first, (contour,), base)
    from ..extraction.simplify import contour_region, simplify_contour

    if _ok(first):
        # the largest distance the search aimed at; None when the user set the tolerance
        target = keywords_of([contour])["max_deviation"]
        error = first.report.error
        if target is None or size not in (None, "auto") or error is None or error.max <= target:
            return PictureFit(first, (contour,), base)

        def fit_at(points, grid) -> FitResult:
            # at the size the search chose: its sizes are the report's, and its notes say the rest
            from .api import _fit_checked

            arguments = fit_arguments(metadata=metadata, size=grid, **options)
            return _fit_checked(points, arguments, first.report.sizes_tried)

        return _fidelity_pass(
            extraction, int(index), first, contour, base, target, tolerance_px, fit_at
        )

    region = contour_region(extraction, int(index))  # the same at every width: once

    def pieces_at(width: float, mode: str) -> tuple:
        return simplify_contour(extraction, int(index), width, mode=mode, region=region)

    return _simplified_until_ok(first, (contour,), base, pieces_at, fitted, tolerance_px,
                                "this contour")  # fmt: skip


def fit_picture_curve(
    extraction: ExtractionResult,
    *,
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
    size: SizeLike | None = None,
    tolerance: float | None = None,
    max_size: int | None = None,
    min_size: int | None = None,
    **options: Any,
) -> PictureFit:
    """Fit every contour of an extraction result as one curve, simplifying until no branch is additional.

    What :func:`fit_picture_contour` does for one contour, for all of them in
    one curve (``abff-vtk fit IMAGE --one-curve``, :class:`FitFilter` on an
    image): a fit that keeps an additional branch is fitted again to the
    whole picture simplified at :data:`WIDTH_STEPS` pixels more
    (:func:`~abff_vtk.extraction.simplify.simplify_picture`), expecting one
    branch per outline left, until none is additional; the note says how wide.

    Parameters and the rest are those of :func:`fit_picture_contour`.

    Examples
    --------
    Two discs joined by a one-pixel neck, and a third disc: one curve, no additional branch.

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
    >>> from abff_vtk.fitting.pictures import fit_picture_curve
    >>> y, x = np.mgrid[0:60, 0:170]
    >>> mask = (np.hypot(x - 30, y - 30) < 22) | (np.hypot(x - 90, y - 30) < 22)
    >>> mask |= (abs(y - 30) <= 1) & (x > 40) & (x < 80)
    >>> mask |= np.hypot(x - 145, y - 30) < 18
    >>> found = extract_contours(mask.astype(np.uint8) * 255, contours="all")
    >>> branches = fit_picture_curve(found).result.report.branches
    >>> branches.additional, branches.count == branches.expected
    (0, True)
    """
    tolerance_px = check_tolerance_px(tolerance_px)
    sizes = dict(size=size, tolerance=tolerance, max_size=max_size, min_size=min_size)
    _, fitted = _fitters(extraction, tolerance_px, sizes, options)

    traced = tuple(np.asarray(c.points) for c in extraction)
    first = fitted(traced)
    base = float(getattr(extraction, "min_width", 0.0))
    if _ok(first) or getattr(extraction, "field", None) is None:
        return PictureFit(first, traced, base)
    from ..extraction.simplify import simplify_picture

    def pieces_at(width: float, mode: str) -> tuple:
        return simplify_picture(extraction, width, mode=mode)

    return _simplified_until_ok(first, traced, base, pieces_at, fitted, tolerance_px,
                                "the picture")  # fmt: skip


def _fitters(extraction, tolerance_px: float, sizes: dict, options: dict):
    """``keywords_of(contours)`` and ``fitted(contours)``: contours of ``extraction`` fitted
    with the picture's size keywords (:func:`picture_keywords`; ``sizes`` the ones given)."""
    from .api import fit
    from .options import fit_arguments

    metadata = extraction.metadata()
    spacing = tuple(extraction.pixel_spacing)
    anti_aliased = bool(getattr(extraction, "anti_aliased", False))

    def keywords_of(contours) -> dict:
        return picture_keywords(
            contours, pixel_spacing=spacing, order=options.get("order", 3),
            tolerance_px=tolerance_px, anti_aliased=anti_aliased, **sizes,
        )  # fmt: skip

    def fitted(contours) -> FitResult:
        keywords = keywords_of(contours)
        if sizes["min_size"] is not None:  # never above the cap of these contours
            keywords["min_size"] = min(sizes["min_size"], keywords["max_size"])
        arguments = fit_arguments(metadata=metadata, **keywords, **options)
        return fit(list(contours) if len(contours) > 1 else contours[0], **arguments)

    return keywords_of, fitted


def _simplified_until_ok(first, traced, base, pieces_at, fitted, tolerance_px, what_of):
    """The fit of ``traced`` simplified at :data:`WIDTH_STEPS` pixels more until no branch is additional.

    ``first`` is the fit of ``traced`` (it keeps an additional branch);
    ``pieces_at(width, mode)`` the outlines left at a width, ``fitted(points)``
    their fit; ``what_of`` names what is simplified in the note ("this contour",
    "the picture").  Widths grow, and at each the modes of
    :data:`~abff_vtk.extraction.simplify.MODES` are tried in turn, until a fit has
    no additional branch; the fit closest to the expected branches is kept.
    """
    from ..extraction.simplify import MAX_MIN_WIDTH, MODES

    best = (first, traced, base, None)
    gone = None
    for step in WIDTH_STEPS:
        width = min(base + step, MAX_MIN_WIDTH)
        left = False
        for mode in MODES:
            pieces = pieces_at(width, mode)
            if not pieces:
                gone = (
                    f"nothing of {what_of} is wider than {width:g} px: it was fitted as "
                    f"traced, with its additional branch(es)"
                )
                continue
            left = True
            points = tuple(np.asarray(p.points) for p in pieces)
            try:
                result = fitted(points)
            except AbffError:  # this simplification cannot be fitted: the others may be
                continue
            if _off(result) < _off(best[0]):
                best = (result, points, width, mode)
            if _ok(result):
                break
        if _ok(best[0]) or not left:
            break
    result, points, width, mode = best
    if width == base:
        note = gone or (
            f"parts and gaps up to {base + WIDTH_STEPS[-1]:g} px wide were removed in turn, "
            "and none of these fits came closer to the expected branches: fitted as traced"
        )
    else:
        what = "gaps up to" if mode == "close" else "parts and gaps up to"
        done = "bridged in" if mode == "close" else "removed from"
        branches = result.report.branches
        outcome = (
            "so that the curve has no additional branch"
            if _ok(result)
            else f"which came closest to the expected branches: {branches.count} for "
            f"{branches.expected}"
        )
        note = (
            f"{what} {width:g} px wide were {done} {what_of} (the tolerance "
            f"{tolerance_px:g} px allows {2 * tolerance_px:g} px), {outcome}; "
            f"{len(points)} outline(s) left"
        )
    report = dataclasses.replace(result.report, notes=(*result.report.notes, note))
    return PictureFit(FitResult(result.curve, report), points, width)


def _fidelity_pass(extraction, index, first, contour, base, target, tolerance_px, fit_at):
    """A fit within ``target`` of the contour simplified a little more, or ``first`` as it is.

    ``first`` has the expected branches but a largest distance over ``target``
    at every size its search tried: features a pixel or two wide (spurs,
    cracks, bumps of pixel noise, the tips of thin wedges) that no grid up to
    the cap follows.  The contour's region is opened and closed at
    :data:`FIDELITY_STEPS` pixels more than the extraction did and refitted at
    the size ``first`` has (``fit_at(points, size)``; finer grids cost more
    than they gave on real pictures): a simplification that leaves the
    contour one outline of about its area and brings the largest distance
    down is kept, with a note that says how wide, and how far its fit is.
    """
    from ..extraction.simplify import MAX_MIN_WIDTH, contour_region, simplify_contour

    region = contour_region(extraction, index)
    area = abs(float(extraction[index].area))
    m, n = first.report.size
    best = None  # (result, points, width)

    def better(result) -> bool:
        if not _ok(result) or result.report.error is None:
            return False
        return result.report.error.max < (best or (first,))[0].report.error.max

    for step in FIDELITY_STEPS:
        width = min(base + step, MAX_MIN_WIDTH)
        pieces = simplify_contour(extraction, index, width, mode="open-close", region=region)
        if len(pieces) != 1 or abs(abs(float(pieces[0].area)) - area) > FIDELITY_AREA * area:
            continue  # the simplification took a part or a hole away, or much of its area
        points = np.asarray(pieces[0].points)
        try:
            result = fit_at(points, (m, n))
        except AbffError:  # this simplification cannot be fitted: the next may be
            continue
        if better(result):
            best = (result, points, width)
        if best is not None and best[0].report.error.max <= target:
            break
    if best is None:
        return PictureFit(first, (contour,), base)
    result, points, width = best
    worst = result.report.error.max
    outcome = (
        f"so that the curve is within {target:g} px of the outline left"
        if worst <= target
        else f"which brought the largest distance closest to {target:g} px"
    )
    note = (
        f"parts and gaps up to {width:g} px wide were removed from this contour (the tolerance "
        f"{tolerance_px:g} px allows {2 * tolerance_px:g} px), {outcome}: {worst:.3g} px at "
        f"{result.report.size[0]} x {result.report.size[1]}, against "
        f"{first.report.error.max:.3g} px as traced"
    )
    # the search's notes (about the outline as traced), the fit's own, then this one
    notes = dict.fromkeys((*first.report.notes, *result.report.notes, note))
    report = dataclasses.replace(result.report, notes=tuple(notes))
    return PictureFit(FitResult(result.curve, report), (points,), width)


def _off(result: FitResult) -> float:
    """How far a fit's branches are from the expected: a missing one weighs more than an extra."""
    branches = result.report.branches
    if branches is None:
        return math.inf
    return branches.additional + 1.5 * max(0, branches.expected - branches.count)


def _ok(result: FitResult) -> bool:
    branches = result.report.branches
    return branches is not None and branches.ok
