#!/usr/bin/env python
"""Reproduce the ABFF paper's Tables 1-3 and Figs. 4-6 on the built-in shapes.

Usage::

    python benchmarks/paper_tables.py OUTDIR [--orders 3 4] [--sections ...]

Writes into ``OUTDIR``:

``table1.md``, ``table1.png``
    AF's precision / additional-branch trade-off against w2 (paper Table 1),
    for both readings of AF's weights (``normalize_sums`` False and True).
``table3.md``
    Per-shape geometric error of AF (three w2), ABFF (our default strategy and
    the paper's), and DFF, for each order K (paper Table 3), with the paper's
    numbers beside ours.
``table2.md``, ``table2.png``
    Calibration fatigue: per-round improvement ratios of each coefficient
    selection method used alone and of the hybrid (paper Table 2), with the
    paper's algebraic objective and with our geometric one.
``figures_<shape>.png``, ``figures.md``
    AF (w2 = 1e-10, 1e-6, 1e-2), ABFF and DFF side by side (paper Figs. 4-6).
``README.md``
    Index of the above with date, machine, command and run times.

All errors G are the paper's eq. (4) (mean squared distance of the raw points
to the curve) in units of 1e-6; the built-in shapes live in the unit square, as
the paper's do.  Every average is given as a geometric mean (the paper's GAG)
and as an arithmetic mean.  Fits are cached, so a fit used by several tables is
computed once.  Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import abff_vtk
from abff_vtk import GEOMETRIC_STRATEGY, PAPER_STRATEGY, Strategy, shape_suite
from abff_vtk.fitting.strategy import LOCAL_STRATEGY, SWEEPS_STRATEGY
from abff_vtk.shapes import EXTRA_SHAPES, PAPER_SHAPES

UNIT = 1e-6  # the paper's tables are in units of 1e-6
SIZE = (17, 17)
OMEGA1 = 1e-4
T1_W2 = (1e-2, 1e-4, 4.4e-5, 1e-5, 1e-6, 1.2e-7, 1e-7, 1e-9, 1e-11)
T3_W2 = (1e-8, 1e-6, 1e-4)
FIG_SHAPES = ("cncv2", "rectangle", "vers1")
FIG_W2 = (1e-10, 1e-6, 1e-2)
SECTIONS = ("table1", "table3", "table2", "figures")
FATIGUE = 1.25  # the paper's fatigue threshold on r_i

# --------------------------------------------------------------------------
# The paper's numbers (copied from the text of Tables 1-3)
# --------------------------------------------------------------------------
PAPER_T1 = {  # w2: (GAG_AF, GAG_ABFF / GAG_AF, C_AB); GAG_ABFF = 0.392
    1e-2: (242.4, 0.002, 0),
    1e-4: (4.320, 0.091, 0),
    4.4e-5: (2.411, 0.163, 0),
    1e-5: (1.069, 0.367, 1),
    1e-6: (0.556, 0.705, 2),
    1.2e-7: (0.391, 1.003, 5),
    1e-7: (0.381, 1.029, 6),
    1e-9: (0.261, 1.502, 13),
    1e-11: (0.238, 1.647, 16),
}
PAPER_T1_ABFF = 0.392

PAPER_T2 = {  # method: (decision, r_1..r_6)
    "1O": ("modify", (3.221, 1.658, 1.099, 1.048, 1.019, 1.016)),
    "1I": ("modify", (1.883, 1.077, 1.026, 1.004, 1.002, 1.002)),
    "1H": ("modify", (2.553, 1.134, 1.092, 1.033, 1.007, 1.012)),
    "1R": ("modify", (4.912, 2.896, 1.833, 1.390, 1.228, 1.145)),
    "2IO": ("discard", (7.174, 1.872, 1.218, 1.068, 1.061, 1.045)),
    "4IIOO": ("discard", (17.775, 1.832, 1.294, 1.158, 1.095, 1.083)),
    "4IOLR": ("discard", (11.387, 2.238, 1.161, 1.133, 1.049, 1.045)),
    "M": ("discard", (4.279, 1.374, 1.114, 1.021, 1.014, 1.009)),
    "hybrid": ("mixed", (17.775, 2.248, 1.596, 1.543, 1.307, 1.208)),
}

# Table 3: per shape, K = 3 then K = 4, columns AF(1e-8), AF(1e-6), AF(1e-4), ABFF, DFF.
# (The shading that marked fits with additional branches is lost in the text.)
PAPER_T3 = {
    3: {
        "bigcycle": (0.0060, 0.0363, 0.3676, 0.0027, 2.0240),
        "circle": (0.0080, 0.0170, 0.2780, 0.0022, 1.5160),
        "cncv1": (0.6159, 0.3899, 1.9007, 2.8129, 253.41),
        "cncv2": (1.0829, 1.1511, 1.6717, 1.3163, 91.216),
        "concave": (0.0852, 0.1339, 0.7525, 0.4577, 114.08),
        "crown1": (2.3480, 3.3631, 41.268, 1.3335, 1107.4),
        "crown2": (1.6149, 1.5684, 10.522, 1.0767, 658.93),
        "fork": (2.2422, 2.2187, 6.4363, 1.8434, 224.62),
        "leftcycle": (0.0020, 0.0088, 0.2718, 0.0004, 5.4689),
        "littlecycle": (0.0125, 0.0445, 0.5891, 0.0080, 3.3058),
        "rectangle": (1.2137, 3.7518, 18.920, 2.5754, 107.35),
        "revs": (0.6588, 0.6258, 5.9452, 0.3045, 222.32),
        "triangle": (0.4868, 2.0766, 28.488, 4.8185, 768.68),
        "vase": (1.5745, 1.8620, 39.467, 7.2132, 2137.6),
        "vers1": (0.7498, 0.8799, 5.3261, 1.1922, 200.0821),
        "xinzang": (28.586, 30.543, 199.63, 102.60, 1058.1),
    },
    4: {
        "bigcycle": (0.0028, 0.0079, 0.0559, 0.0017, 2.6453),
        "circle": (0.0026, 0.0074, 0.0670, 0.0007, 2.5804),
        "cncv1": (0.3989, 0.3899, 1.3411, 1.0627, 415.09),
        "cncv2": (1.0484, 1.0712, 1.5556, 1.2218, 163.98),
        "concave": (0.0881, 0.0874, 0.4811, 0.2929, 321.07),
        "crown1": (0.8684, 2.6970, 41.337, 1.4342, 2297.4),
        "crown2": (0.8209, 0.8505, 8.8124, 0.2222, 846.98),
        "fork": (0.2475, 0.8134, 4.9885, 0.3452, 251.10),
        "leftcycle": (0.0007, 0.0021, 0.1143, 0.0004, 6.2464),
        "littlecycle": (0.0024, 0.0101, 0.1097, 0.0006, 4.3326),
        "rectangle": (1.2919, 2.6916, 11.120, 3.0983, 266.24),
        "revs": (0.0871, 0.2442, 4.6976, 0.3208, 132.23),
        "triangle": (0.3834, 2.0004, 19.523, 0.6875, 629.60),
        "vase": (1.9811, 4.4398, 24.159, 13.2176, 689.33),
        "vers1": (0.4801, 0.5995, 2.6494, 0.6147, 275.33),
        "xinzang": (16.759, 21.3059, 173.45, 4.2653, 2142.5),
    },
}
PAPER_T3_GAG = {3: (0.311, 0.556, 4.320, 0.392, 104.40), 4: (0.148, 0.308, 2.367, 0.164, 138.24)}


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------
def log(msg: str) -> None:
    print(f"[paper_tables {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def gmean(values) -> float:
    """Geometric mean of the positive finite values (nan if none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x) and x > 0], float)
    return float(np.exp(np.mean(np.log(v)))) if v.size else math.nan


