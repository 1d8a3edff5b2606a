"""Fitting contours extracted from rendered pictures and volume slices (issue 3)."""

import json

import cv2
import numpy as np
import pytest

from abff_vtk import fit, zero_set
from abff_vtk.cli import main
from abff_vtk.extraction import extract_contours, extract_slice_contours
from abff_vtk.io import read_volume
from abff_vtk.synthetic import FLOWER, annulus, disc, flower_mask, sphere_volume

DISC_CENTRE, DISC_RADIUS = (64.37, 61.81), 40.3


def distance_to_circle(points, centre, radius):
    return np.abs(np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1]) - radius)


def test_disc_fit_follows_the_true_circle_without_extra_branches():
    contours = extract_contours(disc())
    result = fit(contours[0].points)
    branches = result.report.branches
    assert branches.count == 1 and branches.certified
    # the fitted zero set lies on the rendered circle as closely as the extracted
    # points do (extraction promises 0.06 px RMS, 0.12 px max)
    zs = np.concatenate(zero_set(result.curve).components)
    d = distance_to_circle(zs, DISC_CENTRE, DISC_RADIUS)
    assert np.sqrt(np.mean(d**2)) < 0.06 and d.max() < 0.15
    assert result.report.error.rms < 0.06


def test_ring_with_a_hole_is_one_curve_with_two_branches():
    contours = extract_contours(annulus())
    assert [c.is_hole for c in contours] == [False, True]
    result = fit([c.points for c in contours])
    b = result.report.branches
    assert (b.count, b.expected, b.additional, b.certified) == (2, 2, 0, True)
    comps = sorted(zero_set(result.curve).components, key=len)
    assert distance_to_circle(comps[0], (63.6, 64.2), 17.8).max() < 0.15
    assert distance_to_circle(comps[1], (63.6, 64.2), 40.3).max() < 0.15


def test_binary_concave_silhouette():
    points = extract_contours(flower_mask())[0].points
    result = fit(points)
    assert result.report.branches.count == 1 and result.report.branches.certified
    # the binary staircase limits accuracy: the extracted points miss the true flower
    # by up to 0.7 px; the curve, which follows them, must miss it by no more than they do
    cx, cy = FLOWER["centre"]

    def miss(p):
        theta = np.arctan2(p[:, 1] - cy, p[:, 0] - cx)
        r_true = FLOWER["base"] + FLOWER["amplitude"] * np.cos(FLOWER["petals"] * theta)
        return np.abs(np.hypot(p[:, 0] - cx, p[:, 1] - cy) - r_true)

    curve_miss = miss(np.concatenate(zero_set(result.curve).components))
    points_miss = miss(points)
    assert curve_miss.max() < points_miss.max() < 0.75
    assert np.sqrt(np.mean(curve_miss**2)) < np.sqrt(np.mean(points_miss**2))


