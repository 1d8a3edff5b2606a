"""Outline shapes: cleaning, degenerate loops, Taubin smoothing of mask staircases, resampling."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from ..io.arguments import _fmt
from .coordinates import _points_array
from .marching import _EDGE_MARGIN

__all__ = ["MAX_NUM_POINTS", "MAX_MASK_SMOOTHING", "resample_contour"]


MAX_NUM_POINTS = 100_000
"""Most points a contour may be resampled to (``num_points``, or what ``spacing`` gives)."""

MAX_MASK_SMOOTHING = 500
"""Most Taubin smoothing passes (``mask_smoothing``) for binary-mask outlines."""

_TAUBIN_LAMBDA = 0.5
_TAUBIN_MU = -0.53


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
    >>> from abff_vtk.extraction import resample_contour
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
