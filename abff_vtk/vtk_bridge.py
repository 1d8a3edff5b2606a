"""A fitted curve as VTK / PyVista data: sampled field, implicit function, polylines, files.

Coordinate convention: the curve lives in the ``z = 0`` plane of VTK's world
coordinates, with VTK's ``x``/``y`` equal to the curve's ``x``/``y`` (no flip,
no pixel units).  Image data are stored x fastest, so the array
``curve.evaluate_grid(xs, ys)`` (``[row = y, column = x]``) ravelled in C order
is exactly VTK's point order.

What lives here
---------------
:func:`to_image_data`
    ``f`` (and optionally ``grad f``) sampled exactly on a regular grid.
:func:`to_lagrange_grid`, :func:`to_implicit_function`
    The spline as an exact higher-order VTK mesh, and that mesh as a
    ``vtkImplicitFunction`` accepted by every VTK filter that takes one.
:func:`contour`
    The certified zero set (:func:`abff_vtk.zeroset.zero_set`, labelled by
    :func:`abff_vtk.measures.branch_report`) as labelled polylines: the same
    branches, ranks and ``additional`` flags as a fit's report and picture.
:func:`sampled_contour`, :func:`count_branches_vtk`
    Cross-checks from a sampled field: the iso-line of ``vtkFlyingEdges2D``
    refined onto the curve, and branch counting through PyVista's iso-lines
    and connectivity.
:func:`write_vti`, :func:`write_vtp`
    XML files for ParaView.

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
from pathlib import Path

import numpy as np
import pyvista as pv
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkStringArray
from vtkmodules.vtkCommonDataModel import (
    vtkImageData,
    vtkImplicitDataSet,
    vtkLagrangeQuadrilateral,
    vtkPolyData,
)
from vtkmodules.vtkCommonTransforms import vtkTransform
from vtkmodules.vtkFiltersCore import vtkFlyingEdges2D, vtkStripper
from vtkmodules.vtkIOXML import vtkXMLImageDataWriter, vtkXMLPolyDataWriter

from .basis import collocation_matrix
from .errors import AbffError, CurveFormatError, InputError
from .measures import BranchReport, branch_report
from .spline import ImplicitBSpline

__all__ = [
    "DEFAULT_RESOLUTION",
    "MAX_RESOLUTION",
    "as_curve",
    "to_image_data",
    "to_lagrange_grid",
    "to_implicit_function",
    "contour",
    "sampled_contour",
    "count_branches_vtk",
    "write_vti",
    "write_vtp",
    "curve_from_field_data",
]

#: Samples per axis used when no resolution is given.
DEFAULT_RESOLUTION = 512
#: Largest accepted number of samples per axis.
MAX_RESOLUTION = 8192
#: Name of the field-data string array that carries the curve's JSON.
CURVE_FIELD = "abff_curve"


# ----------------------------------------------------------------- validation
def as_curve(curve) -> ImplicitBSpline:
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
    >>> from abff_vtk.vtk_bridge import as_curve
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


def _resolution(resolution) -> tuple[int, int]:
    """``(nx, ny)`` from an int or a pair, each in ``[2, MAX_RESOLUTION]``."""
    values = (resolution, resolution) if np.ndim(resolution) == 0 else tuple(resolution)
    if len(values) != 2:
        raise InputError(f"resolution must be an int or a pair (nx, ny), got {resolution!r}")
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


def _run(algorithm) -> None:
    """``Update()`` a VTK algorithm, turning VTK errors into :class:`AbffError`."""
    with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
        try:
            algorithm.Update()
        except pv.VTKExecutionError as exc:  # pragma: no cover - VTK internal failure
            raise AbffError(f"{algorithm.GetClassName()} failed: {exc}") from exc


def _attach_curve(dataset, curve: ImplicitBSpline) -> None:
    """Store the curve's JSON in the field data, so a file remembers its curve."""
    text = vtkStringArray()
    text.SetName(CURVE_FIELD)
    text.InsertNextValue(json.dumps(curve.to_dict()))
    dataset.GetFieldData().AddArray(text)


# ------------------------------------------------------------- sampled field
def _sample_axes(curve: ImplicitBSpline, nx: int, ny: int):
    xmin, xmax, ymin, ymax = curve.domain
    sx = (xmax - xmin) / (nx - 1)
    sy = (ymax - ymin) / (ny - 1)
    # exactly VTK's point coordinates: origin + index * spacing
    return xmin + sx * np.arange(nx), ymin + sy * np.arange(ny), (sx, sy)


