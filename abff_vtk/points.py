"""Validation, loading and normalisation of planar point contours.

A *contour* is an ``(N, 2)`` float64 array of ``(x, y)`` points ordered along a
closed outline (the last point connects back to the first; it is not repeated).
Several contours (an outline with holes, several objects) are a list of them.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError, PointsFileError

__all__ = [
    "as_contours",
    "load_points",
    "Frame",
    "outward_normals",
    "signed_area",
]

#: A polyline longer than this multiple of its convex hull's perimeter is not
#: taken for an ordered outline (an unordered cloud zig-zags across the shape).
_MAX_PERIMETER_RATIO = 25.0
#: Self-intersections allowed (as a fraction of the segments) before refusing.
_MAX_CROSSING_FRACTION = 0.02
_CROSSING_CHECK_LIMIT = 4000
#: Self-crossings are counted only for polylines this much longer than their hull.
_CROSSING_CHECK_RATIO = 4.0


def _hull_perimeter(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError:
        return 0.0
    v = points[hull.vertices]
    return float(np.sum(np.linalg.norm(v - np.roll(v, -1, axis=0), axis=1)))


def _crossing_count(points: np.ndarray) -> int:
    """Number of pairs of non-adjacent segments of the closed polyline that cross."""
    a = points
    b = np.roll(points, -1, axis=0)
    n = len(a)
    count = 0
    chunk = max(1, 2_000_000 // n)
    idx = np.arange(n)
    for start in range(0, n, chunk):
        i = idx[start : start + chunk, None]
        p, r = a[i[:, 0]][:, None, :], (b - a)[i[:, 0]][:, None, :]
        q, s = a[None, :, :], (b - a)[None, :, :]
        rxs = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
        qp = q - p
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / rxs
            u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / rxs
        hit = (rxs != 0) & (t > 0) & (t < 1) & (u > 0) & (u < 1)
        j = idx[None, :]
        adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == n - 1)
        count += int(np.sum(hit & ~adjacent & (j > i)))
    return count


def _distinct_up_to_three(pts: np.ndarray) -> int:
    """How many distinct points ``pts`` has, counting no further than 3 (O(N))."""
    if not len(pts):
        return 0
    other = np.any(pts != pts[0], axis=1)
    if not other.any():
        return 1
    second = pts[int(np.argmax(other))]
    return 3 if np.any(other & np.any(pts != second, axis=1)) else 2


def _clean_contour(raw, index: int) -> np.ndarray:
    try:
        pts = np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"contour {index}: points must be numbers of shape (N, 2): {exc}") from exc
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"contour {index}: points must have shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise InputError(f"contour {index}: {bad} point(s) are NaN or infinite; remove them first")
    if len(pts) > 1:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        pts = pts[keep]
        if len(pts) > 1 and np.all(pts[-1] == pts[0]):
            pts = pts[:-1]
    distinct = _distinct_up_to_three(pts)
    if distinct < 3:
        raise InputError(
            f"contour {index}: needs at least 3 distinct points, got {distinct}; "
            "pass the ordered points of a closed outline"
        )
    extent = float(np.max(np.ptp(pts, axis=0)))
    centred = pts - pts.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if extent == 0 or sv[1] <= 1e-9 * sv[0]:
        raise InputError(
            f"contour {index}: all points are collinear, so they bound no area; "
            "a closed outline is needed"
        )
    return pts


def _check_ordered(pts: np.ndarray, index: int) -> None:
    perimeter = float(np.sum(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1)))
    hull = _hull_perimeter(pts)
    # an outline whose polyline is not much longer than its hull cannot be a
    # scrambled cloud: count self-crossings (quadratic) only when it is
    suspicious = perimeter > _CROSSING_CHECK_RATIO * hull
    crossings = _crossing_count(pts) if suspicious and len(pts) <= _CROSSING_CHECK_LIMIT else 0
    if perimeter > _MAX_PERIMETER_RATIO * hull or crossings > max(
        2, _MAX_CROSSING_FRACTION * len(pts)
    ):
        raise InputError(
            f"contour {index}: the points do not look ordered along a closed outline "
            f"(the polyline through them is {perimeter / hull:.1f} times as long as the "
            f"convex hull and crosses itself {crossings} times); abff-vtk needs the points "
            "in order along the outline. Sort them along the contour first (or extract "
            "them from an image with `abff-vtk extract`)"
        )


def as_contours(points, *, check_order: bool = True) -> list[np.ndarray]:
    """Validate one contour or a list of contours; return a list of clean arrays.

    Consecutive duplicate points and a repeated closing point are dropped.

    Parameters
    ----------
    points : array_like or sequence of array_like
        An ``(N, 2)`` array, or a list of them (several closed outlines).
    check_order : bool
        Refuse point lists that do not look ordered along an outline.

    Returns
    -------
    list of numpy.ndarray

    Raises
    ------
    InputError
        Fewer than 3 distinct points, NaN/inf, collinear points, wrong shape,
        or (with ``check_order``) an unordered cloud.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    >>> [c.shape for c in as_contours(np.c_[np.cos(t), np.sin(t)])]
    [(50, 2)]
    """
    items = _split_contours(points)
    contours = [_clean_contour(c, i) for i, c in enumerate(items)]
    if check_order:
        for i, c in enumerate(contours):
            _check_ordered(c, i)
    return contours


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
    try:
        return np.asarray(item, dtype=float).shape == (2,)
    except (TypeError, ValueError):
        return False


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
        """The frame of the bounding box of all contours."""
        allpts = np.concatenate(contours)
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        return cls(
            (float(0.5 * (lo[0] + hi[0])), float(0.5 * (lo[1] + hi[1]))), float(np.max(hi - lo))
        )

    def to_normalised(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, dtype=float) - np.asarray(self.centre)) / self.scale

    def to_input(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=float) * self.scale + np.asarray(self.centre)


def load_points(path: str | os.PathLike) -> np.ndarray:
    """Read points from a CSV with an ``x,y`` header, a headerless 2-column text file, or ``.npy``.

    Raises
    ------
    PointsFileError
        The file is missing, unreadable, or does not hold an ``(N, 2)`` array of
        finite numbers.
    """
    name = os.fspath(path)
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
    if not rows:
        raise PointsFileError(f"{name!r} holds no points")
    return np.array(rows)
