"""Where calibration starts: the distance-field fit (the paper), or an algebraic fit.

The paper calibrates the distance-field fit (DFF).  Where that start cuts off
a sharp tip, the sign rule (a coefficient may not change sign) holds the
curve out of it for good: the coefficients that would have to change sign to
reach the tip stay at zero.  Jüttler's algebraic fit (AF) follows the points
much closer, tips included, but often has additional branches.  An AF with
the expected, certified topology is a second start; ``start="best"`` (the
default of :class:`~abff_vtk.fitting.options.ABFFOptions`) calibrates both
and keeps the one whose result lies closer to the points.

The algebraic start is the first AF, in order of rising thin-plate weight
:data:`ALGEBRAIC_START_TENSIONS`, whose zero set has as many certified
components as there are contours: more tension smooths the field away from
the points, which removes additional branches first.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from .af import algebraic_fits
from .layout import GridLayout
from .sizing import CalibrationStart, layout_zeros

__all__ = [
    "START_CHOICES",
    "ALGEBRAIC_START_TENSIONS",
    "ALGEBRAIC_START_NORMAL_WEIGHT",
    "MAX_ALGEBRAIC_START_COEFFICIENTS",
    "algebraic_start",
    "starts_of",
]

#: ``ABFFOptions.start``: calibrate the better of both starts, the distance
#: field only (the paper), or the algebraic start (the distance field when no
#: AF has the expected topology).
START_CHOICES = ("best", "distance", "algebraic")

#: Thin-plate weights ``w2`` tried for the algebraic start, in this order.
ALGEBRAIC_START_TENSIONS = (1e-6, 1e-5, 1e-4, 1e-3)

#: The normal-constraint weight ``w1`` of the algebraic start (AF's default).
ALGEBRAIC_START_NORMAL_WEIGHT = 1e-4

#: Largest grid (``m * n``) with an algebraic start: 65 x 65, the size search's cap for
#: point files.  On finer grids the distance-field start already follows the outline
#: within a fraction of a knot interval, and the second start costs more than it gives:
#: with no cap, ``benchmarks/real_images.py`` took 406 s instead of 151 s (coffee, whose
#: largest contour is fitted at 144 x 182: 106 s instead of 21 s); with this cap, 197 s.
MAX_ALGEBRAIC_START_COEFFICIENTS = 65 * 65


def algebraic_start(
    local: Sequence[np.ndarray], layout: GridLayout, *, expected: int
) -> CalibrationStart | None:
    """The first AF on ``layout`` with ``expected`` certified components, or ``None``.

    ``local`` are the contours in the normalised frame.  The AF's weights go
    up :data:`ALGEBRAIC_START_TENSIONS`; grids larger than
    :data:`MAX_ALGEBRAIC_START_COEFFICIENTS` have no algebraic start.  The result's ``seconds`` hold the time of
    the AF solves and of their zero sets, as ``"algebraic_start"``.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.fitting.layout import GridLayout
    >>> t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    >>> circle = [0.4 * np.c_[np.cos(t), np.sin(t)]]
    >>> layout = GridLayout.around(circle, order=3, size=(9, 9), margin=0.1)
    >>> start = algebraic_start(circle, layout, expected=1)
    >>> start.name, start.zeros.count
    ('algebraic fit (w2 = 1e-06)', 1)
    """
    m, n = layout.size
    if m * n > MAX_ALGEBRAIC_START_COEFFICIENTS:
        return None
    t0 = time.perf_counter()
    fits = algebraic_fits(
        local, layout, ALGEBRAIC_START_TENSIONS, omega1=ALGEBRAIC_START_NORMAL_WEIGHT
    )
    for tension, coef in fits:
        if not np.all(np.isfinite(coef)):
            continue
        coef = np.ascontiguousarray(coef)
        coef.setflags(write=False)
        zeros = layout_zeros(coef, layout)
        if zeros.count == expected and zeros.certified:
            seconds = (("algebraic_start", time.perf_counter() - t0),)
            return CalibrationStart(
                layout, coef, zeros, seconds, f"algebraic fit (w2 = {tension:g})"
            )
    return None


def starts_of(
    choice: str, local: Sequence[np.ndarray], distance: CalibrationStart
) -> tuple[CalibrationStart, ...]:
    """The starts to calibrate for ``ABFFOptions.start == choice``, best-founded first.

    ``distance`` is the distance-field start (always computed: the size search
    and the report use it).  ``"distance"`` gives it alone; ``"algebraic"``
    the algebraic start, or the distance field when there is none;
    ``"best"`` both (the distance field alone when there is no algebraic
    start).
    """
    if choice == "distance":
        return (distance,)
    algebraic = algebraic_start(local, distance.layout, expected=len(local))
    if algebraic is None:
        return (distance,)
    if choice == "algebraic":
        return (algebraic,)
    return (distance, algebraic)
