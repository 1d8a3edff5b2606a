"""Tests of abff_vtk.interop.vtk_data, vtk_contours and vtk_files: sampled field, implicit function, polylines, files.

Every assertion is against known geometry (an exactly reproduced circle, the
analytic field, constructed ovals) or against an independent evaluation path
(``ImplicitBSpline.evaluate`` per point versus the separable grid evaluation).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImplicitBoolean, vtkPlane, vtkSphere
from vtkmodules.vtkFiltersCore import vtkClipPolyData, vtkContourFilter, vtkCutter
from vtkmodules.vtkFiltersExtraction import vtkExtractGeometry
from vtkmodules.vtkFiltersGeneral import vtkClipDataSet
from vtkmodules.vtkImagingHybrid import vtkSampleFunction
from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLPolyDataReader

import abff_vtk
from abff_vtk import CurveFormatError, ImplicitBSpline, InputError, zero_set
from abff_vtk.interop import (
    MAX_RESOLUTION,
    as_curve,
    count_branches_vtk,
    curve_from_field_data,
    sampled_zero_lines,
    to_image_data,
    to_implicit_function,
    to_lagrange_grid,
    write_vti,
    write_vtp,
    zero_set_lines,
)

RADIUS = 0.5
#: Rounding level for values of order one.
EXACT = 1e-12


def circle_field(x, y):
    return x**2 + y**2 - RADIUS**2


@pytest.fixture(scope="module")
def circle():
    """Quadratic spline reproducing x^2 + y^2 - 0.25 exactly, on a non-square domain."""
    return ImplicitBSpline.from_function(
        circle_field, order=3, size=(9, 11), domain=(-1.0, 1.2, -0.8, 0.9)
    )


def wavy_field(x, y):
    return (x - 0.4) ** 2 / 0.09 + (y - 0.1) ** 2 / 0.04 - 1.0 + 0.3 * np.sin(5 * x) * np.cos(3 * y)


@pytest.fixture(scope="module")
def wavy():
    """A cubic spline with no special structure (not a polynomial)."""
    return ImplicitBSpline.from_function(
        wavy_field, order=4, size=(15, 17), domain=(-0.3, 1.1, -0.5, 0.6)
    )


def random_points(curve, count, seed=0):
    xmin, xmax, ymin, ymax = curve.domain
    return np.random.default_rng(seed).uniform([xmin, ymin], [xmax, ymax], (count, 2))


# ------------------------------------------------------------- to_image_data
def test_image_spans_domain_x_fastest(circle):
    image = to_image_data(circle, resolution=(17, 23), gradient=True)  # (rows ny, columns nx)
    assert isinstance(image, pv.ImageData)
    assert image.dimensions == (23, 17, 1)
    xmin, xmax, ymin, ymax = circle.domain
    assert np.allclose(image.bounds[:4], (xmin, xmax, ymin, ymax), atol=1e-14)
    pts = image.points[:, :2]
    # the analytic field, exactly reproduced by the order-3 spline
    assert np.max(np.abs(image["f"] - circle_field(pts[:, 0], pts[:, 1]))) < EXACT
    assert np.max(np.abs(image["grad"][:, :2] - 2 * pts)) < EXACT
    assert np.all(image["grad"][:, 2] == 0)
    assert image.active_scalars_name == "f"


def test_image_equals_core_evaluation(wavy):
    image = to_image_data(wavy, resolution=(67, 101), gradient=True)
    pts = image.points[:, :2]
    scale = np.max(np.abs(image["f"]))
    # independent path: per-point local basis evaluation
    assert np.max(np.abs(image["f"] - wavy.evaluate(pts))) < EXACT * scale
    assert np.max(np.abs(image["grad"][:, :2] - wavy.gradient(pts))) < EXACT * 100 * scale
    nx, ny, _ = image.dimensions
    xs, ys = pts[:nx, 0], pts[::nx, 1]
    grid = wavy.evaluate_grid(xs, ys)
    assert np.max(np.abs(image["f"].reshape(ny, nx) - grid)) < EXACT * scale


def test_a_resolution_is_rows_then_columns_everywhere(wavy, monkeypatch):
    """``resolution=(rows ny, columns nx)``, like a grid's ``size``; an int is both."""
    from abff_vtk.interop import plot_fit, plots, vtk_lines

    rows, columns = 24, 40
    assert to_image_data(wavy, (rows, columns)).dimensions == (columns, rows, 1)
    assert to_image_data(wavy, 33).dimensions == (33, 33, 1)
    sampled = []
    real_sample = vtk_lines._sampled_image

    def spy_sample(curve, nx, ny, **kwargs):
        sampled.append(real_sample(curve, nx, ny, **kwargs))
        return sampled[-1]

    monkeypatch.setattr(vtk_lines, "_sampled_image", spy_sample)
    sampled_zero_lines(wavy, resolution=(rows, columns))
    count_branches_vtk(wavy, resolution=(rows, columns))
    assert [image.GetDimensions() for image in sampled] == [(columns, rows, 1)] * 2
    images = []
    real_image = plots.to_image_data

    def spy_image(*args, **kwargs):
        images.append(real_image(*args, **kwargs))
        return images[-1]

    monkeypatch.setattr(plots, "to_image_data", spy_image)
    plot_fit(wavy, show_field=True, resolution=(rows, columns), window_size=(64, 64), legend=False)
    assert [image.dimensions for image in images] == [(columns, rows, 1)]


