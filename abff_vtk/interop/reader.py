"""``pyvista.read("curve.json")``: curve files as PyVista polylines of their zero set.

PyVista (0.48 and later) has a registry of readers for file extensions that
VTK does not read (:func:`pyvista.register_reader`, and the
``pyvista.readers`` entry-point group).  :func:`read_curve` is abff-vtk's
reader of its curve files (the ``abff-vtk.implicit-bspline`` JSON format):
the certified zero set, one polyline per branch, with the curve in the field
data ``"abff_curve"`` and its metadata as field data arrays.

PyVista picks a reader by the file's last suffix, so the reader is
registered for ``.json``: in an environment where abff-vtk is installed,
``pyvista.read`` reads every ``.json`` file as a curve, and refuses others
with a :class:`~abff_vtk.errors.CurveFormatError` that says so (PyVista has
no reader of its own for ``.json``).  An installed abff-vtk declares
:func:`read_curve` in the ``pyvista.readers`` entry-point group, so
``pyvista.read`` finds it after ``import pyvista`` alone; importing this
module (or :mod:`abff_vtk.interop.accessor`) registers it and the ``abff``
accessor too, for a source tree without the entry points.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv

from ..errors import CurveFormatError
from ..spline import FORMAT_NAME, ImplicitBSpline
from .vtk_data import CURVE_FIELD

if TYPE_CHECKING:
    from .._types import ResolutionLike

__all__ = ["read_curve", "CURVE_EXTENSION"]

#: The file extension the reader is registered for.
CURVE_EXTENSION = ".json"


def read_curve(
    path: str | os.PathLike, *, resolution: ResolutionLike | None = None, expected: int = 1
) -> pv.PolyData:
    """Read a curve ``.json`` file as the polylines of its zero set (what ``pyvista.read`` does).

    Parameters
    ----------
    path : path-like
        A curve file written by :meth:`abff_vtk.ImplicitBSpline.save` (or
        ``abff-vtk fit -o``).
    resolution : int or (int, int), optional
        ``None``: the certified vertices; otherwise the branches resampled
        onto the curve one spacing of a ``(ny, nx)`` grid apart (see
        :meth:`abff_vtk.ImplicitBSpline.to_polydata`).  ``pyvista.read``
        passes it on: ``pv.read("c.json", resolution=512)``.
    expected : int
        How many branches are main ones (the longest); the others are
        labelled ``"additional"``.

    Returns
    -------
    pyvista.PolyData
        One polyline per branch (cell data ``"branch_id"``, ``"additional"``,
        ``"closed"``; point data ``"f"``) in the plane ``z`` of the curve's
        metadata (0 unless it was fitted to points of another plane).  Field
        data: the curve's JSON ``"abff_curve"`` (``mesh.abff.curve`` reads it
        back) and each metadata entry that is text, a number, a flag or a
        list of numbers, under its own name (``"coordinates"``, ``"z"``...).

    Raises
    ------
    CurveFormatError
        The file cannot be read or is not a valid curve (a ``.json`` of some
        other kind).

    Examples
    --------
    >>> import os, tempfile
    >>> import pyvista as pv
    >>> from abff_vtk import ImplicitBSpline
    >>> import abff_vtk.interop.reader  # registers .json and mesh.abff (installed: not needed)
    >>> c = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                   size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> c = ImplicitBSpline(c.order, c.knots_x, c.knots_y, c.coefficients, {"units": "mm"})
    >>> path = os.path.join(tempfile.mkdtemp(), "circle.json")
    >>> c.save(path)
    >>> lines = pv.read(path)
    >>> lines.n_cells, str(lines.field_data["units"][0]), lines.abff.curve.shape
    (1, 'mm', (7, 7))
    """
    try:
        curve = ImplicitBSpline.load(path)
    except CurveFormatError as exc:
        why = _not_a_curve(path) or str(exc)
        raise CurveFormatError(
            f"{why} (pyvista.read reads .json files as abff-vtk curves: abff-vtk registered "
            "that reader)"
        ) from exc
    lines = curve.to_polydata(resolution, expected=expected)
    _metadata_fields(lines, curve.metadata)
    return lines


def _not_a_curve(path) -> str | None:
    """Why a readable JSON file is no curve at all (another format), or None."""
    name = os.fsdecode(os.fspath(path))
    try:
        with open(name, encoding="utf-8") as stream:
            data = json.load(stream)
    except (OSError, ValueError, RecursionError):
        return None  # unreadable or not JSON: the curve reader's message says so
    if isinstance(data, Mapping) and data.get("format") == FORMAT_NAME:
        return None  # a curve, but a malformed one: the curve reader's message says where
    got = f'its "format" is {data.get("format")!r}' if isinstance(data, Mapping) else (
        f"it holds a JSON {type(data).__name__}"
    )  # fmt: skip
    return f'{name!r} is not an abff-vtk curve file ({got}, not "{FORMAT_NAME}")'


def _metadata_fields(dataset, metadata: Mapping) -> None:
    """Each simple metadata entry (text, number, flag, list of numbers) as a field data array."""
    for key, value in metadata.items():
        if key == CURVE_FIELD:
            continue
        if isinstance(value, str):
            dataset.field_data[key] = [value]
        elif isinstance(value, (bool, int, float)):
            dataset.field_data[key] = np.array([value])
        elif (
            isinstance(value, list)
            and value
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            dataset.field_data[key] = np.array(value, dtype=float)


pv.register_reader(CURVE_EXTENSION, read_curve)

# the data sets it returns carry their curve, which ``mesh.abff.curve`` reads: one import
# registers both (an installed abff-vtk registers them through its entry points anyway)
from . import accessor as _accessor  # noqa: E402, F401
