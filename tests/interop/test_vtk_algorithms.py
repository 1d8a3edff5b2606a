"""Tests of abff_vtk.interop.vtk_algorithms and the ParaView plugin module.

Pipeline mechanics (MTime, re-execution, error path) are tested with a stand-in
for ``abff_vtk.fit`` that fits an exact circle by least squares, so they are
fast and independent of the fitting code; ``test_real_fit_in_pipeline`` runs
the toolkit's own ``abff_vtk.fit``.  Image input is always fitted for real (as
``abff-vtk fit IMAGE`` fits a picture), and compared with the command line's
curves.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPlane, vtkPolyData, vtkUnstructuredGrid
from vtkmodules.vtkFiltersCore import vtkContourFilter, vtkCutter, vtkStripper

import abff_vtk
from abff_vtk import ImplicitBSpline, InputError, zero_set
from abff_vtk.interop import CurveSource, FitFilter, contours_from_polydata

ROOT = Path(__file__).resolve().parents[2]
PLUGIN_FILE = ROOT / "plugins" / "paraview" / "abff_vtk_paraview.py"
EXAMPLE_PLUGIN = ROOT / "plugins" / "example_plugin"


# ----------------------------------------------------------------- helpers
class CircleFit:
    """Stand-in for ``abff_vtk.fit``: the least-squares circle as an exact quadratic spline."""

    def __init__(self):
        self.calls = []

    def __call__(self, points, method="abff", *, order=3, size=(17, 17), options=None, **rest):
        self.calls.append(
            {"points": points, "method": method, "order": order, "size": size,
             "options": options, **rest}
        )  # fmt: skip
        pts = np.concatenate(points) if isinstance(points, list) else np.asarray(points)
        a = np.column_stack([2 * pts, np.ones(len(pts))])
        (cx, cy, c), *_ = np.linalg.lstsq(a, (pts**2).sum(axis=1), rcond=None)
        r2 = c + cx**2 + cy**2
        r = np.sqrt(r2)
        curve = ImplicitBSpline.from_function(
            lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 - r2,
            order=order,
            size=size,
            domain=(cx - 2 * r, cx + 2 * r, cy - 2 * r, cy + 2 * r),
        )
        return types.SimpleNamespace(curve=curve, report=None)


@pytest.fixture
def circle_fit(monkeypatch):
    fake = CircleFit()
    monkeypatch.setattr(abff_vtk, "fit", fake, raising=False)
    return fake


def circle_polydata(radius=2.0, centre=(1.0, -0.5), count=60, closed_line=True) -> pv.PolyData:
    t = np.linspace(0, 2 * np.pi, count, endpoint=False)
    pts = np.column_stack(
        [centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.zeros(count)]
    )
    ids = np.r_[np.arange(count), 0] if closed_line else np.arange(count)
    return pv.PolyData(pts, lines=np.r_[len(ids), ids])


class Errors:
    """Collects VTK ErrorEvents of an algorithm and of its executive."""

    def __init__(self, algorithm):
        self.messages = []
        algorithm.AddObserver("ErrorEvent", self)
        algorithm.GetExecutive().AddObserver("ErrorEvent", self)

    def __call__(self, obj, event, message):
        self.messages.append(message)

    CallDataType = "string0"


# ---------------------------------------------------------------- polydata
def test_contours_from_polydata():
    line = circle_polydata(count=30)
    (contour,) = contours_from_polydata(line)
    assert contour.shape == (30, 2)  # the closing repeat is dropped
    two = line.merge(circle_polydata(radius=0.5, count=20, closed_line=False), merge_points=False)
    shapes = sorted(c.shape for c in contours_from_polydata(two))
    assert shapes == [(20, 2), (30, 2)]
    cloud = pv.PolyData(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]))
    (only,) = contours_from_polydata(cloud)
    assert np.array_equal(only, [[0, 0], [1, 0], [1, 1], [0, 1]])
    with pytest.raises(InputError, match="no points"):
        contours_from_polydata(vtkPolyData())


def disc_image(radius=1.2, centre=(0.1, -0.05), n=120, spacing=0.025) -> pv.ImageData:
    """The distance from a centre sampled on an image: its iso-line ``radius`` is a circle."""
    image = pv.ImageData(
        dimensions=(n, n, 1), spacing=(spacing, spacing, 1), origin=(-1.5, -1.5, 0)
    )
    image["distance"] = np.hypot(image.points[:, 0] - centre[0], image.points[:, 1] - centre[1])
    return image


def on_circle(contour, radius=1.2, centre=(0.1, -0.05), tol=2e-3) -> bool:
    return bool(np.max(np.abs(np.hypot(*(contour - centre).T) - radius)) < tol)


@pytest.mark.parametrize("stripper", [False, True])
def test_contour_filter_output_is_chained_into_closed_loops(stripper):
    iso = vtkContourFilter()
    iso.SetInputData(disc_image())
    iso.SetValue(0, 1.2)
    last = iso
    if stripper:
        last = vtkStripper()
        last.SetInputConnection(iso.GetOutputPort())
        last.SetMaximumLength(40)  # strips broken into pieces, as a long outline is
    last.Update()
    lines = last.GetOutput()
    assert lines.GetLines().GetMaxCellSize() == (41 if stripper else 2)
    (contour,) = contours_from_polydata(lines)
    assert len(contour) == lines.GetNumberOfPoints()  # every point once, none repeated
    assert on_circle(contour)
    steps = np.hypot(*np.diff(np.r_[contour, contour[:1]], axis=0).T)
    assert steps.max() < 0.05  # in order along the circle: neighbours are one cell apart


def test_cutter_output_and_duplicate_points_are_one_loop_each():
    sphere = pv.Sphere(radius=2.0, theta_resolution=60, phi_resolution=60)
    plane = vtkPlane()
    plane.SetOrigin(0.0, 0.0, 0.5)
    plane.SetNormal(0.0, 0.0, 1.0)
    cutter = vtkCutter()
    cutter.SetInputData(sphere)
    cutter.SetCutFunction(plane)
    cutter.Update()
    cut = pv.wrap(cutter.GetOutput())
    (loop,) = contours_from_polydata(cut)  # z = 0.5 is ignored
    assert np.allclose(np.hypot(*loop.T), np.sqrt(4.0 - 0.25), atol=0.02)
    # every segment with its own two points (a filter that does not merge points)
    soup = pv.PolyData(
        np.concatenate([cut.points[c] for c in cut.lines.reshape(-1, 3)[:, 1:]]),
        lines=np.c_[np.full(cut.n_cells, 2), np.arange(2 * cut.n_cells).reshape(-1, 2)].ravel(),
    )
    assert cut.lines.reshape(-1, 3)[:, 0].max() == 2 and soup.n_points == 2 * cut.n_points
    (again,) = contours_from_polydata(soup.merge(soup, merge_points=False))  # and twice over
    assert len(again) == len(loop) and np.allclose(
        np.hypot(*again.T), np.hypot(*loop.T).mean(), atol=0.02
    )
    two = cut.merge(cut.translate((10.0, 0.0, 0.0)), merge_points=False)
    assert [len(c) for c in contours_from_polydata(two)] == [len(loop)] * 2


def test_open_chains_and_branching_lines_are_refused_saying_where():
    cut_by_border = disc_image(radius=1.2, centre=(1.0, 0.0))  # the circle runs off the image
    iso = vtkContourFilter()
    iso.SetInputData(cut_by_border)
    iso.SetValue(0, 1.2)
    iso.Update()
    with pytest.raises(InputError, match="open chain .* border of an image"):
        contours_from_polydata(iso.GetOutput())
    fit_filter = FitFilter()
    errors = Errors(fit_filter)
    fit_filter.SetInputConnection(iso.GetOutputPort())
    assert not fit_filter.Update()  # through VTK's ErrorEvent, nothing raised
    assert any("open chain" in m for m in errors.messages)
    star = pv.PolyData(
        np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]),
        lines=[2, 0, 1, 2, 0, 2, 2, 0, 3, 2, 1, 2, 2, 3, 4, 2, 4, 1],
    )
    with pytest.raises(InputError, match=r"branch: 3 segments meet at \(0, 0\)"):
        contours_from_polydata(star)
    with pytest.raises(InputError, match="only 2 distinct points"):
        contours_from_polydata(pv.PolyData(np.eye(3), lines=[2, 0, 1]))
    with pytest.raises(InputError, match="no segment between two distinct points"):
        contours_from_polydata(pv.PolyData(np.zeros((2, 3)), lines=[2, 0, 1]))


def test_real_fit_of_contour_filter_line_soup():
    iso = vtkContourFilter()
    iso.SetInputData(disc_image())
    iso.SetValue(0, 1.2)
    fit_filter = FitFilter()
    fit_filter.SetInputConnection(iso.GetOutputPort())
    fit_filter.SetMethod("dff")
    fit_filter.SetSize(9)
    assert fit_filter.Update(), fit_filter.last_error
    lines = fit_filter.GetOutputDataObject(1)
    assert lines.GetNumberOfCells() == 1
    xy = vtk_to_numpy(lines.GetPoints().GetData())[:, :2]
    assert on_circle(xy, tol=0.01)


# ------------------------------------------------------------- mechanics
def test_pipeline_outputs_and_reexecution(circle_fit):
    source = circle_polydata()
    fit_filter = FitFilter()
    fit_filter.SetInputData(source)
    fit_filter.SetResolution(96)
    contour_filter = vtkContourFilter()
    contour_filter.SetInputConnection(fit_filter.GetOutputPort(0))
    contour_filter.SetValue(0, 0.0)
    contour_filter.Update()
    assert fit_filter.execution_count == 1 and fit_filter.fit_count == 1

    field = fit_filter.GetOutputDataObject(0)
    assert isinstance(field, vtkImageData) and field.GetDimensions() == (96, 96, 1)
    lines = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert lines.n_cells == 1 and int(lines["additional"].sum()) == 0
    # known geometry: the stand-in fit is the exact circle of radius 2 about (1, -0.5)
    radius = np.hypot(lines.points[:, 0] - 1.0, lines.points[:, 1] + 0.5)
    assert np.max(np.abs(radius - 2.0)) < 1e-9
    iso = pv.wrap(contour_filter.GetOutput())
    assert np.max(np.abs(np.hypot(iso.points[:, 0] - 1, iso.points[:, 1] + 0.5) - 2)) < 0.01

    # nothing changed: no re-execution
    contour_filter.Update()
    fit_filter.SetResolution(96)
    fit_filter.SetMethod("abff")
    contour_filter.Update()
    assert fit_filter.execution_count == 1
    # a sampling parameter: re-executes, re-samples, does not fit again
    fit_filter.SetResolution(64, 80)  # 64 rows (y) of 80 columns (x), like a grid's size
    contour_filter.Update()
    assert (fit_filter.execution_count, fit_filter.fit_count) == (2, 1)
    assert fit_filter.GetResolution() == (64, 80)
    assert fit_filter.GetOutputDataObject(0).GetDimensions() == (80, 64, 1)
    # a fitting parameter: fits again, with the new value
    fit_filter.SetOrder(4)
    fit_filter.SetSize(9, 11)
    fit_filter.SetStrategy("paper")
    fit_filter.SetSeed(5)
    contour_filter.Update()
    assert (fit_filter.execution_count, fit_filter.fit_count) == (3, 2)
    last = circle_fit.calls[-1]
    assert (last["method"], last["order"], last["size"], last["options"]) == (
        "abff", 4, (9, 11), abff_vtk.ABFFOptions(strategy="paper", seed=5),
    )  # fmt: skip
    # DFF has no options: the strategy and the seed are kept for a later method "abff"
    fit_filter.SetMethod("dff")
    contour_filter.Update()
    assert fit_filter.fit_count == 3
    last = circle_fit.calls[-1]
    assert (last["method"], last["options"], last["measure"]) == ("dff", None, True)
    # the input changed upstream: fits again
    source.points *= 2.0
    contour_filter.Update()
    assert fit_filter.fit_count == 4
    assert fit_filter.GetCurve().order == 4
    assert fit_filter.GetResult() is not None


def test_implicit_function_of_filter_cuts_a_plane(circle_fit):
    fit_filter = FitFilter()
    fit_filter.SetInputData(circle_polydata(radius=1.0, centre=(0.0, 0.0)))
    fit_filter.Update()
    plane = pv.Plane(i_size=3, j_size=3, i_resolution=150, j_resolution=150)
    cutter = vtkCutter()
    cutter.SetInputData(plane)
    cutter.SetCutFunction(fit_filter.GetImplicitFunction())
    cutter.Update()
    cut = pv.wrap(cutter.GetOutput())
    assert cut.n_points > 100
    assert np.max(np.abs(np.hypot(cut.points[:, 0], cut.points[:, 1]) - 1.0)) < 1e-3


def test_one_implicit_function_follows_two_refits():
    """A clip and a cut built before the first Update follow each new fit (real fits)."""
    from vtkmodules.vtkFiltersCore import vtkClipPolyData

    fit_filter = FitFilter()
    fit_filter.SetMethod("dff")  # the fastest real fit; the function is the same for every method
    fit_filter.SetSize(9)
    function = fit_filter.GetImplicitFunction()
    assert fit_filter.GetImplicitFunction() is function
    plane = pv.Plane(i_size=6, j_size=6, i_resolution=120, j_resolution=120)
    clip = vtkClipPolyData()  # keeps f < 0: the inside of the curve
    clip.SetInputData(plane)
    clip.SetClipFunction(function)
    clip.InsideOutOn()
    cutter = vtkCutter()
    cutter.SetInputData(plane)
    cutter.SetCutFunction(function)
    clip.Update()
    cutter.Update()
    assert clip.GetOutput().GetNumberOfCells() == 0  # nothing is inside before a fit
    assert cutter.GetOutput().GetNumberOfPoints() == 0

    def radii():
        clip.Update()
        cutter.Update()
        cut = vtk_to_numpy(cutter.GetOutput().GetPoints().GetData())
        inside = vtk_to_numpy(clip.GetOutput().GetPoints().GetData())
        return np.hypot(cut[:, 0], cut[:, 1]), np.hypot(inside[:, 0], inside[:, 1]).max()

    stamps = [function.GetMTime()]
    for radius, change in ((1.0, None), (2.0, "input"), (2.0, "size")):
        if change != "size":
            fit_filter.SetInputData(circle_polydata(radius=radius, centre=(0.0, 0.0), count=80))
        else:
            fit_filter.SetSize(11)
        assert fit_filter.Update()
        assert fit_filter.GetImplicitFunction() is function
        stamps.append(function.GetMTime())
        cut, farthest = radii()
        assert np.max(np.abs(cut - radius)) < 0.02 * radius  # the cut is the new circle
        assert radius - 0.1 < farthest < radius + 0.1  # the clip keeps its inside
        curve = fit_filter.GetCurve()  # exactly the curve's values, through the one object
        xy = np.array([[0.3 * radius, 0.1], [radius, 0.0]])
        values = [function.FunctionValue(x, y, 0.0) for x, y in xy]
        assert np.allclose(values, curve.evaluate(xy), rtol=0, atol=1e-12)
    assert stamps == sorted(set(stamps))  # each refit moved the MTime
    fit_filter.SetResolution(33)  # a re-sampling only: the same curve, the same MTime
    fit_filter.Update()
    assert function.GetMTime() == stamps[-1]
    assert fit_filter.fit_count == 3  # (the input's wrapper was collected: no refit for that)


def test_image_input_in_world_coordinates():
    # an anti-aliased disc of radius 3 world units about (10, 20), spacing 0.25
    image = pv.ImageData(dimensions=(60, 50, 1), spacing=(0.25, 0.25, 1), origin=(3.0, 14.0, 0))
    d = np.hypot(image.points[:, 0] - 10.0, image.points[:, 1] - 20.0)
    image["intensity"] = np.clip((3.0 - d) / 0.25 + 0.5, 0.0, 1.0)
    fit_filter = FitFilter()
    fit_filter.SetInputData(image)
    fit_filter.SetLevel(0.5)
    fit_filter.Update()
    assert fit_filter.last_error is None
    (points,) = fit_filter._label_points()  # the contour fitted, in world coordinates
    assert np.max(np.abs(np.hypot(points[:, 0] - 10, points[:, 1] - 20) - 3.0)) < 0.02
    lines = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert lines.n_cells == 1 and int(lines["additional"].sum()) == 0
    assert np.max(np.abs(np.hypot(lines.points[:, 0] - 10, lines.points[:, 1] - 20) - 3.0)) < 0.05
    metadata = fit_filter.GetCurve().metadata
    assert metadata["coordinates"] == "world" and metadata["pixel_spacing"] == [0.25, 0.25]
    assert metadata["y_axis"].startswith("up")


def test_contour_filter_regions_match_core_count(ovals):
    """vtkContourFilter on the field output: one region per branch of the core count."""
    for extra in range(3):
        curve = ovals(extra)
        source = CurveSource()
        source.SetCurve(curve)
        source.SetResolution(256)
        contour_filter = vtkContourFilter()
        contour_filter.SetInputConnection(source.GetOutputPort(0))
        contour_filter.SetValue(0, 0.0)
        contour_filter.Update()
        regions = pv.wrap(contour_filter.GetOutput()).connectivity()
        core = zero_set(curve)
        assert np.unique(regions["RegionId"]).size == core.count == extra + 1
        lines = pv.wrap(source.GetOutputDataObject(1))
        assert int(lines["additional"].sum()) == extra


def test_curve_source_reads_file(tmp_path, ovals):
    curve = ovals(1)
    path = tmp_path / "curve.json"
    curve.save(path)
    source = CurveSource()
    source.SetFileName(path)
    source.SetResolution(128)
    source.SetExpectedBranches(2)
    source.Update()
    assert source.GetOutputDataObject(0).GetDimensions() == (128, 128, 1)
    assert int(pv.wrap(source.GetOutputDataObject(1))["additional"].sum()) == 0
    assert np.array_equal(source.GetCurve().coefficients, curve.coefficients)
    count = source.execution_count
    source.SetFileName(str(path))
    source.Update()
    assert source.execution_count == count
    # a non-square resolution: (rows ny, columns nx); the file is not read again, and the
    # polylines (and the curve's JSON) are those of the first execution
    lines = source.GetOutputDataObject(1)
    source.SetResolution(40, 70)
    source.Update()
    assert source.execution_count == count + 1
    assert source.GetOutputDataObject(0).GetDimensions() == (70, 40, 1)
    again = source.GetOutputDataObject(1)
    assert again.GetNumberOfCells() == lines.GetNumberOfCells()
    assert np.array_equal(
        vtk_to_numpy(again.GetPoints().GetData()), vtk_to_numpy(lines.GetPoints().GetData())
    )
    # a rewritten file is read again
    ovals(0).save(path)
    source.Modified()
    source.Update()
    assert np.array_equal(source.GetCurve().coefficients, ovals(0).coefficients)
    assert int(pv.wrap(source.GetOutputDataObject(1))["additional"].sum()) == 0


# ------------------------------------------------------------- error path
def test_errors_are_reported_through_vtk(circle_fit, tmp_path):
    empty = FitFilter()
    empty.SetInputData(pv.PolyData())
    errors = Errors(empty)
    assert not empty.Update()  # no Python exception
    assert any("no points" in m for m in errors.messages)
    assert "no points" in empty.last_error

    unconnected = FitFilter()
    errors = Errors(unconnected)
    unconnected.Update()
    assert any("0 connections" in m for m in errors.messages)

    wrong_type = FitFilter()
    wrong_type.SetInputData(vtkUnstructuredGrid())
    errors = Errors(wrong_type)
    wrong_type.Update()
    assert errors.messages and wrong_type.execution_count == 0

    volume = FitFilter()
    volume.SetInputData(pv.ImageData(dimensions=(5, 5, 5)))
    volume.GetInputDataObject(0, 0).point_data["v"] = np.arange(125.0)
    errors = Errors(volume)
    assert not volume.Update()
    assert any("2-D image" in m for m in errors.messages)

    bad_file = tmp_path / "not_a_curve.json"
    bad_file.write_text('{"format": "nope"}')
    source = CurveSource()
    source.SetFileName(bad_file)
    errors = Errors(source)
    assert not source.Update()
    assert any('"format"' in m for m in errors.messages)
    nothing = CurveSource()
    errors = Errors(nothing)
    assert not nothing.Update()
    assert any("neither a file name nor a curve" in m for m in errors.messages)

    before = FitFilter().GetImplicitFunction()  # usable before any curve: outside everywhere
    assert before.FunctionValue(0.3, -2.0, 5.0) == 1.0
    assert tuple(before.FunctionGradient(0.3, -2.0, 5.0)) == (0.0, 0.0, 0.0)


def test_fit_failure_goes_through_vtk(monkeypatch):
    def failing_fit(points, **options):
        raise abff_vtk.FitError("calibration diverged")

    monkeypatch.setattr(abff_vtk, "fit", failing_fit, raising=False)
    fit_filter = FitFilter()
    fit_filter.SetInputData(circle_polydata())
    errors = Errors(fit_filter)
    assert not fit_filter.Update()
    assert "calibration diverged" in errors.messages
    assert fit_filter.last_error == "calibration diverged"


@pytest.mark.parametrize(
    ("setter", "value"),
    [
        ("SetMethod", "magic"),
        ("SetOrder", 5),
        ("SetOrder", True),
        ("SetSize", (2, 17)),
        ("SetSize", (1, 2, 3)),
        ("SetSeed", -1),
        ("SetResolution", 1),
        ("SetResolution", 9000),
        ("SetExpectedBranches", -1),
        ("SetLevel", float("inf")),
        ("SetContours", "some"),
        ("SetTolerancePx", -1),
        ("SetTolerancePx", 0),
        ("SetTolerancePx", 33),
        ("SetTolerancePx", None),
        ("SetTolerancePx", "0.5"),
        ("SetMinWidth", -1),
        ("SetMinWidth", 65),
        ("SetMinWidth", float("nan")),
        ("SetMinWidth", True),
        ("SetMinArea", -1),
        ("SetMinArea", float("inf")),
        ("SetMinArea", "10"),
        ("SetInvert", "yes"),
        ("SetInvert", 1),
        ("SetHoles", None),
        ("SetHoles", "no"),
        ("SetSize", "automatic"),
        ("SetMaxSize", 4),
        ("SetMaxSize", 2000),
        ("SetMaxSize", 20.5),
        ("SetTolerance", 0),
        ("SetTolerance", float("nan")),
        ("SetOmega1", -1.0),
        ("SetOmega2", float("inf")),
        ("SetChannel", "purple"),
        ("SetChannel", -1),
        ("SetChannel", 1.5),
        ("SetLabel", 2.5),
        ("SetLabel", True),
        ("SetMaskSmoothing", -1),
        ("SetMaskSmoothing", 501),
        ("SetNumPoints", 2),
        ("SetPointSpacing", 0),
    ],
)
def test_bad_parameters_raise_in_python(setter, value):
    with pytest.raises(InputError):
        getattr(FitFilter(), setter)(value)


def test_bad_image_settings_say_what_is_accepted_and_store_nothing():
    fit_filter = FitFilter()
    mtime = fit_filter.GetMTime()
    with pytest.raises(InputError, match="fidelity tolerance .* greater than 0"):
        fit_filter.SetTolerancePx(-1)
    with pytest.raises(InputError, match="min_width must be a number of pixels from 0 to 64"):
        fit_filter.SetMinWidth(-1)
    with pytest.raises(InputError, match="min_area must be a finite number >= 0"):
        fit_filter.SetMinArea(-1.0)
    with pytest.raises(InputError, match="invert must be True .* False .* or None"):
        fit_filter.SetInvert("yes")
    assert fit_filter.GetMTime() == mtime
    assert (fit_filter.GetTolerancePx(), fit_filter.GetMinWidth()) == (0.5, None)
    assert (fit_filter.GetMinArea(), fit_filter.GetInvert(), fit_filter.GetHoles()) == (
        None, None, True,
    )  # fmt: skip
    assert fit_filter.GetEffectiveMinWidth() == 1.0
    fit_filter.SetTolerancePx(0.25)
    assert fit_filter.GetEffectiveMinWidth() == 0.5  # twice the tolerance ...
    fit_filter.SetMinWidth(np.float64(3))
    assert fit_filter.GetEffectiveMinWidth() == 3.0  # ... unless set
    fit_filter.SetMinWidth(None)
    assert fit_filter.GetEffectiveMinWidth() == 0.5


def test_size_under_2k_minus_1_is_refused_naming_size_and_minimum():
    fit_filter = FitFilter()
    assert fit_filter.GetOrder() == 3
    for bad in (3, 4, (5, 4), "3x3"):
        with pytest.raises(InputError, match=r"size \d+x\d+.*at least 5 x 5"):
            fit_filter.SetSize(bad)
    assert fit_filter.GetSize() == (17, 17)  # nothing stored
    fit_filter.SetSize(5)  # 2K - 1 for order 3
    assert fit_filter.GetSize() == (5, 5)
    fit_filter.SetSize("5x6")  # the text form fit() takes
    assert fit_filter.GetSize() == (5, 6)
    fit_filter.SetSize("auto")  # the size search, see test_auto_size_searches_the_grid
    assert fit_filter.GetSize() == "auto"
    fit_filter.SetSize(7)
    fit_filter.SetOrder(4)
    with pytest.raises(InputError, match=r"size 5x5.*at least 7 x 7"):
        fit_filter.SetSize(5, 5)


def test_auto_size_searches_the_grid():
    """``SetSize("auto")`` with ``SetMaxSize`` / ``SetTolerance``, for points and images (real fits)."""
    fit_filter = FitFilter()
    fit_filter.SetMethod("dff")
    fit_filter.SetInputData(circle_polydata(radius=1.0, centre=(0.0, 0.0), count=80))
    fit_filter.SetSize("auto")
    fit_filter.SetMaxSize(9)
    fit_filter.SetTolerance(1e-6)  # out of reach: the search stops at the largest grid
    assert fit_filter.Update(), fit_filter.last_error
    assert max(fit_filter.GetResult().report.size) == 9
    fit_filter.SetMaxSize(None)  # back to 65; a tolerance met at once stops it early
    fit_filter.SetTolerance(0.05)
    assert fit_filter.Update(), fit_filter.last_error
    assert max(fit_filter.GetResult().report.size) < 17
    with pytest.raises(InputError, match="max_size"):
        fit_filter.SetMaxSize(3)
    assert fit_filter.GetMaxSize() is None  # nothing stored
    fit_filter.SetMaxSize(5)  # 2K - 1 for order 3, not for order 4
    with pytest.raises(InputError, match="order 4 does not fit the filter's current max size 5"):
        fit_filter.SetOrder(4)
    fit_filter.SetMaxSize(None)
    fit_filter.SetSize(7)  # a fixed size: the search's settings do not apply
    assert fit_filter.Update()
    assert fit_filter.GetResult().report.size == (7, 7)

    image = disc_image()  # the picture's search, its largest side set
    image.set_active_scalars("distance")
    image_filter = FitFilter()
    image_filter.SetInputData(image)
    image_filter.SetMethod("dff")
    image_filter.SetLevel(1.2)
    image_filter.SetSize("auto")
    image_filter.SetMaxSize(11)
    assert image_filter.Update(), image_filter.last_error
    assert max(image_filter.GetResult().report.size) <= 11


def test_colour_images_are_traced_in_the_channel_asked_for():
    """RGB scalars in VTK's order; names and indices; label images; resampling (real fits)."""
    image = pv.ImageData(dimensions=(80, 60, 1), spacing=(0.1, 0.1, 1), origin=(0.0, 0.0, 0))
    x, y = image.points[:, 0], image.points[:, 1]
    red = np.hypot(x - 3.0, y - 3.0) < 2.0  # a red disc and a smaller blue one
    blue = np.hypot(x - 6.0, y - 3.0) < 1.0
    rgb = np.zeros((image.n_points, 3), dtype=np.uint8)
    rgb[red, 0] = 255
    rgb[blue, 2] = 255
    image["rgb"] = rgb
    fit_filter = FitFilter()
    fit_filter.SetInputData(image)
    fit_filter.SetMethod("dff")
    fit_filter.SetSize(9)

    def centre_and_radius():
        assert fit_filter.Update(), fit_filter.last_error
        xy = np.concatenate(fit_filter._points)
        centre = xy.mean(axis=0)
        return centre, np.hypot(*(xy - centre).T).mean()

    for channel, (cx, r) in (
        ("red", (3.0, 2.0)),
        (0, (3.0, 2.0)),
        ("blue", (6.0, 1.0)),
        (2, (6.0, 1.0)),
    ):
        fit_filter.SetChannel(channel)
        centre, radius = centre_and_radius()
        assert abs(centre[0] - cx) < 0.05 and abs(radius - r) < 0.1, channel
    fit_filter.SetChannel(5)
    errors = Errors(fit_filter)
    assert not fit_filter.Update()
    assert any("channel 5 is out of range" in m and "VTK's order" in m for m in errors.messages)
    fit_filter.SetChannel("green")  # nothing there
    assert not fit_filter.Update()
    fit_filter.SetChannel(None)
    fit_filter.SetNumPoints(50)
    assert fit_filter.Update(), fit_filter.last_error
    assert [len(p) for p in fit_filter._points] == [50]
    with pytest.raises(InputError, match="not both"):
        fit_filter.SetPointSpacing(0.1)

    labels = pv.ImageData(dimensions=(80, 60, 1), spacing=(0.1, 0.1, 1))
    labels["label"] = (red * 1 + blue * 2).astype(np.uint8)
    label_filter = FitFilter()
    label_filter.SetInputData(labels)
    label_filter.SetMethod("dff")
    label_filter.SetSize(9)
    label_filter.SetLabel(2)
    assert label_filter.Update(), label_filter.last_error
    xy = np.concatenate(label_filter._points)
    assert abs(xy[:, 0].mean() - 6.0) < 0.05


