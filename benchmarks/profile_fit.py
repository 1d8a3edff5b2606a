"""Where a default fit's time goes, shape by shape: the start race, certified counts, rounds.

    python benchmarks/profile_fit.py [SHAPE ...]     # default: the slowest of the suite and cncv1

For each shape (K = 3, 17 x 17, ``fit(points, measure=False)``), cProfile's
cumulative times over 5 fits after a warm-up, as shares of the fit:

* *race*: ``fitting.fixed._raced`` less ``_finished``: the first ``RACE_CYCLES``
  cycles of both starts (the distance field and the algebraic fit), of which
  one is kept (0 where the distance field's start is not raced);
* *finish*: ``fitting.fixed._finished``, the kept start's cycles after the race
  (or the whole calibration when there is no race);
* *certify*: ``fitting.fixed.certify``, the certified branch counts of the
  cycles (inside and outside the race);
* *rounds*: ``Calibration.run_round``, the sweep rounds' kernels with their
  argument checks (``abff_vtk._native``).

cProfile adds a little to every Python call, so the shares are a guide to
where to look, not timings (those are in ``benchmarks/speed.py``).
"""

from __future__ import annotations

import cProfile
import pstats
import sys

from abff_vtk import fit
from abff_vtk._native import kernel_status
from abff_vtk.shapes import load_shape

#: (module file ending, function name) of each share.
PARTS = {
    "raced": ("fitting/fixed.py", "_raced"),
    "finish": ("fitting/fixed.py", "_finished"),
    "certify": ("fitting/fixed.py", "certify"),
    "rounds": ("fitting/calibration.py", "run_round"),
}


def shares(name: str, repeats: int = 5) -> dict[str, float]:
    """The fit's time per call (s) and each part's share of it."""
    points = load_shape(name).points
    fit(points, measure=False)
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(repeats):
        fit(points, measure=False)
    profile.disable()
    stats = pstats.Stats(profile).stats
    cumulative = {}
    for (path, _, function), (_, _, _, cum, _) in stats.items():
        for part, (ending, wanted) in PARTS.items():
            if function == wanted and path.replace("\\", "/").endswith(ending):
                cumulative[part] = cumulative.get(part, 0.0) + cum
        if function == "fit" and path.replace("\\", "/").endswith("fitting/api.py"):
            cumulative["fit"] = cumulative.get("fit", 0.0) + cum
    total = cumulative.get("fit", float("nan"))
    row = {"fit (ms)": 1e3 * total / repeats}
    row.update({part: cumulative.get(part, 0.0) / total for part in PARTS})
    if row["raced"] > 0.0:
        row["race"] = row.pop("raced") - row["finish"]
    else:
        row["race"] = row.pop("raced")
    return row


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or [
        "vase", "crown2", "crown1", "fork", "rectangle", "triangle", "cncv1",
    ]  # fmt: skip
    print(f"kernels: {kernel_status()}")
    print("| shape | fit (ms) | race | finish | certify | rounds |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in names:
        row = shares(name)
        print(f"| {name} | {row['fit (ms)']:.1f} | {row['race']:.0%} | {row['finish']:.0%} | "
              f"{row['certify']:.0%} | {row['rounds']:.0%} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