@pytest.mark.parametrize(
    "resolution", [1, 0, -5, MAX_RESOLUTION + 1, (3, 9000), 2.5, True, (3,), (3, 3, 3), "64"]
)
def test_bad_resolution(circle, resolution):
    with pytest.raises(InputError, match="resolution"):
        to_image_data(circle, resolution)


def test_not_a_curve(tmp_path):
    with pytest.raises(InputError, match="ImplicitBSpline"):
        to_image_data(np.zeros((5, 5)))
    with pytest.raises(CurveFormatError):
        to_image_data({"format": "something else"})
    bad = tmp_path / "not_a_curve.json"
    bad.write_text(json.dumps({"hello": 1}))
    with pytest.raises(CurveFormatError):
        zero_set_lines(bad)
    garbage = tmp_path / "garbage.json"
    garbage.write_bytes(b"\x00\x01 not json")
    with pytest.raises(CurveFormatError):
        count_branches_vtk(garbage)


def test_as_curve_accepts_path(tmp_path, circle):
    path = tmp_path / "c.json"
    circle.save(path)
    assert np.array_equal(as_curve(path).coefficients, circle.coefficients)
    assert np.array_equal(as_curve(str(path)).coefficients, circle.coefficients)


# -------------------------------------------------------- implicit function
def test_lagrange_grid_structure(wavy):
    grid = to_lagrange_grid(wavy)
    m, n = wavy.shape
    assert grid.n_cells == (m - 3) * (n - 3)  # one cubic cell per knot interval
    assert set(grid.celltypes) == {pv.CellType.LAGRANGE_QUADRILATERAL}
    assert grid.n_points == (3 * (m - 3) + 1) * (3 * (n - 3) + 1)
    # every cell's area is one knot rectangle (node ordering is consistent)
    hx, hy = wavy.spacing
    areas = grid.compute_cell_sizes(length=False, volume=False)["Area"]
    assert np.allclose(areas, hx * hy, rtol=1e-10)