def test_order_and_size_are_validated_together():
    fit_filter = FitFilter()
    fit_filter.SetSize(5)
    mtime = fit_filter.GetMTime()
    with pytest.raises(InputError, match=r"order 4 does not fit .* size 5x5.*at least 7 x 7"):
        fit_filter.SetOrder(4)
    assert (fit_filter.GetOrder(), fit_filter.GetSize()) == (3, (5, 5))  # nothing stored
    assert fit_filter.GetMTime() == mtime  # a refused value does not modify the filter
    fit_filter.SetSize(7, 9)
    fit_filter.SetOrder(4)  # now it fits
    assert (fit_filter.GetOrder(), fit_filter.GetSize()) == (4, (7, 9))
    with pytest.raises(InputError, match=r"order must be 3 .* or 4"):
        fit_filter.SetOrder(5)  # a bad order alone keeps its own message


def test_af_grid_limit_applies_to_method_and_size():
    from abff_vtk.fitting.af import MAX_AF_COEFFICIENTS

    side = int(np.sqrt(MAX_AF_COEFFICIENTS)) + 1
    fit_filter = FitFilter()
    fit_filter.SetSize(side)  # fine for ABFF
    with pytest.raises(InputError, match="method 'af' does not fit .*too large for method 'af'"):
        fit_filter.SetMethod("af")
    assert fit_filter.GetMethod() == "abff"
    fit_filter.SetSize(17)
    fit_filter.SetMethod("af")
    with pytest.raises(InputError, match="too large for method 'af'"):
        fit_filter.SetSize(side)
    assert fit_filter.GetSize() == (17, 17)


