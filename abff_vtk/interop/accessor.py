"""The ``abff`` namespace of PyVista data sets: ``mesh.abff.fit(...)``, ``image.abff.fit(level=...)``.

PyVista (0.48 and later) lets a package add a namespace to its data sets
(:func:`pyvista.register_dataset_accessor`, the pandas/xarray accessor
pattern).  Importing this module registers two:

* on :class:`pyvista.PolyData`, :class:`PolyDataAccessor`: the mesh's
  contours (each line or polyline cell a contour, as ``vtkContourFilter``
  makes them, joined or not; else each polygon cell, as ``pv.Circle()`` or
  ``pv.Polygon()`` hold them; else all points in their order) fitted by
  :func:`abff_vtk.fit` with one curve;
* on :class:`pyvista.ImageData`, :class:`ImageDataAccessor`: the contours of
  a point scalar at a level, extracted by
  :func:`abff_vtk.extraction.extract_contours` in the image's world
  coordinates and fitted as ``abff-vtk fit IMAGE`` fits a picture's
  (the picture's size search, a contour simplified further when its fit
  would keep an additional branch).

Both return the :class:`~abff_vtk.FitResult`, and both read back the curve a
data set carries (``mesh.abff.curve``: the field data ``"abff_curve"`` of
every data set abff-vtk makes, and of ``pyvista.read("curve.json")``).

An installed abff-vtk declares this module in the ``pyvista.accessors``
entry-point group, so ``mesh.abff`` works after ``import pyvista`` alone
(PyVista imports the module the first time the name is looked up); from a
source tree without the entry points, ``import abff_vtk.interop.accessor``
(which registers the reader of :mod:`abff_vtk.interop.reader` too).

The points keep their ``z``: the mesh must lie in a plane ``z = constant``
(to :data:`abff_vtk.points.PLANAR_TOLERANCE` of its extent), which the
curve's metadata records as ``"z"`` and its outputs go back to; a mesh that
is not planar is refused with an :class:`~abff_vtk.errors.InputError`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv

from ..errors import InputError
from ..fitting.options import DEFAULT_MARGIN, ABFFOptions, AFOptions
from ..fitting.pictures import DEFAULT_TOLERANCE_PX
from ..fitting.result import FitResult
from ..spline import ImplicitBSpline
from .vtk_data import curve_from_field_data
from .vtk_lines import _join_polylines

if TYPE_CHECKING:
    from .._types import SizeLike
    from ..extraction import ExtractionResult

__all__ = ["PolyDataAccessor", "ImageDataAccessor", "ACCESSOR_NAME"]

#: The namespace: ``mesh.abff``.
ACCESSOR_NAME = "abff"


class _CurveReader:
    """What both accessors share: the data set, and the curve it carries."""

    def __init__(self, mesh) -> None:
        self._mesh = mesh

    @property
    def curve(self) -> ImplicitBSpline:
        """The curve stored in the data set's field data ``"abff_curve"``.

        Every data set abff-vtk makes carries it (:func:`pyvista.read` of a
        curve ``.json``, ``curve.to_polydata()``, the ``.vti`` / ``.vtp``
        files, the VTK filters' outputs).

        Raises
        ------
        CurveFormatError
            The data set carries no (valid) curve.
        """
        return curve_from_field_data(self._mesh)


@pv.register_dataset_accessor(ACCESSOR_NAME, pv.PolyData)
class PolyDataAccessor(_CurveReader):
    """``mesh.abff``: fit the contours of a :class:`pyvista.PolyData`.

    Examples
    --------
    >>> import pyvista as pv
    >>> import abff_vtk.interop.accessor  # registers mesh.abff (an installed abff-vtk needs not)
    >>> result = pv.Circle(radius=2.0, resolution=60).abff.fit(size=9)
    >>> result.report.branches.count, result.curve.metadata["z"]
    (1, 0.0)
    """

    def contours(self) -> list[np.ndarray]:
        """The contours :meth:`fit` fits: ``(N, 3)`` arrays, in order along each outline.

        Each line or polyline cell is a contour (two-point line segments, as
        ``vtkContourFilter`` leaves them, are joined end to end first); without
        lines each polygon cell is one; without either, all points in their
        stored order are one contour.  A closing repeat of the first point is
        dropped.

        Raises
        ------
        InputError
            The mesh has no points, or is a surface (polygons sharing points):
            pass its boundary instead.
        """
        return _polydata_contours(self._mesh)

    def fit(
        self,
        method: str = "abff",
        *,
        order: int = 3,
        size: SizeLike = (17, 17),
        options: ABFFOptions | AFOptions | None = None,
        margin: float = DEFAULT_MARGIN,
        measure: bool = True,
        check_outline: bool = True,
        metadata: dict | None = None,
    ) -> FitResult:
        """Fit one curve to the mesh's :meth:`contours` with :func:`abff_vtk.fit`.

        The arguments are those of :func:`abff_vtk.fit`.  The mesh must lie in
        a plane ``z = constant``: the curve is fitted in the x-y plane and its
        metadata keeps ``"z"``.

        Returns
        -------
        FitResult

        Raises
        ------
        InputError
            No usable contour, points that are not planar, or a bad option.
        FitError
            The fit could not produce a valid curve.
        """
        from ..fitting.api import fit

        contours = self.contours()
        return fit(
            contours if len(contours) > 1 else contours[0], method, order=order, size=size,
            options=options, margin=margin, measure=measure, check_outline=check_outline,
            metadata=metadata,
        )  # fmt: skip


@pv.register_dataset_accessor(ACCESSOR_NAME, pv.ImageData)
class ImageDataAccessor(_CurveReader):
    """``image.abff``: fit the contours of a 2-D :class:`pyvista.ImageData`'s point scalar.

    The contours are those of ``abff-vtk fit IMAGE`` (see
    :mod:`abff_vtk.extraction`), in the image's world coordinates: point
    ``(i, j)`` of the image at ``(x, y)`` as VTK places it, y growing with
    ``j`` (upwards; the curve's metadata says so in ``"y_axis"``), and the
    image's ``z`` kept as ``"z"``.

    Examples
    --------
    >>> import numpy as np
    >>> import pyvista as pv
    >>> import abff_vtk.interop.accessor  # registers image.abff (an installed abff-vtk needs not)
    >>> image = pv.ImageData(dimensions=(64, 48, 1), spacing=(0.5, 0.5, 1.0))
    >>> x, y = image.points[:, 0], image.points[:, 1]
    >>> image["height"] = 1.0 - np.hypot(x - 16, y - 12) / 8   # a cone: 0 on a circle r = 8
    >>> result = image.abff.fit(level=0.0)
    >>> result.report.branches.count, round(float(np.median(np.hypot(
    ...     *(result.report.branches.components[0] - (16, 12)).T))), 1)
    (1, 8.0)
    """

    def extract(
        self,
        level: float | None = None,
        *,
        scalars: str | None = None,
        invert: bool | None = None,
        contours: str = "largest",
        min_area: float | None = None,
        holes: bool = True,
        min_width: float | None = None,
        tolerance_px: float = DEFAULT_TOLERANCE_PX,
    ) -> ExtractionResult:
        """The contours :meth:`fit` fits: an :class:`~abff_vtk.extraction.ExtractionResult`.

        Parameters are those of :meth:`fit`'s extraction.
        """
        from ..fitting.pictures import check_tolerance_px

        tolerance_px = check_tolerance_px(tolerance_px)
        return _image_extraction(
            self._mesh, scalars, level=level, invert=invert, contours=contours,
            min_area=min_area, holes=holes,
            min_width=2.0 * tolerance_px if min_width is None else min_width,
        )  # fmt: skip

    def fit(
        self,
        level: float | None = None,
        *,
        scalars: str | None = None,
        method: str = "abff",
        order: int = 3,
        size: SizeLike | None = None,
        options: ABFFOptions | AFOptions | None = None,
        invert: bool | None = None,
        contours: str = "largest",
        min_area: float | None = None,
        holes: bool = True,
        min_width: float | None = None,
        tolerance_px: float = DEFAULT_TOLERANCE_PX,
    ) -> FitResult:
        """Fit the contours of a point scalar at ``level``, as ``abff-vtk fit IMAGE`` does.

        Parameters
        ----------
        level : float, optional
            The iso-level: the objects are where the scalar is above it (below
            with ``invert=True``).  By default Otsu's threshold (half-way for a
            two-valued mask).
        scalars : str, optional
            The point array (one component); default the active scalars.
        method, order, options :
            As :func:`abff_vtk.fit`.
        size : int, (m, n), "MxN", AutoSize or "auto", optional
            The grid; by default the picture's size search (``"auto"`` from
            17 x 17 up to one knot interval per 3 pixels of the contours'
            extent, to an RMS distance of half ``tolerance_px`` pixels).
        invert, contours, min_area, holes, min_width :
            The extraction's options, as ``abff-vtk fit IMAGE`` takes them
            (``--invert``, ``--all-contours``, ``--min-area`` in world
            units^2, ``--no-holes``, ``--min-width`` in pixels; default twice
            ``tolerance_px``); see
            :func:`abff_vtk.extraction.extract_contours`.
        tolerance_px : float
            The fidelity tolerance in pixels (``--tolerance-px``).

        Returns
        -------
        FitResult
            One curve: a single contour is fitted (and simplified further when
            its fit would keep an additional branch, see
            :func:`abff_vtk.fitting.pictures.fit_picture_contour`); several
            (holes, ``contours="all"``) are fitted together, and simplified
            further the same way (:func:`~abff_vtk.fitting.pictures.fit_picture_curve`).

        Raises
        ------
        InputError
            Not a 2-D image, no such scalars, several components, a rotated
            image, a bad option.
        ExtractionError
            No contour at the level.
        """
        from ..fitting.options import check_fit_options
        from ..fitting.pictures import check_tolerance_px, fit_picture_contour, fit_picture_curve

        tolerance_px = check_tolerance_px(tolerance_px)
        checked = check_fit_options(
            method=method, order=order, size="auto" if size is None else size, options=options
        )
        keywords: dict[str, Any] = {"method": checked["method"], "order": checked["order"]}
        if checked["options"] is not None:
            chosen = checked["options"]
            keywords.update({f.name: getattr(chosen, f.name) for f in dataclasses.fields(chosen)})
        found = self.extract(
            level, scalars=scalars, invert=invert, contours=contours, min_area=min_area,
            holes=holes, min_width=min_width, tolerance_px=tolerance_px,
        )  # fmt: skip
        if len(found) == 1:
            fitted = fit_picture_contour(found, 0, tolerance_px=tolerance_px, size=size, **keywords)
        else:
            fitted = fit_picture_curve(found, tolerance_px=tolerance_px, size=size, **keywords)
        return _in_image_frame(fitted.result, self._mesh)


# --------------------------------------------------------------- PolyData
def _cells(connectivity: np.ndarray) -> list[np.ndarray]:
    """The point ids of each cell of a padded VTK cell array ``[n, id, ..., n, id, ...]``."""
    cells, i = [], 0
    while i < len(connectivity):
        n = int(connectivity[i])
        cells.append(connectivity[i + 1 : i + 1 + n].astype(np.int64))
        i += n + 1
    return cells


def _joined_lines(mesh: pv.PolyData) -> list[np.ndarray]:
    """The line cells as polylines: two-point segments (line soup) joined end to end first."""
    cells = _cells(np.asarray(mesh.lines))
    if all(len(c) >= 3 for c in cells):
        return cells
    lines = pv.PolyData(mesh.points, lines=mesh.lines)
    with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
        # vtkStripper joins the segments, up to its largest strip; _join_polylines the rest
        stripped = lines.strip(join=True, max_length=100000, pass_point_ids=True)
    ids = np.asarray(stripped.point_data["vtkOriginalPointIds"], dtype=np.int64)
    return _join_polylines([ids[c] for c in _cells(np.asarray(stripped.lines))])


def _polydata_contours(mesh: pv.PolyData) -> list[np.ndarray]:
    if mesh.n_points == 0:
        raise InputError("the PolyData has no points: nothing to fit")
    points = np.asarray(mesh.points)
    if mesh.n_lines:
        cells = _joined_lines(mesh)
    elif mesh.n_faces:
        cells = _cells(np.asarray(mesh.faces))
        shared = np.bincount(np.concatenate(cells), minlength=mesh.n_points).max()
        if shared > 1:
            raise InputError(
                "the PolyData is a surface (its polygons share points), not outlines: fit its "
                "boundary, e.g. mesh.extract_feature_edges(boundary_edges=True, "
                "feature_edges=False, manifold_edges=False, non_manifold_edges=False)"
            )
    else:
        return [points]
    contours = []
    for cell in cells:
        if len(cell) > 1 and cell[0] == cell[-1]:
            cell = cell[:-1]
        contours.append(points[cell])
    if not contours:
        raise InputError("the PolyData has no line or polygon cell with points")
    return contours


# --------------------------------------------------------------- ImageData
def _image_extraction(image: pv.ImageData, scalars: str | None, **options):
    """The contours of a 2-D image's point scalar, in its world coordinates."""
    from ..extraction import extract_contours

    nx, ny, nz = image.dimensions
    if nz != 1 or nx < 2 or ny < 2:
        raise InputError(
            f"image.abff.fit needs a 2-D image, dimensions (nx, ny, 1); got {(nx, ny, nz)}: "
            "take a slice first, e.g. image.slice_index(z=0) or image.extract_subset(...)"
        )
    if not np.allclose(image.direction_matrix, np.eye(3)):
        raise InputError(
            "the image is rotated (its direction matrix is not the identity): resample it onto "
            "an axis-aligned image first"
        )
    name = scalars if scalars is not None else image.active_scalars_name
    if name is None:
        raise InputError(
            "the image has no active point scalars: pass scalars='NAME' (one of "
            f"{list(image.point_data.keys())})"
        )
    if name not in image.point_data:
        raise InputError(
            f"the image has no point array {name!r}: choose one of {list(image.point_data.keys())}"
        )
    values = np.asarray(image.point_data[name])
    if values.ndim != 1:
        raise InputError(
            f"point array {name!r} has {values.shape[1]} components: fit one, e.g. "
            f"image['{name}_0'] = image['{name}'][:, 0] and scalars='{name}_0'"
        )
    x0, y0, _ = image.GetPoint(0)  # world position of point (i, j) = (0, 0), extent included
    sx, sy, _ = image.spacing
    return extract_contours(
        values.reshape(ny, nx),  # x fastest: row j, column i
        pixel_spacing=(sx, sy),
        origin=(x0, y0),
        source=f"the ImageData's point array {name!r}",
        **options,
    )


def _in_image_frame(result: FitResult, image: pv.ImageData) -> FitResult:
    """``result`` with its curve's metadata saying that y is VTK's (up) and where the image lies."""
    curve = result.curve
    metadata = {
        **curve.metadata,
        "y_axis": "up (VTK world: y grows with the image's j index)",
        "z": float(image.GetPoint(0)[2]),
    }
    curve = ImplicitBSpline(curve.order, curve.knots_x, curve.knots_y, curve.coefficients, metadata)
    return dataclasses.replace(result, curve=curve)


# ``pyvista.read("curve.json")`` makes the data sets ``mesh.abff.curve`` reads: one import
# registers both (an installed abff-vtk registers them through its entry points anyway)
from . import reader as _reader  # noqa: E402, F401