def amean(values) -> float:
    """Arithmetic mean of the finite values (nan if none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    return float(np.mean(v)) if v.size else math.nan


def fmt(v: float, digits: int = 4) -> str:
    if v is None or not np.isfinite(v):
        return "—"
    if v == 0:
        return "0"
    if abs(v) >= 10**digits or abs(v) < 1e-4:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


def fmt_w2(w2: float) -> str:
    m, e = f"{w2:.1e}".split("e")
    e = int(e)
    return f"1e{e}" if m == "1.0" else f"{m}e{e}"


def table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def ratio(a: float, b: float) -> float:
    return a / b if (np.isfinite(a) and np.isfinite(b) and b > 0) else math.nan


def fr(v: float) -> str:
    """A ratio with 3 significant digits."""
    return fmt(v, 3)


def leave_one_out(num: dict, den: dict, names) -> tuple[float, float, str]:
    """Range of the geometric-mean ratio gmean(num)/gmean(den) leaving out one shape,
    and the shape whose removal moves it most."""
    full = ratio(gmean([num[n] for n in names]), gmean([den[n] for n in names]))
    vals = {}
    for out in names:
        rest = [n for n in names if n != out]
        vals[out] = ratio(gmean([num[n] for n in rest]), gmean([den[n] for n in rest]))
    most = max(vals, key=lambda n: abs(math.log(vals[n] / full)) if vals[n] > 0 and full > 0 else 0)
    return min(vals.values()), max(vals.values()), most


@dataclass
class Fit:
    """What the tables need from one fit."""

    result: abff_vtk.FitResult
    seconds: float

    @property
    def report(self):
        return self.result.report

    @property
    def G(self) -> float:  # units of 1e-6; nan when the curve has no zero set
        err = self.report.error
        return err.G / UNIT if err is not None else math.nan

    @property
    def additional(self) -> int:
        return self.report.branches.additional if self.report.branches is not None else 0

    @property
    def certified(self) -> bool:
        return bool(self.report.branches is not None and self.report.branches.certified)

    def cell(self) -> str:
        """G, with ``*`` if the fit has additional branches (``?``: count not certified)."""
        mark = "*" if self.additional else ""
        if not self.certified:
            mark += "?"
        return fmt(self.G) + mark


def fatigue_strategy(method: str, decision: str, geometric: bool) -> Strategy:
    """One selection method for 6 rounds in one cycle (like the paper's hybrid)."""
    extra = dict(distance="geometric", damping=1e-4, guard=True) if geometric else {}
    return Strategy(
        selection=(method,) * 6,
        decision=decision,
        order="dynamic",
        objective="influenced",
        cycles=1,
        name=f"{method}-{decision}-{'geo' if geometric else 'alg'}",
        **extra,
    )


HYBRID_GEO = PAPER_STRATEGY.with_(distance="geometric", damping=1e-4, guard=True, name="hybrid-geo")


class FitCache:
    """Fits keyed by (shape, method, order, w2, normalize_sums, strategy, start).

    ABFF's ``start`` defaults to the package default (``"best"``) for the
    default strategy and to the paper's distance-field start for the others.
    """

    def __init__(self, shapes):
        self.shapes = {s.name: s for s in shapes}
        self.cache: dict[tuple, Fit] = {}
        self.seconds = 0.0

    def get(
        self, name, method, order=3, *, w2=None, normalize=False, strategy=None, start=None
    ) -> Fit:
        if method != "af":
            w2, normalize = None, None
        if method != "abff":
            strategy = start = None
        else:
            if strategy is None:
                strategy = GEOMETRIC_STRATEGY
            if start is None:
                start = "best" if strategy == GEOMETRIC_STRATEGY else "distance"
        key = (name, method, order, w2, normalize, strategy, start)
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        options = None
        if method == "af":
            options = abff_vtk.AFOptions(omega1=OMEGA1, omega2=w2, normalize_sums=normalize)
        if method == "abff":
            # short strategies record the true G after every round (needed by
            # Table 2, cheap at 6 rounds); our 60-round default does not
            track = strategy.rounds * strategy.cycles <= 12
            options = abff_vtk.ABFFOptions(
                strategy=strategy, seed=0, track_error=track, start=start
            )
        t0 = time.perf_counter()
        result = abff_vtk.fit(
            self.shapes[name].points, method, order=order, size=SIZE, options=options
        )
        dt = time.perf_counter() - t0
        self.seconds += dt
        fit = self.cache[key] = Fit(result, dt)
        return fit


# --------------------------------------------------------------------------
# Table 1
# --------------------------------------------------------------------------
def table1(fits: FitCache, outdir: Path) -> dict:
    names = PAPER_SHAPES
    abff = {}
    for label, strat in (("default", GEOMETRIC_STRATEGY), ("paper", PAPER_STRATEGY)):
        t0 = time.perf_counter()
        G = [fits.get(n, "abff", 3, strategy=strat).G for n in names]
        extra = sum(fits.get(n, "abff", 3, strategy=strat).additional > 0 for n in names)
        abff[label] = dict(
            geo=gmean(G), ari=amean(G), branches=extra, G=dict(zip(names, G, strict=True))
        )
        log(f"table1: ABFF {label} on 16 shapes in {time.perf_counter() - t0:.1f} s")
    variants = {}
    for normalize in (False, True):
        rows = []
        for w2 in T1_W2:
            t0 = time.perf_counter()
            fs = [fits.get(n, "af", 3, w2=w2, normalize=normalize) for n in names]
            G = [f.G for f in fs]
            rows.append(
                dict(
                    w2=w2,
                    geo=gmean(G),
                    ari=amean(G),
                    cab=sum(f.additional > 0 for f in fs),
                    uncertified=sum(not f.certified for f in fs),
                    missing=sum(not np.isfinite(g) for g in G),
                    G=dict(zip(names, G, strict=True)),
                    with_=[n for n, f in zip(names, fs, strict=True) if f.additional],
                )
            )
            log(
                f"table1: AF normalize_sums={normalize} w2={fmt_w2(w2)} in "
                f"{time.perf_counter() - t0:.1f} s"
            )
        variants[normalize] = rows

    paper_cab = [PAPER_T1[w][2] for w in T1_W2]
    dist = {
        v: sum(abs(r["cab"] - p) for r, p in zip(rows, paper_cab, strict=True))
        for v, rows in variants.items()
    }
    best = min(dist, key=dist.get)

    md = ["# Table 1 analogue: AF's precision against its additional branches\n"]
    md.append(
        f"K = 3, m = n = {SIZE[0]}, w1 = {OMEGA1:g}, the 16 built-in paper shapes. G in units of "
        "1e-6. "
        "GAG-geo is the geometric mean over the shapes (the paper's GAG), GAG-ari the arithmetic "
        "mean. "
        "Ratios are GAG_ABFF / GAG_AF (below 1: ABFF more precise). C_AB: shapes on which AF has "
        "additional branches. Our shapes are parametrisations of the paper's by name, not its "
        "data: "
        "the numbers are comparable in kind only.\n"
    )
    md.append(
        "ABFF on the same shapes: **default** (`GEOMETRIC_STRATEGY`) GAG-geo "
        f"{fmt(abff['default']['geo'])}, "
        f"GAG-ari {fmt(abff['default']['ari'])}, {abff['default']['branches']} shapes with "
        "additional branches; "
        f"**paper** strategy GAG-geo {fmt(abff['paper']['geo'])}, GAG-ari "
        f"{fmt(abff['paper']['ari'])}, "
        f"{abff['paper']['branches']} with additional branches. Paper: GAG_ABFF = "
        f"{PAPER_T1_ABFF}.\n"
    )
    for normalize, rows in variants.items():
        md.append(
            f"\n## AF with `normalize_sums={normalize}`"
            f" ({'point sums of eq. (5) divided by N' if normalize else 'raw point sums'})\n"
        )
        header = [
            "w2",
            "paper GAG_AF",
            "GAG_AF geo",
            "GAG_AF ari",
            "paper ABFF/AF",
            "default/AF geo",
            "default/AF ari",
            "paper-strat/AF geo",
            "paper-strat/AF ari",
            "paper C_AB",
            "C_AB",
        ]
        body = []
        for r in rows:
            p = PAPER_T1[r["w2"]]
            cab = f"{r['cab']}" + (f" ({r['uncertified']} uncertified)" if r["uncertified"] else "")
            body.append(
                [
                    fmt_w2(r["w2"]),
                    fmt(p[0]),
                    fmt(r["geo"]),
                    fmt(r["ari"]),
                    f"{p[1]:.3f}",
                    f"{fr(ratio(abff['default']['geo'], r['geo']))}",
                    f"{fr(ratio(abff['default']['ari'], r['ari']))}",
                    f"{fr(ratio(abff['paper']['geo'], r['geo']))}",
                    f"{fr(ratio(abff['paper']['ari'], r['ari']))}",
                    str(p[2]),
                    cab,
                ]
            )
        md.append(table(header, body))
        md.append(
            "\nShapes on which AF has additional branches: "
            + "; ".join(
                f"w2={fmt_w2(r['w2'])}: {', '.join(r['with_'])}" for r in rows if r["with_"]
            )
            + ".\n"
        )
        if any(r["missing"] for r in rows):
            md.append(
                "\nSome AF fits had no zero set in the domain; they are left out of the means: "
                + ", ".join(f"w2={fmt_w2(r['w2'])}: {r['missing']}" for r in rows if r["missing"])
                + ".\n"
            )

    # findings, computed
    md.append("\n## Findings\n")
    cab_text = "; ".join(
        f"`normalize_sums={v}`: {[r['cab'] for r in rows]} (sum of |ours - paper| = {dist[v]})"
        for v, rows in variants.items()
    )
    md.append(
        f"- C_AB against w2 — paper {paper_cab}; ours {cab_text}. "
        f"**`normalize_sums={best}` is closer to the paper's trend.**\n"
    )
    for normalize, rows in variants.items():
        r6 = next(r for r in rows if r["w2"] == 1e-6)
        for label in ("default", "paper"):
            g, a = ratio(abff[label]["geo"], r6["geo"]), ratio(abff[label]["ari"], r6["ari"])
            verdict = (
                "better than AF(1e-6) in both means"
                if g < 1 and a < 1
                else "worse than AF(1e-6) in both means"
                if g >= 1 and a >= 1
                else f"better in the {'geometric' if g < 1 else 'arithmetic'} mean only"
            )
            lo, hi, most = leave_one_out(abff[label]["G"], r6["G"], names)
            md.append(
                f"- `normalize_sums={normalize}`, ABFF {label}: ABFF/AF(1e-6) = {fr(g)} (geo), "
                f"{fr(a)} (ari) — ABFF is {verdict} (paper: 0.705 geo). Leaving one shape out, "
                f"the geo ratio ranges {fr(lo)}–{fr(hi)} (most influential shape: {most}).\n"
            )
        # the smallest w2 below which AF always has additional branches
        free = [
            i
            for i, r in enumerate(rows)
            if r["cab"] == 0 and all(q["cab"] > 0 for q in rows[i + 1 :])
        ]
        if free:
            r0 = rows[free[0]]
            md.append(
                f"- `normalize_sums={normalize}`: below w2 = {fmt_w2(r0['w2'])} AF always has "
                "additional "
                "branches; there ABFF default / AF = "
                f"{fr(ratio(abff['default']['geo'], r0['geo']))} (geo), "
                f"{fr(ratio(abff['default']['ari'], r0['ari']))} (ari), ABFF paper / AF = "
                f"{fr(ratio(abff['paper']['geo'], r0['geo']))} (geo), "
                f"{fr(ratio(abff['paper']['ari'], r0['ari']))} (ari) (paper: 4.4e-5, ratio "
                "0.163).\n"
            )
        for label in ("default", "paper"):
            better = [r for r in rows if r["geo"] < abff[label]["geo"]]
            if better:
                rb = max(better, key=lambda r: r["w2"])
                md.append(
                    f"- `normalize_sums={normalize}`: AF's GAG-geo first drops below ABFF "
                    f"{label}'s at "
                    f"w2 = {fmt_w2(rb['w2'])}, where C_AB = {rb['cab']} (paper: 1.2e-7 with C_AB "
                    "= 5).\n"
                )
            else:
                md.append(
                    f"- `normalize_sums={normalize}`: AF's GAG-geo never drops below ABFF "
                    f"{label}'s "
                    "on this w2 range.\n"
                )
        stray = [r for r in rows if r["cab"] and r["w2"] >= 1e-5]
        if stray:
            md.append(
                f"- `normalize_sums={normalize}`: additional branches even at large w2: "
                + "; ".join(f"w2={fmt_w2(r['w2'])}: {', '.join(r['with_'])}" for r in stray)
                + ".\n"
            )
    exact = [n for n in names if abff["default"]["G"][n] < 1e-4]
    if exact:
        md.append(
            "- The geometric mean is dominated by shapes fitted almost exactly (ABFF default G < "
            "1e-4, "
            f"i.e. RMS distance < 1e-5 of the unit square): {', '.join(exact)} "
            f"({', '.join(fmt(abff['default']['G'][n], 2) for n in exact)}). Our shapes are exact "
            "analytic outlines (circles are nearly representable by the splines; leftcycle has 54 "
            "points "
            "for 289 coefficients), unlike the paper's point sets, so our absolute G are far "
            "below the "
            "paper's and geometric-mean ratios are extreme; read the arithmetic means and the "
            "per-shape Table 3 as well.\n"
        )
    for label in ("default", "paper"):
        if abff[label]["branches"]:
            md.append(
                f"- **ABFF {label} has additional branches on {abff[label]['branches']} shapes**, "
                "contradicting the paper's claim.\n"
            )
        else:
            md.append(
                f"- ABFF {label}: no additional branch on any of the 16 shapes, as the paper "
                "claims.\n"
            )
    md.append("\n![Table 1 plot](table1.png)\n")
    (outdir / "table1.md").write_text("".join(md))
    plot_table1(variants, abff, outdir / "table1.png")
    return dict(variants=variants, abff=abff, best=best, dist=dist)


def plot_table1(variants, abff, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 6), sharey=True)
    w2 = np.array(T1_W2)
    for ax, (normalize, rows) in zip(axes, variants.items(), strict=True):
        ax.loglog(w2, [r["geo"] for r in rows], "o-", color="C0", label="AF GAG (geometric mean)")
        ax.loglog(
            w2, [r["ari"] for r in rows], "s--", color="C0", alpha=0.6, label="AF mean (arithmetic)"
        )
        ax.loglog(w2, [PAPER_T1[w][0] for w in T1_W2], "x:", color="grey", label="paper AF GAG")
        ax.axhline(abff["default"]["geo"], color="C3", label="ABFF default, geometric mean")
        ax.axhline(
            abff["default"]["ari"], color="C3", ls="--", alpha=0.6, label="ABFF default, arithmetic"
        )
        ax.axhline(abff["paper"]["geo"], color="C2", label="ABFF paper strategy, geometric")
        ax.axhline(
            abff["paper"]["ari"],
            color="C2",
            ls="--",
            alpha=0.6,
            label="ABFF paper strategy, arithmetic",
        )
        ax.axhline(PAPER_T1_ABFF, color="grey", ls="-.", label="paper ABFF GAG")
        ax.set_xlabel("w2")
        ax.set_title(f"AF normalize_sums={normalize}")
        ax.grid(True, which="major", alpha=0.3)
        ax2 = ax.twinx()
        ax2.step(w2, [r["cab"] for r in rows], where="mid", color="C1", lw=2, label="C_AB ours")
        ax2.step(
            w2, [PAPER_T1[w][2] for w in T1_W2], where="mid", color="C1", ls=":", label="C_AB paper"
        )
        ax2.set_ylim(-0.5, 16.5)
        ax2.set_ylabel("C_AB (shapes with additional branches)", color="C1")
        ax.set_xlim(3e-2, 3e-12)  # w2 decreasing to the right, as in the paper's table
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
    axes[0].set_ylabel("G over the 16 shapes (units of 1e-6)")
    fig.suptitle("Table 1 analogue: K=3, m=n=17, w1=1e-4 (w2 decreasing to the right)")
    fig.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower center", ncol=5)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------