def test_unknown_method_names_the_methods_of_fitting():
    from abff_vtk.fitting import METHODS

    with pytest.raises(InputError, match="nope") as caught:
        FitFilter().SetMethod("nope")
    assert all(name in str(caught.value) for name in METHODS)
    assert f"one of {', '.join(METHODS)}" in str(caught.value)


def test_valid_fit_settings_are_stored_and_refit(circle_fit):
    fit_filter = FitFilter()
    fit_filter.SetInputData(circle_polydata())
    errors = Errors(fit_filter)
    assert fit_filter.Update(), errors.messages
    assert fit_filter.fit_count == 1
    fit_filter.SetMethod("DFF")  # normalised like fit() does
    fit_filter.SetSize(7, 9)
    fit_filter.SetOrder(4)
    fit_filter.SetStrategy("paper")
    fit_filter.SetSeed(np.int64(3))
    assert (fit_filter.GetMethod(), fit_filter.GetOrder(), fit_filter.GetSize()) == (
        "dff", 4, (7, 9),
    )  # fmt: skip
    assert (fit_filter.GetStrategy(), fit_filter.GetSeed()) == ("paper", 3)
    assert fit_filter.Update(), errors.messages
    assert fit_filter.fit_count == 2
    last = circle_fit.calls[-1]
    assert (last["method"], last["order"], last["size"], last["options"]) == (
        "dff",
        4,
        (7, 9),
        None,
    )
    fit_filter.SetMethod("abff")
    assert fit_filter.Update(), errors.messages
    assert circle_fit.calls[-1]["options"] == abff_vtk.ABFFOptions(strategy="paper", seed=3)


