"""The compiled kernels as Python calls them: an ahead-of-time extension, or numba's JIT.

Every numba kernel that Python code calls directly is named in :data:`ENTRIES`
and reached through :func:`kernel`.  ``pip install .`` compiles those entries,
with every signature a fit dispatches, into one extension module
(``abff_vtk._aot``, built by :mod:`abff_vtk._aot_build` with numba's ``pycc``),
so that a process that finds it imports neither numba nor LLVM and compiles
nothing: a command-line fit's start-up is NumPy's and SciPy's.

The extension is used only when all of these hold, checked once per process
without importing numba:

- its manifest (``_aot.json``) names the SHA-256 of every kernel source it was
  compiled from, and the package's modules beside it still have those hashes (an edited
  kernel is never run from a stale build);
- it was compiled against a NumPy of the same major version as this one;
- this processor has every feature of the one it was compiled for (it is
  compiled for the build machine's processor, as numba's JIT does, because
  generic x86-64 code ran the slow shapes slower in a trial here);
- ``ABFF_VTK_KERNELS`` is not ``jit``.

An extension function checks nothing about its arguments (an ``int64`` array
passed for ``float64`` would be read as floats), so each call is matched
against the exported signatures first: array dtype, dimensions, layout and
writability, scalar kinds, tuple lengths.  A call that matches none, and every
call when the extension is not used, goes to the numba dispatcher of the same
function, which compiles or loads it as before.  Both run the same source, so a
fit gives the same result either way.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from functools import cache
from pathlib import Path

import numpy as np

__all__ = [
    "ENTRIES", "exported_functions", "kernel", "kernel_sources", "kernel_status",
    "unusable_because",
]  # fmt: skip

#: The kernels Python calls directly: name -> (module, function).  Kernels they
#: call are compiled into them and need no entry.
ENTRIES: dict[str, tuple[str, str]] = {
    "build_boxes": ("abff_vtk._distance_kernel", "build_boxes"),
    "nearest_on_boxes": ("abff_vtk._distance_kernel", "nearest_on_boxes"),
    "newton_footpoints": ("abff_vtk._footpoint_kernel", "newton_footpoints"),
    "point_terms": ("abff_vtk.fitting._kernels.algebraic", "point_terms"),
    "banded_solve": ("abff_vtk.fitting._kernels.algebraic", "banded_solve"),
    "point_jet": ("abff_vtk.fitting._kernels.evaluation", "point_jet"),
    "mean_errors": ("abff_vtk.fitting._kernels.evaluation", "mean_errors"),
    "projected_error": ("abff_vtk.fitting._kernels.evaluation", "projected_error"),
    "point_round": ("abff_vtk.fitting._kernels.point_round", "point_round"),
    "sweep_round": ("abff_vtk.fitting._kernels.sweep_round", "sweep_round"),
    "sample_rows": ("abff_vtk.fitting._kernels.topology", "sample_rows"),
    "sample_grid": ("abff_vtk.fitting._kernels.topology", "sample_grid"),
    "grid_components": ("abff_vtk.fitting._kernels.topology", "grid_components"),
    "undecided_cells": ("abff_vtk.zeroset.cells", "_undecided_cells"),
    "trace": ("abff_vtk.zeroset.tracing", "trace"),
}

#: The extension module and its manifest, beside this file.
EXTENSION = "abff_vtk._aot"
MANIFEST = Path(__file__).with_name("_aot.json")
_PACKAGE = Path(__file__).parent


def kernel_sources() -> list[Path]:
    """The source files a build of the kernels depends on: every module of the package.

    Kernels read constants of other modules when they compile, so a change to
    any module may change them; hashing all (about 2 MB, a few milliseconds)
    keeps the rule simple.
    """
    return sorted(_PACKAGE.rglob("*.py"))


def source_hashes() -> dict[str, str]:
    """SHA-256 of each source of :func:`kernel_sources`, by its path in the package."""
    return {
        path.relative_to(_PACKAGE).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in kernel_sources()
    }


def cpu_features() -> frozenset[str] | None:
    """This processor's feature flags (``/proc/cpuinfo``), or None where not readable."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            return frozenset(line.partition(":")[2].split())
    return None


def unusable_because(manifest: dict) -> str | None:
    """Why an extension with this manifest must not run here, or None when it may."""
    if manifest.get("sources") != source_hashes():
        return "built from other sources than these (not used)"
    if str(manifest.get("numpy", "")).split(".")[0] != np.__version__.split(".")[0]:
        return f"built against NumPy {manifest.get('numpy')}, not {np.__version__} (not used)"
    built_for = manifest.get("cpu_features")
    here = cpu_features()
    if built_for is None or here is None or not set(built_for) <= here:
        return "built for another processor (not used)"
    return None


