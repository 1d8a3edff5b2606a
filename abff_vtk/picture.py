"""A quick raster picture of a fit, drawn with OpenCV (no rendering window needed).

For interactive or publication pictures use :func:`abff_vtk.plotting.plot_fit`
(PyVista); this module only needs OpenCV, so the command line can always draw.
"""

from __future__ import annotations

import os

import numpy as np

from .measures import BranchReport, branch_report
from .spline import ImplicitBSpline

__all__ = ["draw_fit"]

_MAIN = (191, 95, 31)  # BGR
_EXTRA = (28, 26, 228)
_POINTS = (96, 96, 96)


def draw_fit(
    curve: ImplicitBSpline,
    points=None,
    *,
    filename: str | os.PathLike | None = None,
    size: int = 800,
    branches: BranchReport | None = None,
    y_down: bool = False,
) -> np.ndarray:
    """Draw the curve's branches (additional ones in red) and the points.

    Parameters
    ----------
    curve : ImplicitBSpline
    points : array_like, optional
        ``(N, 2)`` raw points, drawn as grey dots.
    filename : path, optional
        Write the picture as PNG.
    size : int
        Longer side of the picture in pixels.
    branches : BranchReport, optional
        Reuse a branch report instead of computing one.
    y_down : bool
        Draw with y pointing down (image coordinates); default y up.

    Returns
    -------
    numpy.ndarray
        The BGR picture.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.picture import draw_fit
    >>> c = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                   size=(9, 9), domain=(-1, 1, -1, 1))
    >>> draw_fit(c, size=200).shape
    (200, 200, 3)
    """
    import cv2

    if branches is None:
        branches = branch_report(curve, points=points)
    x0, x1, y0, y1 = curve.domain
    scale = (size - 1) / max(x1 - x0, y1 - y0)
    width = int(round((x1 - x0) * scale)) + 1
    height = int(round((y1 - y0) * scale)) + 1
    picture = np.full((height, width, 3), 255, np.uint8)

    def pix(xy):
        xy = np.asarray(xy, float)
        col = (xy[:, 0] - x0) * scale
        row = (xy[:, 1] - y0) * scale if y_down else (y1 - xy[:, 1]) * scale
        return np.round(np.c_[col, row] * 16).astype(np.int32)  # 4 fractional bits

    if points is not None:
        for p in pix(points):
            cv2.circle(picture, (int(p[0]), int(p[1])), 3 * 16, _POINTS, -1, cv2.LINE_AA, 4)
    for comp, extra in zip(branches.components, branches.is_additional, strict=True):
        if len(comp) > 1:
            cv2.polylines(picture, [pix(comp)], True, _EXTRA if extra else _MAIN, 2, cv2.LINE_AA, 4)
    if filename is not None:
        from .atomic import atomic_path
        from .errors import InputError

        with atomic_path(filename) as tmp:
            if not cv2.imwrite(tmp, picture):
                raise InputError(f"cannot write a picture to {filename!r}; use a .png name")
    return picture
