"""``abff-vtk fit --svg``: a plain SVG of the zero set, the picture's way up, never over an input.

The drawings are parsed with :mod:`xml.etree.ElementTree`; their coordinates are checked
against the geometry they must draw (a fork whose prongs point up in mathematical
coordinates, a hole at a known pixel of a picture).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest

from abff_vtk import InputError, load_shape
from abff_vtk.cli import main
from abff_vtk.interop import svg_text, write_svg

SVG = "{http://www.w3.org/2000/svg}"
ROOT = Path(__file__).resolve().parents[2]
FAST = ("--size", "13")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def paths(document: ET.Element) -> list[tuple[str, np.ndarray, bool]]:
    """``(class, (P, 2) vertices, closed)`` of every path of the drawing (M ... L ... [Z])."""
    out = []
    for path in document.iter(f"{SVG}path"):
        d = path.get("d")
        pairs = re.findall(r"(-?[\d.]+),(-?[\d.]+)", d)
        out.append((path.get("class"), np.array(pairs, dtype=float), d.endswith("Z")))
    return out


@pytest.fixture
def fork_csv(tmp_path):
    path = tmp_path / "fork.csv"
    np.savetxt(path, load_shape("fork").points, delimiter=",", header="x,y", comments="")
    return path


def test_fit_writes_a_valid_svg_and_says_so(tmp_path, fork_csv, capsys):
    out = tmp_path / "fork.svg"
    code, stdout, err = run(capsys, "fit", fork_csv, "-o", tmp_path / "fork.json", "--method",
                            "af", "--svg", out, "--size", "17")  # fmt: skip
    assert code == 0, err
    assert f"wrote {out}" in stdout.splitlines()
    document = ET.parse(out).getroot()
    assert document.tag == f"{SVG}svg"
    x0, y0, w, h = (float(v) for v in document.get("viewBox").split())
    drawn = paths(document)
    # AF grows an additional branch on the fork, drawn in its own class
    assert sorted(kind for kind, _, _ in drawn) == ["additional", "main"]
    (main_xy,) = [xy for kind, xy, _ in drawn if kind == "main"]
    (extra_xy,) = [xy for kind, xy, _ in drawn if kind == "additional"]
    points = load_shape("fork").points
    # mathematical coordinates (y up) are mirrored: Y = y0 + y1 - y, so the prongs (largest y)
    # are at the top of the drawing (smallest Y), as in the PNG
    mirrored = np.c_[points[:, 0], (2 * y0 + h) - points[:, 1]]
    nearest = np.min(np.linalg.norm(mirrored[:, None] - main_xy[None, ::7], axis=2), axis=0)
    assert np.max(nearest) < 0.02 * max(w, h)
    assert extra_xy[:, 1].mean() < main_xy[:, 1].mean()  # the additional branch above the fork
    low, high = np.array([x0, y0]) - 1e-6, np.array([x0 + w, y0 + h]) + 1e-6
    assert np.all((main_xy >= low) & (main_xy <= high))  # inside the frame


def test_svg_of_a_picture_lies_over_it(tmp_path, capsys):
    picture = np.zeros((120, 160), np.uint8)
    cv2.ellipse(picture, (80, 60), (60, 40), 0, 0, 360, 255, -1, cv2.LINE_AA)
    cv2.circle(picture, (110, 45), 15, 0, -1, cv2.LINE_AA)  # a hole right of centre, above it
    image = tmp_path / "ring.png"
    cv2.imwrite(str(image), picture)
    out = tmp_path / "ring.svg"
    code, stdout, err = run(capsys, "fit", image, "-o", tmp_path / "ring.json", "--one-curve",
                            "--svg", out, "--json")  # fmt: skip
    assert code == 0, err
    assert str(out) in json.loads(stdout)["outputs"]
    document = ET.parse(out).getroot()
    assert document.get("viewBox") == "-0.5 -0.5 160 120"  # the picture's extent, in pixels
    assert (document.get("width"), document.get("height")) == ("160", "120")
    loops = sorted(paths(document), key=lambda p: len(p[1]))
    hole = loops[0][1]
    # image coordinates are kept (SVG's y runs down too): the hole where it is in the picture
    assert np.allclose(hole.mean(axis=0), (110, 45), atol=0.5)
    assert all(closed for _, _, closed in loops)


@pytest.mark.parametrize("alias", ["hard link", "symbolic link"])
def test_svg_never_overwrites_an_input(tmp_path, fork_csv, capsys, alias):
    before = fork_csv.read_bytes()
    target = tmp_path / "fork.svg"  # the input under another name
    (os.link if alias == "hard link" else os.symlink)(fork_csv, target)
    code, _, err = run(capsys, "fit", fork_csv, "-o", tmp_path / "c.json", "--svg", target, *FAST)
    assert code == 1 and "Traceback" not in err
    assert "--svg" in err and "input" in err
    assert fork_csv.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["fork.csv", "fork.svg"]  # nothing written


def test_svg_names_are_checked_before_fitting(tmp_path, fork_csv, capsys):
    code, _, err = run(capsys, "fit", fork_csv, "-o", tmp_path / "c.json", "--svg",
                       tmp_path / "c.png", *FAST)  # fmt: skip
    assert code == 1 and ".svg" in err
    code, _, err = run(capsys, "fit", fork_csv, "-o", tmp_path / "c.svg", "--svg",
                       tmp_path / "c.svg", *FAST)  # fmt: skip
    assert code == 1 and "same file" in err
    assert sorted(os.listdir(tmp_path)) == ["fork.csv"]


def test_several_contours_get_numbered_drawings(tmp_path, capsys):
    picture = np.zeros((64, 128), np.uint8)
    for centre, radius in (((30, 32), 20), ((95, 32), 18)):
        cv2.circle(picture, centre, radius, 255, -1)
    image = tmp_path / "two.png"
    cv2.imwrite(str(image), picture)
    code, stdout, err = run(capsys, "fit", image, "-o", tmp_path / "t.json", "--all-contours",
                            "--svg", tmp_path / "t.svg", *FAST)  # fmt: skip
    assert code == 0, err
    for i in (0, 1):
        assert f"wrote {tmp_path / f't_{i}.svg'}" in stdout
        assert len(paths(ET.parse(tmp_path / f"t_{i}.svg").getroot())) == 1


def test_write_svg_checks_its_arguments(tmp_path):
    from abff_vtk import ImplicitBSpline

    circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3, size=(7, 7))
    with pytest.raises(InputError, match=".svg"):
        write_svg(circle, tmp_path / "c.png")
    with pytest.raises(InputError, match="ImplicitBSpline"):
        svg_text({"order": 3})
    text = svg_text(circle, title="a <circle> & more")
    assert "a &lt;circle&gt; &amp; more" in text
    ET.fromstring(text)


@pytest.mark.integration
def test_python_m_abff_vtk_runs_the_command_line(tmp_path, fork_csv):
    run_ = subprocess.run(
        [sys.executable, "-m", "abff_vtk", "fit", str(fork_csv), "-o", str(tmp_path / "c.json"),
         "--svg", str(tmp_path / "c.svg"), *FAST],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this tree's abff_vtk, wherever it runs
    )  # fmt: skip
    assert run_.returncode == 0, run_.stderr
    assert f"wrote {tmp_path / 'c.svg'}" in run_.stdout
    ET.parse(tmp_path / "c.svg")