def test_implicit_function_matches_core_evaluation(wavy):
    """The stated accuracy: max |F - f| inside the domain is rounding (< 1e-12 max|f|).

    Measured with VTK 9.7: 7e-15 for values of size up to about 20, and
    9e-13 for gradients of size up to about 60.
    """
    function = to_implicit_function(wavy)
    pts = random_points(wavy, 3000)
    zs = np.random.default_rng(1).uniform(-3, 3, len(pts))
    values = np.array([function.FunctionValue(x, y, z) for (x, y), z in zip(pts, zs, strict=True)])
    grads = np.array(
        [function.FunctionGradient(x, y, z) for (x, y), z in zip(pts, zs, strict=True)]
    )
    exact = wavy.evaluate(pts)
    exact_grad = wavy.gradient(pts)
    scale = np.max(np.abs(exact))
    assert scale > 1.0
    assert np.max(np.abs(values - exact)) < EXACT * scale
    assert np.max(np.abs(grads[:, :2] - exact_grad)) < EXACT * np.max(np.abs(exact_grad))
    assert np.all(grads[:, 2] == 0.0)
    # the analytic field too (least-squares approximation, so a loose bound)
    assert np.max(np.abs(values - wavy_field(pts[:, 0], pts[:, 1]))) < 0.05 * scale


def test_implicit_function_on_domain_edges(circle):
    function = to_implicit_function(circle)
    xmin, xmax, ymin, ymax = circle.domain
    t = np.linspace(0, 1, 13)
    edge = np.concatenate(
        [
            np.column_stack([xmin + (xmax - xmin) * t, np.full_like(t, ymin)]),
            np.column_stack([xmin + (xmax - xmin) * t, np.full_like(t, ymax)]),
            np.column_stack([np.full_like(t, xmin), ymin + (ymax - ymin) * t]),
            np.column_stack([np.full_like(t, xmax), ymin + (ymax - ymin) * t]),
        ]
    )
    values = np.array([function.FunctionValue(x, y, 0.0) for x, y in edge])
    assert np.max(np.abs(values - circle_field(edge[:, 0], edge[:, 1]))) < EXACT


def test_implicit_function_outside_domain_follows_evaluate(circle):
    function = to_implicit_function(circle)
    x0, x1, y0, y1 = circle.domain
    # outside: the curve's outside value plus the distance from the domain, as in Python
    points = np.array([[x0 - 0.5, 0.0], [0.0, y1 + 2.0], [x1 + 3.0, y0 - 3.0], [x1 + 1e-6, 0.1]])
    values = np.array([function.FunctionValue(x, y, 0.0) for x, y in points])
    np.testing.assert_allclose(values, circle.evaluate(points), atol=EXACT)
    assert np.all(values > 0) and values[2] > values[1] > values[0]
    # the gradient points away from the domain
    gx, gy, gz = function.FunctionGradient(x1 + 3.0, 0.0, 0.0)
    assert (gx, gy, gz) == pytest.approx((1.0, 0.0, 0.0))
    # inside, the distance part adds nothing: the exact field
    inside = np.array([[0.1, 0.2], [x0 + 1e-3, y0 + 1e-3]])
    values = [function.FunctionValue(x, y, 5.0) for x, y in inside]
    np.testing.assert_allclose(values, circle.evaluate(inside), atol=EXACT)
    shifted = to_implicit_function(circle, out_value=-7.0)
    assert shifted.FunctionValue(x1 + 2.0, 0.0, 0) == pytest.approx(-5.0)
    with pytest.raises(InputError):
        to_implicit_function(circle, out_value=float("nan"))


def test_sample_function_matches_core(wavy):
    function = to_implicit_function(wavy)
    xmin, xmax, ymin, ymax = wavy.domain
    sampler = vtkSampleFunction()
    sampler.SetImplicitFunction(function)
    sampler.SetModelBounds(xmin, xmax, ymin, ymax, -1.0, 1.0)
    sampler.SetSampleDimensions(61, 47, 3)
    sampler.SetOutputScalarTypeToDouble()
    sampler.ComputeNormalsOn()
    sampler.Update()
    out = pv.wrap(sampler.GetOutput())
    values = np.asarray(out.point_data.active_scalars)
    exact = wavy.evaluate(out.points[:, :2])
    assert np.max(np.abs(values - exact)) < EXACT * np.max(np.abs(exact))
    # all three z-slices are the same field (F is a cylinder)
    slices = values.reshape(3, -1)
    assert np.array_equal(slices[0], slices[2])


