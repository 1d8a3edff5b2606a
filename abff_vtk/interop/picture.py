"""A quick raster picture of a fit, drawn with OpenCV (no rendering window needed).

For interactive or publication pictures use :func:`abff_vtk.interop.plot_fit`
(PyVista); this module only needs OpenCV, so the command line can always draw.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError, OutputFileError
from ..files import _name, atomic_path
from ..measures import BranchReport, branch_report
from ..spline import ImplicitBSpline
from ..zeroset import refine_polyline

if TYPE_CHECKING:
    from .._types import PairLike, PointsLike

__all__ = ["check_picture_name", "curve_y_down", "draw_fit", "draw_fits", "write_picture"]

_MAIN = (191, 95, 31)  # BGR
_EXTRA = (28, 26, 228)
_POINTS = (96, 96, 96)

#: Height in pixels of the band that holds the title and the legend (drawn with ``title``).
TITLE_HEIGHT = 44


def curve_y_down(curve: ImplicitBSpline) -> bool:
    """Whether the curve's y grows downwards: its metadata ``"y_axis"`` says ``"down ..."``.

    Contours traced in a picture (and points files read with ``--y-down``) are
    in image coordinates, whose rows run down; every picture of such a curve is
    drawn so, the image's way up.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import curve_y_down
    >>> c = ImplicitBSpline.from_function(lambda x, y: x - 0.5, order=3, size=(5, 5))
    >>> curve_y_down(c), curve_y_down(ImplicitBSpline(
    ...     c.order, c.knots_x, c.knots_y, c.coefficients, {"y_axis": "down (image rows)"}))
    (False, True)
    """
    axis = curve.metadata.get("y_axis") if isinstance(curve, ImplicitBSpline) else None
    return isinstance(axis, str) and axis.strip().lower().startswith("down")


def draw_fit(
    curve: ImplicitBSpline,
    points: PointsLike | None = None,
    *,
    filename: str | os.PathLike | None = None,
    size: int = 800,
    branches: BranchReport | None = None,
    y_down: bool = False,
    background: np.ndarray | None = None,
    pixel_spacing: PairLike = (1.0, 1.0),
    origin: PairLike = (0.0, 0.0),
    title: str | None = None,
) -> np.ndarray:
    """Draw the curve's branches (additional ones in red) and the points.

    Parameters
    ----------
    curve : ImplicitBSpline
    points : array_like, optional
        ``(N, 2)`` raw points, drawn as grey dots.
    filename : path, optional
        Write the picture as PNG (or any format OpenCV writes, chosen by the
        suffix), atomically: see :func:`write_picture`.
    size : int
        Longer side of the picture in pixels.
    branches : BranchReport, optional
        Reuse a branch report instead of computing one.
    y_down : bool
        Draw with y pointing down (image coordinates); default y up.
    background : numpy.ndarray, optional
        The picture the points were traced in (grey, BGR or BGRA, any real
        dtype), drawn faded underneath, the right way up: its pixel ``[r, c]``
        is centred at ``origin + (c, r) * pixel_spacing`` in the curve's
        coordinates (the extraction's convention).
    pixel_spacing, origin : pair of float
        Where ``background`` lies (see above).
    title : str, optional
        A line of text above the picture (for example the file, grid, error
        and branch count); a legend of the colours is added with it.

    Returns
    -------
    numpy.ndarray
        The BGR picture.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import draw_fit
    >>> c = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                   size=(9, 9), domain=(-1, 1, -1, 1))
    >>> draw_fit(c, size=200).shape
    (200, 200, 3)
    """
    if branches is None:
        branches = branch_report(curve, points=points)
    return draw_fits(
        [(curve, points, branches)], filename=filename, size=size, y_down=y_down,
        background=background, pixel_spacing=pixel_spacing, origin=origin, title=title,
    )  # fmt: skip


def draw_fits(
    fits: Sequence[tuple[ImplicitBSpline, PointsLike | None, BranchReport | None]],
    *,
    filename: str | os.PathLike | None = None,
    size: int = 800,
    y_down: bool = False,
    background: np.ndarray | None = None,
    pixel_spacing: PairLike = (1.0, 1.0),
    origin: PairLike = (0.0, 0.0),
    title: str | None = None,
) -> np.ndarray:
    """Draw several fitted curves in one picture: an overview of a picture's contours.

    Parameters
    ----------
    fits : sequence of (ImplicitBSpline, points or None, BranchReport or None)
        Each curve with the points it was fitted to and its branch report
        (computed when None).
    filename, size, y_down, background, pixel_spacing, origin, title :
        As :func:`draw_fit`.  The picture covers every curve's domain, and the
        whole of ``background`` when it is given.

    Returns
    -------
    numpy.ndarray
        The BGR picture.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import draw_fits
    >>> def disc(cx):
    ...     return ImplicitBSpline.from_function(lambda x, y: (x - cx) ** 2 + y**2 - 0.25,
    ...                                          order=3, size=(9, 9), domain=(cx - 1, cx + 1, -1, 1))
    >>> draw_fits([(disc(0.0), None, None), (disc(3.0), None, None)], size=400).shape
    (161, 400, 3)
    """
    import cv2

    fits = [(c, p, b if b is not None else branch_report(c, points=p)) for c, p, b in fits]
    if not fits:
        raise InputError("draw_fits needs at least one (curve, points, branches)")
    domains = np.array([c.domain for c, _, _ in fits], dtype=float)
    x0, x1 = domains[:, 0].min(), domains[:, 1].max()
    y0, y1 = domains[:, 2].min(), domains[:, 3].max()
    if background is not None and len(fits) > 1:
        rows, cols = np.asarray(background).shape[:2]
        sx, sy = (float(v) for v in pixel_spacing)
        ox, oy = (float(v) for v in origin)
        xs = sorted((ox - 0.5 * sx, ox + (cols - 0.5) * sx))
        ys = sorted((oy - 0.5 * sy, oy + (rows - 0.5) * sy))
        x0, x1, y0, y1 = min(x0, xs[0]), max(x1, xs[1]), min(y0, ys[0]), max(y1, ys[1])
    scale = (size - 1) / max(x1 - x0, y1 - y0)
    width = int(round((x1 - x0) * scale)) + 1
    height = int(round((y1 - y0) * scale)) + 1
    picture = np.full((height, width, 3), 255, np.uint8)
    if background is not None:
        picture = _underlay(picture, background, (x0, y0, y1), scale, y_down,
                            pixel_spacing, origin)  # fmt: skip

    def pix(xy):
        xy = np.asarray(xy, float)
        col = (xy[:, 0] - x0) * scale
        row = (xy[:, 1] - y0) * scale if y_down else (y1 - xy[:, 1]) * scale
        return np.round(np.c_[col, row] * 16).astype(np.int32)  # 4 fractional bits

    dot = 3 if len(fits) == 1 else 1
    for _, points, _ in fits:
        if points is not None:
            for p in pix(points):
                cv2.circle(picture, (int(p[0]), int(p[1])), dot * 16, _POINTS, -1,
                           cv2.LINE_AA, 4)  # fmt: skip
    for curve, _, branches in fits:
        closed = getattr(branches, "closed", None) or (True,) * len(branches.components)
        for comp, extra, loop in zip(branches.components, branches.is_additional, closed,
                                     strict=True):  # fmt: skip
            if len(comp) > 1:
                # on the curve itself, about every 2 picture pixels, not along the chords
                dense = refine_polyline(curve, comp, loop, 2.0 / scale)
                cv2.polylines(picture, [pix(dense)], loop, _EXTRA if extra else _MAIN, 2,
                              cv2.LINE_AA, 4)  # fmt: skip
    if title is not None:
        picture = _with_title(picture, title)
    if filename is not None:
        write_picture(filename, picture)
    return picture


def _grey_bgr(image: np.ndarray) -> np.ndarray:
    """An 8-bit BGR copy of a picture of any real dtype (its range stretched to 0..255)."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if image.ndim == 3 and image.shape[2] == 2:
        image = image[:, :, 0]
    if image.dtype != np.uint8:
        values = image.astype(float)
        lo, hi = float(values.min()), float(values.max())
        image = np.round(255 * (values - lo) / (hi - lo if hi > lo else 1.0)).astype(np.uint8)
    if image.ndim == 2 or image.shape[2] == 1:
        image = np.repeat(image.reshape(image.shape[0], image.shape[1], 1), 3, axis=2)
    return np.ascontiguousarray(image)


