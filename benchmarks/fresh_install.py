"""A fresh install, timed as a user meets it: ``pip install .``, the first demo, one CLI fit.

    python benchmarks/fresh_install.py [--keep DIR]

Makes a new virtual environment (in a temporary folder, or DIR), runs
``pip install .`` from this checkout (the README's first Quick start command;
dependencies come from whatever index pip is set up with), then in a new
folder the first ``abff-vtk demo`` and five ``abff-vtk fit`` of a 300-point
file, wall time, and prints which kernels the installed package runs
(``abff_vtk._native.kernel_status``) and whether a fit imported numba.
Issue 17's targets: the first demo at most 15 s, one CLI fit at most 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _timed(command, **kwargs) -> float:
    started = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, text=True, **kwargs)
    return time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, default=None, help="make the environment here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        where = args.keep or Path(tmp) / "venv"
        venv.create(where, with_pip=True, clear=True)
        python = where / "bin" / "python"
        script = where / "bin" / "abff-vtk"
        install = _timed([str(python), "-m", "pip", "install", "--quiet", str(ROOT)], cwd=tmp)
        work = Path(tmp) / "work"
        work.mkdir()
        demo = _timed([str(script), "demo", "-o", str(work / "demo")], cwd=work)
        t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        r = 1 + 0.2 * np.cos(5 * t)
        np.savetxt(work / "c300.txt", np.c_[r * np.cos(t), r * np.sin(t)])
        fit = [str(script), "fit", str(work / "c300.txt"), "-o", str(work / "c300.json")]
        fits = [_timed(fit, cwd=work) for _ in range(5)]
        probe = (
            "import sys; from abff_vtk.cli import main; "
            f"main(['fit', {str(work / 'c300.txt')!r}, '-o', {str(work / 'p.json')!r}]); "
            "from abff_vtk._native import kernel_status; "
            "print(kernel_status(), file=sys.stderr); print('numba' in sys.modules, file=sys.stderr)"
        )
        done = subprocess.run([str(python), "-c", probe], capture_output=True, text=True, cwd=work)
        status, numba = done.stderr.strip().splitlines()[-2:]
    print(f"Python {sys.version.split()[0]}; kernels of the installed package: {status}")
    print(f"pip install . (with its dependencies): {install:.0f} s")
    print(f"first abff-vtk demo: {demo:.2f} s (target <= 15)")
    print(f"abff-vtk fit of a 300-point file, median of 5: {statistics.median(fits):.2f} s "
          f"(target <= 0.5); numba imported: {numba}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
