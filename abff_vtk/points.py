"""Validation, loading and normalisation of planar point contours.

A *contour* is an ``(N, 2)`` float64 array of ``(x, y)`` points ordered along a
closed outline (the last point connects back to the first; it is not repeated).
Several contours (an outline with holes, several objects) are a list of them.

What :func:`as_contours` accepts, and refuses with an :class:`InputError` that
says what to change:

* ``(x, y)`` pairs, or ``(x, y, z)`` triples whose ``z`` is constant (the
  points of a PyVista mesh in a plane ``z = c``, such as ``pv.Circle().points``):
  to :data:`PLANAR_TOLERANCE` of the points' x-y extent, plus the rounding of
  ``z`` in the input's precision.  The ``z`` column is dropped, with a note, and
  :func:`abff_vtk.fit` keeps the plane's ``z`` in the curve's metadata
  (``"z"``), where the VTK and PyVista outputs put the curve back.  Triples whose
  ``z`` varies more are refused: they are not planar;
* real numbers only (Python or NumPy integers and floats); booleans, complex
  numbers, text and object arrays are refused, never converted.  A NumPy
  *masked array* is honoured: its masked points are dropped (the outline joins
  the neighbours of a dropped point);
* finite coordinates of magnitude at most :data:`MAX_COORDINATE`, spanning at
  least :data:`MIN_EXTENT` in all, each contour at least
  :data:`MIN_RELATIVE_EXTENT` of its largest coordinate across (below that,
  double precision cannot resolve the outline at its offset: move the points
  near the origin first).  In that range every number a fit reports (the
  curve's coefficients, squared distances G) is a normal double;
* each contour one *simple* closed outline, and the contours disjoint: no
  contour crosses or touches itself (a figure-eight, a bow-tie, a spike that
  folds back) and no two contours cross, touch or coincide (with
  ``check_outline``).  The test (:mod:`abff_vtk.simplicity`) is exact up to
  :data:`~abff_vtk.simplicity.TOUCH_TOLERANCE` of the shape's size, on a
  bounding-box tree of consecutive segments, so its cost is about ``N log N``
  for an outline (bounded by a work limit for any input).

The argument checks of plain values are in :mod:`abff_vtk.validation`.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError, PointsFileError
from .simplicity import _check_simple
from .validation import _real_array

if TYPE_CHECKING:
    from ._types import PointsLike

__all__ = [
    "as_contours",
    "load_points",
    "Frame",
    "outward_normals",
    "signed_area",
    "thinned",
    "MAX_COORDINATE",
    "MIN_EXTENT",
    "MIN_RELATIVE_EXTENT",
    "PLANAR_TOLERANCE",
    "MAX_POINTS_FILE_BYTES",
]

#: Largest coordinate magnitude accepted: squared distances of points this far
#: apart (G) stay finite doubles.
MAX_COORDINATE = 1e150
#: Smallest extent (larger side of the bounding box of all points) accepted:
#: squared distances down to 1e-32 of the extent squared stay normal doubles.
MIN_EXTENT = 1e-130
#: Smallest ratio of a contour's extent to its largest coordinate magnitude.  At
#: 1e-10 a coordinate carries 2e-6 of the extent of rounding; a unit circle at an
#: offset of 1e15 (ratio 2e-15, rounding 0.2 of its size) is refused.
MIN_RELATIVE_EXTENT = 1e-10
#: How much the ``z`` of ``(x, y, z)`` points may vary, as a fraction of their x-y extent
#: (the larger side of the bounding box), for them to count as lying in a plane
#: ``z = constant``; the rounding of ``z`` in the input's precision (4 ulps of its
#: magnitude) is allowed on top.  1e-6 is 16 float32 ulps of the extent: points that a
#: float32 transform (PyVista's usual point type) moved around the origin stay within it;
#: and it is far below what a fit resolves (its default accuracy target is 1e-3 of the
#: extent), so the outline fitted, the projection onto the x-y plane, is the input's to
#: 1e-12 of its size.  Anything that varies more is a curve in 3-D, refused.
PLANAR_TOLERANCE = 1e-6
#: Largest points file read by :func:`load_points` (bytes).
MAX_POINTS_FILE_BYTES = 256 << 20

#: A polyline longer than this multiple of its convex hull's perimeter is not
#: taken for an ordered outline (an unordered cloud zig-zags across the shape).
_MAX_PERIMETER_RATIO = 25.0


# ----------------------------------------------------------------- contours
def _box(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and larger side of the bounding box, without overflow (for |x| < 8e307)."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = 0.5 * hi - 0.5 * lo
    return 0.5 * lo + 0.5 * hi, 2.0 * float(np.max(half))


def _hull_perimeter(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return 0.0
    v = points[hull.vertices]
    return float(np.sum(np.linalg.norm(v - np.roll(v, -1, axis=0), axis=1)))


#: Points of an outline whose convex hull is taken first (Qhull takes seconds on
#: 1e5 points of a circle, all of them hull vertices).
_HULL_SAMPLE = 4096


def _distinct_up_to_three(pts: np.ndarray) -> int:
    """How many distinct points ``pts`` has, counting no further than 3 (O(N))."""
    if not len(pts):
        return 0
    other = np.any(pts != pts[0], axis=1)
    if not other.any():
        return 1
    second = pts[int(np.argmax(other))]
    return 3 if np.any(other & np.any(pts != second, axis=1)) else 2


_EPS = float(np.finfo(float).eps)


def _ulp(raw) -> float:
    """The relative rounding of the input's numbers: float32 (or float16) arrays round coarser."""
    dtype = getattr(raw, "dtype", None)
    if dtype is not None and np.dtype(dtype).kind == "f" and np.dtype(dtype).itemsize < 8:
        return float(np.finfo(dtype).eps)
    return _EPS


