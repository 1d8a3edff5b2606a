"""Precision everywhere (issue 15): every method on seeded random shapes, the paper's and rotated crowns.

Usage::

    python benchmarks/precision_shapes.py OUTDIR [--seed 2027] [--per-kind 12] [--quick]

Writes ``OUTDIR/precision_shapes.md`` and ``OUTDIR/precision_shapes.json``.
The shapes: :func:`abff_vtk.random_shapes.random_shapes` (``per-kind`` of each
of its six kinds: smooth and spiky stars, spikes with their tip at a corner of
the bounding box, random simple polygons, thin parts and necks, noisy
outlines), the 16 built-in shapes of the paper, and ``crown1`` at the 8
rotations of :data:`abff_vtk.random_shapes.CROWN_ANGLES`; all in the unit
square.  Every method of :data:`METHODS` fits every shape at K = 3 and 4 on a
17 x 17 grid (the methods in turn on each shape, after one warm-up fit each).
The report gives, per K:

* a summary per method: G (units 1e-6) averaged both ways, its ratio to
  AF(w2 = 1e-6) on the same shape averaged both ways, the worst ratio and its
  shape, the shapes where the method's G exceeds AF's, additional branches,
  uncertified branch counts, failed fits and the fit time; then the
  geometric mean of the ratio per kind of shape;
* the per-shape table: G of every method, the ratios of the default and of
  the previous default to AF, the default's additional branches;
* the field quality (:func:`abff_vtk.field_quality.field_quality`): median,
  90th percentile and maximum of ``| |grad f| - 1 |`` at the points and of
  ``|f - d| / |d|`` at band samples, pooled over the shapes, for bands of
  0.05 and 0.02 (input units: the unit square).

A fit that raises one of the package's errors is a reported row, not a crash.
The JSON holds every number (per shape, per method, per K; the field
quality's summary per shape).  ``--quick`` keeps 2 shapes of each kind (a
smoke test); progress goes to stderr.  Run the script with the package you
mean to measure first on ``sys.path`` (``PYTHONPATH=.`` from a checkout).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from markdown_report import write_markdown

import abff_vtk
from abff_vtk import AbffError, ABFFOptions, AFOptions, FitResult, fit
from abff_vtk.field_quality import field_quality
from abff_vtk.random_shapes import crown_rotations, random_shapes
from abff_vtk.shapes import PAPER_SHAPES, load_shape

SIZE = 17
ORDERS = (3, 4)
#: Half-widths of the field-quality bands (input units; the shapes lie in the unit square).
BANDS = (0.05, 0.02)

#: The methods compared: name -> ``callable(points, order) -> FitResult``.  Add an entry
#: to compare another setting; REFERENCE is the one every ratio is taken to.
METHODS: dict[str, Callable[[np.ndarray, int], FitResult]] = {
    "ABFF default": lambda pts, order: fit(pts, order=order, size=SIZE),
    # before issue 15: the distance-field start alone (its coefficients were not yet
    # scaled to |grad f| = 1 at the median point, which changes no G)
    "ABFF previous default": lambda pts, order: fit(
        pts, order=order, size=SIZE, options=ABFFOptions(strategy="geometric", start="distance")
    ),
    "AF (w2 = 1e-6)": lambda pts, order: fit(
        pts, "af", order=order, size=SIZE, options=AFOptions(omega2=1e-6)
    ),
    "DFF": lambda pts, order: fit(pts, "dff", order=order, size=SIZE),
}
REFERENCE = "AF (w2 = 1e-6)"
DEFAULT = "ABFF default"
PREVIOUS = "ABFF previous default"


@dataclass(frozen=True)
class BenchShape:
    name: str
    kind: str
    points: np.ndarray
    #: The noise floor of G (the mean squared noise of a ``noisy`` outline; 0 otherwise).
    floor: float = 0.0


@dataclass
class Outcome:
    """One fit: its G (NaN if it failed), branches, time and field quality."""

    G: float
    additional: int | None
    certified: bool | None
    seconds: float
    failure: str | None = None
    gradient: np.ndarray | None = None  # | |grad f| - 1 | at the points
    relative: dict[float, np.ndarray] = field(default_factory=dict)  # band -> |f - d| / |d|
    summary: dict[str, dict] = field(default_factory=dict)  # medians, p90s, maxima


def benchmark_shapes(seed: int, per_kind: int, quick: bool) -> list[BenchShape]:
    """The random suite, the paper's 16 shapes and the rotated crowns (2 of each kind if quick)."""
    keep = 2 if quick else None
    shapes = [
        BenchShape(s.name, s.kind, s.points, s.noise**2)
        for s in random_shapes(seed, min(per_kind, 2) if quick else per_kind).values()
    ]
    shapes += [BenchShape(n, "paper", load_shape(n).points) for n in PAPER_SHAPES[:keep]]
    shapes += [
        BenchShape(s.name, s.kind, s.points) for s in list(crown_rotations().values())[:keep]
    ]
    return shapes


