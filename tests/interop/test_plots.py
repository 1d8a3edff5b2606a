"""Tests of abff_vtk.interop.plots: off-screen pictures checked pixel by pixel on known geometry."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOImage import vtkPNGReader

from abff_vtk import ImplicitBSpline, InputError, branch_report
from abff_vtk.errors import MissingFolderError, OutputFileError
from abff_vtk.interop import ADDITIONAL_COLOR, MAIN_COLOR, POINT_COLOR, plot_fit


def _mask(picture: np.ndarray, color: str, tol: int = 40) -> np.ndarray:
    rgb = np.array(pv.Color(color).int_rgb)
    return np.all(np.abs(picture.astype(int) - rgb) <= tol, axis=-1)


SIZE = (300, 300)


@pytest.fixture(scope="module")
def circle_points():
    angle = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    return np.column_stack([0.5 + 0.3 * np.cos(angle), 0.5 + 0.3 * np.sin(angle)])


def test_main_curve_is_a_centred_ring(ovals):
    picture = plot_fit(ovals(0), window_size=SIZE, resolution=128, legend=False)
    assert picture.shape == (SIZE[1], SIZE[0], 3) and picture.dtype == np.uint8
    main = _mask(picture, MAIN_COLOR)
    assert main.sum() > 200
    assert not _mask(picture, ADDITIONAL_COLOR).any()
    rows, cols = np.nonzero(main)
    # the circle is centred in the domain, which the camera centres in the window
    assert abs(rows.mean() - SIZE[1] / 2) < 3 and abs(cols.mean() - SIZE[0] / 2) < 3
    radius = np.hypot(rows - rows.mean(), cols - cols.mean())
    assert radius.std() < 0.05 * radius.mean()  # a ring, not a blob


def test_additional_branches_in_their_own_colour(circle_points, ovals):
    picture = plot_fit(ovals(2), circle_points, window_size=SIZE, resolution=128, legend=False)
    extra = _mask(picture, ADDITIONAL_COLOR)
    rows, cols = np.nonzero(extra)
    assert extra.sum() > 50
    h, w = SIZE[1], SIZE[0]
    # ovals at (0.13, 0.13) and (0.87, 0.87): lower left and upper right (image rows run down)
    lower_left = (rows > h / 2) & (cols < w / 2)
    upper_right = (rows < h / 2) & (cols > w / 2)
    assert lower_left.sum() > 20 and upper_right.sum() > 20
    assert np.all(lower_left | upper_right)
    assert _mask(picture, POINT_COLOR).sum() > 60  # the data points are drawn
    assert _mask(picture, MAIN_COLOR).sum() > 100


def test_field_is_coloured_by_sign(tmp_path, ovals):
    out = tmp_path / "fit.png"
    picture = plot_fit(
        ovals(0), filename=out, show_field=True, window_size=SIZE, resolution=128, legend=False
    )
    r, g, b = (int(v) for v in picture[SIZE[1] // 2, SIZE[0] // 2])
    assert r > g + 30 and b > g + 30  # inside (f < 0): purple
    green = (picture[..., 1].astype(int) > picture[..., 0] + 30) & (
        picture[..., 1].astype(int) > picture[..., 2] + 30
    )
    assert green.sum() > 0.05 * green.size  # outside (f > 0): green
    reader = vtkPNGReader()
    reader.SetFileName(str(out))
    reader.Update()
    image = reader.GetOutput()
    assert image.GetDimensions()[:2] == SIZE
    saved = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(SIZE[1], SIZE[0], -1)
    assert np.array_equal(saved[::-1, :, :3], picture)


def test_no_global_state_and_headless(tmp_path, ovals):
    before = pv.OFF_SCREEN
    plot_fit(ovals(0), filename=tmp_path / "a.png", window_size=(64, 64), resolution=32)
    assert pv.OFF_SCREEN == before
    assert (tmp_path / "a.png").stat().st_size > 0


def test_bad_input(tmp_path, ovals):
    curve = ovals(0)
    with pytest.raises(InputError, match=".png"):
        plot_fit(curve, filename=tmp_path / "fit.jpg")
    with pytest.raises(MissingFolderError, match="missing"):  # also a FileNotFoundError
        plot_fit(curve, filename=tmp_path / "missing" / "fit.png")
    (tmp_path / "folder.png").mkdir()
    with pytest.raises(OutputFileError):
        plot_fit(curve, filename=tmp_path / "folder.png")
    with pytest.raises(InputError, match="resolution"):
        plot_fit(curve, show_field=True, resolution=1)
    with pytest.raises(InputError, match="BranchReport"):
        plot_fit(curve, branches=[])
    with pytest.raises(InputError, match="window_size"):
        plot_fit(curve, window_size=(0, 10))
    with pytest.raises(InputError, match="window_size"):
        plot_fit(curve, window_size="big")
    with pytest.raises(InputError):
        plot_fit(42)
    with pytest.raises(InputError):
        plot_fit(curve, points=np.zeros((3, 4)))


def test_y_down_puts_the_image_orientation_on_screen(ovals):
    picture = plot_fit(ovals(2), window_size=SIZE, resolution=128, legend=False, y_down=True)
    rows, cols = np.nonzero(_mask(picture, ADDITIONAL_COLOR))
    h, w = SIZE[1], SIZE[0]
    # y runs down: the oval at (0.13, 0.13) is upper left, (0.87, 0.87) lower right
    upper_left = (rows < h / 2) & (cols < w / 2)
    lower_right = (rows > h / 2) & (cols > w / 2)
    assert upper_left.sum() > 20 and lower_right.sum() > 20
    assert np.all(upper_left | lower_right)


def test_branches_are_labelled_by_the_given_report(ovals):
    curve = ovals(2)
    # a report expecting all three branches: nothing is drawn as additional
    picture = plot_fit(curve, branches=branch_report(curve, expected=3), window_size=SIZE,
                       legend=False)  # fmt: skip
    assert not _mask(picture, ADDITIONAL_COLOR).any()
    assert _mask(picture, MAIN_COLOR).sum() > 200
    # the same curve without a report: the two ovals are additional
    picture = plot_fit(curve, window_size=SIZE, legend=False)
    assert _mask(picture, ADDITIONAL_COLOR).sum() > 50


def test_draw_fit_puts_the_picture_underneath_the_right_way_up():
    """The background's pixel [r, c] lands where the curve's (c, r) is drawn, y down or up."""
    from abff_vtk.interop import draw_fit

    image = np.full((60, 80), 255, np.uint8)
    image[:20, :30] = 0  # a dark block at the top left of the picture (small rows)
    curve = ImplicitBSpline.from_function(
        lambda x, y: (x - 40) ** 2 + (y - 30) ** 2 - 15.0**2, order=3, size=(9, 9),
        domain=(-0.5, 79.5, -0.5, 59.5),
    )  # fmt: skip
    down = draw_fit(curve, size=161, background=image, y_down=True)
    up = draw_fit(curve, size=161, background=image, y_down=False)
    assert down.shape == up.shape == (121, 161, 3)
    # dark block: columns 0..29 of 80 and rows 0..19 of 60 -> picture scale 2
    assert down[5:35, 5:55].mean() < 150 and down[90:, 100:].mean() > 200
    assert up[-35:-5, 5:55].mean() < 150 and up[:30, 100:].mean() > 200
    # world placement: the same picture at 0.5 units per pixel from origin (10, 20)
    moved = ImplicitBSpline(curve.order, curve.knots_x * 0.5 + 10, curve.knots_y * 0.5 + 20,
                            curve.coefficients * 0.5)  # fmt: skip
    world = draw_fit(moved, size=161, background=image, y_down=True,
                     pixel_spacing=(0.5, 0.5), origin=(10, 20))  # fmt: skip
    assert np.abs(world.astype(int) - down.astype(int)).mean() < 2.0
    titled = draw_fit(curve, size=161, title="ring.png  grid 9x9")
    assert titled.shape[0] > 121 and titled.shape[1] == 161


def test_a_title_wraps_on_a_narrow_picture_instead_of_running_off_it():
    from abff_vtk.interop import draw_fit
    from abff_vtk.interop.picture import TITLE_HEIGHT

    curve = ImplicitBSpline.from_function(
        lambda x, y: (x / 10) ** 2 + (y / 100) ** 2 - 1.0, order=3, size=(9, 9),
        domain=(-12.0, 12.0, -120.0, 120.0),
    )  # fmt: skip
    title = "a-rather-long-file-name.png  contour 12  grid 17x40  G=0.0123  RMS=0.111 px"
    plain = draw_fit(curve, size=240)
    titled = draw_fit(curve, size=240, title=title)
    band = titled[: titled.shape[0] - plain.shape[0]]
    assert plain.shape[1] < 60 and band.shape[0] > TITLE_HEIGHT  # wrapped: more lines
    assert titled.shape[1] > plain.shape[1]  # widened to the longest word
    ink = band.min(axis=2) < 128
    assert ink.any() and not ink[:, -3:].any()  # nothing drawn up to the right edge
    ring = ImplicitBSpline.from_function(
        lambda x, y: x**2 + y**2 - 1.0, order=3, size=(9, 9), domain=(-2, 2, -2, 2)
    )
    wide = draw_fit(ring, size=400)
    titled = draw_fit(ring, size=400, title="ring.png  grid 9x9")
    assert titled.shape[0] - wide.shape[0] == TITLE_HEIGHT  # one line each: the usual band
    assert titled.shape[1] == wide.shape[1]