@dataclass(frozen=True)
class _Heights:
    """The ``z`` column of one contour of ``(x, y, z)`` points (after the cleaning)."""

    low: float
    high: float
    largest: float
    ulp: float


def _clean_contour(raw, index: int, notes: list[str]) -> tuple[np.ndarray, _Heights | None]:
    """A contour's ``(N, 2)`` points, and its ``z`` range when it was given ``(x, y, z)``."""
    what = f"contour {index}"
    pts, mask = _real_array(raw, what)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise InputError(
            f"{what}: points must have shape (N, 2), or (N, 3) with a constant z, got {pts.shape}"
        )
    if mask is not None and mask.any():
        masked = np.any(mask, axis=1)
        pts = pts[~masked]
        notes.append(f"{what}: {int(masked.sum())} masked point(s) dropped")
    if not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise InputError(f"{what}: {bad} point(s) are NaN or infinite; remove them first")
    heights = None
    if pts.shape[1] == 3:
        z = pts[:, 2]
        if len(z):
            heights = _Heights(float(z.min()), float(z.max()), float(np.max(np.abs(z))), _ulp(raw))
        pts = np.ascontiguousarray(pts[:, :2])
    if len(pts) > 1:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        pts = pts[keep]
        if len(pts) > 1 and np.all(pts[-1] == pts[0]):
            pts = pts[:-1]
    distinct = _distinct_up_to_three(pts)
    if distinct < 3:
        masked = " (after dropping the masked ones)" if mask is not None and mask.any() else ""
        raise InputError(
            f"{what}: needs at least 3 distinct points, got {distinct}{masked}; "
            "pass the ordered points of a closed outline"
        )
    largest = float(np.max(np.abs(pts)))
    if largest > MAX_COORDINATE:
        raise InputError(
            f"{what}: coordinates reach {largest:.3g}, beyond the supported +-{MAX_COORDINATE:g} "
            "(squared distances would overflow); rescale the points, e.g. to other units"
        )
    centre, extent = _box(pts)
    if extent < MIN_RELATIVE_EXTENT * largest:
        raise InputError(
            f"{what} is only {extent:.3g} across at coordinates up to {largest:.3g}: double "
            f"precision resolves about {np.spacing(largest):.2g} there, too coarse to represent "
            "the outline; subtract an offset first (move the points near the origin)"
        )
    sv = np.linalg.svd((pts - centre) / extent, compute_uv=False)
    if sv[1] <= 1e-9 * sv[0]:
        if heights is not None and heights.high > heights.low:
            raise InputError(
                f"{what}: the points are not planar in z: their x-y projection is a line, so "
                "the curve lies in a plane that is not z = constant; abff-vtk fits curves in "
                "the x-y plane: rotate the points into a plane z = constant first"
            )
        raise InputError(
            f"{what}: all points are collinear, so they bound no area; a closed outline is needed"
        )
    return pts, heights


