"""The build step that pyproject.toml cannot say: compile the numba kernels into the wheel.

After the package is copied to the build folder, ``python -m abff_vtk._compile``
runs on that copy, so numba writes its cache (``__pycache__/*.nbi``, ``*.nbc``)
beside the kernel modules there, and the wheel, then the installed package,
carries it: the installed package's first run loads the kernels instead of
compiling them for a minute.  numba keys its cache by the source's hash, its own
version and the processor, so a cache that does not fit (another machine,
another numba) is ignored and the kernels compile at first use, as without it.

Skipped for editable installs (the kernels are cached in the source tree at
first use) and when ``ABFF_VTK_NO_PRECOMPILE=1``; a failure only warns.
"""

import os
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithKernels(build_py):
    """``build_py``, then the kernels compiled in the built copy."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("ABFF_VTK_NO_PRECOMPILE"):
            return
        build_lib = os.path.abspath(self.build_lib)
        env = dict(os.environ)
        env.pop("NUMBA_CACHE_DIR", None)  # the cache goes beside the built modules
        env.pop("NUMBA_DISABLE_JIT", None)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [build_lib, env.get("PYTHONPATH")]))
        print("compiling the numba kernels into the build (about a minute)", flush=True)
        try:
            subprocess.run(
                [sys.executable, "-m", "abff_vtk._compile"], cwd=build_lib, env=env,
                check=True, timeout=1800,
            )  # fmt: skip
        except (OSError, subprocess.SubprocessError) as exc:
            self.warn(f"the numba kernels were not compiled ({exc}); they compile at first use")


setup(cmdclass={"build_py": BuildWithKernels})
