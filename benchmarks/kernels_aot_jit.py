"""In-process fits from the kernel extension against numba's JIT, same shapes, same session.

    python benchmarks/kernels_aot_jit.py [SHAPE ...]

Two fresh processes in turn, twice: one as the package runs by default (the
extension of ``abff_vtk._aot_build`` when it is built and fits), one with
``ABFF_VTK_KERNELS=jit`` (numba's dispatchers, from the cache).  Each times
``fit(points, measure=False)`` per shape (K = 3, 17 x 17), median of 7 after a
warm-up; the table gives the best of the two processes of each kind.  The
extension checks every call's arguments (``abff_vtk._native``); this is what
that costs against the JIT's own dispatch.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

_RUN = """
import json, statistics, sys, time
from abff_vtk import fit
from abff_vtk._native import kernel_status
from abff_vtk.shapes import load_shape
out = {"status": kernel_status()}
for name in sys.argv[1:]:
    points = load_shape(name).points
    fit(points, measure=False)
    times = []
    for _ in range(7):
        started = time.perf_counter()
        fit(points, measure=False)
        times.append(time.perf_counter() - started)
    out[name] = statistics.median(times)
print(json.dumps(out))
"""


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or [
        "cncv1", "crown1", "vase", "fork", "xinzang", "triangle",
    ]  # fmt: skip
    runs: dict[str, list[dict]] = {"default": [], "jit": []}
    for _ in range(2):
        for label in runs:
            env = {k: v for k, v in os.environ.items() if k != "ABFF_VTK_KERNELS"}
            if label == "jit":
                env["ABFF_VTK_KERNELS"] = "jit"
            done = subprocess.run([sys.executable, "-c", _RUN, *names], env=env, check=True,
                                  capture_output=True, text=True)  # fmt: skip
            runs[label].append(json.loads(done.stdout.splitlines()[-1]))
    print(f"default kernels: {runs['default'][0]['status']}")
    print("| shape | default (ms) | JIT (ms) | default / JIT |")
    print("|---|---:|---:|---:|")
    for name in names:
        a = min(r[name] for r in runs["default"])
        b = min(r[name] for r in runs["jit"])
        print(f"| {name} | {1e3 * a:.2f} | {1e3 * b:.2f} | {a / b:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