# Table 3
# --------------------------------------------------------------------------
T3_COLUMNS = [(f"AF {fmt_w2(w)}", "af", dict(w2=w)) for w in T3_W2] + [
    ("ABFF default", "abff", dict(strategy=GEOMETRIC_STRATEGY)),
    ("ABFF default, distance start", "abff", dict(strategy=GEOMETRIC_STRATEGY, start="distance")),
    ("ABFF sweeps", "abff", dict(strategy=SWEEPS_STRATEGY)),
    ("ABFF local", "abff", dict(strategy=LOCAL_STRATEGY)),
    ("ABFF paper", "abff", dict(strategy=PAPER_STRATEGY)),
    ("DFF", "dff", {}),
]


def table3(fits: FitCache, outdir: Path, orders) -> dict:
    md = ["# Table 3 analogue: per-shape geometric error\n"]
    md.append(
        f"m = n = {SIZE[0]}, w1 = {OMEGA1:g}; AF with `normalize_sums=False` (the package default; "
        "Table 1 shows both readings). G = mean squared distance of the raw points to the curve, "
        "units 1e-6. `*`: the fit has additional branches (`?`: branch count not certified). "
        "GAG-geo: geometric mean over the shapes (the paper's GAG); mean-ari: arithmetic mean. "
        "ABFF default = `GEOMETRIC_STRATEGY` (sweep rounds on geometric residuals with exact "
        "Levenberg–Marquardt steps, guarded, cycles until they stop paying); ABFF sweeps = "
        "`SWEEPS_STRATEGY` (the same without exact steps: the default of the second session); "
        "ABFF local = `LOCAL_STRATEGY` (the paper's hybrid "
        "cycle of point rounds on geometric residuals, the first session's default); "
        "ABFF paper = the paper's 6-round hybrid exactly.\n"
    )
    summary = {}
    findings = []
    for K in orders:
        t0 = time.perf_counter()
        cols = {
            label: {n: fits.get(n, meth, K, **kw) for n in PAPER_SHAPES + EXTRA_SHAPES}
            for label, meth, kw in T3_COLUMNS
        }
        af6n = {n: fits.get(n, "af", K, w2=1e-6, normalize=True) for n in PAPER_SHAPES}
        log(f"table3: K={K} in {time.perf_counter() - t0:.1f} s")
        labels = [c[0] for c in T3_COLUMNS]
        md.append(f"\n## K = {K}\n\n### The 16 paper shapes\n")
        rows = [[n] + [cols[lab][n].cell() for lab in labels] for n in PAPER_SHAPES]
        means = {
            lab: (
                gmean([cols[lab][n].G for n in PAPER_SHAPES]),
                amean([cols[lab][n].G for n in PAPER_SHAPES]),
            )
            for lab in labels
        }
        rows.append(["**GAG-geo**"] + [f"**{fmt(means[lab][0])}**" for lab in labels])
        rows.append(["mean-ari"] + [fmt(means[lab][1]) for lab in labels])
        nbr = {lab: sum(cols[lab][n].additional > 0 for n in PAPER_SHAPES) for lab in labels}
        rows.append(["shapes with extra branches"] + [str(nbr[lab]) for lab in labels])
        md.append(table(["shape"] + labels, rows))

        md.append("\n### Extra shapes (not in the paper)\n")
        rows = [[n] + [cols[lab][n].cell() for lab in labels] for n in EXTRA_SHAPES]
        rows.append(
            ["GAG-geo"] + [fmt(gmean([cols[lab][n].G for n in EXTRA_SHAPES])) for lab in labels]
        )
        rows.append(
            ["mean-ari"] + [fmt(amean([cols[lab][n].G for n in EXTRA_SHAPES])) for lab in labels]
        )
        md.append(table(["shape"] + labels, rows))

        # headline ratios
        pap = PAPER_T3[K]
        pgeo = [gmean([pap[n][i] for n in PAPER_SHAPES]) for i in range(5)]
        pari = [amean([pap[n][i] for n in PAPER_SHAPES]) for i in range(5)]
        af6 = means["AF 1e-6"]
        af6n_m = (gmean([f.G for f in af6n.values()]), amean([f.G for f in af6n.values()]))
        lines = []
        for lab in ("ABFF default", "ABFF sweeps", "ABFF local", "ABFF paper"):
            g, a = means[lab]
            lines.append(
                [
                    lab,
                    "AF 1e-6",
                    f"{fr(ratio(g, af6[0]))}",
                    f"{fr(ratio(a, af6[1]))}",
                    f"{fr(ratio(pgeo[3], pgeo[1]))}",
                    f"{fr(ratio(pari[3], pari[1]))}",
                ]
            )
            lines.append(
                [
                    lab,
                    "AF 1e-6 (normalize_sums=True)",
                    f"{fr(ratio(g, af6n_m[0]))}",
                    f"{fr(ratio(a, af6n_m[1]))}",
                    "",
                    "",
                ]
            )
            lines.append(
                [
                    lab,
                    "DFF",
                    f"{fr(ratio(g, means['DFF'][0]))}",
                    f"{fr(ratio(a, means['DFF'][1]))}",
                    f"{ratio(pgeo[3], pgeo[4]):.3g}",
                    f"{ratio(pari[3], pari[4]):.3g}",
                ]
            )
        md.append(f"\n### Headline ratios, K = {K} (16 paper shapes)\n")
        md.append(
            table(
                ["numerator", "denominator", "ours geo", "ours ari", "paper geo", "paper ari"],
                lines,
            )
        )
        md.append(
            "\n(Paper ratios computed from its Table 3 columns, both means; its table prints GAG "
            f"{PAPER_T3_GAG[K]} for AF 1e-8, AF 1e-6, AF 1e-4, ABFF, DFF.)\n"
        )
        nbr_n = sum(f.additional > 0 for f in af6n.values())
        md.append(
            "\nShapes with additional branches: "
            + ", ".join(f"{lab}: {nbr[lab]}" for lab in labels)
            + f", AF 1e-6 normalize_sums=True: {nbr_n}.\n"
        )
        wins = sum(cols["ABFF default"][n].G < cols["AF 1e-6"][n].G for n in PAPER_SHAPES)
        paper_wins = sum(pap[n][3] < pap[n][1] for n in PAPER_SHAPES)
        af6G = {n: cols["AF 1e-6"][n].G for n in PAPER_SHAPES}
        for lab in ("ABFF default", "ABFF sweeps", "ABFF local", "ABFF paper"):
            G = {n: cols[lab][n].G for n in PAPER_SHAPES}
            g, a = means[lab]
            w = sum(G[n] < af6G[n] for n in PAPER_SHAPES)
            top = sorted(PAPER_SHAPES, key=lambda n: ratio(G[n], af6G[n]))[-3:][::-1]
            lo, hi, most = leave_one_out(G, af6G, PAPER_SHAPES)
            verdict = (
                "better than AF(1e-6) in both means"
                if g < af6[0] and a < af6[1]
                else "**worse than AF(1e-6) in both means, contradicting the paper**"
                if g >= af6[0] and a >= af6[1]
                else "better in the geometric mean only, **worse in the arithmetic mean**"
                if g < af6[0]
                else "**worse in the geometric mean (the paper's GAG)**, "
                "better in the arithmetic mean"
            )
            findings.append(
                f"- K = {K}, {lab}: ABFF/AF(1e-6) = {fr(ratio(g, af6[0]))} (geo), "
                f"{fr(ratio(a, af6[1]))} (ari) "
                f"— {verdict}; paper {fr(ratio(pgeo[3], pgeo[1]))} (geo, from its columns; "
                f"{fr(PAPER_T3_GAG[K][3] / PAPER_T3_GAG[K][1])} from its printed GAG row), "
                f"{fr(ratio(pari[3], pari[1]))} (ari). It beats AF(1e-6) on {w} of 16 shapes "
                "(paper's ABFF: "
                f"{paper_wins} of 16); largest ratios to AF(1e-6): "
                + ", ".join(f"{n} (x{fr(ratio(G[n], af6G[n]))})" for n in top)
                + f". Leaving one shape out, the geo ratio ranges {fr(lo)}–{fr(hi)} (most "
                f"influential: {most}).\n"
            )
        findings.append(
            f"- K = {K}: our DFF is far more precise than the paper's (GAG-geo "
            f"{fmt(means['DFF'][0])} vs "
            f"{fmt(pgeo[4])}), so ABFF/DFF ratios are not comparable with the paper's in size.\n"
            if means["DFF"][0] < 0.1 * pgeo[4]
            else f"- K = {K}: DFF GAG-geo {fmt(means['DFF'][0])} vs the paper's {fmt(pgeo[4])}.\n"
        )
        for lab in ("ABFF default", "ABFF sweeps", "ABFF local", "ABFF paper", "DFF"):
            bad = [n for n in PAPER_SHAPES + EXTRA_SHAPES if cols[lab][n].additional]
            if bad:
                why = []
                for n in bad:
                    init = cols[lab][n].report.initial_branches
                    why.append(
                        f"{n} (its DFF start already has {init} components)"
                        if init and init > 1
                        else n
                    )
                findings.append(
                    f"- K = {K}: **{lab} has additional branches on {', '.join(why)}**"
                    + (
                        " — in the paper set, contradicting the paper's claim"
                        if set(bad) & set(PAPER_SHAPES)
                        else " (extra shape only)"
                    )
                    + ".\n"
                )
            else:
                findings.append(f"- K = {K}: {lab} has no additional branch on any shape.\n")
        unc = [
            f"{lab} on {n}"
            for lab in labels
            for n in PAPER_SHAPES + EXTRA_SHAPES
            if not cols[lab][n].certified
        ]
        if unc:
            findings.append(
                f"- K = {K}: branch count not certified (sampled only) for: {', '.join(unc)}.\n"
            )

        # side-by-side with the paper
        md.append(f"\n### Beside the paper's Table 3, K = {K}\n")
        md.append(
            "Our shapes are our own parametrisations of the paper's shape names, not its point "
            "sets: "
            "comparable in kind only. Paper ABFF beside both of our ABFF strategies.\n\n"
        )
        header = [
            "shape",
            "AF 1e-8 paper",
            "ours",
            "AF 1e-6 paper",
            "ours",
            "AF 1e-4 paper",
            "ours",
            "ABFF paper",
            "ours (paper strat.)",
            "ours (default)",
            "DFF paper",
            "ours",
        ]
        rows = []
        for n in PAPER_SHAPES:
            p = pap[n]
            rows.append(
                [
                    n,
                    fmt(p[0]),
                    cols["AF 1e-8"][n].cell(),
                    fmt(p[1]),
                    cols["AF 1e-6"][n].cell(),
                    fmt(p[2]),
                    cols["AF 1e-4"][n].cell(),
                    fmt(p[3]),
                    cols["ABFF paper"][n].cell(),
                    cols["ABFF default"][n].cell(),
                    fmt(p[4]),
                    cols["DFF"][n].cell(),
                ]
            )
        for tag, pm, idx in (("GAG-geo", pgeo, 0), ("mean-ari", pari, 1)):
            m = {lab: means[lab][idx] for lab in labels}
            rows.append(
                [
                    f"**{tag}**",
                    fmt(pm[0]),
                    fmt(m["AF 1e-8"]),
                    fmt(pm[1]),
                    fmt(m["AF 1e-6"]),
                    fmt(pm[2]),
                    fmt(m["AF 1e-4"]),
                    fmt(pm[3]),
                    fmt(m["ABFF paper"]),
                    fmt(m["ABFF default"]),
                    fmt(pm[4]),
                    fmt(m["DFF"]),
                ]
            )
        md.append(table(header, rows))
        summary[K] = dict(
            means=means,
            af6n=af6n_m,
            nbr=nbr,
            nbr_af6n=nbr_n,
            paper_geo=pgeo,
            paper_ari=pari,
            wins=wins,
        )
    md.append("\n## Findings\n")
    md.extend(findings)
    (outdir / "table3.md").write_text("".join(md))
    return summary


