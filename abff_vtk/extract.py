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

Bounded inputs
--------------
Every file is checked with :func:`abff_vtk.files.check_input_file` before it is
opened (FIFOs, devices and oversized files are refused, nothing blocks).  The
size of a picture is read from its header (:func:`image_header_shape`,
:func:`read_volume_header`) and refused before decoding when it exceeds
:data:`MAX_PIXELS` pixels or :data:`MAX_VOXELS` voxels (``max_pixels`` and
``max_voxels`` raise them).  Files holding several images (multi-page TIFF,
animated PNG/WebP/GIF, 4-D NIfTI or MetaImage) are refused with the number of
pages or frames, never read from the first one silently.  Loops that collapse
onto pixel centres (pixels exactly at the level) are skipped with a reason
(:class:`SkippedContour`); every contour returned is a simple closed polygon
(resampling to few points, an option, can make it cross itself or others).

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
import re
import struct
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .errors import ExtractionError, ImageFileError, InputError
from .files import atomic_path, check_input_file

__all__ = [
    "Contour",
    "SkippedContour",
    "ExtractionResult",
    "Volume",
    "VolumeSlice",
    "VolumeHeader",
    "IMAGE_SUFFIXES",
    "VOLUME_SUFFIXES",
    "MAX_PIXELS",
    "MAX_VOXELS",
    "MAX_NUM_POINTS",
    "MAX_MASK_SMOOTHING",
    "image_header_shape",
    "read_image",
    "read_volume_header",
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

MAX_PIXELS = 25_000_000
"""Largest picture (rows x columns) read or extracted by default.

Extraction needs about 36 bytes per pixel (a 10000 x 10000 mask: 3.5 GB), so a
file whose header claims more pixels is refused before it is decoded.  Raise it
with the ``max_pixels`` keyword of :func:`read_image` and :func:`contours_from_file`."""

MAX_VOXELS = 1 << 29
#: Default minimum area of a contour, in pixels (a 4 x 4 speck).
DEFAULT_MIN_AREA_PIXELS = 16.0
#: Default minimum area of a contour, as a fraction of the largest outer boundary's area.
DEFAULT_MIN_AREA_FRACTION = 1e-3
"""Largest volume (voxels x values per voxel) read by default: 536,870,912, for
example 1024 x 1024 x 512.  Checked from the file's header before any voxel is
read; raise it with the ``max_voxels`` keyword of :func:`read_volume` and
:func:`contours_from_file`."""

MAX_NUM_POINTS = 100_000
"""Most points a contour may be resampled to (``num_points``, or what ``spacing`` gives)."""

MAX_MASK_SMOOTHING = 500
"""Most Taubin smoothing passes (``mask_smoothing``) for binary-mask outlines."""

# World coordinates (and pixel spacings) are kept within these magnitudes, so
# that areas and perimeters stay finite and normal floating-point numbers.
_MAX_WORLD = 1e150
_MIN_SPACING = 1e-150
# A pixel must stay resolvable next to the largest world coordinate.
_MIN_RELATIVE_SPACING = 1e-10
# Marching-squares crossings stay this far (in pixels) from the pixel centres.
_EDGE_MARGIN = 1e-6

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
    min_area : float
        The minimum area that was applied (output units squared).
    dropped : int
        How many outer boundaries and holes enclosed less than ``min_area``.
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
    min_area: float = 0.0
    dropped: int = 0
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
def _limit(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _file_name(path: Any, what: str) -> str:
    try:
        name = os.fspath(path)
    except TypeError:
        raise ImageFileError(
            f"{what} path must be a string or path-like, got {type(path).__name__}"
        ) from None
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    if "\0" in name:
        raise ImageFileError(f"{what} path {name!r} contains a NUL character: check the path")
    return name


class _Header(NamedTuple):
    """What an image file's header says: format, size of the first image, images."""

    format: str
    rows: int
    cols: int
    pages: int = 1  # full-resolution pages or animation frames; 0 when not known


class _Reader:
    """Bounded random access to the first bytes of a file (never more than asked)."""

    def __init__(self, stream: Any, size: int) -> None:
        self.stream, self.size = stream, size

    def at(self, offset: int, count: int) -> bytes:
        if offset < 0 or offset >= self.size:
            return b""
        self.stream.seek(offset)
        return self.stream.read(count)


_MAX_CHUNKS = 100_000  # chunks, segments or directories walked in one header


def _png_header(read: _Reader) -> _Header | None:
    head = read.at(0, 24)
    if len(head) < 24 or head[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", head[16:24])
    frames, offset = 1, 8
    for _ in range(_MAX_CHUNKS):  # an acTL chunk (animated PNG) comes before IDAT
        chunk = read.at(offset, 16)
        if len(chunk) < 8 or chunk[4:8] in (b"IDAT", b"IEND"):
            break
        length = struct.unpack(">I", chunk[:4])[0]
        if chunk[4:8] == b"acTL" and len(chunk) >= 12:
            frames = max(1, struct.unpack(">I", chunk[8:12])[0])
            break
        offset += 12 + length
    return _Header("PNG", height, width, frames)


_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_header(read: _Reader) -> _Header | None:
    offset = 2
    for _ in range(_MAX_CHUNKS):
        head = read.at(offset, 9)
        if len(head) < 2 or head[0] != 0xFF:
            return None
        marker = head[1]
        if marker == 0xFF:  # fill byte
            offset += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no length
            offset += 2
            continue
        if marker in (0xD9, 0xDA) or len(head) < 4:  # end of image, start of scan
            return None
        length = struct.unpack(">H", head[2:4])[0]
        if marker in _JPEG_SOF:
            if len(head) < 9:
                return None
            height, width = struct.unpack(">HH", head[5:9])
            return _Header("JPEG", height, width) if height else None  # 0: set by a DNL later
        if length < 2:
            return None
        offset += 2 + length
    return None


def _bmp_header(read: _Reader) -> _Header | None:
    head = read.at(0, 26)
    if len(head) < 18:
        return None
    size = struct.unpack("<I", head[14:18])[0]
    if size == 12 and len(head) >= 22:  # OS/2 BITMAPCOREHEADER
        width, height = struct.unpack("<HH", head[18:22])
    elif size >= 40 and len(head) >= 26:
        width, height = struct.unpack("<ii", head[18:26])
    else:
        return None
    return _Header("BMP", abs(height), abs(width))


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4), 16: ("Q", 8), 8: ("h", 2), 9: ("i", 4), 1: ("B", 1)}


def _tiff_header(read: _Reader) -> _Header | None:
    head = read.at(0, 16)
    order = "<" if head[:2] == b"II" else ">"
    big = struct.unpack(order + "H", head[2:4])[0] == 43
    if big:
        if len(head) < 16:
            return None
        offset = struct.unpack(order + "Q", head[8:16])[0]
        count_format, entry_size, offset_format = "Q", 20, "Q"
    else:
        offset = struct.unpack(order + "I", head[4:8])[0]
        count_format, entry_size, offset_format = "H", 12, "I"
    count_size = struct.calcsize(order + count_format)
    value_size = struct.calcsize(order + offset_format)
    first: tuple[int, int] | None = None
    pages, seen = 0, set()
    while offset and offset not in seen and len(seen) < _MAX_CHUNKS:
        seen.add(offset)
        raw = read.at(offset, count_size)
        if len(raw) < count_size:
            break
        entries = struct.unpack(order + count_format, raw)[0]
        if entries > 65535:  # no real directory has more tags
            break
        table = read.at(offset + count_size, entries * entry_size + value_size)
        if len(table) < entries * entry_size:
            break
        tags: dict[int, int] = {}
        for i in range(entries):
            entry = table[i * entry_size : (i + 1) * entry_size]
            tag, kind = struct.unpack(order + "HH", entry[:4])
            if tag not in (254, 255, 256, 257) or kind not in _TIFF_TYPES:
                continue
            code, size = _TIFF_TYPES[kind]
            start = 12 if big else 8  # after the tag, type and count
            tags[tag] = struct.unpack(order + code, entry[start : start + size])[0]
        if 256 in tags and 257 in tags:
            reduced = bool(tags.get(254, 0) & 1) or tags.get(255) == 2
            if first is None:
                first = (int(tags[257]), int(tags[256]))
            if not reduced or pages == 0:
                pages += 1
        rest = table[entries * entry_size : entries * entry_size + value_size]
        if len(rest) < value_size:
            break
        offset = struct.unpack(order + offset_format, rest)[0]
    if first is None:
        return None
    return _Header("TIFF", first[0], first[1], max(pages, 1))


def _pnm_header(read: _Reader) -> _Header | None:
    text = read.at(0, 4096)
    kind = text[:2]
    if kind == b"P7":  # PAM: WIDTH and HEIGHT lines before ENDHDR
        width = re.search(rb"^\s*WIDTH\s+(\d+)", text, re.MULTILINE)
        height = re.search(rb"^\s*HEIGHT\s+(\d+)", text, re.MULTILINE)
        if width is None or height is None:
            return None
        return _Header("PAM", int(height.group(1)), int(width.group(1)))
    body = re.sub(rb"#[^\n\r]*", b" ", text[2:])  # comments
    numbers = re.match(rb"\s+(\d+)\s+(\d+)", body)
    if numbers is None:
        return None
    return _Header("PNM", int(numbers.group(2)), int(numbers.group(1)))


def _webp_header(read: _Reader) -> _Header | None:
    head = read.at(0, 30)
    if len(head) < 30:
        return None
    kind = head[12:16]
    if kind == b"VP8 " and head[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", head[26:30])
        return _Header("WebP", height & 0x3FFF, width & 0x3FFF)
    if kind == b"VP8L" and head[20] == 0x2F:
        bits = struct.unpack("<I", head[21:25])[0]
        return _Header("WebP", ((bits >> 14) & 0x3FFF) + 1, (bits & 0x3FFF) + 1)
    if kind == b"VP8X":
        width = int.from_bytes(head[24:27], "little") + 1
        height = int.from_bytes(head[27:30], "little") + 1
        frames = 1
        if head[20] & 0x02:  # animation: count the ANMF chunks
            frames, offset = 0, 12
            for _ in range(_MAX_CHUNKS):
                chunk = read.at(offset, 8)
                if len(chunk) < 8:
                    break
                frames += chunk[:4] == b"ANMF"
                offset += 8 + ((struct.unpack("<I", chunk[4:8])[0] + 1) & ~1)
            frames = max(frames, 1)
        return _Header("WebP", height, width, frames)
    return None


def _jpeg2000_header(read: _Reader) -> _Header | None:
    head = read.at(0, 12)
    if head[:4] == b"\xff\x4f\xff\x51":  # raw codestream: the SIZ segment
        siz = read.at(0, 24)
        if len(siz) < 24:
            return None
        xsiz, ysiz, xo, yo = struct.unpack(">IIII", siz[8:24])
        return _Header("JPEG 2000", max(ysiz - yo, 0), max(xsiz - xo, 0))
    offset, end = 0, read.size
    for _ in range(_MAX_CHUNKS):  # boxes: jp2h holds ihdr (height, width)
        box = read.at(offset, 16)
        if len(box) < 8:
            return None
        length, kind = struct.unpack(">I4s", box[:8])
        header = 8
        if length == 1 and len(box) >= 16:
            length, header = struct.unpack(">Q", box[8:16])[0], 16
        elif length == 0:
            length = end - offset
        if kind == b"jp2h":  # a super box: look inside
            offset += header
            continue
        if kind == b"ihdr":
            size = read.at(offset + header, 8)
            if len(size) < 8:
                return None
            height, width = struct.unpack(">II", size)
            return _Header("JPEG 2000", height, width)
        if length < header:
            return None
        offset += length
    return None


def _gif_header(read: _Reader) -> _Header | None:
    head = read.at(0, 10)
    if len(head) < 10:
        return None
    width, height = struct.unpack("<HH", head[6:10])
    return _Header("GIF", height, width, 0)  # frames: counted by OpenCV after the size check


def _sun_header(read: _Reader) -> _Header | None:
    head = read.at(0, 12)
    if len(head) < 12:
        return None
    width, height = struct.unpack(">II", head[4:12])
    return _Header("Sun raster", height, width)


_SIGNATURES = (
    (b"\x89PNG\r\n\x1a\n", _png_header),
    (b"\xff\xd8", _jpeg_header),
    (b"BM", _bmp_header),
    (b"II*\x00", _tiff_header),
    (b"MM\x00*", _tiff_header),
    (b"II+\x00", _tiff_header),
    (b"MM\x00+", _tiff_header),
    (b"\xff\x4f\xff\x51", _jpeg2000_header),
    (b"\x00\x00\x00\x0cjP  ", _jpeg2000_header),
    (b"GIF87a", _gif_header),
    (b"GIF89a", _gif_header),
    (b"\x59\xa6\x6a\x95", _sun_header),
)


def _image_header(name: str, size: int) -> _Header | None:
    try:
        with open(name, "rb") as stream:
            read = _Reader(stream, size)
            head = read.at(0, 16)
            parser = next((f for magic, f in _SIGNATURES if head.startswith(magic)), None)
            if parser is None and head[:4] == b"RIFF" and head[8:12] == b"WEBP":
                parser = _webp_header
            if parser is None and len(head) > 2 and head[:1] == b"P" and head[1:2] in b"1234567":
                parser = _pnm_header
            if parser is None:
                return None
            header = parser(read)
    except (OSError, struct.error, ValueError, IndexError, OverflowError):
        return None  # a damaged header: the size is checked after decoding
    if header is None or header.rows <= 0 or header.cols <= 0:
        return None
    return header


def image_header_shape(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(rows, columns)`` of an image file, read from its header without decoding it.

    Understands PNG (animated or not), JPEG, BMP, TIFF and BigTIFF (the first
    page), WebP, JPEG 2000, GIF, PBM/PGM/PPM/PAM and Sun raster files,
    recognised by their first bytes whatever the file's suffix (as OpenCV
    does).  Reads a few bytes only (a JPEG's segment headers, a TIFF's
    directories), so it is cheap on any file, however large the image it claims.

    Parameters
    ----------
    path : str or path-like
        The image file.  It is checked first with
        :func:`abff_vtk.files.check_input_file`, so a FIFO, a device or a folder
        is refused instead of blocking.

    Returns
    -------
    (int, int) or None
        The height and width of the (first) image, or None when the format is
        not one of the above or its header is damaged; the size is then known
        only after decoding (OpenCV refuses more than ``CV_IO_MAX_IMAGE_PIXELS``
        pixels, 2**30 by default).

    Raises
    ------
    ImageFileError
        The path is missing, not a regular file, unreadable or larger than
        :data:`abff_vtk.files.MAX_INPUT_BYTES`.

    See Also
    --------
    read_image : refuses pictures of more than ``max_pixels`` with this size.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.extract import image_header_shape
    >>> folder = tempfile.mkdtemp()
    >>> for suffix in (".png", ".jpg", ".bmp", ".tif"):
    ...     path = os.path.join(folder, "wide" + suffix)
    ...     _ = cv2.imwrite(path, np.zeros((30, 70), np.uint8))
    ...     print(suffix, image_header_shape(path))
    .png (30, 70)
    .jpg (30, 70)
    .bmp (30, 70)
    .tif (30, 70)
    >>> text = os.path.join(folder, "notes.png")
    >>> _ = open(text, "w").write("not a picture")
    >>> print(image_header_shape(text))
    None
    """
    name = _file_name(path, "image file")
    info = check_input_file(name, error=ImageFileError, what="image file")
    header = _image_header(name, info.st_size)
    return None if header is None else (header.rows, header.cols)


def too_many_pixels(
    rows: int, cols: int, source: str, limit: int = MAX_PIXELS, when: str = ""
) -> ImageFileError:
    """The error for a picture of ``rows x cols`` pixels over ``limit`` (not raised here).

    Examples
    --------
    >>> from abff_vtk.extract import too_many_pixels
    >>> str(too_many_pixels(6000, 5000, "'big.png'", 25_000_000)).split(",")[0]
    "'big.png' is 5000 x 6000 = 30"
    """
    count = rows * cols
    return ImageFileError(
        f"{source} is {cols} x {rows} = {count:,} pixels{when}, more than the limit of "
        f"{limit:,} (extraction needs about 36 bytes per pixel, {36 * count / 1e9:.1f} GB "
        "here): downsample or crop the picture, or raise max_pixels (--max-pixels on the "
        "command line)"
    )


def _many_images(name: str, header: _Header) -> ImageFileError:
    what = "pages" if header.format == "TIFF" else "frames"
    if header.format == "TIFF":
        how = (
            "split it into single-page files (for example with libtiff's tiffsplit, or in "
            "Python: ok, pages = cv2.imreadmulti(path, flags=cv2.IMREAD_UNCHANGED); "
            "cv2.imwrite('page0.tif', pages[0]))"
        )
    else:
        how = (
            "save the frame you want as a still image (for example in Python: "
            "cv2.imreadanimation(path) gives the frames; cv2.imwrite('frame0.png', frame))"
        )
    kind = "a multi-page TIFF" if header.format == "TIFF" else f"an animated {header.format}"
    return ImageFileError(
        f"{name!r} is {kind} with {header.pages} {what}; only single images are read "
        f"(OpenCV would silently take the first of the {header.pages}): {how}"
    )


def read_image(path: str | os.PathLike[str], *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read an image file as OpenCV does, without any conversion.

    Parameters
    ----------
    path : str or path-like
        A PNG, JPEG, TIFF, BMP, ... file (one image: multi-page TIFFs and
        animated PNG, WebP or GIF files are refused).
    max_pixels : int
        Refuse pictures with more pixels (rows x columns) than this, from the
        file's header before decoding when :func:`image_header_shape` knows the
        format, after decoding otherwise.  Default :data:`MAX_PIXELS`.

    Returns
    -------
    numpy.ndarray
        ``(rows, columns)`` for grey images, ``(rows, columns, channels)`` for
        colour ones, channels in OpenCV's order (blue, green, red[, alpha]);
        the file's own dtype (``uint8``, ``uint16``, ``float32``).

    Raises
    ------
    ImageFileError
        The file does not exist, is not a regular file (a FIFO, a device, a
        folder), is empty, too large, holds several images, has more than
        ``max_pixels`` pixels or is not an image OpenCV can decode.
    InputError
        ``max_pixels`` is not a positive integer.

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
    >>> try:
    ...     read_image(path, max_pixels=10)
    ... except Exception as exc:
    ...     print(str(exc).split("grey16.png' ")[1].split(",")[0])
    is 5 x 4 = 20 pixels (from its header)
    """
    limit = _limit(max_pixels, "max_pixels")
    name = _file_name(path, "image file")
    if os.path.isdir(name):
        raise ImageFileError(
            f"{name!r} is a folder, not an image: pass an image file, or a volume "
            "(DICOM folders are read with --slice AXIS:INDEX)"
        )
    info = check_input_file(name, error=ImageFileError, what="image file")
    if info.st_size == 0:
        raise ImageFileError(f"image file {name!r} is empty")
    header = _image_header(name, info.st_size)
    if header is not None:
        if header.rows * header.cols > limit:
            raise too_many_pixels(
                header.rows, header.cols, repr(name), limit, " (from its header)"
            )
        pages = header.pages
        if pages == 0 and hasattr(cv2, "imcount"):  # GIF: OpenCV counts the frames
            try:
                pages = int(cv2.imcount(name))
            except cv2.error:
                pages = 1
        if pages > 1:
            raise _many_images(name, header._replace(pages=pages))
    try:
        data = np.fromfile(name, dtype=np.uint8)
    except OSError as exc:
        raise ImageFileError(f"cannot read image file {name!r}: {exc}") from exc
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
    if image.shape[0] * image.shape[1] > limit:
        raise too_many_pixels(image.shape[0], image.shape[1], repr(name), limit, "")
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
    perimeter: np.ndarray  # (k,) lengths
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
    # A crossing at a pixel centre (a pixel at, or within rounding of, the level)
    # would be shared by up to four edges: outlines would touch themselves or each
    # other there.  Keeping every crossing strictly inside its edge keeps all loops
    # simple and disjoint; it moves a point by at most _EDGE_MARGIN pixels.  The
    # unmoved crossings (raw) give the areas and lengths that tell the loops that
    # collapse onto pixel centres (see _degenerate).
    raw = np.concatenate(
        [
            np.column_stack([hc + th, hr.astype(float)]),
            np.column_stack([vc.astype(float), vr + tv]),
        ]
    )
    th = np.clip(th, _EDGE_MARGIN, 1.0 - _EDGE_MARGIN)
    tv = np.clip(tv, _EDGE_MARGIN, 1.0 - _EDGE_MARGIN)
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
    raw = raw[order]
    nxt = np.roll(np.arange(n), -1)
    nxt[bounds[1:] - 1] = bounds[:-1]
    cross = raw[:, 0] * raw[nxt, 1] - raw[nxt, 0] * raw[:, 1]
    area = 0.5 * np.add.reduceat(cross, bounds[:-1]) if n else np.zeros(0)
    steps = np.hypot(*(raw[nxt] - raw).T)
    perimeter = np.add.reduceat(steps, bounds[:-1]) if n else np.zeros(0)
    heads = order[bounds[:-1]]
    return _Loops(points, bounds, area, perimeter, fore[heads], back[heads])


# --------------------------------------------------------- contour shapes
def _clean(points: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points (closed polyline)."""
    if points.shape[0] < 2:
        return points
    step = np.abs(np.vstack([points[1:], points[:1]]) - points).max(axis=1)
    tolerance = 1e-12 * max(1.0, float(np.abs(points).max()))
    return points if step.min() > tolerance else points[step > tolerance]


def _degenerate(area: float, perimeter: float) -> str:
    """Why a marching-squares loop is unusable ("" when it is fine).

    ``area`` and ``perimeter`` are those of the loop through the unmoved
    crossings.  A loop collapses when its crossings fall on pixel centres (pixels
    at the level): onto one point (a speck or a one-pixel hole) or onto a line
    (a row of such pixels).
    """
    if not perimeter > 16 * _EDGE_MARGIN:
        return "it collapses onto one pixel centre"
    if not abs(area) > 1e-12 * perimeter * perimeter:
        return "it collapses onto a line of pixel centres"
    return ""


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
        Number of output points, 3 to :data:`MAX_NUM_POINTS`.
    spacing : float, optional
        Target distance between consecutive points, in the units of
        ``points``; the count is ``round(perimeter / spacing)``, which may be
        below 3 for a small contour, and may not exceed :data:`MAX_NUM_POINTS`.
        Give ``num_points`` or ``spacing``.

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

    Raises
    ------
    InputError
        Both or neither of ``num_points`` and ``spacing``, values out of range,
        a spacing that would give more than :data:`MAX_NUM_POINTS` points, or
        points that are not finite.
    """
    array = _points_array(points)
    if (num_points is None) == (spacing is None):
        raise InputError("give exactly one of num_points and spacing")
    if not np.all(np.isfinite(array)):
        raise InputError("points must be finite numbers (no NaN or infinity)")
    closed = np.vstack([array, array[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    perimeter = float(arc[-1])
    if not math.isfinite(perimeter):
        raise InputError("the contour's perimeter overflows: rescale the points")
    if num_points is not None:
        count = _check_num_points(num_points)
    else:
        step = _check_spacing(spacing)
        if perimeter > step * (MAX_NUM_POINTS + 0.5):
            raise InputError(
                f"spacing {_fmt(step)} on a contour of perimeter {_fmt(perimeter)} gives about "
                f"{perimeter / step:.3g} points, more than the limit of {MAX_NUM_POINTS}: use a "
                f"spacing of at least {_fmt(perimeter / MAX_NUM_POINTS)}"
            )
        count = int(round(perimeter / step))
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


def _check_num_points(num_points: Any) -> int:
    if (
        isinstance(num_points, bool)
        or not isinstance(num_points, (int, float, np.integer, np.floating))
        or not math.isfinite(num_points)
        or int(num_points) != num_points
        or not 3 <= num_points <= MAX_NUM_POINTS
    ):
        raise InputError(
            f"num_points must be an integer from 3 to {MAX_NUM_POINTS}, got {num_points!r}"
        )
    return int(num_points)


def _check_spacing(spacing: Any) -> float:
    if (
        isinstance(spacing, bool)
        or not isinstance(spacing, (int, float, np.integer, np.floating))
        or not math.isfinite(spacing)
        or spacing <= 0
    ):
        raise InputError(f"spacing must be a positive finite number, got {spacing!r}")
    return float(spacing)


def _validate_options(
    contours: str,
    min_area: float,
    num_points: int | None,
    spacing: float | None,
    mask_smoothing: int,
) -> None:
    if contours not in ("largest", "all"):
        raise InputError(f"contours must be 'largest' or 'all', got {contours!r}")
    if min_area is not None and (
        isinstance(min_area, bool)
        or not isinstance(min_area, (int, float, np.integer, np.floating))
        or not math.isfinite(min_area)
        or min_area < 0
    ):
        raise InputError(f"min_area must be a finite number >= 0, got {min_area!r}")
    if num_points is not None and spacing is not None:
        raise InputError("give either num_points or spacing, not both")
    if num_points is not None:
        _check_num_points(num_points)
    if spacing is not None:
        _check_spacing(spacing)
    if (
        isinstance(mask_smoothing, bool)
        or not isinstance(mask_smoothing, (int, float, np.integer, np.floating))
        or not math.isfinite(mask_smoothing)
        or int(mask_smoothing) != mask_smoothing
        or not 0 <= mask_smoothing <= MAX_MASK_SMOOTHING
    ):
        raise InputError(
            f"mask_smoothing must be an integer from 0 to {MAX_MASK_SMOOTHING} (passes), "
            f"got {mask_smoothing!r}"
        )


def _world_map(
    pixel_spacing: Any, origin: Any, shape: tuple[int, int], name: str
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Checked ``(scale, offset)``: every world coordinate, length and area stays finite."""
    scale = _pair(1.0 if pixel_spacing is None else pixel_spacing, "pixel_spacing", positive=True)
    offset = _pair((0.0, 0.0) if origin is None else origin, "origin", positive=False)
    rows, cols = shape
    # Python floats: a product too large is inf (no exception), which compares fine.
    reach_x = abs(offset[0]) + scale[0] * (cols + 1)
    reach_y = abs(offset[1]) + scale[1] * (rows + 1)
    reach = max(reach_x, reach_y)
    if not reach <= _MAX_WORLD:
        raise InputError(
            f"pixel_spacing {scale} and origin {offset} put the world coordinates of {name} "
            f"({cols} x {rows} pixels) beyond +-{_MAX_WORLD:.0e}, where areas and lengths "
            "overflow: express them in larger units (a smaller spacing and origin)"
        )
    if min(scale) < _MIN_SPACING:
        raise InputError(
            f"pixel_spacing {scale} is below {_MIN_SPACING:.0e}, where areas underflow to "
            "zero: express it in smaller units (a larger spacing)"
        )
    if scale[0] < _MIN_RELATIVE_SPACING * reach_x or scale[1] < _MIN_RELATIVE_SPACING * reach_y:
        raise InputError(
            f"pixel_spacing {scale} is too small next to the origin {offset}: world "
            f"coordinates up to {reach:.6g} cannot resolve a pixel (about 16 significant "
            "digits): move the origin closer to the picture, or give a larger spacing"
        )
    return scale, offset


def extract_contours(
    image: ArrayLike,
    *,
    level: float | None = None,
    channel: int | str | None = None,
    label: int | None = None,
    invert: bool = False,
    contours: str = "largest",
    min_area: float | None = None,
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
    min_area : float, optional
        Contours enclosing less than this area (in the output units, pixel**2
        or world**2) are left out, an outer boundary together with its holes.
        By default the larger of :data:`DEFAULT_MIN_AREA_PIXELS` pixels and
        :data:`DEFAULT_MIN_AREA_FRACTION` of the largest outer boundary's area:
        specks and holes of pixel noise are dropped, the largest object never
        is.  Pass ``0`` to keep every contour.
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
    scale, offset = _world_map(pixel_spacing, origin, array.shape[:2], name)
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
    if min_area is None:
        largest = max(outer_area.values(), default=0.0)
        min_area = max(DEFAULT_MIN_AREA_PIXELS * area_factor, DEFAULT_MIN_AREA_FRACTION * largest)
    kept_outers = [k for k in outers if outer_area[k] >= min_area]
    dropped = len(outers) - len(kept_outers)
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
            else:
                dropped += 1
        hole_items.sort(key=lambda item: -item[2])
        chosen.extend(hole_items)

    coordinates = "world" if world else "pixel"
    skipped_count = len(skipped)

    def skip(hole: bool, area: float, reason: str) -> None:
        logger.debug("skipped: %s", reason)
        skipped.append(SkippedContour(hole, float(area), reason))

    # Degenerate outlines (fewer than 3 distinct points, or no area: a speck or a
    # one-pixel hole whose crossings all fall on one pixel centre, when its value
    # is within rounding of the level) are skipped, never returned.
    usable: list[tuple[int, float, np.ndarray]] = []
    for k, i, area in chosen:
        points = _clean(loops.loop(i) - 1.0)
        problem = _degenerate(float(loops.area[i]), float(loops.perimeter[i]))
        if not problem and points.shape[0] < 3:
            problem = f"{points.shape[0]} distinct point(s)"
        hole = bool(depth[k] % 2)
        if problem:
            what = "hole" if hole else "contour"
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} is degenerate ({problem}, as its "
                "pixels are at the level): raise --min-area to drop such contours, or change "
                "--level",
            )
            continue
        usable.append((k, area, points))
    outlines = [points for _, _, points in usable]
    if prepared.binary:
        outlines = _smooth_mask_outlines(outlines, int(mask_smoothing))
    resampled = num_points is not None or spacing is not None
    result: list[Contour] = []
    final_index: dict[int, int] = {}
    for (k, area, _), points in zip(usable, outlines, strict=True):
        if world:
            points = np.asarray(offset) + np.asarray(scale) * points
        signed = _signed_area(points)
        outline_area = abs(signed)
        hole = bool(depth[k] % 2)
        what = "hole" if hole else "contour"
        if resampled:
            points = _clean(resample_contour(points, num_points=num_points, spacing=spacing))
        if points.shape[0] < 3:
            if spacing is not None:
                hint = (
                    f"spacing {_fmt(spacing)} is too coarse for it: use a smaller --spacing "
                    "or raise --min-area to drop it"
                )
            else:
                hint = "raise --min-area to drop it"
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} has {points.shape[0]} point(s) "
                f"after filtering, fewer than 3: {hint}",
            )
            continue
        if resampled:
            signed = _signed_area(points)
        # Resampling to few points, or smoothing a tiny mask outline, can leave no
        # area or turn the outline the other way: such a contour is not returned.
        if not (math.isfinite(signed) and abs(signed) > 1e-9 * outline_area and outline_area > 0):
            problem = "no area left"
        elif (signed < 0) != hole:
            problem = "it turns the other way: too few points for its shape"
        else:
            problem = ""
        if problem:
            skip(
                hole,
                area,
                f"{what} of area {_fmt(area)} in {name} is degenerate after "
                f"{'resampling' if resampled else 'smoothing'} ({problem}): raise --min-area "
                "to drop it, or "
                + ("resample to more points" if resampled else "lower --mask-smoothing"),
            )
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
    fresh = skipped[skipped_count:]
    if fresh:
        logger.warning(
            "skipped %d contour(s) of %s; the first: %s", len(fresh), name, fresh[0].reason
        )
    if not result:
        first = skipped[0].reason if skipped else "no contour"
        more = f" (and {len(skipped) - 1} more)" if len(skipped) > 1 else ""
        raise ExtractionError(
            f"no usable contour in {name}: {len(skipped)} found, none usable; the first: "
            f"{first}{more}. Try another --level (or none, for Otsu's threshold), --invert for "
            "dark objects on a light background, or a smaller --min-area or --spacing"
        )
    return ExtractionResult(
        contours=tuple(result),
        skipped=tuple(skipped),
        min_area=float(min_area),
        dropped=dropped,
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


class VolumeHeader(NamedTuple):
    """What a volume file's header says, read without its voxels.

    Attributes
    ----------
    shape : (int, int, int)
        ``(nz, ny, nx)`` of one frame, in :class:`Volume`'s ``[z, y, x]`` order
        (a file with fewer than three axes has 1 for the missing ones).
    frames : int
        Samples along a fourth axis (NIfTI time points, a 4-D MetaImage's last
        axis); 1 for a 3-D volume.
    components : int
        Values per voxel (1 for a scalar volume).
    format : str
        ``"NIfTI"``, ``"MetaImage"``, ``"VTK XML image"``, ``"DICOM"`` or ``"npy"``.
    """

    shape: tuple[int, int, int]
    frames: int = 1
    components: int = 1
    format: str = ""

    @property
    def voxels(self) -> int:
        """Values in one frame: ``nz * ny * nx * components``."""
        nz, ny, nx = self.shape
        return int(nz) * int(ny) * int(nx) * int(self.components)


def _volume_kind(name: str) -> str | None:
    lower = name.lower()
    if os.path.isdir(name):
        return "dicom"
    for suffix in VOLUME_SUFFIXES:
        if lower.endswith(suffix):
            return suffix
    return None


def _image_data_to_array(data: Any, name: str, *, copy: bool = True) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    scalars = data.GetPointData().GetScalars()
    if scalars is None and data.GetPointData().GetNumberOfArrays() > 0:
        scalars = data.GetPointData().GetArray(0)
    if scalars is None:
        raise ImageFileError(f"{name!r} holds no point-data array to slice")
    if scalars.GetNumberOfComponents() != 1:
        raise _not_scalar(name, scalars.GetNumberOfComponents())
    nx, ny, nz = data.GetDimensions()
    array = vtk_to_numpy(scalars).reshape(nz, ny, nx)
    return array.copy() if copy else array


def _not_scalar(name: str, components: int) -> ImageFileError:
    return ImageFileError(
        f"{name!r} has {components} values per voxel (a vector, colour or 4-D volume): only "
        "scalar 3-D volumes can be sliced"
    )


def _not_3d(name: str, dims: tuple[int, int, int]) -> ImageFileError:
    return ImageFileError(
        f"{name!r} is not a 3-D volume (dimensions x, y, z = {dims[0]}, {dims[1]}, {dims[2]}): "
        "volumes need at least 2 samples along each axis; read a 2-D picture as an image"
    )


def _npy_volume_header(name: str, size: int) -> VolumeHeader:
    fmt = np.lib.format
    try:
        with open(name, "rb") as stream:
            version = fmt.read_magic(stream)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(stream)
            elif version == (2, 0):
                shape, fortran, dtype = fmt.read_array_header_2_0(stream)
            else:
                shape, fortran, dtype = fmt._read_array_header(stream, version)
            offset = stream.tell()
    except Exception as exc:  # noqa: BLE001 - a damaged header raises many kinds
        raise ImageFileError(f"cannot read {name!r} as a .npy array: {exc}") from None
    if dtype.hasobject:
        raise ImageFileError(
            f"{name!r} holds Python objects (dtype {dtype}), not numbers: save a numeric array"
        )
    if len(shape) != 3:
        raise ImageFileError(
            f"{name!r} holds an array of shape {tuple(shape)}, not a 3-D [z, y, x] volume"
        )
    needed = offset + math.prod(int(v) for v in shape) * dtype.itemsize
    if needed > size:
        raise ImageFileError(
            f"{name!r} is truncated: its header describes {shape} values of {dtype} "
            f"({needed:,} bytes), the file has {size:,}"
        )
    return VolumeHeader(tuple(int(v) for v in shape), 1, 1, "npy")  # type: ignore[arg-type]


def _meta_fields(name: str) -> dict[str, str]:
    """The ``key = value`` lines of a MetaImage header, up to ``ElementDataFile``."""
    fields: dict[str, str] = {}
    with open(name, "rb") as stream:
        text = stream.read(65536)
    for raw in text.split(b"\n"):
        key, sep, value = raw.partition(b"=")
        if not sep:
            continue
        key_text = key.strip().decode("latin-1")
        fields[key_text] = value.strip().decode("latin-1")
        if key_text == "ElementDataFile":
            break
    return fields


def _check_meta_data_files(name: str, fields: Mapping[str, str]) -> None:
    """Check the separate data file of a ``.mhd`` header like any input file."""
    data = fields.get("ElementDataFile", "").strip()
    if not data or data.upper() in ("LOCAL", "LIST") or " " in data or "%" in data:
        return
    folder = os.path.dirname(name)
    path = data if os.path.isabs(data) or not folder else os.path.join(folder, data)
    check_input_file(path, error=ImageFileError, what="MetaImage data file")


def _vtk_reader(name: str, kind: str) -> tuple[Any, _VtkErrors, VolumeHeader]:
    """A VTK reader of ``name`` with its header read (``UpdateInformation``), no voxels."""
    from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSetAttributes
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
    from vtkmodules.vtkIOImage import vtkMetaImageReader, vtkNIFTIImageReader
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader

    frames = 1
    if kind in (".mha", ".mhd"):
        fields = _meta_fields(name)
        try:
            ndims = int(fields.get("NDims", "3"))
            sizes = [int(v) for v in fields.get("DimSize", "").split()]
        except ValueError:
            raise ImageFileError(
                f"{name!r} is not a MetaImage volume VTK can read: its NDims or DimSize is not "
                "a list of integers"
            ) from None
        if ndims > 3 and len(sizes) >= 4:
            frames = math.prod(sizes[3:])
            if frames > 1:
                raise _many_frames(name, "MetaImage", (sizes[0], sizes[1], sizes[2]), frames)
        _check_meta_data_files(name, fields)
    reader = {
        ".vti": vtkXMLImageDataReader,
        ".mha": vtkMetaImageReader,
        ".mhd": vtkMetaImageReader,
    }.get(kind, vtkNIFTIImageReader)()
    errors = _VtkErrors(reader)
    if not reader.CanReadFile(name):
        raise ImageFileError(
            f"{name!r} is not a {kind} volume VTK can read ({reader.GetClassName()}): "
            "check the file and its suffix"
        )
    errors.messages.clear()
    reader.SetFileName(name)
    reader.UpdateInformation()
    if errors.messages:
        raise ImageFileError(f"cannot read volume {name!r}: {'; '.join(errors.messages)}")
    information = reader.GetOutputInformation(0)
    extent = information.Get(vtkStreamingDemandDrivenPipeline.WHOLE_EXTENT())
    if extent is None:
        raise ImageFileError(f"cannot read volume {name!r}: its header gives no extent")
    nx, ny, nz = (int(extent[2 * i + 1]) - int(extent[2 * i]) + 1 for i in range(3))
    field = vtkDataObject.GetActiveFieldInformation(
        information, vtkDataObject.FIELD_ASSOCIATION_POINTS, vtkDataSetAttributes.SCALARS
    )
    components = 1
    if field is not None and field.Has(vtkDataObject.FIELD_NUMBER_OF_COMPONENTS()):
        components = int(field.Get(vtkDataObject.FIELD_NUMBER_OF_COMPONENTS()))
    elif hasattr(reader, "GetNumberOfScalarComponents"):
        components = int(reader.GetNumberOfScalarComponents())
    fmt = {".vti": "VTK XML image", ".mha": "MetaImage", ".mhd": "MetaImage"}.get(kind, "NIfTI")
    if fmt == "NIfTI":
        frames = max(1, int(reader.GetTimeDimension()))
    return reader, errors, VolumeHeader((nz, ny, nx), frames, max(components, 1), fmt)


def _many_frames(name: str, fmt: str, dims: tuple[int, int, int], frames: int) -> ImageFileError:
    if fmt == "NIfTI":
        how = (
            "save the frame you want as its own 3-D file (for example FSL's "
            "fslroi IN OUT K 1 for frame K, or in Python with nibabel: "
            "nib.save(nib.load(path).slicer[..., K], 'frameK.nii.gz'))"
        )
    else:
        how = (
            "save the frame you want as its own 3-D file (for example in Python with "
            "SimpleITK: sitk.WriteImage(sitk.ReadImage(path)[:, :, :, K], 'frameK.mha'))"
        )
    return ImageFileError(
        f"{name!r} is a 4-D {fmt} volume: {frames} frames (0..{frames - 1}) of x, y, z = "
        f"{dims[0]}, {dims[1]}, {dims[2]}; only 3-D volumes are read (a reader would silently "
        f"take frame 0): {how}"
    )


def _dicom_information(name: str) -> list[tuple[str, tuple[int, int, int]]]:
    """``(path, (nx, ny, nz))`` of every file of a folder that VTK reads as DICOM."""
    from vtkmodules.vtkIOImage import vtkDICOMImageReader

    found = []
    for entry in sorted(os.listdir(name)):
        path = os.path.join(name, entry)
        if not os.path.isfile(path):
            continue
        check_input_file(path, error=ImageFileError, what="DICOM file")
        reader = vtkDICOMImageReader()
        errors = _VtkErrors(reader)
        if not reader.CanReadFile(path):
            continue
        errors.messages.clear()
        reader.SetFileName(path)
        reader.UpdateInformation()
        if errors.messages:
            raise ImageFileError(f"cannot read DICOM file {path!r}: {'; '.join(errors.messages)}")
        e = reader.GetDataExtent()
        found.append((path, (e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1)))
    if not found:
        raise ImageFileError(
            f"no DICOM image found in folder {name!r}: pass the folder that holds one "
            "series of DICOM slices"
        )
    return found


def read_volume_header(path: str | os.PathLike[str]) -> VolumeHeader:
    """Shape, frames and values per voxel of a volume file, from its header only.

    Parameters
    ----------
    path : str or path-like
        A ``.vti``, ``.mha``/``.mhd``, ``.nii``/``.nii.gz`` or ``.npy`` file, or a
        folder of DICOM slices.  Checked first with
        :func:`abff_vtk.files.check_input_file` (a FIFO or a device is refused,
        never opened); the data file a ``.mhd`` header names is checked too.

    Returns
    -------
    VolumeHeader
        ``shape`` ``(nz, ny, nx)``, ``frames``, ``components``, ``format``.  No
        voxel is read, so this is cheap however large the volume claims to be
        (for a DICOM folder every file's header is read).

    Raises
    ------
    ImageFileError
        A missing, unreadable or damaged file; a ``.npy`` file that does not hold
        a 3-D numeric array or is shorter than its header says; a 4-D MetaImage.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from abff_vtk.extract import read_volume_header
    >>> path = os.path.join(tempfile.mkdtemp(), "scan.npy")
    >>> np.save(path, np.zeros((4, 5, 6), np.int16))
    >>> header = read_volume_header(path)
    >>> header.shape, header.frames, header.voxels
    ((4, 5, 6), 1, 120)
    """
    name = _file_name(path, "volume")
    info = check_input_file(name, error=ImageFileError, what="volume file", allow_folder=True)
    if name.lower().endswith(".npy") and not os.path.isdir(name):
        return _npy_volume_header(name, info.st_size)
    kind = _volume_kind(name)
    if kind is None:
        raise ImageFileError(
            f"{name!r} is not a volume file: use .vti, .mha, .mhd, .nii, .nii.gz, .npy or a "
            "folder of DICOM slices"
        )
    if kind == "dicom":
        found = _dicom_information(name)
        nx, ny, _ = found[0][1]
        nz = sum(dims[2] for _, dims in found)
        return VolumeHeader((nz, ny, nx), 1, 1, "DICOM")
    return _vtk_reader(name, kind)[2]


def _check_volume_header(name: str, header: VolumeHeader, limit: int) -> None:
    nz, ny, nx = header.shape
    if header.frames > 1:
        raise _many_frames(name, header.format, (nx, ny, nz), header.frames)
    if header.components > 1:
        raise _not_scalar(name, header.components)
    if header.voxels > limit:
        raise ImageFileError(
            f"{name!r} holds x, y, z = {nx} x {ny} x {nz} = {header.voxels:,} voxels (from its "
            f"header), more than the limit of {limit:,}: crop or downsample the volume, or "
            "raise max_voxels"
        )
    if min(header.shape) < 2:
        raise _not_3d(name, (nx, ny, nz))


def _read_vtk_file(name: str, kind: str, limit: int) -> Volume:
    reader, errors, header = _vtk_reader(name, kind)
    _check_volume_header(name, header, limit)
    reader.Update()
    data = reader.GetOutput()
    if errors.messages or data is None or data.GetNumberOfPoints() == 0:
        detail = "; ".join(errors.messages) or "no data"
        raise ImageFileError(f"cannot read volume {name!r}: {detail}")
    dims = data.GetDimensions()
    if min(dims) < 2:
        raise _not_3d(name, dims)
    array = _image_data_to_array(data, name, copy=False)  # Volume copies it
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


def _read_dicom_folder(name: str, limit: int) -> Volume:
    from vtkmodules.vtkIOImage import vtkDICOMImageReader

    # Each file is read on its own: vtkDICOMImageReader's directory mode gives
    # neither the slice positions nor its slice order, and it leaves the origin
    # at zero.  Slices are then ordered by their position along the normal.
    # The headers are read first, so that too many voxels are refused unread.
    found = _dicom_information(name)
    total = sum(math.prod(dims) for _, dims in found)
    if total > limit:
        nx, ny, _ = found[0][1]
        raise ImageFileError(
            f"DICOM folder {name!r} holds {len(found)} slices of {nx} x {ny} = {total:,} voxels "
            f"(from their headers), more than the limit of {limit:,}: keep fewer slices, or "
            "raise max_voxels"
        )
    slices = []
    for path, _dims in found:
        reader = vtkDICOMImageReader()
        errors = _VtkErrors(reader)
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
    max_voxels: int = MAX_VOXELS,
) -> Volume:
    """Read a 3-D volume from an array, a VTK-readable file or a DICOM folder.

    Parameters
    ----------
    source : array_like, path or Volume
        A ``[z, y, x]`` array; a ``.vti`` (``vtkXMLImageDataReader``),
        ``.mha``/``.mhd`` (``vtkMetaImageReader``) or ``.nii``/``.nii.gz``
        (``vtkNIFTIImageReader``) file; a ``.npy`` file holding a 3-D array
        (unit spacing, zero origin); or a folder of DICOM slices
        (``vtkDICOMImageReader``).
    spacing, origin : (float, float, float), optional
        Only for arrays: ``(sx, sy, sz)`` and ``(ox, oy, oz)``; files carry
        their own.
    max_voxels : int
        Files: refuse volumes of more voxels (times values per voxel) than
        this, from the header (see :func:`read_volume_header`) before any voxel
        is read.  Default :data:`MAX_VOXELS`.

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
        A missing or unreadable file, a FIFO or a device, a folder without
        DICOM images, a file that is not a 3-D scalar volume (2-D, 4-D with
        several frames, several values per voxel), more than ``max_voxels``.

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
        name = _file_name(source, "volume")
        limit = _limit(max_voxels, "max_voxels")
        if spacing is not None or origin is not None:
            raise InputError(
                f"volume file {name!r} carries its own spacing and origin: drop them "
                "(or load the array yourself and pass it with spacing and origin)"
            )
        info = check_input_file(name, error=ImageFileError, what="volume", allow_folder=True)
        if name.lower().endswith(".npy") and not os.path.isdir(name):
            header = _npy_volume_header(name, info.st_size)
            _check_volume_header(name, header, limit)
            try:
                array = np.load(name, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise ImageFileError(f"cannot read {name!r} as a .npy array: {exc}") from None
            return Volume(array, source=repr(name))
        kind = _volume_kind(name)
        if kind is None:
            raise ImageFileError(
                f"{name!r} is not a volume file: use .vti, .mha, .mhd, .nii, .nii.gz, .npy or a "
                "folder of DICOM slices"
            )
        if kind == "dicom":
            return _read_dicom_folder(name, limit)
        return _read_vtk_file(name, kind, limit)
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
    max_pixels: int = MAX_PIXELS,
    max_voxels: int = MAX_VOXELS,
    **options: Any,
) -> ExtractionResult:
    """Extract contours from an image file or from one slice of a volume file.

    Parameters
    ----------
    path : str or path-like
        An image (see :data:`IMAGE_SUFFIXES`), a volume file (``.vti``,
        ``.mha``, ``.mhd``, ``.nii``, ``.nii.gz``) or a folder of DICOM slices.
        FIFOs, devices and files larger than
        :data:`abff_vtk.files.MAX_INPUT_BYTES` are refused before reading.
    slice : str or (str, int), optional
        For volumes, required: ``"AXIS:INDEX"`` such as ``"z:31"``.
    max_pixels : int
        Refuse pictures (images, or the chosen slice of a volume) of more
        pixels than this, from the header when it can be read without decoding
        (see :func:`image_header_shape`).  Default :data:`MAX_PIXELS`.
    max_voxels : int
        Refuse volumes of more voxels than this, from the header (see
        :func:`read_volume_header`).  Default :data:`MAX_VOXELS`.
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
    pixel_limit = _limit(max_pixels, "max_pixels")
    voxel_limit = _limit(max_voxels, "max_voxels")
    name = _file_name(path, "input")
    check_input_file(name, error=ImageFileError, what="input file", allow_folder=True)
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
        if kind != "dicom":  # a DICOM folder's headers are read by read_volume
            header = read_volume_header(name)
            _check_volume_header(name, header, voxel_limit)
            _check_slice_pixels(name, header.shape, axis, pixel_limit, " (from its header)")
        volume = read_volume(name, max_voxels=voxel_limit)
        _check_slice_pixels(name, volume.shape, axis, pixel_limit, "")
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
    image = read_image(name, max_pixels=pixel_limit)
    return extract_contours(image, source=repr(name), **options)


def _check_slice_pixels(
    name: str, shape: tuple[int, ...], axis: str, limit: int, when: str
) -> None:
    nz, ny, nx = shape
    rows, cols = {"z": (ny, nx), "y": (nz, nx), "x": (nz, ny)}[axis]
    if rows * cols > limit:
        raise too_many_pixels(rows, cols, f"a {axis} slice of {name!r}", limit, when)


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


def _num_points_arg(text: str) -> int:
    try:
        return _check_num_points(int(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"expected an integer from 3 to {MAX_NUM_POINTS}, got {text!r}"
        ) from None


def _resample_spacing_arg(text: str) -> float:
    try:
        return _check_spacing(float(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"expected a positive finite number, got {text!r}"
        ) from None


def _mask_smoothing_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_MASK_SMOOTHING:
        raise argparse.ArgumentTypeError(
            f"expected an integer from 0 to {MAX_MASK_SMOOTHING} (passes), got {text!r}"
        )
    return value


def _min_area_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _level_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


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
        type=_level_arg,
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
        type=_min_area_arg,
        default=None,
        help="drop contours enclosing less area (pixels^2, or world units^2); default: the "
        f"larger of {DEFAULT_MIN_AREA_PIXELS:g} px^2 and {DEFAULT_MIN_AREA_FRACTION:g} of the "
        "largest contour's area; 0 keeps every contour",
    )
    group.add_argument("--no-holes", action="store_true", help="drop the boundaries of holes")
    sampling = group.add_mutually_exclusive_group()
    sampling.add_argument(
        "--num-points",
        type=_num_points_arg,
        default=None,
        help=f"resample each contour to N points (uniform in arc length; 3..{MAX_NUM_POINTS})",
    )
    sampling.add_argument(
        "--spacing",
        type=_resample_spacing_arg,
        default=None,
        help=f"resample each contour to points this far apart (at most {MAX_NUM_POINTS} points)",
    )
    group.add_argument(
        "--mask-smoothing",
        type=_mask_smoothing_arg,
        default=20,
        help=f"Taubin smoothing passes for binary-mask staircases (0: none; at most "
        f"{MAX_MASK_SMOOTHING})",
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
        "min_area": None if values.get("min_area") is None else float(values["min_area"]),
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
    with atomic_path(name) as temporary:  # failures become OutputFileError
        with open(temporary, "w", encoding="ascii", newline="") as stream:
            stream.write("x,y\n")
            # repr: the shortest text that reads back to the same double
            stream.writelines(f"{float(x)!r},{float(y)!r}\n" for x, y in array)
