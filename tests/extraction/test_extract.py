"""Tests of abff_vtk.extraction and abff_vtk.io on pictures and volumes rendered here.

Every geometric assertion compares extracted points with the analytic boundary
the picture was rendered from (disc, annulus, flower, sphere, torus).
"""

from __future__ import annotations

import argparse
import os
import struct

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from abff_vtk.errors import (
    AbffError,
    ExtractionError,
    ImageFileError,
    InputError,
    OutputFileError,
)
from abff_vtk.extraction import (
    Contour,
    ExtractionResult,
    add_extraction_arguments,
    contours_from_file,
    extract_contours,
    extract_slice_contours,
    extraction_options,
    pixel_to_world,
    resample_contour,
    world_to_pixel,
)
from abff_vtk.io import (
    Volume,
    parse_slice,
    read_image,
    read_volume,
    volume_slice,
    write_points_csv,
)

# ------------------------------------------------------------------ renderers


def coverage(shape, inside, supersample=16):
    """Anti-aliased rendering: the fraction of each pixel where ``inside(x, y)``.

    Pixel ``[row, col]`` covers ``[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]``.
    """
    rows, cols = shape
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    y = np.arange(rows)[:, None, None, None] + offsets[None, None, :, None]
    x = np.arange(cols)[None, :, None, None] + offsets[None, None, None, :]
    return inside(x, y).mean(axis=(2, 3))


def disc_inside(cx, cy, r):
    return lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 <= r * r


def radial_error(points, cx, cy, r):
    return np.hypot(points[:, 0] - cx, points[:, 1] - cy) - r


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


DISC = dict(cx=64.37, cy=61.81, r=40.3)


@pytest.fixture(scope="module")
def disc_image():
    """Anti-aliased disc of radius 40.3 px, values in [0, 1]."""
    return coverage((128, 128), disc_inside(DISC["cx"], DISC["cy"], DISC["r"]))


# ------------------------------------------------------------ sub-pixel accuracy


