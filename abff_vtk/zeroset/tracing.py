"""The compiled trace of a zero set (numba): crossings, refinement and components in one call."""

from __future__ import annotations

import numpy as np
from numba import njit

from .cells import _knot_cell_nets, _refine
from .chains import _component_chains, _pair_and_join
from .crossings import _bisect, _knot_edges, _task_points


@njit(cache=True)
def trace(coef, ci, cj, kv, m0, conv, maps, first_level, max_level, origin, spacing):
    """Crossings of the undecided cells ``(ci, cj)``, joined into ordered components.

    Returns the crossings ``xy``, their order along the components
    (``nodes[bounds[c]:bounds[c + 1]]`` is component ``c``), whether each
    component is closed, the unresolved sub-cell count and the last level used.
    """
    # --- knot-edge crossings, shared by the cells on both sides
    nets0 = _knot_cell_nets(coef, ci, cj, m0)
    # (np.bool_, np.int64: plain, not literal, types keep each helper to one compilation)
    h_xy, h_edges, cell_h = _knot_edges(nets0, ci, cj, kv, np.bool_(False), conv, origin, spacing)
    v_xy, v_edges, cell_v = _knot_edges(nets0, ci, cj, kv, np.bool_(True), conv, origin, spacing)
    # --- refine every undecided knot cell until resolved or at the floor
    knot = (nets0, kv, h_edges, v_edges, cell_h, cell_v)
    tasks, ranges, axis, unresolved, level = _refine(
        coef, ci, cj, knot, maps, first_level, max_level, conv, origin, spacing
    )
    xy = _task_points(h_xy, v_xy, tasks, _bisect(tasks))
    # --- arcs per sub-cell, joined into components
    adjacency, labels = _pair_and_join(xy, ranges, axis)
    nodes, bounds, closed = _component_chains(adjacency, labels)
    return xy, nodes, bounds, closed, unresolved, level
