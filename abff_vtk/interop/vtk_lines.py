"""The zero set of a fitted curve as labelled VTK polylines: certified, and sampled cross-checks.

:func:`zero_set_lines`
    The certified zero set (:func:`abff_vtk.zeroset.zero_set`, labelled by
    :func:`abff_vtk.measures.branch_report`) as labelled polylines: the same
    branches, ranks and ``additional`` flags as a fit's report and picture.
:func:`sampled_zero_lines`, :func:`count_branches_vtk`
    Cross-checks from a sampled field: the iso-line of ``vtkFlyingEdges2D``
    refined onto the curve, and branch counting through PyVista's iso-lines
    and connectivity.

(In this package a *contour* is a list of points along an outline, the input
of a fit; the zero set of a curve is made of *branches*, drawn as lines.)
The coordinate convention and the axis order of ``resolution`` (rows ``ny``,
then columns ``nx``) are those of :mod:`abff_vtk.interop.vtk_data`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPolyData
from vtkmodules.vtkFiltersCore import vtkFlyingEdges2D, vtkStripper

from ..errors import InputError
from ..measures import BranchReport, branch_report
from ..spline import ImplicitBSpline
from .vtk_data import (
    DEFAULT_RESOLUTION,
    _as_point_array,
    _attach_curve,
    _check_int,
    _pyvista,
    _resolution,
    _run,
    _sampled_image,
    _vtk_array,
    _vtk_cells,
    _vtk_points,
    as_curve,
    curve_z,
)

if TYPE_CHECKING:  # PyVista is imported only by the functions that return its objects
    import pyvista as pv

    from .._types import CurveLike, PointsLike, ResolutionLike

__all__ = ["zero_set_lines", "sampled_zero_lines", "count_branches_vtk"]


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


def sampled_zero_lines(
    curve: CurveLike,
    *,
    resolution: ResolutionLike = DEFAULT_RESOLUTION,
    points: PointsLike | None = None,
    expected: int = 1,
    newton_steps: int = 4,
) -> pv.PolyData:
    """The zero set from a sampled field: a cross-check of :func:`zero_set_lines`.

    This is *not* the zero set that a fit reports: :func:`zero_set_lines` builds the
    polylines from the certified zero set (:func:`abff_vtk.zeroset.zero_set`)
    and labels them like :func:`abff_vtk.measures.branch_report`, and every
    output of the toolkit (VTP files, plots, the VTK filters) uses it.  This
    function is an independent path through VTK, kept to cross-check it.

    The field is sampled with :func:`~abff_vtk.interop.to_image_data`, the zero iso-line is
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
        Samples ``(rows, columns)`` = ``(ny, nx)`` of the field the iso-line is
        extracted from (an int: the same on both axes).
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
    >>> from abff_vtk.interop import sampled_zero_lines
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> lines = sampled_zero_lines(curve, resolution=64)
    >>> int(lines.n_cells), int(lines["additional"].sum())
    (1, 0)
    >>> radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    >>> bool(np.allclose(radius, 0.5, atol=1e-12))
    True
    """
    curve = as_curve(curve)
    ny, nx = _resolution(resolution)
    expected = _check_int(expected, "expected", 0)
    newton_steps = _check_int(newton_steps, "newton_steps", 0)
    data = None if points is None else _as_point_array(points)

    image = _sampled_image(curve, nx, ny, gradient=False)  # a step: it needs no curve JSON
    lines = _zero_lines(image)
    polylines = _polylines(lines)
    if not polylines:
        return _pyvista().wrap(_labelled_lines(curve, np.zeros((0, 2)), [], {}))

    xy = vtk_to_numpy(lines.GetPoints().GetData())[:, :2].astype(float)
    spacing = image.GetSpacing()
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
    labels = {
        "branch_id": branch[order],
        "additional": branch[order] >= expected,
        "closed": [polylines[i][0] == polylines[i][-1] for i in order],
    }
    output = _labelled_lines(curve, xy, [polylines[i] for i in order], labels)
    return _pyvista().wrap(output)


def _labelled_lines(curve, xy, polylines, labels, text=None, f=None) -> vtkPolyData:
    """Polylines through the points ``xy`` (at :func:`curve_z`) with int32 cell data ``labels``.

    ``labels`` maps ``"branch_id"``, ``"additional"`` and ``"closed"`` to one
    value per polyline (all three are empty arrays when there is none); the
    point data ``"f"`` is the curve at the points (``f``, when known) and the
    field data its JSON (``text``, when known).  VTK only: the pipeline
    algorithms use it.
    """
    output = vtkPolyData()
    output.SetPoints(_vtk_points(xy, curve_z(curve)))
    if polylines:
        output.SetLines(_vtk_cells([len(p) for p in polylines], np.concatenate(polylines)))
    for name in ("branch_id", "additional", "closed"):
        values = np.asarray(labels.get(name, ()), dtype=np.int32).reshape(-1)
        output.GetCellData().AddArray(_vtk_array(values, name))
    output.GetCellData().SetActiveScalars("branch_id")
    if len(xy):
        values = curve.evaluate(xy) if f is None else f
        output.GetPointData().SetScalars(_vtk_array(values, "f"))
    _attach_curve(output, curve, text)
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


def zero_set_lines(
    curve: CurveLike,
    *,
    branches: BranchReport | None = None,
    points: PointsLike | None = None,
    expected: int = 1,
) -> pv.PolyData:
    """The certified zero set ``f = 0`` as labelled polylines, one cell per branch.

    The branches are those of :func:`abff_vtk.zeroset.zero_set` with the labels
    of :func:`abff_vtk.measures.branch_report`: the same components, ranks and
    ``additional`` flags as a fit's report (``result.report.branches``) and its
    picture (:func:`abff_vtk.interop.draw_fit`).  Every vertex is an exact zero
    of ``f`` on a sub-cell edge of the certified subdivision; the polylines are
    the chords between them.  For the sampled iso-line of VTK, a cross-check,
    see :func:`sampled_zero_lines`.

    Parameters
    ----------
    curve : ImplicitBSpline
        The curve (or anything :func:`~abff_vtk.interop.as_curve` accepts).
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
        One polyline per branch in the plane ``z`` of
        :func:`~abff_vtk.interop.curve_z` (0 unless the curve was fitted to
        points of another plane), ordered by rank; a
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
    >>> from abff_vtk.interop import zero_set_lines
    >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
    ...                                       size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
    >>> lines = zero_set_lines(curve)
    >>> int(lines.n_cells), int(lines["additional"].sum()), int(lines["closed"][0])
    (1, 0, 1)
    >>> radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    >>> bool(np.allclose(radius, 0.5, atol=1e-12))
    True
    """
    return _zero_set_polylines(curve, branches=branches, points=points, expected=expected)


def _zero_set_polylines(
    curve: CurveLike,
    *,
    branches: BranchReport | None = None,
    points: PointsLike | None = None,
    expected: int = 1,
    resolution: ResolutionLike | None = None,
) -> pv.PolyData:
    """:func:`zero_set_lines`, or with ``resolution`` (samples ``(ny, nx)`` of a grid over the
    domain) each branch resampled one grid spacing apart onto the curve
    (:meth:`abff_vtk.ImplicitBSpline.to_polydata`); the vertices are then zeros of ``f``
    to rounding, no longer on the certified subdivision's edges."""
    curve = as_curve(curve)
    spacing = None
    if resolution is not None:
        ny, nx = _resolution(resolution)
        xmin, xmax, ymin, ymax = curve.domain
        spacing = min((xmax - xmin) / (nx - 1), (ymax - ymin) / (ny - 1))
    if branches is None:
        expected = _check_int(expected, "expected", 0)
        data = None if points is None else _as_point_array(points)
        branches = branch_report(curve, expected=expected, points=data)
    else:
        branches = _check_branches(branches)
    return _pyvista().wrap(_branch_polylines(curve, branches, spacing=spacing))


