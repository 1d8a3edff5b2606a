"""What the kernels are given: the point table, the probe and each round's settings.

:class:`PointTable` holds the raw points as the rounds take them (coordinates,
the basis functions non-zero at each, the coefficient -> points incidence);
:class:`SignRegions` is the calibration's topology probe, whose grid the sweep
rounds guard on; :func:`point_settings` and :func:`sweep_settings` read a
round of a strategy.  Python and NumPy only: the basis tables come from
:func:`abff_vtk.basis.local_basis`, whose last bits the fits depend on.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..._native import kernel
from ...basis import UNIFORM_BASIS, greville_abscissae, knot_spans, local_basis
from ..layout import GridLayout
from ..selection import method_code
from ..strategy import Strategy
from .bundles import (
    Greville,
    Incidence,
    Jet,
    KnotFrame,
    PointBasis,
    PointCoordinates,
    PointSettings,
    ProbeGrid,
    Sampling,
    SweepSettings,
)

#: |grad f| below this (normalised frame) is floored in residuals ``f / |grad f|``.
GRADIENT_FLOOR = 1e-2
#: Samples per knot interval of the point rounds' local topology guard.
GUARD_SAMPLES = 4
#: Gauss–Seidel sweeps of a sweep round at most, the relative model gain that stops
#: them, and their over-relaxation factor.
MAX_SWEEPS = 50
SWEEP_TOLERANCE = 1e-2
SWEEP_RELAXATION = 1.5


class PointTable:
    """The raw points as the kernels take them: coordinates, basis, incidence (CSR)."""

    def __init__(self, points: np.ndarray, layout: GridLayout):
        m, n = layout.size
        k = layout.order
        kx, ky = layout.knots_x, layout.knots_y
        hx, hy = layout.spacing
        px = np.ascontiguousarray(points[:, 0])
        py = np.ascontiguousarray(points[:, 1])
        fx0, tx = knot_spans(px, kx[0], hx, n, k)
        fy0, ty = knot_spans(py, ky[0], hy, m, k)
        self.coords = PointCoordinates(px, py, (px - kx[0]) / hx, (py - ky[0]) / hy)
        self.basis = PointBasis(
            fy0.astype(np.int64),
            fx0.astype(np.int64),
            np.ascontiguousarray(local_basis(ty, k)),
            np.ascontiguousarray(local_basis(tx, k)),
            np.ascontiguousarray(local_basis(ty, k, 1) / hy),
            np.ascontiguousarray(local_basis(tx, k, 1) / hx),
        )
        self.greville = Greville(greville_abscissae(kx, k), greville_abscissae(ky, k))
        #: where the knots are, for evaluating ``f`` off the points
        self.frame = KnotFrame(float(kx[0]), float(ky[0]), float(hx), float(hy), UNIFORM_BASIS[k])
        self.size = (m, n)

    @cached_property
    def incidence(self) -> Incidence:
        """Coefficient -> points (CSR); only point rounds need it."""
        m, n = self.size
        fy0, fx0 = self.basis.fy0, self.basis.fx0
        k = self.basis.bx.shape[1]
        npts = len(fy0)
        a = np.repeat(np.arange(k), k)
        b = np.tile(np.arange(k), k)
        j = ((fy0[:, None] + a) * n + fx0[:, None] + b).ravel()
        p = np.repeat(np.arange(npts), k * k)
        order = np.argsort(j, kind="stable")
        return Incidence(
            np.r_[0, np.cumsum(np.bincount(j, minlength=m * n))].astype(np.int64),
            p[order].astype(np.int64),
            np.tile(a, npts)[order].astype(np.int64),
            np.tile(b, npts)[order].astype(np.int64),
        )

    def jet(self, coef: np.ndarray, m: int, n: int, k: int) -> Jet:
        """``f`` and ``grad f`` at the points (compiled, one pass)."""
        jet = Jet(*(np.empty(len(self.coords.x)) for _ in range(3)))
        kernel("point_jet")(np.ascontiguousarray(coef, dtype=float).ravel(), n, k, self.basis, jet)
        return jet


class SignRegions:
    """Cheap topology probe: connected regions of f > 0 and f < 0 on a sampled grid.

    Sampled at ``PROBE_NODES`` nodes per knot interval (fewer on large grids,
    so that a side has about ``PROBE_MAX`` nodes); a change in either count
    means the zero set changed topology.  It can miss ovals smaller than the
    sampling step; the certified count after the fit catches those.
    """

    PROBE_NODES = 8
    PROBE_MAX = 200

    def __init__(self, layout: GridLayout):
        m, n = layout.size
        k = layout.order
        # at most about PROBE_MAX nodes a side: a large grid is probed more coarsely
        self.per = max(2, min(self.PROBE_NODES, self.PROBE_MAX // max(m, n)))
        #: the ``K`` basis values at the ``per + 1`` nodes of a knot interval, and
        #: the knot interval and node of every probe row and column
        self.sampling = Sampling(
            local_basis(np.linspace(0.0, 1.0, self.per + 1), k),
            *kernel("sample_rows")(m, k, self.per),
            *kernel("sample_rows")(n, k, self.per),
        )
        self.shape = (m, n)
        self.order = k

    def __call__(self, coef: np.ndarray) -> tuple[int, int]:
        m, n = self.shape
        grid = kernel("sample_grid")(
            np.ascontiguousarray(coef, dtype=float).ravel(), m, n, self.order, self.sampling
        )
        # 8-connected f > 0 against 4-connected f <= 0: the dual pair of digital
        # topology, so a curve passing between diagonal nodes does not flicker
        positive, other = kernel("grid_components")(grid)
        return int(positive), int(other)

    def grid(self) -> ProbeGrid:
        """Room for ``f`` on the probe grid and its regions, kept between sweep rounds."""
        shape = (len(self.sampling.iy), len(self.sampling.ix))
        return ProbeGrid(
            self.sampling, np.empty(shape), np.zeros(1, dtype=np.bool_), np.zeros(2, dtype=np.int64)
        )


def guard_samples(order: int) -> np.ndarray:
    """The ``K`` basis values at the samples of a knot interval of the local guard."""
    return local_basis(np.linspace(0.0, 1.0, GUARD_SAMPLES + 1), order)


def point_settings(
    strategy: Strategy, r: int, distance_residuals: bool, limit: int
) -> PointSettings:
    """Round ``r`` of ``strategy`` as a point round, at most ``limit`` steps."""
    return PointSettings(
        method_code(strategy.selection[r]),
        strategy.objective[r] == "influenced",
        distance_residuals,
        strategy.decision[r] == "modify",
        strategy.order[r] == "dynamic",
        strategy.skip == "accepted",
        float(strategy.damping),
        GRADIENT_FLOOR,
        bool(strategy.guard),
        limit,
    )


def sweep_settings(
    strategy: Strategy, r: int, distance_residuals: bool, limit: int, exact_damping: float
) -> SweepSettings:
    """Round ``r`` of ``strategy`` as a sweep round, at most ``limit`` changes.

    ``exact_damping``: of the exact model step (0: none).
    """
    return SweepSettings(
        distance_residuals,
        strategy.decision[r] == "modify",
        float(strategy.damping),
        exact_damping,
        GRADIENT_FLOOR,
        bool(strategy.guard),
        limit,
        MAX_SWEEPS,
        SWEEP_TOLERANCE,
        SWEEP_RELAXATION,
    )