def _plane_z(contours: list[np.ndarray], heights: list[_Heights | None], notes: list[str]):
    """The ``z`` of the plane of ``(x, y, z)`` contours (None for ``(x, y)`` ones), with a note.

    Raises
    ------
    InputError
        Some contours are triples and others pairs, or ``z`` varies by more
        than :data:`PLANAR_TOLERANCE` of the x-y extent (plus rounding).
    """
    given = [h is not None for h in heights]
    if not any(given):
        return None
    if not all(given):
        pairs, triples = given.index(False), given.index(True)
        raise InputError(
            f"contour {triples} has (x, y, z) points and contour {pairs} (x, y) points: "
            "give every contour the same columns"
        )
    low = min(h.low for h in heights)
    high = max(h.high for h in heights)
    largest = max(h.largest for h in heights)
    ulp = max(h.ulp for h in heights)
    extent = Frame.of(contours).scale
    allowed = PLANAR_TOLERANCE * extent + 4.0 * ulp * largest
    if high - low > allowed:
        raise InputError(
            f"the points are not planar: z varies by {high - low:.3g} (from {low:.6g} to "
            f"{high:.6g}), more than the {allowed:.2g} allowed for a plane z = constant "
            f"({PLANAR_TOLERANCE:g} of their x-y extent {extent:.3g}); abff-vtk fits curves in "
            "the x-y plane: pass (N, 2) points (for a projection onto it: points[:, :2]), or "
            "rotate the points into a plane z = constant first"
        )
    z = 0.5 * low + 0.5 * high
    spread = "" if high == low else f" (z varies by {high - low:.2g}, within {allowed:.2g})"
    notes.append(
        f"(x, y, z) points in the plane z = {z:.6g}{spread}: z was dropped and the curve "
        'fitted in the x-y plane; the curve\'s metadata keeps the plane as "z"'
    )
    return z


