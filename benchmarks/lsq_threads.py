"""The distance-field fit's least squares: QR against the banded normal equations, quiet and busy.

``abff_vtk.basis.tensor_least_squares`` solves two 1-D least-squares problems
per distance-field fit (DFF, the start of every ABFF fit and of every size
the search tries).  This script times, on the fork's DFF collocation matrices
at K = 3 and three grid sizes, NumPy's QR (``numpy.linalg.qr`` then
``solve``, the method before) and ``abff_vtk.basis.banded_least_squares``
(the method now): once on a quiet machine, once while another process keeps
every core busy (a pure-Python loop per core), where multithreaded BLAS
waits for cores it cannot get.  Medians of 5, in ms; and the largest
relative difference of the coefficients.

    python benchmarks/lsq_threads.py
"""

from __future__ import annotations

import multiprocessing
import os

import numpy as np
from timing import median_seconds

from abff_vtk.basis import banded_least_squares, collocation_array
from abff_vtk.distance import signed_distance_grid
from abff_vtk.fitting.dff import field_sampling
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.points import Frame
from abff_vtk.shapes import shape_points


def qr_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The QR least squares ``tensor_least_squares`` used before."""
    q, r = np.linalg.qr(a)
    return np.linalg.solve(r, q.T @ b)


def _spin(stop) -> None:
    while not stop.is_set():
        sum(range(10_000))


def median_ms(func, repeats: int = 5) -> float:
    return 1e3 * median_seconds(func, repeats, warm_up=False)


def rows() -> list[tuple[int, float, float, float]]:
    points = shape_points(name="fork")
    local = [Frame.of([points]).to_normalised(points)]
    out = []
    for size in (17, 33, 65, 156):
        layout = GridLayout.around(local, order=3, size=(size, size), margin=0.1)
        sampling = field_sampling(local, layout)
        field = signed_distance_grid(local, sampling.xs, sampling.ys)
        ax = collocation_array(sampling.xs, layout.knots_x, 3)
        ay = collocation_array(sampling.ys, layout.knots_y, 3)

        def by_qr(ax=ax, ay=ay, field=field):
            return qr_solve(ay, qr_solve(ax, field.T).T)

        def banded(ax=ax, ay=ay, field=field):
            return banded_least_squares(ay, banded_least_squares(ax, field.T).T)

        old, new = by_qr(), banded()
        difference = float(np.abs(new - old).max() / np.abs(old).max())
        out.append((size, median_ms(by_qr), median_ms(banded), difference))
    return out


def main() -> None:
    print("| machine | grid | QR (ms) | banded (ms) | relative difference |")
    print("|---|---:|---:|---:|---:|")
    for label in ("quiet", "busy"):
        stop = multiprocessing.Event()
        spinners = []
        if label == "busy":
            spinners = [
                multiprocessing.Process(target=_spin, args=(stop,))
                for _ in range(os.cpu_count() or 1)
            ]
            for p in spinners:
                p.start()
        try:
            for size, qr_ms, banded_ms, diff in rows():
                print(f"| {label} | {size} x {size} | {qr_ms:.2f} | {banded_ms:.2f} | {diff:.1e} |")
        finally:
            stop.set()
            for p in spinners:
                p.join()


if __name__ == "__main__":
    main()