def _plane_mesh(resolution: int) -> pv.PolyData:
    """A quad mesh of the plane z = 0 covering the curve's domain, double precision."""
    mesh = pv.Plane(
        center=(0.1, 0.05, 0.0),
        i_size=2.2,
        j_size=1.7,
        i_resolution=resolution,
        j_resolution=resolution,
    )
    mesh.points = mesh.points.astype(np.float64)
    return mesh


def test_cutter_on_plane_mesh(circle):
    mesh = _plane_mesh(120)
    cutter = vtkCutter()
    cutter.SetInputData(mesh)
    cutter.SetCutFunction(to_implicit_function(circle))
    cutter.SetValue(0, 0.0)
    cutter.Update()
    cut = pv.wrap(cutter.GetOutput())
    # reference: the same mesh carrying the exact field, contoured at 0
    reference = mesh.copy()
    reference["f"] = circle_field(mesh.points[:, 0], mesh.points[:, 1])
    ref = reference.contour([0.0], scalars="f")
    assert cut.n_points == ref.n_points > 100
    d, _ = _nearest(cut.points, ref.points)
    assert np.max(d) < 1e-12
    # known geometry: points near the circle of radius 0.5 (linear interpolation error)
    h = 2.2 / 120
    radius = np.hypot(cut.points[:, 0], cut.points[:, 1])
    assert np.max(np.abs(radius - RADIUS)) < h**2
    # vtkCutter on a plane mesh away from z = 0: the same cut
    lifted = mesh.translate((0, 0, 2.5))
    cutter.SetInputData(lifted)
    cutter.Update()
    lifted_cut = pv.wrap(cutter.GetOutput())
    assert lifted_cut.n_points == cut.n_points
    assert np.allclose(lifted_cut.points[:, 2], 2.5)


def _nearest(a, b):
    from scipy.spatial import cKDTree

    return cKDTree(b).query(a)


def test_clip_filters_accept_it(circle):
    function = to_implicit_function(circle)
    mesh = _plane_mesh(200).triangulate()
    clip = vtkClipPolyData()
    clip.SetInputData(mesh)
    clip.SetClipFunction(function)
    clip.InsideOutOn()  # keep f < 0
    clip.Update()
    area = pv.wrap(clip.GetOutput()).area
    assert area == pytest.approx(np.pi * RADIUS**2, rel=2e-4)

    grid = mesh.cast_to_unstructured_grid()
    clip_ds = vtkClipDataSet()
    clip_ds.SetInputData(grid)
    clip_ds.SetClipFunction(function)
    clip_ds.InsideOutOn()
    clip_ds.Update()
    assert pv.wrap(clip_ds.GetOutput()).area == pytest.approx(np.pi * RADIUS**2, rel=2e-4)


def test_extract_geometry_on_volume(circle):
    volume = pv.ImageData(
        dimensions=(41, 41, 5), spacing=(0.03, 0.03, 0.25), origin=(-0.6, -0.6, -0.5)
    )
    extract = vtkExtractGeometry()
    extract.SetInputData(volume)
    extract.SetImplicitFunction(to_implicit_function(circle))
    extract.ExtractInsideOn()
    extract.Update()
    inside = pv.wrap(extract.GetOutput())
    # exactly the voxels whose 8 corners satisfy x^2 + y^2 < r^2
    corner_in = circle_field(volume.points[:, 0], volume.points[:, 1]) < 0
    cells_in = 0
    for i in range(40):
        for j in range(40):
            ids = [k * 41 + m for k in (j, j + 1) for m in (i, i + 1)]
            cells_in += bool(np.all(corner_in[ids]))
    assert inside.n_cells == 4 * cells_in > 0