# ------------------------------------------------------------- real fitting
def dumbbell(neck: int = 1) -> np.ndarray:
    """Two discs of radius 22 joined by a bar ``neck`` pixels thick (rows: y, columns: x)."""
    y, x = np.mgrid[0:64, 0:150]
    mask = (np.hypot(x - 32, y - 32) < 22) | (np.hypot(x - 118, y - 32) < 22)
    mask |= (y >= 32) & (y < 32 + neck) & (x > 50) & (x < 100)
    return mask.astype(np.uint8) * 255


def picture(array: np.ndarray) -> pv.ImageData:
    """``array`` as a VTK image whose world coordinates are its pixel coordinates."""
    image = pv.ImageData(dimensions=(array.shape[1], array.shape[0], 1))
    image["values"] = np.ascontiguousarray(array).ravel()  # x fastest: row j is y = j
    return image


def cli_curves(tmp_path, array, *options) -> list[ImplicitBSpline]:
    """The curves of ``abff-vtk fit PICTURE.png [options]``."""
    import cv2

    from abff_vtk.cli import main

    folder = tmp_path / f"cli{len(list(tmp_path.iterdir()))}"
    folder.mkdir()
    assert cv2.imwrite(str(folder / "picture.png"), array)
    assert main(["fit", str(folder / "picture.png"), "-o", str(folder / "c.json"), *options]) == 0
    return [ImplicitBSpline.load(p) for p in sorted(folder.glob("c*.json"))]


