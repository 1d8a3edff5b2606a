"""VTK XML files of a fitted curve for ParaView: the sampled field (.vti) and the branches (.vtp), written atomically.

Both files carry the curve's JSON in the field data ``"abff_curve"``
(:func:`abff_vtk.interop.curve_from_field_data` reads it back).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import pyvista as pv
from vtkmodules.vtkIOXML import vtkXMLImageDataWriter, vtkXMLPolyDataWriter

from .vtk_data import DEFAULT_RESOLUTION, to_image_data
from .vtk_lines import zero_set_lines

if TYPE_CHECKING:
    from .._types import CurveLike, PointsLike, ResolutionLike
    from ..measures import BranchReport

__all__ = ["write_vti", "write_vtp"]


def _output_path(path, suffix: str) -> Path:
    """The destination ``path``, checked (:func:`abff_vtk.files.output_path`).

    Raises
    ------
    InputError
        ``path`` is not a path, or does not end in ``suffix``.
    OutputFileError
        The destination is not a regular file, or its folder is missing (a
        :class:`~abff_vtk.errors.MissingFolderError`, also a ``FileNotFoundError``),
        not a folder, read-only or full.
    """
    from ..files import output_path

    return output_path(path, suffix=suffix, noun="VTK file")


def _write(writer, dataset, out: Path) -> Path:
    """Write ``dataset`` with the VTK XML ``writer`` to ``out``, atomically.

    The data go to a temporary file beside ``out`` (keeping its suffix) that is
    renamed into place only when VTK reports success, so a failed write (a full
    disk) leaves ``out`` as it was and no partial file.

    Raises
    ------
    OutputFileError
        VTK could not write the file.
    """
    import contextlib
    import errno

    from ..errors import OutputFileError
    from ..files import atomic_path

    name = os.fspath(out)
    quiet = getattr(pv, "vtk_verbosity", None)  # pyvista >= 0.45: keep VTK's log off stderr
    with atomic_path(out) as temporary:
        writer.SetFileName(temporary)
        writer.SetInputData(dataset)
        writer.SetDataModeToAppended()
        writer.SetCompressorTypeToZLib()
        with (
            quiet("off") if quiet is not None else contextlib.nullcontext(),
            pv.VtkErrorCatcher(raise_errors=False, send_to_logging=False) as caught,
        ):
            ok = writer.Write()
        if ok != 1 or not os.path.isfile(temporary):
            code = int(writer.GetErrorCode())
            if code in errno.errorcode:  # VTK reports the system error (ENOSPC, EACCES)
                # atomic_path turns it into an OutputFileError naming the destination
                raise OSError(code, os.strerror(code), temporary)
            alerts = [str(getattr(e, "alert", e)).strip() for e in getattr(caught, "events", [])]
            alerts = [a.splitlines()[0] for a in alerts if a]
            detail = f" ({alerts[0]})" if alerts else ""
            raise OutputFileError(f"VTK could not write {name!r}{detail}")
    return out


def write_vti(
    curve: CurveLike,
    path: str | os.PathLike,
    resolution: ResolutionLike = DEFAULT_RESOLUTION,
    *,
    gradient: bool = True,
) -> Path:
    """Write the sampled field as a VTK XML image (``.vti``), readable by ParaView.

    Parameters
    ----------
    curve : ImplicitBSpline
    path : path-like
        Ends in ``.vti``; its directory must exist.
    resolution : int or (int, int)
        Samples ``(rows, columns)`` = ``(ny, nx)``, rows along ``y`` first like
        a grid's ``size`` (an int: the same on both axes); the image has VTK's
        dimensions ``(nx, ny, 1)`` (see :func:`~abff_vtk.interop.to_image_data`).
    gradient : bool
        Also write ``"grad"``.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import write_vti
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_vti(curve, pathlib.Path(tmp) / "field.vti", resolution=8)
    ...     out.stat().st_size > 0
    True
    """
    out = _output_path(path, ".vti")
    return _write(vtkXMLImageDataWriter(), to_image_data(curve, resolution, gradient=gradient), out)


def write_vtp(
    curve: CurveLike,
    path: str | os.PathLike,
    *,
    branches: BranchReport | None = None,
    points: PointsLike | None = None,
    expected: int = 1,
) -> Path:
    """Write the curve's certified branches (:func:`~abff_vtk.interop.zero_set_lines`) as VTK XML polylines (``.vtp``).

    Parameters
    ----------
    curve : ImplicitBSpline
    path : path-like
        Ends in ``.vtp``; its directory must exist.
    branches, points, expected
        As for :func:`~abff_vtk.interop.zero_set_lines`: pass a fit's ``result.report.branches`` so that
        the file labels the branches exactly as the fit's report does.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import write_vtp
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_vtp(curve, pathlib.Path(tmp) / "curve.vtp")
    ...     out.stat().st_size > 0
    True
    """
    out = _output_path(path, ".vtp")
    lines = zero_set_lines(curve, branches=branches, points=points, expected=expected)
    return _write(vtkXMLPolyDataWriter(), lines, out)
