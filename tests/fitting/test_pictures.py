"""Fitting a picture's contours: simplified further until no branch is additional."""

import numpy as np
import pytest

from abff_vtk.errors import InputError
from abff_vtk.extraction import extract_contours
from abff_vtk.fitting.pictures import (
    DEFAULT_TOLERANCE_PX,
    check_tolerance_px,
    fit_picture_contour,
    picture_keywords,
)


def dumbbell(neck: int) -> np.ndarray:
    """Two discs of radius 22 joined by a bar ``neck`` pixels thick, 44 pixels long."""
    y, x = np.mgrid[0:64, 0:150]
    mask = (np.hypot(x - 32, y - 32) < 22) | (np.hypot(x - 118, y - 32) < 22)
    mask |= (y >= 32) & (y < 32 + neck) & (x > 50) & (x < 100)
    return mask.astype(np.uint8) * 255


def test_a_plain_outline_is_fitted_as_traced():
    y, x = np.mgrid[0:80, 0:90]
    found = extract_contours((np.hypot(x - 44.5, y - 39.2) < 30).astype(np.uint8) * 255)
    fitted = fit_picture_contour(found, 0)
    report = fitted.result.report
    assert report.branches.ok and report.branches.expected == 1
    assert fitted.min_width == found.min_width == 2 * DEFAULT_TOLERANCE_PX
    assert np.array_equal(fitted.points[0], found[0].points)
    assert not any("removed" in note for note in report.notes)
    assert report.error.rms <= DEFAULT_TOLERANCE_PX / 2


def comb(gap: int, tooth: int) -> np.ndarray:
    """A comb: a spine 20 pixels wide with teeth ``tooth`` thick, ``gap`` apart."""
    image = np.zeros((100, 140), np.uint8)
    image[10:90, 10:30] = 255
    for y in range(12, 88 - tooth, tooth + gap):
        image[y : y + tooth, 30:130] = 255
    return image


@pytest.mark.parametrize("gap, tooth", [(2, 3), (3, 3)])
def test_features_the_grid_cannot_hold_are_simplified_until_no_branch_is_additional(gap, tooth):
    from abff_vtk.fitting import fit
    from abff_vtk.fitting.options import fit_arguments

    found = extract_contours(comb(gap, tooth))
    assert len(found) == 1 and found.min_width < gap
    # fitted as traced on a 17 x 17 grid the comb's teeth and gaps break into branches
    keywords = picture_keywords([found[0].points], max_size=17)
    plain = fit(found[0].points, **fit_arguments(**keywords))
    assert plain.report.branches.additional > 0
    fitted = fit_picture_contour(found, 0, max_size=17)
    branches = fitted.result.report.branches
    assert branches.ok and branches.additional == 0
    assert branches.expected == len(fitted.points)
    assert fitted.min_width >= gap > found.min_width
    (note,) = [n for n in fitted.result.report.notes if "px wide were" in n]
    assert f"{fitted.min_width:g} px wide" in note and "no additional branch" in note
    # what is left is the comb with its gaps bridged or its teeth cut, not something else
    area = sum(abs(_area(p)) for p in fitted.points)
    assert 20 * 80 * 0.9 < area < 120 * 80


def test_a_neck_that_is_cut_leaves_parts_that_are_all_expected():
    image = np.zeros((60, 200), np.uint8)
    y, x = np.mgrid[0:60, 0:200]
    for k in range(6):
        image[np.hypot(x - 20 - 32 * k, y - 30) < 14] = 255
    image[30:32, 20:180] = 255  # two-pixel bars between six discs
    found = extract_contours(image)
    assert len(found) == 1
    # from the distance field alone the uncut outline has additional branches at this
    # size (from the algebraic start it has none, but lies up to pixels off the bars)
    fitted = fit_picture_contour(found, 0, max_size=25, start="distance")
    branches = fitted.result.report.branches
    assert branches.ok and branches.expected == len(fitted.points) == 6


def _area(points):
    x, y = points.T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("bad", [0, -0.5, np.nan, np.inf, True, "0.5", 40])
def test_bad_tolerance_is_refused(bad):
    with pytest.raises(InputError, match="fidelity tolerance"):
        check_tolerance_px(bad)


def test_bad_index_is_refused():
    found = extract_contours(dumbbell(4))
    with pytest.raises(InputError, match="out of range"):
        fit_picture_contour(found, 5)
    with pytest.raises(InputError, match="integer"):
        fit_picture_contour(found, 0.0)


def test_picture_defaults_follow_the_tolerance_and_the_pixel_spacing():
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    contour = np.c_[40 * np.cos(t), 40 * np.sin(t)]
    default = picture_keywords([contour])
    assert default["size"] == "auto" and default["tolerance"] == 0.25
    assert picture_keywords([contour], tolerance_px=1.0)["tolerance"] == 0.5
    world = picture_keywords([contour * 0.1], pixel_spacing=(0.1, 0.1))
    assert world["tolerance"] == pytest.approx(0.025)
    assert world["max_size"] == default["max_size"]
    assert picture_keywords([contour], max_size=9)["min_size"] == 9


def test_a_start_that_is_off_is_said_and_so_is_a_fit_that_is_not():
    """The size search's note on the start does not read as a failure of the fit."""
    found = extract_contours(dumbbell(2))
    fitted = fit_picture_contour(found, 0, max_size=17, start="distance")
    report = fitted.result.report
    (note,) = [n for n in report.notes if "lets the distance-field fit represent" in n]
    assert "3 component(s) for 1" in note  # the start breaks at the neck on 17 x 17
    assert report.branches.ok  # the calibration from it does not
    assert note.endswith("the fit from it has the expected branches nonetheless")