@pytest.mark.parametrize(
    ("neck", "setters", "options", "outlines"),
    [
        # one contour, the size search (21 x 41 here, where the filter's grid was 17 x 17)
        (3, {}, [], 1),
        # traced as it is on a grid too coarse for the one-pixel bar: the bar is cut
        (1, {"SetMinWidth": 0, "SetSize": 17}, ["--min-width", "0", "--size", "17"], 2),
        # the bar removed before tracing, both discs fitted with one curve, searched to a
        # tolerance of 0.1 px (22 x 22)
        (
            1,
            {"SetContours": "all", "SetTolerancePx": 0.1, "SetMinWidth": 1},
            ["--all-contours", "--one-curve", "--tolerance-px", "0.1", "--min-width", "1"],
            2,
        ),
    ],
)
def test_image_input_is_fitted_as_the_command_line_fits_a_picture(
    tmp_path, capsys, neck, setters, options, outlines
):
    array = dumbbell(neck)
    (expected,) = cli_curves(tmp_path, array, *options)
    fit_filter = FitFilter()
    fit_filter.SetInputData(picture(array))
    for name, value in setters.items():
        getattr(fit_filter, name)(value)
    errors = Errors(fit_filter)
    assert fit_filter.Update(), errors.messages
    result = fit_filter.GetResult()
    assert np.array_equal(result.curve.knots_x, expected.knots_x)
    assert np.array_equal(result.curve.knots_y, expected.knots_y)
    assert np.array_equal(result.curve.coefficients, expected.coefficients)
    branches = result.report.branches
    assert branches.additional == 0 and branches.expected == branches.count == outlines
    lines = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert lines.n_cells == outlines and int(lines["additional"].sum()) == 0
    assert (result.report.size == (17, 17)) == ("SetSize" in setters)
    cut = [n for n in result.report.notes if "px wide were removed" in n]
    assert len(cut) == ("SetMinWidth" in setters and "SetSize" in setters)


