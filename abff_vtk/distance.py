"""Exact distances to closed polylines, and their signed distance field on a grid.

The polylines are the closed contours through the ordered raw points; a
distance is to the nearest *segment* (not to the nearest raw point).  The sign
follows the even–odd rule over all contours: negative inside, positive outside,
so that the gradient of the field points outward.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._native import kernel

__all__ = [
    "closed_segments",
    "nearest_on_segments",
    "inside_grid",
    "signed_distance_grid",
    "min_curvature_radius",
]


def closed_segments(contours: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points of the segments of closed contours."""
    starts = np.concatenate([c for c in contours])
    ends = np.concatenate([np.roll(c, -1, axis=0) for c in contours])
    return starts, ends


def _point_segment(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("ij,ij->i", q - a, d) / dd
    t = np.where(dd > 0, np.clip(t, 0.0, 1.0), 0.0)
    foot = a + t[:, None] * d
    return np.linalg.norm(q - foot, axis=1), foot


def nearest_on_segments(
    queries: np.ndarray, starts: np.ndarray, ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact nearest point on a set of segments, for many query points.

    Branch and bound over a bounding-box tree of consecutive segments (compiled
    with numba): a box is opened only if it can hold a segment nearer than the
    best found so far, and the previous query's nearest segment gives the first
    bound, which is tight for neighbouring grid nodes.

    Returns
    -------
    distance : numpy.ndarray
        ``(Q,)`` distances.
    foot : numpy.ndarray
        ``(Q, 2)`` nearest points.
    segment : numpy.ndarray
        ``(Q,)`` index of the nearest segment.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[0.0, 0.0]]); b = np.array([[1.0, 0.0]])
    >>> d, foot, _ = nearest_on_segments(np.array([[0.5, 2.0], [3.0, 0.0]]), a, b)
    >>> d
    array([2., 2.])
    """
    queries = np.ascontiguousarray(queries, dtype=float)
    starts = np.ascontiguousarray(starts, dtype=float)
    ends = np.ascontiguousarray(ends, dtype=float)
    boxes, leaves_pow2 = kernel("build_boxes")(starts, ends)
    best = np.empty(len(queries))
    foot = np.empty((len(queries), 2))
    seg = np.empty(len(queries), dtype=np.int64)
    kernel("nearest_on_boxes")(queries, starts, ends, boxes, leaves_pow2, best, foot, seg)
    return best, foot, seg


def inside_grid(xs: np.ndarray, ys: np.ndarray, contours: Sequence[np.ndarray]) -> np.ndarray:
    """Even–odd inside test of every node of the grid ``xs`` x ``ys``.

    Scanline form: each segment contributes one crossing to every row it spans,
    so the cost is the number of crossings, not rows x segments.

    Returns
    -------
    numpy.ndarray of bool
        ``[len(ys), len(xs)]``.
    """
    xs = np.asarray(xs, float)
    ys = np.asarray(ys, float)
    a, b = closed_segments(contours)
    lo = np.minimum(a[:, 1], b[:, 1])
    hi = np.maximum(a[:, 1], b[:, 1])
    # rows i with lo <= ys[i] < hi (half-open, so a vertex is counted once)
    i0 = np.searchsorted(ys, lo, side="left")
    i1 = np.searchsorted(ys, hi, side="left")
    n_rows = np.maximum(i1 - i0, 0)
    seg = np.repeat(np.arange(len(a)), n_rows)
    row = np.arange(seg.size) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows) + i0[seg]
    y = ys[row]
    ay, by_ = a[seg, 1], b[seg, 1]
    xcross = a[seg, 0] + (y - ay) * (b[seg, 0] - a[seg, 0]) / (by_ - ay)
    col = np.searchsorted(xs, xcross, side="right")  # first node strictly right of crossing
    toggles = np.zeros((len(ys), len(xs) + 1), dtype=np.int64)
    np.add.at(toggles, (row, col), 1)
    return (np.cumsum(toggles[:, :-1], axis=1) % 2).astype(bool)


def signed_distance_grid(
    contours: Sequence[np.ndarray], xs: np.ndarray, ys: np.ndarray
) -> np.ndarray:
    """Signed distance from each grid node to the closed contours (negative inside).

    Returns
    -------
    numpy.ndarray
        ``[len(ys), len(xs)]``.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> signed_distance_grid([square], np.array([0.5, 2.0]), np.array([0.5]))
    array([[-0.5,  1. ]])
    """
    X, Y = np.meshgrid(xs, ys)
    a, b = closed_segments(contours)
    dist, _, _ = nearest_on_segments(np.c_[X.ravel(), Y.ravel()], a, b)
    dist = dist.reshape(X.shape)
    return np.where(inside_grid(xs, ys, contours), -dist, dist)


def min_curvature_radius(contours: Sequence[np.ndarray]) -> float:
    """Smallest circumradius of three consecutive points over all contours.

    This is the discrete (Menger) curvature radius at each point; at a sharp
    corner it is small, on a straight run infinite.
    """
    best = np.inf
    for c in contours:
        p0, p1, p2 = np.roll(c, 1, axis=0), c, np.roll(c, -1, axis=0)
        a = np.linalg.norm(p1 - p0, axis=1)
        b = np.linalg.norm(p2 - p1, axis=1)
        d = np.linalg.norm(p2 - p0, axis=1)
        cross = np.abs((p1 - p0)[:, 0] * (p2 - p0)[:, 1] - (p1 - p0)[:, 1] * (p2 - p0)[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(cross > 0, a * b * d / (2.0 * cross), np.inf)
        best = min(best, float(np.min(r)))
    return best