def noisy_disc(seed: int) -> np.ndarray:
    """A grey disc of radius 30 whose edge carries about a pixel of noise (spurs, dents)."""
    y, x = np.mgrid[0:90, 0:90]
    rng = np.random.default_rng(seed)
    return 30.0 - np.hypot(x - 45, y - 45) + rng.normal(0, 1.0, x.shape)


def test_pixel_noise_no_grid_follows_is_simplified_away_and_said():
    # grids up to 33 x 33 (2 pixels per knot): none follows the noise
    found = extract_contours(noisy_disc(1), level=0.0)
    traced = fit_picture_contour(found, 0, tolerance=DEFAULT_TOLERANCE_PX / 2, max_size=33)
    # asked for an RMS tolerance alone, the search keeps the outline as traced ...
    assert np.array_equal(traced.points[0], found[0].points)
    assert traced.min_width == found.min_width
    assert traced.result.report.error.max > DEFAULT_TOLERANCE_PX
    # ... by default the spurs and dents a pixel or two wide are removed, and the note says so
    fitted = fit_picture_contour(found, 0, max_size=33)
    report = fitted.result.report
    assert report.branches.ok and report.branches.expected == 1 and len(fitted.points) == 1
    assert fitted.min_width > found.min_width
    assert report.error.max < traced.result.report.error.max
    (note,) = [n for n in report.notes if "px wide were removed" in n]
    assert f"{fitted.min_width:g} px wide" in note and "as traced" in note
    # the refit is at the size the search chose: the search's sizes, no fixed-size advice
    assert len(report.sizes_tried) > 1
    assert not any("too coarse" in n or "size='auto'" in n for n in report.notes)
    # the outline left is the disc, not a part of it
    assert _area(fitted.points[0]) == pytest.approx(_area(found[0].points), rel=0.05)


def test_an_outline_within_the_tolerance_is_not_simplified():
    y, x = np.mgrid[0:90, 0:90]
    found = extract_contours(30.0 - np.hypot(x - 45.3, y - 44.6), level=0.0)
    fitted = fit_picture_contour(found, 0)
    assert fitted.result.report.error.max <= DEFAULT_TOLERANCE_PX
    assert np.array_equal(fitted.points[0], found[0].points)
    assert not any("removed" in note for note in fitted.result.report.notes)


def test_non_square_pixels_get_knot_cells_square_in_pixels():
    # a comb of 8-px teeth on pixels 0.5 wide and 2 tall: the size search must give x as
    # many knots per pixel as y (with cells square in world units it gave x a quarter)
    y, x = np.mgrid[0:200, 0:300]
    mask = (np.abs(x - 150) < 130) & (np.abs(y - 40) < 20)
    for tooth in range(30, 280, 20):
        mask |= (np.abs(x - tooth) < 4) & (y >= 40) & (y < 180)
    image = mask.astype(np.uint8) * 255
    square = fit_picture_contour(extract_contours(image), 0).result
    spacing = (0.5, 2.0)
    found = extract_contours(image, pixel_spacing=spacing)
    assert picture_keywords([found[0].points], pixel_spacing=spacing)["cell_aspect"] == 4.0
    tall = fit_picture_contour(found, 0).result
    hx, hy = tall.curve.spacing
    assert 3.0 < hy / hx < 5.0  # the pixel's aspect, up to rounding of the sizes
    assert tall.report.branches.ok and square.report.branches.ok
    # no farther from its outline than on square pixels (world units = pixels there)
    assert tall.report.error.rms < square.report.error.rms


def _discs_and_neck(ring: bool = False) -> np.ndarray:
    """Two discs joined by a two-pixel neck, and a third disc (a ring when ``ring``)."""
    y, x = np.mgrid[0:60, 0:170]
    mask = (np.hypot(x - 30, y - 30) < 22) | (np.hypot(x - 90, y - 30) < 22)
    mask |= (y >= 30) & (y < 32) & (x > 40) & (x < 80)
    third = np.hypot(x - 145, y - 30)
    mask |= (third < 18) & (third > 7) if ring else third < 18
    return mask.astype(np.uint8) * 255


def test_one_curve_of_a_picture_is_simplified_until_no_branch_is_additional():
    from abff_vtk import fit
    from abff_vtk.fitting.pictures import fit_picture_curve

    found = extract_contours(_discs_and_neck(), contours="all")
    traced = [np.asarray(c.points) for c in found]
    # at 13 x 13 the neck cannot be held: fitted as traced it breaks into an extra branch
    assert fit(traced, size=13).report.branches.additional >= 1
    fitted = fit_picture_curve(found, size=13)
    branches = fitted.result.report.branches
    assert branches.additional == 0 and branches.count == branches.expected == 3
    assert len(fitted.points) == 3 and fitted.min_width > found.min_width
    assert "removed from the picture" in fitted.result.report.notes[-1]
    # a picture whose fit has no additional branch is fitted as traced, without a note
    plain = fit_picture_curve(found)
    assert plain.result.report.branches.ok and len(plain.points) == 2
    assert plain.min_width == found.min_width


def test_simplifying_a_whole_picture_keeps_its_holes():
    from abff_vtk.extraction.simplify import simplify_picture

    found = extract_contours(_discs_and_neck(ring=True), contours="all")
    assert [c.is_hole for c in found] == [False, False, True]
    pieces = simplify_picture(found, 3.0)
    assert [c.is_hole for c in pieces] == [False, False, False, True]  # neck cut, hole kept
    assert abs(pieces[-1].area - found[-1].area) < 0.02 * found[-1].area
    # without holes in the result, none are traced again
    outer = extract_contours(_discs_and_neck(ring=True), contours="all", holes=False)
    assert not any(c.is_hole for c in simplify_picture(outer, 3.0))
