"""Does ``f`` mean signed distance? Its gradient on the outline and its values in a band.

A fitted curve is the zero set of ``f``; the README promises more: that ``f``
approximates the signed distance to the outline, in the input's units,
negative inside.  Two measures say how far that holds (:func:`field_quality`):

* the **gradient deviation** ``| |grad f(p)| - 1 |`` at every contour point
  ``p`` (a signed distance has unit gradient on the outline);
* the **relative error in a band**: at the samples ``q = p + delta n(p)``,
  ``n`` the outward normal and ``delta`` each of ``+-0.25, +-0.5, +-0.75, +-1``
  times the band's half-width, ``|f(q) - d(q)| / |d(q)|`` with ``d`` the exact
  signed distance to the closed polylines through the points
  (:mod:`abff_vtk.distance`, sign by the even-odd rule over all contours).

The second also measures the iso-lines: where ``f = c`` for a level ``|c|``
within the band, the true distance is ``c / (1 + e)`` for a relative error
``e`` of ``f`` there (``f`` scaled by 10 puts the iso-line ``f = 0.05`` at
distance 0.005: ``e = 9``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .distance import closed_segments, nearest_on_segments
from .errors import InputError
from .points import as_contours, outward_normals
from .spline import ImplicitBSpline
from .validation import check_real

__all__ = ["BAND_FRACTIONS", "FieldQuality", "field_quality", "signed_distance"]

#: Offsets of the band samples from each point, as fractions of the band (both sides).
BAND_FRACTIONS = (-1.0, -0.75, -0.5, -0.25, 0.25, 0.5, 0.75, 1.0)
#: The denominator of the relative error is at least this fraction of the band:
#: a sample that lands on (or next to) another part of the outline, where the
#: true distance is near 0, is judged by its absolute error in these units.
DISTANCE_FLOOR = 1.0 / 8.0
#: Query points x segments handled at once by the inside test (bounds its memory).
_INSIDE_CHUNK = 1 << 22


@dataclass(frozen=True)
class FieldQuality:
    """How well the values of ``f`` mean signed distance near the outline.

    Attributes
    ----------
    band : float
        Half-width of the band, in the curve's units.
    gradient_deviation : numpy.ndarray
        ``(N,)`` ``| |grad f| - 1 |`` at the contour points.
    samples : numpy.ndarray
        ``(8 N, 2)`` band samples, point by point (offsets :data:`BAND_FRACTIONS`).
    offsets : numpy.ndarray
        ``(8 N,)`` ``delta`` of each sample (positive outward).
    distance : numpy.ndarray
        ``(8 N,)`` exact signed distance ``d(q)`` of each sample (negative inside).
    values : numpy.ndarray
        ``(8 N,)`` ``f(q)``.
    relative_error : numpy.ndarray
        ``(8 N,)`` ``|f(q) - d(q)| / max(|d(q)|, band / 8)``.

    All arrays are read-only.  The summary properties are the median, 90th
    percentile and maximum of the two measures.
    """

    band: float
    gradient_deviation: np.ndarray
    samples: np.ndarray
    offsets: np.ndarray
    distance: np.ndarray
    values: np.ndarray
    relative_error: np.ndarray

    @property
    def gradient_median(self) -> float:
        return float(np.median(self.gradient_deviation))

    @property
    def gradient_p90(self) -> float:
        return float(np.percentile(self.gradient_deviation, 90))

    @property
    def gradient_max(self) -> float:
        return float(np.max(self.gradient_deviation))

    @property
    def relative_median(self) -> float:
        return float(np.median(self.relative_error))

    @property
    def relative_p90(self) -> float:
        return float(np.percentile(self.relative_error, 90))

    @property
    def relative_max(self) -> float:
        return float(np.max(self.relative_error))

    def summary(self) -> dict[str, float]:
        """The six summary numbers, keyed by property name (for JSON)."""
        names = ("gradient_median", "gradient_p90", "gradient_max",
                 "relative_median", "relative_p90", "relative_max")  # fmt: skip
        return {name: getattr(self, name) for name in names}

    def __repr__(self) -> str:
        return (
            f"FieldQuality(band={self.band:g}, points={len(self.gradient_deviation)}, "
            f"||grad f| - 1| median {self.gradient_median:.3g} p90 {self.gradient_p90:.3g} "
            f"max {self.gradient_max:.3g}, |f - d| / |d| median {self.relative_median:.3g} "
            f"p90 {self.relative_p90:.3g} max {self.relative_max:.3g})"
        )


def _crossings_odd(queries: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Even-odd inside test of points against closed polylines given as segments.

    A segment counts when it spans the query's ``y`` (half-open, so a vertex is
    counted once) and crosses the horizontal ray to the right of the query.
    """
    inside = np.zeros(len(queries), dtype=bool)
    rows = max(1, _INSIDE_CHUNK // max(len(starts), 1))
    ay, by_ = starts[None, :, 1], ends[None, :, 1]
    ax, bx = starts[None, :, 0], ends[None, :, 0]
    for first in range(0, len(queries), rows):  # chunks of queries, not single points
        qx = queries[first : first + rows, 0:1]
        qy = queries[first : first + rows, 1:2]
        straddle = (ay <= qy) != (by_ <= qy)
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = ax + (qy - ay) * (bx - ax) / (by_ - ay)
        odd = np.sum(straddle & (xcross > qx), axis=1) % 2 == 1
        inside[first : first + rows] = odd
    return inside


def signed_distance(queries: np.ndarray, contours: Sequence[np.ndarray]) -> np.ndarray:
    """Exact signed distance of points to closed polylines: negative inside (even-odd rule).

    Parameters
    ----------
    queries : numpy.ndarray
        ``(Q, 2)`` points.
    contours : sequence of numpy.ndarray
        Closed polylines (``(N, 2)`` each; the last point joins the first).

    Returns
    -------
    numpy.ndarray
        ``(Q,)``.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> signed_distance(np.array([[0.5, 0.25], [2.0, 0.5]]), [square])
    array([-0.25,  1.  ])
    """
    starts, ends = closed_segments(contours)
    distance, _, _ = nearest_on_segments(queries, starts, ends)
    return np.where(_crossings_odd(np.asarray(queries, float), starts, ends), -distance, distance)


def _contour_normals(contours: list[np.ndarray]) -> np.ndarray:
    """Unit normals pointing to where the signed distance grows (out of the region, into holes)."""
    normals = []
    for i, c in enumerate(contours):  # one test per contour: is it inside an odd number of others
        others = [o for j, o in enumerate(contours) if j != i]
        hole = bool(others) and bool(_crossings_odd(c[:1], *closed_segments(others))[0])
        normals.append(outward_normals(c, hole=hole))
    return np.concatenate(normals)


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def field_quality(curve: ImplicitBSpline, contours, band: float) -> FieldQuality:
    """Measure how well the values of ``f`` approximate the signed distance to the contours.

    Parameters
    ----------
    curve : ImplicitBSpline
        The curve, in the contours' units.
    contours : array_like or sequence of array_like
        The ``(N, 2)`` points of a closed outline, or a list of them (the
        contours of one fit, holes included), in order along each outline.
    band : float
        Half-width of the band around the outline (greater than 0, in the
        curve's units): samples go out to ``band`` on both sides.

    Returns
    -------
    FieldQuality

    Raises
    ------
    InputError
        ``curve`` is not an :class:`ImplicitBSpline`, ``band`` not a finite
        number greater than 0, or ``contours`` not valid contour points
        (wrong shape, NaN or infinite, fewer than 3 distinct points).

    Examples
    --------
    ``f = x^2 + y^2 - 1/4`` has unit gradient on the circle of radius 1/2, and
    its relative error at distance ``d`` from it is ``d``:

    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.field_quality import field_quality
    >>> f = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                   size=(9, 9), domain=(-1, 1, -1, 1))
    >>> t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    >>> quality = field_quality(f, 0.5 * np.c_[np.cos(t), np.sin(t)], band=0.1)
    >>> round(quality.gradient_max, 4), round(quality.relative_max, 2)
    (0.0, 0.1)
    >>> field_quality(f, np.c_[np.cos(t), np.sin(t)], band=0.0)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: band must be greater than 0, got 0; it is the half-width of the band around the outline, in the curve's units
    """
    if not isinstance(curve, ImplicitBSpline):
        raise InputError(f"curve must be an ImplicitBSpline, got {type(curve).__name__}")
    band = check_real(
        band, "band", minimum=0.0, exclusive_minimum=True,
        hint="; it is the half-width of the band around the outline, in the curve's units",
    )  # fmt: skip
    try:
        items = as_contours(contours, check_outline=False)
    except InputError as exc:
        raise InputError(f"contours: {exc}") from None
    points = np.concatenate(items)
    normals = _contour_normals(items)
    gradient = curve.gradient(points)
    deviation = np.abs(np.hypot(gradient[:, 0], gradient[:, 1]) - 1.0)
    offsets = np.tile(band * np.asarray(BAND_FRACTIONS), len(points))
    samples = np.repeat(points, len(BAND_FRACTIONS), axis=0)
    samples += offsets[:, None] * np.repeat(normals, len(BAND_FRACTIONS), axis=0)
    distance = signed_distance(samples, items)
    values = curve.evaluate(samples)
    relative = np.abs(values - distance) / np.maximum(np.abs(distance), DISTANCE_FLOOR * band)
    return FieldQuality(
        band=band,
        gradient_deviation=_read_only(deviation),
        samples=_read_only(samples),
        offsets=_read_only(offsets),
        distance=_read_only(distance),
        values=_read_only(values),
        relative_error=_read_only(relative),
    )
