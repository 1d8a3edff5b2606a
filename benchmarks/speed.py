"""Speed and scale of ABFF against AF, DFF and splprep, with issue 17's targets beside.

Usage::

    python benchmarks/speed.py OUTDIR [--quick]
    python benchmarks/speed.py OUTDIR --only first-run,cli   # that section alone, to stdout

Writes ``OUTDIR/speed.md`` and ``OUTDIR/scaling_points.png``,
``OUTDIR/scaling_grid.png``.  Every ratio in the output comes from timings taken
in this one run on this machine (medians of repeats after a warm-up call).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np
from markdown_report import write_markdown
from timing import median_seconds as median_time

from abff_vtk import (
    PAPER_STRATEGY,
    ABFFOptions,
    AFOptions,
    fit,
    geometric_error,
    load_shape,
    zero_set,
)
from abff_vtk.distance import signed_distance_grid
from abff_vtk.fitting.calibration import calibrate
from abff_vtk.fitting.dff import field_sampling, fit_distance_field
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY, LOCAL_STRATEGY, SWEEPS_STRATEGY
from abff_vtk.points import Frame
from abff_vtk.shapes import _closed_param
from abff_vtk.spline import ImplicitBSpline


def round_robin(funcs: dict, repeats: int) -> dict[str, float]:
    """Median time of each function, calling them in turn ``repeats`` times after a warm-up."""
    times = {label: [] for label in funcs}
    for func in funcs.values():
        func()
    for _ in range(repeats):
        for label, func in funcs.items():
            t0 = time.perf_counter()
            func()
            times[label].append(time.perf_counter() - t0)
    return {label: statistics.median(v) for label, v in times.items()}


def paired_ratio(func, reference, repeats: int) -> tuple[float, float, float]:
    """Median of ``time(func) / time(reference)`` over calls made in turn, and both medians.

    Calling the two alternately, pair by pair, keeps slow spells of a shared
    machine out of the ratio.
    """
    func()
    reference()
    ratios, ours, theirs = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        reference()
        t1 = time.perf_counter()
        func()
        t2 = time.perf_counter()
        ratios.append((t2 - t1) / (t1 - t0))
        ours.append(t2 - t1)
        theirs.append(t1 - t0)
    return statistics.median(ratios), statistics.median(ours), statistics.median(theirs)


def peak_memory(func) -> float:
    tracemalloc.start()
    func()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def splprep_seconds(points: np.ndarray, repeats: int) -> float:
    """``scipy.interpolate.splprep(per=1, s=0)``: the periodic cubic spline through the points.

    ``s=0`` interpolates; splprep's default smoothing (``s = m - sqrt(2 m)`` for
    unit weights) degenerates on these outlines to one polynomial piece
    (``ier = -2``), which no user would keep.
    """
    from scipy.interpolate import splprep

    closed = np.vstack([points, points[:1]])
    return median_time(lambda: splprep(closed.T, per=1, s=0), 5 * repeats)


def shape_ratio_lines(repeats: int, targets: dict) -> list[str]:
    """Default ABFF / AF and / splprep, time and G, on the suite's and held-out shapes.

    Puts the median and worst time ratios into ``targets``.
    """
    from heldout_shapes import heldout_shapes

    from abff_vtk import shape_suite
    from abff_vtk.shapes import SHAPE_NAMES

    shapes = {s.name: s.points for s in list(shape_suite(SHAPE_NAMES))[:16]}
    paper = set(shapes)
    shapes.update(heldout_shapes(2026, 8))
    time_ratios, g_ratios, rounds, spline_ratios = [], [], [], []
    for name, points in shapes.items():
        ratio, _, _ = paired_ratio(
            lambda p=points: fit(p, measure=False),
            lambda p=points: fit(p, measure=False, method="af"),
            repeats,
        )
        time_ratios.append(ratio)
        if name in paper:
            ours = median_time(lambda p=points: fit(p, measure=False), repeats)
            spline_ratios.append(ours / splprep_seconds(points, repeats))
        ours = fit(points).report
        g_ratios.append(ours.error.G / fit(points, method="af").report.error.G)
        rounds.append(len(ours.rounds))
    q = lambda v, p: float(np.percentile(v, p))  # noqa: E731
    faster = sum(r <= 1 for r in time_ratios)
    targets["median default / AF, fit only (40 shapes)"] = (q(time_ratios, 50), "<= 1")
    targets["worst default / AF, fit only (40 shapes)"] = (max(time_ratios), "<= 2.5")
    targets["median default / splprep(per=1, s=0) (16 paper shapes)"] = (
        q(spline_ratios, 50), "<= 50",
    )  # fmt: skip
    return [
        f"## Default ABFF / AF on all {len(shapes)} shapes (16 paper shapes and 24 held-out ones)",
        "",
        f"K = 3, m = n = 17, fit only, {repeats} alternating pairs per shape. ABFF is at "
        f"least as fast as AF on {faster} of {len(shapes)} shapes.  *splprep*: the default "
        "fit's time over `scipy.interpolate.splprep(per=1, s=0)`'s (the periodic cubic spline through the points) on "
        "the 16 paper shapes.",
        "",
        "| | min | quartile | median | quartile | max |",
        "|---|---:|---:|---:|---:|---:|",
        "| time / AF | "
        + " | ".join(f"{q(time_ratios, p):.2f}" for p in (0, 25, 50, 75, 100))
        + " |",
        "| time / splprep | "
        + " | ".join(f"{q(spline_ratios, p):.0f}" for p in (0, 25, 50, 75, 100))
        + " |",
        "| G / AF | " + " | ".join(f"{q(g_ratios, p):.4f}" for p in (0, 25, 50, 75, 100)) + " |",
        "| rounds | " + " | ".join(f"{q(rounds, p):.0f}" for p in (0, 25, 50, 75, 100)) + " |",
        "",
    ]


def dense_contour(count: int) -> np.ndarray:
    """The three-lobed outline of ``cncv1``, sampled with ``count`` points."""

    def curve(u):
        r = 0.3 * (1 + 0.3 * np.cos(6 * np.pi * u))
        return np.c_[0.5 + r * np.cos(2 * np.pi * u), 0.5 + r * np.sin(2 * np.pi * u)]

    return _closed_param(curve, count)


def stage_times(points: np.ndarray, size: int, strategy, repeats: int) -> dict[str, float]:
    """Seconds of each ABFF stage (normalised frame, as fit() runs them)."""
    frame = Frame.of([points])
    local = frame.to_normalised(points)
    layout = GridLayout.around([local], order=3, size=(size, size), margin=0.1)
    sampling = field_sampling([local], layout)
    out = {}
    out["distance field"] = median_time(
        lambda: signed_distance_grid([local], sampling.xs, sampling.ys), repeats
    )
    # the DFF fit samples the field itself: its time includes the distance field
    out["DFF (field + solve)"] = median_time(
        lambda: fit_distance_field([local], layout, sampling), repeats
    )
    coef = fit_distance_field([local], layout, sampling)
    out["calibration"] = median_time(
        lambda: calibrate(coef, layout, local, strategy), max(1, repeats // 2)
    )
    curve = ImplicitBSpline(
        3, layout.knots_x, layout.knots_y, calibrate(coef, layout, local, strategy).coefficients
    )
    out["branch count"] = median_time(lambda: zero_set(curve), repeats)
    zs = zero_set(curve)
    out["G evaluation"] = median_time(lambda: geometric_error(curve, local, zeros=zs), repeats)
    return out


_FIRST_CALL = """
import time
t0 = time.perf_counter()
from abff_vtk import fit, load_shape
t1 = time.perf_counter()
fit(load_shape("cncv1").points)
t2 = time.perf_counter()
fit(load_shape("cncv1").points)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def first_call_lines() -> list[str]:
    """The cost of numba's compilation: a fresh process with a cold, then a warm cache."""
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, ABFF_VTK_KERNELS="jit")
        for label in ("cold cache (compiles every kernel)", "warm cache (loads them)"):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL], env=env, check=True,
                capture_output=True, text=True,
            ).stdout.split()  # fmt: skip
            rows.append((label, *map(float, out)))
    lines = [
        "## The first call",
        "",
        "Under numba's JIT (`ABFF_VTK_KERNELS=jit`) the calibration, zero set and "
        "distance kernels are compiled with `cache=True`. A fresh process (cache in a "
        "new folder, so the first row compiles), fitting cncv1 with the default twice:",
        "",
        "| process | import (s) | first fit (s) | second fit (s) |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {label} | {a:.2f} | {b:.2f} | {c:.3f} |" for label, a, b, c in rows]
    return lines + [""]


