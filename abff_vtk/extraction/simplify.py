"""Thin parts and narrow gaps of a picture's objects, removed by a grey opening and closing.

A thresholded outline carries features that are not features of the object:
one-pixel necks that join two objects, one-pixel spurs and cracks, diagonal
pixel chains.  An implicit curve on a grid coarser than a pixel cannot follow
them: it either cuts the neck (one outline becomes two branches) or bridges
the crack (a hole appears).  They are removed from the field before its level
set is traced:

* an *opening* (erosion, then dilation) with a disc removes every part of the
  foreground narrower than the disc;
* a *closing* (dilation, then erosion) removes every gap narrower than it.

The disc for a width ``w`` (pixels) is the set of pixels of a
``s x s`` block, ``s = floor(w) + 1``, whose centres lie in the disc of
diameter ``s`` about the block's centre: ``w = 1`` gives a 2 x 2 block (it
removes one-pixel parts and gaps, straight or diagonal), ``w = 2`` a 3 x 3
block.  Both operations are *flat* grey morphology (:func:`scipy.ndimage.grey_opening`),
which commutes with thresholding: the level set of the simplified field is the
opened and closed level set of the field, at every level.  Away from features
narrower than ``w`` the sub-pixel outline is unchanged: a straight ramp edge
comes back exactly, and only convex and concave corners sharper than the disc
are rounded off (by at most about ``0.2 s`` pixels).

:func:`simplify_contour` does the same for one contour at a larger width,
within that contour's own region (other objects are left out, so that a
closing cannot join it to a neighbour): the fitting of pictures
(:mod:`abff_vtk.outlines`) uses it when a contour's fit keeps an additional
branch at the picture's width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from ..errors import ExtractionError, InputError

__all__ = [
    "DEFAULT_MIN_WIDTH",
    "MAX_MIN_WIDTH",
    "MODES",
    "check_min_width",
    "footprint",
    "open_close",
    "simplify_field",
    "simplify_contour",
    "contour_region",
]

#: Default width in pixels of the thinnest part or gap kept by :func:`extract_contours`
#: (one-pixel necks, spurs and cracks are removed).
DEFAULT_MIN_WIDTH = 1.0

#: How :func:`open_close` simplifies: thin parts removed first, gaps bridged first, or
#: gaps bridged only.
MODES = ("open-close", "close-open", "close")

#: Largest width accepted, in pixels.
MAX_MIN_WIDTH = 64.0


def check_min_width(min_width) -> float:
    """``min_width`` as a float, or an :class:`~abff_vtk.errors.InputError` saying what is wrong."""
    if (
        isinstance(min_width, bool)
        or not isinstance(min_width, (int, float, np.integer, np.floating))
        or not math.isfinite(min_width)
        or not 0 <= min_width <= MAX_MIN_WIDTH
    ):
        raise InputError(
            f"min_width must be a number of pixels from 0 to {MAX_MIN_WIDTH:g} (0 keeps every "
            f"thin part and gap), got {min_width!r}"
        )
    return float(min_width)


def footprint(width: float) -> np.ndarray:
    """The disc that removes parts and gaps up to ``width`` pixels wide (see the module notes).

    Examples
    --------
    >>> from abff_vtk.extraction.simplify import footprint
    >>> footprint(1).astype(int)
    array([[1, 1],
           [1, 1]])
    >>> int(footprint(3).sum())   # a 4 x 4 block without its corners
    12
    """
    side = int(math.floor(check_min_width(width))) + 1
    centre = (side - 1) / 2.0
    y, x = np.mgrid[0:side, 0:side] - centre
    return (x * x + y * y) <= (side / 2.0) ** 2 + 1e-9


def open_close(values: np.ndarray, width: float, *, mode: str = "open-close") -> np.ndarray:
    """``values`` opened, then closed, with :func:`footprint` of ``width`` (a new array).

    ``mode="close-open"`` closes first: a neck or diagonal touch is bridged
    before thin parts are removed.  ``mode="close"`` only closes: gaps are
    bridged and thin parts kept, so that a small object made of thin parts
    joined at points is made whole rather than removed.

    Parts of the super-level sets narrower than the footprint are removed by the
    opening, gaps narrower than it by the closing; ``width < 1`` returns a copy.
    The disc is clipped to the image: outside it neither erodes nor dilates, so
    an object touching the border is not shaved along the edge (a gap narrower
    than the disc between an object and the edge is a narrow gap like any other:
    it is filled).

    Examples
    --------
    A one-pixel line joining two squares is cut; the squares stay exactly as they were:

    >>> import numpy as np
    >>> from abff_vtk.extraction.simplify import open_close
    >>> mask = np.zeros((12, 20))
    >>> mask[2:10, 2:8] = mask[2:10, 12:18] = 1
    >>> mask[5, 8:12] = 1
    >>> out = open_close(mask, 1.0)
    >>> int(out[5, 8:12].sum()), int(out.sum()), bool(np.all(out[2:10, 2:8] == 1))
    (0, 96, True)
    """
    values = np.asarray(values, dtype=float)
    if check_min_width(width) < 1.0 or values.size == 0:
        return values.copy()
    disc = footprint(width)
    high, low = float(np.max(values)), float(np.min(values))

    def erode(v):
        return ndimage.grey_erosion(v, footprint=disc, mode="constant", cval=high)

    def dilate(v):
        return ndimage.grey_dilation(v, footprint=disc, mode="constant", cval=low)

    if mode not in MODES:
        raise InputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "close":
        return erode(dilate(values))
    if mode == "close-open":
        return dilate(erode(erode(dilate(values))))
    return erode(dilate(dilate(erode(values))))


def simplify_field(
    values: np.ndarray, level: float, width: float, *, mode: str = "open-close"
) -> np.ndarray:
    """``values`` with the pixels that :func:`open_close` moves across ``level`` replaced.

    The sides of the level (which pixels are foreground, ``> level``) are those
    of the opened and closed field; every pixel that stays on its side keeps its
    own value, so the sub-pixel outline is exactly the original one wherever no
    part or gap was removed.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extraction.simplify import simplify_field
    >>> y, x = np.mgrid[0:30, 0:30]
    >>> disc = 9.0 - np.hypot(x - 15.2, y - 14.7)        # a smooth disc: nothing to remove
    >>> bool(np.array_equal(simplify_field(disc, 0.0, 2.0), disc))
    True
    """
    values = np.asarray(values, dtype=float)
    simplified = open_close(values, width, mode=mode)
    moved = (simplified > level) != (values > level)
    return np.where(moved, simplified, values)


@dataclass(frozen=True)
class PictureField:
    """What :func:`extract_contours` traced: kept so that one contour can be traced again.

    ``values`` is the field (pixel frame, foreground ``values > level``) after the
    extraction's own opening and closing of ``min_width``; ``scale`` and
    ``offset`` map pixel to output coordinates.
    """

    values: np.ndarray
    level: float
    binary: bool
    min_width: float
    mask_smoothing: int
    scale: tuple[float, float]
    offset: tuple[float, float]


def _region_field(field: PictureField, loop_pixels: np.ndarray, hole: bool) -> np.ndarray:
    """The field of the region one loop bounds, alone, foreground ``> 0``.

    The region is the connected component (foreground, 8-connected; for a hole
    its background, 4-connected, as OpenCV traces them) that the loop encloses,
    with its own holes filled: only its outer boundary is wanted.  Its pixels
    keep their values where those are on the right side of the level; every
    other pixel is background.  A binary picture stays binary (the filled
    region), so it is smoothed as the extraction smooths it.
    """
    fore = field.values > field.level
    source = ~fore if hole else fore
    inside = np.zeros(fore.shape, np.uint8)
    cv2.fillPoly(inside, [np.round(loop_pixels * 256.0).astype(np.int32)], 1, shift=8)
    count, labels = cv2.connectedComponents(
        source.astype(np.uint8), connectivity=4 if hole else 8, ltype=cv2.CV_32S
    )
    overlap = np.bincount(labels[(inside > 0) & source], minlength=count)
    overlap[0] = 0
    region = ndimage.binary_fill_holes(labels == int(np.argmax(overlap)))
    g = field.values - field.level
    if hole:
        g = -g
    scale = float(np.max(np.abs(g))) or 1.0
    if field.binary:
        return np.where(region, scale, -scale)
    eps = 1e-9 * scale
    return np.where(region, np.maximum(g, eps), np.minimum(g, -eps))


def _field_of(result) -> PictureField:
    """The field a result traced, or an :class:`InputError` when it keeps none."""
    field = getattr(result, "field", None)
    if field is None:
        raise InputError(
            "this extraction result keeps no picture field: extract the contours with "
            "extract_contours or contours_from_file"
        )
    return field


def _checked(result, index):
    """The result's field and contour ``index``, or an :class:`InputError` saying what is wrong."""
    field = _field_of(result)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise InputError(f"index must be an integer, got {index!r}")
    if not 0 <= int(index) < len(result):
        raise InputError(f"index {index} is out of range for {len(result)} contour(s)")
    return field, result[int(index)]