def to_image_data(curve, resolution=DEFAULT_RESOLUTION, *, gradient: bool = False) -> pv.ImageData:
    """Sample ``f`` exactly on a regular grid spanning the curve's domain.

    Parameters
    ----------
    curve : ImplicitBSpline
        The curve (or anything :func:`as_curve` accepts).
    resolution : int or (int, int)
        Samples per axis ``(nx, ny)``; an int uses the same count on both axes.
        Between 2 and :data:`MAX_RESOLUTION`.
    gradient : bool
        Also store ``grad f`` as the 3-component point vectors ``"grad"``
        (``z`` component 0).

    Returns
    -------
    pyvista.ImageData
        Dimensions ``(nx, ny, 1)``, origin ``(xmin, ymin, 0)``, point data
        ``"f"`` (active scalars) and optionally ``"grad"``; the field data
        ``"abff_curve"`` holds the curve's JSON.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import to_image_data
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x + y, order=3, size=(5, 5))
    >>> image = to_image_data(curve, resolution=(3, 2))
    >>> image.dimensions
    (3, 2, 1)
    >>> bool(np.allclose(image["f"], [0.0, 0.5, 1.0, 1.0, 1.5, 2.0]))    # x fastest
    True
    """
    curve = as_curve(curve)
    nx, ny = _resolution(resolution)
    xs, ys, (sx, sy) = _sample_axes(curve, nx, ny)
    image = pv.ImageData(dimensions=(nx, ny, 1), spacing=(sx, sy, 1.0), origin=(xs[0], ys[0], 0.0))
    coef = curve.coefficients
    ax = collocation_matrix(xs, curve.knots_x, curve.order)
    ay = collocation_matrix(ys, curve.knots_y, curve.order)
    image.point_data["f"] = np.asarray(ay @ (ax @ coef.T).T).ravel()
    if gradient:
        dx = collocation_matrix(xs, curve.knots_x, curve.order, 1)
        dy = collocation_matrix(ys, curve.knots_y, curve.order, 1)
        gx = np.asarray(ay @ (dx @ coef.T).T).ravel()
        gy = np.asarray(dy @ (ax @ coef.T).T).ravel()
        image.point_data["grad"] = np.column_stack([gx, gy, np.zeros_like(gx)])
    image.set_active_scalars("f")
    _attach_curve(image, curve)
    return image


# ------------------------------------------------------ implicit function
def _lagrange_local_ids(degree: int, row: int) -> np.ndarray:
    """Grid offsets of a Lagrange cell's nodes, in VTK's node order."""
    ids = np.empty((degree + 1) ** 2, dtype=np.int64)
    for j in range(degree + 1):
        for i in range(degree + 1):
            ids[vtkLagrangeQuadrilateral.PointIndexFromIJK(i, j, [degree, degree])] = j * row + i
    return ids


def to_lagrange_grid(curve) -> pv.UnstructuredGrid:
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
    >>> from abff_vtk.vtk_bridge import to_lagrange_grid
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x * y, order=4, size=(6, 7))
    >>> grid = to_lagrange_grid(curve)
    >>> grid.n_cells, grid.n_points     # 4 x 3 knot intervals, cubic cells
    (12, 130)
    """
    curve = as_curve(curve)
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
    sizes = np.full((corner.size, 1), local.size, dtype=np.int64)
    cells = np.hstack([sizes, connectivity]).ravel()
    types = np.full(corner.size, pv.CellType.LAGRANGE_QUADRILATERAL, dtype=np.uint8)
    grid = pv.UnstructuredGrid(cells, types, points)
    grid.point_data["f"] = values.ravel()
    grid.set_active_scalars("f")
    _attach_curve(grid, curve)
    return grid


def _default_out_value(values: np.ndarray) -> float:
    """Value outside the domain: the boundary's dominant sign, at least max |f|."""
    boundary = np.concatenate([values[0], values[-1], values[:, 0], values[:, -1]])
    sign = 1.0 if np.sum(np.sign(boundary)) >= 0 else -1.0
    scale = float(np.max(np.abs(values)))
    return sign * (scale if scale > 0 else 1.0)


