"""Marching squares: the sub-pixel loops where a padded field crosses its level."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Marching-squares crossings stay this far (in pixels) from the pixel centres.
_EDGE_MARGIN = 1e-6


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
