"""Synthetic pictures with known boundaries, rendered here (nothing is downloaded).

Used by the tests, the examples and ``benchmarks/extraction_fits.py``: anti-aliased
grey images by exact supersampling of an inside test, binary masks, and a
signed-distance volume of a sphere.  Pixel ``[row, col]`` covers
``[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]`` (x = column, y = row, y down).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["coverage", "disc", "annulus", "flower_mask", "sphere_volume", "FLOWER"]


def coverage(
    shape: tuple[int, int],
    inside: Callable[[np.ndarray, np.ndarray], np.ndarray],
    supersample: int = 16,
) -> np.ndarray:
    """Fraction of each pixel where ``inside(x, y)`` holds (values in [0, 1]).

    Examples
    --------
    >>> img = coverage((8, 8), lambda x, y: x < 3.0)
    >>> img[0, :5].tolist()
    [1.0, 1.0, 1.0, 0.5, 0.0]
    """
    rows, cols = shape
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    y = np.arange(rows)[:, None, None, None] + offsets[None, None, :, None]
    x = np.arange(cols)[None, :, None, None] + offsets[None, None, None, :]
    return inside(x, y).mean(axis=(2, 3))


def disc(shape=(128, 128), centre=(64.37, 61.81), radius=40.3) -> np.ndarray:
    """Anti-aliased disc (grey values in [0, 1])."""
    cx, cy = centre
    return coverage(shape, lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 <= radius**2)


def annulus(shape=(128, 128), centre=(63.6, 64.2), radii=(40.3, 17.8)) -> np.ndarray:
    """Anti-aliased ring: an outline with one hole."""
    cx, cy = centre
    outer, inner = radii

    def inside(x, y):
        r2 = (x - cx) ** 2 + (y - cy) ** 2
        return (r2 <= outer**2) & (r2 >= inner**2)

    return coverage(shape, inside)


#: Flower outline r(theta) = 30 + 8 cos(5 theta) around (60.4, 59.7) (pixels).
FLOWER = dict(centre=(60.4, 59.7), base=30.0, amplitude=8.0, petals=5)


def flower_mask(shape=(120, 120)) -> np.ndarray:
    """Binary (0/255) concave silhouette: pixel centres inside the flower."""
    rows, cols = np.indices(shape, dtype=float)
    cx, cy = FLOWER["centre"]
    theta = np.arctan2(rows - cy, cols - cx)
    r = FLOWER["base"] + FLOWER["amplitude"] * np.cos(FLOWER["petals"] * theta)
    return np.where(np.hypot(cols - cx, rows - cy) <= r, 255, 0).astype(np.uint8)


def sphere_volume(
    shape=(32, 44, 52), centre=(1.5, 26.0, 21.0), radius=12.0, spacing=(0.8, 1.0, 1.25),
    origin=(-20.0, 5.0, 2.0),
) -> np.ndarray:  # fmt: skip
    """``array[z, y, x]``: radius minus the distance to the centre (world units; > 0 inside)."""
    z, y, x = np.indices(shape, dtype=float)
    wx, wy, wz = (
        origin[0] + spacing[0] * x,
        origin[1] + spacing[1] * y,
        origin[2] + spacing[2] * z,
    )
    return (
        radius - np.sqrt((wx - centre[0]) ** 2 + (wy - centre[1]) ** 2 + (wz - centre[2]) ** 2)
    ).astype(np.float32)
