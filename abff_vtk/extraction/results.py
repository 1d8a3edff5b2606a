"""What extraction returns: Contour, SkippedContour and ExtractionResult."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError

__all__ = ["Contour", "SkippedContour", "ExtractionResult"]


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
    >>> from abff_vtk.extraction import Contour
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
    >>> from abff_vtk.extraction import SkippedContour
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
    foreground : {"above", "below"}
        The side of ``level`` taken as the objects (``"below"``: dark objects).
    foreground_from_border : bool
        True when that side was chosen from the picture (most of the image
        border is background), not given.
    border_of : {"image", "volume"}
        Whose border chose the side and the level: the picture's, or, for a
        volume slice, the whole volume's (decided once for all its slices).
    anti_aliased : bool
        A mask drawn anti-aliased: not binary, but at least 90 % of the pixels
        at the picture's smallest or largest value (only edge pixels between).
    min_width : float
        Pixels: parts and gaps at most this wide were removed before tracing
        (see :mod:`abff_vtk.extraction.simplify`).
    notes : tuple of str
        What the caller should know, for example that most of the image border
        is foreground (the largest contour may be the picture's frame).
    field : PictureField or None
        The field that was traced, kept for
        :func:`~abff_vtk.extraction.simplify.simplify_contour` (not compared,
        not shown).

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_contours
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
    foreground: str = "above"
    foreground_from_border: bool = False
    border_of: str = "image"
    anti_aliased: bool = False
    min_width: float = 0.0
    notes: tuple[str, ...] = ()
    field: Any = dataclasses.field(default=None, repr=False, compare=False)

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
            "foreground": f"{self.foreground} level",
            "binary_mask": bool(self.binary),
            "anti_aliased_mask": bool(self.anti_aliased),
            "min_width_px": float(self.min_width),
        }