def _check_traced_outline(local: np.ndarray, index: int) -> None:
    perimeter = float(np.sum(np.linalg.norm(local - np.roll(local, -1, axis=0), axis=1)))
    # the hull's perimeter is at least twice the larger side of the bounding box
    if perimeter <= _MAX_PERIMETER_RATIO * 2.0 * float(np.max(np.ptp(local, axis=0))):
        return
    # the hull of a sample is inside the hull: its perimeter is a lower bound,
    # enough to accept an outline (and the full hull decides a refusal)
    step = -(-len(local) // _HULL_SAMPLE)
    hull = _hull_perimeter(local[::step]) if step > 1 else 0.0
    if not (hull > 0 and perimeter <= _MAX_PERIMETER_RATIO * hull):
        hull = _hull_perimeter(local)
    if hull > 0 and perimeter > _MAX_PERIMETER_RATIO * hull:
        raise InputError(
            f"contour {index}: the points do not look ordered along a closed outline "
            f"(the polyline through them is {perimeter / hull:.1f} times as long as the "
            "convex hull); abff-vtk needs the points in order along the outline. Sort them "
            "along the contour first (or extract them from an image with `abff-vtk extract`)"
        )


def _contours_with_notes(
    points, *, check_outline: bool = True
) -> tuple[list[np.ndarray], list[str]]:
    """:func:`as_contours`, plus notes on what was done to the input (masked points dropped)."""
    contours, notes, _ = _planar_contours(points, check_outline=check_outline)
    return contours, notes


def _planar_contours(
    points, *, check_outline: bool = True
) -> tuple[list[np.ndarray], list[str], float | None]:
    """:func:`_contours_with_notes`, plus the plane's ``z`` of ``(x, y, z)`` input (else None)."""
    notes: list[str] = []
    items = _split_contours(points)
    cleaned = [_clean_contour(c, i, notes) for i, c in enumerate(items)]
    contours = [c for c, _ in cleaned]
    z = _plane_z(contours, [h for _, h in cleaned], notes)
    frame = Frame.of(contours)
    if check_outline:
        local = [frame.to_normalised(c) for c in contours]
        for i, c in enumerate(local):
            _check_traced_outline(c, i)
        _check_simple(contours, local, frame.to_input)
    return contours, notes, z


def as_contours(points: PointsLike, *, check_outline: bool = True) -> list[np.ndarray]:
    """Validate one contour or a list of contours; return a list of clean arrays.

    Consecutive duplicate points and a repeated closing point are dropped, and
    so are the masked points of a masked array.

    Parameters
    ----------
    points : array_like or sequence of array_like
        An ``(N, 2)`` array, or a list of them (several closed outlines), of
        real numbers (see the module notes for the accepted range); or
        ``(N, 3)`` arrays whose ``z`` is constant (dropped).
    check_outline : bool
        Refuse point lists that do not look ordered along an outline, and
        contours that cross or touch themselves or each other.

    Returns
    -------
    list of numpy.ndarray

    Raises
    ------
    InputError
        Fewer than 3 distinct points, NaN/inf, collinear points, wrong shape or
        type, coordinates out of range, ``(x, y, z)`` points that are not
        planar (``z`` not constant), or (with ``check_outline``) an unordered
        cloud, a self-crossing contour or contours that cross, touch or coincide.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    >>> [c.shape for c in as_contours(np.c_[np.cos(t), np.sin(t)])]
    [(50, 2)]
    >>> [c.shape for c in as_contours(np.c_[np.cos(t), np.sin(t), np.full(50, 0.5)])]
    [(50, 2)]
    >>> as_contours(np.c_[np.cos(t), np.sin(t), np.cos(t)])
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: the points are not planar: z varies by 2 (from -1 to 1), more than the 2e-06 allowed for a plane z = constant (1e-06 of their x-y extent 2); abff-vtk fits curves in the x-y plane: pass (N, 2) points (for a projection onto it: points[:, :2]), or rotate the points into a plane z = constant first
    """
    return _contours_with_notes(points, check_outline=check_outline)[0]


def _split_contours(points) -> list:
    """One contour (an (N, 2) array or a list of pairs) or several (a list, a (K, N, 2) array)."""
    if isinstance(points, np.ndarray) and points.dtype != object:
        return list(points) if points.ndim == 3 else [points]
    if isinstance(points, (list, tuple)):
        if len(points) == 0:
            raise InputError("no contour given: pass an (N, 2) array of ordered outline points")
        return [points] if _is_number_pair(points[0]) else list(points)
    return [points]


def _is_number_pair(item) -> bool:
    """A point, ``(x, y)`` or ``(x, y, z)``, rather than a contour."""
    if np.ma.isMaskedArray(item):
        return np.shape(item) in ((2,), (3,))
    try:
        array = np.asarray(item)
    except (TypeError, ValueError):
        return False
    return array.shape in ((2,), (3,)) and array.dtype.kind in "iufcbUSO"


# ----------------------------------------------------------------- geometry
def signed_area(contour: np.ndarray) -> float:
    """Shoelace area: positive when the contour runs counter-clockwise (y up)."""
    x, y = contour[:, 0], contour[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def outward_normals(contour: np.ndarray, *, hole: bool = False) -> np.ndarray:
    """Unit normals at the points of a closed contour, pointing out of the region.

    Estimated from the neighbouring points (central difference of the two
    adjacent points); outward means away from the bounded region, or into the
    hole's interior when ``hole`` is true.
    """
    tangent = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
    normal = np.c_[tangent[:, 1], -tangent[:, 0]]  # right-hand normal
    if signed_area(contour) < 0:
        normal = -normal
    if hole:
        normal = -normal
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    return normal / np.where(length > 0, length, 1.0)


def thinned(contour: np.ndarray, cell: float) -> np.ndarray:
    """The first point of ``contour`` in each square cell of side ``cell``, in order.

    Cells are aligned with the origin; a contour that visits a cell twice
    keeps its first visit only.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 10_000, endpoint=False)
    >>> circle = np.c_[np.cos(t), np.sin(t)]
    >>> few = thinned(circle, 0.01)
    >>> 600 < len(few) < 900, bool(np.all(np.isin(few, circle)))
    (True, True)
    """
    cells = np.floor(np.asarray(contour) / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, first = np.unique(key, return_index=True)
    return contour[np.sort(first)]


@dataclass(frozen=True)
class Frame:
    """A similarity map between input coordinates and the normalised frame.

    ``normalised = (point - centre) / scale``: the larger side of the points'
    bounding box becomes 1 and its centre the origin.
    """

    centre: tuple[float, float]
    scale: float

    @classmethod
    def of(cls, contours: Sequence[np.ndarray]) -> Frame:
        """The frame of the bounding box of all contours.

        Computed without overflow; refuses points whose extent is below
        :data:`MIN_EXTENT` (or not finite).
        """
        allpts = np.concatenate(contours)
        centre, scale = _box(allpts)
        if not (math.isfinite(scale) and scale >= MIN_EXTENT):
            raise InputError(
                f"the points span only {scale:.3g} (the larger side of their bounding box), "
                f"below the supported {MIN_EXTENT:g}: rescale them, e.g. to other units"
                if math.isfinite(scale)
                else "the points' bounding box is not finite; pass finite coordinates"
            )
        return cls((float(centre[0]), float(centre[1])), scale)

    def to_normalised(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, dtype=float) - np.asarray(self.centre)) / self.scale

    def to_input(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=float) * self.scale + np.asarray(self.centre)


# --------------------------------------------------------------- point files
def load_points(path: str | os.PathLike, *, max_bytes: int = MAX_POINTS_FILE_BYTES) -> np.ndarray:
    """Read points from a CSV with an ``x,y`` header, a headerless 2-column text file, or ``.npy``.

    The file is checked before it is read: it must be a regular file (not a
    FIFO or a device) of at most ``max_bytes``.

    Raises
    ------
    PointsFileError
        The file is missing, unreadable, not a regular file, too large, or does
        not hold an ``(N, 2)`` array of finite numbers.
    """
    from .files import check_input_file

    check_input_file(path, error=PointsFileError, what="points file", max_bytes=max_bytes)
    name = os.fsdecode(os.fspath(path))
    if name.lower().endswith(".npy"):
        try:
            array = np.load(name, allow_pickle=False)
        except Exception as exc:  # a damaged header can raise almost anything
            if isinstance(exc, MemoryError):
                raise PointsFileError(f"{name!r} claims an array too large to load") from exc
            raise PointsFileError(f"cannot read {name!r} as a .npy (N, 2) array: {exc}") from exc
        if not isinstance(array, np.ndarray):  # np.load opens .npz archives too
            if hasattr(array, "close"):
                array.close()
            raise PointsFileError(
                f"{name!r} is an archive, not a .npy array; save one (N, 2) array"
            )
        if array.dtype.kind not in "iuf":
            raise PointsFileError(f"{name!r} holds {array.dtype} data; expected numbers")
    else:
        try:
            # utf-8-sig: a byte-order mark (Excel's "CSV UTF-8") is not part of the header
            with open(name, encoding="utf-8-sig") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise PointsFileError(f"cannot read points file {name!r}: {exc}") from exc
        array = _parse_text_points(text, name)
    with np.errstate(over="ignore"):
        array = np.asarray(array, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        volumes = " (a volume is a 3-D [z, y, x] .npy)" if array.ndim > 3 else ""
        raise PointsFileError(
            f"{name!r} must hold an (N, 2) array of x, y, got shape {array.shape}{volumes}"
        )
    if not np.all(np.isfinite(array)):
        raise PointsFileError(f"{name!r} contains NaN or infinite coordinates")
    return array


def _parse_text_points(text: str, name: str) -> np.ndarray:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise PointsFileError(f"{name!r} holds no points")
    dialect_delim = "," if "," in lines[0] else None
    rows = []
    reader = (
        csv.reader(io.StringIO("\n".join(lines)), delimiter=",")
        if dialect_delim
        else (ln.split() for ln in lines)
    )
    try:
        for lineno, row in enumerate(reader, start=1):
            cells = [c.strip() for c in row if c.strip() != ""]
            if lineno == 1:
                low = [c.lower() for c in cells]
                if low[:2] == ["x", "y"]:
                    continue
            if len(cells) != 2:
                raise PointsFileError(
                    f"{name!r} line {lineno}: expected 2 columns (x, y), got {len(cells)}"
                )
            try:
                rows.append((float(cells[0]), float(cells[1])))
            except ValueError as exc:
                raise PointsFileError(f"{name!r} line {lineno}: not a number: {exc}") from exc
    except csv.Error as exc:
        raise PointsFileError(f"{name!r} is not a valid CSV file: {exc}") from exc
    if not rows:
        raise PointsFileError(f"{name!r} holds no points")
    return np.array(rows)
