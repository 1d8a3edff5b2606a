"""A study, not a feature: would calibrating on a thinned point set pay at 10^5 points?

The default calibration's cost grows with the number of points (its normal
equations visit every point each round).  This script thins the points to one
per square cell of ``h / per`` (``h`` the knot spacing), calibrates on them
(``GEOMETRIC_STRATEGY``), optionally polishes one cycle on all points, and
reports time, rounds, G on all points and the component count of the
(uncertified) result, against calibrating on all points.

    python benchmarks/thinning_study.py

Cases: the three-lobed ``cncv1`` outline with 10^5 points at 65 x 65 (clean and
with Gaussian noise of 1e-3 of the box), 10^4 points at 33 x 33 (clean) and
at 17 x 17 (noisy).  The polish here runs without the certified branch count
``fit`` adds, so a count above 1 shows what the certificate would have to
catch.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from speed import dense_contour  # noqa: E402

from abff_vtk.fitting.calibration import Calibration  # noqa: E402
from abff_vtk.fitting.sizing import distance_start, layout_zeros  # noqa: E402
from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY  # noqa: E402
from abff_vtk.measures import geometric_error  # noqa: E402
from abff_vtk.points import Frame  # noqa: E402
from abff_vtk.spline import ImplicitBSpline  # noqa: E402


def thinned(points: np.ndarray, step: float) -> np.ndarray:
    """The first point of each square cell of side ``step``, in the points' order."""
    cell = np.floor(points / step).astype(np.int64)
    _, first = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_index=True)
    return points[np.sort(first)]


def main() -> None:
    cases = ((100_000, 65, 0.0), (100_000, 65, 1e-3), (10_000, 33, 0.0), (10_000, 17, 1e-3))
    print("| N | grid | noise | points per h | points used | calibration (s) | rounds "
          "| G unpolished | polish (s) | G polished | components |")  # fmt: skip
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for count, size, noise in cases:
        points = dense_contour(count)
        if noise:
            points = points + np.random.default_rng(0).normal(0.0, noise, points.shape)
        local = Frame.of([points]).to_normalised(points)
        start = distance_start([local], 3, (size, size), 0.1)
        layout = start.layout
        step = min(layout.spacing)

        def g_of(c, layout=layout, local=local):
            curve = ImplicitBSpline(3, layout.knots_x, layout.knots_y, c)
            return geometric_error(curve, local).G

        for per in (None, 16, 32):
            used = local if per is None else thinned(local, step / per)
            t0 = time.perf_counter()
            run = Calibration(start.coefficients, layout, used, GEOMETRIC_STRATEGY)
            run.advance()
            coef = run.result().coefficients
            seconds = time.perf_counter() - t0
            g_thin = g_of(coef)
            polish, g_pol = "-", "-"
            if per is not None:
                t0 = time.perf_counter()
                again = Calibration(coef, layout, local, GEOMETRIC_STRATEGY.with_(cycles=1))
                again.advance()
                coef = again.result().coefficients
                polish, g_pol = f"{time.perf_counter() - t0:.3f}", f"{g_of(coef):.3e}"
            comps = layout_zeros(coef, layout).count
            print(
                f"| {count} | {size} | {noise:g} | {per or 'all'} | {len(used)} | {seconds:.3f} "
                f"| {len(run.rounds)} | {g_thin:.3e} | {polish} | {g_pol} | {comps} |"
            )


if __name__ == "__main__":
    main()
