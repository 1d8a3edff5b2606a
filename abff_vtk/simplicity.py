"""Are contours simple and disjoint? An exact segment-intersection test on a tree of boxes.

Used by :func:`abff_vtk.points.as_contours` (with ``check_outline``): no contour
crosses or touches itself and no two contours cross, touch or coincide, up to
:data:`TOUCH_TOLERANCE` of the shape's size.  The segments are the leaves of a
bounding-box tree over their order, so the cost is about ``N log N`` for an
outline (bounded by a work limit for any input).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .errors import InputError

__all__ = ["TOUCH_TOLERANCE"]

#: Two segments closer than this fraction of the shape's size touch.
TOUCH_TOLERANCE = 1e-13
#: Segment pairs the crossing test may examine before it gives up.
_CROSSING_WORK_LIMIT = 20_000_000
#: Segment-box pairs handled at once by the crossing test (bounds its memory).
_CROSSING_CHUNK = 1 << 16
#: A self-crossing that closes a loop of at most this many segments is a twist (noise).
_SMALL_LOOP = 8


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


def _check_simple(
    contours: list[np.ndarray], local: list[np.ndarray], to_input: Callable[[np.ndarray], np.ndarray]
) -> None:
    """Refuse contours that cross, touch or coincide (themselves or each other).

    ``local`` are the contours in the normalised frame, where the test runs;
    ``to_input`` maps a place found there back to the input's units for the message.
    """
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
            "along each outline, or check_outline=False to skip the checks"
        ) from None
    if found is None:
        return
    a, b, kind, where, overlap = found
    x, y = to_input(where[None, :])[0]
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
