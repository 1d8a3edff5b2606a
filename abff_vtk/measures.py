"""Footpoints, the geometric error G of eq. (4), and branch reports.

The footpoint of a raw point ``P`` is the nearest point of the zero set of
``f``: it is seeded from the nearest chord of the zero-set polylines
(:func:`abff_vtk.zeroset.zero_set`, vertices exact zeros of ``f``) and then
refined by Newton's method on the exact conditions ``f(q) = 0`` and
``(P - q) x grad f(q) = 0`` until the step is at rounding level.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._native import kernel
from .basis import UNIFORM_BASIS
from .distance import nearest_on_segments
from .errors import InputError
from .spline import ImplicitBSpline, _as_points
from .validation import check_integer
from .zeroset import ZeroSet, zero_set

if TYPE_CHECKING:
    from ._types import PointsLike

__all__ = ["GeometricError", "BranchReport", "geometric_error", "branch_report", "footpoints"]


@dataclass(frozen=True)
class GeometricError:
    """Distances of raw points to a curve.

    Attributes
    ----------
    G : float
        Mean squared distance (eq. (4) of the paper), in squared input units.
    rms, max : float
        Root mean square and largest distance.
    distances : numpy.ndarray
        Per point.
    footpoints : numpy.ndarray
        ``(N, 2)`` nearest points on the zero set.
    unconverged : int
        Points whose Newton refinement did not settle (their distance is that of
        the projected seed, an upper bound).
    """

    G: float
    rms: float
    max: float
    distances: np.ndarray
    footpoints: np.ndarray
    unconverged: int

    def __repr__(self) -> str:
        from ._display import number

        return (
            f"GeometricError(G={number(self.G)}, rms={number(self.rms)}, max={number(self.max)}, "
            f"points={len(self.distances)}, unconverged={self.unconverged})"
        )


@dataclass(frozen=True)
class BranchReport:
    """Branches (connected components of the zero set in the domain).

    Attributes
    ----------
    count : int
        Number of components.
    expected : int
        Components the data represent (one per input contour).
    additional : int
        ``max(0, count - expected)``.
    certified : bool
        Whether the count is certified from the B-spline (see
        :mod:`abff_vtk.zeroset`), or only sampled.
    components : tuple of numpy.ndarray
        Polyline of each component.
    is_additional : tuple of bool
        Which components are additional: those with the fewest footpoints of the
        data (or, without data, the shortest).
    footpoint_counts : tuple of int
        Raw points whose footpoint lies on each component (0 without data).
    level : int
        Refinement level of the zero set the report was made from (sub-cells
        per knot interval are ``2**level``, see :class:`abff_vtk.zeroset.ZeroSet`).
    closed : tuple of bool
        Whether each component is a closed loop (else it ends on the domain's
        edge), from :attr:`abff_vtk.zeroset.ZeroSet.closed`.  A closed
        component's polyline does not repeat its first point at the end.
    branch_ids : tuple of int
        Rank of each component: main branches first, by decreasing footpoint
        support and then decreasing length, so components ``0 .. expected - 1``
        in this ranking are the main ones and ``is_additional[i]`` is
        ``branch_ids[i] >= expected``.  These are the ``"branch_id"`` labels of
        :func:`abff_vtk.interop.zero_set_lines`.

    Notes
    -----
    ``closed`` and ``branch_ids`` come last and default to empty tuples, so a
    report built positionally with the first eight fields still constructs;
    :func:`branch_report` always fills them.
    """

    count: int
    expected: int
    additional: int
    certified: bool
    components: tuple[np.ndarray, ...]
    is_additional: tuple[bool, ...]
    footpoint_counts: tuple[int, ...]
    level: int
    closed: tuple[bool, ...] = ()
    branch_ids: tuple[int, ...] = ()

    @property
    def ok(self) -> bool:
        """True when there is no additional branch and no expected one is missing."""
        return self.count == self.expected

    def __repr__(self) -> str:
        return (
            f"BranchReport(count={self.count}, expected={self.expected}, "
            f"additional={self.additional}, certified={self.certified}, level={self.level})"
        )


def _newton_footpoints(
    curve: ImplicitBSpline, pts: np.ndarray, seed: np.ndarray, iterations: int = 40
):
    """Newton's footpoints from ``seed`` (compiled: :mod:`abff_vtk._footpoint_kernel`).

    Returns the footpoints, whether each converged, and ``|f|`` and ``|grad f|`` there.
    """
    out = np.empty((len(pts), 5))
    kernel("newton_footpoints")(
        np.ascontiguousarray(curve.coefficients, dtype=float), curve.order,
        (float(curve.knots_x[0]), float(curve.knots_y[0])),
        (float(curve.spacing[0]), float(curve.spacing[1])),
        UNIFORM_BASIS[curve.order], np.ascontiguousarray(pts, dtype=float),
        np.ascontiguousarray(seed, dtype=float), iterations, out,
    )  # fmt: skip
    return out[:, :2].copy(), out[:, 2] > 0.5, out[:, 3], out[:, 4]


def _power_of_two(value: float) -> float:
    """The power of two nearest ``value`` (a scale by which division is exact)."""
    mantissa, exponent = np.frexp(value)
    return float(np.ldexp(1.0, int(exponent) - (1 if mantissa < 0.7071 else 0)))


def _scaled(curve: ImplicitBSpline, unit: float) -> ImplicitBSpline:
    """``curve`` in units of ``unit`` (a power of two, so the map is exact)."""
    hx, hy = curve.spacing
    return ImplicitBSpline._unchecked(
        curve.order, curve.knots_x / unit, curve.knots_y / unit, curve.coefficients / unit,
        (hx / unit, hy / unit),
    )  # fmt: skip


def _nearest_chords(curve: ImplicitBSpline, pts: np.ndarray, zeros: ZeroSet):
    """The nearest chord of the zero set to each point, in units of the knot spacing.

    The unit is a power of two (so the map is exact), which keeps every
    tolerance relative and no square over- or underflows, whatever the
    curve's scale.  One search serves both the footpoints (its nearest points
    seed Newton's method) and the branch report (its chords' components).

    Returns
    -------
    unit, starts, ends, distance, nearest, segment
    """
    if zeros.count == 0:
        raise InputError(
            "the curve has no zero set inside its domain, so no distance can be measured; "
            "check the fit (or the curve file)"
        )
    unit = _power_of_two(max(curve.spacing))
    starts, ends = (s / unit for s in zeros.segments())
    d0, seed, seg = nearest_on_segments(pts / unit, starts, ends)
    return unit, starts, ends, d0, seed, seg


def _footpoints_scaled(curve, pts, zeros, chords=None):
    """Footpoints and distances in units of the curve's knot spacing, and that unit.

    ``chords`` is :func:`_nearest_chords` of the same points, when known.
    """
    unit, starts, ends, d0, seed, _ = chords or _nearest_chords(curve, pts, zeros)
    local = _scaled(curve, unit)
    pts = pts / unit
    q, done, fq, gq = _newton_footpoints(local, pts, seed)
    d = np.hypot(pts[:, 0] - q[:, 0], pts[:, 1] - q[:, 1])
    # Newton converges to the footpoint on the seed's branch; accept it only if
    # it is on the curve and not further than the seed chord allows.
    chord = np.max(np.hypot(*(ends - starts).T)) if len(starts) else 0.0
    gq = np.maximum(gq, 1e-300)
    # |f| / |grad f| is a distance: at an offset its rounding is a few ulps of |q|
    reach = 1e-9 * max(local.spacing) + 64 * np.finfo(float).eps * np.max(np.abs(q), axis=1)
    good = done & (fq / gq <= reach) & (d <= d0 + chord)
    if not np.all(good):
        bad = np.flatnonzero(~good)
        proj = seed[bad].copy()
        for _ in range(30):  # project the seed onto f = 0 along the gradient
            f = local.evaluate(proj)
            g = local.gradient(proj)
            proj -= (f / np.maximum(np.sum(g * g, axis=1), 1e-300))[:, None] * g
        q[bad] = proj
        d[bad] = np.hypot(pts[bad, 0] - proj[:, 0], pts[bad, 1] - proj[:, 1])
    return q, d, good, unit


def footpoints(
    curve: ImplicitBSpline, points, *, zeros: ZeroSet | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest points of the zero set to each point, with distances.

    Parameters
    ----------
    curve : ImplicitBSpline
    points : array_like
        ``(N, 2)`` finite points (NaN, infinite or masked ones are refused).

    Returns
    -------
    foot : numpy.ndarray
        ``(N, 2)`` footpoints.
    distance : numpy.ndarray
        ``(N,)``.
    converged : numpy.ndarray of bool
    """
    pts = _as_points(points)
    zeros = zeros if zeros is not None else zero_set(curve)
    q, d, good, unit = _footpoints_scaled(curve, pts, zeros)
    return q * unit, d * unit, good