# --------------------------------------------------------------------------
# Table 2 (calibration fatigue)
# --------------------------------------------------------------------------
T2_METHODS = [
    ("1O", "modify"),
    ("1I", "modify"),
    ("1H", "modify"),
    ("1R", "modify"),
    ("2O", "modify"),
    ("2I", "modify"),
    ("2IO", "discard"),
    ("4IIOO", "discard"),
    ("4IOLR", "discard"),
    ("M", "discard"),
]


def fatigue_round(r) -> str:
    """Fatigue "after round i": i is the last round with r_i >= 1.25, so that every later
    ratio is below the paper's threshold (on the paper's own Table 2 this agrees with
    "the first round below 1.25")."""
    above = [i + 1 for i, v in enumerate(r) if np.isfinite(v) and v >= FATIGUE]
    if not above:
        return "from the start"
    return "not within 6" if above[-1] == len(r) else f"after {above[-1]}"


def _hybrid_verdict(hy, geo_best, geo_name, ari_best, ari_name) -> str:
    """Does the hybrid beat the best single method, in each mean of G after 6 rounds?"""
    geo_ok = hy["total"] > geo_best["total"]
    ari_ok = hy["ari6"] < ari_best["ari6"]
    if geo_ok and ari_ok:
        return "The hybrid beats every single method in both means, as in the paper."
    parts = [
        f"In the geometric mean of G the hybrid {'beats' if geo_ok else '**loses to**'} {geo_name}",
        f"in the arithmetic mean it {'beats' if ari_ok else '**loses to**'} {ari_name}",
    ]
    return "; ".join(parts) + " (the paper: the hybrid is best)."