def test_implicit_boolean_with_vtk_primitives(circle):
    function = to_implicit_function(circle)
    sphere = vtkSphere()
    sphere.SetCenter(0.6, 0.0, 0.0)
    sphere.SetRadius(0.3)
    plane = vtkPlane()
    plane.SetOrigin(0.0, 0.2, 0.0)
    plane.SetNormal(0.0, 1.0, 0.0)
    union = vtkImplicitBoolean()
    union.SetOperationTypeToUnion()
    union.AddFunction(function)
    union.AddFunction(sphere)
    cut = vtkImplicitBoolean()
    cut.SetOperationTypeToIntersection()
    cut.AddFunction(function)
    cut.AddFunction(plane)
    pts = random_points(circle, 300, seed=3)
    f = circle_field(pts[:, 0], pts[:, 1])
    s = (pts[:, 0] - 0.6) ** 2 + pts[:, 1] ** 2 - 0.09
    p = pts[:, 1] - 0.2
    got_union = np.array([union.FunctionValue(x, y, 0.0) for x, y in pts])
    got_cut = np.array([cut.FunctionValue(x, y, 0.0) for x, y in pts])
    assert np.max(np.abs(got_union - np.minimum(f, s))) < EXACT
    assert np.max(np.abs(got_cut - np.maximum(f, p))) < EXACT


# ------------------------------------------------------------------- contour
def test_contour_of_exact_circle(circle):
    lines = zero_set_lines(circle)
    assert isinstance(lines, pv.PolyData)
    assert lines.n_cells == 1 and lines.n_lines == 1
    assert list(lines["branch_id"]) == [0]
    assert list(lines["additional"]) == [0]
    assert list(lines["closed"]) == [1]
    # certified zero set: every vertex is an exact zero of f
    radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    assert np.max(np.abs(radius - RADIUS)) < EXACT
    assert np.max(np.abs(lines["f"])) < EXACT
    assert np.all(lines.points[:, 2] == 0)
    # a closed polyline repeats its first point id at the end, and no other
    ids = lines.lines[1:]
    assert lines.lines[0] == lines.n_points + 1 and ids[0] == ids[-1]
    assert sorted(ids[:-1]) == list(range(lines.n_points))
    # the same branch as the report of the same zero set
    (component,) = abff_vtk.branch_report(circle).components
    assert np.array_equal(lines.points[:, :2], component)


def test_sampled_contour_of_exact_circle(circle):
    lines = sampled_zero_lines(circle, resolution=80)
    assert lines.n_cells == 1
    assert list(lines["branch_id"]) == [0] and list(lines["closed"]) == [1]
    radius = np.hypot(lines.points[:, 0], lines.points[:, 1])
    assert np.max(np.abs(radius - RADIUS)) < EXACT
    assert np.max(np.abs(lines["f"])) < EXACT
    # without refinement the iso-line vertices are only near the circle
    raw = sampled_zero_lines(circle, resolution=80, newton_steps=0)
    assert np.max(np.abs(np.hypot(raw.points[:, 0], raw.points[:, 1]) - RADIUS)) > 1e-6


def test_sampled_contour_refines_onto_cubic_curve(wavy):
    lines = sampled_zero_lines(wavy, resolution=128)
    pts = lines.points[:, :2]
    g = np.linalg.norm(wavy.gradient(pts), axis=1)
    assert np.max(np.abs(wavy.evaluate(pts)) / g) < 1e-10  # distance to the zero set


def test_contour_vertices_on_cubic_curve(wavy):
    lines = zero_set_lines(wavy)
    pts = lines.points[:, :2]
    g = np.linalg.norm(wavy.gradient(pts), axis=1)
    assert np.max(np.abs(wavy.evaluate(pts)) / g) < 1e-10
    assert np.array_equal(lines["f"], wavy.evaluate(pts))