def geometric_error(
    curve: ImplicitBSpline, points: PointsLike, *, zeros: ZeroSet | None = None
) -> GeometricError:
    """Geometric error of a curve against points: eq. (4) with true footpoints.

    The distances are found in units of the curve's knot spacing and the
    results scaled back, so G does not underflow to 0 (or overflow) for tiny
    (or huge) shapes: G is a normal double for any fitted curve.

    Parameters
    ----------
    curve : ImplicitBSpline
    points : array_like
        ``(N, 2)`` points (all contours stacked), in the curve's coordinates;
        NaN, infinite or masked points are refused.

    Returns
    -------
    GeometricError

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline, geometric_error
    >>> circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 1.0, order=3,
    ...                                        size=(12, 12), domain=(-2, 2, -2, 2))
    >>> err = geometric_error(circle, [[1.5, 0.0], [0.0, 0.5]])
    >>> round(err.G, 12)  # distances 0.5 and 0.5
    0.25
    """
    pts = _as_points(points)
    zeros = zeros if zeros is not None else zero_set(curve)
    return _error_of(curve, pts, zeros)


def _error_of(curve, pts, zeros, chords=None) -> GeometricError:
    foot, d, good, unit = _footpoints_scaled(curve, pts, zeros, chords)
    mean_square = float(np.mean(d * d))
    foot, d = foot * unit, d * unit
    d.setflags(write=False)
    foot.setflags(write=False)
    return GeometricError(
        G=mean_square * unit * unit, rms=float(np.sqrt(mean_square)) * unit, max=float(np.max(d)),
        distances=d, footpoints=foot, unconverged=int(np.sum(~good)),
    )  # fmt: skip