#: Issue 17's targets: a fresh install's first ``abff-vtk demo``, one CLI fit once compiled.
FIRST_RUN_TARGET, CLI_FIT_TARGET = 15.0, 0.5


def _wall(command, env=None) -> tuple[float, str]:
    """The wall time of one process (s) and what it printed to stderr."""
    started = time.perf_counter()
    done = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - started, done.stderr


def startup_lines(repeats: int, targets: dict | None = None) -> list[str]:
    """The first run of ``abff-vtk demo`` and one CLI fit: the kernel extension, then the JIT.

    The extension is the one ``python -m abff_vtk._aot_build`` builds beside the
    modules (``pip install .`` builds it into the installed package); the JIT rows
    set ``ABFF_VTK_KERNELS=jit``, with numba's cache beside the modules (as
    ``pip install .`` also fills it) or, for *cold*, a new empty one.
    """
    from abff_vtk._native import kernel_status

    status = kernel_status()
    cli = [sys.executable, "-m", "abff_vtk.cli"]
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "ABFF_VTK_KERNELS")}
    jit = dict(env, ABFF_VTK_KERNELS="jit")
    with tempfile.TemporaryDirectory() as tmp:
        cold, said = _wall([*cli, "demo", "-o", os.path.join(tmp, "cold")],
                           env=dict(jit, NUMBA_CACHE_DIR=os.path.join(tmp, "cache")))  # fmt: skip
        told = "compiling the fitting kernels" in said
        signatures = sum(name.endswith(".nbc") for _, _, names in os.walk(os.path.join(tmp, "cache"))
                         for name in names)  # fmt: skip
        t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        r = 1 + 0.2 * np.cos(5 * t)
        points = os.path.join(tmp, "c300.txt")
        np.savetxt(points, np.c_[r * np.cos(t), r * np.sin(t)])
        fit_command = [*cli, "fit", points, "-o", os.path.join(tmp, "c300.json")]
        runs = {}
        for label, run_env in (("extension", env), ("jit", jit)):
            _wall([*cli, "demo", "-o", os.path.join(tmp, f"fill-{label}")], env=run_env)
            demos = [_wall([*cli, "demo", "-o", os.path.join(tmp, f"{label}{i}")], env=run_env)
                     for i in range(repeats)]  # fmt: skip
            _wall(fit_command, env=run_env)
            fits = [_wall(fit_command, env=run_env)[0] for _ in range(repeats)]
            imports = [_wall([sys.executable, "-c", "import abff_vtk.cli"], env=run_env)[0]
                       for _ in range(repeats)]  # fmt: skip
            runs[label] = (demos, fits, imports)
        bare = statistics.median(
            _wall([sys.executable, "-c", "pass"], env=env)[0] for _ in range(repeats)
        )
    figures = {
        label: (statistics.median(w for w, _ in demos), statistics.median(fits),
                statistics.median(imports) - bare, not any("compiling" in e for _, e in demos))
        for label, (demos, fits, imports) in runs.items()
    }  # fmt: skip
    first, fit_s, import_s, quiet = figures["extension"]
    jit_first, jit_fit, _, jit_quiet = figures["jit"]
    built = status == "compiled extension"
    print(f"kernels: {status}; first run {first:.2f} s (JIT {jit_first:.2f}, cold {cold:.1f} s), "
          f"CLI fit {fit_s:.2f} s (JIT {jit_fit:.2f})", file=sys.stderr)  # fmt: skip
    if targets is not None:
        targets["first `abff-vtk demo` of an installed package (s)"] = (
            first, f"<= {FIRST_RUN_TARGET:g}",
        )  # fmt: skip
        targets["one CLI fit of a 300-point file, compiled (s)"] = (fit_s, f"<= {CLI_FIT_TARGET:g}")
    extension = "the kernel extension" if built else f"NO kernel extension ({status})"
    return [
        "## The first run and one command-line fit",
        "",
        "Whole processes, wall time (`python -m abff_vtk.cli`, as the `abff-vtk` script); "
        f"medians of {repeats} runs.  `pip install .` compiles the kernels twice into the "
        "package (`setup.py`): ahead of time into an extension module (numba's `pycc`, "
        "`python -m abff_vtk._aot_build`), which a process uses without importing numba "
        "when it fits this processor and these sources, and into numba's JIT cache, which "
        "a process loads otherwise.  This run uses them in the source tree; *JIT* sets "
        "`ABFF_VTK_KERNELS=jit`, *cold* also a new, empty `NUMBA_CACHE_DIR`: what the first "
        "run costs when neither fits (another processor or numba version, an editable "
        "install) and about what the install spends on the JIT cache.",
        "",
        "| figure | seconds | target |",
        "|---|---:|---:|",
        f"| first `abff-vtk demo`, {extension} | {first:.2f} | <= {FIRST_RUN_TARGET:g} |",
        f"| first `abff-vtk demo`, JIT from its cache | {jit_first:.2f} | |",
        f"| first `abff-vtk demo`, JIT cold ({signatures} compiled signatures"
        f"{', said so on stderr' if told else ', NOT said on stderr'}) | {cold:.1f} | |",
        f"| `abff-vtk fit` of a 300-point file, {extension} | {fit_s:.2f} | <= {CLI_FIT_TARGET:g} |",
        f"| `abff-vtk fit` of a 300-point file, JIT from its cache | {jit_fit:.2f} | |",
        f"| `import abff_vtk.cli` (either: it imports no kernel) | {import_s:.2f} | |",
        "",
        f"A run from the extension prints {'nothing' if quiet else 'the compile notice (a bug)'} "
        f"about compiling, and one from the JIT cache {'nothing' if jit_quiet else 'the notice (a bug)'}.",
        "",
    ]


