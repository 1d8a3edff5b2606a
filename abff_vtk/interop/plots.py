"""Pictures of a fit with PyVista, rendered off-screen.

:func:`plot_fit` draws the data points, the fitted curve (its main branches)
and any additional branches in another colour, optionally over the field
``f`` as a coloured image.  The branches are the certified zero set of
:func:`abff_vtk.interop.zero_set_lines`, labelled by the fit's own branch report
when it is passed (``branches=result.report.branches``).  The plotter is always created with
``off_screen=True``; nothing here touches ``pyvista.OFF_SCREEN`` or any other
global setting.  Rendering needs no display: VTK's wheels fall back to EGL
(or OSMesa) when there is no X server.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyvista as pv

from ..errors import InputError
from ..files import check_output_file
from .vtk_data import (
    DEFAULT_RESOLUTION,
    _as_point_array,
    _resolution,
    as_curve,
    to_image_data,
)
from .vtk_lines import zero_set_lines

__all__ = ["plot_fit", "MAIN_COLOR", "ADDITIONAL_COLOR", "POINT_COLOR", "FIELD_CMAP"]

#: Colour of the main branches (the fitted curve).
MAIN_COLOR = "#1f5fbf"
#: Colour of additional branches.
ADDITIONAL_COLOR = "#e41a1c"
#: Colour of the data points.
POINT_COLOR = "#606060"
#: Diverging colour map of the field (white at ``f = 0``; no pure red or blue).
FIELD_CMAP = "PRGn"


def _window_size(window_size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in window_size)
    except (TypeError, ValueError) as exc:
        raise InputError(f"window_size must be a pair of integers, got {window_size!r}") from exc
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InputError(f"window_size must be between 16 and 8192 pixels, got {window_size!r}")
    return w, h


def plot_fit(
    curve,
    points=None,
    *,
    branches=None,
    expected: int = 1,
    resolution=DEFAULT_RESOLUTION,
    filename: str | os.PathLike | None = None,
    show_field: bool = False,
    window_size=(800, 800),
    line_width: float = 3.0,
    point_size: float = 6.0,
    title: str | None = None,
    legend: bool = True,
    y_down: bool = False,
) -> np.ndarray:
    """Render the fit off-screen and return (and optionally save) the picture.

    Parameters
    ----------
    curve : ImplicitBSpline
        The fitted curve (or anything :func:`~abff_vtk.interop.as_curve`
        accepts).
    points : array_like, optional
        The data points ``(N, 2)``, or a list of contours; drawn as dots and,
        without ``branches``, used to decide which branches are the main ones.
    branches : BranchReport, optional
        The curve's branch report, for instance ``result.report.branches`` of
        :func:`abff_vtk.fit`: the picture then labels the branches exactly as
        the report does.  By default it is computed, see
        :func:`~abff_vtk.interop.zero_set_lines` (the certified zero set).
    expected : int
        Without ``branches``: the number of main branches (see
        :func:`~abff_vtk.interop.zero_set_lines`).
    resolution : int or (int, int)
        Samples ``(rows, columns)`` = ``(ny, nx)`` of the field image drawn
        with ``show_field``, rows along ``y`` first like a grid's ``size`` (an
        int: the same on both axes).  The curve itself is the certified zero
        set, not a sampled iso-line.
    filename : path-like, optional
        Write the picture there as PNG (the name must end in ``.png``; the
        destination is checked before rendering, see
        :func:`abff_vtk.files.check_output_file`).
    show_field : bool
        Draw ``f`` as a coloured image under the curve (colour map
        :data:`FIELD_CMAP`, symmetric about 0, so ``f = 0`` is white).
    window_size : (int, int)
        Picture size in pixels ``(width, height)``.
    line_width, point_size : float
        Sizes in pixels.
    title : str, optional
        Text in the upper left corner.
    legend : bool
        Draw a legend (data points, fitted curve, additional branches) in the
        lower left corner.
    y_down : bool
        Draw ``y`` increasing downwards, as image rows run: for curves fitted to
        contours in pixel coordinates, so the picture has the image's
        orientation.

    Returns
    -------
    numpy.ndarray
        The picture, ``(height, width, 3)`` ``uint8`` RGB.

    Raises
    ------
    InputError
        Bad arguments (a file name not ending in ``.png``, a bad ``branches``,
        ``points`` or ``window_size``).
    OutputFileError
        ``filename`` cannot be written safely (its folder is missing: a
        :class:`~abff_vtk.errors.MissingFolderError`, also a
        ``FileNotFoundError``; read-only, full, not a regular file).

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import plot_fit
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> picture = plot_fit(curve, window_size=(120, 100))
    >>> picture.shape
    (100, 120, 3)
    """
    curve = as_curve(curve)
    size = _window_size(window_size)
    data = None if points is None else _as_point_array(points)
    _resolution(resolution)  # refused before any work
    out = None
    if filename is not None:
        try:
            out = Path(os.fspath(filename))
        except TypeError as exc:
            raise InputError(
                f"filename must be a file path, got {type(filename).__name__}"
            ) from exc
        if out.suffix.lower() != ".png":
            raise InputError(f"{os.fspath(filename)!r}: the picture file name must end in .png")
        check_output_file(out, what="picture (.png)")
    lines = zero_set_lines(curve, branches=branches, points=data, expected=expected)

    xmin, xmax, ymin, ymax = curve.domain
    # draw order towards the camera: field < points < curve
    lift = (-1.0 if y_down else 1.0) * 0.02 * max(xmax - xmin, ymax - ymin)
    plotter = pv.Plotter(off_screen=True, window_size=size)
    try:
        plotter.set_background("white")
        if show_field:
            image = to_image_data(curve, resolution)
            bound = float(np.percentile(np.abs(image["f"]), 98)) or 1.0
            plotter.add_mesh(
                image,
                scalars="f",
                cmap=FIELD_CMAP,
                clim=(-bound, bound),
                lighting=False,
                scalar_bar_args={
                    "title": "f",
                    "color": "black",
                    "vertical": False,
                    "position_x": 0.55,
                    "position_y": 0.02,
                    "width": 0.4,
                    "height": 0.07,
                    "fmt": "%.2g",
                },
            )
        if lines.n_cells:
            extra = np.asarray(lines["additional"]) == 1
            if np.any(~extra):
                main = lines.extract_cells(np.flatnonzero(~extra)).translate((0, 0, 2 * lift))
                plotter.add_mesh(
                    main,
                    color=MAIN_COLOR,
                    line_width=line_width,
                    render_lines_as_tubes=True,
                    lighting=False,
                    label="fitted curve",
                )
            if np.any(extra):
                add = lines.extract_cells(np.flatnonzero(extra)).translate((0, 0, 2 * lift))
                plotter.add_mesh(
                    add,
                    color=ADDITIONAL_COLOR,
                    line_width=line_width,
                    render_lines_as_tubes=True,
                    lighting=False,
                    label="additional branches",
                )
        if data is not None:
            cloud = pv.PolyData(np.column_stack([data, np.full(len(data), lift)]))
            plotter.add_mesh(
                cloud,
                color=POINT_COLOR,
                point_size=point_size,
                render_points_as_spheres=True,
                lighting=False,
                label="data points",
            )
        if legend and (lines.n_cells or data is not None):
            entries = int(data is not None) + len(np.unique(lines["additional"]))
            plotter.add_legend(
                bcolor="white",
                border=True,
                loc="lower left",
                face="rectangle",
                size=(0.22, 0.03 * entries + 0.01),
            )
        if title:
            plotter.add_text(title, position="upper_left", font_size=10, color="black")
        if y_down:  # look from -z with y down: x still runs to the right
            plotter.view_xy(negative=True)
            plotter.camera.up = (0.0, -1.0, 0.0)
        else:
            plotter.view_xy()
        plotter.enable_parallel_projection()
        bounds = [xmin, xmax, ymin, ymax, 0.0, 0.0]
        if data is not None:
            bounds = [
                min(xmin, data[:, 0].min()),
                max(xmax, data[:, 0].max()),
                min(ymin, data[:, 1].min()),
                max(ymax, data[:, 1].max()),
                0.0,
                0.0,
            ]
        plotter.reset_camera(bounds=bounds)
        picture = plotter.screenshot(None, return_img=True)
    finally:
        plotter.close()
    picture = np.asarray(picture)[..., :3].astype(np.uint8)
    if out is not None:
        from .picture import write_picture

        write_picture(out, np.ascontiguousarray(picture[..., ::-1]))  # atomic; OpenCV is BGR
    return picture
