"""The result objects of a fit: the curve and its report."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from ..measures import BranchReport, GeometricError
from ..spline import ImplicitBSpline
from .calibration import RoundReport
from .strategy import Strategy

if TYPE_CHECKING:  # VTK and PyVista load on first use only
    import pyvista

    from .._types import PointsLike, ResolutionLike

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
    gradient_spread : tuple of float or None
        The 5th percentile, median and 95th percentile of ``|grad f|`` at the
        raw points (when measured).  A signed distance has 1 everywhere: DFF
        and AF come close; ABFF's calibration moves only the zero set, so its
        ``f`` is scaled to a median of 1 but spreads, and its values away from
        the curve are not distances (see the method's documentation; for
        distances use :func:`abff_vtk.measures.footpoints`).
    calibration_points : int or None
        How many points the calibration used (ABFF only): all of them, or
        above :data:`~abff_vtk.fitting.fixed.THIN_ABOVE` points a thinned set
        (:func:`~abff_vtk.fitting.fixed.calibration_points`).  ``error`` and
        ``branches`` are always measured on all points.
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
    gradient_spread: tuple[float, float, float] | None = None
    calibration_points: int | None = None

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

    @property
    def seconds(self) -> float:
        """Seconds the fit took: the total of :attr:`timings` (the stages of the fit returned;
        the earlier tries of a size search are not in them)."""
        from .._display import seconds

        return seconds(self.timings)

    def _summary(self) -> str:
        """``method=..., order=..., size=..., G=..., rms=..., branches=...``: the repr's fields."""
        from .._display import number

        m, n = self.size
        parts = [f"method={self.method!r}", f"order={self.order}", f"size=({m}, {n})"]
        if self.error is not None:
            parts += [f"G={number(self.error.G)}", f"rms={number(self.error.rms)}"]
        b = self.branches
        if b is not None:
            parts += [
                f"branches={b.count}",
                f"additional={b.additional}",
                f"certified={b.certified}",
            ]
        return ", ".join(parts)

    def __repr__(self) -> str:
        rounds = f", rounds={len(self.rounds)}" if self.rounds else ""
        notes = f", notes={len(self.notes)}" if self.notes else ""
        return f"FitReport({self._summary()}{rounds}{notes}, seconds={self.seconds:.3g})"

    def _html_rows(self) -> list[tuple[str, str]]:
        from .._display import branch_text, number

        m, n = self.size
        rows = [("method", self.method), ("order", self.order), ("grid (m x n)", f"{m} x {n}")]
        if self.strategy is not None:
            rows.append(("strategy", self.strategy.name or "custom"))
        e = self.error
        rows += [
            ("G (mean squared distance)", number(None if e is None else e.G)),
            ("RMS distance", number(None if e is None else e.rms)),
            ("largest distance", number(None if e is None else e.max)),
            ("branches", branch_text(self.branches)),
            ("certified", "n/a" if self.branches is None else self.branches.certified),
        ]
        if self.gradient_spread is not None:
            lo, mid, hi = (number(v) for v in self.gradient_spread)
            rows.append(("|grad f| at the points (5 %, median, 95 %)", f"{lo}, {mid}, {hi}"))
        if self.calibration_points is not None and self.error is not None:
            total = len(self.error.distances)
            if self.calibration_points < total:
                rows.append(("calibrated on", f"{self.calibration_points} of {total} points"))
        if self.rounds:
            rows.append(("calibration rounds", f"{len(self.rounds)} ({self.stop_reason})"))
        if len(self.sizes_tried) > 1:
            rows.append(("sizes tried", ", ".join(f"{a}x{b}" for a, b in self.sizes_tried)))
        rows.append(("time", f"{self.seconds:.3g} s"))
        rows += [("note", note) for note in self.notes]
        return rows

    def _repr_html_(self) -> str:
        from .._display import table

        return table("FitReport", self._html_rows())


@dataclass(frozen=True)
class FitResult:
    """A fitted curve (in the input's coordinates) and its :class:`FitReport`.

    Its ``repr`` is one line (method, grid, G, RMS, branches, time); in a
    notebook it shows as a table with a small picture of the curve.

    Examples
    --------
    >>> import abff_vtk
    >>> result = abff_vtk.fit(abff_vtk.load_shape("cncv1").points, size=13,
    ...                       options=abff_vtk.ABFFOptions(strategy="fast"))
    >>> repr(result)  # doctest: +ELLIPSIS
    "FitResult(method='abff', order=3, size=(13, 13), G=..., rms=..., branches=1, additional=0, certified=True, seconds=...)"
    >>> "RMS distance" in result._repr_html_()
    True
    """

    curve: ImplicitBSpline
    report: FitReport

    def __iter__(self):  # allows ``curve, report = fit(...)``
        yield self.curve
        yield self.report

    def __repr__(self) -> str:
        return f"FitResult({self.report._summary()}, seconds={self.report.seconds:.3g})"

    def to_polydata(self, resolution: ResolutionLike | None = None) -> pyvista.PolyData:
        """The curve's zero set as PyVista polylines, labelled by this fit's branch report.

        :meth:`ImplicitBSpline.to_polydata` with ``branches=report.branches``.
        """
        return self.curve.to_polydata(resolution, branches=self.report.branches)

    def plot(self, points: PointsLike | None = None, **kwargs: Any) -> Any:
        """Show the fit with PyVista, as ``mesh.plot()`` does (see :meth:`ImplicitBSpline.plot`):
        its branches labelled by the report, its numbers in the title."""
        from ..interop.plots import _show_fit

        return _show_fit(self, points, **kwargs)

    def _repr_html_(self) -> str:
        """A table of the fit (grid, G, RMS, branches, certified, time) and a small picture."""
        from .._display import table

        rows = self.report._html_rows()
        rows.insert(3, ("domain", ", ".join(f"{v:.4g}" for v in self.curve.domain)))
        return table("FitResult", rows, picture=self._thumbnail())

    def _thumbnail(self, size: int = 160) -> str | None:
        """The curve drawn by OpenCV as a PNG data URI (the branches of the report: no zero set
        to compute), or None without a branch report."""
        branches = self.report.branches
        if branches is None or not branches.components:
            return None
        from .._display import png_data_uri
        from ..interop.picture import curve_y_down, draw_fit

        picture = draw_fit(
            self.curve, branches=branches, size=size, y_down=curve_y_down(self.curve)
        )
        return png_data_uri(picture)
