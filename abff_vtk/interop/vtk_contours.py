"""The contours of a ``vtkPolyData``: its lines chained into closed loops, as VTK's filters give them.

VTK produces outlines in several forms, and :func:`contours_from_polydata`
takes them all:

* closed polylines (``vtkStripper`` after ``vtkContourFilter``, or a polyline
  that repeats its first point at the end);
* *line soup*: many 2-point ``vtkLine`` cells in no particular order, as
  ``vtkContourFilter``, ``vtkCutter`` or ``vtkFlyingEdges2D`` output them
  without ``vtkStripper``, or polylines broken into pieces (``vtkStripper``
  stops a strip at its maximum length);
* points that are the same point but stored twice (a filter that does not
  merge points, or data appended together): points with exactly the same
  ``x`` and ``y`` are one point;
* without any line, all points in their stored order are one contour.

Cells that share an end point are chained end to end.  A chain that comes
back to its start is a closed contour; a chain whose two ends are no farther
apart than its longest segment is one too (an outline stored as a polyline
without repeating its first point, like ordered points: the fit closes every
contour).  Any other open chain, a point where three or more segments meet,
or a chain of fewer than three distinct points is refused with an
:class:`~abff_vtk.errors.InputError` that says where it is.  The ``z``
coordinate is ignored.

The chaining is vectorised (NumPy and ``scipy.sparse.csgraph``): one
depth-first traversal visits every chain in order.  VTK only, no PyVista.
"""

from __future__ import annotations

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkPolyData

from ..errors import InputError

__all__ = ["contours_from_polydata"]


def contours_from_polydata(polydata: vtkPolyData) -> list[np.ndarray]:
    """Ordered ``(N, 2)`` closed contours of a ``vtkPolyData``'s lines (else its points).

    Parameters
    ----------
    polydata : vtkPolyData
        Lines or polylines (closed polylines, 2-point line soup, broken
        strips, any mix; see :mod:`abff_vtk.interop.vtk_contours`), or, without
        any line, points in order.

    Returns
    -------
    list of numpy.ndarray
        One ``(N, 2)`` array per closed chain (without repeating its first
        point), in the order the chains first appear in the cells; without
        lines, one array of all the points.

    Raises
    ------
    InputError
        No points; lines that branch (three or more segments meet at a
        point), an open chain (its ends farther apart than its longest
        segment, for instance an iso-line cut by an image's border), or a
        chain of fewer than three distinct points.

    Examples
    --------
    >>> import pyvista as pv
    >>> from vtkmodules.vtkFiltersCore import vtkContourFilter
    >>> from abff_vtk.interop import contours_from_polydata
    >>> ring = pv.Circle(radius=1.0, resolution=12)     # one closed polygon, no lines
    >>> [c.shape for c in contours_from_polydata(ring)]
    [(12, 2)]
    >>> disc = pv.ImageData(dimensions=(40, 40, 1), spacing=(0.1, 0.1, 1), origin=(-2, -2, 0))
    >>> disc["r"] = (disc.points[:, 0] ** 2 + disc.points[:, 1] ** 2) ** 0.5
    >>> iso = vtkContourFilter()                          # 2-point lines, no vtkStripper
    >>> iso.SetInputData(disc)
    >>> iso.SetValue(0, 1.0)
    >>> _ = iso.Update()
    >>> iso.GetOutput().GetLines().GetMaxCellSize()
    2
    >>> (loop,) = contours_from_polydata(iso.GetOutput())  # one closed loop of the circle
    >>> bool(abs((loop**2).sum(axis=1) ** 0.5 - 1.0).max() < 0.01)
    True
    """
    if polydata is None or polydata.GetNumberOfPoints() == 0:
        raise InputError("the input vtkPolyData has no points")
    xy = vtk_to_numpy(polydata.GetPoints().GetData())[:, :2].astype(float)
    lines = polydata.GetLines()
    if lines is None or lines.GetNumberOfCells() == 0:
        return [xy]
    offsets = vtk_to_numpy(lines.GetOffsetsArray()).astype(np.int64)
    ids = vtk_to_numpy(lines.GetConnectivityArray()).astype(np.int64)
    return chain_segments(xy, offsets, ids)


