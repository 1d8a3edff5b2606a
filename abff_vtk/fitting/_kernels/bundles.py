"""Named slots and bundles of the compiled kernels' arguments and results.

The kernels take these :class:`typing.NamedTuple` bundles in nopython mode
(numba types each as a tuple of its fields' types, so one bundle type is one
compiled signature); arrays in them are shared, not copied, so a kernel that
fills one changes the caller's array.  Coefficients are flattened as
``j = s * n + t`` (``s`` the y index).  ``stats`` (``int64``, one array per
round) counts what a round did, slot by slot.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Slots of ``stats``: steps attempted, accepted, discarded, modified (a
#: coefficient set to zero), points skipped, and the changes tried against
#: ``max_attempts`` (sweep rounds; a point round tries one change per attempt).
ATTEMPTED, ACCEPTED, DISCARDED, MODIFIED, SKIPPED, TRIED = range(6)

#: Name of the sweep round in a strategy's ``selection``.
SWEEP = "SWEEP"


class PointBasis(NamedTuple):
    """The ``K x K`` basis functions that are non-zero at each raw point."""

    #: ``(N,)`` int64: row ``s`` of the first coefficient of each point's influence block
    fy0: np.ndarray
    #: ``(N,)`` int64: its column ``t``
    fx0: np.ndarray
    #: ``(N, K)``: the values of the ``K`` y basis functions at each point
    by: np.ndarray
    #: ``(N, K)``: the same along x
    bx: np.ndarray
    #: ``(N, K)``: ``d/dy`` of ``by`` (divided by the knot spacing)
    dby: np.ndarray
    #: ``(N, K)``: ``d/dx`` of ``bx``
    dbx: np.ndarray


class Jet(NamedTuple):
    """``f`` and ``grad f`` at the raw points, ``(N,)`` each; rounds update it in place."""

    f: np.ndarray
    gx: np.ndarray
    gy: np.ndarray


class PointCoordinates(NamedTuple):
    """The raw points: normalised frame (``x``, ``y``) and knot units (``u``, ``v``)."""

    x: np.ndarray
    y: np.ndarray
    #: ``(x - first knot) / spacing``
    u: np.ndarray
    v: np.ndarray


class KnotFrame(NamedTuple):
    """Where the knots are: first knots, spacing, and ``UNIFORM_BASIS[K]``."""

    origin_x: float
    origin_y: float
    hx: float
    hy: float
    #: ``(K, K)``: monomial coefficients of the uniform basis on a knot interval
    monomial: np.ndarray


class Incidence(NamedTuple):
    """Coefficient -> points (CSR): points ``point[ptr[j]:ptr[j + 1]]`` feel coefficient ``j``.

    ``a``, ``b``: the coefficient's row and column in each point's influence block.
    """

    ptr: np.ndarray
    point: np.ndarray
    a: np.ndarray
    b: np.ndarray


class Greville(NamedTuple):
    """Greville abscissae of the columns (``x``) and rows (``y``) of coefficients."""

    x: np.ndarray
    y: np.ndarray


class Sampling(NamedTuple):
    """Where ``f`` is sampled for the topology, ``per`` samples per knot interval.

    ``samples`` (``(per + 1, K)``): the ``K`` basis values at the samples of one
    knot interval; ``iy``, ``ly``: knot interval and local sample of each
    sample row (y), ``ix``, ``lx``: of each sample column (x).
    """

    samples: np.ndarray
    iy: np.ndarray
    ly: np.ndarray
    ix: np.ndarray
    lx: np.ndarray


class ProbeGrid(NamedTuple):
    """``f`` on the probe grid, kept from one sweep round to the next (in and out)."""

    sampling: Sampling
    #: ``f`` at the samples, valid while ``ready[0]``
    values: np.ndarray
    #: ``(1,)`` bool
    ready: np.ndarray
    #: ``(2,)`` int64: regions of ``f > 0`` and ``f <= 0`` at the start (in), at the end (out)
    regions: np.ndarray


class Patch(NamedTuple):
    """Scratch of the local guard: ``f`` on a patch before and after a step, union-find."""

    before: np.ndarray
    after: np.ndarray
    #: int64, the union-find parents of :func:`~.topology.components`
    stack: np.ndarray
    #: int8, the signs of its runs
    label: np.ndarray


class PointSettings(NamedTuple):
    """What one point round does (one entry of each of the strategy's tuples)."""

    #: selection method code (:func:`abff_vtk.fitting.selection.method_code`)
    method: int
    #: the local objective holds every point the selection influences (else the point only)
    influenced: bool
    #: residuals ``f / max(|grad f|, floor)`` (first-order distances), else ``f``
    distance_residuals: bool
    #: a step that would flip a coefficient's sign sets it to zero (else is discarded)
    modify: bool
    #: points in the order of their current residual (else of their first)
    dynamic: bool
    #: only accepted steps mark their coefficients done for the round
    skip_accepted: bool
    damping: float
    #: ``|grad f|`` below this is floored in residuals ``f / |grad f|``
    floor: float
    #: check each step's local topology
    guard: bool
    max_attempts: int


class SweepSettings(NamedTuple):
    """What one sweep round does."""

    #: residuals ``f / max(|grad f|, floor)`` (first-order distances), else ``f``
    distance_residuals: bool
    #: a coefficient that would flip its sign is set to zero (else left as it is)
    modify: bool
    #: damping of the Gauss–Seidel sweeps
    damping: float
    #: damping of the exact model step; 0: no exact step
    exact_damping: float
    floor: float
    guard: bool
    #: coefficient changes applied at most
    max_attempts: int
    max_sweeps: int
    #: a sweep that gains less than this share of the model decrease so far stops them
    tolerance: float
    #: over-relaxation factor
    relaxation: float


class Model(NamedTuple):
    """The damped banded Gauss–Newton model: ``J^T J`` (banded), ``J^T r``, ``lambda``."""

    #: ``(m n, (2K-1)^2)``: one column per offset between overlapping supports
    normal: np.ndarray
    rhs: np.ndarray
    damping: float


class SweepOutcome(NamedTuple):
    """What a sweep round reports beside ``stats``."""

    #: projected error of the result (:func:`~.evaluation.projected_error`) when measured, else -1
    distance: float
    #: line-search scale of the step taken (0: none)
    scale: float
    #: the exact model step was taken
    exact: bool
    #: no guard sample changed sign (or nothing changed)
    quiet: bool
