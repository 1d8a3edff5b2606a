"""The :func:`zero_set` driver: knot-vertex signs, then the compiled trace of the kernels.

:func:`abff_vtk.zeroset.tracing.trace` runs the kernels of :mod:`.crossings`,
:mod:`.cells` and :mod:`.chains` in one fixed order (see :mod:`abff_vtk.zeroset`
for the method and why the result does not depend on the batching).
"""

from __future__ import annotations

import numpy as np

from .._native import kernel
from ..basis import local_basis
from ..spline import ImplicitBSpline
from .bernstein import _constants, _level_maps
from .merging import MERGE_TOLERANCE, merge_touching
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
    coef = np.ascontiguousarray(curve.coefficients)  # the trace kernel takes C order
    ci, cj = kernel("undecided_cells")(coef, k)
    if ci.size == 0:
        return ZeroSet((), (), True, min_level, 0)
    m, n = curve.shape
    # f at the knot vertices: bands of K coefficients summed along each axis, no
    # multithreaded BLAS (a dense product of 156 x 156 grids stalls on busy cores)
    kv = _at_knots(_at_knots(coef, k).T, k).T >= 0
    x0, _, y0, _ = curve.domain
    m0, conv = _constants(k)
    maps = _level_maps(k, min_level, max(min_level, max_level))
    xy, nodes, bounds, closed, unresolved, top_level = kernel("trace")(
        coef, ci, cj, kv, m0, conv, maps, min_level, max_level, (x0, y0), curve.spacing
    )
    if xy.shape[0] == 0:
        return ZeroSet((), (), unresolved == 0, top_level, unresolved)
    bounds = bounds.tolist()
    comps = [xy[nodes[a:b]] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    # A branch that touches a knot edge tangentially is a double root there, located
    # only to about sqrt(eps) of the spacing (1.5e-8): its two halves must merge
    # whatever the rounding, so the tolerance sits well above that.
    comps, closed = merge_touching(comps, closed.tolist(), MERGE_TOLERANCE * max(curve.spacing))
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