@cache
def _extension() -> tuple[object | None, dict, str]:
    """(module, {entry: [(function, specs)]}, status) of the extension, or (None, {}, why)."""
    if os.environ.get("ABFF_VTK_KERNELS", "").lower() == "jit":
        return None, {}, "ABFF_VTK_KERNELS=jit"
    try:
        manifest = json.loads(MANIFEST.read_text())
    except (OSError, ValueError):
        return None, {}, "not built (numba's JIT compiles the kernels)"
    if not isinstance(manifest, dict):
        return None, {}, "its manifest is not a JSON object (not used)"
    why = unusable_because(manifest)
    if why is not None:
        return None, {}, why
    try:
        module = importlib.import_module(EXTENSION)
    except ImportError as exc:
        return None, {}, f"not importable ({exc})"
    try:
        exports = exported_functions(module, manifest)
    except (AttributeError, KeyError, TypeError, IndexError, ValueError) as exc:
        return None, {}, f"its manifest does not match the module ({exc!r}; not used)"
    return module, exports, "compiled extension"


def exported_functions(module, manifest: dict) -> dict[str, list]:
    """``{entry: [(function, specs)]}``: the manifest's exports looked up in ``module``.

    Raises ``AttributeError`` when the module lacks one, ``KeyError`` or
    ``TypeError`` when the manifest is malformed.
    """
    return {
        name: [(getattr(module, exported), tuple(_decode(s) for s in args))
               for exported, args in variants]
        for name, variants in manifest["exports"].items()
    }  # fmt: skip


def kernel_status() -> str:
    """Which kernels this process runs: ``"compiled extension"``, or why numba's JIT.

    Examples
    --------
    >>> from abff_vtk._native import kernel_status
    >>> isinstance(kernel_status(), str)
    True
    """
    return _extension()[2]


# ------------------------------------------------------------------ argument specs
# A spec is JSON built by abff_vtk._aot_build from a numba signature:
#   ["array", dtype, ndim, layout, readonly]   layout "C", "F" or "A"
#   ["int"], ["float"], ["bool"], ["tuple", [spec, ...]]


def _decode(spec):
    """Specs with their dtypes as NumPy dtypes (compared by identity-cheap ``==``)."""
    if spec[0] == "array":
        return ("array", np.dtype(spec[1]), spec[2], spec[3], spec[4])
    if spec[0] == "tuple":
        return ("tuple", tuple(_decode(s) for s in spec[1]))
    return (spec[0],)


def _matches(spec, value) -> bool:
    kind = spec[0]
    if kind == "array":
        if type(value) is not np.ndarray or value.ndim != spec[2]:
            return False
        dtype = value.dtype
        if dtype is not spec[1] and dtype != spec[1]:
            return False
        flags, layout = value.flags, spec[3]
        if layout == "C" and not flags.c_contiguous or layout == "F" and not flags.f_contiguous:
            return False
        return spec[4] or flags.writeable
    if kind == "int":
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if kind == "float":
        return isinstance(value, (float, np.floating))
    if kind == "bool":
        return isinstance(value, (bool, np.bool_))
    if kind == "tuple":
        items = spec[1]
        if not isinstance(value, tuple) or len(value) != len(items):
            return False
        for item, part in zip(items, value):  # noqa: B905 (lengths checked)
            if not _matches(item, part):
                return False
        return True
    return False


class _Kernel:
    """One entry: the extension's function for matching arguments, numba's otherwise.

    The bundles (named tuples of arrays) a calibration passes are the same
    objects round after round, so the tuple arguments of the last call that
    matched a variant are kept and an identical object is not checked again:
    a tuple cannot change what it holds (an array in it changing its own
    dtype or shape in place would not be seen; no code here does that).
    """

    __slots__ = ("name", "_variants", "_jit", "_seen")

    def __init__(self, name: str):
        self.name = name
        self._variants = None
        self._jit = None
        self._seen = {}

    def __repr__(self) -> str:
        return f"<abff_vtk kernel {self.name!r} ({kernel_status()})>"

    def __call__(self, *args):
        variants = self._variants
        if variants is None:
            variants = self._variants = _extension()[1].get(self.name, ())
        for index, (function, spec) in enumerate(variants):
            if len(spec) == len(args) and self._fits(index, spec, args):
                return function(*args)
        return self.jit(*args)

    def _fits(self, index: int, spec: tuple, args: tuple) -> bool:
        seen = self._seen.get(index, ())
        for position, (item, value) in enumerate(zip(spec, args)):  # noqa: B905
            if item[0] == "tuple" and position < len(seen) and value is seen[position]:
                continue
            if not _matches(item, value):
                return False
        self._seen[index] = tuple(v if isinstance(v, tuple) else None for v in args)
        return True

    @property
    def jit(self):
        """The numba dispatcher of this kernel (imports numba and the kernel's module)."""
        if self._jit is None:
            module, function = ENTRIES[self.name]
            self._jit = getattr(importlib.import_module(module), function)
        return self._jit


_KERNELS = {name: _Kernel(name) for name in ENTRIES}


def kernel(name: str) -> _Kernel:
    """The callable kernel ``name`` of :data:`ENTRIES`.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk._native import kernel
    >>> starts = np.array([[0.0, 0.0], [1.0, 0.0]]); ends = np.array([[1.0, 0.0], [1.0, 1.0]])
    >>> boxes, leaves = kernel("build_boxes")(starts, ends)
    >>> boxes[1].tolist(), leaves  # the root's box: xmin, xmax, ymin, ymax
    ([0.0, 1.0, 0.0, 1.0], 1)
    """
    return _KERNELS[name]