def branch_report(
    curve: ImplicitBSpline,
    *,
    expected: int = 1,
    points: PointsLike | None = None,
    zeros: ZeroSet | None = None,
) -> BranchReport:
    """Count the branches of a curve and say which are additional.

    Parameters
    ----------
    curve : ImplicitBSpline
    expected : int
        Branches the data represent (the number of contours).
    points : array_like, optional
        Raw points; with them, a branch is "main" when it holds their footpoints.
    zeros : ZeroSet, optional
        The zero set of ``curve``, when it is already known (it is computed
        otherwise).

    Returns
    -------
    BranchReport
        Components ranked by footpoint support, then length (``branch_ids``);
        the first ``expected`` of them are the main branches.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline, branch_report
    >>> f = lambda x, y: (x**2 + y**2 - 0.25) * ((x - 0.75)**2 + (y - 0.75)**2 - 0.01)
    >>> curve = ImplicitBSpline.from_function(f, order=4, size=(17, 17), domain=(-1, 1, -1, 1))
    >>> report = branch_report(curve)
    >>> report.count, report.additional, report.certified
    (2, 1, True)
    >>> report.closed, sorted(report.branch_ids)
    ((True, True), [0, 1])
    """
    expected = check_integer(expected, "expected", minimum=0)
    zeros = zeros if zeros is not None else zero_set(curve)
    segment = None
    if points is not None and zeros.count:
        pts = _as_points(points)
        segment = _nearest_chords(curve, pts, zeros)[5]
    return _report_of(zeros, expected, segment)


def _report_of(zeros: ZeroSet, expected: int, segment=None) -> BranchReport:
    """The branch report of ``zeros``; ``segment``: the nearest chord of each data point."""
    counts = np.zeros(zeros.count, dtype=int)
    if segment is not None:
        owner = np.concatenate(
            [
                np.full(len(c) if closed else max(len(c) - 1, 1), i)
                for i, (c, closed) in enumerate(zip(zeros.components, zeros.closed, strict=True))
            ]
        )
        counts = np.bincount(owner[segment], minlength=zeros.count)
    lengths = [
        float(np.sum(np.hypot(*np.diff(c, axis=0).T))) if len(c) > 1 else 0.0
        for c in zeros.components
    ]
    rank = sorted(range(zeros.count), key=lambda i: (-counts[i], -lengths[i]))
    ids = [0] * zeros.count
    for position, component in enumerate(rank):
        ids[component] = position
    flags = tuple(ids[i] >= expected for i in range(zeros.count))
    components = tuple(_read_only(c) for c in zeros.components)
    return BranchReport(
        count=zeros.count, expected=expected, additional=max(0, zeros.count - expected),
        certified=zeros.certified, components=components, is_additional=flags,
        footpoint_counts=tuple(int(c) for c in counts), level=zeros.level,
        closed=tuple(bool(c) for c in zeros.closed), branch_ids=tuple(ids),
    )  # fmt: skip


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array`` if it is read-only already, else a read-only view of it."""
    if not array.flags.writeable:
        return array
    view = array.view()
    view.setflags(write=False)
    return view


def _measure(
    curve: ImplicitBSpline, points, *, expected: int, zeros: ZeroSet
) -> tuple[BranchReport, GeometricError | None]:
    """:func:`branch_report` and :func:`geometric_error` of the same points, with one search.

    The nearest chord of each point (:func:`_nearest_chords`) is found once
    and serves both; the error is ``None`` when the curve has no zero set.
    """
    expected = check_integer(expected, "expected", minimum=0)
    pts = _as_points(points)
    if zeros.count == 0:
        return _report_of(zeros, expected), None
    chords = _nearest_chords(curve, pts, zeros)
    return _report_of(zeros, expected, chords[5]), _error_of(curve, pts, zeros, chords)
