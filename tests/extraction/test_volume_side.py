"""One level and one foreground side per volume, not per slice (issue 14)."""

import json

import numpy as np
import pytest

from abff_vtk import ImplicitBSpline
from abff_vtk.batch import run_batch
from abff_vtk.cli import main
from abff_vtk.errors import ExtractionError
from abff_vtk.extraction import extract_contours, extract_slice_contours
from abff_vtk.extraction.field import VOLUME_SIDE_SAMPLES, volume_side
from abff_vtk.io import Volume

#: the slice whose own border is mostly foreground
FRAMED = 10


def ball_volume() -> np.ndarray:
    """A bright ball in a dark volume; slice ``FRAMED`` also has a bright frame on its border.

    Decided from that slice alone, the frame makes the border foreground, so the side
    flips and the dark gap between frame and ball is traced instead of the ball.
    """
    z, y, x = np.mgrid[0:24, 0:48, 0:48]
    volume = np.where(np.hypot(np.hypot(x - 24, y - 24), (z - 12) * 2.0) < 14, 200, 20)
    volume = volume.astype(np.uint8)
    framed = volume[FRAMED]
    framed[:4, :] = framed[-4:, :] = framed[:, :4] = framed[:, -4:] = 200
    return volume


def test_a_slice_whose_border_is_foreground_takes_the_volume_side():
    volume = ball_volume()
    alone = extract_contours(volume[FRAMED])
    assert alone.foreground == "below"  # the slice's own border says: dark objects
    result = extract_slice_contours(Volume(volume), "z", FRAMED)
    assert result.foreground == "above" and result.border_of == "volume"
    assert result.foreground_from_border and result.level == pytest.approx(110.0)
    # the largest contour is the frame's inner edge or the ball: both bright objects
    areas = sorted(c.area for c in extract_slice_contours(Volume(volume), "z", FRAMED,
                                                          contours="all"))  # fmt: skip
    ball = np.pi * np.sqrt(14**2 - (2.0 * (FRAMED - 12)) ** 2) ** 2
    assert any(abs(a - ball) < 0.05 * ball for a in areas)


def test_every_slice_takes_the_same_side_and_level():
    volume = ball_volume()
    sides = {
        (r.foreground, r.level, r.border_of)
        for k in range(6, 19)  # the slices through the ball
        for r in [extract_slice_contours(Volume(volume), "z", k)]
    }
    assert sides == {("above", 110.0, "volume")}


def test_a_slice_of_background_only_has_no_contour_at_the_volume_level():
    rng = np.random.default_rng(5)
    volume = ball_volume().astype(float) + rng.normal(0.0, 3.0, (24, 48, 48))
    # slice 0 is background and noise: its own Otsu level would trace the noise
    assert len(extract_contours(volume[0], contours="all", min_area=0)) > 1
    with pytest.raises(ExtractionError, match="no pixel"):
        extract_slice_contours(Volume(volume), "z", 0)


def test_given_options_are_kept():
    volume = ball_volume()
    side = volume_side(volume, level=50.0)
    assert side.level == 50.0 and not side.invert and side.from_border
    side = volume_side(volume, invert=True)
    assert side.invert and not side.from_border
    result = extract_slice_contours(Volume(volume), "z", FRAMED, invert=False)
    assert result.foreground == "above" and not result.foreground_from_border
    labels = (ball_volume() > 100).astype(np.uint8) * 3
    labelled = extract_slice_contours(Volume(labels), "z", 12, label=3)
    assert labelled.border_of == "image" and len(labelled) == 1


def test_large_volumes_are_subsampled_and_bad_ones_refused():
    big = np.zeros((160, 200, 200), np.uint8)
    big[40:120, 50:150, 50:150] = 255
    assert big.size > VOLUME_SIDE_SAMPLES
    side = volume_side(big)
    assert side.level == 127.5 and not side.invert
    with pytest.raises(ExtractionError, match="constant"):
        volume_side(np.full((4, 5, 6), 7.0))
    with pytest.raises(Exception, match="NaN"):
        volume_side(np.full((4, 5, 6), np.nan))


def test_the_command_line_and_the_batch_take_the_volume_side(tmp_path, capsys):
    volume = ball_volume()
    np.save(tmp_path / "ball.npy", volume)
    code = main(["fit", str(tmp_path / "ball.npy"), "--slice", f"z:{FRAMED}", "-o",
                 str(tmp_path / "c.json"), "--json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0
    assert "foreground above the level 110 (the volume border is dark" in err + out
    summaries = json.loads(out)
    assert all(s["additional"] == 0 for s in summaries)
    for source in (str(tmp_path / "ball.npy"), volume):  # memory-mapped, and held
        outdir = tmp_path / ("npy" if isinstance(source, str) else "held")
        summary = run_batch([source], outdir, scheduler="serial", slices=f"z:{FRAMED}",
                            quiet=True)  # fmt: skip
        assert summary.rows and all(r.status == "done" for r in summary.rows)
        for row in summary.rows:
            assert (
                ImplicitBSpline.load(outdir / row.output).metadata["foreground"].startswith("above")
            )
