"""Throughput of ``abff_vtk.batch``: local pool x1, x2 and a Dask LocalCluster x2.

Usage::

    python benchmarks/batch_throughput.py OUTDIR [--slices 200] [--side 64] [--size 17]
    python benchmarks/batch_throughput.py /tmp/bt --report docs/benchmarks/batch_throughput.md

A synthetic volume (a three-lobed blob whose radius and twist change along z,
``--slices`` slices of ``--side`` x ``--side`` float32 samples) is written to
``OUTDIR/volume.npy`` and every z slice is fitted (one contour per slice) by

* the local process pool with 1 worker,
* the local process pool with 2 workers,
* a Dask ``LocalCluster`` with 2 worker processes (``scheduler="local-dask"``),

each run starting its own workers (their start-up is part of the time).  The
curve files of the three runs are compared byte for byte.  A second set of
runs fits with ``method="dff"`` at 9 x 9 (a few milliseconds per item), where
the scheduling overhead dominates; each engine runs over half and over all of
the slices, so that start-up and the marginal per-item overhead separate; the
Dask run is repeated with one slice per task to show what chunking saves.
Results go to ``OUTDIR/batch_throughput.md`` (or ``--report PATH``).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np


def synthetic_volume(slices: int, side: int) -> np.ndarray:
    """``[z, y, x]`` float32 field, positive inside a blob whose outline is the level 0."""
    z, y, x = np.mgrid[0:slices, 0:side, 0:side].astype(np.float32)
    c = (side - 1) / 2 + 0.27
    angle = np.arctan2(y - c, x - c)
    radius = side * (0.19 + 0.15 * np.sin(np.pi * (z + 0.5) / slices))
    radius = radius * (1 + 0.18 * np.cos(3 * angle + 2 * np.pi * z / slices))
    return (radius - np.hypot(x - c, (y - c) * 1.15)).astype(np.float32)


def digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.glob("*_c*.json")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def run(label, volume, outdir, fit_options, slices=None, **engine):
    from abff_vtk.batch import run_batch

    if outdir.exists():
        shutil.rmtree(outdir)
    summary = run_batch(
        [volume],
        outdir,
        quiet=True,
        fit_options=fit_options,
        slices=slices,
        extraction_options={"level": 0.0},
        **engine,
    )
    items = summary.done + summary.failed
    busy = summary.compute_time
    overhead = (summary.total_time * summary.workers - busy) / max(items, 1)
    row = {
        "run": label,
        "engine": summary.engine,
        "chunk": summary.chunk_size,
        "items": items,
        "failed": summary.failed,
        "wall": summary.total_time,
        "fits_per_s": summary.throughput,
        "busy_per_item": busy / max(items, 1),
        "cpu_share": summary.cpu_time / busy if busy else 0.0,
        "overhead_per_item": overhead,
        "digest": digest(outdir),
    }
    print(f"{label:28s} {summary}", flush=True)
    return row


def overhead_table(rows, slices: int) -> list[str]:
    """Start-up and marginal per-item overhead from runs over half and all of the slices.

    ``idle(n) = wall(n) x workers - busy(n)`` is the worker time not spent on
    units; its slope between ``n = slices / 2`` and ``n = slices`` is the
    per-item scheduling overhead, its intercept (over the workers) the start-up.
    """
    lines = [
        "## Scheduling overhead (cheap DFF 9 x 9 fits, a few ms each)",
        "",
        "| engine | units/task (half, all) | wall s (half) | wall s (all) | fits/s (all) "
        "| start-up s | marginal overhead ms/item |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for label, short, full in rows:
        workers = 1 if "x1" in label else 2
        idle_short = short["overhead_per_item"] * short["items"]
        idle_full = full["overhead_per_item"] * full["items"]
        slope = (idle_full - idle_short) / max(full["items"] - short["items"], 1)
        startup = (idle_short - slope * short["items"]) / workers
        lines.append(
            f"| {label} | {short['chunk']}, {full['chunk']} | {short['wall']:.2f} "
            f"| {full['wall']:.2f} | {full['fits_per_s']:.1f} | {startup:.2f} "
            f"| {1e3 * slope:.1f} |"
        )
    lines += [
        "",
        "The marginal overhead is measured in worker time (wall x workers - busy), so it "
        "includes the workers waiting while the calling process writes files and hands out "
        "the next tasks.",
        "",
    ]
    return lines


def load_average() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover - not on Linux
        return "n/a"


def markdown(rows, title) -> list[str]:
    base = rows[0]["fits_per_s"]
    lines = [
        f"## {title}",
        "",
        "| run | engine | units/task | items | failed | wall s | fits/s | ratio to pool x1 "
        "| worker busy ms/item | CPU share of busy | overhead ms/item |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['engine']} | {r['chunk']} | {r['items']} | {r['failed']} "
            f"| {r['wall']:.2f} | {r['fits_per_s']:.2f} | {r['fits_per_s'] / base:.2f} "
            f"| {1e3 * r['busy_per_item']:.1f} | {r['cpu_share']:.2f} "
            f"| {1e3 * r['overhead_per_item']:.1f} |"
        )
    return lines + [""]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("outdir", type=Path, help="folder for the volume, the runs and the report")
    parser.add_argument("--slices", type=int, default=200, help="z slices (>= 200 for the report)")
    parser.add_argument("--side", type=int, default=64, help="slice side in samples")
    parser.add_argument("--size", default="17", help="coefficient grid of the ABFF runs")
    parser.add_argument("--report", type=Path, default=None,
                        help="where the report goes (default OUTDIR/batch_throughput.md)")
    args = parser.parse_args(argv)

    import dask
    import distributed

    import abff_vtk

    args.outdir.mkdir(parents=True, exist_ok=True)
    volume = args.outdir / "volume.npy"
    np.save(volume, synthetic_volume(args.slices, args.side))
    load_before = load_average()
    started = time.perf_counter()

    abff = {"size": args.size}
    main_rows = [
        run("pool x1 (abff)", volume, args.outdir / "pool1", abff, workers=1),
        run("pool x2 (abff)", volume, args.outdir / "pool2", abff, workers=2),
        run(
            "dask LocalCluster x2 (abff)",
            volume,
            args.outdir / "dask2",
            abff,
            scheduler="local-dask",
            workers=2,
        ),
    ]
    cheap = {"method": "dff", "size": 9}
    half = f"z:0:{args.slices // 2}"
    overhead_rows = []
    for label, engine in (
        ("pool x1", {"workers": 1}),
        ("pool x2", {"workers": 2}),
        ("dask x2", {"scheduler": "local-dask", "workers": 2}),
        ("dask x2, 1 unit/task", {"scheduler": "local-dask", "workers": 2, "chunk_size": 1}),
    ):
        short = run(
            f"{label} (dff, half)", volume, args.outdir / "o-half", cheap, slices=half, **engine
        )
        full = run(
            f"{label} (dff)", volume, args.outdir / f"o-{len(overhead_rows)}", cheap, **engine
        )
        overhead_rows.append((label, short, full))
    identical = len({r["digest"] for r in main_rows}) == 1
    identical_cheap = len({full["digest"] for _, _, full in overhead_rows}) == 1
    pool1, pool2, dask2 = (r["fits_per_s"] for r in main_rows)

    lines = [
        "# Batch throughput",
        "",
        f"Generated on {time.strftime('%Y-%m-%d')} by `python benchmarks/batch_throughput.py "
        f"{' '.join(sys.argv[1:] if argv is None else argv)}`.",
        "",
        f"{args.slices} slices of {args.side} x {args.side} (float32 .npy volume, one contour "
        f"per slice, read by the workers through a memory map); ABFF at {args.size} x "
        f"{args.size} (defaults otherwise).",
        "",
        f"- machine: {os.cpu_count()} CPUs, {platform.platform()}, Python "
        f"{platform.python_version()}, abff-vtk {abff_vtk.__version__}, dask {dask.__version__}, "
        f"distributed {distributed.__version__}",
        f"- load average before / after: {load_before} | {load_average()} (a shared machine: "
        "other jobs compete for the cores)",
        f"- total benchmark time: {time.perf_counter() - started:.0f} s",
        "",
        f"**Fits per second, pool x2 : pool x1 : Dask x2 = {pool2 / pool1:.2f} : 1 : "
        f"{dask2 / pool1:.2f}** (pool x1 {pool1:.2f} fits/s).",
        "",
        f"Curve files identical across the three ABFF runs: **{'yes' if identical else 'NO'}**; "
        f"across the DFF runs: **{'yes' if identical_cheap else 'NO'}**.",
        "",
        *markdown(main_rows, "ABFF fits"),
        "CPU share of busy = CPU seconds of the worker processes / their wall seconds on units: "
        "below 1 when other jobs took turns on the same cores (then 2 workers cannot double "
        "the throughput of 1).",
        "",
        "Overhead per item = (wall time x workers - time the workers spent on units) / items: "
        "it includes the workers' start-up (spawning Python, importing abff-vtk, loading "
        "the kernels), task transport, and the calling process's handling of results and "
        "writing of files.",
        "",
        *overhead_table(overhead_rows, args.slices),
    ]
    report = args.report or args.outdir / "batch_throughput.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    print(f"report: {report}")
    return 0 if identical and identical_cheap else 1


if __name__ == "__main__":
    sys.exit(main())
