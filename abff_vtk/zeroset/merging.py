"""Pieces of a zero set that touch at one point are one branch: merged after the trace."""

from __future__ import annotations

import numpy as np

#: Pieces of the zero set whose ends lie within this fraction of a knot interval of
#: another piece are one branch (see :func:`merge_touching`).
MERGE_TOLERANCE = 1e-6


def merge_touching(comps, closed, tol):
    """Join open components whose ends touch another component (within ``tol``).

    An exact zero of ``f`` on a vertex or along an edge can leave a crossing
    counted on one side of the vertex only, which splits a branch into pieces
    that meet at one point (or leaves a lone node there).  Pieces that touch are
    one branch.
    """
    open_ids = [i for i, c in enumerate(closed) if not c]
    if len(comps) < 2 or not open_ids:
        return comps, closed
    from scipy.spatial import cKDTree

    owner = np.concatenate([np.full(len(c), i) for i, c in enumerate(comps)])
    tree = cKDTree(np.concatenate(comps))
    parent = list(range(len(comps)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i in open_ids:
        for end in (comps[i][0], comps[i][-1]):
            for j in owner[tree.query_ball_point(end, tol)]:
                if j != i:
                    parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(comps)):
        groups.setdefault(find(i), []).append(i)
    if len(groups) == len(comps):
        return comps, closed
    merged, flags = [], []
    for members in groups.values():
        merged.append(np.concatenate([comps[i] for i in members]))
        # a piece that closes up through the touching point is a closed loop
        flags.append(
            all(closed[i] for i in members)
            if len(members) == 1
            else len(members) > 1 and _ends_meet(comps, members, tol)
        )
    return merged, flags


def _ends_meet(comps, members, tol) -> bool:
    """Whether the open ends of the pieces pair up (the joined branch is a loop)."""
    ends = np.array([e for i in members for e in (comps[i][0], comps[i][-1])])
    from scipy.spatial import cKDTree

    pairs = cKDTree(ends).query_pairs(tol)
    return len(pairs) * 2 >= len(ends)