def run_one(method: Callable, points: np.ndarray, order: int) -> Outcome:
    """Fit, time and measure one shape; a package error becomes a failed outcome."""
    t0 = time.perf_counter()
    try:
        result = method(points, order)
    except AbffError as exc:
        return Outcome(
            math.nan, None, None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"
        )
    seconds = time.perf_counter() - t0
    report = result.report
    if report.error is None:
        return Outcome(math.nan, None, None, seconds, "no zero set in the domain")
    outcome = Outcome(
        report.error.G, report.branches.additional, report.branches.certified, seconds
    )
    for band in BANDS:
        quality = field_quality(result.curve, points, band)
        outcome.gradient = np.asarray(quality.gradient_deviation)
        outcome.relative[band] = np.asarray(quality.relative_error)
    outcome.summary = {
        "gradient": _stats(outcome.gradient),
        "relative": {f"{band:g}": _stats(outcome.relative[band]) for band in BANDS},
    }
    return outcome


def gmean(values) -> float:
    values = np.asarray(values, float)
    return float(np.exp(np.mean(np.log(np.maximum(values, 1e-300))))) if values.size else math.nan


def ratios(results, label: str, names: Sequence[str]) -> dict[str, float]:
    """G / G_AF per shape, where both fits succeeded."""
    out = {}
    for name in names:
        g, ref = results[label][name].G, results[REFERENCE][name].G
        if math.isfinite(g) and math.isfinite(ref) and ref > 0:
            out[name] = g / ref
    return out


def summarise(results, shapes: list[BenchShape]) -> dict[str, dict]:
    """The summary numbers of each method at one order."""
    names = [s.name for s in shapes]
    out = {}
    for label, res in results.items():
        g = np.array([res[n].G for n in names if math.isfinite(res[n].G)]) * 1e6
        ratio = ratios(results, label, names)
        worst = max(ratio, key=ratio.get) if ratio else None
        out[label] = {
            "G_mean": float(g.mean()) if g.size else math.nan,
            "G_gmean": gmean(g),
            "ratio_mean": float(np.mean(list(ratio.values()))) if ratio else math.nan,
            "ratio_gmean": gmean(list(ratio.values())),
            "worst_ratio": ratio[worst] if worst else math.nan,
            "worst_shape": worst,
            "worse_than_reference": [n for n, r in ratio.items() if r > 1.0],
            "additional_branches": int(sum(res[n].additional or 0 for n in names)),
            "uncertified": int(sum(res[n].certified is False for n in names)),
            "failed": [n for n in names if res[n].failure],
            "seconds": float(sum(res[n].seconds for n in names)),
            "kinds": {
                kind: gmean([r for n, r in ratio.items() if kind_of(shapes, n) == kind])
                for kind in kinds_of(shapes)
            },
            "kind_losses": {
                kind: sum(1 for n, r in ratio.items() if r > 1.0 and kind_of(shapes, n) == kind)
                for kind in kinds_of(shapes)
            },
        }
    return out


def kinds_of(shapes: list[BenchShape]) -> list[str]:
    return list(dict.fromkeys(s.kind for s in shapes))


def kind_of(shapes: list[BenchShape], name: str) -> str:
    return next(s.kind for s in shapes if s.name == name)