def _underlay(picture, background, frame, scale, y_down, pixel_spacing, origin):
    """``picture`` with ``background`` drawn faded underneath, placed in the curve's coordinates."""
    import cv2

    x0, y0, y1 = frame
    sx, sy = (float(v) for v in pixel_spacing)
    ox, oy = (float(v) for v in origin)
    # picture column = (ox + sx c - x0) scale; row = (oy + sy r - y0) scale, or from y1 when y is up
    if y_down:
        rows = [0.0, sy * scale, (oy - y0) * scale]
    else:
        rows = [0.0, -sy * scale, (y1 - oy) * scale]
    warp = np.array([[sx * scale, 0.0, (ox - x0) * scale], rows])
    height, width = picture.shape[:2]
    placed = cv2.warpAffine(_grey_bgr(background), warp, (width, height),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=(255, 255, 255))  # fmt: skip
    return cv2.addWeighted(placed, 0.45, picture, 0.55, 0.0)


def _wrapped(words: list[str], width: int, font: int, size: float) -> list[str]:
    """``words`` in lines no wider than ``width`` pixels (a longer word has a line of its own)."""
    import cv2

    lines: list[str] = []
    for word in words:
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and cv2.getTextSize(trial, font, size, 1)[0][0] <= width:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines


def _with_title(picture: np.ndarray, title: str) -> np.ndarray:
    """``picture`` below a white band holding ``title`` and the legend of the colours.

    The band is :data:`TITLE_HEIGHT` pixels high when the title and the legend
    fit on a line each; on a narrow picture they wrap, and the band grows (a
    picture narrower than the title's longest word is widened with white).
    """
    import cv2

    font, size, thick = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1
    # a picture narrower than its longest word is widened (white at both sides)
    widest = max(cv2.getTextSize(w, font, size, thick)[0][0] for w in title.split() or [""])
    widest = max(widest, 22 + cv2.getTextSize("additional branch", font, 0.4, 1)[0][0])
    if picture.shape[1] < widest + 12:
        left = (widest + 12 - picture.shape[1]) // 2
        right = widest + 12 - picture.shape[1] - left
        picture = cv2.copyMakeBorder(picture, 0, 0, left, right, cv2.BORDER_CONSTANT,
                                     value=(255, 255, 255))  # fmt: skip
    width = picture.shape[1]
    lines = [title]  # as given (its double spaces too) when it fits
    if cv2.getTextSize(title, font, size, thick)[0][0] > width - 12:
        lines = _wrapped(title.split(), width - 12, font, size)
    legend = (("branch", _MAIN), ("additional branch", _EXTRA), ("points", _POINTS))
    rows, x = [[]], 6
    for text, colour in legend:
        step = 34 + cv2.getTextSize(text, font, 0.4, 1)[0][0]
        if rows[-1] and x + step - 12 > width:
            rows.append([])
            x = 6
        rows[-1].append((x, text, colour))
        x += step
    height = max(TITLE_HEIGHT, 20 * len(lines) + 16 * len(rows) + 8)
    band = np.full((height, width, 3), 255, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(band, line, (6, 17 + 20 * i), font, size, (0, 0, 0), thick, cv2.LINE_AA)
    for j, row in enumerate(rows):
        y = 20 * len(lines) + 13 + 16 * j
        for x, text, colour in row:
            cv2.line(band, (x, y - 4), (x + 18, y - 4), colour, 2, cv2.LINE_AA)
            cv2.putText(band, text, (x + 22, y), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([band, picture])


def write_picture(filename: str | os.PathLike, picture: np.ndarray) -> None:
    """Write a picture atomically, in the format its suffix names (``.png``, ``.jpg``...).

    The picture is encoded in memory first, so an unknown suffix is refused
    before anything is written, and the bytes go through
    :func:`abff_vtk.files.atomic_path`: a full disk or a read-only folder is an
    :class:`~abff_vtk.errors.OutputFileError` and leaves ``filename`` as it was.

    Raises
    ------
    InputError
        OpenCV has no writer for the suffix.
    OutputFileError
        The file cannot be written (see :func:`abff_vtk.files.atomic_path`).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from abff_vtk.interop import write_picture
    >>> path = os.path.join(tempfile.mkdtemp(), "grey.png")
    >>> write_picture(path, np.full((4, 4), 128, np.uint8))
    >>> open(path, "rb").read(4)
    b'\\x89PNG'
    """
    import cv2

    name = check_picture_name(filename)
    try:
        ok, data = cv2.imencode(os.path.splitext(name)[1], picture)
    except cv2.error as exc:
        raise InputError(f"cannot encode a picture for {name!r}: {exc}") from None
    if not ok:
        raise InputError(f"cannot encode a picture for {name!r}; use a .png name")
    with atomic_path(name) as tmp:
        with open(tmp, "wb") as stream:
            stream.write(data.tobytes())


def check_picture_name(filename: str | os.PathLike) -> str:
    """Check that OpenCV can write a picture under ``filename``'s suffix; return the name.

    Call it before any work, so a wrong suffix does not fail after a long fit.

    Raises
    ------
    InputError
        No writer for the suffix (or no suffix).

    Examples
    --------
    >>> from abff_vtk.interop import check_picture_name
    >>> check_picture_name("fit.png")
    'fit.png'
    >>> try:
    ...     check_picture_name("fit.json")
    ... except ValueError as exc:
    ...     print(exc)
    cannot write a picture to 'fit.json': OpenCV has no writer for '.json'; use a .png name
    """
    import cv2

    name = _name(filename, OutputFileError)
    suffix = os.path.splitext(name)[1].lower()
    try:
        ok = bool(cv2.haveImageWriter(name))
    except cv2.error:
        ok = False
    if not suffix or not ok:
        raise InputError(
            f"cannot write a picture to {name!r}: OpenCV has no writer for "
            f"{repr(suffix) if suffix else 'a name without a suffix'}; use a .png name"
        )
    return name
