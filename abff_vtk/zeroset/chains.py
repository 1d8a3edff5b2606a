"""Components from crossings: arcs paired per sub-cell, joined and walked.

In a graph sub-cell the crossings sorted along the graph axis pair into its
arcs (:func:`_pair_and_join`); arcs sharing a crossing are one component,
walked end to end into an ordered polyline (:func:`_component_chains`).
Pieces that touch at one point are then merged (:mod:`.merging`).
"""

from __future__ import annotations

import numpy as np
from numba import njit


# --- arcs and components
@njit(cache=True)
def _pair_and_join(xy, ranges, key_axis):
    """Pair each cell's crossings along its graph axis; union-find the arcs.

    Returns the adjacency (two slots per node, -1 when unused) and a component
    label per node.
    """
    count = xy.shape[0]
    parent = np.arange(count)
    adjacency = np.full((count, 2), -1, dtype=np.int64)
    ids = np.empty(64, dtype=np.int64)
    keys = np.empty(64)
    for c in range(ranges.shape[0]):
        total = 0
        for e in range(4):
            total += max(0, ranges[c, 2 * e + 1] - ranges[c, 2 * e])
        if total < 2:
            continue
        if total > ids.size:
            ids, keys = np.empty(2 * total, dtype=np.int64), np.empty(2 * total)
        total = 0
        for e in range(4):
            for i in range(ranges[c, 2 * e], ranges[c, 2 * e + 1]):
                ids[total], keys[total] = i, xy[i, key_axis[c]]
                total += 1
        _stable_sort(keys, ids, total)
        for i in range(0, total - 1, 2):
            a, b = ids[i], ids[i + 1]
            slot = 0 if adjacency[a, 0] < 0 else 1
            adjacency[a, slot] = b
            slot = 0 if adjacency[b, 0] < 0 else 1
            adjacency[b, slot] = a
            ra, rb = a, b
            while parent[ra] != ra:
                parent[ra] = parent[parent[ra]]
                ra = parent[ra]
            while parent[rb] != rb:
                parent[rb] = parent[parent[rb]]
                rb = parent[rb]
            if ra != rb:
                parent[ra] = rb
    labels = np.empty(count, dtype=np.int64)
    for i in range(count):
        r = i
        while parent[r] != r:
            r = parent[r]
        labels[i] = r
    return adjacency, labels


@njit(cache=True, inline="always")
def _stable_sort(keys, ids, total):
    """Sort ``keys[:total]`` (and ``ids`` along) by insertion: stable, for a few items."""
    for i in range(1, total):
        key, item = keys[i], ids[i]
        j = i - 1
        while j >= 0 and keys[j] > key:
            keys[j + 1], ids[j + 1] = keys[j], ids[j]
            j -= 1
        keys[j + 1], ids[j + 1] = key, item


@njit(cache=True)
def _walk(adjacency, labels, start, seen, path):
    """Follow the chain from ``start``; returns its length in ``path``."""
    length = 0
    prev, cur = -1, start
    while True:
        seen[cur] = True
        path[length] = cur
        length += 1
        nxt = -1
        for slot in range(2):
            j = adjacency[cur, slot]
            if j >= 0 and j != prev and not seen[j]:
                nxt = j
                break
        if nxt < 0:
            return length
        prev, cur = cur, nxt


@njit(cache=True)
def _group_by_label(labels):
    """The nodes sorted by label, stably (a counting sort; labels are node indices)."""
    first = np.zeros(labels.size + 1, dtype=np.int64)
    for label in labels:
        first[label + 1] += 1
    for i in range(labels.size):
        first[i + 1] += first[i]
    order = np.empty(labels.size, dtype=np.int64)
    for i in range(labels.size):
        order[first[labels[i]]] = i
        first[labels[i]] += 1
    return order


@njit(cache=True)
def _component_chains(adjacency, labels):
    """Order the nodes of every component along its chain.

    Components come in order of their label.  Each is walked from its first
    end (from its first node if it has none: then it is a closed loop); the
    nodes off the walk (from rounding) follow.  Returns the nodes, the
    component bounds (component ``c`` is ``nodes[bounds[c]:bounds[c + 1]]``)
    and whether each component is closed.
    """
    count = labels.size
    order = _group_by_label(labels)
    seen = np.zeros(count, dtype=np.bool_)
    path = np.empty(count, dtype=np.int64)
    nodes = np.empty(count, dtype=np.int64)
    bounds = np.zeros(count + 1, dtype=np.int64)
    closed = np.empty(count, dtype=np.bool_)
    n_comp, used, a = np.int64(0), np.int64(0), np.int64(0)
    while a < count:
        b = a + 1
        while b < count and labels[order[b]] == labels[order[a]]:
            b += 1
        start = -1
        for s in range(a, b):
            if (adjacency[order[s], 0] >= 0) + (adjacency[order[s], 1] >= 0) < 2:
                start = order[s]
                break
        closed[n_comp] = start < 0
        length = _walk(adjacency, labels, order[a] if start < 0 else start, seen, path)
        for s in range(length):
            nodes[used + s] = path[s]
        used += length
        for s in range(a, b):
            if not seen[order[s]]:
                seen[order[s]] = True
                nodes[used] = order[s]
                used += 1
        n_comp += 1
        bounds[n_comp] = used
        a = b
    return nodes, bounds[: n_comp + 1], closed[:n_comp]