def to_implicit_function(curve, *, out_value: float | None = None) -> vtkImplicitDataSet:
    """The curve's field ``f(x, y)`` as a ``vtkImplicitFunction``.

    Construction: ``vtkImplicitDataSet`` over :func:`to_lagrange_grid` (exact
    to rounding inside the domain, value and gradient), with a ``vtkTransform``
    that projects every point onto ``z = 0``; in 3-D the function is therefore
    the cylinder ``F(x, y, z) = f(x, y)`` with ``dF/dz = 0``.

    Parameters
    ----------
    curve : ImplicitBSpline
    out_value : float, optional
        Value returned outside the domain (with gradient ``(0, 0, 0)``).
        Default: the sign ``f`` mostly has on the domain boundary, times
        ``max |f|`` over the nodes, so that leaving the domain creates no
        spurious zero crossing when the curve lies inside it.

    Returns
    -------
    vtkmodules.vtkCommonDataModel.vtkImplicitDataSet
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
    >>> from abff_vtk.vtk_bridge import to_implicit_function
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> function = to_implicit_function(curve)
    >>> round(function.FunctionValue(0.5, 0.0, 7.0), 12)   # any z: a cylinder
    0.0
    >>> [round(g, 12) for g in function.FunctionGradient(0.5, 0.0, 0.0)]
    [1.0, 0.0, 0.0]
    """
    curve = as_curve(curve)
    grid = to_lagrange_grid(curve)
    if out_value is None:
        values = np.asarray(grid.point_data["f"])
        rows = curve.shape[0] - curve.order + 1
        values = values.reshape(rows * (curve.order - 1) + 1, -1)
        out_value = _default_out_value(values)
    elif not np.isfinite(out_value):
        raise InputError(f"out_value must be a finite number, got {out_value!r}")
    function = vtkImplicitDataSet()
    function.SetDataSet(grid)
    function.SetOutValue(float(out_value))
    function.SetOutGradient(0.0, 0.0, 0.0)
    projection = vtkTransform()
    projection.Scale(1.0, 1.0, 0.0)
    function.SetTransform(projection)
    return function


# ------------------------------------------------------------------ polylines
def _zero_lines(image: vtkImageData) -> vtkPolyData:
    """Polylines of the zero iso-line of the image's ``"f"`` (flying edges + stripper)."""
    edges = vtkFlyingEdges2D()
    edges.SetInputData(image)
    edges.SetInputArrayToProcess(0, 0, 0, 0, "f")
    edges.SetValue(0, 0.0)
    stripper = vtkStripper()
    stripper.SetInputConnection(edges.GetOutputPort())
    stripper.JoinContiguousSegmentsOn()
    stripper.SetMaximumLength(100000)  # VTK's upper clamp; longer strips are joined below
    _run(stripper)
    return stripper.GetOutput()


def _polylines(lines: vtkPolyData) -> list[np.ndarray]:
    cell_array = lines.GetLines()
    if cell_array.GetNumberOfCells() == 0:
        return []
    offsets = vtk_to_numpy(cell_array.GetOffsetsArray()).astype(np.int64)
    ids = vtk_to_numpy(cell_array.GetConnectivityArray()).astype(np.int64)
    return _join_polylines([ids[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)])


def _join_polylines(polylines: list[np.ndarray]) -> list[np.ndarray]:
    """Join open polylines that meet end to end at a point no third polyline touches.

    ``vtkStripper`` stops a strip at its maximum length; joining restores one
    polyline per smooth branch.  Junctions (three or more ends at a point) are
    left alone.
    """
    lines = [p for p in polylines]
    while True:
        ends: dict[int, list[tuple[int, bool]]] = {}
        for i, p in enumerate(lines):
            if len(p) > 1 and p[0] != p[-1]:
                ends.setdefault(int(p[0]), []).append((i, True))
                ends.setdefault(int(p[-1]), []).append((i, False))
        pair = next((v for v in ends.values() if len(v) == 2 and v[0][0] != v[1][0]), None)
        if pair is None:
            return lines
        (i, i_start), (j, j_start) = pair
        a = lines[i][::-1] if i_start else lines[i]  # a ends at the shared point
        b = lines[j] if j_start else lines[j][::-1]  # b starts at it
        lines[i] = np.concatenate([a, b[1:]])
        del lines[j]


