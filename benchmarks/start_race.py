"""How many cycles the two starts of ``start="best"`` race before only the leader goes on.

The default ABFF calibrates two starts, the distance-field fit and the
algebraic one (:mod:`abff_vtk.fitting.starts`), and keeps the closer result.
Calibrating both to the end doubles the time; racing them a few cycles and
finishing only the leader (:data:`abff_vtk.fitting.fixed.RACE_CYCLES`) costs
less, and picks the other start's result where the lead changes later.

On the 96 shapes of ``benchmarks/precision_shapes.py`` (seed 2027, 17 x 17),
this script calibrates each start alone to the end (``ABFFOptions(start=...)``),
records the projected distance error of every round, and replays the race for
0 to 6 cycles (0: the algebraic start alone): how often the leader is not the
better start, the worst loss in G against the better one, how many shapes end
with G above AF(w2 = 1e-6)'s, the arithmetic and geometric means of G / AF,
and the calibration time the race would take against both in full.

    python benchmarks/start_race.py [--orders 3 4]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from precision_shapes import benchmark_shapes  # noqa: E402

import abff_vtk as av  # noqa: E402


def single_start(points: np.ndarray, order: int, start: str) -> dict:
    """One start calibrated to the end: G, seconds, rounds and their distance errors."""
    t0 = time.perf_counter()
    result = av.fit(points, order=order, size=17, options=av.ABFFOptions(start=start))
    seconds = time.perf_counter() - t0
    rounds = result.report.rounds
    errors = [np.inf if r.reverted else r.distance_error for r in rounds]
    return {"G": result.report.error.G, "seconds": seconds, "errors": errors}


def replay(rows: list[dict], cycles: int, rounds_per_cycle: int = 3) -> dict:
    """The race of ``cycles`` cycles replayed from the single-start runs."""
    wrong, losses, over, ratios, seconds = 0, [], [], [], 0.0
    for row in rows:
        d, a = row["distance"], row["algebraic"]
        if cycles == 0:
            pick = a
        else:
            head = rounds_per_cycle * cycles
            lead_d = min([np.inf, *d["errors"][:head]])
            lead_a = min([np.inf, *a["errors"][:head]])
            pick = a if lead_a < lead_d else d
        other = d if pick is a else a
        better = min(d["G"], a["G"])
        if pick["G"] > better * (1 + 1e-9):
            wrong += 1
            losses.append(pick["G"] / better)
        if pick["G"] > row["af"]:
            over.append(row["name"])
        ratios.append(pick["G"] / row["af"])
        share = min(1.0, rounds_per_cycle * cycles / max(len(other["errors"]), 1))
        seconds += pick["seconds"] + share * other["seconds"]
    return {
        "wrong": wrong, "worst_loss": max(losses, default=1.0), "over_af": over,
        "mean": float(np.mean(ratios)), "gmean": float(np.exp(np.mean(np.log(ratios)))),
        "seconds": seconds,
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orders", type=int, nargs="+", default=[3, 4])
    args = parser.parse_args(argv)
    shapes = benchmark_shapes(2027, 12, False)
    for order in args.orders:
        rows = []
        for shape in shapes:
            af = av.fit(shape.points, "af", order=order, size=17).report.error.G
            rows.append({
                "name": shape.name, "af": af,
                "distance": single_start(shape.points, order, "distance"),
                "algebraic": single_start(shape.points, order, "algebraic"),
            })  # fmt: skip
        both = sum(r["distance"]["seconds"] + r["algebraic"]["seconds"] for r in rows)
        print(f"\nK = {order}, {len(rows)} shapes; both starts in full: {both:.1f} s")
        print("| cycles | leader not the better | worst loss | G > AF | mean G/AF | gmean | s |")
        print("|---:|---:|---:|---:|---:|---:|---:|")
        for cycles in range(7):
            r = replay(rows, cycles)
            print(
                f"| {cycles} | {r['wrong']} | {r['worst_loss']:.3g} | {len(r['over_af'])} | "
                f"{r['mean']:.3f} | {r['gmean']:.4f} | {r['seconds']:.1f} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