def _branch_polylines(
    curve: ImplicitBSpline, branches: BranchReport, text=None, *, spacing: float | None = None
) -> vtkPolyData:
    """:func:`zero_set_lines` of a checked report, as a plain ``vtkPolyData`` (VTK only).

    ``text``: the curve's JSON, if known; ``spacing``: resample the branches
    onto the curve that far apart (``None``: as they are).
    """
    if not branches.components:
        return _labelled_lines(curve, np.zeros((0, 2)), [], {}, text)

    order = np.argsort(np.asarray(branches.branch_ids, dtype=np.int64), kind="stable")
    parts, cells, start = [], [], 0
    for i in order:
        xy = np.asarray(branches.components[i], dtype=float)
        if spacing is not None and len(xy) > 1:
            from ..zeroset import refine_polyline

            xy = refine_polyline(curve, xy, bool(branches.closed[i]), spacing)
        ids = np.arange(start, start + len(xy))
        if branches.closed[i] or len(xy) == 1:  # a single point: a degenerate segment
            ids = np.r_[ids, start]
        cells.append(ids)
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
    labels = {
        "branch_id": np.asarray(branches.branch_ids)[order],
        "additional": np.asarray(branches.is_additional)[order],
        "closed": np.asarray(branches.closed)[order],
    }
    return _labelled_lines(curve, xy, cells, labels, text, f)


def count_branches_vtk(curve: CurveLike, *, resolution: ResolutionLike = DEFAULT_RESOLUTION) -> int:
    """Number of connected branches of ``f = 0`` in the domain, counted by PyVista.

    ``to_image_data(curve).contour([0])`` (``vtkContourFilter``; PyVista's
    ``flying_edges`` method fails on 2-D images) followed by ``connectivity()``.
    Branches smaller than the sample spacing can be missed.

    Parameters
    ----------
    curve : ImplicitBSpline
    resolution : int or (int, int)
        Samples ``(rows, columns)`` = ``(ny, nx)`` (an int: the same on both axes).

    Returns
    -------
    int
        0 when ``f`` does not change sign on the samples.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import count_branches_vtk
    >>> two_lines = ImplicitBSpline.from_function(lambda x, y: (x - 0.3) * (x - 0.7),
    ...                                           order=3, size=(6, 6))
    >>> count_branches_vtk(two_lines, resolution=64)
    2
    """
    curve = as_curve(curve)
    ny, nx = _resolution(resolution)
    pv = _pyvista()
    image = pv.wrap(_sampled_image(curve, nx, ny, gradient=False))  # to_image_data, no JSON
    with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
        lines = image.contour([0.0], scalars="f", method="contour")
        if lines.n_points == 0:
            return 0
        regions = lines.connectivity(extraction_mode="all")
    return int(np.unique(regions["RegionId"]).size)