def _refine(curve: ImplicitBSpline, xy: np.ndarray, steps: int, max_step: float) -> np.ndarray:
    """Newton projection ``x <- x - f grad / |grad|^2``, vectorised.

    Points on the domain boundary move only along it; a step longer than
    ``max_step`` (a sample spacing) is not taken, so no point jumps to a
    neighbouring branch or across a singular point.
    """
    xmin, xmax, ymin, ymax = curve.domain
    tol = 1e-9 * max(xmax - xmin, ymax - ymin)
    on_vertical = (np.abs(xy[:, 0] - xmin) <= tol) | (np.abs(xy[:, 0] - xmax) <= tol)
    on_horizontal = (np.abs(xy[:, 1] - ymin) <= tol) | (np.abs(xy[:, 1] - ymax) <= tol)
    xy = xy.copy()
    for _ in range(steps):
        f = curve.evaluate(xy)
        g = curve.gradient(xy)
        g[on_vertical, 0] = 0.0
        g[on_horizontal, 1] = 0.0
        g2 = np.einsum("ij,ij->i", g, g)
        usable = g2 > 1e-300
        step = np.zeros_like(xy)
        step[usable] = (f[usable] / g2[usable])[:, None] * g[usable]
        step[np.hypot(step[:, 0], step[:, 1]) > max_step] = 0.0
        xy -= step
    xy[:, 0] = np.clip(xy[:, 0], xmin, xmax)
    xy[:, 1] = np.clip(xy[:, 1], ymin, ymax)
    return xy


def _drop_close(ids: np.ndarray, xy: np.ndarray, tol: float) -> np.ndarray:
    """Remove vertices closer than ``tol`` to their predecessor (keeping both ends).

    The iso-line has near-coincident vertices where the curve touches a grid
    line; they add nothing and make wide-line rendering leave gaps.
    """
    if len(ids) < 4:
        return ids
    step = np.linalg.norm(np.diff(xy[ids], axis=0), axis=1)
    keep = np.r_[True, step > tol]
    keep[-1] = True
    kept = np.flatnonzero(keep)
    if len(kept) >= 3 and np.linalg.norm(xy[ids[kept[-1]]] - xy[ids[kept[-2]]]) <= tol:
        keep[kept[-2]] = False
    return ids[keep] if keep.sum() >= 2 else ids