def test_a_neck_the_grid_cannot_hold_is_cut_not_left_as_an_additional_branch():
    from abff_vtk.extraction import extract_contours

    array = dumbbell(1)
    # traced as it is, the contour fitted on 17 x 17 has an additional branch ...
    (traced,) = extract_contours(array, min_width=0)
    assert abff_vtk.fit(traced.points, size=17).report.branches.additional > 0
    fit_filter = FitFilter()
    fit_filter.SetInputData(picture(array))
    fit_filter.SetSize(17)
    fit_filter.SetMinWidth(0)
    assert fit_filter.Update(), fit_filter.last_error
    # ... the filter cuts the bar instead: two discs, both expected branches
    report = fit_filter.GetResult().report
    assert (report.branches.count, report.branches.additional) == (2, 0)
    assert "no additional branch; 2 outline(s) left" in report.notes[-1]
    assert len(fit_filter._label_points()) == 2
    assert fit_filter.fit_count == 1
    # by default (min width twice the tolerance) the bar goes before tracing: the largest disc
    fit_filter.SetMinWidth(None)
    assert fit_filter.Update() and fit_filter.fit_count == 2
    report = fit_filter.GetResult().report
    assert (report.branches.count, report.branches.additional) == (1, 0)
    assert not any("px wide were removed" in n for n in report.notes)


