"""ABFF strategies against AF on seeded random shapes that no setting was tuned on.

Usage::

    python benchmarks/heldout_shapes.py OUTDIR [--seed 2026] [--count 8]

Writes ``OUTDIR/heldout_shapes.md``.  Three families of ``count`` shapes each,
300 points, in the unit square like the paper suite: smooth star-shaped
curves ``r(t) = 1 + sum a_j cos(f_j t + p_j)``, the same curves pushed through
the diffeomorphism ``(x + e1 sin(w y), y + e2 sin(w x))``, and star polygons
of 3 to 8 random vertices (sharp corners).  Every method fits every shape at
K = 3 and 4, m = n = 17; the table gives G (units 1e-6) and its ratio to
AF(w2 = 1e-6) on the same shape, averaged both ways, with the additional
branches and the total fit time (after one warm-up fit).  Run time: about a
minute.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time

import numpy as np
from markdown_report import write_markdown

from abff_vtk import ABFFOptions, AFOptions, fit


def resample(polygon: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a closed polygon."""
    closed = np.vstack([polygon, polygon[:1]])
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))]
    t = np.linspace(0.0, arc[-1], count, endpoint=False)
    return np.c_[np.interp(t, arc, closed[:, 0]), np.interp(t, arc, closed[:, 1])]


def heldout_shapes(seed: int, count: int, points: int = 300) -> dict[str, np.ndarray]:
    """The seeded shapes, scaled into [0.1, 0.9]^2."""
    rng = np.random.default_rng(seed)
    out = {}
    t = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    for i in range(count):
        k = int(rng.integers(1, 4))
        freq = rng.integers(2, 7, k)
        amp = rng.random(k)
        amp *= rng.uniform(0.1, 0.5) / amp.sum()
        phase = rng.uniform(0, 2 * np.pi, k)
        r = 1 + sum(amp[j] * np.cos(freq[j] * t + phase[j]) for j in range(k))
        star = np.c_[r * np.cos(t), r * np.sin(t)]
        out[f"star{i}"] = star
        e1, e2, w = rng.uniform(0, 0.5), rng.uniform(0, 0.5), rng.uniform(0.3, 1.2)
        out[f"warp{i}"] = np.c_[
            star[:, 0] + e1 * np.sin(w * star[:, 1]), star[:, 1] + e2 * np.sin(w * star[:, 0])
        ]
        nv = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, nv))
        rad = rng.uniform(0.5, 1.0, nv)
        out[f"poly{i}"] = resample(np.c_[rad * np.cos(ang), rad * np.sin(ang)], points)
    for name, pts in out.items():
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        out[name] = 0.1 + 0.8 * (pts - lo) / np.max(hi - lo)
    return out


METHODS = {
    "AF (w2 = 1e-6)": dict(method="af", options=AFOptions(omega2=1e-6)),
    "ABFF default (`geometric`)": dict(method="abff"),
    "ABFF `sweeps` (previous default)": dict(method="abff", options=ABFFOptions("sweeps")),
    "ABFF `fast`": dict(method="abff", options=ABFFOptions("fast")),
    "ABFF `local`": dict(method="abff", options=ABFFOptions("local")),
    "ABFF `paper`": dict(method="abff", options=ABFFOptions("paper")),
    "DFF": dict(method="dff"),
}


def gmean(values) -> float:
    return float(np.exp(np.mean(np.log(np.maximum(np.asarray(values, float), 1e-300)))))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--count", type=int, default=8, help="shapes per family")
    args = parser.parse_args(argv)
    os.makedirs(args.outdir, exist_ok=True)
    shapes = heldout_shapes(args.seed, args.count)
    lines = [
        "# Held-out shapes",
        "",
        f"Run on {datetime.date.today()} on {platform.machine()} ({os.cpu_count()} cores) with "
        f"`python benchmarks/heldout_shapes.py {args.outdir} --seed {args.seed} "
        f"--count {args.count}`: {len(shapes)} seeded random shapes (smooth star curves, "
        "warped curves, star polygons; 300 points each) that no setting of the package was "
        "tuned on. G in units of 1e-6; *G / AF* is the ratio to AF(w2 = 1e-6) on the same "
        "shape, averaged over the shapes (geo: geometric mean; ari: arithmetic mean); "
        "families: geometric mean of the ratio per family.",
        "",
    ]
    for order in (3, 4):
        results = {}
        for label, kw in METHODS.items():
            fit(next(iter(shapes.values())), order=order, **kw)  # warm-up (numba's cache)
            t0 = time.perf_counter()
            results[label] = {n: fit(p, order=order, **kw).report for n, p in shapes.items()}
            seconds = time.perf_counter() - t0
            results[label]["_seconds"] = seconds
            print(f"K={order} {label}: {seconds:.1f} s", file=sys.stderr)
        af = results["AF (w2 = 1e-6)"]
        lines += [
            f"## K = {order}, m = n = 17",
            "",
            "| method | G geo | G ari | G / AF geo | G / AF ari | worst G / AF "
            "| star | warp | polygon | additional branches | seconds |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for label, res in results.items():
            g = np.array([res[n].error.G * 1e6 for n in shapes])
            ratio = np.array([res[n].error.G / af[n].error.G for n in shapes])
            fam = [
                gmean([r for n, r in zip(shapes, ratio, strict=True) if n.startswith(f)])
                for f in ("star", "warp", "poly")
            ]
            extra = sum(res[n].branches.additional for n in shapes)
            lines.append(
                f"| {label} | {gmean(g):.5f} | {g.mean():.4f} | {gmean(ratio):.4f} "
                f"| {ratio.mean():.4f} | {ratio.max():.3f} | "
                + " | ".join(f"{v:.4f}" for v in fam)
                + f" | {extra} | {res['_seconds']:.1f} |"
            )
        lines.append("")
    write_markdown(args.outdir, "heldout_shapes.md", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
