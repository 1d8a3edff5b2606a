"""Direct distance-field fitting (DFF, section 3.1 of the paper).

The signed distance field of the closed polylines is sampled on a regular grid
and fitted by least squares.  The design matrix of a tensor grid is the
Kronecker product ``A_y (x) A_x``, so the least-squares solution is
``C = A_y^+ D (A_x^+)^T``: two small one-dimensional solves, never an
``(mn) x (mn)`` system.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..basis import collocation_array, tensor_least_squares
from ..distance import min_curvature_radius, signed_distance_grid
from .layout import GridLayout

__all__ = ["FieldSampling", "field_sampling", "fit_distance_field"]

#: Field nodes per knot interval: at least 2 (the paper), at most this many.
MAX_NODES_PER_INTERVAL = 8


@dataclass(frozen=True)
class FieldSampling:
    """The nodes of the sampled distance field and the rule that chose them."""

    xs: np.ndarray
    ys: np.ndarray
    curvature_radius: float


def _axis_nodes(lo: float, hi: float, knot_spacing: float, radius: float) -> np.ndarray:
    step = min(0.5 * knot_spacing, 0.5 * radius)
    step = max(step, knot_spacing / MAX_NODES_PER_INTERVAL)
    count = int(np.ceil((hi - lo) / step - 1e-9))
    return lo + (np.arange(count) + 0.5) * (hi - lo) / count


def field_sampling(contours: Sequence[np.ndarray], layout: GridLayout) -> FieldSampling:
    """Field nodes: spacing at most half a knot interval and half the curvature radius.

    The curvature radius is estimated as the smallest circumradius of three
    consecutive raw points (:func:`abff_vtk.distance.min_curvature_radius`).  At
    sharp corners that radius goes to zero, so the spacing is floored at
    ``1/MAX_NODES_PER_INTERVAL`` of a knot interval.  Nodes sit at the centres
    of equal cells covering the domain.
    """
    radius = min_curvature_radius(contours)
    hx, hy = layout.spacing
    d = layout.domain
    return FieldSampling(
        _axis_nodes(d[0], d[1], hx, radius), _axis_nodes(d[2], d[3], hy, radius), radius
    )


def fit_distance_field(
    contours: Sequence[np.ndarray], layout: GridLayout, sampling: FieldSampling | None = None
) -> np.ndarray:
    """Least-squares coefficients of the signed distance field of ``contours``.

    Returns
    -------
    numpy.ndarray
        ``(m, n)`` coefficient grid.
    """
    sampling = sampling or field_sampling(contours, layout)
    field = signed_distance_grid(contours, sampling.xs, sampling.ys)
    ax = collocation_array(sampling.xs, layout.knots_x, layout.order)
    ay = collocation_array(sampling.ys, layout.knots_y, layout.order)
    return tensor_least_squares(ay, ax, field)