def _means_without(per_shape: np.ndarray, keep) -> str:
    return ", ".join(f"{amean(per_shape[keep, i]):.2f}" for i in range(per_shape.shape[1]))


def table2(fits: FitCache, outdir: Path) -> dict:
    md = ["# Table 2 analogue: calibration fatigue\n"]
    md.append(
        f"K = 3, m = n = {SIZE[0]}, the 16 paper shapes. Each selection method alone for 6 rounds "
        "(one cycle "
        "of 6 identical rounds, the decision the paper's Table 2 gives it; 2O and 2I are not in "
        "the paper's "
        "table and are run with *modify*), dynamic order, all influenced points, and the paper's "
        "hybrid "
        "(`PAPER_STRATEGY`). r_i = G before round i / G after round i, with G the true geometric "
        "error "
        "(`track_error=True`); G before round 1 is the DFF fit's G. Per round we give the "
        "arithmetic mean of "
        "the per-shape ratios (as the paper) and their geometric mean. A round undone by the "
        "topology check "
        "counts as r = 1. *Total* = G_DFF / G after round 6 (geometric mean over shapes); *GAG-6* "
        "= "
        'geometric mean of G after round 6 (units 1e-6). Fatigue "after i": '
        "r_i is the last mean ratio "
        "at or above 1.25 (the paper's threshold); on the paper's own table this is the same as "
        "the first "
        "round below 1.25.\n"
    )
    dff = {n: fits.get(n, "dff", 3).G for n in PAPER_SHAPES}
    out = {}
    for geometric in (False, True):
        t0 = time.perf_counter()
        entries = [(m, d, fatigue_strategy(m, d, geometric)) for m, d in T2_METHODS]
        entries.append(("hybrid", "mixed", HYBRID_GEO if geometric else PAPER_STRATEGY))
        rows, res = [], {}
        for method, decision, strat in entries:
            per_shape = []
            reverted = rolled = 0
            g6 = []
            for n in PAPER_SHAPES:
                f = fits.get(n, "abff", 3, strategy=strat)
                G = [dff[n]] + [r.geometric_error / UNIT for r in f.report.rounds]
                G = G[:7] + [G[-1]] * (7 - len(G))  # a stopped calibration keeps its last G
                per_shape.append([G[i] / G[i + 1] if G[i + 1] > 0 else math.nan for i in range(6)])
                reverted += sum(r.reverted for r in f.report.rounds)
                rolled += f.report.rolled_back_rounds
                g6.append(G[6])
            per_shape = np.array(per_shape)
            imax = np.unravel_index(np.nanargmax(per_shape), per_shape.shape)
            outlier = (PAPER_SHAPES[imax[0]], int(imax[1]) + 1, float(per_shape[imax]))
            ari = [amean(per_shape[:, i]) for i in range(6)]
            geo = [gmean(per_shape[:, i]) for i in range(6)]
            total = gmean([dff[n] / g for n, g in zip(PAPER_SHAPES, g6, strict=True)])
            res[method] = dict(
                ari=ari,
                geo=geo,
                total=total,
                gag6=gmean(g6),
                ari6=amean(g6),
                reverted=reverted,
                rolled=rolled,
                decision=decision,
                outlier=outlier,
                per_shape=per_shape,
                worse=int(np.sum(per_shape < 1 - 1e-9)),
            )
            paper = PAPER_T2.get(method)
            extra = (
                f"{reverted} rounds undone"
                + (f", {rolled} rolled back" if rolled else "")
                + f"; largest r: {outlier[0]} r{outlier[1]} = {fmt(outlier[2], 3)}"
                + f"; {res[method]['worse']} of 96 rounds made G worse"
            )
            rows.append(
                [
                    f"**{method}**",
                    decision,
                    "ours, ari",
                    *[f"{v:.3f}" for v in ari],
                    fatigue_round(ari),
                    f"{total:.3g}",
                    fmt(gmean(g6)),
                    extra,
                ]
            )
            rows.append(
                ["", "", "ours, geo", *[f"{v:.3f}" for v in geo], fatigue_round(geo), "", "", ""]
            )
            if paper:
                rows.append(
                    [
                        "",
                        paper[0],
                        "paper",
                        *[f"{v:.3f}" for v in paper[1]],
                        fatigue_round(paper[1]),
                        f"{np.prod(paper[1]):.3g}*",
                        "",
                        "",
                    ]
                )
        log(
            f"table2: {'geometric' if geometric else 'algebraic'} objective in "
            f"{time.perf_counter() - t0:.1f} s"
        )
        title = (
            "Geometric objective (ours: `distance='geometric'`, damping 1e-4, guard)"
            if geometric
            else "Algebraic objective (the paper's)"
        )
        md.append(f"\n## {title}\n\n")
        md.append(
            table(
                [
                    "method",
                    "decision",
                    "source",
                    "r1",
                    "r2",
                    "r3",
                    "r4",
                    "r5",
                    "r6",
                    "fatigue",
                    "total",
                    "GAG-6",
                    "notes",
                ],
                rows,
            )
        )
        out["geometric" if geometric else "algebraic"] = res
    md.append(
        "\n`*` paper total: product of its mean ratios (an approximation; the paper gives no "
        "total).\n"
    )

    # findings
    md.append("\n## Findings\n")
    for obj, res in out.items():
        singles = {m: v for m, v in res.items() if m != "hybrid"}
        best = max(singles, key=lambda m: singles[m]["total"])
        best_ari = min(singles, key=lambda m: singles[m]["ari6"])
        worst = min(singles, key=lambda m: singles[m]["total"])
        hy = res["hybrid"]
        md.append(
            f"- {obj} objective: hybrid total improvement x{hy['total']:.3g} (GAG-6 "
            f"{fmt(hy['gag6'])}, "
            f"mean-ari {fmt(hy['ari6'])}); best single method {best} x{singles[best]['total']:.3g} "
            f"(GAG-6 {fmt(singles[best]['gag6'])}; lowest mean-ari after 6 rounds: {best_ari} "
            f"{fmt(singles[best_ari]['ari6'])}), poorest {worst} x{singles[worst]['total']:.3g} "
            "(paper: poorest 1I, best 4IIOO and 4IOLR). "
            + _hybrid_verdict(hy, singles[best], best, singles[best_ari], best_ari)
            + "\n"
        )
        md.append(
            f"- {obj} objective: fatigue (last round with mean r_i >= 1.25; arithmetic / "
            "geometric mean of "
            "ratios) — "
            + ", ".join(
                f"{m} {fatigue_round(v['ari'])} / {fatigue_round(v['geo'])}" for m, v in res.items()
            )
            + "; paper (arithmetic): "
            + ", ".join(f"{m} {fatigue_round(v[1])}" for m, v in PAPER_T2.items())
            + ".\n"
        )
        anti = max(singles, key=lambda m: singles[m]["geo"][3])
        md.append(
            f"- {obj} objective: the single method with the largest r_4 (most anti-fatigue, "
            "geometric mean "
            f"of ratios) is {anti} ({singles[anti]['geo'][3]:.3f}; arithmetic "
            f"{singles[anti]['ari'][3]:.3f}); "
            "paper: 1R (1.390).\n"
        )
        names = [v["outlier"][0] for v in res.values()]
        dom = max(set(names), key=names.count)
        keep = [i for i, n in enumerate(PAPER_SHAPES) if n != dom]
        md.append(
            f"- {obj} objective: the largest single ratio comes from {dom} for {names.count(dom)} "
            "of "
            f"{len(names)} strategies (it dominates the arithmetic means). Without {dom}, mean "
            "r_1..r_6: "
            + "; ".join(
                f"{m} [{_means_without(v['per_shape'], keep)}]"
                for m, v in res.items()
                if m in ("hybrid", best, "1R", "4IIOO")
            )
            + ".\n"
        )
        worse = {m: v["worse"] for m, v in res.items() if v["worse"]}
        if worse:
            md.append(
                f"- {obj} objective: rounds that made the true G worse (r < 1, out of 96 per "
                "strategy): "
                + ", ".join(f"{m} {w}" for m, w in worse.items())
                + ". The calibration minimises an algebraic or first-order error, not G itself.\n"
            )
    a, g = out["algebraic"]["hybrid"], out["geometric"]["hybrid"]
    md.append(
        f"- Hybrid after 6 rounds: algebraic GAG-geo {fmt(a['gag6'])} / mean-ari {fmt(a['ari6'])}, "
        f"geometric GAG-geo {fmt(g['gag6'])} / mean-ari {fmt(g['ari6'])}.\n"
    )
    md.append("\n![Table 2 plot](table2.png)\n")
    (outdir / "table2.md").write_text("".join(md))
    plot_table2(out, outdir / "table2.png")
    return out


