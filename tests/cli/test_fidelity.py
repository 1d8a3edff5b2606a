"""The command line on pictures: the fidelity tolerance, --min-width, one failing contour."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from abff_vtk import ImplicitBSpline
from abff_vtk.cli import main


def run(capsys, *argv):
    capsys.readouterr()
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def discs_with_neck(path, neck=1):
    y, x = np.mgrid[0:70, 0:150]
    mask = (np.hypot(x - 35, y - 35) < 24) | (np.hypot(x - 113, y - 35) < 24)
    mask |= (y >= 35) & (y < 35 + neck) & (x > 50) & (x < 100)
    cv2.imwrite(str(path), mask.astype(np.uint8) * 255)
    return path


def comb(path, gap=2, tooth=3):
    image = np.zeros((100, 140), np.uint8)
    image[10:90, 10:30] = 255
    for y in range(12, 88 - tooth, tooth + gap):
        image[y : y + tooth, 30:130] = 255
    cv2.imwrite(str(path), image)
    return path


def test_a_one_pixel_neck_is_cut_by_default_and_kept_with_min_width_0(tmp_path, capsys):
    png = discs_with_neck(tmp_path / "neck.png")
    (tmp_path / "a").mkdir()
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "a" / "x.json", "--all-contours",
                       "--json", "--png", tmp_path / "a" / "x.png")  # fmt: skip
    assert code == 0
    summaries = json.loads(out)
    assert len(summaries) == 2 and all(s["additional"] == 0 for s in summaries)
    # one picture per curve, and the overview of both under the name given
    assert sorted(p.name for p in (tmp_path / "a").glob("*.png")) == ["x.png", "x_0.png",
                                                                       "x_1.png"]  # fmt: skip
    overview = cv2.imread(str(tmp_path / "a" / "x.png"))
    single = cv2.imread(str(tmp_path / "a" / "x_0.png"))
    blue = (overview[..., 0] > 150) & (overview[..., 2] < 120)  # the branches' colour
    # both discs' curves are drawn: blue pixels in the left and the right half
    half = overview.shape[1] // 2
    assert blue[:, :half].sum() > 100 and blue[:, half:].sum() > 100
    assert overview.shape[1] > single.shape[1] * 0.9
    curve = ImplicitBSpline.load(summaries[0]["output"])
    assert curve.metadata["min_width_px"] == 1.0
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "b.json", "--json", "--min-width",
                       "0")  # fmt: skip
    assert code == 0
    one = json.loads(out)  # one contour traced: the neck is kept
    assert isinstance(one, dict) and one["additional"] == 0
    # and fitted, neck and all, within the tolerance; on grids up to 38 x 38 the
    # distance-field start alone cannot hold it and cuts it, in that contour's region
    assert one["expected"] == 1 and one["max"] <= 0.5 and one["certified"]
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "d.json", "--json", "--min-width",
                       "0", "--start", "distance", "--max-size", "38")  # fmt: skip
    cut = json.loads(out)
    assert cut["expected"] == 2 and any("px wide were" in n for n in cut["notes"])
    # --tolerance-px sets the width too: 2 x 0.25 px keeps the neck
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "c.json", "--json",
                       "--tolerance-px", "0.25", "--all-contours")  # fmt: skip
    assert code == 0 and isinstance(json.loads(out), dict)


def test_a_contour_the_grid_cannot_hold_is_simplified_and_says_so(tmp_path, capsys):
    png = comb(tmp_path / "comb.png")
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "x.json", "--max-size", "17",
                       "--json")  # fmt: skip
    assert code == 0
    summary = json.loads(out)
    assert summary["additional"] == 0 and summary["branches"] == summary["expected"]
    (note,) = [n for n in summary["notes"] if "px wide were" in n]
    assert "the tolerance 0.5 px allows 1 px" in note
    # the same picture traced and fitted as it is keeps additional branches
    code, out, _ = run(capsys, "fit", png, "-o", tmp_path / "y.json", "--max-size", "17",
                       "--size", "17", "--json", "--min-width", "0")  # fmt: skip
    assert code == 0


@pytest.mark.parametrize(
    "option, value", [("--tolerance-px", "-1"), ("--tolerance-px", "0"), ("--tolerance-px", "x"),
                      ("--tolerance-px", "nan"), ("--min-width", "-1"), ("--min-width", "100")],
)  # fmt: skip
def test_bad_tolerance_or_width_is_a_usage_error(tmp_path, capsys, option, value):
    png = discs_with_neck(tmp_path / "neck.png")
    with pytest.raises(SystemExit) as caught:
        main(["fit", str(png), "-o", str(tmp_path / "x.json"), option, value])
    assert caught.value.code == 2
    assert option in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_one_contour_that_fails_is_reported_and_the_others_are_written(tmp_path, capsys):
    image = np.zeros((120, 200), np.uint8)
    cv2.circle(image, (50, 60), 35, 255, -1)
    image[20:100, 120:130] = 255
    for k in range(5):
        image[20 + 16 * k : 28 + 16 * k, 130:190] = 255
    png = tmp_path / "two.png"
    cv2.imwrite(str(png), image)
    (tmp_path / "out").mkdir()
    # resampled to 7 points, the comb's outline crosses itself: it cannot be fitted
    code, out, err = run(capsys, "fit", png, "-o", tmp_path / "out" / "x.json", "--all-contours",
                         "--num-points", "7", "--json")  # fmt: skip
    assert code == 1
    summaries = json.loads(out)
    failed = [s for s in summaries if "error" in s]
    fitted = [s for s in summaries if "error" not in s]
    assert len(failed) == 1 and len(fitted) == 1
    assert "crosses itself" in failed[0]["error"] and failed[0]["output"] is None
    assert ImplicitBSpline.load(fitted[0]["output"]).order == 3
    assert f"{failed[0]['contour']} was not fitted" in err
    assert "1 of 2 contour(s) were not fitted" in err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        fitted[0]["output"].rsplit("/", 1)[-1]
    ]
