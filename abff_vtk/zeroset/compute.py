"""The :func:`zero_set` driver: knot-vertex signs, then the compiled trace of the kernels.

:func:`_trace` runs the kernels of :mod:`.crossings`, :mod:`.cells` and
:mod:`.chains` in one fixed order (see :mod:`abff_vtk.zeroset` for the method
and why the result does not depend on the batching).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..basis import local_basis
from ..spline import ImplicitBSpline
from .bernstein import _constants, _level_maps
from .cells import _knot_cell_nets, _refine, _undecided_cells
from .chains import MERGE_TOLERANCE, _component_chains, _merge_touching, _pair_and_join
from .crossings import _bisect, _knot_edges, _task_points
from .result import ZeroSet

__all__ = ["MERGE_TOLERANCE", "zero_set"]


def zero_set(curve: ImplicitBSpline, *, min_level: int = 2, max_level: int = 7) -> ZeroSet:
    """Components of the zero set of ``curve`` in its domain, certified where possible.

    Parameters
    ----------
    curve : ImplicitBSpline
    min_level, max_level : int
        Each knot cell that may hold a zero is split into ``2**level`` sub-cells
        per side; a cell's level is raised from ``min_level`` while it has
        unresolved sub-cells, up to ``max_level`` (so the floor is a sub-cell of
        ``2**-max_level`` knot intervals).

    Notes
    -----
    Crossings on knot-cell edges are roots of one polynomial per edge, shared by
    the two cells whatever their levels, so cells refined to different levels
    join exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> two = lambda x, y: ((x - 0.3)**2 + y**2 - 0.04) * ((x + 0.3)**2 + y**2 - 0.04)
    >>> curve = ImplicitBSpline.from_function(two, order=4, size=(20, 20),
    ...                                       domain=(-1, 1, -1, 1))
    >>> zs = zero_set(curve)
    >>> zs.count, zs.certified
    (2, True)
    """
    k = curve.order
    coef = curve.coefficients
    ci, cj = _undecided_cells(coef, k)
    if ci.size == 0:
        return ZeroSet((), (), True, min_level, 0)
    m, n = curve.shape
    # f at the knot vertices: sparse products (K non-zeros a row), which call no
    # multithreaded BLAS (a dense product of 156 x 156 grids stalls on busy cores)
    kv = _at_knots(_at_knots(coef, k).T, k).T >= 0
    x0, _, y0, _ = curve.domain
    m0, conv = _constants(k)
    maps = _level_maps(k, min_level, max(min_level, max_level))
    xy, nodes, bounds, closed, unresolved, top_level = _trace(
        coef, ci, cj, kv, m0, conv, maps, min_level, max_level, (x0, y0), curve.spacing
    )
    if xy.shape[0] == 0:
        return ZeroSet((), (), unresolved == 0, top_level, unresolved)
    bounds = bounds.tolist()
    comps = [xy[nodes[a:b]] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    # A branch that touches a knot edge tangentially is a double root there, located
    # only to about sqrt(eps) of the spacing (1.5e-8): its two halves must merge
    # whatever the rounding, so the tolerance sits well above that.
    comps, closed = _merge_touching(comps, closed.tolist(), MERGE_TOLERANCE * max(curve.spacing))
    return ZeroSet(tuple(comps), tuple(closed), unresolved == 0, top_level, unresolved)


def _at_knots(coef: np.ndarray, order: int) -> np.ndarray:
    """The spline's 1-D values at the knots of the domain along axis 0 (uniform knots).

    Row ``v`` is ``sum_t N_t(0) coef[v + t]`` at the start of interval ``v``, the last
    row ``sum_t N_t(1) coef[v + t]`` at the end of the last one: a band of ``order``
    coefficients per knot, summed in that order.
    """
    count = coef.shape[0]
    intervals = count - order + 1
    first, last = local_basis(0.0, order), local_basis(1.0, order)
    out = np.empty((intervals + 1, *coef.shape[1:]))
    out[:intervals] = sum(first[t] * coef[t : t + intervals] for t in range(order))
    out[intervals] = sum(last[t] * coef[intervals - 1 + t] for t in range(order))
    return out


# ----------------------------------------------------------------- compiled driver
@njit(cache=True)
def _trace(coef, ci, cj, kv, m0, conv, maps, first_level, max_level, origin, spacing):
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