@pytest.mark.parametrize("centre", [(64.37, 61.81), (63.5, 64.25), (60.1, 66.7)])
def test_antialiased_disc_reaches_subpixel_accuracy(centre):
    cx, cy = centre
    image = coverage((128, 128), disc_inside(cx, cy, 40.3))
    result = extract_contours(image, level=0.5)
    assert len(result) == 1 and not result.binary
    error = radial_error(result[0].points, cx, cy, 40.3)
    assert rms(error) <= 0.06  # observed 0.047-0.049 px
    assert np.max(np.abs(error)) <= 0.12  # observed 0.085-0.095 px
    assert abs(np.mean(error)) < 0.01  # no inward bias

    # The same picture through OpenCV alone is what the issue rejects: integer
    # pixel centres, biased inward, several times worse.  This also shows that
    # the threshold above is tight enough to fail a naive extraction.
    found, _ = cv2.findContours(
        (image > 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    naive = radial_error(found[0].reshape(-1, 2).astype(float), cx, cy, 40.3)
    assert rms(naive) > 0.3 and np.mean(naive) < -0.2


def test_eight_bit_png_levels_half_way_when_anti_aliased_else_otsu(tmp_path, disc_image):
    path = tmp_path / "disc.png"
    assert cv2.imwrite(str(path), np.round(disc_image * 255).astype(np.uint8))
    result = contours_from_file(path)
    # a mask drawn anti-aliased (only edge pixels between 0 and 255): the half-coverage level
    assert result.level == 127.5
    error = radial_error(result[0].points, DISC["cx"], DISC["cy"], DISC["r"])
    assert rms(error) <= 0.06 and abs(np.mean(error)) < 0.02  # no bias from the level
    assert result.source == str(path)  # the path itself, no quotes
    # a grey picture (shading everywhere): Otsu's threshold
    rng = np.random.default_rng(5)
    shaded = np.clip(disc_image * 200 + 30 + rng.normal(0, 8, disc_image.shape), 0, 255)
    path = tmp_path / "shaded.png"
    assert cv2.imwrite(str(path), np.round(shaded).astype(np.uint8))
    expected_level, _ = cv2.threshold(read_image(path), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert contours_from_file(path).level == expected_level


def test_points_match_vtk_flying_edges(disc_image):
    """The marching squares here places points exactly where VTK's does."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkFiltersCore import vtkFlyingEdges2D

    rows, cols = disc_image.shape
    data = vtkImageData()
    data.SetDimensions(cols, rows, 1)
    data.GetPointData().SetScalars(numpy_to_vtk(disc_image.ravel(), deep=True))
    edges = vtkFlyingEdges2D()
    edges.SetInputData(data)
    edges.SetValue(0, 0.5)
    edges.Update()
    vtk_points = vtk_to_numpy(edges.GetOutput().GetPoints().GetData())[:, :2]
    ours = extract_contours(disc_image, level=0.5)[0].points
    assert abs(len(ours) - len(vtk_points)) <= 2  # points shared where a pixel is at the level
    distance, _ = cKDTree(vtk_points).query(ours)
    assert np.max(distance) < 1e-4
    distance, _ = cKDTree(ours).query(vtk_points)
    assert np.max(distance) < 1e-4


# --------------------------------------------------------------- shapes, holes


def test_annulus_gives_outer_boundary_and_hole():
    cx, cy, outer, inner = 70.2, 64.6, 40.3, 17.8
    image = coverage(
        (136, 140),
        lambda x, y: (
            ((x - cx) ** 2 + (y - cy) ** 2 <= outer**2) & ((x - cx) ** 2 + (y - cy) ** 2 > inner**2)
        ),
    )
    result = extract_contours(image, level=0.5)
    assert [c.is_hole for c in result] == [False, True]
    assert [c.parent for c in result] == [None, 0]
    assert rms(radial_error(result[0].points, cx, cy, outer)) <= 0.06
    assert rms(radial_error(result[1].points, cx, cy, inner)) <= 0.06
    assert result[0].area == pytest.approx(np.pi * outer**2, rel=2e-3)
    assert result[1].area == pytest.approx(np.pi * inner**2, rel=5e-3)
    # orientation: foreground on the left, outer boundary positive, hole negative
    signed = [
        0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        for p in (c.points for c in result)
    ]
    assert signed[0] > 0 > signed[1]

    no_holes = extract_contours(image, level=0.5, holes=False)
    assert len(no_holes) == 1 and not no_holes[0].is_hole


def test_island_inside_a_hole():
    cx, cy = 60.3, 58.9
    image = coverage(
        (120, 120),
        lambda x, y: (
            (np.hypot(x - cx, y - cy) <= 45)
            & ((np.hypot(x - cx, y - cy) > 30) | (np.hypot(x - cx, y - cy) <= 12))
        ),
    )
    every = extract_contours(image, level=0.5, contours="all")
    assert [(c.is_hole, c.parent) for c in every] == [(False, None), (True, 0), (False, 1)]
    for contour, radius in zip(every, (45, 30, 12), strict=True):
        assert rms(radial_error(contour.points, cx, cy, radius)) <= 0.06
    no_holes = extract_contours(image, level=0.5, contours="all", holes=False)
    assert [(c.is_hole, c.parent) for c in no_holes] == [(False, None), (False, 0)]
    assert len(extract_contours(image, level=0.5)) == 2  # largest: the ring and its hole


def flower_radius(theta):
    return 30.0 + 8.0 * np.cos(5 * theta)


def flower_mask(shape, cx, cy):
    rows, cols = shape
    y, x = np.mgrid[0:rows, 0:cols].astype(float)
    theta = np.arctan2(y - cy, x - cx)
    return np.hypot(x - cx, y - cy) <= flower_radius(theta)


def distance_to_flower(points, cx, cy):
    theta = np.linspace(0, 2 * np.pi, 40000, endpoint=False)
    curve = np.column_stack(
        [cx + flower_radius(theta) * np.cos(theta), cy + flower_radius(theta) * np.sin(theta)]
    )
    distance, _ = cKDTree(curve).query(points)
    return distance


def test_binary_concave_silhouette(tmp_path):
    cx, cy = 50.4, 48.7
    mask = flower_mask((100, 102), cx, cy).astype(np.uint8) * 255
    path = tmp_path / "flower.png"
    assert cv2.imwrite(str(path), mask)
    result = contours_from_file(path)
    assert result.binary and result.level == 127.5 and len(result) == 1
    smooth = distance_to_flower(result[0].points, cx, cy)
    raw = distance_to_flower(contours_from_file(path, mask_smoothing=0)[0].points, cx, cy)
    assert rms(smooth) <= 0.2  # observed 0.13 px
    assert np.max(smooth) <= 0.6
    assert rms(smooth) < 0.8 * rms(raw)  # the staircase smoothing does something
    true_area = np.pi * (30.0**2 + 8.0**2 / 2)
    assert result[0].area == pytest.approx(true_area, rel=0.01)


def test_pixel_convention_x_is_column_y_is_row_half_pixel_edges():
    mask = np.zeros((40, 60), bool)
    mask[10:20, 30:40] = True  # rows 10..19, columns 30..39
    (square,) = extract_contours(mask, mask_smoothing=0)
    x, y = square.points.T
    assert (x.min(), x.max(), y.min(), y.max()) == (29.5, 39.5, 9.5, 19.5)


def test_object_touching_the_border_closes_along_the_image_edge():
    cx, cy, r = 5.0, 40.0, 20.0
    image = coverage((80, 80), disc_inside(cx, cy, r))
    (contour,) = extract_contours(image, level=0.5)
    x = contour.points[:, 0]
    on_edge = np.isclose(x, -0.5, atol=1e-9)
    assert on_edge.sum() >= 30  # a straight run along the left edge of the image
    arc = ~on_edge & (x > 0.5)
    assert rms(radial_error(contour.points[arc], cx, cy, r)) <= 0.06
    d = cx + 0.5  # the disc is cut at x = -0.5: area = disc - circular segment
    segment = r * r * np.arccos(d / r) - d * np.sqrt(r * r - d * d)
    assert contour.area == pytest.approx(np.pi * r * r - segment, rel=3e-3)


def test_largest_all_and_min_area():
    image = coverage(
        (100, 160),
        lambda x, y: (
            ((x - 40) ** 2 + (y - 50) ** 2 <= 20**2)
            | ((x - 100) ** 2 + (y - 40) ** 2 <= 10**2)
            | ((x - 140) ** 2 + (y - 80) ** 2 <= 3**2)
        ),
    )
    largest = extract_contours(image, level=0.5)
    assert len(largest) == 1
    assert rms(radial_error(largest[0].points, 40, 50, 20)) <= 0.06
    every = extract_contours(image, level=0.5, contours="all")
    assert [round(np.sqrt(c.area / np.pi)) for c in every] == [20, 10, 3]
    assert all(c.parent is None and not c.is_hole for c in every)
    big = extract_contours(image, level=0.5, contours="all", min_area=100.0)
    assert len(big) == 2


def test_sixteen_bit_grey_tiff_and_png(tmp_path, disc_image):
    grey16 = np.round(1000 + 60000 * disc_image).astype(np.uint16)
    for name in ("disc16.tif", "disc16.png"):
        path = tmp_path / name
        assert cv2.imwrite(str(path), grey16)
        image = read_image(path)
        assert image.dtype == np.uint16 and image.ndim == 2
        result = contours_from_file(path)  # Otsu's level on 16 bits
        assert 1000 < result.level < 61000
        assert rms(radial_error(result[0].points, DISC["cx"], DISC["cy"], DISC["r"])) <= 0.06


def test_jpeg_and_bmp(tmp_path, disc_image):
    grey = np.round(disc_image * 255).astype(np.uint8)
    bmp, jpeg = tmp_path / "disc.bmp", tmp_path / "disc.jpg"
    assert cv2.imwrite(str(bmp), grey)
    assert cv2.imwrite(str(jpeg), grey, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert (
        rms(
            radial_error(
                contours_from_file(bmp, level=127.5)[0].points, DISC["cx"], DISC["cy"], DISC["r"]
            )
        )
        <= 0.06
    )
    # JPEG is lossy: its ringing moves the level line a little
    assert (
        rms(
            radial_error(
                contours_from_file(jpeg, level=127.5)[0].points, DISC["cx"], DISC["cy"], DISC["r"]
            )
        )
        <= 0.15
    )


def test_colour_channels_and_alpha(tmp_path, disc_image):
    rows, cols = disc_image.shape
    bgra = np.zeros((rows, cols, 4), np.uint8)
    bgra[:, :, 0] = 200  # blue background
    bgra[:, :, 2] = np.round(255 * disc_image)  # red disc
    bgra[:, :, 0] = np.round(200 * (1 - disc_image))
    bgra[:, :, 3] = 0
    bgra[20:90, 30:100, 3] = 255  # opaque square
    path = tmp_path / "colour.png"
    assert cv2.imwrite(str(path), bgra)
    assert read_image(path).shape == (rows, cols, 4)
    for options in ({}, {"channel": "red"}, {"channel": 2}, {"channel": "blue", "invert": True}):
        result = contours_from_file(path, **options)
        error = radial_error(result[0].points, DISC["cx"], DISC["cy"], DISC["r"])
        assert rms(error) <= 0.06, options
    alpha = contours_from_file(path, channel="alpha", mask_smoothing=0)
    assert alpha.binary
    x, y = alpha[0].points.T
    assert (x.min(), x.max(), y.min(), y.max()) == (29.5, 99.5, 19.5, 89.5)
    with pytest.raises(InputError, match="purple"):
        contours_from_file(path, channel="purple")
    with pytest.raises(InputError, match="single-channel"):
        contours_from_file(path, label=1)


def test_label_image():
    labels = np.zeros((90, 120), np.uint16)
    y, x = np.mgrid[0:90, 0:120]
    labels[(x - 30) ** 2 + (y - 40) ** 2 <= 15**2] = 3
    labels[(x - 85) ** 2 + (y - 50) ** 2 <= 20**2] = 7
    (seven,) = extract_contours(labels, label=7)
    assert seven.level == 7
    assert np.allclose(seven.points.mean(axis=0), [85, 50], atol=0.2)
    assert rms(radial_error(seven.points, 85, 50, 20)) <= 0.5
    (three,) = extract_contours(labels, label=3)
    assert np.allclose(three.points.mean(axis=0), [30, 40], atol=0.2)
    with pytest.raises(ExtractionError, match=r"labels present: 0, 3, 7"):
        extract_contours(labels, label=5)


def test_invert_for_dark_objects_on_light_background(disc_image):
    dark = 1.0 - disc_image
    (disc,) = extract_contours(dark, level=0.5, invert=True)
    assert rms(radial_error(disc.points, DISC["cx"], DISC["cy"], DISC["r"])) <= 0.06
    # by default the light border is background, so the dark disc is the object
    auto = extract_contours(dark, level=0.5)
    assert (auto.foreground, auto.foreground_from_border) == ("below", True)
    assert np.array_equal(auto[0].points, disc.points)
    assert auto.metadata()["foreground"] == "below level"
    # invert=False takes the light background as the object, with the disc as its hole
    frame = extract_contours(dark, level=0.5, invert=False)
    assert (frame.foreground, frame.foreground_from_border) == ("above", False)
    assert [c.is_hole for c in frame] == [False, True]
    # the frame runs along the image edges; marching squares cuts each of the
    # four corners with a half-pixel diagonal (1/8 pixel each)
    assert frame[0].area == pytest.approx(128 * 128 - 0.5)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, bool])
def test_foreground_side_follows_the_image_border(dtype):
    """Light and dark objects, binary or grey, are found without an option."""
    y, x = np.mgrid[0:60, 0:80]
    ellipse = ((x - 35) / 20.0) ** 2 + ((y - 28) / 12.0) ** 2 <= 1
    top = 1 if dtype is bool else (255 if dtype is np.uint8 else 1000)
    for objects_dark in (False, True):
        image = (ellipse != objects_dark).astype(dtype) * top
        (outline,) = extract_contours(image)
        result = extract_contours(image)
        assert result.foreground == ("below" if objects_dark else "above")
        assert result.foreground_from_border
        # the ellipse, not the image frame: area pi * 20 * 12 within 2 %
        assert outline.area == pytest.approx(np.pi * 20 * 12, rel=0.02)
        assert not outline.is_hole


def test_object_touching_the_border_keeps_the_border_rule():
    """A bright object covering less than half of the border stays the object."""
    image = np.zeros((40, 40), np.uint8)
    image[10:30, 0:25] = 200  # touches the left edge: 20 of 156 border pixels
    (outline,) = extract_contours(image)
    assert outline.area == pytest.approx(20 * 25.5, rel=0.05)
    # more than half of the border bright: the dark square inside is the object
    image = np.full((40, 40), 200, np.uint8)
    image[10:30, 10:30] = 0
    (outline,) = extract_contours(image)
    assert extract_contours(image).foreground == "below"
    assert outline.area == pytest.approx(400, rel=0.05)


# ------------------------------------------------------- resampling, coordinates


def test_resampling_to_count_and_spacing(disc_image):
    cx, cy, r = DISC["cx"], DISC["cy"], DISC["r"]
    (fifty,) = extract_contours(disc_image, level=0.5, num_points=50)
    assert len(fifty) == 50
    steps = np.hypot(*np.diff(np.vstack([fifty.points, fifty.points[:1]]), axis=0).T)
    assert np.ptp(steps) / steps.mean() < 0.02
    assert rms(radial_error(fifty.points, cx, cy, r)) <= 0.06
    (spaced,) = extract_contours(disc_image, level=0.5, spacing=2.0)
    assert len(spaced) == round(2 * np.pi * r / 2.0)
    square = resample_contour([[0, 0], [4, 0], [4, 4], [0, 4]], num_points=16)
    assert np.allclose(np.hypot(*np.diff(square, axis=0).T), 1.0)


def test_too_few_points_after_filtering_is_reported_and_skipped(caplog):
    image = coverage(
        (100, 100),
        lambda x, y: (
            ((x - 40) ** 2 + (y - 50) ** 2 <= 25**2) | ((x - 88) ** 2 + (y - 10) ** 2 <= 0.8**2)
        ),
    )
    result = extract_contours(
        image, level=0.5, contours="all", spacing=5.0, min_area=0, min_width=0
    )
    assert len(result) == 1 and len(result.skipped) == 1
    assert "fewer than 3" in result.skipped[0].reason
    assert "--spacing" in result.skipped[0].reason
    assert any("fewer than 3" in record.getMessage() for record in caplog.records)
    assert rms(radial_error(result[0].points, 40, 50, 25)) <= 0.06
    with pytest.raises(ExtractionError, match="fewer than 3"):
        extract_contours(image[:25, 75:], level=0.5, spacing=5.0, min_area=0, min_width=0)


def test_world_coordinates(disc_image):
    pixel = extract_contours(disc_image, level=0.5)
    world = extract_contours(disc_image, level=0.5, pixel_spacing=(0.5, 0.25), origin=(10, -5))
    assert pixel.coordinates == "pixel" and world.coordinates == "world"
    assert world[0].coordinates == "world"
    expected = np.array([10, -5]) + np.array([0.5, 0.25]) * pixel[0].points
    assert np.allclose(world[0].points, expected)
    assert world[0].area == pytest.approx(pixel[0].area * 0.125)
    assert np.allclose(
        world_to_pixel(world[0].points, pixel_spacing=(0.5, 0.25), origin=(10, -5)), pixel[0].points
    )
    assert np.allclose(pixel_to_world([[1, 2]], pixel_spacing=2, origin=(1, 1)), [[3, 5]])
    meta = world.metadata()
    assert meta["coordinates"] == "world" and meta["pixel_spacing"] == [0.5, 0.25]
    assert meta["origin"] == [10.0, -5.0] and meta["image_shape"] == [128, 128]


def test_results_are_frozen(disc_image):
    result = extract_contours(disc_image, level=0.5)
    assert isinstance(result, ExtractionResult) and isinstance(result[0], Contour)
    assert not result[0].points.flags.writeable
    with pytest.raises(ValueError):
        result[0].points[0, 0] = 1.0
    with pytest.raises(AttributeError):
        result[0].area = 1.0  # type: ignore[misc]


def test_topology_matches_opencv_on_random_masks():
    """Every OpenCV contour gets its own sub-pixel outline, holes included.

    Independent check of the geometry: with the raw marching-squares outline of
    a 0/1 mask, the foreground area is a sum over 2 x 2 cells (1/8 for one
    corner, 1/2 for two adjacent, 3/4 for a saddle, 7/8 for three, 1 for four),
    and it must equal sum(outer areas) - sum(hole areas).
    """
    rng = np.random.default_rng(7)
    cell_area = np.array([0, 1, 1, 4, 1, 6, 4, 7, 1, 4, 6, 7, 4, 7, 7, 8]) / 8
    for trial in range(40):
        rows, cols = rng.integers(4, 40, size=2)
        if trial % 2:
            mask = cv2.GaussianBlur(rng.random((rows, cols)), (0, 0), 1.2) > 0.5
        else:
            mask = rng.random((rows, cols)) < rng.uniform(0.3, 0.7)
        if mask.all() or not mask.any():
            continue
        padded = np.pad(mask, 1).astype(np.uint8)
        found, hierarchy = cv2.findContours(padded, cv2.RETR_TREE, cv2.CHAIN_APPROX_NONE)
        depth = []
        for i in range(len(found)):
            d, parent = 0, hierarchy[0][i][3]
            while parent >= 0:
                d, parent = d + 1, hierarchy[0][parent][3]
            depth.append(d)
        result = extract_contours(
            mask, contours="all", mask_smoothing=0, min_area=0, invert=False, min_width=0
        )
        assert len(result) == len(found), trial
        assert sum(c.is_hole for c in result) == sum(d % 2 for d in depth), trial
        case = padded[:-1, :-1] + 2 * padded[:-1, 1:] + 4 * padded[1:, 1:] + 8 * padded[1:, :-1]
        expected = cell_area[case].sum()
        total = sum(-c.area if c.is_hole else c.area for c in result)
        assert total == pytest.approx(expected, abs=1e-9), trial
        for c in result:  # ordered along the curve: neighbours at most one pixel apart
            closed = np.vstack([c.points, c.points[:1]])
            assert np.max(np.hypot(*np.diff(closed, axis=0).T)) <= 1.0 + 1e-9
            if c.parent is not None:
                assert result[c.parent].is_hole != c.is_hole


# ------------------------------------------------------------------- volumes

SPHERE = dict(centre=(1.5, 26.0, 21.0), radius=12.0)  # world (x, y, z)
SPACING = (0.8, 1.0, 1.25)
ORIGIN = (-20.0, 5.0, 2.0)
SHAPE = (32, 44, 52)  # z, y, x


def world_grid():
    z, y, x = np.indices(SHAPE, dtype=float)
    return (ORIGIN[0] + SPACING[0] * x, ORIGIN[1] + SPACING[1] * y, ORIGIN[2] + SPACING[2] * z)


@pytest.fixture(scope="module")
def sphere():
    """Signed distance to a sphere (positive inside), float32, level 0."""
    x, y, z = world_grid()
    cx, cy, cz = SPHERE["centre"]
    return (SPHERE["radius"] - np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2)).astype(
        np.float32
    )


def to_image_data(array, spacing=SPACING, origin=ORIGIN):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData

    data = vtkImageData()
    data.SetDimensions(array.shape[2], array.shape[1], array.shape[0])
    data.SetSpacing(*spacing)
    data.SetOrigin(*origin)
    scalars = numpy_to_vtk(np.ascontiguousarray(array).ravel(), deep=True)
    scalars.SetName("values")
    data.GetPointData().SetScalars(scalars)
    return data


def write_volume(path, array, **geometry):
    from vtkmodules.vtkIOImage import vtkMetaImageWriter, vtkNIFTIImageWriter
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    name = str(path)
    if name.endswith(".vti"):
        writer = vtkXMLImageDataWriter()
    elif name.endswith((".mha", ".mhd")):
        writer = vtkMetaImageWriter()
    else:
        writer = vtkNIFTIImageWriter()
    writer.SetFileName(name)
    writer.SetInputData(to_image_data(array, **geometry))
    writer.Write()
    return path


def check_sphere_slice(result, axis, index):
    """Contour of a sphere slice vs the analytic circle, in world units."""
    cx, cy, cz = SPHERE["centre"]
    a = "xyz".index(axis)
    position = ORIGIN[a] + SPACING[a] * index
    offset = position - SPHERE["centre"][a]
    radius = np.sqrt(SPHERE["radius"] ** 2 - offset**2)
    centre = {"x": (cy, cz), "y": (cx, cz), "z": (cx, cy)}[axis]
    assert result.coordinates == "world" and result.slice == (axis, index)
    (contour,) = result
    error = radial_error(contour.points, *centre, radius)
    return rms(error), float(np.max(np.abs(error)))


def middle_indices():
    cx, cy, cz = SPHERE["centre"]
    return {
        "x": int(round((cx - ORIGIN[0]) / SPACING[0])) + 2,
        "y": int(round((cy - ORIGIN[1]) / SPACING[1])) - 3,
        "z": int(round((cz - ORIGIN[2]) / SPACING[2])) + 1,
    }


def test_volume_slice_axes_spacing_and_origin():
    array = np.arange(24).reshape(2, 3, 4)  # z, y, x
    volume = Volume(array, spacing=(1, 2, 3), origin=(10, 20, 30))
    assert not volume.array.flags.writeable
    image, spacing, origin = volume_slice(volume, "z", 1)
    assert np.array_equal(image, array[1]) and spacing == (1, 2) and origin == (10, 20)
    image, spacing, origin = volume_slice(volume, "y", 2)
    assert np.array_equal(image, array[:, 2, :]) and spacing == (1, 3) and origin == (10, 30)
    image, spacing, origin = volume_slice(volume, "x", 3)
    assert np.array_equal(image, array[:, :, 3]) and spacing == (2, 3) and origin == (20, 30)
    with pytest.raises(InputError, match=r"out of range .* \(0\.\.3\)"):
        volume_slice(volume, "x", 4)


def test_sphere_array_sliced_along_each_axis(sphere):
    volume = read_volume(sphere, spacing=SPACING, origin=ORIGIN)
    for axis, index in middle_indices().items():
        result = extract_slice_contours(volume, axis, index, level=0.0)
        error_rms, error_max = check_sphere_slice(result, axis, index)
        assert error_rms <= 0.02 and error_max <= 0.05, axis  # observed <= 0.005 world units
    pixel = extract_slice_contours(volume, "z", 16, level=0.0, world=False)
    world = extract_slice_contours(volume, "z", 16, level=0.0)
    assert pixel.coordinates == "pixel"
    assert np.allclose(
        world_to_pixel(world[0].points, pixel_spacing=SPACING[:2], origin=ORIGIN[:2]),
        pixel[0].points,
    )


@pytest.mark.parametrize("suffix", [".vti", ".mha", ".mhd", ".nii", ".nii.gz"])
def test_volume_files(tmp_path, sphere, suffix):
    path = write_volume(tmp_path / f"sphere{suffix}", sphere)
    volume = read_volume(path)
    assert volume.shape == SHAPE
    assert np.array_equal(volume.array, sphere)
    assert np.allclose(volume.spacing, SPACING, rtol=1e-6)
    assert np.allclose(volume.origin, ORIGIN, atol=1e-5)
    for axis, index in middle_indices().items():
        result = contours_from_file(path, slice=f"{axis}:{index}", level=0.0)
        error_rms, error_max = check_sphere_slice(result, axis, index)
        assert error_rms <= 0.02 and error_max <= 0.05, axis


def test_torus_slices_hole_and_two_components(tmp_path):
    big, small = 14.0, 5.0
    shape = (24, 48, 48)
    z, y, x = np.indices(shape, dtype=float)
    cx, cy, cz = 23.7, 24.2, 11.5
    ring = np.hypot(x - cx, y - cy) - big
    torus = (small - np.hypot(ring, z - cz)).astype(np.float32)
    path = write_volume(tmp_path / "torus.vti", torus, spacing=(1, 1, 1), origin=(0, 0, 0))
    across = contours_from_file(path, slice="z:11", level=0.0)
    assert [c.is_hole for c in across] == [False, True] and across[1].parent == 0
    half = np.sqrt(small**2 - 0.5**2)  # z = 11 is half a voxel below the centre
    assert rms(radial_error(across[0].points, cx, cy, big + half)) <= 0.03
    assert rms(radial_error(across[1].points, cx, cy, big - half)) <= 0.03
    through = contours_from_file(path, slice="x:24", level=0.0, contours="all")
    assert len(through) == 2 and not any(c.is_hole for c in through)
    for contour in through:  # two tube cross-sections, columns y and rows z
        centre = contour.points.mean(axis=0)
        assert abs(abs(centre[0] - cy) - np.sqrt(big**2 - 0.09)) < 0.3
        assert abs(centre[1] - cz) < 0.1


# ------------------------------------------------------------------- DICOM
# VTK has no DICOM writer (vtkDICOMWriter is in the separate vtk-dicom
# project) and pydicom is not installed, so the test writes a minimal but
# valid DICOM series itself: Part 10 files (preamble, DICM, explicit VR little
# endian meta group) with the CT image attributes vtkDICOMImageReader uses.


def _element(group, number, vr, value):
    if isinstance(value, str):
        value = value.encode("ascii")
        if len(value) % 2:
            value += b"\0" if vr == "UI" else b" "
    if vr in ("OB", "OW", "UN", "SQ", "UT"):
        return struct.pack("<HH2s2xI", group, number, vr.encode(), len(value)) + value
    return struct.pack("<HH2sH", group, number, vr.encode(), len(value)) + value


def write_dicom_slice(path, pixels, k, spacing, origin):
    rows, cols = pixels.shape
    uid = f"1.2.826.0.1.3680043.2.1125.7.{k + 1}"
    us = lambda v: struct.pack("<H", v)  # noqa: E731
    body = b"".join(
        [
            _element(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.2"),
            _element(0x0008, 0x0018, "UI", uid),
            _element(0x0008, 0x0060, "CS", "CT"),
            _element(0x0010, 0x0010, "PN", "Phantom^Sphere"),
            _element(0x0018, 0x0050, "DS", f"{spacing[2]:g}"),
            _element(0x0020, 0x000D, "UI", "1.2.826.0.1.3680043.2.1125.7.100"),
            _element(0x0020, 0x000E, "UI", "1.2.826.0.1.3680043.2.1125.7.101"),
            _element(0x0020, 0x0013, "IS", str(k + 1)),
            _element(
                0x0020,
                0x0032,
                "DS",
                f"{origin[0]:g}\\{origin[1]:g}\\{origin[2] + k * spacing[2]:g}",
            ),
            _element(0x0020, 0x0037, "DS", "1\\0\\0\\0\\1\\0"),
            _element(0x0028, 0x0002, "US", us(1)),
            _element(0x0028, 0x0004, "CS", "MONOCHROME2"),
            _element(0x0028, 0x0010, "US", us(rows)),
            _element(0x0028, 0x0011, "US", us(cols)),
            _element(0x0028, 0x0030, "DS", f"{spacing[1]:g}\\{spacing[0]:g}"),  # row\column
            _element(0x0028, 0x0100, "US", us(16)),
            _element(0x0028, 0x0101, "US", us(16)),
            _element(0x0028, 0x0102, "US", us(15)),
            _element(0x0028, 0x0103, "US", us(1)),
            _element(0x7FE0, 0x0010, "OW", np.ascontiguousarray(pixels, "<i2").tobytes()),
        ]
    )
    meta = b"".join(
        [
            _element(0x0002, 0x0001, "OB", b"\0\1"),
            _element(0x0002, 0x0002, "UI", "1.2.840.10008.5.1.4.1.1.2"),
            _element(0x0002, 0x0003, "UI", uid),
            _element(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1"),
        ]
    )
    meta = _element(0x0002, 0x0000, "UL", struct.pack("<I", len(meta))) + meta
    with open(path, "wb") as stream:
        stream.write(b"\0" * 128 + b"DICM" + meta + body)


def test_dicom_folder(tmp_path, sphere):
    values = np.round(100 * np.clip(sphere, -300, 300)).astype(np.int16)
    folder = tmp_path / "series"
    folder.mkdir()
    spacing = (0.8, 1.0, 1.25)
    count = values.shape[0]
    for k in range(count):  # file names in the reverse order of the positions
        write_dicom_slice(folder / f"im{count - 1 - k:03d}.dcm", values[k], k, spacing, ORIGIN)
    (folder / "README.txt").write_text("not a DICOM file\n")
    volume = read_volume(folder)
    assert volume.shape == SHAPE
    assert np.array_equal(volume.array, values)  # rows and slice order restored
    assert np.allclose(volume.spacing, spacing, rtol=1e-5)
    assert np.allclose(volume.origin, ORIGIN, atol=1e-4)
    for axis, index in middle_indices().items():
        result = contours_from_file(folder, slice=(axis, index), level=0.0)
        error_rms, error_max = check_sphere_slice(result, axis, index)
        assert error_rms <= 0.02 and error_max <= 0.05, axis


# ----------------------------------------------------------------- bad input


def test_unreadable_and_non_image_files(tmp_path):
    text = tmp_path / "notes.png"
    text.write_text("this is not a picture\n")
    with pytest.raises(ImageFileError, match="notes.png.*not an image"):
        contours_from_file(text)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(ImageFileError, match="empty.png.*empty"):
        read_image(empty)
    with pytest.raises(ImageFileError, match="missing.png.*does not exist"):
        contours_from_file(tmp_path / "missing.png")
    bad_volume = tmp_path / "broken.nii"
    bad_volume.write_text("no header here")
    with pytest.raises(ImageFileError, match="broken.nii"):
        contours_from_file(bad_volume, slice="z:0")
    with pytest.raises(ImageFileError, match="no DICOM image"):
        read_volume(tmp_path)
    single = tmp_path / "slice.dcm"
    single.write_bytes(b"\0" * 128 + b"DICM")
    with pytest.raises(ImageFileError, match="single DICOM file"):
        contours_from_file(single)


def test_empty_mask_and_levels_without_contour(tmp_path):
    black = tmp_path / "black.png"
    assert cv2.imwrite(str(black), np.zeros((30, 30), np.uint8))
    with pytest.raises(ExtractionError, match=r"black.png.*constant"):
        contours_from_file(black)
    image = np.zeros((30, 30), np.uint8)
    image[10:20, 10:20] = 200
    with pytest.raises(ExtractionError, match=r"no pixel .* above the level 250.*--level"):
        extract_contours(image, level=250)
    with pytest.raises(ExtractionError, match="only boundary is the image frame"):
        extract_contours(image.astype(float) + 5, level=1)
    with pytest.raises(ExtractionError, match="--min-area"):
        extract_contours(image, min_area=1000)


def test_volume_errors(tmp_path, sphere):
    path = write_volume(tmp_path / "sphere.vti", sphere)
    with pytest.raises(InputError, match=r"sphere.vti.*0\.\.31"):
        contours_from_file(path, slice="z:32", level=0.0)
    with pytest.raises(InputError, match="--slice"):
        contours_from_file(path, level=0.0)
    with pytest.raises(InputError, match="pixel-spacing"):
        contours_from_file(path, slice="z:3", level=0.0, pixel_spacing=2.0)
    flat = write_volume(tmp_path / "flat.vti", sphere[:1])
    with pytest.raises(ImageFileError, match="flat.vti.*not a 3-D volume"):
        read_volume(flat)
    with pytest.raises(InputError, match="3-D"):
        read_volume(np.zeros((5, 5)))
    with pytest.raises(InputError, match="axis"):
        volume_slice(read_volume(sphere), "w", 0)
    with pytest.raises(InputError, match="AXIS:INDEX"):
        parse_slice("z12")
    image = tmp_path / "flat.png"
    assert cv2.imwrite(str(image), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="--slice does not apply"):
        contours_from_file(image, slice="z:0")


def test_every_error_is_an_abff_error(tmp_path):
    for call in (
        lambda: extract_contours(np.zeros((5, 5))),
        lambda: extract_contours(np.zeros((5, 5, 7))),
        lambda: extract_contours(np.eye(5), num_points=2),
        lambda: extract_contours(np.eye(5), contours="some"),
        lambda: read_image(tmp_path / "nothing.tif"),
        lambda: write_points_csv(tmp_path / "no" / "such" / "dir.csv", [[0, 0]]),
    ):
        with pytest.raises(AbffError):
            call()


# ------------------------------------------------------------- CLI helpers


def test_cli_helpers_round_trip(tmp_path, disc_image):
    parser = argparse.ArgumentParser()
    add_extraction_arguments(parser)
    args = parser.parse_args(
        [
            "--level",
            "127.5",
            "--all-contours",
            "--min-area",
            "10",
            "--no-holes",
            "--num-points",
            "40",
            "--pixel-spacing",
            "0.5",
            "--origin",
            "1,2",
            "--channel",
            "red",
        ]
    )
    options = extraction_options(args)
    assert options["contours"] == "all" and options["holes"] is False
    assert options["pixel_spacing"] == (0.5, 0.5) and options["origin"] == (1.0, 2.0)
    assert options["channel"] == "red" and options["num_points"] == 40
    assert options["slice"] is None
    assert parser.parse_args(["--pixel-spacing", "0.5,0.25"]).pixel_spacing == (0.5, 0.25)
    assert parser.parse_args(["--slice", "Y:7"]).slice == ("y", 7)
    for bad in (
        ["--num-points", "4", "--spacing", "2"],
        ["--origin", "1"],
        ["--pixel-spacing", "0"],
        ["--slice", "q:1"],
    ):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)

    path = tmp_path / "disc.png"
    assert cv2.imwrite(str(path), np.round(disc_image * 255).astype(np.uint8))
    options = extraction_options(parser.parse_args(["--num-points", "64"]))
    result = contours_from_file(path, **options)
    assert len(result) == 1 and len(result[0]) == 64


def test_write_points_csv(tmp_path):
    points = np.array([[0.125, 1e-7], [123.456789012, -3.0]])
    path = tmp_path / "points.csv"
    write_points_csv(path, points)
    assert path.read_text().splitlines()[0] == "x,y"
    assert np.allclose(np.loadtxt(path, delimiter=",", skiprows=1), points, rtol=1e-11)
    write_points_csv(path, points[:1])  # replaced, not appended
    assert len(path.read_text().splitlines()) == 2
    assert os.listdir(tmp_path) == ["points.csv"]  # no temporary file left behind
    with pytest.raises(OutputFileError, match="cannot write"):
        write_points_csv(tmp_path / "missing" / "p.csv", points)
    with pytest.raises(InputError):
        write_points_csv(path, [[np.nan, 0.0]])


def test_default_minimum_area_drops_specks_and_noise_holes_but_never_the_object():
    """Specks and pixel-noise holes go by default; ``min_area=0`` keeps them; the object stays."""
    rng = np.random.default_rng(3)
    image = np.zeros((120, 120), np.uint8)
    cv2.circle(image, (60, 60), 40, 255, -1)
    noise = rng.random(image.shape) < 0.01  # single-pixel specks and holes
    image[noise] = 255 - image[noise]
    every = extract_contours(image, contours="all", min_area=0, min_width=0)
    default = extract_contours(image, contours="all", min_width=0)
    big = max(c.area for c in every)
    expected = max(16.0, 1e-3 * big)
    assert default.min_area == pytest.approx(expected)
    assert all(c.area >= expected for c in default)
    kept_all = [c for c in every if c.area >= expected]
    assert len(default) == len(kept_all) < len(every)
    assert default.dropped == len(every) - len(default) - len(default.skipped) + len(every.skipped)
    assert max(c.area for c in default) == pytest.approx(big)
    tiny = np.zeros((10, 10), np.uint8)
    tiny[4:6, 4:6] = 255  # the only object is smaller than 16 px^2: still an error that says so
    with pytest.raises(ExtractionError, match="--min-area"):
        extract_contours(tiny)
    assert len(extract_contours(tiny, min_area=0)) == 1
    # one-pixel specks and holes are thinner than the default min_width: gone before tracing
    cleaned = extract_contours(image, contours="all", min_area=0)
    assert len(cleaned) == 1 and cleaned.min_width == 1.0
    assert cleaned[0].area == pytest.approx(big, rel=0.01)
