"""``fit``: points in, implicit B-spline curve and report out."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import InputError
from ..points import PLANAR_TOLERANCE, _planar_contours
from .fixed import fit_fixed_size
from .options import (
    DEFAULT_MARGIN,
    METHODS,
    ABFFOptions,
    AFOptions,
    AutoSize,
    check_fit_options,
    fit_arguments,
    parse_size,
)
from .result import FitReport, FitResult

if TYPE_CHECKING:
    from .._types import PointsLike, SizeLike

__all__ = [
    "fit",
    "FitResult",
    "FitReport",
    "METHODS",
    "ABFFOptions",
    "AFOptions",
    "AutoSize",
    "parse_size",
    "check_fit_options",
    "fit_arguments",
]


def fit(
    points: PointsLike,
    method: str = "abff",
    *,
    order: int = 3,
    size: SizeLike = (17, 17),
    options: ABFFOptions | AFOptions | None = None,
    margin: float = DEFAULT_MARGIN,
    measure: bool = True,
    check_outline: bool = True,
    metadata: dict | None = None,
) -> FitResult:
    """Fit an algebraic B-spline curve ``f(x, y) = 0`` to closed contour points.

    Parameters
    ----------
    points : array_like or list of array_like
        ``(N, 2)`` points ordered along a closed outline, or a list of such
        contours to be fitted by one curve (an outline with holes); any units.
        ``(N, 3)`` points in a plane ``z = constant`` (a PyVista mesh's
        ``points``) are fitted in the x-y plane, with a note; the curve's
        metadata keeps the plane as ``"z"`` (where its VTK and PyVista outputs
        are put) and points whose ``z`` is not constant are refused (see
        :data:`abff_vtk.points.PLANAR_TOLERANCE`).
        Real numbers only (see :func:`abff_vtk.points.as_contours`: complex,
        text or object arrays are refused; the masked points of a masked array
        are dropped, with a note).  Each contour must be a simple closed
        outline and the contours disjoint (nested ones are holes).
    method : {"abff", "af", "dff"}
        ABFF (DFF start + topology-preserving calibration), Jüttler's AF, or
        the distance-field fit alone.
    order : {3, 4}
        B-spline order ``K``: the integer 3 or 4 (a NumPy integer will do; a
        float such as ``3.0`` is refused).
    size : int, (m, n), "MxN", AutoSize or "auto"
        Coefficient grid: ``m`` rows (y) by ``n`` columns (x), integers from
        ``2K - 1`` to 1025 each and at most 2**20 coefficients in all (AF:
        :data:`~abff_vtk.fitting.af.MAX_AF_COEFFICIENTS`).  An
        :class:`~abff_vtk.fitting.options.AutoSize` (``"auto"`` is
        ``AutoSize()``) picks the size from the shape and its tolerance (see
        :func:`abff_vtk.fitting.autosize.fit_auto`).
    options : ABFFOptions, AFOptions or None
        The settings of the method: :class:`~abff_vtk.fitting.options.ABFFOptions`
        for ``"abff"`` (strategy, seed, track_error),
        :class:`~abff_vtk.fitting.options.AFOptions` for ``"af"`` (omega1,
        omega2, normalize_sums), ``None`` for ``"dff"``.  ``None`` (the
        default) gives the method's defaults; options of another method are
        refused.
    margin : float
        Domain margin around the bounding box, as a fraction of its larger
        side, in ``(0, 1]``.
    measure : bool
        Compute the geometric error and branch report of the result.
    check_outline : bool
        Refuse point lists that do not look ordered along an outline, and
        contours that cross or touch themselves or each other.
    metadata : dict, optional
        Stored in the curve (for example the coordinate system): JSON values
        only, finite numbers (no NaN).

    Raises
    ------
    InputError
        A bad option or bad points, naming what is wrong and what to change
        (options that do not match the method name both).
    FitError
        The fit could not produce a valid curve.

    Returns
    -------
    FitResult
        ``result.curve`` (in the input's coordinates; ``f = 0`` is the curve,
        ``f < 0`` inside; only the DFF start approximates the signed distance,
        calibration keeps the sign but not the scale) and ``result.report``.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ABFFOptions, AFOptions, AutoSize, fit
    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> ellipse = np.c_[3 + 2 * np.cos(t), 1 + np.sin(t)]
    >>> result = fit(ellipse, size=(13, 13))
    >>> result.report.branches.count, result.report.error.rms < 1e-3
    (1, True)
    >>> paper = fit(ellipse, "abff", size=13, options=ABFFOptions(strategy="paper", seed=1))
    >>> paper.report.strategy.name
    'paper'
    >>> af = fit(ellipse, "af", size=13, options=AFOptions(omega2=1e-8))
    >>> af.report.method, af.report.size
    ('af', (13, 13))
    >>> auto = fit(ellipse, size=AutoSize(tolerance=1e-3))
    >>> auto.report.error.rms <= 1e-3
    True
    >>> flat = fit(np.c_[ellipse, np.full(len(ellipse), 2.5)], size=13)   # (N, 3), z constant
    >>> flat.curve.metadata["z"]
    2.5
    >>> fit(ellipse, "dff", options=ABFFOptions())
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: options ABFFOptions do not apply to method 'dff', which has no options: pass options=None
    """
    checked = check_fit_options(
        method=method, order=order, size=size, options=options, margin=margin, measure=measure,
        check_outline=check_outline, metadata=metadata,
    )  # fmt: skip
    return _fit_checked(points, checked)


def _fit_checked(points, checked: dict, sizes_tried: tuple = ()) -> FitResult:
    """:func:`fit` with its options checked (:func:`check_fit_options`' dict).

    ``sizes_tried``: the sizes a search already tried, for a fixed size that it
    chose (a fit at it then says nothing more about the size: the search did).
    """
    checked = dict(checked)
    contours, notes, z = _planar_contours(points, check_outline=checked.pop("check_outline"))
    if z is not None:
        checked["metadata"] = _with_plane(checked["metadata"], z, contours)
    size = checked.pop("size")
    if isinstance(size, AutoSize):
        from .autosize import fit_auto

        return fit_auto(contours, size=size, extra_notes=tuple(notes), **checked)
    return fit_fixed_size(
        contours, size=size, extra_notes=tuple(notes), sizes_tried=sizes_tried, **checked
    )


def _with_plane(metadata: dict | None, z: float, contours) -> dict:
    """``metadata`` with the plane ``"z"`` of ``(x, y, z)`` points; a different ``"z"`` in it is refused."""
    metadata = dict(metadata or {})
    given = metadata.get("z")
    if given is not None:
        from ..points import Frame

        allowed = PLANAR_TOLERANCE * Frame.of(contours).scale
        if (
            isinstance(given, bool)
            or not isinstance(given, (int, float))
            or abs(given - z) > allowed
        ):
            raise InputError(
                f'metadata "z" is {given!r}, but the points lie in the plane z = {z:.6g}; '
                'leave "z" out of the metadata (the fit records the points\' plane)'
            )
    metadata["z"] = float(z)
    return metadata
