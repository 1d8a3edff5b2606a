"""Tests of abff_vtk.batch: planning, engines, outputs, failures, resume.

The engines are the real ones: a spawned process pool, a forked one (for the
worker-kill test, whose poisoned ``fit`` must reach the children), and a real
``dask.distributed.LocalCluster`` (in-process workers, and ``"local-dask"``
with two worker processes).  Most engine tests fit with ``method="dff"``
(milliseconds per item); the identity test uses the default ABFF fit, whose
calibration makes seeded random choices.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import pickle
import re
import struct
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import abff_vtk.batch.worker as batch_worker
from abff_vtk import ABFFOptions, ImplicitBSpline, InputError, fit, geometric_error
from abff_vtk.batch import (
    COLUMNS,
    SliceSelection,
    add_batch_arguments,
    main_batch,
    plan_batch,
    run_batch,
    sanitize_name,
)
from abff_vtk.extraction import contours_from_file, extract_slice_contours
from abff_vtk.io import Volume

FAST = {"method": "dff", "size": 9}
LEVEL = {"level": 0.0}
REAL_FIT = batch_worker.fit


def use_fit(monkeypatch, function) -> None:
    """Make the batch's workers fit with ``function``: points files through the worker's
    ``fit``, pictures through ``fit_picture_contour``'s (:mod:`abff_vtk.fitting.api`)."""
    import abff_vtk.fitting.api as fitting_api

    monkeypatch.setattr(batch_worker, "fit", function)
    monkeypatch.setattr(fitting_api, "fit", function)


# ------------------------------------------------------------------ inputs
def blob_volume(slices: int = 6, side: int = 32) -> np.ndarray:
    """Signed distance-like field whose z slices are three-lobed blobs of varying size."""
    z, y, x = np.mgrid[0:slices, 0:side, 0:side].astype(float)
    c = side / 2 - 0.3
    angle = np.arctan2(y - c, x - c)
    radius = 6 + 4 * np.sin(np.pi * (z + 1) / (slices + 1)) * (1 + 0.15 * np.cos(3 * angle + z / 3))
    return (radius - np.hypot(x - c, (y - c) * 1.2)).astype(np.float32)


def disc_image(path: Path, radius: float, centre=(20, 21), shape=(40, 42)) -> Path:
    image = np.zeros(shape, np.uint8)
    cv2.ellipse(image, centre, (int(radius), int(radius * 0.8)), 15, 0, 360, 255, -1, cv2.LINE_AA)
    assert cv2.imwrite(str(path), image)
    return path


def circle_csv(path: Path, n: int = 80) -> Path:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    np.savetxt(
        path, np.c_[5 + 2 * np.cos(t), -1 + np.sin(t)], delimiter=",", header="x,y", comments=""
    )
    return path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("inputs")
    np.save(folder / "ct.npy", blob_volume())
    disc_image(folder / "disc_a.png", 9)
    disc_image(folder / "disc_b.png", 12)
    circle_csv(folder / "ring.csv")
    return folder


def curve_files(outdir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(outdir.glob("*_c*.json"))}


