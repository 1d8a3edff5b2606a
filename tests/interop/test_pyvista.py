"""abff-vtk as a PyVista user meets it (issue 16): the ``abff`` accessor, ``pyvista.read`` of
curve files, curves as polylines, plots that compose with a Plotter and its subplots.

Real PyVista throughout, rendering off screen; the pictures are checked by the colours
of what they must show, where it must be.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import abff_vtk
import abff_vtk.interop.accessor  # noqa: F401 - registers mesh.abff and the .json reader
from abff_vtk import CurveFormatError, ImplicitBSpline, InputError, fit, load_shape
from abff_vtk.errors import ExtractionError
from abff_vtk.interop import (
    ADDITIONAL_COLOR,
    MAIN_COLOR,
    ImageDataAccessor,
    PolyDataAccessor,
    plot_fit,
    read_curve,
)

ROOT = Path(__file__).resolve().parents[2]
FAST = {"size": 13}


def _mask(picture: np.ndarray, color: str, tol: int = 40) -> np.ndarray:
    rgb = np.array(pv.Color(color).int_rgb)
    return np.all(np.abs(picture[..., :3].astype(int) - rgb) <= tol, axis=-1)


def _ring(count=120, radius=0.3, centre=(0.5, 0.5), z=0.0):
    t = 2 * np.pi * np.arange(count) / count
    return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.full(count, z)]


def _polylines(*loops) -> pv.PolyData:
    """Closed polylines, one cell each, the first point repeated at the end (as VTK closes them)."""
    points, cells, start = [], [], 0
    for loop in loops:
        points.append(loop)
        cells += [len(loop) + 1, *range(start, start + len(loop)), start]
        start += len(loop)
    return pv.PolyData(np.concatenate(points), lines=np.array(cells))


# ------------------------------------------------------------------ accessor
def test_the_accessor_is_registered_on_polydata_and_imagedata():
    registered = {(r.name, r.target) for r in pv.registered_accessors()}
    assert {("abff", pv.PolyData), ("abff", pv.ImageData)} <= registered
    assert isinstance(pv.PolyData(_ring()).abff, PolyDataAccessor)
    assert isinstance(pv.ImageData(dimensions=(4, 4, 1)).abff, ImageDataAccessor)


def test_polydata_of_points_is_fitted():
    points = load_shape("cncv1").points
    result = pv.PolyData(np.c_[points, np.zeros(len(points))]).abff.fit(**FAST)
    reference = fit(points, **FAST)
    assert isinstance(result, abff_vtk.FitResult)
    assert result.report.branches.count == 1 and result.report.branches.certified
    assert np.allclose(result.curve.coefficients, reference.curve.coefficients)
    assert result.curve.metadata["z"] == 0.0


def test_polydata_polylines_are_contours_and_z_is_kept():
    outline, hole = _ring(160, 0.35, z=2.5), _ring(80, 0.12, z=2.5)[::-1]
    mesh = _polylines(outline, hole)
    assert [c.shape for c in mesh.abff.contours()] == [(160, 3), (80, 3)]
    result = mesh.abff.fit(**FAST)
    assert result.report.branches.expected == 2 and result.report.branches.ok
    assert result.curve.metadata["z"] == 2.5
    lines = result.to_polydata()  # put back in the mesh's plane
    assert lines.n_cells == 2 and np.allclose(lines.points[:, 2], 2.5)
    assert np.allclose(result.curve.to_polydata().bounds[4:], (2.5, 2.5))


def test_vtkcontourfilter_line_soup_is_joined():
    image = pv.ImageData(dimensions=(80, 80, 1), spacing=(0.02, 0.02, 1.0))
    image["r"] = np.hypot(image.points[:, 0] - 0.8, image.points[:, 1] - 0.8)
    soup = image.contour([0.5], scalars="r", method="contour")  # two-point segments
    assert soup.n_lines > 50 and set(np.diff(soup.lines.reshape(-1, 3)[:, 0])) == {0}
    (contour,) = soup.abff.contours()
    assert len(contour) == soup.n_points
    result = soup.abff.fit(**FAST)
    assert result.report.branches.count == 1
    assert result.report.error.rms < 1e-3


def test_polygons_are_contours_and_surfaces_are_refused():
    result = pv.Circle(radius=2.0, resolution=90).abff.fit(size=9)  # one polygon cell
    assert result.report.branches.count == 1 and result.report.error.rms < 1e-6
    with pytest.raises(InputError, match="surface.*extract_feature_edges"):
        pv.Plane(i_resolution=4, j_resolution=4).abff.fit()
    with pytest.raises(InputError, match="no points"):
        pv.PolyData().abff.fit()


def test_a_mesh_that_is_not_planar_is_refused():
    tilted = pv.Circle(radius=1.0, resolution=60).rotate_y(20)
    with pytest.raises(InputError, match="not planar") as info:
        tilted.abff.fit()
    assert "z = constant" in str(info.value)


def test_imagedata_contours_of_a_scalar_are_fitted():
    # a disc of radius 6 at (12, 10) in world units, on an image placed off the origin
    image = pv.ImageData(dimensions=(60, 50, 1), spacing=(0.5, 0.5, 1.0), origin=(-2, -3, 4.0))
    x, y = image.points[:, 0], image.points[:, 1]
    image["distance"] = np.hypot(x - 12, y - 10)
    image["other"] = np.zeros(image.n_points)
    image.set_active_scalars("other")
    result = image.abff.fit(level=6.0, scalars="distance", invert=True)
    branches = result.report.branches
    assert branches.count == 1 and branches.certified and branches.additional == 0
    radius = np.hypot(*(branches.components[0] - (12, 10)).T)
    assert np.allclose(radius, 6.0, atol=0.02)
    metadata = result.curve.metadata
    assert metadata["z"] == 4.0 and metadata["y_axis"].startswith("up")
    assert metadata["coordinates"] == "world" and metadata["level"] == 6.0
    assert np.allclose(result.to_polydata().points[:, 2], 4.0)
    found = image.abff.extract(6.0, scalars="distance", invert=True)
    assert len(found) == 1 and found.pixel_spacing == (0.5, 0.5)


def test_imagedata_several_objects_give_one_curve():
    image = pv.ImageData(dimensions=(90, 50, 1))
    x, y = image.points[:, 0], image.points[:, 1]
    image["mask"] = ((np.hypot(x - 22, y - 25) < 14) | (np.hypot(x - 66, y - 25) < 14)) * 255.0
    result = image.abff.fit(contours="all", size=17)
    assert result.report.branches.expected == 2 and result.report.branches.ok


def test_imagedata_bad_input_is_refused_clearly():
    volume = pv.ImageData(dimensions=(8, 8, 3))
    volume["v"] = np.arange(volume.n_points, dtype=float)
    with pytest.raises(InputError, match="2-D image.*slice"):
        volume.abff.fit()
    flat = pv.ImageData(dimensions=(8, 8, 1))
    with pytest.raises(InputError, match="no active point scalars"):
        flat.abff.fit()
    flat["rgb"] = np.zeros((64, 3))
    with pytest.raises(InputError, match="3 components"):
        flat.abff.fit(scalars="rgb")
    with pytest.raises(InputError, match="no point array 'missing'"):
        flat.abff.fit(scalars="missing")
    flat["zero"] = np.zeros(64)
    with pytest.raises(ExtractionError):
        flat.abff.fit(scalars="zero", level=0.5)
    flat["ramp"] = np.arange(64.0)
    with pytest.raises(InputError, match="options"):
        flat.abff.fit(scalars="ramp", method="dff", options=abff_vtk.ABFFOptions())


# -------------------------------------------------------------------- reader
def test_pyvista_reads_a_curve_file(tmp_path):
    result = fit(_ring(z=-1.5), size=13, metadata={"units": "mm"})
    path = tmp_path / "c.json"
    result.curve.save(path)
    lines = pv.read(path)
    assert isinstance(lines, pv.PolyData)
    assert lines.n_cells == 1 and int(lines["closed"][0]) == 1
    assert np.allclose(np.hypot(*(lines.points[:, :2] - 0.5).T), 0.3, atol=1e-3)
    assert np.allclose(lines.points[:, 2], -1.5)  # the plane of the points it was fitted to
    assert str(lines.field_data["units"][0]) == "mm"
    assert float(lines.field_data["z"][0]) == -1.5
    assert np.array_equal(lines.abff.curve.coefficients, result.curve.coefficients)
    dense = pv.read(path, resolution=400)
    assert dense.n_points > 2 * lines.n_points
    assert any(r.extension == ".json" and r.handler is read_curve for r in pv.registered_readers())


def test_pyvista_read_of_another_json_says_what_it_expects(tmp_path):
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"type": "FeatureCollection"}))
    with pytest.raises(
        CurveFormatError, match="not an abff-vtk curve file .its .format. is None.*read"
    ):
        pv.read(path)
    with pytest.raises(CurveFormatError, match='no "abff_curve"'):
        _ = pv.Sphere().abff.curve


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib", reason="reading pyproject.toml needs Python 3.11")
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _declared_entry_points() -> dict:
    return _pyproject()["project"]["entry-points"]


def test_the_entry_points_name_the_accessor_and_the_reader():
    declared = _declared_entry_points()
    assert declared["pyvista.accessors"] == {"abff": "abff_vtk.interop.accessor"}
    (target,) = declared["pyvista.readers"].values()
    module, name = target.split(":")
    assert getattr(__import__(module, fromlist=[name]), name) is read_curve
    assert list(declared["pyvista.readers"]) == [".json"]
    assert (ROOT / "abff_vtk" / "py.typed").is_file()
    package_data = _pyproject()["tool"]["setuptools"]["package-data"]
    assert "py.typed" in package_data["abff_vtk"]  # shipped in the wheel


@pytest.mark.integration
def test_pyvista_finds_them_through_the_entry_points_alone(tmp_path):
    """PyVista's own entry-point loading, in a fresh process that never imports abff_vtk.

    The environment's abff-vtk may be installed from another tree; the entry points
    declared in pyproject.toml are put in a distribution of their own on the path.
    """
    installed = {(ep.group, ep.name) for g in ("pyvista.accessors", "pyvista.readers")
                 for ep in entry_points(group=g)}  # fmt: skip
    lines = []
    for group, items in _declared_entry_points().items():
        if group.startswith("pyvista."):
            lines.append(f"[{group}]")
            lines += [f"{k} = {v}" for k, v in items.items() if (group, k) not in installed]
    info = tmp_path / "abff_vtk_entry_points-0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: abff-vtk-entry-points\nVersion: 0\n"
    )
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    fit(_ring(), size=9).curve.save(tmp_path / "c.json")
    script = textwrap.dedent(
        """
        import sys
        import numpy as np
        import pyvista as pv
        assert not any(m.startswith("abff_vtk") for m in sys.modules)
        t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
        result = pv.PolyData(np.c_[np.cos(t), np.sin(t), np.zeros(80)]).abff.fit(size=9)
        lines = pv.read(sys.argv[1])
        print(type(result).__name__, result.report.branches.count, lines.n_cells)
        """
    )
    path = os.pathsep.join([str(tmp_path), str(ROOT)])
    env = {**os.environ, "PYTHONPATH": path, "DISPLAY": ""}
    run = subprocess.run([sys.executable, "-c", script, str(tmp_path / "c.json")], env=env,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["FitResult", "1", "1"]


# --------------------------------------------------------------------- plots
@pytest.fixture(scope="module")
def fork():
    points = load_shape("fork").points
    return points, fit(points, "af"), fit(points, "abff")


def test_plot_into_an_existing_plotter_with_two_subplots(tmp_path, fork):
    points, af, abff = fork
    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(800, 400))
    plotter.subplot(0, 0)
    assert plot_fit(af, points, plotter=plotter, show_field=True, resolution=96) is plotter
    plotter.subplot(0, 1)
    plot_fit(abff, points, plotter=plotter, show_field=True, resolution=96)
    path = tmp_path / "both.png"
    plotter.screenshot(path)
    picture = plotter.screenshot()
    bars = len(plotter.scalar_bars)
    plotter.close()
    assert path.stat().st_size > 0 and picture.shape == (400, 800, 3)
    left, right = picture[:, :400], picture[:, 400:]
    # AF keeps an additional branch on the fork, ABFF none: red only in the left subplot
    assert _mask(left, ADDITIONAL_COLOR).sum() > 50
    assert _mask(right, ADDITIONAL_COLOR).sum() < 20  # the legend's small red square
    assert _mask(left, MAIN_COLOR).sum() > 500 and _mask(right, MAIN_COLOR).sum() > 500
    assert bars == 2  # one colour bar of f per subplot, not one shared


def test_plot_over_a_background_image(fork):
    image = pv.ImageData(dimensions=(120, 100, 1), spacing=(0.01, 0.01, 1.0))
    image["grey"] = np.where(np.hypot(*(image.points[:, :2] - 0.5).T) < 0.3, 200.0, 40.0)
    result = image.abff.fit(level=120.0, size=13)
    picture = plot_fit(result, background=image, window_size=(300, 300), legend=False, title="")
    rows, cols = np.nonzero(_mask(picture, MAIN_COLOR))
    assert rows.size > 200
    # the ring lies on the disc's edge: inside it the picture's light end of the colour map,
    # just outside its dark end
    r, c, radius = int(rows.mean()), int(cols.mean()), 0.5 * float(np.ptp(cols))
    assert picture[r, c].min() > 200 and picture[r, int(c + 1.25 * radius)].max() < 60
    grey = np.full((100, 120), 40, np.uint8)
    grey[30:70, 40:80] = 220
    array = plot_fit(result, background=grey, pixel_spacing=(0.01, 0.01), window_size=(300, 300))
    assert array.shape == (300, 300, 3)
    with pytest.raises(InputError, match="background"):
        plot_fit(result, background=np.zeros(5))


def test_plot_arguments_that_do_not_go_with_a_plotter_are_refused(tmp_path, fork):
    _, _, abff = fork
    plotter = pv.Plotter(off_screen=True)
    try:
        with pytest.raises(InputError, match="plotter.screenshot"):
            plot_fit(abff, plotter=plotter, filename=tmp_path / "x.png")
        with pytest.raises(InputError, match="plotter.screenshot"):
            plot_fit(abff, plotter=plotter, window_size=(100, 100))
        with pytest.raises(InputError, match="pyvista.Plotter"):
            plot_fit(abff, plotter="window")
    finally:
        plotter.close()


def test_default_titles_say_what_is_shown(fork):
    points, af, abff = fork
    plotter = pv.Plotter(off_screen=True)
    plot_fit(af, points, plotter=plotter, show_field=True, resolution=32)
    corners = [a for a in plotter.renderer.actors.values() if isinstance(a, pv.CornerAnnotation)]
    plotter.close()
    (title,) = [a.GetText(2) for a in corners]  # 2: the upper left corner
    assert title.startswith("AF fit, grid 17x17, order 3: RMS ")
    assert "2 branches (1 additional, certified), over the field f" in title


def test_curve_plot_and_result_plot_show_off_screen(tmp_path, fork):
    points, _, abff = fork
    shot = tmp_path / "curve.png"
    abff.curve.plot(points, off_screen=True, window_size=(200, 160), screenshot=shot)
    assert shot.stat().st_size > 0
    picture = abff.plot(off_screen=True, window_size=(200, 160), return_img=True)
    assert picture.shape == (160, 200, 3) and _mask(picture, MAIN_COLOR).sum() > 100
    with pytest.raises(InputError, match="plot_fit"):
        abff.curve.plot(filename=tmp_path / "x.png")


def test_curve_to_polydata_resolution():
    circle = ImplicitBSpline.from_function(
        lambda x, y: x**2 + y**2 - 0.25, order=3, size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0)
    )
    coarse, fine = circle.to_polydata(), circle.to_polydata(resolution=(300, 200))
    assert coarse.n_cells == fine.n_cells == 1
    step = np.linalg.norm(np.diff(fine.points, axis=0), axis=1)
    assert step.max() <= 2.0 / 199 * 1.05  # one spacing of the finer axis (x: 200 samples)
    assert np.allclose(np.hypot(*fine.points[:, :2].T), 0.5, atol=1e-12)
    with pytest.raises(InputError, match="resolution"):
        circle.to_polydata(resolution=1)
