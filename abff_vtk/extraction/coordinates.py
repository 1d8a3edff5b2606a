"""Pixel and world coordinates: the one place they are converted, and the checks on the map."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError

__all__ = ["pixel_to_world", "world_to_pixel"]


# World coordinates (and pixel spacings) are kept within these magnitudes, so
# that areas and perimeters stay finite and normal floating-point numbers.
_MAX_WORLD = 1e150
_MIN_SPACING = 1e-150

# A pixel must stay resolvable next to the largest world coordinate.
_MIN_RELATIVE_SPACING = 1e-10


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
    >>> from abff_vtk.extraction import pixel_to_world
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
    >>> from abff_vtk.extraction import world_to_pixel
    >>> world_to_pixel([[11.0, 6.0]], pixel_spacing=(0.5, 2.0), origin=(10.0, 0.0))
    array([[2., 3.]])
    """
    spacing = _pair(pixel_spacing, "pixel_spacing", positive=True)
    offset = _pair(origin, "origin", positive=False)
    return (_points_array(points) - np.asarray(offset)) / np.asarray(spacing)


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