@pytest.mark.parametrize("extra", [0, 1, 2])
def test_contour_labels_additional_branches(extra, ovals):
    curve = ovals(extra)
    lines = zero_set_lines(curve)
    assert lines.n_cells == extra + 1
    assert list(lines["branch_id"]) == list(range(extra + 1))  # ordered by rank
    assert int(lines["additional"].sum()) == extra
    assert np.all(lines["closed"] == 1)
    main = lines.extract_cells(np.flatnonzero(lines["branch_id"] == 0))
    centre = main.points[:, :2].mean(axis=0)
    assert np.allclose(centre, 0.5, atol=5e-3)
    assert np.allclose(np.hypot(*(main.points[:, :2] - 0.5).T), 0.3, atol=5e-3)
    for b in range(1, extra + 1):
        oval = lines.extract_cells(np.flatnonzero(lines["branch_id"] == b))
        assert np.linalg.norm(oval.points[:, :2].mean(axis=0) - 0.5) > 0.45


@pytest.mark.parametrize("extra", [0, 1, 2])
def test_sampled_contour_labels_additional_branches(extra, ovals):
    lines = sampled_zero_lines(ovals(extra), resolution=256)
    assert lines.n_cells == extra + 1
    assert sorted(lines["branch_id"]) == list(range(extra + 1))
    assert int(lines["additional"].sum()) == extra


def test_contour_main_branch_from_points(ovals):
    curve = ovals(2)
    angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    near_oval = np.column_stack([0.87 + 0.07 * np.cos(angle), 0.87 + 0.07 * np.sin(angle)])
    lines = zero_set_lines(curve, points=near_oval, expected=1)
    main = lines.extract_cells(np.flatnonzero(lines["additional"] == 0))
    assert np.allclose(main.points[:, :2].mean(axis=0), 0.87, atol=5e-3)
    # a list of contours, two expected branches: the oval and the main circle
    circle_pts = np.column_stack([0.5 + 0.3 * np.cos(angle), 0.5 + 0.3 * np.sin(angle)])
    lines = zero_set_lines(curve, points=[near_oval, circle_pts], expected=2)
    assert int(lines["additional"].sum()) == 1
    extra = lines.extract_cells(np.flatnonzero(lines["additional"] == 1))
    assert np.allclose(extra.points[:, :2].mean(axis=0), 0.13, atol=5e-3)
    # the sampled cross-check ranks the same way
    sampled = sampled_zero_lines(curve, resolution=256, points=[near_oval, circle_pts], expected=2)
    extra = sampled.extract_cells(np.flatnonzero(sampled["additional"] == 1))
    assert np.allclose(extra.points[:, :2].mean(axis=0), 0.13, atol=5e-3)
    # expected=0: every branch is additional; expected=3: none is
    assert zero_set_lines(curve, expected=0)["additional"].sum() == 3
    assert zero_set_lines(curve, expected=3)["additional"].sum() == 0


def test_contour_uses_the_given_report(ovals):
    curve = ovals(2)
    angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    near_oval = np.column_stack([0.87 + 0.07 * np.cos(angle), 0.87 + 0.07 * np.sin(angle)])
    report = abff_vtk.branch_report(curve, points=near_oval, expected=1)
    # points and expected are ignored when the report is given: it decides
    lines = zero_set_lines(curve, branches=report, expected=3)
    assert lines.n_cells == report.count == 3
    order = np.argsort(report.branch_ids)
    assert list(lines["branch_id"]) == [report.branch_ids[i] for i in order]
    assert list(lines["additional"]) == [int(report.is_additional[i]) for i in order]
    assert list(lines["closed"]) == [int(report.closed[i]) for i in order]
    main = lines.extract_cells(np.flatnonzero(lines["additional"] == 0))
    assert np.allclose(main.points[:, :2].mean(axis=0), 0.87, atol=5e-3)


def test_contour_refuses_bad_reports(ovals, circle):
    import dataclasses

    curve = ovals(1)
    report = abff_vtk.branch_report(curve)
    for bad in [report.components, {"count": 2}, 1]:
        with pytest.raises(InputError, match="BranchReport"):
            zero_set_lines(curve, branches=bad)
    # built positionally without closed / branch_ids
    fields = [getattr(report, f.name) for f in dataclasses.fields(report)]
    old = abff_vtk.BranchReport(*fields[:8])
    with pytest.raises(InputError, match="closed"):
        zero_set_lines(curve, branches=old)
    with pytest.raises(InputError, match="branch_ids"):
        zero_set_lines(curve, branches=dataclasses.replace(report, branch_ids=(0, 0)))
    # the report of another curve
    with pytest.raises(InputError, match="zero set"):
        zero_set_lines(circle, branches=report)