def pooled_field(results, names: Sequence[str]) -> dict[str, dict[str, float]]:
    """Median, p90 and max of both field measures of each method, pooled over the shapes."""
    out = {}
    for label, res in results.items():
        done = [res[n] for n in names if res[n].gradient is not None]
        row = {"shapes": len(done)}
        if done:
            grad = np.concatenate([o.gradient for o in done])
            row["gradient"] = _stats(grad)
            for band in BANDS:
                row[f"relative@{band:g}"] = _stats(np.concatenate([o.relative[band] for o in done]))
        out[label] = row
    return out


def _stats(values: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90)),
            "max": float(np.max(values))}  # fmt: skip


def _g(value: float) -> str:
    return "failed" if not math.isfinite(value) else f"{value * 1e6:.4g}"


def _r(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.3g}"


def summary_lines(order: int, summary, shapes) -> list[str]:
    lines = [
        f"### Summary, K = {order}",
        "",
        "| method | G ari | G geo | G / AF ari | G / AF geo | worst G / AF (shape) "
        "| shapes G > AF | additional branches | uncertified | failed | seconds |",
        "|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for label, s in summary.items():
        reference = label == REFERENCE
        worst = f"{_r(s['worst_ratio'])} ({s['worst_shape']})"
        losses = len(s["worse_than_reference"])
        lines.append(
            f"| {label} | {s['G_mean']:.4g} | {s['G_gmean']:.4g} | {_r(s['ratio_mean'])} "
            f"| {_r(s['ratio_gmean'])} | {'-' if reference or not s['worst_shape'] else worst} "
            f"| {'-' if reference else losses} "
            f"| {s['additional_branches']} | {s['uncertified']} | {len(s['failed'])} "
            f"| {s['seconds']:.1f} |"
        )
    kinds = kinds_of(shapes)
    counts = {k: sum(1 for s in shapes if s.kind == k) for k in kinds}
    lines += [
        "",
        f"Geometric mean of G / AF per kind of shape, K = {order} (in brackets: the shapes "
        "of the kind where G > AF):",
        "",
        "| method | " + " | ".join(f"{k} ({counts[k]})" for k in kinds) + " |",
        "|---|" + "---:|" * len(kinds),
    ]
    for label, s in summary.items():
        cells = [f"{_r(s['kinds'][k])} ({s['kind_losses'][k]})" for k in kinds]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines + [""]


def per_shape_lines(order: int, results, shapes) -> list[str]:
    labels = list(results)
    lines = [
        f"### Per shape, K = {order}",
        "",
        "G in units of 1e-6; ratios to AF(w2 = 1e-6), **bold** where above 1; "
        "*add.*: additional branches of the default.",
        "",
        "| shape | kind | " + " | ".join(labels) + " | default / AF | previous / AF | add. |",
        "|---|---|" + "---:|" * (len(labels) + 3),
    ]
    for s in shapes:
        row = [results[label][s.name] for label in labels]
        cells = []
        for label in (DEFAULT, PREVIOUS):
            ratio = ratios(results, label, [s.name]).get(s.name, math.nan)
            text = _r(ratio)
            cells.append(f"**{text}**" if math.isfinite(ratio) and ratio > 1 else text)
        extra = results[DEFAULT][s.name].additional
        lines.append(
            f"| {s.name} | {s.kind} | " + " | ".join(_g(o.G) for o in row)
            + f" | {cells[0]} | {cells[1]} | {'-' if extra is None else extra} |"
        )  # fmt: skip
    failures = [
        f"- {label}, {name}: {o.failure}"
        for label, res in results.items()
        for name, o in res.items()
        if o.failure
    ]
    if failures:
        lines += ["", "Failed fits:", "", *failures]
    return lines + [""]


def field_lines(order: int, pooled) -> list[str]:
    bands = " | ".join(f"rel. err. {b:g}: median | p90 | max" for b in BANDS)
    lines = [
        f"### Field quality, K = {order}",
        "",
        "Pooled over the points of all shapes: ``| |grad f| - 1 |`` at the points, and "
        "``|f - d| / |d|`` at the samples ``p + delta n``, ``delta`` in +-{0.25, 0.5, 0.75, 1} "
        "x band, for the two bands (input units).",
        "",
        f"| method | shapes | grad dev.: median | p90 | max | {bands} |",
        "|---|---:|" + "---:|" * (3 + 3 * len(BANDS)),
    ]
    for label, row in pooled.items():
        if "gradient" not in row:
            lines.append(f"| {label} | 0 |" + " - |" * (3 + 3 * len(BANDS)))
            continue
        cells = [row["gradient"]] + [row[f"relative@{b:g}"] for b in BANDS]
        numbers = " | ".join(f"{c['median']:.3g} | {c['p90']:.3g} | {c['max']:.3g}" for c in cells)
        lines.append(f"| {label} | {row['shapes']} | {numbers} |")
    return lines + [""]


def findings(order: int, summary, pooled) -> list[str]:
    d, p = summary[DEFAULT], summary[PREVIOUS]
    out = [
        f"- K = {order}: the default's G exceeds AF(w2 = 1e-6)'s on "
        f"{len(d['worse_than_reference'])} shape(s)"
        + (f" ({', '.join(d['worse_than_reference'])})" if d["worse_than_reference"] else "")
        + f"; worst ratio {_r(d['worst_ratio'])} on {d['worst_shape']}; means of G / AF "
        f"{_r(d['ratio_mean'])} (ari) and {_r(d['ratio_gmean'])} (geo); "
        f"{d['additional_branches']} additional branch(es).",
        f"- K = {order}: previous default: {len(p['worse_than_reference'])} shape(s) above AF, "
        f"means {_r(p['ratio_mean'])} (ari) / {_r(p['ratio_gmean'])} (geo).",
    ]
    if "gradient" in pooled.get(DEFAULT, {}):
        grad = {label: row["gradient"]["p90"] for label, row in pooled.items() if "gradient" in row}
        out.append(
            f"- K = {order}: 90th percentile of | |grad f| - 1 |: "
            + ", ".join(f"{label} {value:.3g}" for label, value in grad.items())
            + "."
        )
    return out


def noise_floor_lines(order: int, results, shapes: list[BenchShape]) -> list[str]:
    """How the noisy outlines weigh on the arithmetic mean of G / AF.

    On a noisy outline both fits end near the *noise floor* (the mean squared
    noise along the normals): below it, by what of the noise the grid follows.
    The two then differ by how much noise each absorbs, not by how closely each
    follows the outline, and their ratio is near 1.
    """
    noisy = [s for s in shapes if s.floor > 0]
    ratio = ratios(results, DEFAULT, [s.name for s in shapes])
    ok = [s for s in noisy if s.name in ratio]
    if not ok:
        return []
    own = np.array([results[DEFAULT][s.name].G / s.floor for s in ok])
    af = np.array([results[REFERENCE][s.name].G / s.floor for s in ok])
    noisy_ratio = np.array([ratio[s.name] for s in ok])
    others = [r for name, r in ratio.items() if name not in {s.name for s in ok}]
    return [
        f"- K = {order}, the {len(ok)} noisy outlines: G / noise floor (the mean squared "
        f"noise) is {np.median(own):.3g} for the default (from {own.min():.3g} to "
        f"{own.max():.3g}) and {np.median(af):.3g} for AF (from {af.min():.3g} to "
        f"{af.max():.3g}): both fits end near the floor, below it by what of the noise the "
        f"grid follows, so their ratio is near 1 (median {np.median(noisy_ratio):.3g}). "
        f"These {len(ok)} ratios alone add {np.sum(noisy_ratio) / len(ratio):.3g} to the "
        f"arithmetic mean of G / AF over the {len(ratio)} shapes; over the other "
        f"{len(others)} shapes it is {np.mean(others):.3g}.",
    ]


def machine() -> str:
    model = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            model = next(
                (ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), ""
            )
    except OSError:
        pass
    return (f"{platform.machine()} {model} ({os.cpu_count()} cores), "
            f"Python {platform.python_version()}")  # fmt: skip


def commit() -> str:
    where = os.path.dirname(os.path.dirname(os.path.abspath(abff_vtk.__file__)))
    try:
        out = subprocess.run(["git", "-C", where, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10, check=True)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def _json_safe(value):
    """``value`` with NaN as null and floats to 6 significant digits."""
    if isinstance(value, float):
        return float(f"{value:.6g}") if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir")
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--per-kind", type=int, default=12, help="random shapes of each kind")
    parser.add_argument("--quick", action="store_true", help="2 shapes of each kind")
    args = parser.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    command = "python benchmarks/precision_shapes.py " + shlex.join(argv)
    start = time.perf_counter()
    shapes = benchmark_shapes(args.seed, args.per_kind, args.quick)
    names = [s.name for s in shapes]
    print(f"{len(shapes)} shapes, {len(METHODS)} methods, K = {ORDERS}", file=sys.stderr)
    document = {"command": command, "date": str(datetime.date.today()), "machine": machine(),
                "commit": commit(), "seed": args.seed, "per_kind": args.per_kind,
                "quick": args.quick, "size": SIZE, "bands": list(BANDS), "reference": REFERENCE,
                "shapes": [{"name": s.name, "kind": s.kind, "points": len(s.points),
                            "noise_floor": s.floor} for s in shapes],
                "orders": {}}  # fmt: skip
    sections = []
    for order in ORDERS:
        for method in METHODS.values():  # warm-up: numba's cache, first-call costs
            method(shapes[0].points, order)
        results = {label: {} for label in METHODS}
        for i, s in enumerate(shapes):
            for label, method in METHODS.items():
                results[label][s.name] = run_one(method, s.points, order)
            default, ref = results[DEFAULT][s.name].G, results[REFERENCE][s.name].G
            print(f"K={order} [{i + 1}/{len(shapes)}] {s.name}: default {_g(default)}, "
                  f"AF {_g(ref)} (x1e-6)", file=sys.stderr)  # fmt: skip
        summary = summarise(results, shapes)
        pooled = pooled_field(results, names)
        sections.append((order, results, summary, pooled))
        document["orders"][str(order)] = {
            "summary": summary,
            "field_pooled": pooled,
            "per_shape": {
                label: {
                    name: {"G": o.G, "additional": o.additional, "certified": o.certified,
                           "seconds": o.seconds, "failure": o.failure, "field": o.summary}
                    for name, o in res.items()
                }
                for label, res in results.items()
            },
        }  # fmt: skip
    seconds = time.perf_counter() - start
    document["seconds"] = seconds
    kinds = ", ".join(f"{k} ({sum(1 for s in shapes if s.kind == k)})" for k in kinds_of(shapes))
    lines = [
        "# Precision on random, paper and rotated shapes (issue 15)",
        "",
        f"Run on {document['date']} on {document['machine']}, commit {document['commit']}, "
        f"with `{command}` in {seconds:.0f} s.",
        "",
        f"{len(shapes)} shapes in the unit square: {kinds}. Every method at K = 3 and 4 on a "
        f"{SIZE} x {SIZE} grid. G in units of 1e-6 (ari: arithmetic mean, geo: geometric "
        f"mean over the shapes); G / AF: the ratio to {REFERENCE} on the same shape; "
        "seconds: the fits alone (after a warm-up fit of each method).",
        "",
        "## Findings",
        "",
    ]
    for order, results, summary, pooled in sections:
        lines += findings(order, summary, pooled)
        lines += noise_floor_lines(order, results, shapes)
    lines += ["", "## Summary", ""]
    for order, _, summary, _ in sections:
        lines += summary_lines(order, summary, shapes)
    lines += ["## Field quality", ""]
    for order, _, _, pooled in sections:
        lines += field_lines(order, pooled)
    lines += ["## Per shape: the previous default beside the new one", ""]
    for order, results, _, _ in sections:
        lines += per_shape_lines(order, results, shapes)
    os.makedirs(args.outdir, exist_ok=True)
    with open(os.path.join(args.outdir, "precision_shapes.json"), "w", encoding="utf-8") as fh:
        json.dump(_json_safe(document), fh, indent=1, allow_nan=False)
        fh.write("\n")
    write_markdown(args.outdir, "precision_shapes.md", lines)
    print(f"done in {seconds:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
