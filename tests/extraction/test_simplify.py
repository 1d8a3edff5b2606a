"""Thin parts and narrow gaps: the extraction's opening and closing, and one contour's region."""

import numpy as np
import pytest

from abff_vtk.errors import InputError
from abff_vtk.extraction import ExtractionResult, extract_contours
from abff_vtk.extraction.simplify import (
    MODES,
    check_min_width,
    footprint,
    open_close,
    simplify_contour,
    simplify_field,
)


def discs_with_neck(neck: int, gap: int = 0) -> np.ndarray:
    """Two discs of radius 20 joined by a horizontal bar ``neck`` pixels thick."""
    y, x = np.mgrid[0:60, 0:130]
    mask = (np.hypot(x - 30, y - 30) < 20) | (np.hypot(x - 96 - gap, y - 30) < 20)
    if neck:
        mask |= (y >= 30) & (y < 30 + neck) & (x > 40) & (x < 88)
    return mask.astype(np.uint8) * 255


def test_footprints_grow_with_the_width():
    assert footprint(1).shape == (2, 2) and footprint(1).all()
    assert footprint(2).shape == (3, 3) and footprint(2).all()
    disc = footprint(3)
    assert disc.shape == (4, 4) and disc.sum() == 12 and not disc[0, 0]
    assert np.array_equal(disc, disc.T) and np.array_equal(disc, disc[::-1])


@pytest.mark.parametrize("bad", [-1, np.nan, np.inf, True, "1", 100.0])
def test_bad_width_is_refused_with_its_range(bad):
    with pytest.raises(InputError, match="min_width"):
        check_min_width(bad)
    with pytest.raises(InputError, match="min_width"):
        extract_contours(discs_with_neck(1), min_width=bad)


def test_opening_cuts_thin_parts_and_closing_bridges_narrow_gaps():
    joined = discs_with_neck(1)
    assert len(extract_contours(joined, contours="all", min_width=0)) == 1
    cut = extract_contours(joined, contours="all")  # the default removes one-pixel parts
    assert len(cut) == 2 and cut.min_width == 1.0
    # a two-pixel neck survives the default, not a width of 2
    assert len(extract_contours(discs_with_neck(2), contours="all")) == 1
    assert len(extract_contours(discs_with_neck(2), contours="all", min_width=2)) == 2
    # a one-pixel crack into a square is bridged: no notch left in the outline
    square = np.zeros((40, 40), np.uint8)
    square[5:35, 5:35] = 255
    square[5:20, 20] = 0
    raw = extract_contours(square, min_width=0)[0]
    bridged = extract_contours(square)[0]
    assert bridged.area == pytest.approx(30 * 30, rel=0.02)
    assert bridged.area > raw.area + 10


def test_parts_wider_than_the_width_keep_their_exact_outline():
    y, x = np.mgrid[0:80, 0:80]
    disc = 25.0 - np.hypot(x - 40.3, y - 39.6)  # a smooth grey field: nothing to remove
    assert np.array_equal(simplify_field(disc, 0.0, 3.0), disc)
    a = extract_contours(disc, level=0.0, min_width=0)[0].points
    b = extract_contours(disc, level=0.0, min_width=3)[0].points
    assert np.array_equal(a, b)
    # with a thin spur added, only the spur's pixels change
    spur = disc.copy()
    spur[39, 65:78] = 0.5
    out = simplify_field(spur, 0.0, 1.0)
    changed = out != spur
    assert changed.any() and not changed[:, :64].any()


def test_the_image_border_neither_shaves_nor_grows_objects():
    image = np.zeros((40, 40))
    image[10:30, 0:25] = 1.0  # touches the left edge
    image[0:3, 5:35] = 1.0  # a strip along the top edge
    for mode in MODES:
        out = open_close(image, 2.0, mode=mode)
        assert np.array_equal(out[10:30, 0:25], image[10:30, 0:25])
    gap = np.zeros((30, 30))
    gap[5:25, 3:20] = 1.0  # three background columns between the object and the edge
    assert not open_close(gap, 2.0)[:, :3].any()
    gap[5:25, 1:3] = 1.0  # one: a narrow gap, bridged like any other
    assert open_close(gap, 2.0)[5:25, 0].all()


