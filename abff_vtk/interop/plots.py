"""Pictures of a fit with PyVista: off-screen, or into a plotter of yours (subplots compose).

:func:`plot_fit` draws the data points, the fitted curve (its main branches)
and any additional branches in another colour, optionally over the field
``f`` as a coloured image and over the picture the contour was traced in.  The
branches are the certified zero set of :func:`abff_vtk.interop.zero_set_lines`,
labelled by the fit's own branch report when it is passed (a
:class:`~abff_vtk.FitResult`, or ``branches=result.report.branches``).

Every view says what it shows: a title (the grid, the error, the branches and
whether their count is certified), the same legend in every picture (fitted
curve and additional branches, with their numbers of branches, and the data
points when drawn), and a colour bar for every field drawn (``f``, a scalar
background picture).

Without ``plotter`` the picture is rendered on a plotter made with
``off_screen=True`` and returned; with ``plotter=`` the fit is drawn into its
active subplot and nothing is rendered.  Nothing here touches
``pyvista.OFF_SCREEN`` or any other global setting.  Rendering needs no
display: VTK's wheels fall back to EGL (or OSMesa) when there is no X server.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv

from ..errors import InputError
from ..files import output_path
from ..measures import branch_report
from .picture import curve_y_down
from .vtk_data import (
    DEFAULT_RESOLUTION,
    _as_point_array,
    _check_int,
    _resolution,
    as_curve,
    curve_z,
    to_image_data,
)
from .vtk_lines import _check_branches, zero_set_lines

if TYPE_CHECKING:
    from .._types import CurveLike, PairLike, PointsLike, ResolutionLike
    from ..fitting.result import FitResult
    from ..measures import BranchReport
    from ..spline import ImplicitBSpline

__all__ = ["plot_fit", "MAIN_COLOR", "ADDITIONAL_COLOR", "POINT_COLOR", "FIELD_CMAP", "IMAGE_CMAP"]

#: Colour of the main branches (the fitted curve).
MAIN_COLOR = "#1f5fbf"
#: Colour of additional branches.
ADDITIONAL_COLOR = "#e41a1c"
#: Colour of the data points.
POINT_COLOR = "#606060"
#: Diverging colour map of the field (white at ``f = 0``; no pure red or blue).
FIELD_CMAP = "PRGn"
#: Colour map of a one-channel background picture.
IMAGE_CMAP = "gray"
#: Default picture size in pixels, ``(width, height)``.
_WINDOW_SIZE = (800, 800)


def _window_size(window_size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in window_size)
    except (TypeError, ValueError) as exc:
        raise InputError(f"window_size must be a pair of integers, got {window_size!r}") from exc
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InputError(f"window_size must be between 16 and 8192 pixels, got {window_size!r}")
    return w, h


def _fit_parts(curve, branches):
    """The curve, a branch report (or None) and a fit report (or None) of what was passed."""
    from ..fitting.result import FitResult

    if isinstance(curve, FitResult):
        report = curve.report
        return curve.curve, (branches if branches is not None else report.branches), report
    return as_curve(curve), branches, None


def _default_title(curve, report, branches, *, field: bool, background: bool) -> str:
    """What the picture shows: the fit (or the curve), its error and its branches."""
    m, n = curve.shape
    if report is not None:
        what = f"{report.method.upper()} fit, grid {m}x{n}, order {report.order}"
        if report.error is not None:
            unit = " px" if curve.metadata.get("coordinates") == "pixel" else ""
            what += f": RMS {report.error.rms:.3g}{unit}"
    else:
        what = f"f = 0 of a {m}x{n} order-{curve.order} curve"
    state = "certified" if branches.certified else "sampled"
    plural = "" if branches.count == 1 else "es"
    what += f"; {branches.count} branch{plural} ({branches.additional} additional, {state})"
    under = [name for name, shown in (("the field f", field), ("the image", background)) if shown]
    return what + (f", over {' and '.join(under)}" if under else "")


def _background_image(background, pixel_spacing, origin) -> tuple[pv.ImageData, str | None, bool]:
    """``background`` as a 2-D ImageData, the name of its scalars and whether they are RGB.

    A NumPy picture is ``(rows, columns)`` or ``(rows, columns, channels)`` in
    OpenCV's channel order (blue, green, red, alpha; what
    :func:`abff_vtk.read_image` returns), its pixel ``[r, c]`` centred at
    ``origin + (c, r) * pixel_spacing`` (the extraction's convention).
    """
    if isinstance(background, pv.ImageData):
        nx, ny, nz = background.dimensions
        if nz != 1:
            raise InputError(
                f"background must be a 2-D image (dimensions (nx, ny, 1)), got {(nx, ny, nz)}: "
                "take a slice first (image.slice_index(z=...))"
            )
        name = background.active_scalars_name
        if name is None and background.point_data.keys():
            name = background.point_data.keys()[0]
        if name is None:
            raise InputError("background ImageData has no point scalars to draw")
        values = np.asarray(background.point_data[name])
        rgb = values.ndim == 2 and values.shape[1] in (3, 4) and values.dtype == np.uint8
        if values.ndim == 2 and not rgb:
            raise InputError(
                f"background scalars {name!r} have {values.shape[1]} components: pass a "
                "one-component array, or 8-bit RGB(A)"
            )
        image = background.copy(deep=False)
        image.set_active_scalars(name)
        return image, name, rgb
    array = np.asarray(background)
    if array.ndim not in (2, 3) or array.dtype.kind not in "uifb" or min(array.shape[:2]) < 2:
        raise InputError(
            "background must be a pyvista.ImageData or a picture array (rows, columns) or "
            f"(rows, columns, channels) of numbers, got shape {array.shape} ({array.dtype})"
        )
    try:
        sx, sy = (float(v) for v in pixel_spacing)
        ox, oy = (float(v) for v in origin)
    except (TypeError, ValueError) as exc:
        raise InputError("pixel_spacing and origin must be pairs of numbers") from exc
    rows, cols = array.shape[:2]
    image = pv.ImageData(dimensions=(cols, rows, 1), spacing=(sx, sy, 1.0), origin=(ox, oy, 0.0))
    if array.ndim == 3 and array.shape[2] >= 3:
        bgr = array[:, :, :3]
        if bgr.dtype != np.uint8:
            lo, hi = float(bgr.min()), float(bgr.max())
            bgr = np.round(255 * (bgr - lo) / (hi - lo if hi > lo else 1.0)).astype(np.uint8)
        image.point_data["colour"] = bgr[:, :, ::-1].reshape(-1, 3)  # OpenCV BGR -> RGB
        return image, "colour", True
    grey = array if array.ndim == 2 else array[:, :, 0]
    image.point_data["intensity"] = grey.astype(float).ravel()  # x fastest, as VTK stores it
    return image, "intensity", False


def _check_filename(filename) -> Path:
    return output_path(filename, suffix=".png", noun="picture", argument="filename")


def plot_fit(
    curve: FitResult | CurveLike,
    points: PointsLike | None = None,
    *,
    branches: BranchReport | None = None,
    expected: int = 1,
    resolution: ResolutionLike = DEFAULT_RESOLUTION,
    filename: str | os.PathLike | None = None,
    show_field: bool = False,
    background: pv.ImageData | np.ndarray | None = None,
    pixel_spacing: PairLike = (1.0, 1.0),
    origin: PairLike = (0.0, 0.0),
    plotter: pv.Plotter | None = None,
    window_size: tuple[int, int] | None = None,
    line_width: float = 3.0,
    point_size: float = 6.0,
    title: str | None = None,
    legend: bool = True,
    y_down: bool | None = None,
) -> np.ndarray | pv.Plotter:
    """Draw a fit: render it off-screen and return the picture, or draw it into ``plotter``.

    Parameters
    ----------
    curve : FitResult or ImplicitBSpline
        A fit (its curve, branch report and numbers are used) or a curve (or
        anything :func:`~abff_vtk.interop.as_curve` accepts).
    points : array_like, optional
        The data points ``(N, 2)`` (or ``(N, 3)``: z is not used), or a list
        of contours; drawn as dots and, without a branch report, used to
        decide which branches are the main ones.
    branches : BranchReport, optional
        The curve's branch report (a :class:`~abff_vtk.FitResult` brings its
        own): the picture then labels the branches exactly as the report
        does.  By default it is computed, see
        :func:`~abff_vtk.interop.zero_set_lines` (the certified zero set).
    expected : int
        Without a report: the number of main branches (see
        :func:`~abff_vtk.interop.zero_set_lines`).
    resolution : int or (int, int)
        Samples ``(rows, columns)`` = ``(ny, nx)`` of the field image drawn
        with ``show_field``, rows along ``y`` first like a grid's ``size`` (an
        int: the same on both axes).  The curve itself is the certified zero
        set, not a sampled iso-line.
    filename : path-like, optional
        Without ``plotter``: write the picture there as PNG (the name must end
        in ``.png``; the destination is checked before rendering, see
        :func:`abff_vtk.files.check_output_file`).
    show_field : bool
        Draw ``f`` as a coloured image under the curve (colour map
        :data:`FIELD_CMAP`, symmetric about 0, so ``f = 0`` is white), with
        its colour bar; half transparent over a ``background``.
    background : pyvista.ImageData or numpy.ndarray, optional
        A picture to draw the fit over: a 2-D ``ImageData`` (its active point
        scalars, one component, or 8-bit RGB(A)), for instance the one the
        curve was fitted to with ``image.abff.fit(...)``; or a picture array
        ``(rows, columns[, channels])`` in OpenCV's channel order (what
        :func:`abff_vtk.read_image` returns) whose pixel ``[r, c]`` is centred
        at ``origin + (c, r) * pixel_spacing`` in the curve's coordinates.  A
        one-channel picture is drawn with :data:`IMAGE_CMAP` and a colour bar.
    pixel_spacing, origin : pair of float
        Where a picture array ``background`` lies (see above).
    plotter : pyvista.Plotter, optional
        Draw into this plotter's active subplot (select it first with
        ``plotter.subplot(row, column)``) instead of rendering a picture:
        the subplot's background is set to white and its camera to the fit;
        nothing is rendered, shown or closed.  ``filename`` and
        ``window_size`` are then refused (use ``plotter.screenshot``).
    window_size : (int, int), optional
        Without ``plotter``: picture size in pixels ``(width, height)``
        (default 800 x 800).
    line_width, point_size : float
        Sizes in pixels.
    title : str, optional
        Text in the upper left corner.  By default it says what is shown: the
        fit (method, grid, order, RMS distance) or the curve, its branches
        (additional, certified) and the field or picture underneath; ``""``
        for none.
    legend : bool
        Draw the legend in the lower left corner: fitted curve and additional
        branches (with their numbers of branches), data points (when drawn).
    y_down : bool, optional
        Draw ``y`` increasing downwards, as image rows run: for curves fitted
        to contours in pixel coordinates, so the picture has the image's
        orientation.  By default from the curve's metadata
        (:func:`~abff_vtk.interop.curve_y_down`).

    Returns
    -------
    numpy.ndarray or pyvista.Plotter
        Without ``plotter``: the picture, ``(height, width, 3)`` ``uint8``
        RGB.  With it: the same plotter, to show or screenshot.

    Raises
    ------
    InputError
        Bad arguments (a file name not ending in ``.png``, a bad ``branches``,
        ``points``, ``background`` or ``window_size``; ``filename`` or
        ``window_size`` with ``plotter``).
    OutputFileError
        ``filename`` cannot be written safely (its folder is missing: a
        :class:`~abff_vtk.errors.MissingFolderError`, also a
        ``FileNotFoundError``; read-only, full, not a regular file).

    Examples
    --------
    >>> import numpy as np
    >>> import pyvista as pv
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import plot_fit
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> picture = plot_fit(curve, window_size=(120, 100))
    >>> picture.shape
    (100, 120, 3)

    Two subplots of one plotter:

    >>> plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(240, 120))
    >>> plotter.subplot(0, 0)
    >>> _ = plot_fit(curve, plotter=plotter, title="the curve")
    >>> plotter.subplot(0, 1)
    >>> _ = plot_fit(curve, plotter=plotter, show_field=True, resolution=32)
    >>> plotter.screenshot().shape
    (120, 240, 3)
    >>> plotter.close()
    """
    curve, branches, report = _fit_parts(curve, branches)
    data = None if points is None else _as_point_array(points)
    _resolution(resolution)  # refused before any work
    if plotter is not None:
        if not isinstance(plotter, pv.Plotter):
            raise InputError(f"plotter must be a pyvista.Plotter, got {type(plotter).__name__}")
        for name, value in (("filename", filename), ("window_size", window_size)):
            if value is not None:
                raise InputError(
                    f"{name} applies to the picture plot_fit renders itself; with plotter=, "
                    "set the plotter's window_size and call plotter.screenshot(...)"
                )
    size = _window_size(_WINDOW_SIZE if window_size is None else window_size)
    out = None if filename is None else _check_filename(filename)
    if title is not None and not isinstance(title, str):
        raise InputError(f"title must be a string, got {type(title).__name__}")
    picture = None if background is None else _background_image(background, pixel_spacing, origin)
    if branches is None:
        expected = _check_int(expected, "expected", 0)
        branches = branch_report(curve, expected=expected, points=data)
    else:
        branches = _check_branches(branches)
    lines = zero_set_lines(curve, branches=branches)
    if y_down is None:
        y_down = curve_y_down(curve)
    if title is None:
        title = _default_title(
            curve, report, branches, field=show_field, background=picture is not None
        )

    own = plotter is None
    if own:
        plotter = pv.Plotter(off_screen=True, window_size=size)
    try:
        _draw(
            plotter, curve, data, lines, picture, show_field=show_field, resolution=resolution,
            line_width=line_width, point_size=point_size, title=title, legend=legend,
            y_down=bool(y_down),
        )  # fmt: skip
        if not own:
            return plotter
        shot = plotter.screenshot(None, return_img=True)
    finally:
        if own:
            plotter.close()
    shot = np.asarray(shot)[..., :3].astype(np.uint8)
    if out is not None:
        from .picture import write_picture

        write_picture(out, np.ascontiguousarray(shot[..., ::-1]))  # atomic; OpenCV is BGR
    return shot


def _show_fit(
    fitted: FitResult | ImplicitBSpline,
    points: PointsLike | None = None,
    *,
    off_screen: bool | None = None,
    window_size: tuple[int, int] | None = None,
    screenshot: str | os.PathLike | None = None,
    return_img: bool = False,
    jupyter_backend: str | None = None,
    **kwargs: Any,
) -> Any:
    """``curve.plot()`` and ``result.plot()``: :func:`plot_fit` into a new plotter, then shown.

    As ``mesh.plot()`` does: a :class:`pyvista.Plotter` made with
    ``off_screen`` (``None``: PyVista's own setting, ``pyvista.OFF_SCREEN``),
    then :meth:`pyvista.Plotter.show` (a window, a notebook view with
    ``jupyter_backend``, or nothing off screen), writing ``screenshot`` when
    given.  ``kwargs`` are those of :func:`plot_fit`.
    """
    for name in ("plotter", "filename"):
        if name in kwargs:
            raise InputError(
                f"plot() makes its own plotter and shows it; for {name}= use "
                "abff_vtk.interop.plot_fit"
            )
    size = _window_size(_WINDOW_SIZE if window_size is None else window_size)
    if screenshot is not None and not isinstance(screenshot, bool):
        screenshot = _check_filename(screenshot)
    plotter = pv.Plotter(off_screen=off_screen, window_size=size)
    try:
        plot_fit(fitted, points, plotter=plotter, **kwargs)
    except BaseException:
        plotter.close()
        raise
    return plotter.show(
        screenshot=False if screenshot is None else screenshot,
        return_img=return_img,
        jupyter_backend=jupyter_backend,
    )


def _draw(
    plotter, curve, data, lines, picture, *, show_field, resolution, line_width, point_size,
    title, legend, y_down,
) -> None:  # fmt: skip
    """Everything :func:`plot_fit` draws, into the plotter's active subplot."""
    xmin, xmax, ymin, ymax = curve.domain
    z0 = curve_z(curve)
    # draw order towards the camera: picture < field < points < curve
    lift = (-1.0 if y_down else 1.0) * 0.02 * max(xmax - xmin, ymax - ymin)
    plotter.renderer.set_background("white")
    bounds = [xmin, xmax, ymin, ymax]
    if picture is not None:
        image, name, rgb = picture
        ox, oy, _ = image.origin
        image.origin = (ox, oy, z0 - lift)
        x0, x1, y0, y1, _, _ = image.bounds
        bounds = [min(bounds[0], x0), max(bounds[1], x1), min(bounds[2], y0), max(bounds[3], y1)]
        if rgb:
            plotter.add_mesh(image, scalars=name, rgb=True, lighting=False)
        else:
            values = np.asarray(image.point_data[name], dtype=float)
            span = float(np.nanmax(values) - np.nanmin(values)) if values.size else 0.0
            decimals = min(6, max(0, 1 - int(np.floor(np.log10(span))))) if span > 0 else 2
            plotter.add_mesh(
                image,
                scalars=name,
                cmap=IMAGE_CMAP,
                lighting=False,
                scalar_bar_args=_bar_args(
                    f"image: {name}", row=int(show_field), fmt=f"%.{decimals}f"
                ),
            )
    if show_field:
        field = to_image_data(curve, resolution)
        bound = float(np.percentile(np.abs(field["f"]), 98)) or 1.0
        plotter.add_mesh(
            field,
            scalars="f",
            cmap=FIELD_CMAP,
            clim=(-bound, bound),
            lighting=False,
            opacity=0.6 if picture is not None else 1.0,
            scalar_bar_args=_bar_args("f (< 0 inside)", row=0),
        )
    extra = np.asarray(lines["additional"]) == 1
    for flag, color, label in ((False, MAIN_COLOR, "fitted curve"),
                               (True, ADDITIONAL_COLOR, "additional branches")):  # fmt: skip
        ids = np.flatnonzero(extra == flag)
        if ids.size:
            plotter.add_mesh(
                lines.extract_cells(ids).translate((0, 0, 2 * lift)),
                color=color,
                line_width=line_width,
                render_lines_as_tubes=True,
                lighting=False,
                label=label,
            )
    if data is not None:
        cloud = pv.PolyData(np.column_stack([data, np.full(len(data), z0 + lift)]))
        plotter.add_mesh(
            cloud,
            color=POINT_COLOR,
            point_size=point_size,
            render_points_as_spheres=True,
            lighting=False,
            label="data points",
        )
        bounds = [
            min(bounds[0], data[:, 0].min()),
            max(bounds[1], data[:, 0].max()),
            min(bounds[2], data[:, 1].min()),
            max(bounds[3], data[:, 1].max()),
        ]
    band = 0.12 * (int(show_field) + int(picture is not None and not picture[2]))  # colour bars
    if legend:
        entries = _legend_entries(int(np.sum(~extra)), int(np.sum(extra)), data is not None)
        height = 0.045 * len(entries) + 0.01
        band = max(band, height)
        plotter.add_legend(
            labels=entries, bcolor="white", border=True, loc="lower left", size=(0.3, height)
        )
    if title:
        plotter.add_text(title, position="upper_left", font_size=9, color="black")
    if y_down:  # look from -z with y down: x still runs to the right
        plotter.view_xy(negative=True)
        plotter.camera.up = (0.0, -1.0, 0.0)
    else:
        plotter.view_xy()
    plotter.enable_parallel_projection()
    if band:  # room below the fit for the legend and the colour bars (the screen's bottom)
        grow = (bounds[3] - bounds[2]) * (band + 0.02) / (1.0 - band - 0.02)
        bounds[3 if y_down else 2] += grow if y_down else -grow
    plotter.reset_camera(bounds=[*bounds, z0, z0])


def _legend_entries(main: int, additional: int, points: bool) -> list[list[str]]:
    """The legend of every picture: the curve and its additional branches, with their counts
    (every legend has the same entries, and the same font size), and the data points when drawn."""
    entries = [
        [f"fitted curve ({main})", MAIN_COLOR, "rectangle"],
        [f"additional branches ({additional})", ADDITIONAL_COLOR, "rectangle"],
    ]
    if points:
        entries.append(["data points", POINT_COLOR, "rectangle"])
    return entries


def _bar_args(title: str, *, row: int, fmt: str = "%.2g") -> dict:
    """A horizontal colour bar in black text at the lower right, ``row`` bars up; unique to its
    subplot (two subplots of one plotter each keep their own)."""
    return {
        "title": title,
        "color": "black",
        "vertical": False,
        "fmt": fmt,
        "unique_bar": True,
        "position_x": 0.55,
        "position_y": 0.02 + 0.12 * row,
        "width": 0.4,
        "height": 0.07,
    }
