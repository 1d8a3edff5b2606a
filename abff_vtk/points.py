"""Validation, loading and normalisation of planar point contours, and argument checks.

A *contour* is an ``(N, 2)`` float64 array of ``(x, y)`` points ordered along a
closed outline (the last point connects back to the first; it is not repeated).
Several contours (an outline with holes, several objects) are a list of them.

What :func:`as_contours` accepts, and refuses with an :class:`InputError` that
says what to change:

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
  ``check_order``).  The test is exact up to :data:`TOUCH_TOLERANCE` of the
  shape's size, on a bounding-box tree of consecutive segments, so its cost is
  about ``N log N`` for an outline (bounded by a work limit for any input).

The argument checks (:func:`check_integer`, :func:`check_real`,
:func:`check_flag`, :func:`as_point_array`) are the one place where the public
functions of the package validate plain values.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError, PointsFileError

__all__ = [
    "as_contours",
    "as_point_array",
    "check_flag",
    "check_integer",
    "check_real",
    "load_points",
    "Frame",
    "outward_normals",
    "signed_area",
    "MAX_COORDINATE",
    "MIN_EXTENT",
    "MIN_RELATIVE_EXTENT",
    "MAX_POINTS_FILE_BYTES",
    "TOUCH_TOLERANCE",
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
#: Two segments closer than this fraction of the shape's size touch.
TOUCH_TOLERANCE = 1e-13
#: Largest points file read by :func:`load_points` (bytes).
MAX_POINTS_FILE_BYTES = 256 << 20

#: A polyline longer than this multiple of its convex hull's perimeter is not
#: taken for an ordered outline (an unordered cloud zig-zags across the shape).
_MAX_PERIMETER_RATIO = 25.0
#: A self-crossing that closes a loop of at most this many segments is a twist (noise).
_SMALL_LOOP = 8
#: Segment pairs the crossing test may examine before it gives up.
_CROSSING_WORK_LIMIT = 20_000_000
#: Segment-box pairs handled at once by the crossing test (bounds its memory).
_CROSSING_CHUNK = 1 << 16


# ------------------------------------------------------------ argument checks
def _kind(value) -> str:
    return type(value).__name__


def check_integer(
    value, name: str, *, minimum: int | None = None, maximum: int | None = None, hint: str = ""
) -> int:
    """``value`` as an ``int``: Python and NumPy integers only (not bools, floats or text).

    Raises
    ------
    InputError
        Naming ``name``, when ``value`` is not an integer or is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> check_integer(np.int32(3), "order")
    3
    >>> check_integer(3.0, "order")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: order must be an integer, got 3.0 (float)
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r} ({_kind(value)}){hint}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {value}{hint}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} must be at most {maximum}, got {value}{hint}")
    return value


def check_real(
    value,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: bool = False,
    hint: str = "",
) -> float:
    """``value`` as a finite ``float``: Python or NumPy integers and floats (not bools or text).

    ``minimum`` is inclusive unless ``exclusive_minimum``; ``maximum`` is inclusive.

    Raises
    ------
    InputError
        Naming ``name``, when ``value`` is not a real number, is NaN or
        infinite, or is out of range.

    Examples
    --------
    >>> check_real(1e-4, "omega1", minimum=0.0)
    0.0001
    >>> check_real("0.1", "margin")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: margin must be a number, got '0.1' (str)
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (numbers.Real, np.integer, np.floating)
    ):
        raise InputError(f"{name} must be a number, got {value!r} ({_kind(value)}){hint}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range
        number = math.copysign(math.inf, value)
    if not math.isfinite(number):
        raise InputError(f"{name} must be a finite number, got {value!r}{hint}")
    if minimum is not None and (number <= minimum if exclusive_minimum else number < minimum):
        relation = "greater than" if exclusive_minimum else "at least"
        raise InputError(f"{name} must be {relation} {minimum:g}, got {number:g}{hint}")
    if maximum is not None and number > maximum:
        raise InputError(f"{name} must be at most {maximum:g}, got {number:g}{hint}")
    return number


def check_flag(value, name: str) -> bool:
    """``value`` as a ``bool``: ``True``/``False`` (Python or NumPy) only.

    Examples
    --------
    >>> check_flag(False, "measure")
    False
    """
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be True or False, got {value!r} ({_kind(value)})")
    return bool(value)


def _real_array(raw, what: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``raw`` as a float64 array, refusing what is not real numbers.

    Returns the array and, for a masked array, its mask (else ``None``); masked
    entries of the array are NaN.
    """
    mask = None
    if np.ma.isMaskedArray(raw):
        mask = np.ma.getmaskarray(raw)
        raw = np.ma.getdata(raw)
    try:
        array = np.asarray(raw)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise InputError(f"{what}: points must be numbers of shape (N, 2): {exc}") from None
    kind = array.dtype.kind
    if kind == "c":
        raise InputError(
            f"{what}: points are complex numbers; pass real (x, y) pairs "
            "(for points stored as x + iy: np.c_[z.real, z.imag])"
        )
    if kind == "b":
        raise InputError(f"{what}: points are booleans; pass (x, y) numbers")
    if kind not in "iuf":
        described = {"U": "text", "S": "bytes", "O": "Python objects", "V": "structured records"}
        raise InputError(
            f"{what}: points must be numbers (int or float), got an array of "
            f"{described.get(kind, str(array.dtype))}; convert them to an (N, 2) float array"
        )
    with np.errstate(over="ignore"):  # a long double beyond the float range becomes inf
        array = np.array(array, dtype=np.float64)
    if mask is not None:
        mask = np.broadcast_to(mask, array.shape)
        array[mask] = np.nan
    return array, mask


