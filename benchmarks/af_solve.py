"""How to solve AF's normal equations: SciPy's sparse LU orderings against banded Cholesky.

AF (:mod:`abff_vtk.fitting.af`) solves one symmetric positive definite system
``H c = r`` per fit, ``H`` banded in the grid's row-major numbering.  This
script times, on the fork at K = 3 and three grid sizes, ``spsolve`` with the
default column ordering (COLAMD), with ``NATURAL`` and with ``MMD_AT_PLUS_A``
(minimum degree on ``H^T + H``, the one for symmetric matrices), LAPACK's
banded Cholesky ``scipy.linalg.solveh_banded``, and the compiled envelope
Cholesky on the banded tensor form that AF uses
(:func:`abff_vtk.fitting._kernels.algebraic.banded_solve`, single-threaded).
Medians of 7 solves, in ms; the last column is the whole assembly and solve of
:func:`abff_vtk.fitting.af.fit_algebraic`.

The banded Cholesky calls multithreaded BLAS: run the script once as is and
once with ``OPENBLAS_NUM_THREADS=1``, and once while another process keeps
the cores busy, to see how much it depends on the threads::

    python benchmarks/af_solve.py
    OPENBLAS_NUM_THREADS=1 python benchmarks/af_solve.py
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import solveh_banded
from timing import median_seconds

from abff_vtk.fitting import af
from abff_vtk.fitting._kernels.algebraic import banded_solve
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.points import Frame
from abff_vtk.shapes import shape_points


def median_ms(solve, repeats: int = 7) -> float:
    """Median wall time of ``solve()`` in ms, after one warm-up call."""
    return 1e3 * median_seconds(solve, repeats)


def main() -> None:
    points = shape_points(name="fork")
    local = [Frame.of([points]).to_normalised(points)]
    print("| grid | COLAMD | NATURAL | MMD_AT_PLUS_A | LAPACK banded Cholesky "
          "| envelope Cholesky (AF's) | fit_algebraic |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for size in (17, 33, 65):
        layout = GridLayout.around(local, order=3, size=(size, size), margin=0.1)
        a, dx, dy = af.point_design(np.concatenate(local), layout)
        h = a.T @ a + 1e-4 * (dx.T @ dx + dy.T @ dy) + 1e-6 * af.thin_plate_energy(layout)
        h = sp.csc_matrix(h)
        rhs = np.ones(h.shape[0])
        width = 2 * size + 2
        upper = sp.triu(h, format="coo")
        band = np.zeros((width + 1, h.shape[0]))
        band[width + upper.row - upper.col, upper.col] = upper.data
        times = [
            median_ms(lambda h=h, rhs=rhs, spec=spec: spla.spsolve(h, rhs, permc_spec=spec))
            for spec in ("COLAMD", "NATURAL", "MMD_AT_PLUS_A")
        ]
        times.append(median_ms(lambda b=band, r=rhs: solveh_banded(b, r, check_finite=False)))
        pts = np.concatenate(local)
        normal, _ = af._point_band(pts, np.zeros((len(pts), 2)), layout, 1e-4)
        tensor = normal + 1e-6 * af._thin_plate_band(layout)
        times.append(median_ms(lambda t=tensor, r=rhs, s=size: banded_solve(t, r, s, s, 3)))
        times.append(median_ms(lambda lay=layout: af.fit_algebraic(local, lay)))
        print(f"| {size} x {size} | " + " | ".join(f"{t:.2f}" for t in times) + " |")


if __name__ == "__main__":
    main()