def plot_table2(out, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), sharey="row", sharex=True)
    rounds = np.arange(1, 7)
    names = [m for m, _ in T2_METHODS] + ["hybrid"]
    colours = {m: f"C{i % 10}" for i, m in enumerate(names)}
    panels = [
        (axes[0, 0], "paper (algebraic), arithmetic mean", {m: v[1] for m, v in PAPER_T2.items()}),
        (
            axes[0, 1],
            "ours, algebraic objective, arithmetic mean",
            {m: v["ari"] for m, v in out["algebraic"].items()},
        ),
        (
            axes[0, 2],
            "ours, geometric objective, arithmetic mean",
            {m: v["ari"] for m, v in out["geometric"].items()},
        ),
        (
            axes[1, 1],
            "ours, algebraic objective, geometric mean",
            {m: v["geo"] for m, v in out["algebraic"].items()},
        ),
        (
            axes[1, 2],
            "ours, geometric objective, geometric mean",
            {m: v["geo"] for m, v in out["geometric"].items()},
        ),
    ]
    for ax, title, data in panels:
        for m, r in data.items():
            ax.semilogy(
                rounds,
                r,
                "o-",
                color="k" if m == "hybrid" else colours[m],
                lw=2.5 if m == "hybrid" else 1.2,
                label=m,
            )
        ax.axhline(FATIGUE, color="grey", ls=":", label="fatigue 1.25")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("round i")
    axes[0, 0].set_ylabel("mean r_i over the 16 shapes")
    axes[1, 1].set_ylabel("mean r_i over the 16 shapes")
    axes[1, 1].tick_params(labelleft=True)
    h, lab = axes[0, 1].get_legend_handles_labels()
    axes[1, 0].axis("off")
    axes[1, 0].legend(h, lab, ncol=2, loc="center", title="selection method")
    fig.suptitle(
        "Table 2 analogue: calibration fatigue, r_i = G before / G after round i (K=3, m=n=17)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------
# Figures 4-6
# --------------------------------------------------------------------------
def figures(fits: FitCache, outdir: Path) -> dict:
    import cv2

    from abff_vtk.interop import draw_fit

    panels_spec = [(f"AF w2={fmt_w2(w)}", "af", dict(w2=w)) for w in FIG_W2] + [
        ("ABFF (default)", "abff", dict(strategy=GEOMETRIC_STRATEGY)),
        ("DFF", "dff", {}),
    ]
    md = [
        "# Figures 4-6 analogue\n\nK = 3, m = n = 17, w1 = 1e-4, AF with `normalize_sums=False`. "
        "Main branch blue, additional branches red, raw points grey. G in units of 1e-6.\n"
    ]
    info = {}
    for name in FIG_SHAPES:
        t0 = time.perf_counter()
        pts = fits.shapes[name].points
        pics, rows = [], []
        for label, meth, kw in panels_spec:
            f = fits.get(name, meth, 3, **kw)
            pic = draw_fit(f.result.curve, pts, size=380, branches=f.report.branches)
            band = np.full((56, pic.shape[1], 3), 255, np.uint8)
            cv2.putText(
                band, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA
            )
            extra = (
                f", +{f.additional} branch{'es' if f.additional > 1 else ''}"
                if f.additional
                else ""
            )
            colour = (28, 26, 228) if f.additional else (0, 0, 0)
            cv2.putText(
                band,
                f"G={f.G * UNIT:.3g}{extra}",
                (8, 46),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5,
                colour,
                1,
                cv2.LINE_AA,
            )
            pics.append(np.vstack([band, pic]))
            rows.append([label, f.cell(), str(f.report.branches.count), str(f.additional)])
        h = max(p.shape[0] for p in pics)
        pics = [
            np.vstack([p, np.full((h - p.shape[0], p.shape[1], 3), 255, np.uint8)]) for p in pics
        ]
        sep = np.full((h, 6, 3), 200, np.uint8)
        row = np.hstack(sum(([p, sep] for p in pics), [])[:-1])
        title = np.full((34, row.shape[1], 3), 255, np.uint8)
        cv2.putText(
            title,
            f"{name}: AF, ABFF and DFF (K=3, 17x17)",
            (8, 24),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.7,
            (0, 0, 0),
            2,
            cv2.LINE_AA,
        )
        out = outdir / f"figures_{name}.png"
        cv2.imwrite(str(out), np.vstack([title, row]))
        md.append(f"\n## {name}\n\n![{name}](figures_{name}.png)\n\n")
        md.append(table(["panel", "G (1e-6)", "branches", "additional"], rows))
        info[name] = rows
        log(f"figures: {name} in {time.perf_counter() - t0:.1f} s")
    (outdir / "figures.md").write_text("".join(md))
    return info


# --------------------------------------------------------------------------
# Index
# --------------------------------------------------------------------------
def git_commit() -> str:
    """Short commit of the checkout, and the package files with uncommitted changes."""
    root = Path(__file__).resolve().parent.parent
    try:
        run = dict(cwd=root, capture_output=True, text=True, timeout=10)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "abff_vtk"], **run
        ).stdout.split()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not head:
        return "unknown"
    changed = [f for f in dirty if f.startswith("abff_vtk/")]
    return head + (f" with uncommitted changes to {', '.join(changed)}" if changed else "")