def as_point_array(points, *, name: str = "points", finite: bool = True) -> np.ndarray:
    """``points`` as an ``(N, 2)`` float64 array; one ``(2,)`` pair is one point.

    Masked entries of a masked array become NaN.  With ``finite`` (the default)
    NaN or infinite coordinates are refused; without, they are kept (the
    curve's evaluation returns NaN for them).

    Raises
    ------
    InputError
        Not real numbers, not ``(N, 2)``, or (with ``finite``) not finite.
    """
    pts, _ = _real_array(points, name)
    if pts.ndim == 1 and pts.size == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{name} must have shape (N, 2), got {pts.shape}")
    if finite and not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise InputError(f"{name}: {bad} point(s) are NaN, infinite or masked; remove them first")
    return pts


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


def _clean_contour(raw, index: int, notes: list[str]) -> np.ndarray:
    what = f"contour {index}"
    pts, mask = _real_array(raw, what)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{what}: points must have shape (N, 2), got {pts.shape}")
    if mask is not None and mask.any():
        masked = np.any(mask, axis=1)
        pts = pts[~masked]
        notes.append(f"{what}: {int(masked.sum())} masked point(s) dropped")
    if not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise InputError(f"{what}: {bad} point(s) are NaN or infinite; remove them first")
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
        raise InputError(
            f"{what}: all points are collinear, so they bound no area; a closed outline is needed"
        )
    return pts


def _check_ordered(local: np.ndarray, index: int) -> None:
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


def _contours_with_notes(points, *, check_order: bool = True) -> tuple[list[np.ndarray], list[str]]:
    """:func:`as_contours`, plus notes on what was done to the input (masked points dropped)."""
    notes: list[str] = []
    items = _split_contours(points)
    contours = [_clean_contour(c, i, notes) for i, c in enumerate(items)]
    frame = Frame.of(contours)
    if check_order:
        local = [frame.to_normalised(c) for c in contours]
        for i, c in enumerate(local):
            _check_ordered(c, i)
        _check_simple(contours, local, frame)
    return contours, notes


def as_contours(points, *, check_order: bool = True) -> list[np.ndarray]:
    """Validate one contour or a list of contours; return a list of clean arrays.

    Consecutive duplicate points and a repeated closing point are dropped, and
    so are the masked points of a masked array.

    Parameters
    ----------
    points : array_like or sequence of array_like
        An ``(N, 2)`` array, or a list of them (several closed outlines), of
        real numbers (see the module notes for the accepted range).
    check_order : bool
        Refuse point lists that do not look ordered along an outline, and
        contours that cross or touch themselves or each other.

    Returns
    -------
    list of numpy.ndarray

    Raises
    ------
    InputError
        Fewer than 3 distinct points, NaN/inf, collinear points, wrong shape or
        type, coordinates out of range, or (with ``check_order``) an unordered
        cloud, a self-crossing contour or contours that cross, touch or coincide.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    >>> [c.shape for c in as_contours(np.c_[np.cos(t), np.sin(t)])]
    [(50, 2)]
    """
    return _contours_with_notes(points, check_order=check_order)[0]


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
    if np.ma.isMaskedArray(item):
        return np.shape(item) == (2,)
    try:
        array = np.asarray(item)
    except (TypeError, ValueError):
        return False
    return array.shape == (2,) and array.dtype.kind in "iufcbUSO"


# ------------------------------------------------- crossings and touchings
def _leaf_boxes(starts: np.ndarray, ends: np.ndarray, leaves: int, pad: float) -> np.ndarray:
    """Rows ``xlo, ylo, xhi, yhi`` of the segments' padded boxes; empty boxes after them."""
    boxes = np.empty((4, leaves))
    boxes[:2] = np.inf
    boxes[2:] = -np.inf
    count = len(starts)
    boxes[:2, :count] = (np.minimum(starts, ends) - pad).T
    boxes[2:, :count] = (np.maximum(starts, ends) + pad).T
    return boxes