def contour_region(result, index: int) -> np.ndarray:
    """The field of one contour's region alone, foreground ``> 0`` (see :func:`simplify_contour`).

    It does not depend on the width, so a caller that simplifies one contour at
    several widths computes it once and passes it as ``region``.
    """
    field, contour = _checked(result, index)
    pixels = (np.asarray(contour.points) - np.asarray(field.offset)) / np.asarray(field.scale)
    return _region_field(field, pixels, contour.is_hole)


def simplify_contour(
    result, index: int, width: float, *, mode: str = "open-close", region=None
) -> tuple:
    """The outer boundaries of one contour's region after removing parts and gaps up to ``width``.

    Parameters
    ----------
    result : ExtractionResult
        From :func:`~abff_vtk.extraction.extract_contours` (or a file or slice
        reader built on it), which keeps the field it traced.
    index : int
        The contour, ``0 <= index < len(result)``.
    width : float
        Pixels, at least the extraction's own ``min_width``.
    mode : {"open-close", "close-open", "close"}
        See :func:`open_close`.
    region : numpy.ndarray, optional
        :func:`contour_region` of the same contour, computed once for several calls.

    Returns
    -------
    tuple of Contour
        The region's outer boundaries, by decreasing area (several when a
        neck was cut; holes are left out), in the result's coordinates and
        orientation (a hole's pieces turn as holes do), each with at least
        the result's minimum area.  Empty when nothing of the region is that
        wide.

    Raises
    ------
    InputError
        ``index`` out of range, a ``width`` that is not a number of pixels, or a
        result that keeps no field (built by hand).

    Examples
    --------
    Two squares joined by a two-pixel-wide bar: at ``width=2`` they are two.

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
    >>> from abff_vtk.extraction.simplify import simplify_contour
    >>> mask = np.zeros((14, 24), np.uint8)
    >>> mask[2:12, 2:10] = mask[2:12, 14:22] = 255
    >>> mask[6:8, 10:14] = 255
    >>> found = extract_contours(mask)
    >>> len(found), len(simplify_contour(found, 0, 2.0))
    (1, 2)
    """
    from .contours import extract_contours
    from .results import Contour

    field, contour = _checked(result, index)
    width = check_min_width(width)
    if region is None:
        region = contour_region(result, index)
    region = simplify_field(region, 0.0, width, mode=mode)
    try:
        pieces = extract_contours(
            region, level=0.0, invert=False, contours="all", holes=False,
            min_area=result.min_area, min_width=0.0,
            mask_smoothing=field.mask_smoothing if field.binary else 0,
            pixel_spacing=field.scale, origin=field.offset,
        )  # fmt: skip
    except ExtractionError:
        return ()
    out = []
    for piece in pieces:
        points = piece.points[::-1].copy() if contour.is_hole else piece.points
        out.append(
            Contour(
                points,
                is_hole=contour.is_hole,
                parent=contour.parent,
                area=piece.area,
                level=contour.level,
                coordinates=contour.coordinates,
            )  # fmt: skip
        )
    return tuple(out)


