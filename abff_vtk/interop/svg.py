"""The zero set of a fitted curve as a plain SVG drawing, for drawing tools (Inkscape, Illustrator...).

:func:`svg_text` and :func:`write_svg` draw every branch of the certified zero
set (labelled as the fit's branch report says) as one ``<path>``: closed
branches end in ``Z``, the main ones in the curve's colour, additional ones in
red, each with an ``id`` and a ``class`` (``main`` or ``additional``).  The
vertices are those of the zero set resampled along each branch and moved onto
the curve (:func:`abff_vtk.zeroset.refine_polyline`), so the path follows the
curve, not its chords.  No rendering is needed (no VTK, no OpenCV).

Orientation.  SVG's y axis runs down, as image rows do.  A curve in image
coordinates (its metadata ``"y_axis"`` says ``"down ..."``: contours traced
in a picture, points files read with ``--y-down``) is written as it is, so the
drawing has the picture's way up; a curve in mathematical coordinates (y up,
the default, and VTK's world) is mirrored, ``Y = y0 + y1 - y`` on the
drawing's frame ``[y0, y1]``, so that it is not upside down.  When the
metadata says where the picture lies (``image_shape``, ``pixel_spacing``,
``origin``), the drawing's frame is the picture's extent and its size the
picture's in pixels: it lies exactly over the picture in a drawing tool.
Otherwise the frame is the curve's domain and the larger side 800 units.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from ..errors import InputError
from ..files import atomic_path, output_path
from ..measures import BranchReport, branch_report
from ..spline import ImplicitBSpline
from ..zeroset import refine_polyline
from .picture import curve_y_down

if TYPE_CHECKING:
    from .._types import PointsLike

__all__ = ["svg_text", "write_svg"]

#: The colours of :func:`abff_vtk.interop.plot_fit` (``MAIN_COLOR``, ``ADDITIONAL_COLOR``).
_MAIN, _EXTRA = "#1f5fbf", "#e41a1c"
#: Size of the larger side of a drawing that has no picture, in SVG units (px).
_SIDE = 800.0


def _picture_frame(metadata) -> tuple[float, float, float, float, float, float] | None:
    """``(x0, x1, y0, y1, width_px, height_px)`` of the picture the metadata describes, or None."""
    try:
        rows, cols = (int(v) for v in metadata["image_shape"])
        sx, sy = (abs(float(v)) for v in metadata["pixel_spacing"])
        ox, oy = (float(v) for v in metadata["origin"])
    except (KeyError, TypeError, ValueError):
        return None
    if rows < 1 or cols < 1 or not (sx > 0 and sy > 0 and math.isfinite(ox + oy)):
        return None
    # pixel [r, c] is centred at origin + (c, r) * spacing: the picture spans half a pixel more
    return ox - 0.5 * sx, ox + (cols - 0.5) * sx, oy - 0.5 * sy, oy + (rows - 0.5) * sy, cols, rows


def svg_text(
    curve: ImplicitBSpline,
    *,
    branches: BranchReport | None = None,
    points: PointsLike | None = None,
    expected: int = 1,
    y_down: bool | None = None,
    title: str | None = None,
) -> str:
    """The zero set as an SVG document (see the module notes for its frame and orientation).

    Parameters
    ----------
    curve : ImplicitBSpline
    branches : BranchReport, optional
        The curve's branch report (``result.report.branches``): which branches
        are additional.  By default ``branch_report(curve, points=points,
        expected=expected)``.
    points, expected :
        Without ``branches``: as :func:`abff_vtk.branch_report` takes them.
    y_down : bool, optional
        Whether the curve's y runs down (image coordinates); by default from
        its metadata (:func:`~abff_vtk.interop.curve_y_down`).
    title : str, optional
        The drawing's ``<title>`` (default: the grid and the branches).

    Returns
    -------
    str

    Examples
    --------
    >>> import xml.etree.ElementTree as ET
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import svg_text
    >>> circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                        size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> svg = ET.fromstring(svg_text(circle))
    >>> [p.get("class") for p in svg.iter("{http://www.w3.org/2000/svg}path")]
    ['main']
    >>> svg.get("viewBox")
    '-1 -1 2 2'
    """
    if not isinstance(curve, ImplicitBSpline):
        raise InputError(f"curve must be an ImplicitBSpline, got {type(curve).__name__}")
    if branches is None:
        branches = branch_report(curve, points=points, expected=expected)
    elif not isinstance(branches, BranchReport):
        raise InputError(f"branches must be a BranchReport, got {type(branches).__name__}")
    if y_down is None:
        y_down = curve_y_down(curve)
    picture = _picture_frame(curve.metadata)
    if picture is not None:
        x0, x1, y0, y1, width, height = picture
        step = 0.5 * min((x1 - x0) / width, (y1 - y0) / height)  # half a pixel
        stroke = 2.0 * step
    else:
        x0, x1, y0, y1 = curve.domain
        scale = _SIDE / max(x1 - x0, y1 - y0)
        width, height = (x1 - x0) * scale, (y1 - y0) * scale
        step = max(x1 - x0, y1 - y0) / 1000.0
        stroke = 2.5 * step
    digits = max(0, math.ceil(-math.log10(step / 10.0)))

    def number(v: float) -> str:
        text = f"{v:.{digits}f}"
        return text.rstrip("0").rstrip(".") if "." in text else text

    def path_data(xy: np.ndarray, closed: bool) -> str:
        ys = xy[:, 1] if y_down else (y0 + y1) - xy[:, 1]
        pairs = [f"{number(x)},{number(y)}" for x, y in zip(xy[:, 0], ys, strict=True)]
        return "M " + " L ".join(pairs) + (" Z" if closed else "")

    order = np.argsort(np.asarray(branches.branch_ids or range(branches.count)), kind="stable")
    closed_flags = branches.closed or (True,) * len(branches.components)
    paths = []
    for rank, i in enumerate(order):
        comp = np.asarray(branches.components[i], dtype=float)
        loop = bool(closed_flags[i])
        if len(comp) > 1:
            comp = refine_polyline(curve, comp, loop, step)
        kind = "additional" if branches.is_additional[i] else "main"
        paths.append(
            f'    <path id="branch-{rank}" class="{kind}" '
            f'stroke="{_EXTRA if kind == "additional" else _MAIN}" d="{path_data(comp, loop)}"/>'
        )
    m, n = curve.shape
    if title is None:
        state = "certified" if branches.certified else "sampled"
        title = (
            f"abff-vtk curve, grid {m}x{n}, order {curve.order}: {branches.count} branch(es), "
            f"{branches.additional} additional ({state})"
        )
    axis = "y down (image coordinates)" if y_down else "y up (drawn mirrored: SVG's y runs down)"
    box = " ".join(number(v) for v in (x0, y0, x1 - x0, y1 - y0))
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{width:.6g}" '
            f'height="{height:.6g}" viewBox="{box}">',
            f"  <title>{escape(title)}</title>",
            f"  <desc>{escape(f'the zero set f = 0 of the curve, in its coordinates; {axis}')}"
            "</desc>",
            f'  <g id="curve" fill="none" stroke-width={quoteattr(number(stroke))} '
            'stroke-linejoin="round" stroke-linecap="round">',
            *paths,
            "  </g>",
            "</svg>",
            "",
        ]
    )


def write_svg(
    curve: ImplicitBSpline,
    path: str | os.PathLike,
    *,
    branches: BranchReport | None = None,
    points: PointsLike | None = None,
    expected: int = 1,
    y_down: bool | None = None,
    title: str | None = None,
) -> None:
    """Write :func:`svg_text` to ``path`` (a ``.svg`` name), atomically.

    Raises
    ------
    InputError
        The name does not end in ``.svg``, or bad arguments.
    OutputFileError
        The destination cannot be written safely (see
        :func:`abff_vtk.files.check_output_file`).

    Examples
    --------
    >>> import os, tempfile
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import write_svg
    >>> circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                        size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> target = os.path.join(tempfile.mkdtemp(), "circle.svg")
    >>> write_svg(circle, target)
    >>> open(target, encoding="utf-8").read(5)
    '<?xml'
    """
    out = output_path(path, suffix=".svg", noun="drawing")
    text = svg_text(
        curve, branches=branches, points=points, expected=expected, y_down=y_down, title=title
    )
    with atomic_path(out) as temporary:
        with open(temporary, "w", encoding="utf-8") as stream:
            stream.write(text)
