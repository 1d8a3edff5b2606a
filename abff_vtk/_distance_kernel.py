"""The nearest-segment kernels (numba) behind :func:`abff_vtk.distance.nearest_on_segments`.

A bounding-box tree over runs of :data:`LEAF` consecutive segments
(:func:`build_boxes`), searched branch and bound per query
(:func:`nearest_on_boxes`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Segments per leaf box of the tree.
LEAF = 8


@njit(cache=True)
def build_boxes(starts, ends):
    """Bounding boxes of an implicit complete binary tree over consecutive segments.

    Returns the ``(2 L, 4)`` boxes (``xmin, xmax, ymin, ymax``; node 1 the root,
    nodes ``L..2L-1`` the leaves) and ``L``, the leaf count rounded up to a power of 2.
    """
    nseg = starts.shape[0]
    leaves = max(1, -(-nseg // LEAF))
    leaves_pow2 = 1
    while leaves_pow2 < leaves:
        leaves_pow2 *= 2
    boxes = np.empty((2 * leaves_pow2, 4))
    boxes[:, 0] = np.inf
    boxes[:, 1] = -np.inf
    boxes[:, 2] = np.inf
    boxes[:, 3] = -np.inf
    for i in range(nseg):
        node = leaves_pow2 + i // LEAF
        for p in (starts[i], ends[i]):
            boxes[node, 0] = min(boxes[node, 0], p[0])
            boxes[node, 1] = max(boxes[node, 1], p[0])
            boxes[node, 2] = min(boxes[node, 2], p[1])
            boxes[node, 3] = max(boxes[node, 3], p[1])
    for node in range(leaves_pow2 - 1, 0, -1):
        a, b = 2 * node, 2 * node + 1
        boxes[node, 0] = min(boxes[a, 0], boxes[b, 0])
        boxes[node, 1] = max(boxes[a, 1], boxes[b, 1])
        boxes[node, 2] = min(boxes[a, 2], boxes[b, 2])
        boxes[node, 3] = max(boxes[a, 3], boxes[b, 3])
    return boxes, leaves_pow2


@njit(cache=True, inline="always")
def _box_dist2(box, qx, qy):
    dx = max(box[0] - qx, 0.0, qx - box[1])
    dy = max(box[2] - qy, 0.0, qy - box[3])
    return dx * dx + dy * dy


@njit(cache=True, inline="always")
def _seg_dist2(ax, ay, bx, by, qx, qy):
    dx, dy = bx - ax, by - ay
    dd = dx * dx + dy * dy
    t = 0.0
    if dd > 0.0:
        t = ((qx - ax) * dx + (qy - ay) * dy) / dd
        t = min(max(t, 0.0), 1.0)
    fx, fy = ax + t * dx, ay + t * dy
    return (qx - fx) ** 2 + (qy - fy) ** 2, fx, fy


@njit(cache=True)
def nearest_on_boxes(queries, starts, ends, boxes, leaves_pow2, best, foot, seg):
    """Fill ``best``, ``foot``, ``seg``: each query's nearest point on the segments (branch and bound)."""
    nseg = starts.shape[0]
    stack = np.empty(128, dtype=np.int64)
    guess = 0
    for q in range(queries.shape[0]):
        qx, qy = queries[q, 0], queries[q, 1]
        # the previous query's segment gives a tight first bound on a grid
        bd, fx, fy = _seg_dist2(
            starts[guess, 0], starts[guess, 1], ends[guess, 0], ends[guess, 1], qx, qy
        )
        bs = guess
        top = 0
        stack[0] = 1
        top = 1
        while top > 0:
            top -= 1
            node = stack[top]
            if _box_dist2(boxes[node], qx, qy) >= bd:
                continue
            if node >= leaves_pow2:
                first = (node - leaves_pow2) * LEAF
                for i in range(first, min(first + LEAF, nseg)):
                    d2, px, py = _seg_dist2(
                        starts[i, 0], starts[i, 1], ends[i, 0], ends[i, 1], qx, qy
                    )
                    if d2 < bd:
                        bd, fx, fy, bs = d2, px, py, i
            else:
                a, b = 2 * node, 2 * node + 1
                if _box_dist2(boxes[a], qx, qy) < _box_dist2(boxes[b], qx, qy):
                    a, b = b, a
                stack[top] = a
                stack[top + 1] = b
                top += 2
        best[q] = np.sqrt(bd)
        foot[q, 0] = fx
        foot[q, 1] = fy
        seg[q] = bs
        guess = bs