def simplify_picture(result, width: float, *, mode: str = "open-close") -> tuple:
    """Every contour of a result traced again after removing parts and gaps up to ``width``.

    What :func:`simplify_contour` does for one contour, for all of them at once:
    the regions of the result's outer boundaries (their holes kept) are
    simplified together and traced again, for a curve fitted to all of them.

    Parameters
    ----------
    result : ExtractionResult
        From :func:`~abff_vtk.extraction.extract_contours` (or a file or slice
        reader built on it), which keeps the field it traced.
    width : float
        Pixels, at least the extraction's own ``min_width``.
    mode : {"open-close", "close-open", "close"}
        See :func:`open_close`.

    Returns
    -------
    tuple of Contour
        Outer boundaries by decreasing area, each followed by its holes (holes
        only when the result has any), each with at least the result's minimum
        area; empty when nothing is that wide.

    Raises
    ------
    InputError
        A ``width`` that is not a number of pixels, or a result that keeps no field.

    Examples
    --------
    Two squares joined by a two-pixel-wide bar: at ``width=2`` the bar goes, and
    a curve fitted to them has two branches.

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
    >>> from abff_vtk.extraction.simplify import simplify_picture
    >>> mask = np.zeros((16, 26), np.uint8)
    >>> mask[2:14, 2:11] = mask[2:14, 15:24] = 255
    >>> mask[7:9, 11:15] = 255
    >>> found = extract_contours(mask, contours="all", min_width=0)
    >>> len(found), len(simplify_picture(found, 2.0))
    (1, 2)
    """
    from .contours import extract_contours

    field = _field_of(result)
    width = check_min_width(width)
    inside = np.zeros(field.values.shape, bool)
    for index, contour in enumerate(result):
        if not contour.is_hole:
            inside |= contour_region(result, index) > 0
    g = np.asarray(field.values, dtype=float) - field.level
    scale = float(np.max(np.abs(g))) or 1.0
    if field.binary:
        g = np.where(g > 0, scale, -scale)
    values = np.where(inside, g, -scale)  # holes inside the regions keep their values
    values = simplify_field(values, 0.0, width, mode=mode)
    try:
        found = extract_contours(
            values, level=0.0, invert=False, contours="all",
            holes=any(c.is_hole for c in result), min_area=result.min_area, min_width=0.0,
            mask_smoothing=field.mask_smoothing if field.binary else 0,
            pixel_spacing=field.scale, origin=field.offset,
        )  # fmt: skip
    except ExtractionError:
        return ()
    return tuple(found)