@pytest.mark.integration
def test_sixteen_bit_grey_image_through_the_cli(tmp_path, capsys):
    grey16 = np.round(disc() * 60000 + 2000).astype(np.uint16)
    image = tmp_path / "disc16.png"
    assert cv2.imwrite(str(image), grey16)
    out = tmp_path / "curve.json"
    assert main(["fit", str(image), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["branches"] == 1 and summary["additional"] == 0
    assert summary["rms"] < 0.06  # pixels
    doc = json.loads(out.read_text())
    assert doc["metadata"]["coordinates"] == "pixel"


@pytest.mark.integration
def test_all_contours_give_one_curve_each(tmp_path, capsys):
    two = np.maximum(disc((100, 160), (45.2, 50.3), 25.0), disc((100, 160), (115.7, 48.9), 20.0))
    image = tmp_path / "two.png"
    assert cv2.imwrite(str(image), np.round(two * 255).astype(np.uint8))
    assert main(["fit", str(image), "-o", str(tmp_path / "c.json"), "--all-contours"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("contour")]
    assert len(lines) == 2 and all("additional 0" in ln for ln in lines)
    assert (tmp_path / "c_0.json").exists() and (tmp_path / "c_1.json").exists()


@pytest.mark.parametrize("axis, index", [("x", 26), ("y", 21), ("z", 15)])
def test_sphere_slices_along_each_axis(axis, index):
    spacing, origin, centre, radius = (0.8, 1.0, 1.25), (-20.0, 5.0, 2.0), (1.5, 26.0, 21.0), 12.0
    volume = read_volume(sphere_volume(), spacing=spacing, origin=origin)
    contours = extract_slice_contours(volume, axis, index, level=0.0)
    result = fit(contours[0].points)
    assert result.report.branches.count == 1 and result.report.branches.certified
    # the slice of a sphere is a circle: centre and radius from the slice position
    axes = {"x": (1, 2, 0), "y": (0, 2, 1), "z": (0, 1, 2)}[axis]
    plane = origin[axes[2]] + spacing[axes[2]] * index
    r = np.sqrt(radius**2 - (plane - centre[axes[2]]) ** 2)
    zs = np.concatenate(zero_set(result.curve).components)
    assert distance_to_circle(zs, (centre[axes[0]], centre[axes[1]]), r).max() < 0.05


@pytest.mark.integration
def test_horse_with_no_option_is_one_branch_free_curve(tmp_path, capsys):
    """scikit-image's horse (a dark horse on white): the border decides the side, the size
    search (default for pictures) finds a grid that holds the legs, one certified branch."""
    skimage_data = pytest.importorskip("skimage.data")
    image = tmp_path / "horse.png"
    assert cv2.imwrite(str(image), skimage_data.horse().astype(np.uint8) * 255)
    assert main(["fit", str(image), "-o", str(tmp_path / "horse.json"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["branches"], summary["additional"], summary["certified"]) == (1, 0, True)
    assert min(summary["size"]) > 17  # 17 x 17 cannot hold the legs apart
    assert json.loads((tmp_path / "horse.json").read_text())["metadata"]["foreground"] == (
        "below level"
    )
    # the curve follows the horse, not the image frame: 2644 outline points, RMS under 1 px
    assert summary["points"] > 2000 and summary["rms"] < 1.0


def test_points_files_keep_17_and_pictures_get_a_pixel_cap():
    from abff_vtk.cli import build_parser
    from abff_vtk.cli.commands import fit_keywords
    from abff_vtk.fitting.sizing import pixel_max_size

    args = build_parser().parse_args(["fit", "p.csv", "-o", "c.json"])
    assert (fit_keywords(args)["size"], fit_keywords(args)["max_size"]) == ("17", 65)
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    big = np.c_[300 + 250 * np.cos(t), 200 + 100 * np.sin(t)]  # 500 px wide
    picture = {"coordinates": "pixel", "pixel_spacing": [1.0, 1.0]}
    keywords = fit_keywords(args, picture=picture, contours=[big])
    assert (keywords["size"], keywords["min_size"], keywords["tolerance"]) == ("auto", 17, 0.25)
    assert fit_keywords(args)["min_size"] is None
    assert keywords["max_size"] == pixel_max_size([big]) == 202  # 500 * 1.2 / 3 + 2
    # world units: the same contour in millimetres at 0.5 mm per pixel gives the same cap
    world = {"coordinates": "world", "pixel_spacing": [0.5, 0.5]}
    assert fit_keywords(args, picture=world, contours=[big * 0.5])["tolerance"] == 0.125
    assert fit_keywords(args, picture=world, contours=[big * 0.5])["max_size"] == 202
    # a given size or cap is kept
    args = build_parser().parse_args(["fit", "p.png", "-o", "c.json", "--size", "21"])
    assert fit_keywords(args, picture=picture, contours=[big])["size"] == "21"


def test_the_size_search_starts_at_min_size():
    from abff_vtk import AutoSize, InputError

    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ellipse = np.c_[3 * np.cos(t), np.sin(t)]
    free = fit(ellipse, size=AutoSize()).report.size
    floored = fit(ellipse, size=AutoSize(min_size=21)).report
    assert min(free) < 21 <= min(floored.size)  # the shape alone would start coarser
    assert floored.branches.ok and floored.sizes_tried[0] == floored.size
    with pytest.raises(InputError, match="min_size 40 is above max_size 33"):
        AutoSize(min_size=40, max_size=33)
    with pytest.raises(InputError, match="min_size must be an integer"):
        AutoSize(min_size=20.0)