def exponent(xs, ys) -> float:
    xs, ys = np.log(np.asarray(xs, float)), np.log(np.maximum(np.asarray(ys, float), 1e-9))
    return float(np.polyfit(xs, ys, 1)[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir")
    parser.add_argument("--quick", action="store_true", help="fewer repeats and sizes")
    parser.add_argument(
        "--only", default=None, metavar="first-run,cli",
        help="print only the first-run and command-line section (a few minutes) to stdout; "
        "speed.md is not written",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.only is not None:
        if set(args.only.split(",")) - {"first-run", "cli"}:
            parser.error("--only takes first-run,cli")
        print("\n".join(startup_lines(5)))
        return 0
    os.makedirs(args.outdir, exist_ok=True)
    repeats = 3 if args.quick else 7
    lines = [
        "# Speed and scale",
        "",
        f"Run on {datetime.date.today()} on {platform.machine()} ({os.cpu_count()} cores), "
        f"Python {platform.python_version()}, with `python benchmarks/speed.py {args.outdir}`. "
        "Medians of repeated runs after a warm-up call; ratios are within this run.",
        "",
    ]
    # ------------------------------------------------------------------ 300 points
    pts = load_shape("cncv1").points
    cases = {
        "ABFF default (`geometric`: sweep rounds with exact steps)": dict(method="abff"),
        "ABFF `sweeps` (sweep rounds without exact steps: the previous default)": dict(
            method="abff", options=ABFFOptions("sweeps")
        ),
        "ABFF `fast` (2 cycles of sweep rounds)": dict(method="abff", options=ABFFOptions("fast")),
        "ABFF `local` (point rounds: the default before sweep rounds)": dict(
            method="abff", options=ABFFOptions("local")
        ),
        "ABFF `paper` strategy": dict(method="abff", options=ABFFOptions("paper")),
        "AF (w2 = 1e-6)": dict(method="af", options=AFOptions(omega2=1e-6)),
        "DFF": dict(method="dff"),
    }
    # round robin over the cases, so that a slow spell of the machine hits them all
    fit_times = round_robin(
        {label: (lambda kw=kw: fit(pts, measure=False, **kw)) for label, kw in cases.items()},
        3 * repeats,
    )
    all_times = round_robin(
        {label: (lambda kw=kw: fit(pts, **kw)) for label, kw in cases.items()}, 3 * repeats
    )
    rows = []
    for label, kw in cases.items():
        mem = peak_memory(lambda kw=kw: fit(pts, **kw))
        g = fit(pts, **kw).report.error.G * 1e6
        rows.append((label, fit_times[label], all_times[label], mem, g))
        print(f"{label}: {rows[-1][1]:.4f} s fit, {rows[-1][2]:.4f} s end to end", file=sys.stderr)
    af_fit, af_all = rows[5][1], rows[5][2]
    lines += [
        "## ABFF against AF and DFF on a 300-point shape (cncv1, K = 3, m = n = 17)",
        "",
        "*fit* is `fit(..., measure=False)`: for ABFF it includes the DFF start and its "
        "certified branch checks; *end to end* adds the geometric error and the branch "
        "report of the result, which every method gets. G is the result's geometric error "
        "(units of 1e-6).",
        "",
        "| method | fit (ms) | fit / AF | end to end (ms) | end to end / AF "
        "| peak memory (MiB) | G |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label, f1, f2, mem, g in rows:
        lines.append(
            f"| {label} | {1e3 * f1:.2f} | {f1 / af_fit:.2f} | {1e3 * f2:.2f} "
            f"| {f2 / af_all:.2f} | {mem:.1f} | {g:.3g} |"
        )
    lines.append("")
    af = dict(method="af", options=AFOptions(omega2=1e-6))
    fit_ratio, _, _ = paired_ratio(
        lambda: fit(pts, measure=False), lambda: fit(pts, measure=False, **af), 10 * repeats
    )
    all_ratio, _, _ = paired_ratio(lambda: fit(pts), lambda: fit(pts, **af), 10 * repeats)
    lines += [
        f"Default ABFF / AF timed in alternating pairs ({10 * repeats} pairs, median of the "
        f"pair ratios): **{fit_ratio:.2f}** fit only, **{all_ratio:.2f}** end to end.",
        "",
    ]
    print(f"paired default/AF: fit {fit_ratio:.3f}, end to end {all_ratio:.3f}", file=sys.stderr)
    targets: dict[str, tuple[float, str]] = {}
    lines += shape_ratio_lines(repeats, targets)
    detail = fit(pts)
    lines += [
        "Stages of the default ABFF fit above (seconds, one run): "
        + ", ".join(f"{k} {v:.4f}" for k, v in detail.report.timings.items())
        + f"; {len(detail.report.rounds)} calibration rounds, stopped: {detail.report.stop_reason}.",
        "",
    ]
    # ------------------------------------------------------------- the scale target
    if not args.quick:
        dense = dense_contour(100000)
        lines += [
            "## The scale target: N = 10^5 points, m = n = 65",
            "",
            "End to end (`fit(points, size=65)`: the fit, its certified branch count, G "
            "and the branch report); medians of 3 runs. *measure* is the G evaluation and "
            "the branch report of the result (the report's `timings['measure']`).",
            "",
            "| method | end to end (s) | / AF | calibration (s) | measure (s) | rounds | G |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        scale_cases = {
            f"ABFF `{name}`": dict(options=ABFFOptions(strategy=name))
            for name in ("geometric", "sweeps", "fast", "paper")
        }
        scale_cases["AF (w2 = 1e-6)"] = dict(method="af", options=AFOptions(omega2=1e-6))
        scale_cases["DFF"] = dict(method="dff")
        totals = round_robin(
            {label: (lambda kw=kw: fit(dense, size=65, **kw)) for label, kw in scale_cases.items()},
            3,
        )
        af_total = totals["AF (w2 = 1e-6)"]
        for label, kw in scale_cases.items():
            result = fit(dense, size=65, **kw)
            timings = result.report.timings
            lines.append(
                f"| {label} | {totals[label]:.3f} | {totals[label] / af_total:.2f} "
                f"| {timings.get('calibration', 0.0):.3f} | {timings['measure']:.3f} "
                f"| {len(result.report.rounds)} | {result.report.error.G * 1e6:.2e} |"
            )
            print(f"N=1e5, 65x65, {label}: {totals[label]:.3f} s", file=sys.stderr)
        default = fit(dense, size=65)
        zeros = zero_set(default.curve)
        g_eval = median_time(lambda: geometric_error(default.curve, dense, zeros=zeros), 3)
        targets["N = 10^5 at 65 x 65, default end to end (s)"] = (
            totals["ABFF `geometric`"], "<= 0.5",
        )  # fmt: skip
        targets["N = 10^5 at 65 x 65, default / AF end to end"] = (
            totals["ABFF `geometric`"] / af_total, "<= 1",
        )  # fmt: skip
        targets["G of 10^5 points, `geometric_error` alone (s)"] = (g_eval, "<= 0.2")
        lines += [
            "",
            f"`geometric_error` of the 10^5 points on the default's curve alone (its zero set "
            f"known): {g_eval:.3f} s.",
            "",
        ]
    # ------------------------------------------------------- numba's first call
    lines += first_call_lines()
    lines += startup_lines(3 if args.quick else 5, targets)
    # ------------------------------------------------------------------ scaling in N
    counts = [100, 1000, 10000] if args.quick else [100, 1000, 10000, 100000]
    grids = [9, 17, 33] if args.quick else [9, 17, 33, 65]
    for strategy in (GEOMETRIC_STRATEGY, SWEEPS_STRATEGY, PAPER_STRATEGY, LOCAL_STRATEGY):
        # the point rounds of `local` cost about 0.3 s per 10^4 points: stop at 10^4
        slow = strategy is LOCAL_STRATEGY
        table_n = {}
        for count in [c for c in counts if not (slow and c > 10000)]:
            table_n[count] = stage_times(
                dense_contour(count), 17, strategy, 3 if count < 1e5 else 1
            )
            print(f"N={count} ({strategy.name}): {table_n[count]}", file=sys.stderr)
        table_g = {}
        for g in grids:
            table_g[g] = stage_times(dense_contour(10000), g, strategy, 3)
            print(f"grid {g} ({strategy.name}): {table_g[g]}", file=sys.stderr)
        stages = list(next(iter(table_n.values())))
        for title, table, var in (
            ("points N (m = n = 17)", table_n, "N"),
            ("grid m = n (N = 10^4)", table_g, "m"),
        ):
            keys = list(table)
            lines += [
                f"## Scaling in {title}, strategy `{strategy.name}`",
                "",
                f"| {var} | " + " | ".join(stages) + " | total |",
                "|---:|" + "---:|" * (len(stages) + 1),
            ]
            for key in keys:
                vals = [table[key][s] for s in stages]
                lines.append(
                    f"| {key} | " + " | ".join(f"{v:.4f}" for v in vals) + f" | {sum(vals):.4f} |"
                )
            lines.append(
                "| exponent | "
                + " | ".join(f"{exponent(keys, [table[k][s] for k in keys]):.2f}" for s in stages)
                + f" | {exponent(keys, [sum(table[k].values()) for k in keys]):.2f} |"
            )
            lines.append("")
        if strategy is GEOMETRIC_STRATEGY:
            try:
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot as plt

                for name, table, xlabel in (("scaling_points.png", table_n, "points N"),
                                            ("scaling_grid.png", table_g, "grid m = n")):  # fmt: skip
                    fig, ax = plt.subplots(figsize=(6, 4.5))
                    keys = list(table)
                    for s in stages:
                        ax.loglog(keys, [max(table[k][s], 1e-6) for k in keys], "o-", label=s)
                    ax.set_xlabel(xlabel)
                    ax.set_ylabel("seconds")
                    ax.set_title(f"ABFF stages ({strategy.name} strategy)")
                    ax.grid(True, which="both", alpha=0.3)
                    ax.legend(fontsize=8)
                    fig.tight_layout()
                    fig.savefig(os.path.join(args.outdir, name), dpi=110)
                    plt.close(fig)
            except ImportError:
                print("matplotlib not installed: no plots", file=sys.stderr)
    summary = [
        "## The targets (issue 17), from this run",
        "",
        "| figure | this run | target |",
        "|---|---:|---|",
        *(f"| {name} | {value:.3g} | {target} |" for name, (value, target) in targets.items()),
        "",
    ]
    lines[4:4] = summary  # after the title and the run line
    write_markdown(args.outdir, "speed.md", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