def _overlap(boxes: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    xlo, ylo, xhi, yhi = boxes
    return (xlo[a] <= xhi[b]) & (xlo[b] <= xhi[a]) & (ylo[a] <= yhi[b]) & (ylo[b] <= yhi[a])


_PAIR4 = (np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1]))
_PAIR3 = (np.array([0, 0, 1]), np.array([0, 1, 1]))


def _children(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Child node pairs of the node pairs ``a <= b`` (three for a node with itself)."""
    same = a == b
    ad, bd, s = 2 * a[~same], 2 * b[~same], 2 * a[same]
    return (
        np.concatenate([(ad[:, None] + _PAIR4[0]).ravel(), (s[:, None] + _PAIR3[0]).ravel()]),
        np.concatenate([(bd[:, None] + _PAIR4[1]).ravel(), (s[:, None] + _PAIR3[1]).ravel()]),
    )


class _TooTangled(Exception):
    pass


def _segment_contacts(p1, p2, q1, q2, tol):
    """Which segment pairs cross (properly) or touch (come within ``tol``), and where.

    Returns ``(kind, where, overlap)``: 2 crossing, 1 touching, 0 neither; the
    point of contact; whether a touching pair runs together along a stretch.
    """
    r, s = p2 - p1, q2 - q1
    lr = np.hypot(r[:, 0], r[:, 1])
    ls = np.hypot(s[:, 0], s[:, 1])

    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    # signed distances of each segment's ends from the other's line
    e1, e2 = cross(s, p1 - q1) / ls, cross(s, p2 - q1) / ls
    e3, e4 = cross(r, q1 - p1) / lr, cross(r, q2 - p1) / lr
    proper = (((e1 > tol) & (e2 < -tol)) | ((e1 < -tol) & (e2 > tol))) & (
        ((e3 > tol) & (e4 < -tol)) | ((e3 < -tol) & (e4 > tol))
    )

    def foot(point, start, d, length):
        t = np.clip(np.einsum("ij,ij->i", point - start, d) / (length * length), 0.0, 1.0)
        near = start + t[:, None] * d
        return np.hypot(*(point - near).T), near

    feet = [foot(p1, q1, s, ls), foot(p2, q1, s, ls), foot(q1, p1, r, lr), foot(q2, p1, r, lr)]
    dist = np.stack([d for d, _ in feet])
    touching = ~proper & (dist.min(axis=0) <= tol)
    kind = np.where(proper, 2, np.where(touching, 1, 0))
    nearest = np.argmin(dist, axis=0)
    where = np.stack([p for _, p in feet])[nearest, np.arange(len(nearest))]
    t = cross(q1 - p1, s) / cross(r, s)
    where = np.where(proper[:, None], p1 + t[:, None] * r, where)
    # running together: q lies along p's line, and their projections share a stretch
    t3 = np.einsum("ij,ij->i", q1 - p1, r) / lr
    t4 = np.einsum("ij,ij->i", q2 - p1, r) / lr
    shared = np.minimum(lr, np.maximum(t3, t4)) - np.maximum(0.0, np.minimum(t3, t4))
    overlap = touching & (np.abs(e3) <= tol) & (np.abs(e4) <= tol) & (shared > 2 * tol)
    return kind, where, overlap


def _first_contact(starts, ends, adjacent, tol):
    """The first pair of non-adjacent segments that cross or touch, or ``None``.

    Segments are leaves of a complete binary tree over their order (consecutive
    segments of an outline are close, so the boxes of index ranges are tight);
    pairs of tree nodes whose boxes overlap are refined level by level, in
    chunks, and the leaf pairs left are tested exactly.
    """
    count = len(starts)
    depth = max(1, (count - 1).bit_length())
    leaves = 1 << depth
    levels = [_leaf_boxes(starts, ends, leaves, tol)]
    while levels[-1].shape[1] > 1:
        b = levels[-1]
        levels.append(np.concatenate([np.minimum(b[:2, 0::2], b[:2, 1::2]),
                                      np.maximum(b[2:, 0::2], b[2:, 1::2])]))  # fmt: skip
    # start with all pairs of the (at most 64) nodes of one level
    top = max(depth - 6, 0)
    a, b = np.triu_indices(leaves >> top)
    work = [0]

    def descend(level, a, b):
        keep = _overlap(levels[level], a, b)
        a, b = a[keep], b[keep]
        work[0] += len(a)
        if work[0] > _CROSSING_WORK_LIMIT:
            raise _TooTangled
        if level == 0:
            keep = (a != b) & ~adjacent(a, b)
            a, b = a[keep], b[keep]
            if not len(a):
                return None
            with np.errstate(divide="ignore", invalid="ignore"):  # a segment of length 0
                kind, where, overlap = _segment_contacts(
                    starts[a], ends[a], starts[b], ends[b], tol
                )
            hit = np.flatnonzero(kind > 0)
            if not len(hit):
                return None
            # report a crossing first, then a stretch in common, then a touching point
            order = np.lexsort((b[hit], a[hit], ~overlap[hit], -kind[hit]))
            i = hit[order[0]]
            return int(a[i]), int(b[i]), int(kind[i]), where[i], bool(overlap[i])
        a, b = _children(a, b)
        for lo in range(0, len(a), _CROSSING_CHUNK):
            found = descend(level - 1, a[lo : lo + _CROSSING_CHUNK], b[lo : lo + _CROSSING_CHUNK])
            if found is not None:
                return found
        return None

    return descend(top, a, b)


def _check_simple(contours: list[np.ndarray], local: list[np.ndarray], frame: Frame) -> None:
    """Refuse contours that cross, touch or coincide (themselves or each other)."""
    # the same outline twice (whatever its start and direction) is named as such
    seen: dict[bytes, int] = {}
    for j, c in enumerate(contours):
        key = np.ascontiguousarray(c[np.lexsort((c[:, 1], c[:, 0]))]).tobytes()
        if key in seen:
            raise InputError(
                f"contours {seen[key]} and {j} coincide (the same points): pass each outline once"
            )
        seen[key] = j
    sizes = np.array([len(c) for c in local])
    owner = np.repeat(np.arange(len(local)), sizes)
    first = np.repeat(np.cumsum(sizes) - sizes, sizes)
    last = first + np.repeat(sizes, sizes) - 1
    starts = np.concatenate(local)
    ends = np.concatenate([np.concatenate([c[1:], c[:1]]) for c in local])

    def adjacent(a, b):  # a < b: consecutive along one contour, or its last and first
        return (owner[a] == owner[b]) & ((b == a + 1) | ((a == first[a]) & (b == last[a])))

    try:
        found = _first_contact(starts, ends, adjacent, TOUCH_TOLERANCE)
    except _TooTangled:
        raise InputError(
            "the contours are too tangled to check that they are simple closed outlines "
            f"(over {_CROSSING_WORK_LIMIT:,} pairs of nearby segments); pass points ordered "
            "along each outline, or check_order=False to skip the checks"
        ) from None
    if found is None:
        return
    a, b, kind, where, overlap = found
    x, y = frame.to_input(where[None, :])[0]
    at = f"({x:.6g}, {y:.6g})"
    i, j = int(owner[a]), int(owner[b])
    pa, pb = a - int(first[a]), b - int(first[b])

    def seg(p, size):
        return f"{p}-{(p + 1) % size}"

    if i == j:
        between = f"(segments between its points {seg(pa, sizes[i])} and {seg(pb, sizes[i])})"
        gap = min(pb - pa, sizes[i] - (pb - pa))
        if kind == 2 and gap <= _SMALL_LOOP:
            raise InputError(
                f"contour {i} crosses itself at {at} {between}: a small twist between nearby "
                "points, as noise larger than the spacing of the points makes; smooth or thin "
                "the points so that the outline does not cross itself"
            )
        if kind == 2:
            raise InputError(
                f"contour {i} crosses itself at {at} {between}: a figure-eight or bow-tie is "
                "not one simple closed outline; split it into its loops and pass each as its "
                "own contour (or, if the points are out of order, sort them along the outline)"
            )
        if overlap:
            raise InputError(
                f"contour {i} runs back along itself near {at} {between} (a spike, or a cut "
                "joining a hole to the outline): pass the hole as its own contour, or remove "
                "the spike"
            )
        raise InputError(
            f"contour {i} meets itself at {at} {between}: an outline must not cross or touch "
            "itself (a figure-eight through a point is two loops); split it there and pass "
            "each loop as its own contour"
        )
    between = f"(segment {seg(pa, sizes[i])} of {i} and {seg(pb, sizes[j])} of {j})"
    if kind == 2:
        raise InputError(
            f"contours {i} and {j} cross each other at {at} {between}: contours must be "
            "disjoint closed outlines (holes inside, other objects outside); merge the "
            "overlapping outlines into one, or fit them separately"
        )
    if overlap:
        raise InputError(
            f"contours {i} and {j} coincide along a stretch near {at} {between}: pass each "
            "outline once, and keep separate outlines apart"
        )
    raise InputError(
        f"contours {i} and {j} touch at {at} {between}: contours must be disjoint closed "
        "outlines; keep them apart, or merge them into one outline"
    )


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
            with open(name, encoding="utf-8") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise PointsFileError(f"cannot read points file {name!r}: {exc}") from exc
        array = _parse_text_points(text, name)
    with np.errstate(over="ignore"):
        array = np.asarray(array, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        raise PointsFileError(
            f"{name!r} must hold an (N, 2) array of x, y, got shape {array.shape}"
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
