"""A fitted curve as VTK / PyVista data: the sampled field image, the Lagrange mesh, the implicit function.

Coordinate convention: the curve lives in the ``z = 0`` plane of VTK's world
coordinates, with VTK's ``x``/``y`` equal to the curve's ``x``/``y`` (no flip,
no pixel units); a curve fitted to ``(x, y, z)`` points of a plane
``z = constant`` keeps that ``z`` in its metadata (:func:`curve_z`), and its
field image and polylines lie in that plane.  Image data are stored x fastest, so the array
``curve.evaluate_grid(xs, ys)`` (``[row = y, column = x]``) ravelled in C order
is exactly VTK's point order.

Axis order: a ``resolution`` is given like a coefficient grid ``size``, rows
first: ``(rows, columns)``, that is ``(ny, nx)`` samples along ``y`` and
``x`` (an int: the same on both axes).  The image it gives has VTK's
dimensions ``(nx, ny, 1)``, x first.

What lives here
---------------
:func:`as_curve`
    A curve from a curve, its dictionary or its JSON file (every function of
    :mod:`abff_vtk.interop` accepts the three).
:func:`to_image_data`
    ``f`` (and optionally ``grad f``) sampled exactly on a regular grid.
:func:`to_lagrange_grid`, :func:`to_implicit_function`
    The spline as an exact higher-order VTK mesh, and that mesh as a
    ``vtkImplicitFunction`` accepted by every VTK filter that takes one.
:func:`curve_from_field_data`
    The curve stored in a dataset's ``"abff_curve"`` field data.

The branches as polylines are in :mod:`abff_vtk.interop.vtk_lines`, the
``.vti`` / ``.vtp`` writers in :mod:`abff_vtk.interop.vtk_files`.

Why a Lagrange mesh is the implicit function
--------------------------------------------
Python cannot subclass ``vtkImplicitFunction`` (C++ never calls the Python
override) and ``vtkImplicitVolume`` interpolates an image linearly: even a
2048 x 2048 exact sample deviates from ``f`` by about ``2e-6`` on a typical
cubic curve.  On every knot interval a tensor-product B-spline of order ``K`` is
a polynomial of degree ``K - 1`` in ``x`` and in ``y``; a
``vtkLagrangeQuadrilateral`` of the same degree, whose equispaced nodes carry
the exact values of ``f``, therefore reproduces it *exactly*, and so does its
derivative.  :func:`to_implicit_function` wraps such a mesh (one cell per knot
interval, a few hundred cells) in ``vtkImplicitDataSet``; its deviation from
:meth:`ImplicitBSpline.evaluate` is rounding only (about ``1e-14`` relative).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
from vtkmodules.vtkCommonCore import vtkCommand, vtkPoints, vtkStringArray, vtkUnsignedCharArray
from vtkmodules.vtkCommonDataModel import (
    VTK_LAGRANGE_QUADRILATERAL,
    vtkBox,
    vtkCellArray,
    vtkDataObject,
    vtkImageData,
    vtkImplicitBoolean,
    vtkImplicitDataSet,
    vtkImplicitSum,
    vtkLagrangeQuadrilateral,
    vtkPlane,
    vtkUnstructuredGrid,
)
from vtkmodules.vtkCommonTransforms import vtkTransform

from ..basis import collocation_matrix
from ..errors import AbffError, CurveFormatError, InputError
from ..spline import ImplicitBSpline

if TYPE_CHECKING:  # PyVista is imported only by the functions that return its objects
    import pyvista as pv

    from .._types import CurveLike, ResolutionLike

__all__ = [
    "DEFAULT_RESOLUTION",
    "MAX_RESOLUTION",
    "as_curve",
    "curve_z",
    "to_image_data",
    "to_lagrange_grid",
    "to_implicit_function",
    "curve_from_field_data",
]

#: Samples per axis used when no resolution is given.
DEFAULT_RESOLUTION = 512
#: Largest accepted number of samples per axis.
MAX_RESOLUTION = 8192
#: Name of the field-data string array that carries the curve's JSON.
CURVE_FIELD = "abff_curve"


# ----------------------------------------------------------------- validation
def as_curve(curve: CurveLike) -> ImplicitBSpline:
    """Accept a curve, a curve dictionary or the path of a curve JSON file.

    Parameters
    ----------
    curve : ImplicitBSpline, mapping or path-like
        The curve itself, its :meth:`~ImplicitBSpline.to_dict` form, or a file
        written by :meth:`~ImplicitBSpline.save`.

    Returns
    -------
    ImplicitBSpline

    Raises
    ------
    CurveFormatError
        The dictionary or the file is not a valid curve.
    InputError
        Anything else.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import as_curve
    >>> c = ImplicitBSpline.from_function(lambda x, y: x - 0.5, order=3, size=(5, 5))
    >>> as_curve(c.to_dict()).shape
    (5, 5)
    """
    if isinstance(curve, ImplicitBSpline):
        return curve
    if isinstance(curve, Mapping):
        return ImplicitBSpline.from_dict(curve)
    if isinstance(curve, (str, os.PathLike)):
        return ImplicitBSpline.load(curve)
    raise InputError(
        f"expected an ImplicitBSpline (or its dict, or a curve JSON path), "
        f"got {type(curve).__name__}"
    )


def curve_z(curve: ImplicitBSpline) -> float:
    """The plane ``z`` a curve's VTK and PyVista outputs lie in: its metadata ``"z"``, else 0.

    :func:`abff_vtk.fit` records ``"z"`` when it was given ``(x, y, z)`` points
    in a plane ``z = constant`` (a PyVista mesh's points), so the polylines and
    the field image go back where the points were.

    Examples
    --------
    >>> import numpy as np
    >>> import abff_vtk
    >>> from abff_vtk.interop import curve_z
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> curve_z(abff_vtk.fit(np.c_[np.cos(t), np.sin(t), np.full(60, 3.0)], size=9).curve)
    3.0
    """
    z = curve.metadata.get("z") if isinstance(curve, ImplicitBSpline) else None
    if isinstance(z, bool) or not isinstance(z, (int, float)) or not np.isfinite(z):
        return 0.0
    return float(z)


def _resolution(resolution) -> tuple[int, int]:
    """``(rows, columns)`` = ``(ny, nx)`` from an int or a pair, each in ``[2, MAX_RESOLUTION]``."""
    values = (resolution, resolution) if np.ndim(resolution) == 0 else tuple(resolution)
    if len(values) != 2:
        raise InputError(
            f"resolution must be an int or a pair (rows ny, columns nx), got {resolution!r}"
        )
    out = []
    for v in values:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise InputError(f"resolution must hold integers, got {resolution!r}")
        if not 2 <= int(v) <= MAX_RESOLUTION:
            raise InputError(
                f"resolution must be between 2 and {MAX_RESOLUTION} samples per axis, "
                f"got {resolution!r}"
            )
        out.append(int(v))
    return out[0], out[1]


def _as_point_array(points) -> np.ndarray:
    """``(N, 2)`` float64 from an array or a list of arrays (contours)."""
    if isinstance(points, (list, tuple)) and points and np.ndim(points[0]) == 2:
        parts = [_as_point_array(p) for p in points]
        return np.concatenate(parts, axis=0)
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"points must be numeric (N, 2) arrays: {exc}") from exc
    if pts.ndim == 2 and pts.shape[1] == 3:
        pts = pts[:, :2]
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
        raise InputError(f"points must have shape (N, 2) with N >= 1, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("points must be finite")
    return pts


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {value!r}")
    return int(value)


class _ErrorMessages:
    """Collects the messages of a VTK object's ``ErrorEvent`` (VTK calls it with the text)."""

    CallDataType = "string0"  # tells VTK's Python wrapping to pass the message

    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(self, obj, event, message) -> None:
        self.messages.append(str(message).strip())


def _run(algorithm) -> None:
    """``Update()`` a VTK algorithm, turning its VTK errors into :class:`AbffError`.

    Pure VTK (no PyVista), so that the pipeline algorithms work in any VTK,
    ParaView's own included: the algorithm's and its executive's
    ``ErrorEvent`` are observed while it runs.
    """
    errors = _ErrorMessages()
    watched = [algorithm, algorithm.GetExecutive()]
    tags = [obj.AddObserver(vtkCommand.ErrorEvent, errors) for obj in watched]
    try:
        algorithm.Update()
    finally:
        for obj, tag in zip(watched, tags, strict=True):
            obj.RemoveObserver(tag)
    if errors.messages:
        raise AbffError(f"{algorithm.GetClassName()} failed: {'; '.join(errors.messages)}")


def _pyvista():
    """PyVista, imported on first use (the VTK algorithms and ParaView's plugin never need it)."""
    import pyvista

    return pyvista


def _vtk_array(values, name: str):
    """A named VTK data array holding a copy of ``values`` (1-D, or ``(N, components)``)."""
    array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
    array.SetName(name)
    return array


def _vtk_points(xy: np.ndarray, z: float = 0.0) -> vtkPoints:
    """``vtkPoints`` (double) at ``(x, y, z)``."""
    xyz = np.full((len(xy), 3), float(z))
    xyz[:, :2] = xy
    points = vtkPoints()
    points.SetDataTypeToDouble()
    points.SetData(_vtk_array(xyz, "Points"))
    return points


def _vtk_cells(sizes, connectivity) -> vtkCellArray:
    """A ``vtkCellArray`` of cells with ``sizes`` points each, ``connectivity`` one after another."""
    offsets = np.r_[0, np.cumsum(np.asarray(sizes, dtype=np.int64))].astype(np.int64)
    cells = vtkCellArray()
    cells.SetData(
        numpy_to_vtkIdTypeArray(offsets, deep=True),
        numpy_to_vtkIdTypeArray(np.ascontiguousarray(connectivity, dtype=np.int64), deep=True),
    )
    return cells


def _curve_json(curve: ImplicitBSpline) -> str:
    """The curve's JSON text, as the field data ``"abff_curve"`` holds it."""
    return json.dumps(curve.to_dict())


def _attach_curve(dataset, curve: ImplicitBSpline, text: str | None = None) -> None:
    """Store the curve's JSON in the field data, so a file remembers its curve.

    ``text`` is :func:`_curve_json` of ``curve`` when the caller has it already
    (the outputs of one curve share one serialisation).
    """
    array = vtkStringArray()
    array.SetName(CURVE_FIELD)
    array.InsertNextValue(_curve_json(curve) if text is None else text)
    dataset.GetFieldData().AddArray(array)


# ------------------------------------------------------------- sampled field
def _sample_axes(curve: ImplicitBSpline, nx: int, ny: int):
    xmin, xmax, ymin, ymax = curve.domain
    sx = (xmax - xmin) / (nx - 1)
    sy = (ymax - ymin) / (ny - 1)
    # exactly VTK's point coordinates: origin + index * spacing
    return xmin + sx * np.arange(nx), ymin + sy * np.arange(ny), (sx, sy)


def to_image_data(
    curve: CurveLike, resolution: ResolutionLike = DEFAULT_RESOLUTION, *, gradient: bool = False
) -> pv.ImageData:
    """Sample ``f`` exactly on a regular grid spanning the curve's domain.

    Parameters
    ----------
    curve : ImplicitBSpline
        The curve (or anything :func:`as_curve` accepts).
    resolution : int or (int, int)
        Samples ``(rows, columns)``, that is ``(ny, nx)``: rows along ``y``
        first, like a coefficient grid's ``size``; an int uses the same count
        on both axes.  Each between 2 and :data:`MAX_RESOLUTION`.
    gradient : bool
        Also store ``grad f`` as the 3-component point vectors ``"grad"``
        (``z`` component 0).

    Returns
    -------
    pyvista.ImageData
        Dimensions ``(nx, ny, 1)`` (VTK's order, x first), origin
        ``(xmin, ymin, z)`` (``z``: :func:`curve_z`, 0 unless the curve was
        fitted to points in another plane), point data ``"f"`` (active scalars) and
        optionally ``"grad"``; the field data ``"abff_curve"`` holds the
        curve's JSON.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import to_image_data
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x + y, order=3, size=(5, 5))
    >>> image = to_image_data(curve, resolution=(2, 3))   # 2 rows (y) of 3 columns (x)
    >>> image.dimensions
    (3, 2, 1)
    >>> bool(np.allclose(image["f"], [0.0, 0.5, 1.0, 1.0, 1.5, 2.0]))    # x fastest
    True
    """
    curve = as_curve(curve)
    ny, nx = _resolution(resolution)
    image = _sampled_image(curve, nx, ny, gradient=gradient)
    _attach_curve(image, curve)
    return _pyvista().wrap(image)


def _sampled_image(curve: ImplicitBSpline, nx: int, ny: int, *, gradient: bool) -> vtkImageData:
    """:func:`to_image_data` without the curve's JSON, as a plain ``vtkImageData``.

    Checked arguments, ``nx`` columns; VTK only (the pipeline algorithms use it).
    """
    xs, ys, (sx, sy) = _sample_axes(curve, nx, ny)
    image = vtkImageData()
    image.SetDimensions(nx, ny, 1)
    image.SetSpacing(sx, sy, 1.0)
    image.SetOrigin(xs[0], ys[0], curve_z(curve))
    coef = curve.coefficients
    ax = collocation_matrix(xs, curve.knots_x, curve.order)
    ay = collocation_matrix(ys, curve.knots_y, curve.order)
    point_data = image.GetPointData()
    point_data.SetScalars(_vtk_array(np.asarray(ay @ (ax @ coef.T).T).ravel(), "f"))
    if gradient:
        dx = collocation_matrix(xs, curve.knots_x, curve.order, 1)
        dy = collocation_matrix(ys, curve.knots_y, curve.order, 1)
        gx = np.asarray(ay @ (dx @ coef.T).T).ravel()
        gy = np.asarray(dy @ (ax @ coef.T).T).ravel()
        point_data.AddArray(_vtk_array(np.column_stack([gx, gy, np.zeros_like(gx)]), "grad"))
    return image


# ------------------------------------------------------ implicit function
def _lagrange_local_ids(degree: int, row: int) -> np.ndarray:
    """Grid offsets of a Lagrange cell's nodes, in VTK's node order."""
    ids = np.empty((degree + 1) ** 2, dtype=np.int64)
    for j in range(degree + 1):
        for i in range(degree + 1):
            ids[vtkLagrangeQuadrilateral.PointIndexFromIJK(i, j, [degree, degree])] = j * row + i
    return ids


def to_lagrange_grid(curve: CurveLike) -> pv.UnstructuredGrid:
    """The spline as an exact mesh of Lagrange quadrilaterals, one per knot interval.

    Each cell has degree ``order - 1`` and its equispaced nodes carry the exact
    values of ``f`` (point scalars ``"f"``), so VTK's cell interpolation
    reproduces the spline and its gradient to rounding everywhere in the domain.

    Parameters
    ----------
    curve : ImplicitBSpline

    Returns
    -------
    pyvista.UnstructuredGrid
        ``VTK_LAGRANGE_QUADRILATERAL`` cells in the ``z = 0`` plane.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import to_lagrange_grid
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x * y, order=4, size=(6, 7))
    >>> grid = to_lagrange_grid(curve)
    >>> grid.n_cells, grid.n_points     # 4 x 3 knot intervals, cubic cells
    (12, 130)
    """
    return _pyvista().wrap(_lagrange_grid(as_curve(curve)))


def _lagrange_grid(curve: ImplicitBSpline) -> vtkUnstructuredGrid:
    """:func:`to_lagrange_grid` as a plain ``vtkUnstructuredGrid`` (VTK only)."""
    degree = curve.order - 1
    m, n = curve.shape
    cells_x, cells_y = n - curve.order + 1, m - curve.order + 1
    xmin, xmax, ymin, ymax = curve.domain
    xs = np.linspace(xmin, xmax, cells_x * degree + 1)
    ys = np.linspace(ymin, ymax, cells_y * degree + 1)
    values = curve.evaluate_grid(xs, ys)
    X, Y = np.meshgrid(xs, ys)
    points = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    local = _lagrange_local_ids(degree, xs.size)
    corner = (
        np.arange(cells_y)[:, None] * degree * xs.size + np.arange(cells_x)[None, :] * degree
    ).ravel()
    connectivity = corner[:, None] + local[None, :]
    types = vtkUnsignedCharArray()
    types.SetNumberOfValues(corner.size)
    types.Fill(VTK_LAGRANGE_QUADRILATERAL)
    grid = vtkUnstructuredGrid()
    grid.SetPoints(_vtk_points(points[:, :2]))
    grid.SetCells(types, _vtk_cells(np.full(corner.size, local.size), connectivity.ravel()))
    grid.GetPointData().SetScalars(_vtk_array(values.ravel(), "f"))
    _attach_curve(grid, curve)
    return grid


def to_implicit_function(curve: CurveLike, *, out_value: float | None = None) -> vtkImplicitSum:
    """The curve's field ``f(x, y)`` as a ``vtkImplicitFunction``.

    Construction: ``vtkImplicitDataSet`` over :func:`to_lagrange_grid` (exact
    to rounding inside the domain, value and gradient), plus the distance from
    the domain (``vtkBox``, clipped at 0 by a ``vtkImplicitBoolean``), in a
    ``vtkImplicitSum``; every part has a ``vtkTransform`` that projects points
    onto ``z = 0``, so in 3-D the function is the cylinder ``F(x, y, z) = f(x, y)``
    with ``dF/dz = 0``.  Outside the domain the value is the curve's
    :attr:`~abff_vtk.ImplicitBSpline.outside_value` plus the distance from the
    domain, as :meth:`abff_vtk.ImplicitBSpline.evaluate` gives: positive, growing,
    with no spurious zero crossing; the gradient there points away from the domain.

    Parameters
    ----------
    curve : ImplicitBSpline
    out_value : float, optional
        The value just outside the domain, from which it grows with the distance
        (default: the curve's ``outside_value``; another value departs from
        ``evaluate``).

    Returns
    -------
    vtkmodules.vtkCommonDataModel.vtkImplicitSum
        Usable with ``vtkCutter``, ``vtkClipPolyData``, ``vtkClipDataSet``,
        ``vtkExtractGeometry``, ``vtkSampleFunction``, ``vtkImplicitBoolean`` …

    Notes
    -----
    Each evaluation locates the containing cell (about 8 microseconds).  To
    sample a regular grid, :func:`to_image_data` is much faster and gives the
    same values.  Like ``vtkImplicitVolume``, the object keeps per-call scratch
    buffers, so do not evaluate one instance from several threads at once.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import to_implicit_function
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> function = to_implicit_function(curve)
    >>> round(function.FunctionValue(0.5, 0.0, 7.0), 12)   # any z: a cylinder
    0.0
    >>> [round(g, 12) for g in function.FunctionGradient(0.5, 0.0, 0.0)]
    [1.0, 0.0, 0.0]
    >>> outside = [[3.0, 0.0]]                              # as evaluate, outside the domain
    >>> round(function.FunctionValue(3.0, 0.0, 0.0) - float(curve.evaluate(outside)[0]), 9)
    0.0
    """
    curve = as_curve(curve)
    if out_value is None:
        out_value = curve.outside_value
    elif not np.isfinite(out_value):
        raise InputError(f"out_value must be a finite number, got {out_value!r}")
    projection = vtkTransform()
    projection.Scale(1.0, 1.0, 0.0)
    field = vtkImplicitDataSet()
    field.SetDataSet(_lagrange_grid(curve))
    field.SetOutValue(float(out_value))
    field.SetOutGradient(0.0, 0.0, 0.0)
    field.SetTransform(projection)
    x0, x1, y0, y1 = curve.domain
    box = vtkBox()  # signed distance from the domain's rectangle (z is projected to 0)
    box.SetBounds(x0, x1, y0, y1, -1.0, 1.0)
    box.SetTransform(projection)
    zero = vtkPlane()  # 0 everywhere once z is projected to 0
    zero.SetNormal(0.0, 0.0, 1.0)
    zero.SetOrigin(0.0, 0.0, 0.0)
    zero.SetTransform(projection)
    clipped = vtkImplicitBoolean()  # max(box, 0): the distance from the domain
    clipped.SetOperationTypeToIntersection()
    clipped.AddFunction(box)
    clipped.AddFunction(zero)
    # vtkImplicitBoolean (VTK 9.7) returns the negated gradient of the function it picks;
    # a second one restores it (and stays right if a later VTK changes that)
    distance = vtkImplicitBoolean()
    distance.SetOperationTypeToIntersection()
    distance.AddFunction(clipped)
    function = vtkImplicitSum()
    function.SetNormalizeByWeight(False)
    function.AddFunction(field, 1.0)
    function.AddFunction(distance, 1.0)
    # the parts must live as long as the sum (VTK holds references; Python keeps them too)
    function._parts = (field, distance, clipped, box, zero, projection)
    return function


#: What the implicit function of a pipeline algorithm is before its first curve.
NOT_FITTED_VALUE = 1.0


def _constant_function(value: float) -> vtkPlane:
    """An implicit function equal to ``value`` everywhere, with gradient 0 (VTK only).

    A plane ``z = -value`` seen through the projection onto ``z = 0``: every
    point is at height ``value`` above it.
    """
    projection = vtkTransform()
    projection.Scale(1.0, 1.0, 0.0)
    plane = vtkPlane()
    plane.SetNormal(0.0, 0.0, 1.0)
    plane.SetOrigin(0.0, 0.0, -float(value))
    plane.SetTransform(projection)
    return plane


class _FunctionHolder:
    """One ``vtkImplicitSum`` whose single term is swapped for each new curve.

    VTK filters keep the function object they were given: a ``vtkCutter``
    or ``vtkClipPolyData`` made with :attr:`function` before a fit follows
    every later curve, because the sum's ``GetMTime`` includes its terms and
    swapping the term calls ``Modified()``.  The sum has weight 1 and no
    normalisation, so its values and gradients are those of
    :func:`to_implicit_function` exactly; before the first curve it is
    :data:`NOT_FITTED_VALUE` everywhere (outside: no zero to cut, nothing inside).
    """

    def __init__(self) -> None:
        self.function = vtkImplicitSum()
        self.function.SetNormalizeByWeight(False)
        self.curve: ImplicitBSpline | None = None
        self._term = _constant_function(NOT_FITTED_VALUE)
        self.function.AddFunction(self._term, 1.0)

    def follow(self, curve: ImplicitBSpline) -> None:
        """Make the function that of ``curve`` (nothing changes, MTime included, for the same curve)."""
        if curve is self.curve:
            return
        term = to_implicit_function(curve)
        self.function.RemoveAllFunctions()
        self.function.AddFunction(term, 1.0)
        self.curve, self._term = curve, term  # the Python side keeps its parts alive too


# ------------------------------------------------------------ field data
def curve_from_field_data(dataset: vtkDataObject) -> ImplicitBSpline:
    """Recover the curve stored in a dataset's ``"abff_curve"`` field data.

    Raises
    ------
    CurveFormatError
        The dataset carries no (valid) curve.
    """
    array = dataset.GetFieldData().GetAbstractArray(CURVE_FIELD)
    if array is None or array.GetNumberOfValues() < 1:
        raise CurveFormatError(f'the dataset has no "{CURVE_FIELD}" field data')
    try:
        data = json.loads(array.GetValue(0))
    except json.JSONDecodeError as exc:
        raise CurveFormatError(f'"{CURVE_FIELD}" is not valid JSON: {exc}') from exc
    return ImplicitBSpline.from_dict(data)