def test_one_contour_region_is_simplified_alone():
    mask = discs_with_neck(2)
    found = extract_contours(mask, contours="all")
    assert len(found) == 1
    pieces = simplify_contour(found, 0, 2.0)
    assert len(pieces) == 2
    assert all(not p.is_hole and p.area == pytest.approx(np.pi * 20**2, rel=0.05) for p in pieces)
    # a neighbour one pixel away is not merged into it by the closing
    two = np.zeros((50, 90), np.uint8)
    two[10:40, 10:40] = 255
    two[10:40, 42:80] = 255
    separate = extract_contours(two, contours="all")
    assert len(separate) == 2
    alone = simplify_contour(separate, 1, 4.0)
    assert len(alone) == 1 and alone[0].area == pytest.approx(30 * 30, rel=0.03)


def test_a_hole_is_simplified_as_a_hole():
    ring = np.full((60, 60), 255, np.uint8)
    y, x = np.mgrid[0:60, 0:60]
    ring[np.hypot(x - 30, y - 30) < 15] = 0
    ring[30:32, 15:45] = 0  # widen nothing: the hole is a disc plus a 2-pixel slot
    found = extract_contours(ring, invert=False)
    holes = [i for i, c in enumerate(found) if c.is_hole]
    assert holes
    (piece,) = simplify_contour(found, holes[0], 3.0)
    assert piece.is_hole
    x, y = piece.points.T
    signed = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert signed < 0  # holes turn the other way


def test_nothing_wide_enough_gives_no_piece_and_bad_calls_are_refused():
    lines = np.zeros((40, 40), np.uint8)
    lines[10:30, 10:13] = 255  # three pixels wide
    found = extract_contours(lines, min_area=0)
    assert simplify_contour(found, 0, 4.0) == ()
    assert len(simplify_contour(found, 0, 4.0, mode="close")) == 1  # bridging keeps it
    with pytest.raises(InputError, match="out of range"):
        simplify_contour(found, 3, 2.0)
    with pytest.raises(InputError, match="mode"):
        simplify_contour(found, 0, 2.0, mode="erode")
    by_hand = ExtractionResult(contours=found.contours)
    with pytest.raises(InputError, match="keeps no picture field"):
        simplify_contour(by_hand, 0, 2.0)


def test_a_width_wider_than_every_object_says_what_to_change():
    from abff_vtk.errors import ExtractionError

    image = np.zeros((60, 60), np.uint8)
    image[20:36, 20:36] = 255  # 16 pixels wide
    assert len(extract_contours(image, min_width=15)) == 1
    with pytest.raises(ExtractionError, match="at most 20 px wide.*--min-width.*--tolerance-px"):
        extract_contours(image, min_width=20)


def test_a_side_that_leaves_the_frame_is_noted():
    image = np.full((60, 60), 255, np.uint8)
    image[15:45, 15:45] = 0  # a dark square on a light picture
    frame = extract_contours(image, invert=False)
    assert frame.notes and "--invert" in frame.notes[0] and "frame" in frame.notes[0]
    assert not extract_contours(image).notes  # the default takes the square
    assert not extract_contours(image, invert=True).notes


def test_background_along_an_edge_is_not_taken_for_the_largest_object():
    image = np.zeros((100, 120), np.uint8)
    image[0:20, :] = 200  # a bright band along the whole top edge: uneven background
    y, x = np.mgrid[0:100, 0:120]
    image[np.hypot(x - 60, y - 65) < 20] = 200
    (disc,) = extract_contours(image)
    assert disc.area == pytest.approx(np.pi * 20**2, rel=0.03)
    assert "a strip along most of an image edge" in extract_contours(image).notes[0]
    assert len(extract_contours(image, contours="all")) == 2
    # a speck is no reason to drop the band: it is kept, without a note
    speck = np.zeros((100, 120), np.uint8)
    speck[0:20, :] = 200
    speck[70:76, 60:66] = 200
    band = extract_contours(speck)
    assert band[0].area > 20 * 110 and not band.notes
    # an object cut by one edge over less than half of it stays the object
    half = np.zeros((100, 120), np.uint8)
    half[np.hypot(x, y - 50) < 30] = 200
    half[np.hypot(x - 90, y - 50) < 12] = 200
    (cut,) = extract_contours(half)
    assert cut.area > np.pi * 30**2 / 2 * 0.95 and not extract_contours(half).notes