def chain_segments(xy: np.ndarray, offsets: np.ndarray, ids: np.ndarray) -> list[np.ndarray]:
    """The closed chains of line cells given as VTK stores them (``offsets``, ``ids``).

    ``xy`` are the points ``(P, 2)``; cell ``c`` is ``ids[offsets[c]:offsets[c + 1]]``.
    See :func:`contours_from_polydata` for the rules and the errors.

    Examples
    --------
    Four segments of a square, shuffled, one corner stored twice:

    >>> import numpy as np
    >>> from abff_vtk.interop.vtk_contours import chain_segments
    >>> xy = np.array([[0.0, 0], [1, 0], [1, 1], [0, 1], [0, 0]])
    >>> ids = np.array([2, 3, 0, 1, 3, 4, 1, 2])           # (2,3) (0,1) (3,4) (1,2)
    >>> [c.tolist() for c in chain_segments(xy, np.arange(0, 9, 2), ids)]
    [[[1.0, 1.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]]]
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components, depth_first_order

    # one node per distinct (x, y), numbered by first appearance in the cells
    used = ids[(ids >= 0) & (ids < len(xy))]
    if len(used) != len(ids):
        raise InputError("the lines of the input vtkPolyData refer to points it does not have")
    distinct, node_of_point = np.unique(xy, axis=0, return_inverse=True)
    node_of_point = node_of_point.reshape(-1)
    nodes = node_of_point[ids]
    first = np.full(len(distinct), len(ids), dtype=np.int64)
    np.minimum.at(first, nodes, np.arange(len(ids)))
    appearing = np.flatnonzero(first < len(ids))
    rank = np.empty(len(distinct), dtype=np.int64)
    rank[appearing[np.argsort(first[appearing], kind="stable")]] = np.arange(len(appearing))
    nodes = rank[nodes]
    coords = np.empty((len(appearing), 2))
    coords[nodes] = distinct[node_of_point[ids]]

    # the segments: consecutive ids within a cell, without repeats and duplicates
    cell_of = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    same_cell = cell_of[:-1] == cell_of[1:]
    a, b = nodes[:-1][same_cell], nodes[1:][same_cell]
    a, b = a[a != b], b[a != b]
    if len(a) == 0:
        raise InputError(
            "the lines of the input vtkPolyData have no segment between two distinct points; "
            "give closed contours as polylines or 2-point lines"
        )
    edges = np.unique(np.sort(np.column_stack([a, b]), axis=1), axis=0)
    n = len(coords)
    degree = np.bincount(edges.ravel(), minlength=n)
    if np.any(degree > 2):
        worst = int(np.argmax(degree))
        x, y = coords[worst]
        raise InputError(
            f"the lines of the input vtkPolyData branch: {int(degree[worst])} segments meet at "
            f"({x:.6g}, {y:.6g}) ({int(np.sum(degree > 2))} such point(s)); a contour must be a "
            "simple closed chain, each point joined to two others - separate the outlines "
            "first (for instance vtkPolyDataConnectivityFilter)"
        )

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    in_chain = degree > 0
    # where each chain starts: its first end (an open chain), else its first node
    start = np.full(count, n, dtype=np.int64)
    ends = np.flatnonzero(degree == 1)
    np.minimum.at(start, label[ends], ends)
    free = start == n
    loop_nodes = np.flatnonzero(in_chain)
    loop_nodes = loop_nodes[free[label[loop_nodes]]]
    np.minimum.at(start, label[loop_nodes], loop_nodes)
    chains = np.flatnonzero(start < n)
    chains = chains[np.argsort(start[chains], kind="stable")]
    # one traversal: a root node joined to every chain's start visits them in turn
    root = n
    rows = np.r_[edges[:, 0], np.full(len(chains), root)]
    cols = np.r_[edges[:, 1], start[chains]]
    tree = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    tree.sort_indices()  # neighbours by first appearance: a polyline keeps its direction
    order, parent = depth_first_order(tree, root, directed=False, return_predecessors=True)
    order = order[1:]
    cuts = np.flatnonzero(parent[order] == root)
    contours = []
    for piece in np.split(order, cuts[1:]):
        contours.append(_checked_chain(coords[piece], closed=bool(np.all(degree[piece] == 2))))
    return contours


def _checked_chain(points: np.ndarray, *, closed: bool) -> np.ndarray:
    """``points`` of one chain in order, if it is a contour; else :class:`InputError`."""
    x0, y0 = points[0]
    x1, y1 = points[-1]
    if len(points) < 3:
        raise InputError(
            f"the lines of the input vtkPolyData hold a chain of only {len(points)} distinct "
            f"points, from ({x0:.6g}, {y0:.6g}) to ({x1:.6g}, {y1:.6g}); a contour needs at "
            "least 3 distinct points - drop it, or give the whole outline"
        )
    if closed:
        return points
    steps = np.hypot(*np.diff(points, axis=0).T)
    gap = float(np.hypot(x1 - x0, y1 - y0))
    if gap <= steps.max():
        return points  # an outline that does not repeat its first point: the fit closes it
    raise InputError(
        f"the lines of the input vtkPolyData hold an open chain of {len(points)} points from "
        f"({x0:.6g}, {y0:.6g}) to ({x1:.6g}, {y1:.6g}): its ends are {gap:.4g} apart, more "
        f"than its longest segment ({steps.max():.4g}), so it is not a closed contour.  An "
        "iso-line that runs into the border of an image is open: pad the image with "
        "background (vtkImageConstantPad) or fit the image itself"
    )
