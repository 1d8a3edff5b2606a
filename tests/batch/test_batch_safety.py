"""Batch outputs destroy nothing, and nothing hangs (issue 12: section 2's batch part,
section 4's Dask part, empty slices, exit statuses).

Real files in temporary folders, real process pools, real ``kill -9``, real TCP
listeners and real ``distributed.LocalCluster`` s.  A full or read-only disk is a
real tmpfs where the tests may mount one (root), and a simulated ``ENOSPC`` (a
write that fails inside :func:`abff_vtk.files.atomic_path`) everywhere.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import abff_vtk.batch.outputs as batch_outputs
import abff_vtk.batch.worker as batch_worker
from abff_vtk import ImplicitBSpline, InputError
from abff_vtk.batch import (
    LOCK_NAME,
    BatchOptionError,
    BatchStopped,
    add_batch_arguments,
    main_batch,
    plan_batch,
    run_batch,
)
from abff_vtk.errors import OutputFileError
from abff_vtk.shapes import load_shape

FAST = {"method": "dff", "size": 9}
LEVEL = {"level": 0.0}
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
CLI_FAST = ("--method", "dff", "--size", "9")


# ------------------------------------------------------------------ inputs
def ball_volume(slices: int = 3, side: int = 32, empty: tuple[int, ...] = ()) -> np.ndarray:
    """Discs of slowly varying radius; the slices in ``empty`` are all -1 (nothing above 0)."""
    z, y, x = np.mgrid[0:slices, 0:side, 0:side].astype(float)
    c = side / 2 - 0.3
    volume = (8 + 0.3 * z) - np.hypot(x - c, (y - c) * 1.1)
    for number, index in enumerate(empty):  # constant, or below the level everywhere
        volume[index] = -1.0 - number * (x[index] + y[index])
    return volume.astype(np.float32)


def disc_image(path: Path, radius: float = 10, shape=(40, 42)) -> Path:
    image = np.zeros(shape, np.uint8)
    cv2.ellipse(image, (20, 21), (int(radius), int(radius * 0.8)), 15, 0, 360, 255, -1)
    assert cv2.imwrite(str(path), image)
    return path


def points_csv(path: Path, shape: str = "circle") -> Path:
    np.savetxt(path, load_shape(shape).points, delimiter=",", header="x,y", comments="")
    return path


def table_rows(outdir: Path) -> list[dict]:
    with open(outdir / "results.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


def curve_names(outdir: Path) -> list[str]:
    return sorted(p.name for p in outdir.glob("*_c*.json"))


def temporaries(outdir: Path) -> list[str]:
    return sorted(p.name for p in outdir.iterdir() if p.name.startswith(".") and ".tmp" in p.name)


def assert_table_matches_files(outdir: Path, exact: bool = True) -> list[dict]:
    """Every row that claims a curve has it (complete, its own); with ``exact``, no curve
    is unlisted either (without: the table may be an older run's, that lists fewer)."""
    rows = table_rows(outdir)
    listed = set()
    for row in rows:
        if row["status"] in ("done", "skipped") and row["contour"] is not None:
            curve = ImplicitBSpline.load(outdir / row["output"])
            record = curve.metadata["batch"]
            assert (record["source"], record["slice"], record["contour"]) == (
                row["source"],
                row["slice"],
                row["contour"],
            )
            listed.add(row["output"])
        elif row["output"]:
            assert (outdir / row["output"]).exists()
            listed.add(row["output"])
    if exact:
        assert set(curve_names(outdir)) == listed
    else:
        assert set(curve_names(outdir)) >= listed
        for name in curve_names(outdir):
            ImplicitBSpline.load(outdir / name)  # complete files only
    assert temporaries(outdir) == []
    return rows


def cli(*argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="abff-vtk batch")
    add_batch_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main_batch(cli(*argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def cli_subprocess(*argv, timeout=300, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "abff_vtk.cli", "batch", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,
    )


def remount(folder: Path, options: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{options}", str(folder)], check=True, timeout=30)


# ------------------------------------------------- 1. names unique per item
def test_a_slice_and_an_image_named_like_it_write_different_files(tmp_path):
    """scan.npy slice 1 and scan_z0001.png: 4 items, 4 files, and --resume keeps all 4."""
    np.save(tmp_path / "scan.npy", ball_volume(3))
    disc_image(tmp_path / "scan_z0001.png", 12)
    sources = [tmp_path / "scan.npy", tmp_path / "scan_z0001.png"]
    options = dict(scheduler="serial", fit_options=FAST, extraction_options=LEVEL)
    out = tmp_path / "out"
    first = run_batch(sources, out, **options)
    assert (first.done, first.failed) == (4, 0)
    outputs = [r.output for r in first.rows]
    assert len(set(outputs)) == 4 and len(curve_names(out)) == 4
    assert_table_matches_files(out)
    before = {name: (out / name).read_bytes() for name in curve_names(out)}
    for _ in range(2):  # no flip-flop: every run keeps every item
        again = run_batch(sources, out, resume=True, **options)
        assert (again.done, again.skipped, again.failed) == (0, 4, 0)
        assert [r.output for r in again.rows] == outputs
        assert {name: (out / name).read_bytes() for name in curve_names(out)} == before
    # The names do not depend on the order of the inputs
    swapped = plan_batch(sources[::-1])
    assert {(u.source, u.slice_label): u.name for u in swapped.units} == {
        (u.source, u.slice_label): u.name for u in plan_batch(sources).units
    }


def test_an_input_file_named_like_an_array_input(tmp_path):
    disc_image(tmp_path / "array0.png")
    plan = plan_batch([np.zeros((8, 8)), tmp_path / "array0.png"])
    assert plan.units[0].name != plan.units[1].name


STEMS = ["scan", "scan_z0001", "Scan", "scan_npy", "scan-1", "a"]
SUFFIXES = [".png", ".PNG", ".csv", ".npy"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(st.sampled_from(["a", "b"]), st.sampled_from(STEMS), st.sampled_from(SUFFIXES)),
        min_size=1,
        max_size=7,
        unique=True,
    ),
    st.randoms(use_true_random=False),
)
def test_output_names_are_injective_over_the_whole_plan(files, random):
    """Whatever the file names, no two items share an output (ignoring case), and the
    names depend only on the set of inputs."""
    with tempfile.TemporaryDirectory() as folder:
        paths = []
        for sub, stem, suffix in files:
            path = Path(folder, sub, stem + suffix)
            path.parent.mkdir(exist_ok=True)
            if suffix == ".npy":
                np.save(path, np.zeros((3, 4, 4), np.float32))  # a 3-slice volume
            else:
                path.write_bytes(b"x")
            paths.append(str(path))
        plan = plan_batch(paths)
        outputs = [u.output_name(k).casefold() for u in plan.units for k in range(12)]
        assert len(outputs) == len(set(outputs))
        shuffled = paths[:]
        random.shuffle(shuffled)
        again = plan_batch(shuffled)
        assert {(u.source, u.slice_label): u.name for u in again.units} == {
            (u.source, u.slice_label): u.name for u in plan.units
        }


# ---------------------------------------- 2. no output replaces an input
@pytest.mark.parametrize("table", ["results.csv", "results.jsonl"])
def test_an_input_that_is_the_results_table_is_refused(tmp_path, table, capsys):
    out = tmp_path / "out"
    out.mkdir()
    source = points_csv(out / table)  # a points file that happens to be named like the table
    content = source.read_bytes()
    with pytest.raises(OutputFileError, match="results table .* is the input file"):
        run_batch([source], out, scheduler="serial", fit_options=FAST)
    assert source.read_bytes() == content
    assert sorted(p.name for p in out.iterdir()) == [table]  # nothing else, no lock left
    code, _, err = run_cli(capsys, source, "-o", out, "--scheduler", "serial", *CLI_FAST)
    assert code == 1 and "is the input file" in err and "Traceback" not in err
    assert source.read_bytes() == content


def test_a_hard_link_to_an_input_is_not_overwritten(tmp_path):
    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    out.mkdir()
    os.link(source, out / "results.jsonl")
    content = source.read_bytes()
    with pytest.raises(OutputFileError, match="is the input file"):
        run_batch([source], out, scheduler="serial", fit_options=FAST)
    assert source.read_bytes() == content


def test_an_extra_output_that_is_an_input_is_refused(tmp_path):
    """``a/disc.png`` with --png writes ``disc_c00.png``: here that is the other input."""
    (tmp_path / "a").mkdir()
    out = tmp_path / "out"
    out.mkdir()
    first = disc_image(tmp_path / "a" / "disc.png", 9)
    second = disc_image(out / "disc_c00.png", 12)
    content = second.read_bytes()
    options = dict(scheduler="serial", fit_options=FAST)
    with pytest.raises(OutputFileError, match="--png output .*disc_c00.png.* is the input file"):
        run_batch([first, second], out, outputs=("png",), **options)
    assert second.read_bytes() == content
    assert sorted(p.name for p in out.iterdir()) == ["disc_c00.png"]
    summary = run_batch([first, second], out, **options)  # no --png: no clash
    assert summary.done == 2 and second.read_bytes() == content


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_in_place_of_a_curve_file_is_refused_before_work(tmp_path):
    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "ring_c00.json")
    with pytest.raises(OutputFileError, match="FIFO"):
        run_batch([source], out, scheduler="serial", fit_options=FAST)
    assert (out / "ring_c00.json").is_fifo()
    assert not (out / "results.csv").exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_input_is_a_failed_row_and_nothing_blocks(tmp_path):
    os.mkfifo(tmp_path / "scan.npy")
    good = points_csv(tmp_path / "ring.csv")
    summary = run_batch([tmp_path / "scan.npy", good], tmp_path / "out", scheduler="serial",
                        fit_options=FAST)  # fmt: skip
    assert [r.status for r in summary.rows] == ["failed", "done"]
    assert "FIFO" in summary.rows[0].error


# ------------------------------------------------------------- 3. the lock
def test_a_second_batch_into_a_locked_outdir_is_refused(tmp_path, capsys):
    import fcntl

    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    out.mkdir()
    with open(out / LOCK_NAME, "w") as holder:  # another batch holds the lock
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        holder.write("4242\n")
        holder.flush()
        with pytest.raises(OutputFileError, match=r"is in use by another batch \(pid 4242\)"):
            run_batch([source], out, scheduler="serial", fit_options=FAST)
        code, _, err = run_cli(capsys, source, "-o", out, "--scheduler", "serial", *CLI_FAST)
        assert code == 1 and "in use by another batch (pid 4242)" in err
        assert not (out / "results.csv").exists()
    summary = run_batch([source], out, scheduler="serial", fit_options=FAST)  # released
    assert summary.done == 1
    assert not (out / LOCK_NAME).exists()  # the batch removes its lock file


def test_the_lock_is_released_when_the_batch_fails_to_start(tmp_path):
    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    with pytest.raises(InputError, match="cannot connect"):
        run_batch([source], out, scheduler="tcp://127.0.0.1:9", fit_options=FAST)
    assert not (out / LOCK_NAME).exists()
    assert run_batch([source], out, scheduler="serial", fit_options=FAST).done == 1


@pytest.mark.slow
@pytest.mark.integration
def test_two_batches_into_one_outdir_lose_no_row(tmp_path):
    """While another process holds OUTDIR's lock, a batch is refused; after, it runs.

    The holder is a real second process taking the batch's own lock, so the test does
    not depend on how long a batch takes (a real first batch can end before a second
    one has started).
    """
    np.save(tmp_path / "long.npy", ball_volume(30, 48))
    other = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from abff_vtk.batch.outputs import _OutdirLock\n"
         f"lock = _OutdirLock({str(out)!r}, 'out'); lock.acquire()\n"
         "print('locked', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "locked"
        second = cli_subprocess(other, "-o", out, "--scheduler", "serial", *CLI_FAST)
        assert second.returncode == 1, second.stderr
        assert f"is in use by another batch (pid {holder.pid})" in second.stderr
        assert "Traceback" not in second.stderr
        assert not list(out.glob("*.json")) and not (out / "results.csv").exists()
    finally:
        holder.stdin.close()
        assert holder.wait(timeout=60) == 0
    first = subprocess.run(
        [sys.executable, "-m", "abff_vtk.cli", "batch", str(tmp_path / "long.npy"), "-o",
         str(out), "--scheduler", "serial", "--level", "0", "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert first.returncode == 0, first.stderr
    rows = assert_table_matches_files(out)
    assert [r["status"] for r in rows] == ["done"] * 30
    assert not (out / LOCK_NAME).exists()


# ------------------------------------------- 4. resume with new extra outputs
def test_resume_writes_the_extra_outputs_added_on_the_rerun(tmp_path):
    np.save(tmp_path / "scan.npy", ball_volume(3))
    source = points_csv(tmp_path / "ring.csv")
    sources = [tmp_path / "scan.npy", source]
    options = dict(scheduler="serial", fit_options=FAST, extraction_options=LEVEL)
    out = tmp_path / "out"
    assert run_batch(sources, out, **options).done == 4
    assert not list(out.glob("*.png"))
    again = run_batch(sources, out, resume=True, outputs=("png", "vtp"), **options)
    assert (again.done, again.skipped, again.failed) == (0, 4, 0)
    for row in again.rows:
        curve = out / row.output
        for suffix in (".png", ".vtp"):
            extra = curve.with_suffix(suffix)
            assert extra.stat().st_size > 0 and extra.stat().st_mtime_ns >= curve.stat().st_mtime_ns
        assert cv2.imread(str(curve.with_suffix(".png"))) is not None
    # One picture lost, one curve recomputed since its picture: only those two are redrawn
    first, second = (out / r.output for r in again.rows[:2])
    first.with_suffix(".png").unlink()
    stale = second.with_suffix(".png")
    os.utime(stale, ns=(1, 1))
    kept = {p.name: p.stat().st_mtime_ns for p in out.glob("*.png")}
    third = run_batch(sources, out, resume=True, outputs=("png",), **options)
    assert third.skipped == 4
    assert first.with_suffix(".png").exists()
    assert stale.stat().st_mtime_ns > 1
    unchanged = {n: t for n, t in kept.items() if n != stale.name}
    assert {n: (out / n).stat().st_mtime_ns for n in unchanged} == unchanged


# --------------------------------------------- 5. full or read-only OUTDIR
class FullDisk:
    """``open`` for abff_vtk.batch.outputs' writes: the ``fail_at``-th curve file hits ENOSPC."""

    def __init__(self, fail_at: int, kinds=(".json",)) -> None:
        self.fail_at, self.kinds, self.count = fail_at, kinds, 0

    def __call__(self, file, mode="r", *args, **kwargs):
        name = os.path.basename(os.fspath(file))
        if "w" in mode and ".tmp" in name and "_c" in name and name.endswith(self.kinds):
            self.count += 1
            if self.count >= self.fail_at:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), os.fspath(file))
        return open(file, mode, *args, **kwargs)


def test_a_disk_that_fills_up_stops_the_batch_and_keeps_a_true_table(tmp_path, monkeypatch):
    np.save(tmp_path / "scan.npy", ball_volume(6))
    options = dict(scheduler="serial", fit_options=FAST, extraction_options=LEVEL)
    out = tmp_path / "out"
    monkeypatch.setattr(batch_outputs, "open", FullDisk(4), raising=False)
    with pytest.raises(BatchStopped, match="disk is full") as caught:
        run_batch([tmp_path / "scan.npy"], out, **options)
    message = str(caught.value)
    assert "--resume" in message and "listed in" in message
    summary = caught.value.summary  # results are accepted as they come: any 4 of the 6
    assert sorted(r.status for r in summary.rows) == ["done", "done", "done", "failed"]
    (failed,) = summary.failures
    assert "disk is full" in failed.error and failed.output is None
    rows = assert_table_matches_files(out)  # the table says what exists, nothing more
    assert sorted(r["status"] for r in rows) == ["done", "done", "done", "failed"]
    assert len(curve_names(out)) == 3 and not (out / LOCK_NAME).exists()

    monkeypatch.undo()
    done = run_batch([tmp_path / "scan.npy"], out, resume=True, **options)
    assert (done.done, done.skipped, done.failed) == (3, 3, 0)
    assert len(assert_table_matches_files(out)) == 6


def test_a_full_disk_on_an_extra_output_keeps_the_curve_and_says_so(tmp_path, monkeypatch):
    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    import abff_vtk.interop.picture as picture

    def full_picture(filename, image):
        raise OutputFileError(f"cannot write {os.fspath(filename)!r}: the disk is full")

    monkeypatch.setattr(picture, "write_picture", full_picture)
    with pytest.raises(BatchStopped, match="disk is full") as caught:
        run_batch([source], out, scheduler="serial", fit_options=FAST, outputs=("png",))
    (row,) = caught.value.summary.rows
    assert row.status == "failed" and "--png" in row.error and row.output == "ring_c00.json"
    assert_table_matches_files(out)
    monkeypatch.undo()
    again = run_batch([source], out, scheduler="serial", fit_options=FAST, outputs=("png",),
                      resume=True)  # fmt: skip
    assert again.skipped == 1 and (out / "ring_c00.png").exists()


def test_a_full_disk_in_the_cli_is_exit_status_1_with_the_summary(tmp_path, monkeypatch, capsys):
    np.save(tmp_path / "scan.npy", ball_volume(4))
    monkeypatch.setattr(batch_outputs, "open", FullDisk(2), raising=False)
    code, out, err = run_cli(capsys, tmp_path / "scan.npy", "-o", tmp_path / "out", "--scheduler",
                             "serial", "--level", "0", *CLI_FAST)  # fmt: skip
    assert code == 1
    assert err.startswith("abff-vtk batch: error: the batch stopped") and "disk is full" in err
    assert "1 done, 1 failed" in out and "Traceback" not in err


@pytest.mark.slow
def test_a_real_full_disk_then_more_room_then_read_only(tmp_path, tmpfs):
    """A tmpfs: a first small batch writes its table; a second fills the disk part-way
    and stops; with more room ``--resume`` finishes; read-only, nothing changes."""
    out = tmpfs("1300k")  # more than the 1 MiB free that a batch needs to start
    np.save(tmp_path / "scan.npy", ball_volume(40))
    common = ("--scheduler", "serial", "--level", "0", *CLI_FAST)
    first = cli_subprocess(tmp_path / "scan.npy", "-o", out, "--slices", "z:0:2", *common)
    assert first.returncode == 0, first.stderr
    full = cli_subprocess(tmp_path / "scan.npy", "-o", out, "--png", *common)
    assert full.returncode == 1, full.stderr
    assert "abff-vtk batch: error: the batch stopped" in full.stderr
    assert "full" in full.stderr and "Traceback" not in full.stderr
    # the new table (when it still fitted), or the first one, intact: true either way
    rows = assert_table_matches_files(out, exact="could not be written" not in full.stderr)
    assert {r["status"] for r in rows} <= {"done", "failed"}

    remount(out, "size=64m")
    resumed = cli_subprocess(tmp_path / "scan.npy", "-o", out, "--png", "--resume", *common)
    assert resumed.returncode == 0, resumed.stderr
    rows = assert_table_matches_files(out)
    assert len(rows) == 40 and {r["status"] for r in rows} <= {"done", "skipped"}
    assert all((out / r["output"]).with_suffix(".png").exists() for r in rows)

    table = (out / "results.csv").read_bytes()
    remount(out, "ro")
    refused = cli_subprocess(tmp_path / "scan.npy", "-o", out, "--resume", *common)
    assert refused.returncode == 1
    assert "read-only" in refused.stderr or "not writable" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert (out / "results.csv").read_bytes() == table  # the summary already written is kept


def test_a_disk_too_full_to_start_is_refused_before_work(tmp_path, tmpfs, capsys):
    out = tmpfs("512k")
    source = points_csv(tmp_path / "ring.csv")
    code, _, err = run_cli(capsys, source, "-o", out, "--scheduler", "serial", *CLI_FAST)
    assert code == 1 and "full" in err
    assert list(out.iterdir()) == []


@pytest.mark.skipif(IS_ROOT, reason="root ignores folder permissions")
def test_a_read_only_outdir_is_refused_and_its_table_kept(tmp_path, capsys):
    source = points_csv(tmp_path / "ring.csv")
    out = tmp_path / "out"
    assert run_batch([source], out, scheduler="serial", fit_options=FAST).done == 1
    table = (out / "results.csv").read_bytes()
    out.chmod(0o555)
    try:
        code, _, err = run_cli(capsys, source, "-o", out, "--scheduler", "serial", *CLI_FAST)
        assert code == 1 and "not writable" in err
        assert (out / "results.csv").read_bytes() == table
    finally:
        out.chmod(0o755)


def test_an_outdir_that_is_a_file_is_exit_status_1(tmp_path, capsys):
    source = points_csv(tmp_path / "ring.csv")
    (tmp_path / "out").write_text("a file")
    with pytest.raises(OutputFileError, match="is a file"):
        run_batch([source], tmp_path / "out", scheduler="serial")
    code, _, err = run_cli(capsys, source, "-o", tmp_path / "out", "--scheduler", "serial")
    assert code == 1 and "is a file" in err


# ------------------------------------------- 6. workers die with the batch
def _descendants(pid: int) -> list:
    psutil = pytest.importorskip("psutil")
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(processes) -> list:
    import psutil

    alive = []
    for process in processes:
        try:
            if process.is_running() and process.status() != psutil.STATUS_ZOMBIE:
                alive.append(process)
        except psutil.NoSuchProcess:
            pass
    return alive


@pytest.mark.slow
@pytest.mark.integration
def test_workers_exit_when_the_batch_is_killed(tmp_path):
    """``kill -9`` of the batch: its pool workers (and their helpers) are gone within seconds."""
    np.save(tmp_path / "long.npy", ball_volume(200, 48))
    parent = subprocess.Popen(
        [sys.executable, "-m", "abff_vtk.cli", "batch", str(tmp_path / "long.npy"), "-o",
         str(tmp_path / "out"), "--workers", "2", "--level", "0", "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,  # no pipe a worker could hold
    )  # fmt: skip
    children = []
    try:
        deadline = time.monotonic() + 120
        while True:  # wait until both workers are fitting
            assert parent.poll() is None, "the batch ended early"
            assert time.monotonic() < deadline, "the workers did not start"
            children = _descendants(parent.pid)
            try:
                workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
                if len(workers) == 2 and all(w.cpu_times().user > 1.5 for w in workers):
                    break
            except Exception:  # noqa: BLE001 - a process that went away: look again
                pass
            time.sleep(0.2)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=30)
        deadline = time.monotonic() + 5
        while _alive(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _alive(children) == [], "processes outlived the batch"
    finally:
        if parent.poll() is None:
            parent.kill()
        for child in _alive(children):  # never leave one behind, even when the test fails
            child.kill()


class Exited(Exception):
    pass


def test_the_worker_watchdog_exits_when_reparented(monkeypatch):
    """The portable half (no prctl): the watchdog exits the worker once its parent changes."""
    exits = []
    ppids = iter([100, 100, 1])

    def fake_exit(code):
        exits.append(code)
        raise Exited

    monkeypatch.setattr(batch_worker.os, "getppid", lambda: next(ppids))
    monkeypatch.setattr(batch_worker.os, "_exit", fake_exit)
    monkeypatch.setattr(batch_worker, "_WATCH_INTERVAL", 0.01)
    with pytest.raises(Exited):
        batch_worker._watch_parent(100)
    assert exits == [1]


# ----------------------------------------------------- 7. empty slices
def test_empty_slices_are_skipped_not_failed(tmp_path, capsys):
    np.save(tmp_path / "scan.npy", ball_volume(5, empty=(0, 4)))
    summary = run_batch([tmp_path / "scan.npy"], tmp_path / "out", scheduler="serial",
                        fit_options=FAST, extraction_options=LEVEL)  # fmt: skip
    status = {r.slice: (r.status, r.error) for r in summary.rows}
    assert [status[f"z:{i}"][0] for i in range(5)] == ["skipped", "done", "done", "done", "skipped"]
    assert status["z:0"][1].startswith("no contour: ") and "constant" in status["z:0"][1]
    assert status["z:4"][1].startswith("no contour: ") and "above the level" in status["z:4"][1]
    assert (summary.done, summary.failed, summary.skipped, summary.empty) == (3, 0, 2, 2)
    assert summary.exit_code == 0 and "(2 with no contour)" in str(summary)
    rows = assert_table_matches_files(tmp_path / "out")
    assert [r["output"] for r in rows if r["status"] == "skipped"] == [None, None]
    code, out, _ = run_cli(capsys, tmp_path / "scan.npy", "-o", tmp_path / "cli", "--scheduler",
                           "serial", "--level", "0", *CLI_FAST)  # fmt: skip
    assert code == 0 and "3 done, 0 failed, 2 skipped (2 with no contour)" in out
    again = run_batch([tmp_path / "scan.npy"], tmp_path / "out", scheduler="serial", resume=True,
                      fit_options=FAST, extraction_options=LEVEL)  # fmt: skip
    assert (again.done, again.skipped, again.failed) == (0, 5, 0)


def test_what_counts_as_an_empty_slice():
    zeros, ramp = np.zeros((8, 8)), np.arange(64.0).reshape(8, 8)
    assert batch_worker._empty_slice(zeros, {})  # constant: nothing to threshold
    assert batch_worker._empty_slice(ramp, {"level": 63.0})  # nothing above the level
    assert not batch_worker._empty_slice(ramp, {"level": -1.0})  # everything above: a failure
    assert batch_worker._empty_slice(ramp, {"level": 0.0, "invert": True})  # nothing below
    assert batch_worker._empty_slice(ramp, {"label": 100})
    assert not batch_worker._empty_slice(ramp, {"label": 5})
    assert not batch_worker._empty_slice(np.full((8, 8), np.nan), {"level": 0.0})


def test_an_empty_image_is_still_a_failure(tmp_path):
    """Only volume slices are skipped: an image with nothing in it is a wrong input."""
    cv2.imwrite(str(tmp_path / "black.png"), np.zeros((20, 20), np.uint8))
    summary = run_batch([tmp_path / "black.png"], tmp_path / "out", scheduler="serial")
    assert summary.rows[0].status == "failed" and summary.exit_code == 1


# ------------------------------------------------------------ 8. Dask
@pytest.fixture
def silent_listener():
    """A TCP listener on 127.0.0.1 that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join(5)
    for connection in held:
        connection.close()
    server.close()


@pytest.fixture
def talking_listener():
    """A TCP listener that answers every connection with an SSH banner, then closes it."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    stop = threading.Event()

    def serve():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                connection = server.accept()[0]
            except OSError:
                continue
            connection.sendall(b"SSH-2.0-OpenSSH_9.2\r\n")
            time.sleep(0.1)
            connection.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join(5)
    server.close()


@pytest.mark.dask
def test_a_listener_that_never_answers_is_an_error_not_a_hang(tmp_path, silent_listener, capsys,
                                                              distributed):  # fmt: skip
    source = points_csv(tmp_path / "ring.csv")
    started = time.monotonic()
    with pytest.raises(InputError, match="did not answer as a Dask scheduler within 2 s"):
        run_batch([source], tmp_path / "out", scheduler=silent_listener, dask_timeout=2)
    assert time.monotonic() - started < 15
    started = time.monotonic()
    code, _, err = run_cli(capsys, source, "-o", tmp_path / "out", "--scheduler",
                           silent_listener, "--dask-timeout", "1")  # fmt: skip
    assert code == 1 and "did not answer as a Dask scheduler" in err and "Traceback" not in err
    assert time.monotonic() - started < 15
    assert not (tmp_path / "out" / "results.csv").exists()
    assert not (tmp_path / "out" / LOCK_NAME).exists()


@pytest.mark.dask
def test_a_listener_that_speaks_another_protocol_is_an_error(tmp_path, talking_listener,
                                                             distributed):  # fmt: skip
    source = points_csv(tmp_path / "ring.csv")
    started = time.monotonic()
    with pytest.raises(InputError, match="does not answer as a Dask scheduler"):
        run_batch([source], tmp_path / "out", scheduler=talking_listener, dask_timeout=5)
    assert time.monotonic() - started < 15


@pytest.mark.dask
def test_tls_without_certificates_is_a_clear_usage_error(tmp_path, silent_listener, capsys,
                                                         distributed):  # fmt: skip
    source = points_csv(tmp_path / "ring.csv")
    address = silent_listener.replace("tcp://", "tls://")
    with pytest.raises(BatchOptionError, match="TLS, which needs certificates"):
        run_batch([source], tmp_path / "out", scheduler=address)
    code, _, err = run_cli(capsys, source, "-o", tmp_path / "out", "--scheduler", address)
    assert code == 2 and "TLS" in err and "Traceback" not in err


@pytest.mark.dask
def test_a_scheduler_without_workers_is_a_bounded_wait(tmp_path, distributed):
    source = points_csv(tmp_path / "ring.csv")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                  dashboard_address=None) as cluster:  # fmt: skip
        started = time.monotonic()
        with pytest.raises(InputError, match="has no workers: none joined within 2 s"):
            run_batch([source], tmp_path / "out", scheduler=cluster.scheduler_address,
                      dask_timeout=2)  # fmt: skip
        assert time.monotonic() - started < 15
        with distributed.Client(cluster) as client:
            with pytest.raises(InputError, match="has no workers"):
                run_batch([source], tmp_path / "out", scheduler=client, dask_timeout=1)
            assert client.status == "running"  # a Client passed in is left open
    assert not (tmp_path / "out" / LOCK_NAME).exists()


@pytest.mark.dask
def test_a_working_cluster_and_a_worker_address(tmp_path, distributed):
    source = points_csv(tmp_path / "ring.csv")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp://", dashboard_address=None) as cluster:  # fmt: skip
        summary = run_batch([source], tmp_path / "out", scheduler=cluster.scheduler_address,
                            fit_options=FAST, dask_timeout=5)  # fmt: skip
        assert summary.done == 1 and "Dask cluster tcp://" in summary.engine
        worker = next(iter(cluster.scheduler_info["workers"]))
        with pytest.raises(InputError, match="is a Dask worker, not a scheduler"):
            run_batch([source], tmp_path / "other", scheduler=worker, dask_timeout=5)


@pytest.mark.parametrize(
    "address", ["ucx://head:8786", "tcp://:8786", "tcp://head:port", "tcp://head:8786/x"]
)
def test_malformed_scheduler_addresses_are_usage_errors(tmp_path, address, capsys):
    with pytest.raises(BatchOptionError, match="address must be"):
        run_batch([tmp_path], tmp_path / "out", scheduler=address)
    code, _, err = run_cli(capsys, tmp_path, "-o", tmp_path / "out", "--scheduler", address)
    assert code == 2 and "address must be" in err
    assert not (tmp_path / "out").exists()  # refused before anything is created


# ------------------------------------------------------- 9. exit statuses
def test_exit_statuses(tmp_path, capsys):
    good = points_csv(tmp_path / "ring.csv")
    branchy = points_csv(tmp_path / "vers1.csv", "vers1")  # DFF 5 x 5: an additional branch
    (tmp_path / "garbage.png").write_bytes(b"not a picture")
    serial = ("--scheduler", "serial", "--method", "dff")

    code, out, err = run_cli(capsys, good, "-o", tmp_path / "ok", *serial, "--size", "9")
    assert code == 0 and "1 done, 0 failed" in out

    # a failed item: exit 1, its row says why, the others ran
    code, out, err = run_cli(capsys, tmp_path / "garbage.png", good, "-o", tmp_path / "bad",
                             *serial, "--size", "9")  # fmt: skip
    assert code == 1 and "1 done, 1 failed" in out and "garbage.png" in err
    rows = table_rows(tmp_path / "bad")
    assert [r["status"] for r in rows] == ["failed", "done"] and rows[0]["error"]

    # --strict: 3 when a curve has additional branches, 0 without --strict
    code, _, _ = run_cli(capsys, branchy, "-o", tmp_path / "b1", *serial, "--size", "5")
    assert code == 0
    code, _, err = run_cli(capsys, branchy, "-o", tmp_path / "b2", *serial, "--size", "5",
                           "--strict")  # fmt: skip
    assert code == 3 and "additional branches" in err
    # ... and a failure wins over --strict, as in `fit`
    code, _, _ = run_cli(capsys, branchy, tmp_path / "garbage.png", "-o", tmp_path / "b3",
                         *serial, "--size", "5", "--strict")  # fmt: skip
    assert code == 1

    # usage errors: 2 (argparse's own, and what only the batch can check)
    code, _, err = run_cli(capsys, good, "-o", tmp_path / "u", "--scheduler", "nowhere")
    assert code == 2 and "scheduler must be" in err
    with pytest.raises(SystemExit) as exited:
        cli(good, "-o", tmp_path / "u", "--workers", "0")
    assert exited.value.code == 2
    with pytest.raises(SystemExit) as exited:
        cli(good, "-o", tmp_path / "u", "--dask-timeout", "-1")
    assert exited.value.code == 2

    # errors: 1 (as `fit`): a bad --size value, an unreachable scheduler
    code, _, err = run_cli(capsys, good, "-o", tmp_path / "e", "--size", "abc", *serial)
    assert code == 1 and "Traceback" not in err
    code, _, err = run_cli(capsys, good, "-o", tmp_path / "e", "--scheduler", "tcp://127.0.0.1:9")
    assert code == 1 and "cannot connect" in err


def test_api_usage_errors_are_batch_option_errors(tmp_path):
    source = points_csv(tmp_path / "ring.csv")
    for kwargs in (
        dict(fit_options={"sizes": 3}),
        dict(extraction_options={"levels": 3}),
        dict(outputs=("gif",)),
        dict(workers=0),
        dict(chunk_size=-1),
        dict(dask_timeout=0),
        dict(scheduler=3.5),
    ):
        with pytest.raises(BatchOptionError):
            run_batch([source], tmp_path / "out", **kwargs)
    with pytest.raises(BatchOptionError, match="no inputs"):
        run_batch([], tmp_path / "out")
    assert not (tmp_path / "out" / LOCK_NAME).exists()
