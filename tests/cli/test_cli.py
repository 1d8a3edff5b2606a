"""The abff-vtk command line, end to end, in a temporary folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from abff_vtk import AFOptions, ImplicitBSpline, fit, geometric_error, load_points, load_shape
from abff_vtk.cli import main

pytestmark = pytest.mark.integration  # every command end to end, in a temporary folder


def run(capsys, *argv):
    """Run the CLI in-process; return (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def shape_csv(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    path = folder / "cncv1.csv"
    assert main(["shape", "cncv1", "-o", str(path)]) == 0
    return path


def test_shape_writes_the_points(shape_csv):
    text = shape_csv.read_text(encoding="utf-8").splitlines()
    assert text[0].replace(" ", "") == "x,y"
    assert len(text) == 301
    expected = load_shape("cncv1").points
    np.testing.assert_allclose(load_points(shape_csv), expected, rtol=0, atol=1e-12)


def test_shape_lists_the_names(capsys):
    code, out, _ = run(capsys, "shape")
    assert code == 0
    for name in ("bigcycle", "cncv1", "xinzang", "leftcycle"):
        assert name in out


def test_fit_then_eval(shape_csv, tmp_path, capsys):
    curve_path = tmp_path / "curve.json"
    code, out, err = run(capsys, "fit", shape_csv, "-o", curve_path, "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["points"] == 300 and summary["branches"] == 1 and summary["additional"] == 0
    assert summary["size"] == [17, 17]
    curve = ImplicitBSpline.load(curve_path)
    assert curve.order == 3 and curve.shape == (17, 17)
    points = load_points(shape_csv)
    expected = geometric_error(curve, points)
    assert summary["G"] == pytest.approx(expected.G, rel=1e-9)
    # the same as the API with the same options
    api = fit(points)
    np.testing.assert_allclose(curve.coefficients, api.curve.coefficients, rtol=0, atol=1e-12)

    code, out, err = run(capsys, "eval", curve_path, shape_csv, "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["G"] == pytest.approx(expected.G, rel=1e-12)
    assert report["rms"] == pytest.approx(expected.rms, rel=1e-12)
    assert report["max"] == pytest.approx(expected.max, rel=1e-12)
    assert (report["branches"], report["expected"], report["additional"]) == (1, 1, 0)
    assert report["points"] == 300 and report["certified"] in (True, False)

    code, out, _ = run(capsys, "eval", curve_path, shape_csv)
    assert code == 0
    assert "G:" in out and "branches: 1" in out


def test_eval_reports_in_the_input_units(shape_csv, tmp_path, capsys):
    # the same shape in millimetres: G scales by the square of the factor
    mm = tmp_path / "mm.txt"
    pts = load_points(shape_csv) * 250.0 + [10.0, -3.0]
    mm.write_text("\n".join(f"{x!r} {y!r}" for x, y in pts.tolist()), encoding="utf-8")
    code, _, err = run(capsys, "fit", mm, "-o", tmp_path / "mm.json", "--method", "af")
    assert code == 0, err
    code, out, _ = run(capsys, "eval", tmp_path / "mm.json", mm, "--json")
    curve = ImplicitBSpline.load(tmp_path / "mm.json")
    assert json.loads(out)["G"] == pytest.approx(geometric_error(curve, pts).G, rel=1e-12)
    base = fit(load_points(shape_csv), method="af").report.error.G
    assert json.loads(out)["G"] == pytest.approx(base * 250.0**2, rel=1e-6)


def test_fit_af_order_and_weights(shape_csv, tmp_path, capsys):
    out_path = tmp_path / "af.json"
    code, _, err = run(capsys, "fit", shape_csv, "-o", out_path, "--method", "af", "--order", "4",
                       "--omega1", "1e-3", "--omega2", "1e-5")  # fmt: skip
    assert code == 0, err
    data = json.loads(out_path.read_text(encoding="utf-8"))
    assert data["order"] == 4
    api = fit(
        load_points(shape_csv), method="af", order=4, options=AFOptions(omega1=1e-3, omega2=1e-5)
    )
    np.testing.assert_array_equal(np.array(data["coefficients"]), api.curve.coefficients)


def test_fit_size_rows_by_columns(shape_csv, tmp_path, capsys):
    out_path = tmp_path / "rect.json"
    code, _, err = run(capsys, "fit", shape_csv, "-o", out_path, "--size", "17x21",
                       "--method", "dff")  # fmt: skip
    assert code == 0, err
    data = json.loads(out_path.read_text(encoding="utf-8"))
    assert len(data["coefficients"]) == 17  # rows: y
    assert all(len(row) == 21 for row in data["coefficients"])  # columns: x
    assert len(data["knots_x"]) == 21 + 3 and len(data["knots_y"]) == 17 + 3


def test_fit_npy_input(tmp_path, capsys):
    npy = tmp_path / "pts.npy"
    np.save(npy, load_shape("xinzang").points)
    code, out, err = run(capsys, "fit", npy, "-o", tmp_path / "c.json", "--method", "dff", "--json")
    assert code == 0, err
    assert json.loads(out)["points"] == 300


def test_demo_writes_a_curve_and_a_picture(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "demo", "-o", tmp_path / "demo")
    assert code == 0, err
    files = sorted(p.name for p in (tmp_path / "demo").iterdir())
    jsons = [f for f in files if f.endswith(".json")]
    pngs = [f for f in files if f.endswith(".png")]
    assert len(jsons) == 1 and len(pngs) == 1
    curve = ImplicitBSpline.load(tmp_path / "demo" / jsons[0])
    assert curve.shape == (17, 17)
    png = (tmp_path / "demo" / pngs[0]).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    assert "branches=1" in out


def test_missing_input_file(tmp_path, capsys):
    missing = tmp_path / "no_such_points.csv"
    code, out, err = run(capsys, "fit", missing, "-o", tmp_path / "c.json")
    assert code == 1
    assert "no_such_points.csv" in err
    assert "Traceback" not in err
    assert not (tmp_path / "c.json").exists()


def test_missing_curve_file(shape_csv, tmp_path, capsys):
    code, _, err = run(capsys, "eval", tmp_path / "absent.json", shape_csv)
    assert code == 1 and "absent.json" in err


def test_bad_points_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,0\n1,one\n", encoding="utf-8")
    code, _, err = run(capsys, "fit", bad, "-o", tmp_path / "c.json")
    assert code == 1 and "bad.csv" in err


def test_degenerate_points_file(tmp_path, capsys):
    line = tmp_path / "line.csv"
    line.write_text("x,y\n0,0\n1,1\n2,2\n3,3\n", encoding="utf-8")
    code, _, err = run(capsys, "fit", line, "-o", tmp_path / "c.json")
    assert code == 1 and "collinear" in err


def test_bad_size_option_is_a_usage_error_before_the_input_is_read(tmp_path, capsys):
    # exit status 2, as for --order 5, and said before the input is read: the input here
    # does not even exist, so an exit after reading it would say so instead
    missing = tmp_path / "not_read.png"
    for argv, words in ((["--size", "abc"], "size"), (["--order", "4", "--size", "3"], "too small"),
                        (["--strategy", "bogus"], "strategy"), (["--seed", "-1"], "seed")):  # fmt: skip
        with pytest.raises(SystemExit) as info:
            main(["fit", str(missing), "-o", str(tmp_path / "c.json"), *argv])
        err = capsys.readouterr().err
        assert info.value.code == 2 and words in err and "does not exist" not in err


def test_messages_spell_the_options_as_the_command_line_does(shape_csv, tmp_path, capsys):
    # the library says max_size and size='auto'; the command line's user typed --max-size
    with pytest.raises(SystemExit) as info:
        main(["fit", str(shape_csv), "-o", str(tmp_path / "c.json"), "--size", "auto",
              "--max-size", "3"])  # fmt: skip
    err = capsys.readouterr().err
    assert info.value.code == 2 and "--max-size must be at least 5" in err
    assert "max_size" not in err and "size='auto'" not in err and "--size auto" in err
    # a note of the fit, too: a grid too coarse for the shape
    vers1 = tmp_path / "vers1.csv"
    assert main(["shape", "vers1", "-o", str(vers1)]) == 0
    assert main(["fit", str(vers1), "-o", str(tmp_path / "d.json"), "--size", "5",
                 "--method", "dff"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "too coarse" in out and "(or use --size auto)" in out and "size='auto'" not in out


def test_argparse_rejects_order_5(shape_csv, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["fit", str(shape_csv), "-o", str(tmp_path / "c.json"), "--order", "5"])
    assert info.value.code == 2


@pytest.fixture(scope="module")
def star_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("star") / "star.csv"
    assert main(["shape", "star", "-o", str(path)]) == 0
    return path


def test_strict_exits_3_on_additional_branches(star_csv, tmp_path, capsys):
    out_path = tmp_path / "af.json"
    args = ["fit", star_csv, "-o", out_path, "--method", "af", "--omega2", "1e-9", "--json"]
    code, out, _ = run(capsys, *args)
    assert code == 0  # without --strict the fit is written and reported
    assert json.loads(out)["additional"] > 0
    code, out, _ = run(capsys, *args, "--strict")
    assert code == 3
    assert out_path.exists()
    code, _, _ = run(capsys, "eval", out_path, star_csv, "--strict")
    assert code == 3


def test_strict_exits_0_without_additional_branches(star_csv, tmp_path, capsys):
    code, out, err = run(capsys, "fit", star_csv, "-o", tmp_path / "ok.json", "--strict", "--json")
    assert code == 0, err
    assert json.loads(out)["additional"] == 0


def test_console_script_is_declared():
    text = (Path(__file__).resolve().parents[2] / "pyproject.toml").read_text(encoding="utf-8")
    assert 'abff-vtk = "abff_vtk.cli:main"' in text


def test_y_down_points_are_recorded_and_drawn_the_right_way_up(tmp_path, capsys):
    """An L whose bar is at small y: with --y-down the bar is drawn at the top."""
    import cv2

    corners = np.array([[0, 0], [30, 0], [30, 10], [10, 10], [10, 30], [0, 30]], float)
    ends = zip(corners, np.roll(corners, -1, 0), strict=True)
    edges = [np.linspace(a, b, 40, endpoint=False) for a, b in ends]
    path = tmp_path / "l.csv"
    np.savetxt(path, np.concatenate(edges), delimiter=",")
    rows = {}
    for flag in ([], ["--y-down"]):
        name = "down" if flag else "up"
        code = main(["fit", str(path), "-o", str(tmp_path / f"{name}.json"), "--size", "21",
                     "--png", str(tmp_path / f"{name}.png"), *flag])  # fmt: skip
        assert code == 0
        meta = json.loads((tmp_path / f"{name}.json").read_text()).get("metadata", {})
        assert (meta.get("y_axis") == "down (image rows)") == bool(flag)
        picture = cv2.imread(str(tmp_path / f"{name}.png")).astype(int)
        blue = (picture[:, :, 0] > 150) & (picture[:, :, 2] < 100)
        rows[name] = np.nonzero(blue)[0].mean() / picture.shape[0]
    capsys.readouterr()
    assert rows["down"] < 0.45 < 0.55 < rows["up"]