def test_contour_open_branch_ends_on_boundary():
    curve = ImplicitBSpline.from_function(lambda x, y: x - 0.5 - 0.2 * y**2, order=3, size=(8, 8))
    for lines in (zero_set_lines(curve), sampled_zero_lines(curve, resolution=33)):
        assert lines.n_cells == 1 and list(lines["closed"]) == [0]
        assert lines.lines[0] == lines.n_points  # no repeated point
        pts = lines.points[:, :2]
        assert np.max(np.abs(pts[:, 0] - 0.5 - 0.2 * pts[:, 1] ** 2)) < EXACT
        assert pts[:, 1].min() == 0.0 and pts[:, 1].max() == 1.0


def test_contour_empty_and_bad_options(circle):
    positive = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 + 1, order=3, size=(5, 5))
    for empty in (zero_set_lines(positive), sampled_zero_lines(positive, resolution=16)):
        assert empty.n_cells == 0 and "branch_id" in empty.cell_data
        assert "abff_curve" in empty.field_data
    bad_points = [
        {"expected": -1},
        {"expected": 1.0},
        {"points": np.zeros((4, 3, 2))},
        {"points": np.zeros((0, 2))},
        {"points": [[np.nan, 0.0]]},
    ]
    for kwargs in bad_points:
        with pytest.raises(InputError):
            zero_set_lines(circle, **kwargs)
    for kwargs in [*bad_points, {"newton_steps": True}, {"resolution": 1}]:
        with pytest.raises(InputError):
            sampled_zero_lines(circle, **kwargs)
    with pytest.raises(TypeError):
        zero_set_lines(circle, resolution=64)  # the certified lines sample nothing


# ---------------------------------------------------------- branch counting
@pytest.mark.parametrize("extra", [0, 1, 2])
def test_count_branches_vtk_known_ovals(extra, ovals):
    assert count_branches_vtk(ovals(extra), resolution=256) == extra + 1


def test_count_branches_vtk_none_and_open():
    positive = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 + 1, order=3, size=(5, 5))
    assert count_branches_vtk(positive, resolution=32) == 0
    three_lines = ImplicitBSpline.from_function(
        lambda x, y: (y - 0.2) * (y - 0.5) * (y - 0.8), order=4, size=(8, 8)
    )
    assert count_branches_vtk(three_lines, resolution=50) == 3


@pytest.mark.parametrize("extra", [0, 1, 2])
def test_count_branches_agrees_with_core(extra, ovals):
    """Cross-check with the core count (certified from the coefficients)."""
    core = zero_set(ovals(extra))
    assert core.certified
    assert core.count == count_branches_vtk(ovals(extra), resolution=256) == extra + 1


# --------------------------------------------------------------------- files
def test_vti_round_trip(tmp_path, wavy):
    path = write_vti(wavy, tmp_path / "field.vti", resolution=(30, 40))  # 30 rows, 40 columns
    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    assert image.GetDimensions() == (40, 30, 1)
    f = vtk_to_numpy(image.GetPointData().GetArray("f"))
    expected = to_image_data(wavy, (30, 40))
    assert np.array_equal(f, expected["f"])
    grad = vtk_to_numpy(image.GetPointData().GetArray("grad"))
    assert np.max(np.abs(grad[:, :2] - wavy.gradient(expected.points[:, :2]))) < 1e-9
    again = curve_from_field_data(image)
    assert np.array_equal(again.coefficients, wavy.coefficients)