def table_rows(outdir: Path) -> list[dict]:
    with open(outdir / "results.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


def without_time(rows):
    return [{k: v for k, v in r.items() if k != "time"} for r in rows]


# ------------------------------------------------------------ names, plans
def test_slice_selection_parsing():
    assert SliceSelection.parse("z").indices(5) == [0, 1, 2, 3, 4]
    assert SliceSelection.parse("Y:2:8:3").indices(100) == [2, 5]
    assert SliceSelection.parse("x:-1").indices(7) == [6]
    assert SliceSelection.parse("z:::-2").indices(5) == [4, 2, 0]
    assert SliceSelection.parse("z:3").indices(3) == []
    for bad in ("w", "z:a", "z:1:2:3:4", "z:0:5:0"):
        with pytest.raises(InputError):
            SliceSelection.parse(bad)


@settings(max_examples=30, deadline=None)
@given(st.text(max_size=200))
def test_sanitized_names_stay_in_their_folder(text):
    name = sanitize_name(text)
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", name), name
    assert ".." not in name and len(name) <= 80
    assert sanitize_name(text) == name


def test_long_names_stay_distinct():
    a, b = "x" * 300 + "a", "x" * 300 + "b"
    assert sanitize_name(a) != sanitize_name(b)
    assert max(len(sanitize_name(a)), len(sanitize_name(b))) <= 80


def test_outputs_stay_inside_outdir_and_do_not_collide(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    disc_image(one / "scan.png", 9)
    disc_image(two / "scan.png", 12)
    hostile = tmp_path / "..%2f..%2fetc passwd;$(rm -rf ~).png"
    disc_image(hostile, 10)
    out = tmp_path / "deep" / "out"
    summary = run_batch(
        [one / "scan.png", two / "scan.png", hostile], out, scheduler="serial", fit_options=FAST
    )
    assert summary.done == 3 and summary.failed == 0
    names = [r.output for r in summary.rows]
    assert len(set(names)) == 3
    root = os.path.realpath(out)
    for path in out.rglob("*"):
        assert os.path.dirname(os.path.realpath(path)) == root
    assert all(re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", n) for n in names)
    first, second = (ImplicitBSpline.load(out / n) for n in names[:2])
    assert first.domain != second.domain  # two different discs, two different files


def test_plan_kinds_and_order(inputs, tmp_path):
    (tmp_path / "notes.doc").write_text("not a picture")
    plan = plan_batch(
        [inputs, tmp_path / "notes.doc", tmp_path / "missing.png"], slices="z:1:4", outdir=tmp_path
    )
    kinds = [(u.kind, u.slice_label) for u in plan.units]
    assert kinds == [
        ("npy-volume", "z:1"),
        ("npy-volume", "z:2"),
        ("npy-volume", "z:3"),
        ("image", None),
        ("image", None),
        ("points", None),
        ("error", None),
        ("error", None),
    ]
    assert "not a supported input" in plan.units[6].error
    assert "does not exist" in plan.units[7].error


# --------------------------------------------------- identity of engines
IDENTITY_SOURCES = ("ct.npy", "disc_a.png", "ring.csv")
IDENTITY_OPTIONS = dict(
    slices="z:1:5", fit_options={"size": 9, "seed": 1}, extraction_options=LEVEL
)


@pytest.fixture(scope="module")
def serial_run(inputs, tmp_path_factory):
    """The identity inputs through the serial engine: the reference of the engine tests."""
    out = tmp_path_factory.mktemp("serial")
    sources = [inputs / name for name in IDENTITY_SOURCES]
    return run_batch(sources, out, scheduler="serial", **IDENTITY_OPTIONS), out


def check_same_as_serial(results, tmp_path, serial_run):
    """Every engine's run gives the serial run's curve files and table, byte for byte."""
    serial, serial_out = serial_run
    assert serial.done == 6 and serial.failed == 0, serial.failures
    reference = curve_files(serial_out)
    assert len(reference) == 6
    for name, summary in results.items():
        assert summary.done == 6 and summary.failed == 0, (name, summary.failures)
        assert curve_files(tmp_path / name) == reference, name
        assert without_time(table_rows(tmp_path / name)) == without_time(table_rows(serial_out))


@pytest.mark.slow
def test_results_identical_whatever_the_engine(inputs, tmp_path, serial_run):
    """Serial, pool x1 and pool x2: the same bytes (the Dask engines: the test below)."""
    sources = [inputs / name for name in IDENTITY_SOURCES]
    runs = {"pool1": dict(workers=1), "pool2": dict(workers=2, chunk_size=1)}
    results = {
        name: run_batch(sources, tmp_path / name, **kw, **IDENTITY_OPTIONS)
        for name, kw in runs.items()
    }
    check_same_as_serial(results, tmp_path, serial_run)
    assert "2 workers" in results["pool2"].engine

    # Oracle: the same slice fitted directly gives the same coefficients and G.
    contour = extract_slice_contours(Volume(np.load(inputs / "ct.npy")), "z", 3, level=0.0)[0]
    direct = fit(contour.points, size=9, options=ABFFOptions(seed=1))
    stored = ImplicitBSpline.load(tmp_path / "pool2" / "ct_z0003_c00.json")
    assert np.array_equal(stored.coefficients, direct.curve.coefficients)
    row = next(r for r in results["pool2"].rows if r.slice == "z:3")
    assert row.G == direct.report.error.G and row.points == len(contour.points)


@pytest.mark.dask
@pytest.mark.slow
def test_results_identical_on_dask(inputs, tmp_path, serial_run, distributed):
    """Dask in-process x2 (a Client passed in) and 'local-dask' x2: the serial run's bytes."""
    sources = [inputs / name for name in IDENTITY_SOURCES]
    results = {
        "local-dask": run_batch(sources, tmp_path / "local-dask", scheduler="local-dask",
                                workers=2, chunk_size=2, **IDENTITY_OPTIONS),
    }  # fmt: skip
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            results["dask-client"] = run_batch(
                sources, tmp_path / "dask-client", scheduler=client, chunk_size=1,
                **IDENTITY_OPTIONS,
            )  # fmt: skip
            assert client.status == "running"  # a Client passed in is left open
    check_same_as_serial(results, tmp_path, serial_run)
    assert "Dask LocalCluster" in results["local-dask"].engine


# ---------------------------------------------------------------- tables
def test_results_table_matches_the_curves(inputs, tmp_path):
    summary = run_batch(
        [inputs],
        tmp_path,
        scheduler="serial",
        slices="z:0:2",
        fit_options=FAST,
        extraction_options=LEVEL,
    )
    with open(tmp_path / "results.csv", newline="", encoding="utf-8") as fh:
        csv_rows = list(csv.DictReader(fh))
    jsonl = table_rows(tmp_path)
    assert tuple(csv_rows[0]) == COLUMNS and tuple(jsonl[0]) == COLUMNS
    assert [r["source"] for r in jsonl] == [str(inputs / "ct.npy")] * 2 + [
        str(inputs / "disc_a.png"),
        str(inputs / "disc_b.png"),
        str(inputs / "ring.csv"),
    ]
    assert len(csv_rows) == len(jsonl) == summary.done == 5
    for row, crow in zip(jsonl, csv_rows, strict=True):
        curve = ImplicitBSpline.load(tmp_path / row["output"])
        if row["slice"]:
            points = extract_slice_contours(
                Volume(np.load(inputs / "ct.npy")), "z", int(row["slice"][2:]), level=0.0
            )[0].points
        elif row["source"].endswith(".png"):
            points = contours_from_file(row["source"], level=0.0)[0].points
        else:
            points = np.loadtxt(row["source"], delimiter=",", skiprows=1)
        assert row["points"] == len(points)
        assert row["G"] == pytest.approx(geometric_error(curve, points).G, rel=1e-9)
        assert float(crow["G"]) == row["G"]  # CSV keeps every bit
        assert row["status"] == "done" and row["branches"] >= 1
        assert row["additional_branches"] == row["branches"] - 1
    assert summary.throughput > 0 and summary.exit_code == 0
    umask = os.umask(0o022)
    os.umask(umask)
    for path in tmp_path.iterdir():  # ordinary files, not private temporaries
        assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert "5 done, 0 failed, 0 skipped" in str(summary)


# --------------------------------------------------------------- failures
def png_header_only(path: Path, width: int, height: int) -> Path:
    def chunk(kind, data):
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))
    return path


@pytest.mark.slow  # a process pool of its own
def test_failures_are_recorded_and_the_batch_goes_on(inputs, tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "garbage.png").write_bytes(os.urandom(300))
    cv2.imwrite(str(bad / "empty.png"), np.zeros((20, 20), np.uint8))
    t = np.linspace(0, 2 * np.pi, 1_000_000, endpoint=False)
    np.save(bad / "million.npy", np.c_[np.cos(t), np.sin(t)])
    png_header_only(bad / "huge.png", 10_000, 10_000)
    np.save(bad / "pickled.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    np.save(bad / "damaged.npy", blob_volume())
    data = (bad / "damaged.npy").read_bytes()
    (bad / "damaged.npy").write_bytes(data.replace(b"(6, 32, 32)", b"(6, 32, 32 "))
    sources = [
        bad / "garbage.png",
        inputs / "disc_a.png",
        bad / "empty.png",
        bad / "million.npy",
        bad / "huge.png",
        bad / "pickled.npy",
        bad / "damaged.npy",
        tmp_path / "nope.png",
    ]
    summary = run_batch(sources, tmp_path / "out", workers=2, fit_options=FAST)
    status = {Path(r.source).name: (r.status, r.error or "") for r in summary.rows}
    assert status["disc_a.png"] == ("done", "")
    assert status["garbage.png"][0] == "failed" and "not an image" in status["garbage.png"][1]
    assert "constant" in status["empty.png"][1]
    assert "max_points=100,000" in status["million.npy"][1]
    assert "max_pixels" in status["huge.png"][1] and "10000 x 10000" in status["huge.png"][1]
    assert "npy" in status["pickled.npy"][1]
    assert "does not exist" in status["nope.png"][1]
    assert "cannot read" in status["damaged.npy"][1]
    assert summary.failed == 7 and summary.done == 1 and summary.exit_code == 1
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "disc_a_c00.json",
        "results.csv",
        "results.jsonl",
    ]


def test_no_code_runs_when_loading(tmp_path):
    marker = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (Path.write_text, (marker, "code ran"))

    with open(tmp_path / "evil.npy", "wb") as fh:
        np.lib.format.write_array(fh, np.array([Exploit(), 1], dtype=object), allow_pickle=True)
    (tmp_path / "evil.csv").write_bytes(pickle.dumps(Exploit()))
    summary = run_batch(
        [tmp_path / "evil.npy", tmp_path / "evil.csv"], tmp_path / "out", scheduler="serial"
    )
    assert summary.failed == 2
    assert not marker.exists()


def poisoned_exit(points, **options):
    if "poison" in options["metadata"]["source"]:
        os._exit(13)
    return REAL_FIT(points, **options)


def poisoned_raise(points, **options):
    if "poison" in options["metadata"]["source"]:
        raise RuntimeError("simulated bug inside a worker")
    return REAL_FIT(points, **options)


def poison_folder(folder: Path) -> Path:
    folder.mkdir()
    for i in range(8):
        disc_image(folder / (f"img{i}_poison.png" if i == 5 else f"img{i}.png"), 6 + i)
    return folder


@pytest.mark.slow  # a process pool of its own
def test_worker_killed_mid_batch_then_resume(tmp_path, monkeypatch):
    """A worker dies (os._exit) on one input: the batch finishes, records it, resume fixes it."""
    folder = poison_folder(tmp_path / "in")
    out = tmp_path / "out"
    use_fit(monkeypatch, poisoned_exit)  # reaches the children through fork
    summary = run_batch([folder], out, workers=2, chunk_size=2, mp_context="fork", fit_options=FAST)
    failed = summary.failures
    assert [Path(r.source).name for r in failed] == ["img5_poison.png"]
    assert "worker process died" in failed[0].error
    assert summary.done == 7 and summary.restarts >= 1 and summary.retried >= 2
    assert summary.exit_code == 1
    table = table_rows(out)
    assert [r["status"] for r in table].count("failed") == 1 and len(table) == 8
    assert not list(out.glob(".*.tmp"))

    use_fit(monkeypatch, REAL_FIT)
    again = run_batch([folder], out, workers=2, resume=True, fit_options=FAST)
    assert (again.done, again.skipped, again.failed) == (1, 7, 0)
    assert [r.source for r in again.rows if r.status == "done"] == [str(folder / "img5_poison.png")]
    assert again.exit_code == 0
    assert {r["status"] for r in table_rows(out)} == {"done", "skipped"}
    for row in table_rows(out):
        ImplicitBSpline.load(out / row["output"])


@pytest.mark.dask
def test_raise_inside_a_dask_worker_then_resume(tmp_path, monkeypatch, distributed):
    folder = poison_folder(tmp_path / "in")
    out = tmp_path / "out"
    use_fit(monkeypatch, poisoned_raise)  # in-process workers share the module
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        summary = run_batch([folder], out, scheduler=address, chunk_size=3, fit_options=FAST)
        assert [(Path(r.source).name, r.error) for r in summary.failures] == [
            ("img5_poison.png", "RuntimeError: simulated bug inside a worker"),
        ]
        assert summary.done == 7 and "tcp://" in summary.engine
        use_fit(monkeypatch, REAL_FIT)
        again = run_batch([folder], out, scheduler=address, resume=True, fit_options=FAST)
    assert (again.done, again.skipped, again.failed) == (1, 7, 0)


@pytest.mark.dask
def test_unreachable_scheduler_is_refused_up_front(tmp_path, distributed):
    with pytest.raises(InputError, match="cannot connect"):
        run_batch([tmp_path], tmp_path / "out", scheduler="tcp://127.0.0.1:9")


def test_bad_scheduler_and_options_are_refused_up_front(tmp_path):
    with pytest.raises(InputError, match="scheduler must be"):
        run_batch([tmp_path], tmp_path / "out", scheduler="cluster-please")
    with pytest.raises(InputError, match="unknown fit option"):
        run_batch([tmp_path], tmp_path / "out", fit_options={"sizes": 3})


def test_fit_options_as_objects_or_one_by_one(inputs, tmp_path):
    """fit's own keywords (option objects) and the command line's one-by-one values give the
    same fits; mixing both ways for one setting is refused; the fingerprint is unchanged."""
    from abff_vtk import AFOptions, AutoSize
    from abff_vtk.batch.options import _check_fit_options, _fingerprint

    source = [inputs / "ring.csv"]
    flat = run_batch(source, tmp_path / "flat", scheduler="serial",
                     fit_options={"method": "af", "size": 9, "omega2": 1e-8})  # fmt: skip
    objects = run_batch(source, tmp_path / "objects", scheduler="serial",
                        fit_options={"method": "af", "size": 9,
                                     "options": AFOptions(omega2=1e-8)})  # fmt: skip
    assert flat.done == objects.done == 1
    assert [r.G for r in flat.rows] == [r.G for r in objects.rows]
    for bad in ({"options": ABFFOptions(), "seed": 2}, {"size": AutoSize(), "max_size": 9}):
        with pytest.raises(InputError, match="not both"):
            run_batch(source, tmp_path / "bad", scheduler="serial", fit_options=bad)
    with pytest.raises(InputError, match="ABFFOptions"):
        run_batch(source, tmp_path / "bad", scheduler="serial",
                  fit_options={"method": "dff", "options": ABFFOptions()})  # fmt: skip
    # the fingerprints of the options one by one are those of the previous versions, so
    # --resume keeps their outputs (values computed before the option objects existed)
    known = {
        "872a0df2ed18c72c": {"size": 9, "seed": 1},
        "e56512abdf3ecaec": {"size": " auto", "max_size": 13, "method": "af"},
        "2a628cff10541d41": {"strategy": "paper", "tolerance": 1e-3},
        "0fb4366c14d1ad9d": {},
    }
    for fingerprint, options in known.items():
        given, arguments = _check_fit_options(options)
        assert _fingerprint(given, {"level": 0.0}) == fingerprint, options
        assert set(arguments) == {"method", "order", "size", "options", "margin", "measure",
                                  "check_outline"}  # fmt: skip


# ------------------------------------------------------- picture defaults
def comb(gap: int = 2, tooth: int = 3) -> np.ndarray:
    """A spine 20 pixels wide with teeth ``tooth`` thick, ``gap`` apart: no grid up to
    39 x 39 holds the gaps, so the contour is simplified further there (the gaps bridged)."""
    image = np.zeros((100, 140), np.uint8)
    image[10:90, 10:30] = 255
    for y in range(12, 88 - tooth, tooth + gap):
        image[y : y + tooth, 30:130] = 255
    return image


def dumbbell(neck: int) -> np.ndarray:
    """Two discs of radius 22 joined by a bar ``neck`` pixels thick."""
    y, x = np.mgrid[0:64, 0:150]
    mask = (np.hypot(x - 32, y - 32) < 22) | (np.hypot(x - 118, y - 32) < 22)
    mask |= (y >= 32) & (y < 32 + neck) & (x > 50) & (x < 100)
    return mask.astype(np.uint8) * 255


def cli_curves(folder: Path, source: Path, *options) -> list[ImplicitBSpline]:
    """The curves ``abff-vtk fit SOURCE`` writes (one per contour)."""
    from abff_vtk.cli import main

    folder.mkdir()
    assert main(["fit", str(source), "-o", str(folder / "c.json"), *options]) == 0
    return [ImplicitBSpline.load(p) for p in sorted(folder.glob("c*.json"))]


@pytest.fixture(scope="module")
def pictures(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pictures")
    for name, array in (("comb", comb()), ("neck1", dumbbell(1)), ("neck3", dumbbell(3))):
        assert cv2.imwrite(str(folder / f"{name}.png"), array)
    circle_csv(folder / "ring.csv")
    return folder


def test_pictures_are_fitted_as_the_command_line_fits_them(pictures, tmp_path, capsys):
    """Each contour of a picture: the picture's size search and, when its fit keeps an
    additional branch, the further simplification; points files: fit's defaults."""
    # grids up to 39 x 39 (4 pixels per knot), where the two-pixel gaps cannot be held
    sources = [pictures / n for n in ("comb.png", "neck1.png", "neck3.png")]
    summary = run_batch(sources, tmp_path / "out", scheduler="serial", quiet=True,
                        extraction_options={"contours": "all"},
                        fit_options={"max_size": 39})  # fmt: skip
    points = run_batch([pictures / "ring.csv"], tmp_path / "pts", scheduler="serial", quiet=True)
    assert summary.done == 4 and summary.failed == 0, summary.failures
    assert points.done == 1 and points.failed == 0, points.failures
    rows = {(Path(r.source).stem, r.contour): r for r in (*summary.rows, *points.rows)}
    # the one-pixel bar is removed before tracing (min width twice 0.5 px): two discs
    assert sorted(rows) == [("comb", 0), ("neck1", 0), ("neck1", 1), ("neck3", 0), ("ring", 0)]
    assert all(r.additional_branches == 0 and r.branches >= 1 for r in rows.values())
    folder = {key: "pts" if key[0] == "ring" else "out" for key in rows}
    curves = {k: ImplicitBSpline.load(tmp_path / folder[k] / r.output) for k, r in rows.items()}
    for name in ("comb", "neck1", "neck3"):
        expected = cli_curves(
            tmp_path / name, pictures / f"{name}.png", "--all-contours", "--max-size", "39"
        )
        assert len(expected) == sum(key[0] == name for key in rows)
        for k, curve in enumerate(expected):
            assert np.array_equal(curves[name, k].coefficients, curve.coefficients), (name, k)
            assert np.array_equal(curves[name, k].knots_x, curve.knots_x), (name, k)
    assert curves["neck3", 0].coefficients.shape != (17, 17)  # searched
    # the comb: its gaps bridged beyond the tolerance's width, said in the record
    record = curves["comb", 0].metadata["batch"]
    assert record["additional_branches"] == 0 and record["tolerance_px"] == 0.5
    assert record["min_width_px"] > 1.0 and record["outlines"] >= 1
    (note,) = [n for n in record["notes"] if "px wide were" in n]
    assert "so that the curve has no additional branch" in note
    assert f"{record['min_width_px']:g} px wide" in note
    assert rows["comb", 0].points == record["points"]
    # plain contours are fitted as traced, and say so
    assert curves["neck3", 0].metadata["batch"]["min_width_px"] == 1.0
    assert not any("px wide were" in n for n in curves["neck3", 0].metadata["batch"]["notes"])
    # the points file: fit's defaults, a 17 x 17 grid, and the record of before
    ring = curves["ring", 0]
    assert ring.coefficients.shape == (17, 17) and "notes" not in ring.metadata["batch"]
    reference = fit(np.loadtxt(pictures / "ring.csv", delimiter=",", skiprows=1))
    assert np.array_equal(ring.coefficients, reference.curve.coefficients)


def test_a_volume_slice_gets_the_picture_defaults_too(inputs, tmp_path, capsys):
    summary = run_batch([inputs / "ct.npy"], tmp_path / "out", scheduler="serial",
                        slices="z:2", extraction_options=LEVEL)  # fmt: skip
    assert summary.done == 1, summary.failures
    curve = ImplicitBSpline.load(tmp_path / "out" / summary.rows[0].output)
    (expected,) = cli_curves(tmp_path / "cli", inputs / "ct.npy", "--slice", "z:2", "--level", "0")
    assert np.array_equal(curve.coefficients, expected.coefficients)
    assert curve.metadata["batch"]["tolerance_px"] == 0.5


def test_size_options_given_replace_the_picture_defaults(pictures, tmp_path):
    source = [pictures / "neck3.png"]
    sizes = {}
    for name, options in (
        ("default", {}),
        ("fixed", {"size": 19}),
        ("capped", {"max_size": 17}),
        ("from", {"min_size": 25}),
        ("coarse", {"tolerance_px": 2.0}),
    ):
        summary = run_batch(source, tmp_path / name, scheduler="serial", fit_options=options)
        assert summary.done == 1 and summary.rows[0].additional_branches == 0, summary.failures
        curve = ImplicitBSpline.load(tmp_path / name / summary.rows[0].output)
        sizes[name] = curve.coefficients.shape
    # the picture's size search: beyond 17 x 17, within its cap for this contour
    from abff_vtk.extraction import contours_from_file
    from abff_vtk.fitting.sizing import pixel_max_size

    cap = pixel_max_size([contours_from_file(source[0])[0].points])
    assert sizes["default"] != (17, 17) and max(sizes["default"]) <= cap
    assert sizes["fixed"] == (19, 19)
    assert sizes["capped"] == (17, 17)
    assert min(sizes["from"]) >= 25
    assert sizes["coarse"] == (17, 17)  # an RMS of 1 px is met at once


def test_tolerance_px_is_checked_and_sets_the_min_width(tmp_path):
    with pytest.raises(InputError, match="fidelity tolerance"):
        run_batch([tmp_path], tmp_path / "out", fit_options={"tolerance_px": -1})
    parser = argparse.ArgumentParser(prog="abff-vtk batch")
    add_batch_arguments(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["in", "-o", "out", "--tolerance-px", "-1"])
    from abff_vtk.batch import batch_options

    options = batch_options(parser.parse_args(["in", "-o", "out", "--tolerance-px", "0.4"]))
    assert options["fit_options"] == {"tolerance_px": 0.4}
    assert options["extraction_options"]["min_width"] == 0.8
    options = batch_options(parser.parse_args(["in", "-o", "o", "--tolerance-px", "0.4",
                                               "--min-width", "3"]))  # fmt: skip
    assert options["extraction_options"]["min_width"] == 3.0
    assert (
        batch_options(parser.parse_args(["in", "-o", "o"]))["extraction_options"]["min_width"]
        == 1.0
    )


def test_resume_recomputes_pictures_when_the_tolerance_changes(pictures, tmp_path):
    from abff_vtk.batch.options import _check_fit_options, _fingerprint

    sources = [pictures / "neck3.png", pictures / "ring.csv"]
    out = tmp_path / "out"
    first = run_batch(sources, out, scheduler="serial")
    assert first.done == 2
    again = run_batch(sources, out, scheduler="serial", resume=True)
    assert (again.done, again.skipped) == (0, 2)
    same = run_batch(sources, out, scheduler="serial", resume=True,
                     fit_options={"tolerance_px": 0.5})  # the default, given  # fmt: skip
    assert (same.done, same.skipped) == (0, 2)
    finer = run_batch(sources, out, scheduler="serial", resume=True,
                      fit_options={"tolerance_px": 0.3})  # fmt: skip
    status = {Path(r.source).name: r.status for r in finer.rows}
    assert status == {"neck3.png": "done", "ring.csv": "skipped"}  # points do not depend on it
    picture = ImplicitBSpline.load(out / "neck3_c00.json")
    assert picture.metadata["batch"]["tolerance_px"] == 0.3
    assert picture.metadata["min_width_px"] == 0.6  # twice the tolerance, as --tolerance-px
    # a picture's curve made with the options' fingerprint of before (a 17 x 17 default) is
    # not kept: its fingerprint is the one points files still have
    old = _fingerprint(_check_fit_options({})[0], {})
    assert ImplicitBSpline.load(out / "ring_c00.json").metadata["batch"]["options"] == old
    data = json.loads((out / "neck3_c00.json").read_text())
    data["metadata"]["batch"]["options"] = old
    (out / "neck3_c00.json").write_text(json.dumps(data))
    stale = run_batch(sources, out, scheduler="serial", resume=True)
    assert {Path(r.source).name: r.status for r in stale.rows} == {
        "neck3.png": "done", "ring.csv": "skipped",
    }  # fmt: skip


# ------------------------------------------------------------------ resume
def test_resume_keeps_valid_outputs_and_recomputes_the_rest(inputs, tmp_path):
    options = dict(scheduler="serial", slices="z:0:3", fit_options=FAST, extraction_options=LEVEL)
    first = run_batch([inputs / "ct.npy", inputs / "disc_b.png"], tmp_path, **options)
    assert first.done == 4
    before = curve_files(tmp_path)
    (tmp_path / "ct_z0001_c00.json").write_text(before["ct_z0001_c00.json"].decode()[:200])
    (tmp_path / "disc_b_c00.json").unlink()
    (tmp_path / ".ct_z0002_c00.json.abc123_x.tmp").write_text("half a file")
    again = run_batch([inputs / "ct.npy", inputs / "disc_b.png"], tmp_path, resume=True, **options)
    status = {(Path(r.source).name, r.slice): r.status for r in again.rows}
    assert status == {
        ("ct.npy", "z:0"): "skipped",
        ("ct.npy", "z:1"): "done",
        ("ct.npy", "z:2"): "skipped",
        ("disc_b.png", None): "done",
    }
    assert curve_files(tmp_path) == before  # recomputed bit for bit
    assert not list(tmp_path.glob(".*.tmp"))
    skipped = next(r for r in again.rows if r.status == "skipped")
    original = next(r for r in first.rows if r.item == skipped.item)
    assert (skipped.G, skipped.points, skipped.branches) == (
        original.G,
        original.points,
        original.branches,
    )

    # Other fit options: the old curves are not theirs, so everything is recomputed.
    other = dict(options, fit_options={"method": "dff", "size": 11})
    changed = run_batch([inputs / "ct.npy", inputs / "disc_b.png"], tmp_path, resume=True, **other)
    assert (changed.done, changed.skipped) == (4, 0)


def test_resume_recomputes_items_whose_input_changed(inputs, tmp_path):
    image = tmp_path / "part.png"
    disc_image(image, 9)
    options = dict(scheduler="serial", fit_options=FAST)
    first = run_batch([image], tmp_path / "out", **options)
    assert run_batch([image], tmp_path / "out", resume=True, **options).skipped == 1
    disc_image(image, 13)
    os.utime(image, ns=(1, 1))
    again = run_batch([image], tmp_path / "out", resume=True, **options)
    assert (again.done, again.skipped) == (1, 0)
    assert again.rows[0].points > first.rows[0].points


def test_interrupt_leaves_only_complete_files(inputs, tmp_path, monkeypatch):
    calls = []

    def interrupted_fit(points, **options):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return REAL_FIT(points, **options)

    use_fit(monkeypatch, interrupted_fit)
    options = dict(scheduler="serial", slices="z", fit_options=FAST, extraction_options=LEVEL)
    with pytest.raises(KeyboardInterrupt):
        run_batch([inputs / "ct.npy"], tmp_path, **options)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["ct_z0000_c00.json", "ct_z0001_c00.json", "results.csv", "results.jsonl"]
    for name in files[:2]:
        ImplicitBSpline.load(tmp_path / name)
    assert [r["slice"] for r in table_rows(tmp_path)] == ["z:0", "z:1"]
    use_fit(monkeypatch, REAL_FIT)
    done = run_batch([inputs / "ct.npy"], tmp_path, resume=True, **options)
    assert (done.done, done.skipped, done.failed) == (4, 2, 0)


# ------------------------------------------------------ progress and CLI
class FakeTerminal:
    def __init__(self):
        self.text = []

    def isatty(self):
        return True

    def write(self, text):
        self.text.append(text)

    def flush(self):
        pass


def test_progress_bar_only_on_a_terminal(inputs, tmp_path, monkeypatch, capsys):
    options = dict(scheduler="serial", fit_options=FAST)
    run_batch([inputs / "disc_a.png"], tmp_path / "a", **options)
    assert capsys.readouterr().err == ""  # pytest's stderr is not a terminal
    terminal = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    run_batch([inputs / "disc_a.png"], tmp_path / "b", **options)
    assert "abff-vtk batch" in "".join(terminal.text) and "1/1" in "".join(terminal.text)
    terminal.text.clear()
    run_batch([inputs / "disc_a.png"], tmp_path / "c", quiet=True, **options)
    assert terminal.text == []


@pytest.mark.integration
def test_command_line_exit_status(inputs, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="abff-vtk batch")
    add_batch_arguments(parser)
    common = ["--scheduler", "serial", "--method", "dff", "--size", "9", "--level", "0"]
    args = parser.parse_args(
        [str(inputs / "ct.npy"), "-o", str(tmp_path / "ok"), "--slices", "z:0:6:3", *common]
    )
    assert main_batch(args) == 0
    out = capsys.readouterr().out
    assert "2 done, 0 failed, 0 skipped" in out and "fits/s" in out
    assert len(table_rows(tmp_path / "ok")) == 2
    args = parser.parse_args(
        [
            str(inputs / "ct.npy"),
            str(tmp_path / "missing.png"),
            "-o",
            str(tmp_path / "bad"),
            "--slices",
            "z:0",
            "--quiet",
            *common,
        ]
    )
    assert main_batch(args) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and "missing.png" in captured.err
    args = parser.parse_args([str(inputs), "-o", str(tmp_path / "x"), "--scheduler", "nowhere"])
    assert main_batch(args) == 2
    with pytest.raises(SystemExit):
        parser.parse_args([str(inputs), "-o", "x", "--slices", "q:1"])


def test_file_hashes_do_not_depend_on_chunking(inputs, tmp_path):
    options = dict(scheduler="serial", slices="z", fit_options=FAST, extraction_options=LEVEL)
    digests = []
    for size in (1, 4):
        run_batch([inputs / "ct.npy"], tmp_path / str(size), chunk_size=size, **options)
        digests.append(hashlib.sha1(b"".join(curve_files(tmp_path / str(size)).values())).digest())
    assert digests[0] == digests[1]


def test_optional_png_and_vtk_outputs_beside_each_curve(tmp_path):
    from abff_vtk.batch import run_batch
    from abff_vtk.shapes import load_shape

    src = tmp_path / "circle.csv"
    np.savetxt(src, load_shape("circle").points, delimiter=",", header="x,y", comments="")
    out = tmp_path / "out"
    summary = run_batch([str(src)], out, scheduler="serial", quiet=True,
                        outputs=("png", "vti", "vtp"))  # fmt: skip
    assert summary.done == 1 and summary.failed == 0
    curve_file = out / summary.rows[0].output
    for suffix in (".png", ".vti", ".vtp"):
        extra = curve_file.with_suffix(suffix)
        assert extra.exists() and extra.stat().st_size > 0
    import cv2

    picture = cv2.imread(str(curve_file.with_suffix(".png")))
    assert picture is not None and (picture < 200).any()  # the curve is drawn
    import pyvista as pv

    from abff_vtk.interop import curve_from_field_data

    field = pv.read(str(curve_file.with_suffix(".vti")))
    assert curve_from_field_data(field).shape == (17, 17)