def ring_and_dot() -> np.ndarray:
    """A ring (a disc with a hole) and a small disc beside it."""
    y, x = np.mgrid[0:48, 0:80]
    ring = (np.hypot(x - 24, y - 24) < 18) & (np.hypot(x - 24, y - 24) >= 8)
    dot = np.hypot(x - 62, y - 24) < 6
    return ((ring | dot) * 255).astype(np.uint8)


def test_extraction_settings_choose_what_is_fitted_and_refit_only_on_change():
    fit_filter = FitFilter()
    fit_filter.SetInputData(picture(ring_and_dot()))

    def fitted():
        assert fit_filter.Update(), fit_filter.last_error
        branches = fit_filter.GetResult().report.branches
        assert branches.additional == 0
        return branches.expected

    assert fitted() == 2  # the largest object with its hole
    fit_filter.SetHoles(False)
    assert fitted() == 1
    fit_filter.SetContours("all")
    assert fitted() == 2  # the ring's outline and the dot
    fit_filter.SetMinArea(200.0)  # the dot encloses about 113 px^2
    assert fitted() == 1
    fit_filter.SetHoles(True)
    fit_filter.SetMinArea(0)
    assert fitted() == 3
    # the light background is the object: the frame, with the ring and the dot as holes
    fit_filter.SetInvert(True)
    assert fitted() >= 3
    fit_filter.SetInvert(None)  # from the border: the ring and the dot again
    assert fitted() == 3
    count = fit_filter.fit_count
    for name, value in (("SetInvert", None), ("SetMinArea", 0.0), ("SetHoles", True),
                        ("SetTolerancePx", 0.5), ("SetMinWidth", None)):  # fmt: skip
        getattr(fit_filter, name)(value)  # the values it has: nothing to do
    assert fitted() == 3 and fit_filter.fit_count == count
    for name, value in (("SetTolerancePx", 1.0), ("SetMinWidth", 2.0), ("SetSize", 21)):
        getattr(fit_filter, name)(value)
        fitted()
        count += 1
        assert fit_filter.fit_count == count, name
    assert fit_filter.GetResult().report.size == (21, 21)
    fit_filter.SetSize(None)  # back to the size search
    fitted()
    assert fit_filter.fit_count == count + 1 and fit_filter.GetSize() == (17, 17)


def test_real_fit_in_pipeline():
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    r = 1.0 + 0.2 * np.cos(3 * t)
    pts = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)])
    source = pv.PolyData(pts, lines=np.r_[121, np.arange(120), 0])
    fit_filter = FitFilter()
    fit_filter.SetInputData(source)
    fit_filter.SetResolution(256)
    fit_filter.Update()
    assert fit_filter.last_error is None, fit_filter.last_error
    lines = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert int(lines["additional"].sum()) == 0
    main = lines.extract_cells(np.flatnonzero(lines["branch_id"] == 0))
    # the curve follows the trefoil-like outline within a few per cent of its size
    from scipy.spatial import cKDTree

    d, _ = cKDTree(main.points[:, :2]).query(pts[:, :2])
    assert np.max(d) < 0.05
    # port 1 is the fit's own report: the same components, in rank order
    report = fit_filter.GetResult().report.branches
    assert lines.n_cells == report.count
    order = np.argsort(report.branch_ids)
    assert list(lines["branch_id"]) == [report.branch_ids[i] for i in order]
    assert list(lines["additional"]) == [int(report.is_additional[i]) for i in order]
    assert list(lines["closed"]) == [int(report.closed[i]) for i in order]
    first = report.components[int(order[0])]
    assert np.array_equal(lines.points[: len(first), :2], first)


class ReportingCircleFit(CircleFit):
    """The stand-in circle fit with a branch report expecting ``expected`` branches."""

    def __init__(self, expected):
        super().__init__()
        self.expected = expected

    def __call__(self, points, **options):
        result = super().__call__(points, **options)
        branches = abff_vtk.branch_report(result.curve, expected=self.expected)
        return types.SimpleNamespace(
            curve=result.curve, report=types.SimpleNamespace(branches=branches)
        )


def test_port_1_follows_the_fit_report_not_the_sampling(monkeypatch):
    fake = ReportingCircleFit(expected=0)  # the report calls the only branch additional
    monkeypatch.setattr(abff_vtk, "fit", fake, raising=False)
    source = circle_polydata()  # held: the filter's cache knows its input by its wrapper
    fit_filter = FitFilter()
    fit_filter.SetInputData(source)
    fit_filter.SetResolution(32)
    fit_filter.SetExpectedBranches(1)  # not used: the fit has a report
    fit_filter.Update()
    lines = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert list(lines["additional"]) == [1] and list(lines["branch_id"]) == [0]
    before = lines.points.copy()
    # the resolution changes the field image only
    fit_filter.SetResolution(200)
    fit_filter.Update()
    assert fit_filter.fit_count == 1
    assert fit_filter.GetOutputDataObject(0).GetDimensions() == (200, 200, 1)
    again = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert np.array_equal(again.points, before) and list(again["additional"]) == [1]


