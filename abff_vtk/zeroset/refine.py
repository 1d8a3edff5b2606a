"""Dense points on the curve along a zero-set component: resampled, then moved onto ``f = 0``.

A component of :class:`~abff_vtk.zeroset.ZeroSet` joins exact zeros on sub-cell
edges by chords; on a coarse grid a chord can be several pixels long and miss
the curve between its ends.  :func:`refine_polyline` resamples the polyline
uniformly in arc length and moves each sample onto the curve by Newton steps
along the gradient, ``p <- p - f(p) grad f(p) / |grad f(p)|^2``; a step longer
than the polyline's longest chord (no point of a chord is further than that from
the curve), or one that does not reduce ``|f|``, is not taken, so a sample never
jumps to another branch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..spline import ImplicitBSpline

__all__ = ["refine_polyline"]

#: Newton steps per sample.
STEPS = 8


def _resample(polyline: np.ndarray, spacing: float, closed: bool) -> np.ndarray:
    ring = np.vstack([polyline, polyline[:1]]) if closed else polyline
    step = np.hypot(*np.diff(ring, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    if arc[-1] == 0.0:
        return polyline[:1].copy()
    count = max(int(np.ceil(arc[-1] / spacing)), 3 if closed else 2)
    t = np.linspace(0.0, arc[-1], count, endpoint=not closed)
    return np.column_stack([np.interp(t, arc, ring[:, 0]), np.interp(t, arc, ring[:, 1])])


def refine_polyline(
    curve: ImplicitBSpline, polyline: ArrayLike, closed: bool, spacing: float
) -> np.ndarray:
    """Points about ``spacing`` apart along ``polyline``, each moved onto the curve.

    Parameters
    ----------
    curve : ImplicitBSpline
    polyline : (M, 2) array_like
        A component of the curve's zero set (closed ones not repeated at the end).
    closed : bool
        Whether the polyline is a loop.
    spacing : float
        Arc length between samples, in the curve's units (greater than 0).

    Returns
    -------
    numpy.ndarray
        ``(P, 2)`` points; closed loops are not repeated at the end.

    Examples
    --------
    A circle of radius 0.3 on a coarse grid: its zero set's vertices lie on it,
    the chords between them do not; the refined points do.

    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline, zero_set
    >>> from abff_vtk.zeroset import refine_polyline
    >>> c = ImplicitBSpline.from_function(lambda x, y: np.hypot(x - 0.5, y - 0.5) - 0.3,
    ...                                   order=3, size=(9, 9))
    >>> (loop,) = zero_set(c).components
    >>> dense = refine_polyline(c, loop, True, 0.01)
    >>> len(dense) > 150, float(np.max(np.abs(c.evaluate(dense)))) < 1e-9
    (True, True)
    """
    polyline = np.asarray(polyline, dtype=float)
    if len(polyline) < 2:
        return polyline.copy()
    ring = np.vstack([polyline, polyline[:1]]) if closed else polyline
    reach = float(np.max(np.hypot(*np.diff(ring, axis=0).T)))
    points = _resample(polyline, float(spacing), closed)
    value = curve.evaluate(points)
    for _ in range(STEPS):
        gradient = curve.gradient(points)
        norm2 = np.einsum("ij,ij->i", gradient, gradient)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(norm2 > 0, value / norm2, 0.0)[:, None] * gradient
        length = np.hypot(step[:, 0], step[:, 1])
        trial = points - step
        trial_value = curve.evaluate(trial)
        better = (length <= reach) & (np.abs(trial_value) < np.abs(value))
        if not np.any(better):
            break
        points = np.where(better[:, None], trial, points)
        value = np.where(better, trial_value, value)
    return points
