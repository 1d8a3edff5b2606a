"""Images and volume slices -> closed sub-pixel contours.

This module turns pictures into point lists for fitting: binary masks, grey and
colour images (PNG, JPEG, TIFF, BMP; 8- or 16-bit, with or without alpha, read
with OpenCV), label images, and slices of 3-D volumes (numpy arrays, ``.vti``,
``.mha``/``.mhd``, ``.nii``/``.nii.gz`` and DICOM folders, read with VTK).

How a contour is made
---------------------
1. The picture is reduced to one scalar field ``f`` (a channel, the grey
   conversion, a label mask) and a level ``L``; the *foreground* is ``f > L``
   (``f < L`` with ``invert=True``).  Pixels exactly at the level count as
   background.
2. The field is padded by one pixel whose value mirrors the border pixel about
   the level, so an object that touches the image border closes exactly along
   the image edge (``x = -0.5``, ``x = width - 0.5``, and likewise in y; an
   object covering an image corner gets a half-pixel diagonal there).
3. **Topology** comes from OpenCV: ``cv2.findContours`` with ``RETR_TREE`` and
   ``CHAIN_APPROX_NONE`` on the thresholded, padded picture says which
   boundaries exist, which are holes, what encloses what.
4. **Geometry** comes from marching squares on the grey values: every point
   lies on a pixel-centre edge where ``f`` crosses ``L``, placed by linear
   interpolation (the same points as VTK's ``vtkFlyingEdges2D``).  Saddle cells
   join the foreground diagonally, which is OpenCV's 8-connectivity, so every
   OpenCV contour has exactly one marching-squares loop.
5. Binary masks (two distinct values) have no grey values to interpolate: their
   marching-squares outline runs through edge midpoints and follows the pixel
   staircase.  It is smoothed by ``mask_smoothing`` passes of Taubin's
   non-shrinking lambda|mu filter (lambda = 0.5, mu = -0.53) and then scaled
   about its centroid back to the area of the unsmoothed outline, so that small
   objects do not shrink.
6. Optional resampling to a number of points or a point spacing, uniformly in
   arc length along the closed polyline.

Coordinates
-----------
*Pixel* coordinates (the default): ``x`` is the column, ``y`` is the row, the
centre of pixel ``[row, col]`` is ``(col, row)`` and y points down (OpenCV's
convention).  *World* coordinates, when a pixel spacing or an origin is given
(the default for volume slices): ``x_world = ox + sx * x``, ``y_world = oy + sy * y``.
This module is the only place where the two are converted
(:func:`pixel_to_world`, :func:`world_to_pixel`).

Contours are closed (the first point is not repeated) and oriented so that the
foreground lies to the left in ``(x, y)``: outer boundaries have a positive
shoelace area, holes a negative one (on screen, with y down, outer boundaries
run clockwise).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .atomic import atomic_path
from .errors import ExtractionError, ImageFileError, InputError, PointsFileError

__all__ = [
    "Contour",
    "SkippedContour",
    "ExtractionResult",
    "Volume",
    "VolumeSlice",
    "IMAGE_SUFFIXES",
    "VOLUME_SUFFIXES",
    "read_image",
    "read_volume",
    "extract_contours",
    "volume_slice",
    "extract_slice_contours",
    "contours_from_file",
    "resample_contour",
    "pixel_to_world",
    "world_to_pixel",
    "parse_slice",
    "add_extraction_arguments",
    "extraction_options",
    "write_points_csv",
]

logger = logging.getLogger(__name__)

IMAGE_SUFFIXES = (
    ".png", ".jpg", ".jpeg", ".jpe", ".tif", ".tiff", ".bmp", ".dib",
    ".pbm", ".pgm", ".ppm", ".pnm", ".webp", ".jp2", ".sr", ".ras",
)  # fmt: skip
"""File suffixes read as 2-D images (with OpenCV)."""

VOLUME_SUFFIXES = (".vti", ".mha", ".mhd", ".nii", ".nii.gz")
"""File suffixes read as 3-D volumes (with VTK); a folder is read as a DICOM series."""

_TAUBIN_LAMBDA = 0.5
_TAUBIN_MU = -0.53
_AXES = ("x", "y", "z")
_CHANNEL_NAMES = {
    "b": 0, "blue": 0, "g": 1, "green": 1, "r": 2, "red": 2, "a": 3, "alpha": 3,
}  # fmt: skip
_GREY_NAMES = ("gray", "grey")


# ----------------------------------------------------------------- results
def _readonly_points(points: ArrayLike) -> np.ndarray:
    array = np.array(points, dtype=float, copy=True)
    array.setflags(write=False)
    return array


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


@dataclass(frozen=True, eq=False)
class Contour:
    """One closed contour extracted from an image.

    Parameters
    ----------
    points : array_like
        ``(N, 2)`` points ``(x, y)`` in order along the closed curve, the first
        point not repeated at the end; ``N >= 3``.  Stored read-only, float64.
    is_hole : bool
        True for the boundary of a hole (background enclosed by foreground).
    parent : int or None
        Index, in the same result, of the nearest enclosing contour (the outer
        boundary of a hole), or None.
    area : float, optional
        Enclosed area (``pixel**2`` or ``world**2``, always positive).  Computed
        from ``points`` when omitted.
    level : float
        The threshold the contour was placed at, in image units (for label
        images the label value).
    coordinates : {"pixel", "world"}
        Which coordinate system ``points`` are in (see the module notes).

    Examples
    --------
    >>> from abff_vtk.extract import Contour
    >>> square = Contour([[0, 0], [2, 0], [2, 2], [0, 2]])
    >>> square.area, square.perimeter, len(square)
    (4.0, 8.0, 4)
    """

    points: np.ndarray
    is_hole: bool = False
    parent: int | None = None
    area: float | None = None
    level: float = math.nan
    coordinates: str = "pixel"

    def __post_init__(self) -> None:
        points = _readonly_points(self.points)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 3:
            raise InputError(
                f"contour points must be an (N, 2) array with N >= 3, got {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise InputError("contour points must be finite")
        if self.coordinates not in ("pixel", "world"):
            raise InputError(f"coordinates must be 'pixel' or 'world', got {self.coordinates!r}")
        area = abs(_signed_area(points)) if self.area is None else float(self.area)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "is_hole", bool(self.is_hole))
        object.__setattr__(self, "parent", None if self.parent is None else int(self.parent))
        object.__setattr__(self, "area", area)
        object.__setattr__(self, "level", float(self.level))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def perimeter(self) -> float:
        """Length of the closed polyline."""
        closed = np.vstack([self.points, self.points[:1]])
        return float(np.sum(np.hypot(*np.diff(closed, axis=0).T)))


@dataclass(frozen=True)
class SkippedContour:
    """A contour that was found but left out, and why.

    Examples
    --------
    >>> from abff_vtk.extract import SkippedContour
    >>> SkippedContour(is_hole=False, area=0.5, reason="too small").reason
    'too small'
    """

    is_hole: bool
    area: float
    reason: str


@dataclass(frozen=True, eq=False)
class ExtractionResult(Sequence):
    """The contours of one picture, plus what was skipped and how they were made.

    Behaves as a read-only sequence of :class:`Contour` (``len``, indexing,
    iteration).

    Attributes
    ----------
    contours : tuple of Contour
        Outer boundaries by decreasing area, each followed by its holes.
    skipped : tuple of SkippedContour
        Contours that were found but could not be kept (for example fewer than
        3 points after resampling), with the reason.
    level : float
        Threshold used, in image units (the label value for label images).
    coordinates : {"pixel", "world"}
        Coordinate system of every contour.
    pixel_spacing, origin : tuple of float
        ``(sx, sy)`` and ``(ox, oy)`` of the pixel -> world map.
    image_shape : tuple of int
        ``(rows, columns)`` of the picture.
    binary : bool
        True when the picture was a two-valued mask (staircase smoothing applied).
    source : str
        The file (and slice) the picture came from, for messages.
    slice : tuple or None
        ``(axis, index)`` for a volume slice.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extract import extract_contours
    >>> mask = np.zeros((20, 20), np.uint8)
    >>> mask[5:15, 4:16] = 255
    >>> result = extract_contours(mask)
    >>> len(result), result.binary, result.coordinates
    (1, True, 'pixel')
    >>> result.metadata()["coordinates"]
    'pixel'
    """

    contours: tuple[Contour, ...]
    skipped: tuple[SkippedContour, ...] = ()
    level: float = math.nan
    coordinates: str = "pixel"
    pixel_spacing: tuple[float, float] = (1.0, 1.0)
    origin: tuple[float, float] = (0.0, 0.0)
    image_shape: tuple[int, int] = (0, 0)
    binary: bool = False
    source: str = "image"
    slice: tuple[str, int] | None = None

    def __len__(self) -> int:
        return len(self.contours)

    def __getitem__(self, index):  # type: ignore[override]
        return self.contours[index]

    def __iter__(self) -> Iterator[Contour]:
        return iter(self.contours)

    def metadata(self) -> dict[str, Any]:
        """Plain, JSON-serialisable description of the coordinates and origin."""
        return {
            "source": self.source,
            "slice": None if self.slice is None else f"{self.slice[0]}:{self.slice[1]}",
            "coordinates": self.coordinates,
            "y_axis": "down (image rows)",
            "pixel_spacing": [float(v) for v in self.pixel_spacing],
            "origin": [float(v) for v in self.origin],
            "image_shape": [int(v) for v in self.image_shape],
            "level": float(self.level),
            "binary_mask": bool(self.binary),
        }


# ----------------------------------------------------------- coordinates
def _pair(value: float | Sequence[float], name: str, *, positive: bool) -> tuple[float, float]:
    try:
        array = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number or a pair of numbers, got {value!r}") from None
    if array.size == 1:
        array = np.repeat(array, 2)
    if array.size != 2 or not np.all(np.isfinite(array)):
        raise InputError(f"{name} must be one or two finite numbers, got {value!r}")
    if positive and np.any(array <= 0):
        raise InputError(f"{name} must be positive, got {value!r}")
    return float(array[0]), float(array[1])


def _points_array(points: ArrayLike) -> np.ndarray:
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        raise InputError(f"points must be an (N, 2) array, got shape {array.shape}")
    return array


def pixel_to_world(
    points: ArrayLike,
    *,
    pixel_spacing: float | Sequence[float] = (1.0, 1.0),
    origin: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """Convert pixel coordinates ``(column, row)`` to world coordinates.

    Parameters
    ----------
    points : array_like
        ``(N, 2)`` pixel coordinates, ``x`` = column, ``y`` = row.
    pixel_spacing : float or (float, float)
        ``(sx, sy)``: world size of one pixel along x and y.
    origin : (float, float)
        World position of the centre of pixel ``[0, 0]``.

    Returns
    -------
    numpy.ndarray
        ``origin + pixel_spacing * points``.

    Examples
    --------
    >>> from abff_vtk.extract import pixel_to_world
    >>> pixel_to_world([[2.0, 3.0]], pixel_spacing=(0.5, 2.0), origin=(10.0, 0.0))
    array([[11.,  6.]])
    """
    spacing = _pair(pixel_spacing, "pixel_spacing", positive=True)
    offset = _pair(origin, "origin", positive=False)
    return np.asarray(offset) + np.asarray(spacing) * _points_array(points)


def world_to_pixel(
    points: ArrayLike,
    *,
    pixel_spacing: float | Sequence[float] = (1.0, 1.0),
    origin: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """Convert world coordinates back to pixel coordinates ``(column, row)``.

    The inverse of :func:`pixel_to_world`, for example to draw a fitted curve
    over the image it came from.

    Examples
    --------
    >>> from abff_vtk.extract import world_to_pixel
    >>> world_to_pixel([[11.0, 6.0]], pixel_spacing=(0.5, 2.0), origin=(10.0, 0.0))
    array([[2., 3.]])
    """
    spacing = _pair(pixel_spacing, "pixel_spacing", positive=True)
    offset = _pair(origin, "origin", positive=False)
    return (_points_array(points) - np.asarray(offset)) / np.asarray(spacing)


# ---------------------------------------------------------------- images
def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as OpenCV does, without any conversion.

    Parameters
    ----------
    path : str or path-like
        A PNG, JPEG, TIFF, BMP, ... file.

    Returns
    -------
    numpy.ndarray
        ``(rows, columns)`` for grey images, ``(rows, columns, channels)`` for
        colour ones, channels in OpenCV's order (blue, green, red[, alpha]);
        the file's own dtype (``uint8``, ``uint16``, ``float32``).

    Raises
    ------
    ImageFileError
        The file does not exist, is empty or is not an image OpenCV can decode.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.extract import read_image
    >>> path = os.path.join(tempfile.mkdtemp(), "grey16.png")
    >>> cv2.imwrite(path, np.full((4, 5), 40000, np.uint16))
    True
    >>> image = read_image(path)
    >>> image.shape, image.dtype.name, int(image.max())
    ((4, 5), 'uint16', 40000)
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise ImageFileError(f"image file {name!r} does not exist: check the path")
    if os.path.isdir(name):
        raise ImageFileError(
            f"{name!r} is a folder, not an image: pass an image file, or a volume "
            "(DICOM folders are read with --slice AXIS:INDEX)"
        )
    try:
        data = np.fromfile(name, dtype=np.uint8)
    except OSError as exc:
        raise ImageFileError(f"cannot read image file {name!r}: {exc}") from exc
    if data.size == 0:
        raise ImageFileError(f"image file {name!r} is empty")
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. a header claiming more pixels than OpenCV allows
        raise ImageFileError(
            f"OpenCV refuses to decode {name!r} ({str(exc).strip().splitlines()[-1]}); "
            "check the file, or convert it to PNG"
        ) from exc
    if image is None or image.size == 0:
        raise ImageFileError(
            f"{name!r} is not an image OpenCV can read (PNG, JPEG, TIFF, BMP, ...): "
            "check the file, or convert it to PNG"
        )
    return image


def _channel_index(channel: int | str, channels: int, source: str) -> int | None:
    """Index into the channel axis, or None for the grey conversion."""
    if isinstance(channel, str):
        key = channel.strip().lower()
        if key in _GREY_NAMES:
            return None
        if key.isdigit():
            channel = int(key)
        elif channels == 2 and key in ("a", "alpha"):
            return 1
        elif channels == 2 and key in ("l", "luminance"):
            return 0
        elif key in _CHANNEL_NAMES and _CHANNEL_NAMES[key] < channels:
            return _CHANNEL_NAMES[key]
        else:
            names = (
                "gray, alpha"
                if channels == 2
                else "gray, blue, green, red" + (", alpha" if channels == 4 else "")
            )
            raise InputError(
                f"{source} has {channels} channels; channel {channel!r} is not one of "
                f"{names} or an index 0..{channels - 1}"
            )
    if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)):
        raise InputError(f"channel must be a name or an integer index, got {channel!r}")
    if not 0 <= int(channel) < channels:
        raise InputError(
            f"channel index {channel} is out of range for {source}, which has {channels} "
            f"channels (0..{channels - 1}, in OpenCV's blue, green, red, alpha order)"
        )
    return int(channel)


def _select_plane(image: np.ndarray, channel: int | str | None, source: str) -> np.ndarray:
    """The 2-D plane to work on (a channel or the grey conversion)."""
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        grey = (
            channel is None
            or channel == 0
            or (isinstance(channel, str) and channel.strip().lower() in (*_GREY_NAMES, "0"))
        )
        if not grey:
            raise InputError(
                f"{source} is a single-channel (grey) image, so channel {channel!r} does not "
                "apply: drop the channel option"
            )
        return image
    channels = image.shape[2]
    index = None if channel is None else _channel_index(channel, channels, source)
    if index is not None:
        return image[:, :, index]
    if channels == 2:  # grey + alpha
        return image[:, :, 0]
    # ITU-R BT.601 luma, the weights of cv2.COLOR_BGR2GRAY, in float64 so that
    # no sub-level precision is lost to rounding; alpha is ignored.
    bgr = image[:, :, :3].astype(float)
    return bgr @ np.array([0.114, 0.587, 0.299])


def _otsu_level(plane: np.ndarray) -> float:
    """Otsu's threshold: the foreground is ``plane > level``."""
    if plane.dtype in (np.uint8, np.uint16):
        maxval = 255 if plane.dtype == np.uint8 else 65535
        level, _ = cv2.threshold(
            np.ascontiguousarray(plane), 0, maxval, cv2.THRESH_BINARY | cv2.THRESH_OTSU
        )
        return float(level)
    values = plane.astype(float)
    vmin, vmax = float(values.min()), float(values.max())
    scale = (vmax - vmin) / 65535.0
    quantised = np.round((values - vmin) / scale).astype(np.uint16)
    level, _ = cv2.threshold(quantised, 0, 65535, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return vmin + (float(level) + 0.5) * scale


def _fmt(value: float) -> str:
    return f"{value:.6g}"


@dataclass(frozen=True)
class _Field:
    values: np.ndarray  # float64, foreground is values > level
    level: float
    binary: bool
    reported_level: float


def _prepare_field(
    image: np.ndarray,
    *,
    level: float | None,
    channel: int | str | None,
    label: int | None,
    invert: bool,
    source: str,
) -> _Field:
    plane = _select_plane(image, channel, source)
    if plane.dtype == bool:
        plane = plane.astype(np.uint8)
    if not np.issubdtype(plane.dtype, np.number) or np.issubdtype(plane.dtype, np.complexfloating):
        raise InputError(f"{source} must hold real numbers, got dtype {plane.dtype}")
    if np.issubdtype(plane.dtype, np.floating) and not np.all(np.isfinite(plane)):
        raise InputError(f"{source} contains NaN or infinite values: replace them first")

    if label is not None:
        if image.ndim == 3 and image.shape[2] > 1 and channel is None:
            raise InputError(
                f"{source} has {image.shape[2]} channels; a label image must be single-channel: "
                "choose the channel that holds the labels with --channel"
            )
        if level is not None:
            raise InputError("give either a label or a level, not both")
        if np.issubdtype(plane.dtype, np.floating) and float(label) != int(label):
            raise InputError(f"label must be an integer, got {label!r}")
        mask = plane == label
        if not mask.any():
            present = np.unique(plane)
            shown = ", ".join(_fmt(float(v)) for v in present[:20])
            more = ", ..." if present.size > 20 else ""
            raise ExtractionError(
                f"label {label} does not occur in {source}; labels present: {shown}{more}: "
                "choose one of them with --label"
            )
        if mask.all():
            raise ExtractionError(
                f"every pixel of {source} has label {label}, so it has no boundary: "
                "choose another --label"
            )
        if invert:
            mask = ~mask
        return _Field(mask.astype(float), 0.5, True, float(label))

    vmin, vmax = plane.min(), plane.max()
    if vmin == vmax:
        raise ExtractionError(
            f"{source} is constant (every pixel is {_fmt(float(vmin))}), so it has no "
            "contour: check the file, or choose another --channel"
        )
    binary = bool(np.all((plane == vmin) | (plane == vmax)))
    vmin, vmax = float(vmin), float(vmax)
    if level is None:
        used = 0.5 * (vmin + vmax) if binary else _otsu_level(plane)
    else:
        used = float(level)
        if not math.isfinite(used):
            raise InputError(f"level must be a finite number, got {level!r}")
    side, change = ("below", "raise") if invert else ("above", "lower")
    if (not invert and used >= vmax) or (invert and used <= vmin):
        raise ExtractionError(
            f"no pixel of {source} is {side} the level {_fmt(used)} (values "
            f"{_fmt(vmin)}..{_fmt(vmax)}), so there is no contour: {change} --level, "
            "or leave it out for Otsu's threshold"
            + ("" if invert else ", or use --invert for dark objects on a light background")
        )
    if (not invert and used < vmin) or (invert and used > vmax):
        raise ExtractionError(
            f"every pixel of {source} is {side} the level {_fmt(used)} (values "
            f"{_fmt(vmin)}..{_fmt(vmax)}), so the only boundary is the image frame: "
            f"{'lower' if invert else 'raise'} --level"
        )
    if binary:
        fore = plane < used if invert else plane > used
        return _Field(fore.astype(float), 0.5, True, used)
    values = plane.astype(float)
    threshold = used
    if invert:
        values, threshold = -values, -used
    return _Field(values, threshold, False, used)


# ------------------------------------------------------- marching squares
def _segment_table() -> tuple[np.ndarray, np.ndarray]:
    """For each of the 16 cell cases, up to two (from_edge, to_edge) segments.

    Cell corners (cell-local x, y): 0 = (0, 0), 1 = (1, 0), 2 = (1, 1),
    3 = (0, 1), case bit i set when corner i is foreground.  Edges: 0 top
    (corners 0-1), 1 right (1-2), 2 bottom (3-2), 3 left (0-3).  Segments are
    oriented with the foreground on the left (cross product > 0 in x, y);
    saddles cut off the two background corners (foreground 8-connected).
    """
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    ends = {0: (0, 1), 1: (1, 2), 2: (3, 2), 3: (0, 3)}
    middle = np.array([[0.5, 0], [1, 0.5], [0.5, 1], [0, 0.5]])
    start = -np.ones((16, 2), dtype=np.int64)
    stop = -np.ones((16, 2), dtype=np.int64)
    for case in range(1, 15):
        inside = [(case >> i) & 1 for i in range(4)]
        crossed = [e for e, (p, q) in ends.items() if inside[p] != inside[q]]
        if len(crossed) == 4:
            pairs = [
                tuple(e for e, pq in ends.items() if c in pq) for c in range(4) if not inside[c]
            ]
        else:
            pairs = [tuple(crossed)]
        fore = corners[inside.index(1)]
        for slot, (e1, e2) in enumerate(pairs):
            d = middle[e2] - middle[e1]
            v = fore - middle[e1]
            if d[0] * v[1] - d[1] * v[0] < 0:
                e1, e2 = e2, e1
            start[case, slot], stop[case, slot] = e1, e2
    return start, stop


_SEG_FROM, _SEG_TO = _segment_table()


@dataclass(frozen=True)
class _Loops:
    """All marching-squares loops of a padded field, in padded pixel coordinates."""

    points: np.ndarray  # (n, 2) crossing points, grouped by loop, in loop order
    bounds: np.ndarray  # (k + 1,) loop i is points[bounds[i]:bounds[i + 1]]
    area: np.ndarray  # (k,) signed areas (foreground on the left: outer > 0)
    fore: np.ndarray  # (k,) flat index of a foreground pixel next to the loop
    back: np.ndarray  # (k,) flat index of the background pixel across the same edge

    def loop(self, i: int) -> np.ndarray:
        return self.points[self.bounds[i] : self.bounds[i + 1]]


def _marching_squares(values: np.ndarray, level: float, inside: np.ndarray) -> _Loops:
    rows, cols = values.shape
    hr, hc = np.nonzero(inside[:, :-1] != inside[:, 1:])
    vr, vc = np.nonzero(inside[:-1, :] != inside[1:, :])
    n_horizontal = rows * (cols - 1)
    a, b = values[hr, hc], values[hr, hc + 1]
    th = (level - a) / (b - a)
    a, b = values[vr, vc], values[vr + 1, vc]
    tv = (level - a) / (b - a)
    edge_id = np.concatenate([hr * (cols - 1) + hc, n_horizontal + vr * cols + vc])
    xy = np.concatenate(
        [
            np.column_stack([hc + th, hr.astype(float)]),
            np.column_stack([vc.astype(float), vr + tv]),
        ]
    )
    first = np.concatenate([hr * cols + hc, vr * cols + vc])
    second = np.concatenate([hr * cols + hc + 1, (vr + 1) * cols + vc])
    first_inside = inside.ravel()[first]
    fore = np.where(first_inside, first, second)
    back = np.where(first_inside, second, first)

    bits = inside.view(np.uint8)
    case = bits[:-1, :-1] | (bits[:-1, 1:] << 1) | (bits[1:, 1:] << 2) | (bits[1:, :-1] << 3)
    cr, cc = np.nonzero((case > 0) & (case < 15))
    kind = case[cr, cc]
    cell_edges = np.stack(
        [
            cr * (cols - 1) + cc,  # top
            n_horizontal + cr * cols + cc + 1,  # right
            (cr + 1) * (cols - 1) + cc,  # bottom
            n_horizontal + cr * cols + cc,  # left
        ]
    )
    starts, stops = [], []
    for slot in range(2):
        used = _SEG_FROM[kind, slot] >= 0
        which = np.nonzero(used)[0]
        starts.append(cell_edges[_SEG_FROM[kind[used], slot], which])
        stops.append(cell_edges[_SEG_TO[kind[used], slot], which])
    n = edge_id.size
    source = np.searchsorted(edge_id, np.concatenate(starts))
    target = np.searchsorted(edge_id, np.concatenate(stops))
    if source.size != n or np.any(np.bincount(source, minlength=n) != 1):
        raise RuntimeError("marching squares: inconsistent segment table (a bug)")
    successor = np.empty(n, dtype=np.int64)
    successor[source] = target

    # Loops are the cycles of the permutation `successor`.  Pointer jumping
    # labels each node with the smallest index of its cycle (the head) and
    # its distance to the node before the head, which orders the cycle.
    index = np.arange(n)
    label = index.copy()
    jump = successor.copy()
    steps = max(1, int(np.ceil(np.log2(max(n, 2)))) + 1)
    for _ in range(steps):
        label = np.minimum(label, label[jump])
        jump = jump[jump]
    head = label == index
    after = np.where(head[successor], index, successor)
    distance = (after != index).astype(np.int64)
    for _ in range(steps):
        distance = distance + distance[after]
        after = after[after]
    order = np.lexsort((-distance, label))
    starts_at = np.flatnonzero(np.r_[True, label[order][1:] != label[order][:-1]])
    bounds = np.r_[starts_at, n]
    points = xy[order]
    nxt = np.roll(np.arange(n), -1)
    nxt[bounds[1:] - 1] = bounds[:-1]
    cross = points[:, 0] * points[nxt, 1] - points[nxt, 0] * points[:, 1]
    area = 0.5 * np.add.reduceat(cross, bounds[:-1]) if n else np.zeros(0)
    heads = order[bounds[:-1]]
    return _Loops(points, bounds, area, fore[heads], back[heads])


# --------------------------------------------------------- contour shapes
def _clean(points: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points (closed polyline)."""
    if points.shape[0] < 2:
        return points
    step = np.abs(np.vstack([points[1:], points[:1]]) - points).max(axis=1)
    tolerance = 1e-12 * max(1.0, float(np.abs(points).max()))
    return points if step.min() > tolerance else points[step > tolerance]


def _smooth_mask_outlines(outlines: list[np.ndarray], passes: int) -> list[np.ndarray]:
    """Taubin lambda|mu smoothing of closed staircase outlines, areas restored.

    All outlines are smoothed together (one array, cyclic neighbour indices);
    each is then scaled about its centroid back to its unsmoothed area.
    """
    if passes <= 0 or not outlines:
        return outlines
    sizes = np.array([len(p) for p in outlines])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    lasts = starts + sizes - 1
    points = np.concatenate(outlines)
    index = np.arange(points.shape[0])
    after, before = index + 1, index - 1
    after[lasts], before[starts] = starts, lasts
    smooth = points.copy()
    for _ in range(passes):
        for factor in (_TAUBIN_LAMBDA, _TAUBIN_MU):
            smooth += factor * (0.5 * (smooth[before] + smooth[after]) - smooth)

    def areas(p: np.ndarray) -> np.ndarray:
        cross = p[:, 0] * p[after, 1] - p[after, 0] * p[:, 1]
        return np.abs(0.5 * np.add.reduceat(cross, starts))

    old, new = areas(points), areas(smooth)
    ratio = np.ones_like(old)
    good = (old > 0) & (new > 0)
    ratio[good] = np.sqrt(old[good] / new[good])
    centre = np.add.reduceat(smooth, starts, axis=0) / sizes[:, None]
    owner = np.repeat(np.arange(sizes.size), sizes)
    smooth = centre[owner] + (smooth - centre[owner]) * ratio[owner, None]
    return np.split(smooth, starts[1:])


def resample_contour(
    points: ArrayLike,
    *,
    num_points: int | None = None,
    spacing: float | None = None,
) -> np.ndarray:
    """Resample a closed polyline uniformly in arc length.

    Parameters
    ----------
    points : array_like
        ``(N, 2)`` points of a closed curve (first point not repeated).
    num_points : int, optional
        Number of output points (at least 3).
    spacing : float, optional
        Target distance between consecutive points, in the units of
        ``points``; the count is ``round(perimeter / spacing)``, which may be
        below 3 for a small contour.  Give ``num_points`` or ``spacing``.

    Returns
    -------
    numpy.ndarray
        The new ``(M, 2)`` points, starting at the first input point, along the
        input polyline (linear interpolation), equally spaced in arc length.

    Examples
    --------
    >>> from abff_vtk.extract import resample_contour
    >>> square = [[0, 0], [4, 0], [4, 4], [0, 4]]
    >>> resample_contour(square, num_points=8)[:3]
    array([[0., 0.],
           [2., 0.],
           [4., 0.]])
    >>> len(resample_contour(square, spacing=0.5))
    32
    """
    array = _points_array(points)
    if (num_points is None) == (spacing is None):
        raise InputError("give exactly one of num_points and spacing")
    closed = np.vstack([array, array[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    perimeter = float(arc[-1])
    if num_points is not None:
        if isinstance(num_points, bool) or int(num_points) != num_points or num_points < 3:
            raise InputError(f"num_points must be an integer >= 3, got {num_points!r}")
        count = int(num_points)
    else:
        if not (
            isinstance(spacing, (int, float, np.number)) and math.isfinite(spacing) and spacing > 0
        ):
            raise InputError(f"spacing must be a positive number, got {spacing!r}")
        count = int(round(perimeter / float(spacing)))
    if count <= 0 or perimeter <= 0:
        return np.zeros((0, 2))
    where = np.arange(count) * (perimeter / count)
    return np.column_stack(
        [np.interp(where, arc, closed[:, 0]), np.interp(where, arc, closed[:, 1])]
    )


# ------------------------------------------------------------ extraction
def _hierarchy_depths(parents: np.ndarray) -> np.ndarray:
    depth = -np.ones(parents.size, dtype=np.int64)
    for start in range(parents.size):
        chain = []
        node = start
        while node >= 0 and depth[node] < 0:
            chain.append(node)
            node = parents[node]
        base = -1 if node < 0 else depth[node]
        for offset, item in enumerate(reversed(chain), start=1):
            depth[item] = base + offset
    return depth


def _hole_background(contour: np.ndarray, inside: np.ndarray, back_labels: np.ndarray) -> int:
    """Label of the background component enclosed by an OpenCV hole contour.

    It is the label of a background 4-neighbour of the contour that lies inside
    the contour's polygon.  Suzuki's border following starts a hole border at
    a pixel whose right neighbour is in the hole, so that candidate is tried
    first; the others only if it fails.
    """
    x0, y0 = (int(v) for v in contour[0, 0])
    if not inside[y0, x0 + 1] and cv2.pointPolygonTest(contour, (x0 + 1.0, float(y0)), False) > 0:
        return int(back_labels[y0, x0 + 1])
    xy = contour.reshape(-1, 2)
    x = np.concatenate([xy[:, 0] + 1, xy[:, 0] - 1, xy[:, 0], xy[:, 0]])
    y = np.concatenate([xy[:, 1], xy[:, 1], xy[:, 1] + 1, xy[:, 1] - 1])
    background = ~inside[y, x]
    x, y = x[background], y[background]
    labels, first = np.unique(back_labels[y, x], return_index=True)
    for lab, i in zip(labels, first, strict=True):
        if cv2.pointPolygonTest(contour, (float(x[i]), float(y[i])), False) > 0:
            return int(lab)
    return -1


def _validate_options(
    contours: str,
    min_area: float,
    num_points: int | None,
    spacing: float | None,
    mask_smoothing: int,
) -> None:
    if contours not in ("largest", "all"):
        raise InputError(f"contours must be 'largest' or 'all', got {contours!r}")
    if not (
        isinstance(min_area, (int, float, np.number)) and math.isfinite(min_area) and min_area >= 0
    ):
        raise InputError(f"min_area must be a number >= 0, got {min_area!r}")
    if num_points is not None and spacing is not None:
        raise InputError("give either num_points or spacing, not both")
    if num_points is not None and (
        isinstance(num_points, bool) or int(num_points) != num_points or num_points < 3
    ):
        raise InputError(f"num_points must be an integer >= 3, got {num_points!r}")
    if spacing is not None and not (
        isinstance(spacing, (int, float, np.number)) and math.isfinite(spacing) and spacing > 0
    ):
        raise InputError(f"spacing must be a positive number, got {spacing!r}")
    if (
        isinstance(mask_smoothing, bool)
        or int(mask_smoothing) != mask_smoothing
        or mask_smoothing < 0
    ):
        raise InputError(f"mask_smoothing must be an integer >= 0, got {mask_smoothing!r}")


def extract_contours(
    image: ArrayLike,
    *,
    level: float | None = None,
    channel: int | str | None = None,
    label: int | None = None,
    invert: bool = False,
    contours: str = "largest",
    min_area: float = 0.0,
    holes: bool = True,
    num_points: int | None = None,
    spacing: float | None = None,
    pixel_spacing: float | Sequence[float] | None = None,
    origin: Sequence[float] | None = None,
    mask_smoothing: int = 20,
    source: str | None = None,
) -> ExtractionResult:
    """Extract closed sub-pixel contours from an image array.

    Parameters
    ----------
    image : array_like
        ``(rows, columns)`` or ``(rows, columns, channels)`` (OpenCV order:
        blue, green, red, alpha), any real dtype or bool.
    level : float, optional
        Threshold in image units: the foreground is ``image > level``.  By
        default Otsu's threshold for grey images, and half-way between the two
        values for a binary mask.
    channel : int or str, optional
        For colour images: ``"gray"`` (the default: BT.601 luma of blue, green
        and red; alpha is ignored), ``"blue"``, ``"green"``, ``"red"``,
        ``"alpha"`` (or ``b``, ``g``, ``r``, ``a``), or an index into the
        channel axis.
    label : int, optional
        For label images: the boundary of the pixels equal to ``label``.
    invert : bool
        The foreground is below the level (dark objects on a light background).
    contours : {"largest", "all"}
        ``"largest"``: the outer boundary with the largest area, with its
        holes; ``"all"``: every outer boundary (islands inside holes included).
    min_area : float
        Contours enclosing less than this area (in the output units, pixel**2
        or world**2) are left out, an outer boundary together with its holes.
    holes : bool
        Keep the boundaries of holes.
    num_points, spacing : optional
        Resample every contour to this many points, or to points this far
        apart (output units), uniformly in arc length.
    pixel_spacing : float or (float, float), optional
        ``(sx, sy)``; with ``origin``, switches the output to world
        coordinates (see the module notes).
    origin : (float, float), optional
        World position of the centre of pixel ``[0, 0]``.
    mask_smoothing : int
        Taubin smoothing passes for the staircase outline of binary masks
        (0 keeps the raw marching-squares outline).  Grey images are never
        smoothed.
    source : str, optional
        Name of the picture, for messages.

    Returns
    -------
    ExtractionResult
        A sequence of :class:`Contour`, with the contours that had to be skipped
        (for example fewer than 3 points after resampling) in ``skipped``.

    Raises
    ------
    ExtractionError
        No usable contour: constant or all-background image, a level outside
        the image's values, a missing label, everything below ``min_area``.
    InputError
        Invalid options or image array.

    Examples
    --------
    A disc of radius 6 centred at (10, 9), as a smooth grey field (its signed
    distance), and its boundary at level 0:

    >>> import numpy as np
    >>> from abff_vtk.extract import extract_contours
    >>> y, x = np.mgrid[0:20, 0:20]
    >>> disc = 6.0 - np.hypot(x - 10, y - 9)
    >>> (contour,) = extract_contours(disc, level=0.0)
    >>> radius = np.hypot(*(contour.points - [10, 9]).T)
    >>> bool(np.all(np.abs(radius - 6) < 0.02))
    True
    >>> world = extract_contours(disc, level=0.0, pixel_spacing=0.5, origin=(100, 0))
    >>> world[0].coordinates, round(world[0].area / contour.area, 6)
    ('world', 0.25)
    """
    name = "the image" if source is None else source
    _validate_options(contours, min_area, num_points, spacing, mask_smoothing)
    world = pixel_spacing is not None or origin is not None
    scale = _pair(1.0 if pixel_spacing is None else pixel_spacing, "pixel_spacing", positive=True)
    offset = _pair((0.0, 0.0) if origin is None else origin, "origin", positive=False)
    try:
        array = np.asarray(image)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not an array: {exc}") from None
    if array.ndim not in (2, 3) or (array.ndim == 3 and not 1 <= array.shape[2] <= 4):
        raise InputError(
            f"{name} must be (rows, columns) or (rows, columns, 1..4 channels), "
            f"got shape {array.shape}"
        )
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise InputError(f"{name} is empty (shape {array.shape})")
    prepared = _prepare_field(
        array, level=level, channel=channel, label=label, invert=invert, source=name
    )
    level_value, values = prepared.level, prepared.values
    values = np.where(values == level_value, np.nextafter(level_value, -np.inf), values)
    padded = np.pad(values, 1, mode="edge")
    ring = np.ones(padded.shape, dtype=bool)
    ring[1:-1, 1:-1] = False
    padded[ring] = np.minimum(padded[ring], 2.0 * level_value - padded[ring])
    inside = padded > level_value

    binary = inside.astype(np.uint8)
    found, hierarchy = cv2.findContours(binary, cv2.RETR_TREE, cv2.CHAIN_APPROX_NONE)
    if not found:
        raise ExtractionError(f"no contour found in {name}: check --level and --channel")
    parents = hierarchy[0][:, 3].astype(np.int64)
    depth = _hierarchy_depths(parents)
    _, fore_labels = cv2.connectedComponents(binary, connectivity=8, ltype=cv2.CV_32S)
    loops = _marching_squares(padded, level_value, inside)
    loop_fore = fore_labels.ravel()[loops.fore]

    # Outer boundary of a foreground component = its loop of largest |area|.
    by_component: dict[int, list[int]] = {}
    for i, comp in enumerate(loop_fore.tolist()):
        by_component.setdefault(comp, []).append(i)
    outer_loop: dict[int, int] = {}
    for comp, members in by_component.items():
        outer_loop[comp] = max(members, key=lambda i: abs(loops.area[i]))
    area_factor = scale[0] * scale[1]

    def component_of(k: int) -> int:
        x0, y0 = found[k][0, 0]
        return int(fore_labels[y0, x0])

    outers = [k for k in range(len(found)) if depth[k] % 2 == 0]
    outer_area = {k: abs(loops.area[outer_loop[component_of(k)]]) * area_factor for k in outers}
    kept_outers = [k for k in outers if outer_area[k] >= min_area]
    if not kept_outers:
        largest = max(outer_area.values())
        unit = "world units**2" if world else "pixels**2"
        raise ExtractionError(
            f"all {len(outers)} contour(s) of {name} enclose less than the minimum area "
            f"{_fmt(min_area)} {unit} (largest {_fmt(largest)}): lower --min-area"
        )
    kept_outers.sort(key=lambda k: -outer_area[k])
    if contours == "largest":
        kept_outers = kept_outers[:1]

    children: dict[int, list[int]] = {}
    loop_back = np.zeros(0, dtype=np.int64)
    back_labels = np.zeros((0, 0), dtype=np.int32)
    if holes:
        for k in range(len(found)):
            if depth[k] % 2 == 1:
                children.setdefault(int(parents[k]), []).append(k)
        if any(k in children for k in kept_outers):
            _, back_labels = cv2.connectedComponents(1 - binary, connectivity=4, ltype=cv2.CV_32S)
            loop_back = back_labels.ravel()[loops.back]

    # Choose (OpenCV index, loop index, area), outer boundaries each followed by its holes.
    chosen: list[tuple[int, int, float]] = []
    skipped: list[SkippedContour] = []
    for k in kept_outers:
        comp = component_of(k)
        chosen.append((k, outer_loop[comp], outer_area[k]))
        members = [i for i in by_component[comp] if i != outer_loop[comp]]
        hole_loop = {int(loop_back[i]): i for i in members} if k in children else {}
        hole_items = []
        for h in children.get(k, []):
            back = _hole_background(found[h], inside, back_labels)
            if back not in hole_loop:
                reason = f"no sub-pixel outline matched a hole in {name} (internal error)"
                logger.warning("skipped: %s", reason)
                skipped.append(SkippedContour(True, math.nan, reason))
                continue
            area = abs(loops.area[hole_loop[back]]) * area_factor
            if area >= min_area:
                hole_items.append((h, hole_loop[back], area))
        hole_items.sort(key=lambda item: -item[2])
        chosen.extend(hole_items)

    outlines = [_clean(loops.loop(i) - 1.0) for _, i, _ in chosen]
    if prepared.binary:
        outlines = _smooth_mask_outlines(outlines, int(mask_smoothing))
    coordinates = "world" if world else "pixel"
    result: list[Contour] = []
    final_index: dict[int, int] = {}
    for (k, _, area), points in zip(chosen, outlines, strict=True):
        if world:
            points = np.asarray(offset) + np.asarray(scale) * points
        outline_area = abs(_signed_area(points))
        hole = bool(depth[k] % 2)
        if num_points is not None or spacing is not None:
            points = _clean(resample_contour(points, num_points=num_points, spacing=spacing))
        if points.shape[0] < 3:
            what = "hole" if hole else "contour"
            if spacing is not None:
                hint = (
                    f"spacing {_fmt(spacing)} is too coarse for it: use a smaller --spacing "
                    "or raise --min-area to drop it"
                )
            else:
                hint = "raise --min-area to drop it"
            reason = (
                f"{what} of area {_fmt(area)} in {name} has {points.shape[0]} point(s) "
                f"after filtering, fewer than 3: {hint}"
            )
            logger.warning("skipped: %s", reason)
            skipped.append(SkippedContour(hole, float(area), reason))
            continue
        parent = None
        ancestor = int(parents[k])
        while ancestor >= 0:
            if ancestor in final_index:
                parent = final_index[ancestor]
                break
            ancestor = int(parents[ancestor])
        final_index[k] = len(result)
        result.append(
            Contour(
                points,
                is_hole=hole,
                parent=parent,
                area=outline_area,
                level=prepared.reported_level,
                coordinates=coordinates,
            )
        )
    if not result:
        reasons = "; ".join(item.reason for item in skipped)
        raise ExtractionError(f"no usable contour in {name}: {reasons}")
    return ExtractionResult(
        contours=tuple(result),
        skipped=tuple(skipped),
        level=prepared.reported_level,
        coordinates=coordinates,
        pixel_spacing=scale,
        origin=offset,
        image_shape=(int(array.shape[0]), int(array.shape[1])),
        binary=prepared.binary,
        source=name,
    )


# --------------------------------------------------------------- volumes
@dataclass(frozen=True, eq=False)
class Volume:
    """A 3-D scalar volume on a regular axis-aligned grid.

    Parameters
    ----------
    array : array_like
        ``[z, y, x]`` values (numpy order; x varies fastest, as in VTK).
        Stored read-only.  Every axis must have at least 2 samples.
    spacing : (float, float, float)
        ``(sx, sy, sz)``, world distance between samples along x, y, z.
    origin : (float, float, float)
        World position of sample ``[0, 0, 0]``.
    source : str
        Where the volume came from, for messages.

    Notes
    -----
    The world position of sample ``[k, j, i]`` is
    ``origin + spacing * (i, j, k)``; orientation matrices (NIfTI qform
    rotation, DICOM direction cosines, MetaImage TransformMatrix) are not
    applied.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extract import Volume
    >>> volume = Volume(np.zeros((4, 5, 6)), spacing=(1.0, 1.0, 2.5))
    >>> volume.shape, volume.spacing
    ((4, 5, 6), (1.0, 1.0, 2.5))
    """

    array: np.ndarray
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = "volume array"

    def __post_init__(self) -> None:
        array = np.array(self.array, copy=True)
        if array.ndim != 3:
            raise InputError(
                f"{self.source} must be a 3-D array [z, y, x], got shape {array.shape}: "
                "for a 2-D picture use extract_contours"
            )
        if min(array.shape) < 2:
            raise InputError(
                f"{self.source} has shape {array.shape} (z, y, x), which is not 3-D: every axis "
                "needs at least 2 samples; for a single slice use extract_contours"
            )
        if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
            raise InputError(f"{self.source} must hold numbers, got dtype {array.dtype}")
        array.setflags(write=False)
        spacing = np.array(self.spacing, dtype=float).ravel()
        origin = np.array(self.origin, dtype=float).ravel()
        if spacing.size != 3 or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
            raise InputError(f"volume spacing must be three positive numbers, got {self.spacing!r}")
        if origin.size != 3 or not np.all(np.isfinite(origin)):
            raise InputError(f"volume origin must be three finite numbers, got {self.origin!r}")
        object.__setattr__(self, "array", array)
        object.__setattr__(self, "spacing", tuple(float(v) for v in spacing))
        object.__setattr__(self, "origin", tuple(float(v) for v in origin))
        object.__setattr__(self, "source", str(self.source))

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(nz, ny, nx)``."""
        return self.array.shape  # type: ignore[return-value]


class VolumeSlice(NamedTuple):
    """One slice of a volume as a 2-D image, with its in-plane geometry.

    ``image`` rows and columns are the two remaining axes in x, y, z order:
    a z-slice has columns x and rows y, a y-slice columns x and rows z, an
    x-slice columns y and rows z.  ``pixel_spacing`` and ``origin`` are the
    matching ``(columns, rows)`` values.
    """

    image: np.ndarray
    pixel_spacing: tuple[float, float]
    origin: tuple[float, float]


class _VtkErrors:
    """Collects a VTK algorithm's error messages instead of printing them."""

    def __init__(self, algorithm: Any) -> None:
        from vtkmodules.util.misc import calldata_type
        from vtkmodules.util.vtkConstants import VTK_STRING

        self.messages: list[str] = []

        @calldata_type(VTK_STRING)
        def on_error(_obj: Any, _event: str, message: Any = None) -> None:
            self.messages.append(str(message).strip() if message else "VTK error")

        @calldata_type(VTK_STRING)
        def on_warning(_obj: Any, _event: str, message: Any = None) -> None:
            logger.debug("VTK warning: %s", message)

        self._callbacks = (on_error, on_warning)
        algorithm.AddObserver("ErrorEvent", on_error)
        algorithm.AddObserver("WarningEvent", on_warning)


def _volume_kind(name: str) -> str | None:
    lower = name.lower()
    if os.path.isdir(name):
        return "dicom"
    for suffix in VOLUME_SUFFIXES:
        if lower.endswith(suffix):
            return suffix
    return None


def _image_data_to_array(data: Any, name: str) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    scalars = data.GetPointData().GetScalars()
    if scalars is None and data.GetPointData().GetNumberOfArrays() > 0:
        scalars = data.GetPointData().GetArray(0)
    if scalars is None:
        raise ImageFileError(f"{name!r} holds no point-data array to slice")
    if scalars.GetNumberOfComponents() != 1:
        raise ImageFileError(
            f"{name!r} has {scalars.GetNumberOfComponents()} values per voxel (a vector, colour "
            "or 4-D volume): only scalar 3-D volumes can be sliced"
        )
    nx, ny, nz = data.GetDimensions()
    return vtk_to_numpy(scalars).reshape(nz, ny, nx).copy()


def _not_3d(name: str, dims: tuple[int, int, int]) -> ImageFileError:
    return ImageFileError(
        f"{name!r} is not a 3-D volume (dimensions x, y, z = {dims[0]}, {dims[1]}, {dims[2]}): "
        "volumes need at least 2 samples along each axis; read a 2-D picture as an image"
    )


def _read_vtk_file(name: str, kind: str) -> Volume:
    from vtkmodules.vtkIOImage import vtkMetaImageReader, vtkNIFTIImageReader
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader

    reader = {
        ".vti": vtkXMLImageDataReader,
        ".mha": vtkMetaImageReader,
        ".mhd": vtkMetaImageReader,
    }.get(kind, vtkNIFTIImageReader)()
    errors = _VtkErrors(reader)
    if not os.path.isfile(name):
        raise ImageFileError(f"volume file {name!r} does not exist: check the path")
    if os.path.getsize(name) == 0 or not reader.CanReadFile(name):
        raise ImageFileError(
            f"{name!r} is not a {kind} volume VTK can read ({reader.GetClassName()}): "
            "check the file and its suffix"
        )
    reader.SetFileName(name)
    reader.Update()
    data = reader.GetOutput()
    if errors.messages or data is None or data.GetNumberOfPoints() == 0:
        detail = "; ".join(errors.messages) or "no data"
        raise ImageFileError(f"cannot read volume {name!r}: {detail}")
    dims = data.GetDimensions()
    if min(dims) < 2:
        raise _not_3d(name, dims)
    array = _image_data_to_array(data, name)
    origin = np.array(data.GetOrigin(), dtype=float)
    if kind in (".nii", ".nii.gz"):
        # vtkNIFTIImageReader leaves the position in the qform/sform matrix.
        matrix = reader.GetQFormMatrix() or reader.GetSFormMatrix()
        if matrix is not None:
            m = np.array([[matrix.GetElement(r, c) for c in range(4)] for r in range(4)])
            if np.allclose(m[:3, :3], np.eye(3), atol=1e-6):
                origin = origin + m[:3, 3]
            else:
                logger.info(
                    "%s: NIfTI orientation matrix is not applied (axes taken as "
                    "aligned, origin left at the reader's output origin)",
                    name,
                )
    return Volume(array, spacing=data.GetSpacing(), origin=tuple(origin), source=repr(name))


def _read_dicom_folder(name: str) -> Volume:
    from vtkmodules.vtkIOImage import vtkDICOMImageReader

    # Each file is read on its own: vtkDICOMImageReader's directory mode gives
    # neither the slice positions nor its slice order, and it leaves the origin
    # at zero.  Slices are then ordered by their position along the normal.
    slices = []
    for entry in sorted(os.listdir(name)):
        path = os.path.join(name, entry)
        if not os.path.isfile(path):
            continue
        reader = vtkDICOMImageReader()
        errors = _VtkErrors(reader)
        if not reader.CanReadFile(path):
            continue
        errors.messages.clear()
        reader.SetFileName(path)
        reader.Update()
        data = reader.GetOutput()
        if errors.messages or data is None or data.GetNumberOfPoints() == 0:
            detail = "; ".join(errors.messages) or "no pixel data"
            raise ImageFileError(f"cannot read DICOM file {path!r}: {detail}")
        # VTK stores the bottom row first: flip back to the file's row order.
        image = _image_data_to_array(data, path)[:, ::-1, :]
        position = np.array(reader.GetImagePositionPatient()[:3], dtype=float)
        cosines = np.array(reader.GetImageOrientationPatient()[:6], dtype=float)
        slices.append((path, image, position, cosines, tuple(data.GetSpacing()[:2])))
    if not slices:
        raise ImageFileError(
            f"no DICOM image found in folder {name!r}: pass the folder that holds one "
            "series of DICOM slices"
        )
    first_path, first_image, _, cosines, pixel_spacing = slices[0]
    for path, image, _, other, spacing in slices[1:]:
        if (
            image.shape != first_image.shape
            or not np.allclose(other, cosines, atol=1e-4)
            or (not np.allclose(spacing, pixel_spacing, rtol=1e-4))
        ):
            raise ImageFileError(
                f"DICOM files {first_path!r} and {path!r} differ in size, orientation or pixel "
                f"spacing: keep one series per folder ({name!r})"
            )
    normal = np.cross(cosines[:3], cosines[3:])
    if np.linalg.norm(normal) < 0.5:
        normal = np.array([0.0, 0.0, 1.0])
    elif not np.allclose(cosines, [1, 0, 0, 0, 1, 0], atol=1e-6):
        logger.info("%s: DICOM direction cosines %s are not applied", name, cosines)
    along = np.array([item[2] @ normal for item in slices])
    order = np.argsort(along, kind="stable")
    steps = np.diff(along[order])
    if steps.size == 0 or np.any(steps <= 1e-6 * max(1.0, float(np.max(np.abs(along))))):
        if steps.size == 0:
            raise _not_3d(name, (first_image.shape[2], first_image.shape[1], 1))
        raise ImageFileError(
            f"DICOM folder {name!r} has several slices at the same position: keep one series "
            "per folder"
        )
    if np.max(np.abs(steps - steps.mean())) > 0.01 * steps.mean():
        raise ImageFileError(
            f"the slices in DICOM folder {name!r} are not equally spaced (steps "
            f"{_fmt(float(steps.min()))}..{_fmt(float(steps.max()))}): a volume needs a "
            "regular grid"
        )
    array = np.concatenate([slices[i][1] for i in order], axis=0)
    spacing = (pixel_spacing[0], pixel_spacing[1], float(steps.mean()))
    origin = tuple(slices[order[0]][2])
    return Volume(array, spacing=spacing, origin=origin, source=repr(name))


def read_volume(
    source: ArrayLike | str | os.PathLike[str] | Volume,
    *,
    spacing: Sequence[float] | None = None,
    origin: Sequence[float] | None = None,
) -> Volume:
    """Read a 3-D volume from an array, a VTK-readable file or a DICOM folder.

    Parameters
    ----------
    source : array_like, path or Volume
        A ``[z, y, x]`` array; a ``.vti`` (``vtkXMLImageDataReader``),
        ``.mha``/``.mhd`` (``vtkMetaImageReader``) or ``.nii``/``.nii.gz``
        (``vtkNIFTIImageReader``) file; or a folder of DICOM slices
        (``vtkDICOMImageReader``).
    spacing, origin : (float, float, float), optional
        Only for arrays: ``(sx, sy, sz)`` and ``(ox, oy, oz)``; files carry
        their own.

    Returns
    -------
    Volume

    Notes
    -----
    NIfTI: the position VTK stores in the qform (else sform) matrix becomes the
    origin when that matrix has no rotation.  DICOM: every file of the folder
    that ``vtkDICOMImageReader`` can read is one slice; VTK's bottom-row-first
    flip is undone (row 0 is the file's top row), slices are ordered by
    increasing ImagePositionPatient along the slice normal and must be equally
    spaced, and the origin is the first slice's ImagePositionPatient.  One
    series per folder.  Orientation matrices are not applied (see
    :class:`Volume`).

    Raises
    ------
    ImageFileError
        A missing or unreadable file, a folder without DICOM images, a file
        that is not a 3-D scalar volume.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from vtkmodules.vtkCommonDataModel import vtkImageData
    >>> from vtkmodules.vtkIOXML import vtkXMLImageDataWriter
    >>> from vtkmodules.util.numpy_support import numpy_to_vtk
    >>> from abff_vtk.extract import read_volume
    >>> data = vtkImageData()
    >>> data.SetDimensions(4, 3, 2)
    >>> data.SetSpacing(0.5, 0.5, 2.0)
    >>> _ = data.GetPointData().SetScalars(numpy_to_vtk(np.arange(24.0)))
    >>> path = os.path.join(tempfile.mkdtemp(), "tiny.vti")
    >>> writer = vtkXMLImageDataWriter()
    >>> writer.SetFileName(path)
    >>> writer.SetInputData(data)
    >>> writer.Write()
    1
    >>> volume = read_volume(path)
    >>> volume.shape, volume.spacing, float(volume.array[1, 2, 3])
    ((2, 3, 4), (0.5, 0.5, 2.0), 23.0)
    """
    if isinstance(source, Volume):
        if spacing is not None or origin is not None:
            raise InputError("a Volume already has its spacing and origin")
        return source
    if isinstance(source, (str, os.PathLike)):
        name = os.fspath(source)
        if spacing is not None or origin is not None:
            raise InputError(
                f"volume file {name!r} carries its own spacing and origin: drop them "
                "(or load the array yourself and pass it with spacing and origin)"
            )
        kind = _volume_kind(name)
        if kind is None:
            if not os.path.exists(name):
                raise ImageFileError(f"volume {name!r} does not exist: check the path")
            raise ImageFileError(
                f"{name!r} is not a volume file: use .vti, .mha, .mhd, .nii, .nii.gz or a "
                "folder of DICOM slices"
            )
        if kind == "dicom":
            return _read_dicom_folder(name)
        return _read_vtk_file(name, kind)
    return Volume(
        np.asarray(source),
        spacing=(1.0, 1.0, 1.0) if spacing is None else tuple(spacing),
        origin=(0.0, 0.0, 0.0) if origin is None else tuple(origin),
    )


def parse_slice(spec: str | tuple[str, int]) -> tuple[str, int]:
    """Parse a slice specification ``"AXIS:INDEX"`` (or pass a tuple through).

    Examples
    --------
    >>> from abff_vtk.extract import parse_slice
    >>> parse_slice("z:12"), parse_slice(("X", 3))
    (('z', 12), ('x', 3))
    """
    if isinstance(spec, str):
        axis, sep, index = spec.partition(":")
        if not sep:
            raise InputError(f"slice must be AXIS:INDEX such as z:12, got {spec!r}")
    else:
        try:
            axis, index = spec
        except (TypeError, ValueError):
            raise InputError(f"slice must be AXIS:INDEX such as z:12, got {spec!r}") from None
    axis = str(axis).strip().lower()
    if axis not in _AXES:
        raise InputError(f"slice axis must be x, y or z, got {axis!r} in {spec!r}")
    try:
        number = int(str(index).strip())
    except ValueError:
        raise InputError(f"slice index must be an integer, got {index!r} in {spec!r}") from None
    return axis, number


def volume_slice(volume: Volume | ArrayLike, axis: str, index: int) -> VolumeSlice:
    """Take one slice of a volume as a 2-D image with its pixel spacing and origin.

    Parameters
    ----------
    volume : Volume or array_like
        The volume (an array is read with unit spacing, zero origin).
    axis : {"x", "y", "z"}
        The axis the slice is perpendicular to.
    index : int
        Sample index along that axis, ``0 <= index < n``.

    Returns
    -------
    VolumeSlice
        ``(image, pixel_spacing, origin)``; see :class:`VolumeSlice` for which
        axes the image's columns and rows are.

    Raises
    ------
    InputError
        Unknown axis or an index out of range.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extract import Volume, volume_slice
    >>> volume = Volume(np.zeros((4, 5, 6)), spacing=(1, 2, 3), origin=(10, 20, 30))
    >>> image, spacing, origin = volume_slice(volume, "y", 2)
    >>> image.shape, spacing, origin
    ((4, 6), (1.0, 3.0), (10.0, 30.0))
    """
    vol = volume if isinstance(volume, Volume) else read_volume(volume)
    axis_name = str(axis).strip().lower()
    if axis_name not in _AXES:
        raise InputError(f"slice axis must be x, y or z, got {axis!r}")
    a = _AXES.index(axis_name)
    size = vol.shape[2 - a]
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise InputError(f"slice index must be an integer, got {index!r}")
    if not 0 <= int(index) < size:
        raise InputError(
            f"slice index {index} is out of range for axis {axis_name} of {vol.source}, which "
            f"has {size} samples (0..{size - 1}): choose e.g. --slice {axis_name}:{size // 2}"
        )
    i = int(index)
    sx, sy, sz = vol.spacing
    ox, oy, oz = vol.origin
    if axis_name == "z":
        return VolumeSlice(vol.array[i, :, :], (sx, sy), (ox, oy))
    if axis_name == "y":
        return VolumeSlice(vol.array[:, i, :], (sx, sz), (ox, oz))
    return VolumeSlice(vol.array[:, :, i], (sy, sz), (oy, oz))


def extract_slice_contours(
    volume: Volume | ArrayLike,
    axis: str,
    index: int,
    *,
    world: bool = True,
    **options: Any,
) -> ExtractionResult:
    """Extract contours from one slice of a volume (iso-level = ``level``).

    Parameters
    ----------
    volume : Volume or array_like
        The volume.
    axis, index
        The slice, as for :func:`volume_slice`.
    world : bool
        Return points in the volume's world coordinates (the default), or in
        the slice's pixel coordinates.
    **options
        Keyword options of :func:`extract_contours` (``level``, ``label``,
        ``contours``, ``num_points``, ...), except ``pixel_spacing`` and
        ``origin``, which come from the volume.

    Returns
    -------
    ExtractionResult
        With ``slice`` set to ``(axis, index)``.

    Examples
    --------
    A ball of radius 3 (signed distance, level 0); its z-slice through the
    centre is a circle of radius 3 in world units:

    >>> import numpy as np
    >>> from abff_vtk.extract import Volume, extract_slice_contours
    >>> z, y, x = np.mgrid[0:16, 0:16, 0:16] * 0.5
    >>> ball = 3.0 - np.sqrt((x - 4) ** 2 + (y - 4) ** 2 + (z - 4) ** 2)
    >>> volume = Volume(ball, spacing=(0.5, 0.5, 0.5))
    >>> (circle,) = extract_slice_contours(volume, "z", 8, level=0.0)
    >>> radius = np.hypot(*(circle.points - 4.0).T)
    >>> bool(np.all(np.abs(radius - 3.0) < 0.01))
    True
    """
    for key in ("pixel_spacing", "origin"):
        if key in options:
            raise InputError(f"{key} comes from the volume; do not pass it for a volume slice")
    vol = volume if isinstance(volume, Volume) else read_volume(volume)
    axis_name = str(axis).strip().lower()
    image, pixel_spacing, origin = volume_slice(vol, axis_name, index)
    source = options.pop("source", None) or f"{vol.source} slice {axis_name}:{int(index)}"
    if world:
        options.update(pixel_spacing=pixel_spacing, origin=origin)
    result = extract_contours(image, source=source, **options)
    return replace(result, slice=(axis_name, int(index)))


def contours_from_file(
    path: str | os.PathLike[str],
    *,
    slice: str | tuple[str, int] | None = None,
    **options: Any,
) -> ExtractionResult:
    """Extract contours from an image file or from one slice of a volume file.

    Parameters
    ----------
    path : str or path-like
        An image (see :data:`IMAGE_SUFFIXES`), a volume file (``.vti``,
        ``.mha``, ``.mhd``, ``.nii``, ``.nii.gz``) or a folder of DICOM slices.
    slice : str or (str, int), optional
        For volumes, required: ``"AXIS:INDEX"`` such as ``"z:31"``.
    **options
        Keyword options of :func:`extract_contours`.  For volumes the points are
        in the volume's world coordinates and ``pixel_spacing``/``origin`` may
        not be given.

    Returns
    -------
    ExtractionResult

    Raises
    ------
    ImageFileError, ExtractionError, InputError
        Each naming the file and what to change.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.extract import contours_from_file
    >>> image = np.zeros((40, 40), np.uint8)
    >>> _ = cv2.circle(image, (20, 20), 12, 255, -1, lineType=cv2.LINE_AA)
    >>> path = os.path.join(tempfile.mkdtemp(), "disc.png")
    >>> cv2.imwrite(path, image)
    True
    >>> result = contours_from_file(path, num_points=64)
    >>> len(result[0]), result.source.endswith("disc.png'")
    (64, True)
    """
    name = os.fspath(path)
    kind = _volume_kind(name)
    options = dict(options)
    options.pop("source", None)
    if kind is not None:
        if slice is None:
            raise InputError(
                f"{name!r} is a volume: choose a slice with --slice AXIS:INDEX (e.g. z:0)"
            )
        for key in ("pixel_spacing", "origin"):
            if options.get(key) is not None:
                raise InputError(
                    f"volume {name!r} carries its own spacing and origin: drop --pixel-spacing "
                    "and --origin"
                )
            options.pop(key, None)
        axis, index = parse_slice(slice)
        volume = read_volume(name)
        return extract_slice_contours(volume, axis, index, **options)
    if slice is not None:
        raise InputError(
            f"{name!r} is read as a 2-D image, so --slice does not apply: drop it, or use a "
            "volume (.vti, .mha, .mhd, .nii, .nii.gz, DICOM folder)"
        )
    if name.lower().endswith((".dcm", ".dicom")) and os.path.isfile(name):
        raise ImageFileError(
            f"{name!r} is a single DICOM file: pass the folder that holds the series, with "
            "--slice AXIS:INDEX"
        )
    image = read_image(name)
    return extract_contours(image, source=repr(name), **options)


# ------------------------------------------------------------ CLI helpers
def _float_pair(text: str, *, positive: bool, allow_single: bool) -> tuple[float, float]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if len(parts) == 1 and allow_single:
        parts = parts * 2
    if len(parts) != 2:
        wanted = "SX[,SY]" if allow_single else "X,Y"
        raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values) or (positive and min(values) <= 0):
        raise argparse.ArgumentTypeError(
            f"expected {'positive ' if positive else ''}finite numbers, got {text!r}"
        )
    return values  # type: ignore[return-value]


def _spacing_arg(text: str) -> tuple[float, float]:
    return _float_pair(text, positive=True, allow_single=True)


def _origin_arg(text: str) -> tuple[float, float]:
    return _float_pair(text, positive=False, allow_single=False)


def _slice_arg(text: str) -> tuple[str, int]:
    try:
        return parse_slice(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _channel_arg(text: str) -> int | str:
    return int(text) if text.strip().isdigit() else text.strip().lower()


def add_extraction_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the contour-extraction options to a command-line parser.

    The options map one to one onto the keyword arguments of
    :func:`contours_from_file`; turn the parsed namespace into those with
    :func:`extraction_options`.

    Examples
    --------
    >>> import argparse
    >>> from abff_vtk.extract import add_extraction_arguments, extraction_options
    >>> parser = argparse.ArgumentParser()
    >>> add_extraction_arguments(parser)
    >>> args = parser.parse_args(["--level", "100", "--all-contours", "--slice", "z:4"])
    >>> options = extraction_options(args)
    >>> options["level"], options["contours"], options["slice"]
    (100.0, 'all', ('z', 4))
    """
    group = parser.add_argument_group("contour extraction (images and volume slices)")
    group.add_argument(
        "--level",
        type=float,
        default=None,
        help="threshold / iso-level in image units; foreground is above it "
        "(default: Otsu's threshold, or half-way for a binary mask)",
    )
    group.add_argument(
        "--invert",
        action="store_true",
        help="foreground is below the level (dark objects on a light background)",
    )
    group.add_argument(
        "--channel",
        type=_channel_arg,
        default=None,
        help="colour images: gray (default), red, green, blue, alpha, or an "
        "index in OpenCV's B,G,R,A order",
    )
    group.add_argument(
        "--label", type=int, default=None, help="label images: extract the boundary of this label"
    )
    group.add_argument(
        "--all-contours", action="store_true", help="keep every outer contour, not only the largest"
    )
    group.add_argument(
        "--min-area",
        type=float,
        default=0.0,
        help="drop contours enclosing less area (pixels^2, or world units^2)",
    )
    group.add_argument("--no-holes", action="store_true", help="drop the boundaries of holes")
    sampling = group.add_mutually_exclusive_group()
    sampling.add_argument(
        "--num-points",
        type=int,
        default=None,
        help="resample each contour to N points (uniform in arc length)",
    )
    sampling.add_argument(
        "--spacing", type=float, default=None, help="resample each contour to points this far apart"
    )
    group.add_argument(
        "--mask-smoothing",
        type=int,
        default=20,
        help="Taubin smoothing passes for binary-mask staircases (0: none)",
    )
    group.add_argument(
        "--pixel-spacing",
        type=_spacing_arg,
        default=None,
        metavar="SX[,SY]",
        help="images: world size of a pixel; output in world coordinates",
    )
    group.add_argument(
        "--origin",
        type=_origin_arg,
        default=None,
        metavar="OX,OY",
        help="images: world position of the centre of pixel (0, 0)",
    )
    group.add_argument(
        "--slice",
        type=_slice_arg,
        default=None,
        metavar="AXIS:INDEX",
        help="volumes: the slice to extract, e.g. z:31",
    )


def extraction_options(args: argparse.Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """Turn parsed extraction options into keyword arguments of :func:`contours_from_file`.

    Examples
    --------
    >>> from abff_vtk.extract import extraction_options
    >>> extraction_options({"no_holes": True, "num_points": 50})["holes"]
    False
    """
    values = dict(args) if isinstance(args, Mapping) else vars(args)
    return {
        "level": values.get("level"),
        "invert": bool(values.get("invert", False)),
        "channel": values.get("channel"),
        "label": values.get("label"),
        "contours": "all" if values.get("all_contours") else "largest",
        "min_area": float(values.get("min_area") or 0.0),
        "holes": not values.get("no_holes", False),
        "num_points": values.get("num_points"),
        "spacing": values.get("spacing"),
        "mask_smoothing": int(values.get("mask_smoothing", 20)),
        "pixel_spacing": values.get("pixel_spacing"),
        "origin": values.get("origin"),
        "slice": values.get("slice"),
    }


def write_points_csv(path: str | os.PathLike[str], points: ArrayLike) -> None:
    """Write ``(N, 2)`` points to a CSV file with an ``x,y`` header, atomically.

    The file is written next to its destination under a temporary name and
    moved into place with :func:`os.replace`, so a reader never sees half a file.

    Examples
    --------
    >>> import os, tempfile
    >>> from abff_vtk.extract import write_points_csv
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> write_points_csv(path, [[0.5, 1.0], [2.0, 3.25]])
    >>> print(open(path).read().strip())
    x,y
    0.5,1.0
    2.0,3.25
    """
    name = os.fspath(path)
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or not np.all(np.isfinite(array)):
        raise InputError(f"points must be a finite (N, 2) array, got shape {array.shape}")
    try:
        with atomic_path(name) as temporary:
            with open(temporary, "w", encoding="ascii", newline="") as stream:
                stream.write("x,y\n")
                # repr: the shortest text that reads back to the same double
                stream.writelines(f"{float(x)!r},{float(y)!r}\n" for x, y in array)
    except OSError as exc:
        raise PointsFileError(f"cannot write points to {name!r}: {exc}") from exc