def write_index(outdir: Path, argv, timings, t1, t3, t2, total, nfits, fit_seconds) -> None:
    md = ["# ABFF against the paper's tables\n\n"]
    md.append(
        f"Generated by `benchmarks/paper_tables.py` on {datetime.date.today().isoformat()}.\n\n"
        f"- command: `{' '.join(['python', 'benchmarks/paper_tables.py'] + list(argv))}`\n"
        f"- machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs; Python {platform.python_version()}, numpy {np.__version__}\n"
        f"- abff_vtk {abff_vtk.__version__}, commit {git_commit()}\n"
        f"- run time: {total:.0f} s in total ({nfits} fits, {fit_seconds:.0f} s inside `fit`); "
        + ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
        + "\n\n"
    )
    md.append(
        "All G in units of 1e-6 on the built-in shapes (unit square, like the paper's); "
        "GAG-geo = geometric mean over shapes (the paper's GAG), mean-ari = arithmetic mean. "
        "Our shapes are our own parametrisations of the paper's names: comparable in kind only.\n\n"
    )
    md.append("| file | content |\n|---|---|\n")
    files = [
        (
            "table1.md",
            "Table 1 analogue: AF's GAG and branch count against w2, ABFF/AF ratios "
            "([plot](table1.png))",
        ),
        (
            "table3.md",
            "Table 3 analogue: per-shape G of AF, ABFF, DFF for K = 3 and 4, beside the paper's",
        ),
        (
            "table2.md",
            "Table 2 analogue: calibration fatigue, algebraic and geometric objectives "
            "([plot](table2.png))",
        ),
        (
            "figures.md",
            "Figs. 4-6 analogue: " + ", ".join(f"[{n}](figures_{n}.png)" for n in FIG_SHAPES),
        ),
    ]
    for f, text in files:
        if (outdir / f).exists():
            md.append(f"| [{f}]({f}) | {text} |\n")
    ours = {f for f, _ in files} | {"README.md"}
    others = sorted(f.name for f in outdir.glob("*.md") if f.name not in ours)
    if others:
        md.append(
            "\nOther results in this folder (not written by this script): "
            + ", ".join(f"[{f}]({f})" for f in others)
            + ".\n"
        )
    md.append("\n## Headlines\n\n")
    if t1:
        for v, rows in t1["variants"].items():
            r6 = next(r for r in rows if r["w2"] == 1e-6)
            md.append(
                f"- Table 1, AF `normalize_sums={v}`: C_AB {[r['cab'] for r in rows]} "
                f"(paper {[PAPER_T1[w][2] for w in T1_W2]}); ABFF default/AF(1e-6) = "
                f"{fr(ratio(t1['abff']['default']['geo'], r6['geo']))} geo, "
                f"{fr(ratio(t1['abff']['default']['ari'], r6['ari']))} ari (paper 0.705 geo).\n"
            )
        md.append(
            f"- The `normalize_sums={t1['best']}` reading is closer to the paper's C_AB trend.\n"
        )
    if t3:
        for K, s in t3.items():
            m = s["means"]
            md.append(
                f"- Table 3, K = {K}: ABFF default/AF(1e-6) = "
                f"{fr(ratio(m['ABFF default'][0], m['AF 1e-6'][0]))} geo, "
                f"{fr(ratio(m['ABFF default'][1], m['AF 1e-6'][1]))} ari (paper "
                f"{fr(ratio(s['paper_geo'][3], s['paper_geo'][1]))} geo, "
                f"{fr(ratio(s['paper_ari'][3], s['paper_ari'][1]))} ari); "
                f"ABFF paper/AF(1e-6) = {fr(ratio(m['ABFF paper'][0], m['AF 1e-6'][0]))} geo, "
                f"{fr(ratio(m['ABFF paper'][1], m['AF 1e-6'][1]))} ari; "
                f"ABFF default/DFF = {ratio(m['ABFF default'][0], m['DFF'][0]):.3g} geo, "
                f"{ratio(m['ABFF default'][1], m['DFF'][1]):.3g} ari; shapes with additional "
                "branches: " + ", ".join(f"{k} {v}" for k, v in s["nbr"].items()) + ".\n"
            )
    if t2:
        for obj, res in t2.items():
            hy = res["hybrid"]
            best = max((k for k in res if k != "hybrid"), key=lambda k: res[k]["total"])
            md.append(
                f"- Table 2, {obj} objective: hybrid r = {[round(v, 2) for v in hy['ari']]}, total "
                f"x{hy['total']:.3g}; best single method {best} x{res[best]['total']:.3g}.\n"
            )
    (outdir / "README.md").write_text("".join(md))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("outdir", type=Path, help="folder for the Markdown tables and PNGs")
    parser.add_argument(
        "--orders",
        type=int,
        nargs="+",
        default=[3, 4],
        choices=[3, 4],
        help="B-spline orders K of Table 3 (Tables 1, 2 and the figures are K = 3)",
    )
    parser.add_argument(
        "--sections",
        nargs="+",
        default=list(SECTIONS),
        choices=SECTIONS,
        help="what to compute (default: everything)",
    )
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    fits = FitCache(shape_suite(PAPER_SHAPES + EXTRA_SHAPES))
    timings, t1, t3, t2 = {}, None, None, None
    for section in SECTIONS:
        if section not in args.sections:
            continue
        t0 = time.perf_counter()
        log(f"{section} ...")
        if section == "table1":
            t1 = table1(fits, args.outdir)
        elif section == "table3":
            t3 = table3(fits, args.outdir, args.orders)
        elif section == "table2":
            t2 = table2(fits, args.outdir)
        else:
            figures(fits, args.outdir)
        timings[section] = time.perf_counter() - t0
        log(f"{section} done in {timings[section]:.1f} s ({len(fits.cache)} fits cached)")
    total = time.perf_counter() - t_start
    write_index(args.outdir, argv, timings, t1, t3, t2, total, len(fits.cache), fits.seconds)
    log(f"all done in {total:.1f} s; results in {args.outdir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
