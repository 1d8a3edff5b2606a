"""The build step that pyproject.toml cannot say: compile the kernels into the wheel.

After the package is copied to the build folder, ``python -m abff_vtk._aot_build``
runs on that copy:

1. numba's JIT compiles every kernel a fit uses (``abff_vtk._compile.warm_up``) and
   writes its cache (``__pycache__/*.nbi``, ``*.nbc``) beside the kernel modules;
2. numba's ``pycc`` compiles the kernels Python calls into one extension module,
   ``abff_vtk/_aot.*.so``, with its manifest ``_aot.json`` (see
   :mod:`abff_vtk._native`).

An installed package whose extension fits this processor and these sources
imports neither numba nor LLVM and compiles nothing; otherwise its kernels run
under numba's JIT, from the cache when it fits (same source, numba and
processor), else compiled at first use.  Without a C compiler step 2 fails:
the build warns and carries the JIT cache alone.

Skipped for editable installs (there, ``python -m abff_vtk._aot_build`` builds
the extension in the source tree) and when ``ABFF_VTK_NO_PRECOMPILE=1``.
"""

import os
import subprocess
import sys

from setuptools import Distribution, setup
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
        env.pop("ABFF_VTK_KERNELS", None)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [build_lib, env.get("PYTHONPATH")]))
        package = os.path.join(build_lib, "abff_vtk")
        print("compiling the kernels into the build (about two minutes)", flush=True)
        for step, args in (
            ("ahead of time", ["-m", "abff_vtk._aot_build", package]),
            ("for numba's JIT cache", ["-m", "abff_vtk._compile"]),
        ):
            try:
                subprocess.run(
                    [sys.executable, *args], cwd=build_lib, env=env, check=True, timeout=1800
                )
                return
            except (OSError, subprocess.SubprocessError) as exc:
                self.warn(f"the kernels were not compiled {step} ({exc})")
        self.warn("the kernels compile at first use")


class KernelDistribution(Distribution):
    """The wheel carries a compiled extension: tag it for this platform, not pure Python."""

    def has_ext_modules(self):
        return True


setup(cmdclass={"build_py": BuildWithKernels}, distclass=KernelDistribution)
