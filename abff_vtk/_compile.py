"""numba's JIT of the kernels as a whole: are they cached, and compiling them all once.

When the ahead-of-time extension is not used (:mod:`abff_vtk._native`: not
built, built for other sources or another processor, or
``ABFF_VTK_KERNELS=jit``), the kernels run under numba's JIT.  Every kernel is
compiled with ``cache=True``: numba keeps the machine code in a
``__pycache__`` folder beside each kernel module (or under ``NUMBA_CACHE_DIR``
when that is set), keyed by the source's hash, numba's version and this
processor.  Compiling them all takes about a minute here, so

- ``pip install .`` compiles them while it builds the wheel (``setup.py`` runs
  :func:`warm_up` on the built copy, through ``python -m abff_vtk._aot_build``,
  which then builds the extension; set ``ABFF_VTK_NO_PRECOMPILE=1`` to skip
  both) and the wheel carries the cache: the first run of the installed
  package loads the kernels instead;
- :func:`kernels_cached` tells, without compiling anything, whether this
  process will find them, so that the command line says that it compiles
  (:func:`compile_notice`) before a run that would otherwise be silent for
  a minute.
"""

from __future__ import annotations

import hashlib
import importlib

__all__ = ["COMPILE_SECONDS", "compile_notice", "kernels_cached", "warm_up"]

#: About how long compiling every kernel a fit uses takes (seconds, on a 2-core
#: machine; docs/benchmarks/speed.md).
COMPILE_SECONDS = 60

#: The outermost kernels of a fit, the error measurement and the zero set: each
#: is cached with everything it calls, so these stand for all of them.  (AF's two,
#: in ``fitting._kernels.algebraic``, are left out: a default fit of points need
#: not call them, and a cold cache compiles them in a few seconds.)
_ENTRY_KERNELS = (
    ("abff_vtk._distance_kernel", "nearest_on_boxes"),
    ("abff_vtk._footpoint_kernel", "newton_footpoints"),
    ("abff_vtk.fitting._kernels.sweep_round", "sweep_round"),
    ("abff_vtk.fitting._kernels.topology", "breaks_topology"),
    ("abff_vtk.zeroset.tracing", "trace"),
)


def _has_cached_overload(dispatcher) -> bool:
    """Does numba's cache hold machine code of ``dispatcher`` usable by this process?"""
    cache = dispatcher._cache
    # the index numba loads: empty when missing, stale (source changed) or of another numba
    overloads = cache._cache_file._load_index()
    magic = dispatcher.targetctx.codegen().magic_tuple()
    code = hashlib.sha256(dispatcher.py_func.__code__.co_code).hexdigest()
    return any(key[1] == magic and key[2][0] == code for key in overloads)


def kernels_cached() -> bool | None:
    """True when numba will load the fitting kernels from its cache, False when it
    will compile them, None when that cannot be told (another numba's internals).

    Reads the cache indexes only; compiles nothing.

    Examples
    --------
    >>> from abff_vtk._compile import kernels_cached
    >>> kernels_cached() in (True, False, None)
    True
    """
    try:
        for module, name in _ENTRY_KERNELS:
            dispatcher = getattr(importlib.import_module(module), name)
            if dispatcher.signatures:  # compiled or loaded in this process already
                continue
            if not _has_cached_overload(dispatcher):
                return False
    except Exception:  # numba's private layout changed: say nothing rather than guess
        return None
    return True


def compile_notice() -> str | None:
    """The line to print before a run that will compile the kernels, or None when cached.

    None without looking at numba's cache when the compiled extension is used
    (:mod:`abff_vtk._native`): then nothing compiles, and numba is not imported.
    """
    from ._native import kernel_status

    if kernel_status() == "compiled extension":
        return None
    if kernels_cached() is False:
        return f"compiling the fitting kernels, once, about {COMPILE_SECONDS} s"
    return None


def warm_up() -> None:
    """Compile (or load) every kernel, with every signature a fit gives it.

    The demo's fit with its measures (DFF start, calibration, branch
    certificate, geometric error, zero set), the AF and DFF methods, order 4,
    point rounds (``local``, ``paper``), a wide grid and a size search: what
    the extension of :mod:`abff_vtk._aot_build` exports.
    """
    from .fitting import ABFFOptions, fit
    from .shapes import load_shape
    from .zeroset import zero_set

    points = load_shape("xinzang").points
    result = fit(points)
    zero_set(result.curve)
    for method in ("af", "dff"):
        fit(points, method)
    # and what other options reach: order 4, point rounds, wide grids, a size search
    fit(points, order=4)
    fit(points, options=ABFFOptions(strategy="local"))
    fit(points, options=ABFFOptions(strategy="paper"))
    fit(points, "af", size=65)
    fit(points, size="auto")


if __name__ == "__main__":
    import time

    started = time.perf_counter()
    warm_up()
    print(f"abff-vtk: kernels compiled in {time.perf_counter() - started:.0f} s")