def _components(n_points: int, polylines: list[np.ndarray]) -> np.ndarray:
    """Connected-component label of every polyline (polylines sharing a point join)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    a = np.concatenate([p[:-1] for p in polylines])
    b = np.concatenate([p[1:] for p in polylines])
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n_points, n_points))
    _, labels = connected_components(graph, directed=False)
    return np.array([labels[p[0]] for p in polylines])


def sampled_contour(
    curve,
    *,
    resolution=DEFAULT_RESOLUTION,
    points=None,
    expected: int = 1,
    newton_steps: int = 4,
) -> pv.PolyData:
    """The zero set from a sampled field: a cross-check of :func:`contour`.

    This is *not* the zero set that a fit reports: :func:`contour` builds the
    polylines from the certified zero set (:func:`abff_vtk.zeroset.zero_set`)
    and labels them like :func:`abff_vtk.measures.branch_report`, and every
    output of the toolkit (VTP files, plots, the VTK filters) uses it.  This
    function is an independent path through VTK, kept to cross-check it.

    The field is sampled with :func:`to_image_data`, the zero iso-line is
    extracted with ``vtkFlyingEdges2D`` and joined into polylines with
    ``vtkStripper``; the vertices are then moved onto the exact zero set by
    ``newton_steps`` vectorised Newton projections.  Branches smaller than the
    sample spacing can be missed: raise ``resolution`` for tiny ovals.  The
    ranking (nearest data points, else length) is its own, computed on the
    sampled polylines.

    Parameters
    ----------
    curve : ImplicitBSpline
    resolution : int or (int, int)
        Samples per axis of the field the iso-line is extracted from.
    points : array_like, optional
        Data points ``(N, 2)`` (or a list of contours).  When given, the main
        branches are those nearest to most points; otherwise the longest.
    expected : int
        Number of branches the shape should have (1 for a single outline).
        Every other branch is an *additional* branch.
    newton_steps : int
        Newton projection steps per vertex (0 keeps the iso-line vertices).

    Returns
    -------
    pyvista.PolyData
        Polylines in the ``z = 0`` plane.  Cell data: ``"branch_id"`` (0 ..
        ``expected - 1`` for main branches, main first, then additional ones
        by decreasing support and length), ``"additional"`` (0 or 1) and
        ``"closed"`` (0 or 1).  Point data ``"f"``: the exact value of ``f`` at
        each refined vertex.  Field data ``"abff_curve"``: the curve's JSON.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import sampled_contour
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> lines = sampled_contour(curve, resolution=64)
    >>> int(lines.n_cells), int(lines["additional"].sum())
    (1, 0)
    >>> radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    >>> bool(np.allclose(radius, 0.5, atol=1e-12))
    True
    """
    curve = as_curve(curve)
    nx, ny = _resolution(resolution)
    expected = _check_int(expected, "expected", 0)
    newton_steps = _check_int(newton_steps, "newton_steps", 0)
    data = None if points is None else _as_point_array(points)

    image = to_image_data(curve, (nx, ny))
    lines = _zero_lines(image)
    polylines = _polylines(lines)
    output = pv.PolyData()
    if not polylines:
        for name in ("branch_id", "additional", "closed"):
            output.cell_data[name] = np.zeros(0, dtype=np.int32)
        _attach_curve(output, curve)
        return output

    xy = vtk_to_numpy(lines.GetPoints().GetData())[:, :2].astype(float)
    spacing = image.spacing
    xy = _refine(curve, xy, newton_steps, max_step=max(spacing[0], spacing[1]))

    labels = _components(len(xy), polylines)
    n_branch = int(labels.max()) + 1
    seg_length = [np.sum(np.linalg.norm(np.diff(xy[p], axis=0), axis=1)) for p in polylines]
    length = np.bincount(labels, weights=seg_length, minlength=n_branch)
    support = np.zeros(n_branch)
    if data is not None:
        from scipy.spatial import cKDTree

        used = np.unique(np.concatenate(polylines))
        point_branch = np.empty(len(xy), dtype=np.int64)
        for p, label in zip(polylines, labels, strict=True):
            point_branch[p] = label
        _, nearest = cKDTree(xy[used]).query(data)
        support = np.bincount(point_branch[used[nearest]], minlength=n_branch).astype(float)
    rank = np.lexsort((-length, -support))  # most support first, then longest
    branch_of_label = np.empty(n_branch, dtype=np.int32)
    branch_of_label[rank] = np.arange(n_branch, dtype=np.int32)
    branch = branch_of_label[labels]

    order = np.argsort(branch, kind="stable")
    tol = 0.05 * min(spacing[0], spacing[1])
    polylines = [_drop_close(p, xy, tol) for p in polylines]
    used, compact = np.unique(np.concatenate(polylines), return_inverse=True)
    starts = np.cumsum([0] + [len(p) for p in polylines])
    polylines = [compact[a:b] for a, b in zip(starts[:-1], starts[1:], strict=True)]
    xy = xy[used]
    cells = np.concatenate([np.r_[len(polylines[i]), polylines[i]] for i in order])
    points3 = np.column_stack([xy, np.zeros(len(xy))])
    output = pv.PolyData(points3, lines=cells)
    output.cell_data["branch_id"] = branch[order]
    output.cell_data["additional"] = (branch[order] >= expected).astype(np.int32)
    output.cell_data["closed"] = np.array(
        [int(polylines[i][0] == polylines[i][-1]) for i in order], dtype=np.int32
    )
    output.point_data["f"] = curve.evaluate(xy)
    _attach_curve(output, curve)
    return output


def _check_branches(branches) -> BranchReport:
    """``branches`` if it is a complete :class:`BranchReport`, else :class:`InputError`."""
    if not isinstance(branches, BranchReport):
        raise InputError(
            f"branches must be a BranchReport (for instance result.report.branches), "
            f"got {type(branches).__name__}"
        )
    n = len(branches.components)
    sizes = {
        "is_additional": len(branches.is_additional),
        "closed": len(branches.closed),
        "branch_ids": len(branches.branch_ids),
    }
    wrong = [name for name, size in sizes.items() if size != n]
    if wrong:
        raise InputError(
            f"branches has {n} component(s) but {', '.join(f'{k}: {sizes[k]}' for k in wrong)}; "
            "use the report of abff_vtk.branch_report (or of a fit)"
        )
    if sorted(int(b) for b in branches.branch_ids) != list(range(n)):
        raise InputError(
            f"branches.branch_ids must rank the {n} component(s) 0 .. {n - 1}, "
            f"got {branches.branch_ids!r}"
        )
    for c in branches.components:
        c = np.asarray(c)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) == 0 or not np.all(np.isfinite(c)):
            raise InputError("branches.components must be finite (M, 2) polylines, M >= 1")
    return branches


def contour(curve, *, branches=None, points=None, expected: int = 1) -> pv.PolyData:
    """The certified zero set ``f = 0`` as labelled polylines, one cell per branch.

    The branches are those of :func:`abff_vtk.zeroset.zero_set` with the labels
    of :func:`abff_vtk.measures.branch_report`: the same components, ranks and
    ``additional`` flags as a fit's report (``result.report.branches``) and its
    picture (:func:`abff_vtk.picture.draw_fit`).  Every vertex is an exact zero
    of ``f`` on a sub-cell edge of the certified subdivision; the polylines are
    the chords between them.  For the sampled iso-line of VTK, a cross-check,
    see :func:`sampled_contour`.

    Parameters
    ----------
    curve : ImplicitBSpline
        The curve (or anything :func:`as_curve` accepts).
    branches : BranchReport, optional
        The branch report of this curve, for instance ``result.report.branches``
        of :func:`abff_vtk.fit`: used as it is (nothing is recomputed).  By
        default ``branch_report(curve, expected=expected, points=points)``.
    points : array_like, optional
        Data points ``(N, 2)`` (or a list of contours).  Without ``branches``,
        the main branches are those holding most footpoints of the points;
        otherwise the longest.  Ignored when ``branches`` is given.
    expected : int
        Without ``branches``: the number of main branches (1 for a single
        outline); every other branch is *additional*.  Ignored when
        ``branches`` is given (the report has its own ``expected``).

    Returns
    -------
    pyvista.PolyData
        One polyline per branch in the ``z = 0`` plane, ordered by rank; a
        closed polyline repeats its first point id at the end.  Cell data:
        ``"branch_id"`` (the report's ``branch_ids``: ``0 .. expected - 1`` for
        main branches, then additional ones by decreasing support and length),
        ``"additional"`` (0 or 1, the report's ``is_additional``) and
        ``"closed"`` (0 or 1).  Point data ``"f"``: the exact value of ``f`` at
        each vertex.  Field data ``"abff_curve"``: the curve's JSON.

    Raises
    ------
    InputError
        ``branches`` is not a complete :class:`~abff_vtk.measures.BranchReport`
        or does not lie on this curve's zero set; bad ``points`` or
        ``expected``.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import contour
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> lines = contour(curve)
    >>> int(lines.n_cells), int(lines["additional"].sum()), int(lines["closed"][0])
    (1, 0, 1)
    >>> radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    >>> bool(np.allclose(radius, 0.5, atol=1e-12))
    True
    """
    curve = as_curve(curve)
    if branches is None:
        expected = _check_int(expected, "expected", 0)
        data = None if points is None else _as_point_array(points)
        branches = branch_report(curve, expected=expected, points=data)
    else:
        branches = _check_branches(branches)

    output = pv.PolyData()
    if not branches.components:
        for name in ("branch_id", "additional", "closed"):
            output.cell_data[name] = np.zeros(0, dtype=np.int32)
        _attach_curve(output, curve)
        return output

    order = np.argsort(np.asarray(branches.branch_ids, dtype=np.int64), kind="stable")
    parts, cells, start = [], [], 0
    for i in order:
        xy = np.asarray(branches.components[i], dtype=float)
        ids = np.arange(start, start + len(xy))
        if branches.closed[i] or len(xy) == 1:  # a single point: a degenerate segment
            ids = np.r_[ids, start]
        cells.append(np.r_[len(ids), ids])
        parts.append(xy)
        start += len(xy)
    xy = np.concatenate(parts)
    f = curve.evaluate(xy)
    # the vertices are zeros of f to rounding; a report of another curve is not
    scale = float(np.max(np.abs(curve.coefficients))) or 1.0
    if not np.all(np.abs(f) <= 1e-6 * scale):
        raise InputError(
            "branches does not lie on this curve's zero set (max |f| at its vertices "
            f"{float(np.max(np.abs(f))):.3g}); pass the BranchReport of this curve"
        )
    output = pv.PolyData(np.column_stack([xy, np.zeros(len(xy))]), lines=np.concatenate(cells))
    output.cell_data["branch_id"] = np.asarray(branches.branch_ids, dtype=np.int32)[order]
    output.cell_data["additional"] = np.asarray(branches.is_additional, dtype=np.int32)[order]
    output.cell_data["closed"] = np.asarray(branches.closed, dtype=np.int32)[order]
    output.point_data["f"] = f
    _attach_curve(output, curve)
    return output


def count_branches_vtk(curve, *, resolution=DEFAULT_RESOLUTION) -> int:
    """Number of connected branches of ``f = 0`` in the domain, counted by PyVista.

    ``to_image_data(curve).contour([0])`` (``vtkContourFilter``; PyVista's
    ``flying_edges`` method fails on 2-D images) followed by ``connectivity()``.
    Branches smaller than the sample spacing can be missed.

    Parameters
    ----------
    curve : ImplicitBSpline
    resolution : int or (int, int)
        Samples per axis.

    Returns
    -------
    int
        0 when ``f`` does not change sign on the samples.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import count_branches_vtk
    >>> two_lines = ImplicitBSpline.from_function(lambda x, y: (x - 0.3) * (x - 0.7),
    ...                                           order=3, size=(6, 6))
    >>> count_branches_vtk(two_lines, resolution=64)
    2
    """
    image = to_image_data(curve, resolution)
    with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
        lines = image.contour([0.0], scalars="f", method="contour")
        if lines.n_points == 0:
            return 0
        regions = lines.connectivity(extraction_mode="all")
    return int(np.unique(regions["RegionId"]).size)


# ---------------------------------------------------------------------- files
def _output_path(path, suffix: str) -> Path:
    """The destination ``path``, checked: it ends in ``suffix`` and can be written safely.

    Raises
    ------
    InputError
        ``path`` is not a path, or does not end in ``suffix``.
    OutputFileError
        The destination is not a regular file, or its folder is missing (a
        :class:`~abff_vtk.errors.MissingFolderError`, also a ``FileNotFoundError``),
        not a folder, read-only or full.
    """
    from .files import check_output_file

    try:
        out = Path(os.fspath(path))
    except TypeError as exc:
        raise InputError(f"path must be a file path, got {type(path).__name__}") from exc
    if out.suffix.lower() != suffix:
        raise InputError(f"{os.fspath(path)!r}: the file name must end in {suffix}")
    check_output_file(out, what=f"{suffix} file")
    return out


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

    from .errors import OutputFileError
    from .files import atomic_path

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


def write_vti(curve, path, resolution=DEFAULT_RESOLUTION, *, gradient: bool = True) -> Path:
    """Write the sampled field as a VTK XML image (``.vti``), readable by ParaView.

    Parameters
    ----------
    curve : ImplicitBSpline
    path : path-like
        Ends in ``.vti``; its directory must exist.
    resolution : int or (int, int)
        Samples per axis (see :func:`to_image_data`).
    gradient : bool
        Also write ``"grad"``.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import write_vti
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_vti(curve, pathlib.Path(tmp) / "field.vti", resolution=8)
    ...     out.stat().st_size > 0
    True
    """
    out = _output_path(path, ".vti")
    return _write(vtkXMLImageDataWriter(), to_image_data(curve, resolution, gradient=gradient), out)


def write_vtp(curve, path, *, branches=None, points=None, expected: int = 1) -> Path:
    """Write the curve's certified branches (:func:`contour`) as VTK XML polylines (``.vtp``).

    Parameters
    ----------
    curve : ImplicitBSpline
    path : path-like
        Ends in ``.vtp``; its directory must exist.
    branches, points, expected
        As for :func:`contour`: pass a fit's ``result.report.branches`` so that
        the file labels the branches exactly as the fit's report does.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.vtk_bridge import write_vtp
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_vtp(curve, pathlib.Path(tmp) / "curve.vtp")
    ...     out.stat().st_size > 0
    True
    """
    out = _output_path(path, ".vtp")
    lines = contour(curve, branches=branches, points=points, expected=expected)
    return _write(vtkXMLPolyDataWriter(), lines, out)


def curve_from_field_data(dataset) -> ImplicitBSpline:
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