# ------------------------------------------------------------- ParaView plugin
def _fake_paraview(monkeypatch):
    """A stand-in for paraview.util.vtkAlgorithm whose decorators record what they declare.

    Like ParaView's, a vector property must declare as many default values as
    its setter takes arguments.  ParaView's XML generation and proxy
    registration are *not* exercised here.
    """
    declared = []

    def recorder(kind):
        def factory(*args, **kwargs):
            def decorate(obj):
                declared.append((kind, getattr(obj, "__name__", obj), args, kwargs))
                if kind.endswith("vector") and "default_values" in kwargs:
                    n_args = obj.__code__.co_argcount - 1
                    defaults = kwargs["default_values"]
                    n_defaults = len(defaults) if isinstance(defaults, list) else 1
                    assert n_args == n_defaults, (obj.__name__, n_args, n_defaults)
                return obj

            return decorate

        return factory

    module = types.ModuleType("paraview.util.vtkAlgorithm")
    for group, kinds in {
        "smproxy": ["filter", "source", "reader"],
        "smproperty": ["xml", "input", "intvector", "doublevector", "stringvector"],
        "smdomain": ["xml", "datatype", "intrange", "doublerange", "filelist"],
        "smhint": ["xml", "filechooser"],
    }.items():
        ns = types.SimpleNamespace(**{k: recorder(f"{group}.{k}") for k in kinds})
        setattr(module, group, ns)
    paraview = types.ModuleType("paraview")
    util = types.ModuleType("paraview.util")
    paraview.util = util
    util.vtkAlgorithm = module
    monkeypatch.setitem(sys.modules, "paraview", paraview)
    monkeypatch.setitem(sys.modules, "paraview.util", util)
    monkeypatch.setitem(sys.modules, "paraview.util.vtkAlgorithm", module)
    return declared


def _import_plugin():
    spec = importlib.util.spec_from_file_location("abff_vtk_paraview_under_test", PLUGIN_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_paraview_plugin_module_without_paraview(monkeypatch, circle_fit):
    if importlib.util.find_spec("paraview") is not None:
        pytest.skip("ParaView is installed; see test_paraview_loads_plugin")
    declared = _fake_paraview(monkeypatch)
    plugin = _import_plugin()
    proxies = {(kind, name) for kind, name, _, _ in declared if kind.startswith("smproxy")}
    assert proxies == {("smproxy.filter", "ABFFCurveFit"), ("smproxy.reader", "ABFFCurveReader")}
    assert issubclass(plugin.ABFFCurveFit, FitFilter)
    # every declared property setter accepts its declared defaults, and the filter runs
    fit_filter = plugin.ABFFCurveFit()
    for kind, name, _, kwargs in declared:
        if kind.endswith("vector") and "default_values" in kwargs and hasattr(fit_filter, name):
            defaults = kwargs["default_values"]
            getattr(fit_filter, name)(*(defaults if isinstance(defaults, list) else [defaults]))
    assert fit_filter.GetSize() == "auto" and fit_filter.GetStrategy() == "geometric"
    assert not fit_filter._rejected  # every default accepted
    fit_filter.SetAutoSize(0)  # the stand-in fit takes a fixed grid: Size, [17, 17]
    fit_filter.SetInputDataObject(0, circle_polydata())
    errors = Errors(fit_filter)
    assert fit_filter.Update(), errors.messages
    assert circle_fit.calls[-1]["size"] == (17, 17)
    # a rejected value goes to VTK's error path, not into the host as an exception
    fit_filter.SetMethod("magic")
    assert fit_filter.GetMethod() == "abff"
    assert any("method must be one of" in m for m in errors.messages)
    assert not fit_filter.Update()  # and nothing is computed until it is fixed
    assert any("nothing is computed until" in m for m in errors.messages)
    fit_filter.SetMethod("abff")
    assert fit_filter.Update(), errors.messages


def test_fit_filter_keeps_the_plane_of_its_points():
    # a contour in the plane z = 3.5 (a slice of a volume): the curve records it, and
    # the field image and the branch polylines go back to it
    ring = pv.Circle(radius=2.0, resolution=80)
    ring.points[:, 2] = 3.5
    alg = FitFilter()
    alg.SetInputData(ring)
    alg.Update()
    assert alg.GetCurve().metadata["z"] == 3.5
    assert alg.GetOutputDataObject(0).GetOrigin()[2] == 3.5
    bounds = alg.GetOutputDataObject(1).GetBounds()
    assert bounds[4] == bounds[5] == 3.5
    # points off one plane are refused, through VTK's error channel
    ring.points[5, 2] = 3.7
    tilted = FitFilter()
    tilted.SetInputData(ring)
    errors = Errors(tilted)
    assert not tilted.Update()
    assert any("plane z = constant" in m and "3.7" in m for m in errors.messages)


def test_several_contours_of_an_image_are_simplified_as_the_command_line_does(tmp_path):
    # two discs joined by a two-pixel neck and a third disc, one curve on 13 x 13: the
    # neck breaks; the filter and `fit --one-curve` both cut it, the same way
    y, x = np.mgrid[0:60, 0:170]
    mask = (np.hypot(x - 30, y - 30) < 22) | (np.hypot(x - 90, y - 30) < 22)
    mask |= (y >= 30) & (y < 32) & (x > 40) & (x < 80)
    mask |= np.hypot(x - 145, y - 30) < 18
    array = mask.astype(np.uint8) * 255
    (expected,) = cli_curves(tmp_path, array, "--all-contours", "--one-curve", "--size", "13")
    fit_filter = FitFilter()
    fit_filter.SetInputData(picture(array))
    fit_filter.SetContours("all")
    fit_filter.SetSize(13)
    assert fit_filter.Update(), fit_filter.last_error
    result = fit_filter.GetResult()
    assert np.array_equal(result.curve.coefficients, expected.coefficients)
    branches = result.report.branches
    assert branches.additional == 0 and branches.count == branches.expected == 3
    assert any("removed from the picture" in n for n in result.report.notes)