def test_vtp_round_trip(tmp_path, ovals):
    curve = ovals(1)
    path = write_vtp(curve, tmp_path / "curve.vtp")
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    lines = pv.wrap(reader.GetOutput())
    expected = zero_set_lines(curve)
    assert lines.n_cells == 2
    assert np.array_equal(lines.points, expected.points)
    assert np.array_equal(lines.lines, expected.lines)
    assert list(lines["branch_id"]) == list(expected["branch_id"]) == [0, 1]
    assert list(lines["additional"]) == [0, 1]
    assert list(lines["closed"]) == [1, 1]
    assert np.array_equal(curve_from_field_data(lines).coefficients, curve.coefficients)
    # with a report: its labels (two expected branches, none additional)
    report = abff_vtk.branch_report(curve, expected=2)
    path = write_vtp(curve, tmp_path / "two.vtp", branches=report)
    reader.SetFileName(str(path))
    reader.Update()
    assert list(pv.wrap(reader.GetOutput())["additional"]) == [0, 0]
    with pytest.raises(InputError, match="BranchReport"):
        write_vtp(curve, tmp_path / "bad.vtp", branches="report")


def test_write_errors(tmp_path, circle):
    with pytest.raises(InputError, match=".vti"):
        write_vti(circle, tmp_path / "field.png")
    with pytest.raises(InputError, match=".vtp"):
        write_vtp(circle, tmp_path / "curve.vti")
    with pytest.raises(FileNotFoundError):
        write_vti(circle, tmp_path / "missing" / "field.vti", resolution=8)
    with pytest.raises(InputError):
        write_vti(circle, tmp_path / "f.vti", resolution=MAX_RESOLUTION + 1)
    with pytest.raises(CurveFormatError):
        curve_from_field_data(pv.PolyData())


def test_vtk_contour_filter_on_image_matches_count(ovals):
    """vtkContourFilter on the sampled field: one connected region per known branch."""
    for extra in range(3):
        image = to_image_data(ovals(extra), 256)
        contour_filter = vtkContourFilter()
        contour_filter.SetInputData(image)
        contour_filter.SetValue(0, 0.0)
        contour_filter.Update()
        regions = pv.wrap(contour_filter.GetOutput()).connectivity()
        assert np.unique(regions["RegionId"]).size == extra + 1


def test_join_polylines_restores_one_polyline_per_branch():
    from abff_vtk.interop.vtk_lines import _join_polylines

    # a closed loop 0..9 cut into three strips, one of them reversed, plus a
    # junction at point 20 where three open polylines meet (left alone)
    pieces = [np.array([0, 1, 2, 3]), np.array([6, 5, 4, 3]), np.array([6, 7, 8, 9, 0])]
    junction = [np.array([20, 21]), np.array([20, 22]), np.array([20, 23])]
    joined = _join_polylines(pieces + junction)
    loops = [p for p in joined if p[0] == p[-1]]
    assert len(loops) == 1 and sorted(loops[0][:-1]) == list(range(10))
    assert np.all(np.abs(np.diff(loops[0])) % 9 <= 1)  # consecutive around the loop
    assert len(joined) == 4


@pytest.mark.parametrize("name", ["fork", "triangle", "table", "circle"])
def test_counts_agree_with_core_on_real_fits(name):
    """Plain algebraic fits of the built-in shapes, some with additional branches."""
    points = abff_vtk.load_shape(name).points
    curve = abff_vtk.fit(points, method="af").curve
    core = abff_vtk.branch_report(curve, points=points)
    assert core.certified
    lines = zero_set_lines(curve, points=points)
    assert count_branches_vtk(curve) == core.count
    assert lines.n_cells == core.count
    order = np.argsort(core.branch_ids)
    assert list(lines["branch_id"]) == sorted(core.branch_ids)
    assert list(lines["additional"]) == [int(core.is_additional[i]) for i in order]
    assert int(lines["additional"].sum()) == core.additional
    # the sampled cross-check finds the same number of branches and additional ones
    sampled = sampled_zero_lines(curve, points=points)
    assert len(np.unique(sampled["branch_id"])) == core.count
    extra = np.unique(sampled["branch_id"][sampled["additional"] == 1])
    assert extra.size == core.additional
