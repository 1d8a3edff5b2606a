"""The result objects of a fit: the curve and its report."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

from ..measures import BranchReport, GeometricError
from ..spline import ImplicitBSpline
from .calibration import RoundReport
from .strategy import Strategy

__all__ = ["FitReport", "FitResult"]


@dataclass(frozen=True)
class FitReport:
    """Everything a fit measured and decided.

    Attributes
    ----------
    method, order, size : the fit's settings (``size`` is ``(m, n)``).
    strategy : Strategy or None
        The calibration strategy (ABFF only).
    rounds : tuple of RoundReport
        Per calibration round: counts of accepted/discarded/modified steps and
        errors (ABFF only).
    stop_reason : str or None
        ``"converged"`` (a cycle improved less than the strategy's
        ``stop_ratio``), ``"max_rounds"``, or ``"topology"`` (rounds were rolled
        back because they would have added a branch).
    error : GeometricError or None
        Geometric error of the raw points, in input units.
    branches : BranchReport or None
        Branch count of the returned curve.
    initial_branches : int or None
        Components of the DFF start (ABFF and DFF).
    max_abs_coefficient : float
        Largest ``|c|`` of the returned curve (normalised frame).
    timings : mapping
        Seconds per stage, read-only (a ``types.MappingProxyType``; ``dict(timings)``
        for a copy).
    sizes_tried : tuple
        ``(m, n)`` sizes tried by ``size="auto"``.
    notes : tuple of str
        Warnings for the user, e.g. a grid too coarse for the shape.
    rolled_back_rounds : int
        Calibration rounds undone at the end to keep the topology (ABFF only).
    start : str or None
        What the calibration started from, e.g. ``"distance-field fit"`` or
        ``"algebraic fit (w2 = 1e-06)"`` (ABFF only, see
        :mod:`abff_vtk.fitting.starts`).
    """

    method: str
    order: int
    size: tuple[int, int]
    strategy: Strategy | None
    rounds: tuple[RoundReport, ...]
    stop_reason: str | None
    error: GeometricError | None
    branches: BranchReport | None
    initial_branches: int | None
    max_abs_coefficient: float
    timings: Mapping[str, float] = field(default_factory=dict)
    sizes_tried: tuple = ()
    notes: tuple[str, ...] = ()
    rolled_back_rounds: int = 0
    start: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))
        object.__setattr__(self, "sizes_tried", tuple(tuple(s) for s in self.sizes_tried))
        object.__setattr__(self, "notes", tuple(self.notes))

    # a mapping proxy does not pickle (nor deep-copy): its dict goes instead
    def __getstate__(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)} | {
            "timings": dict(self.timings)
        }

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))

    @property
    def has_additional_branches(self) -> bool:
        return bool(self.branches is not None and self.branches.additional > 0)


@dataclass(frozen=True)
class FitResult:
    """A fitted curve (in the input's coordinates) and its :class:`FitReport`."""

    curve: ImplicitBSpline
    report: FitReport

    def __iter__(self):  # allows ``curve, report = fit(...)``
        yield self.curve
        yield self.report
