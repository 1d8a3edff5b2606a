"""Compile the kernels of :data:`abff_vtk._native.ENTRIES` ahead of time into one extension.

``python -m abff_vtk._aot_build [FOLDER]`` (``setup.py`` runs it on the built
copy of the package; FOLDER defaults to the package itself):

1. runs :func:`abff_vtk._compile.warm_up` under numba's JIT, so that every entry
   has dispatched every signature a fit gives it;
2. exports each entry once per signature with numba's ``pycc`` (``CC``), for
   this processor, into the extension ``_aot`` in FOLDER;
3. writes the manifest ``_aot.json`` beside it only when that succeeded: the
   exported names and their argument specs (which :mod:`abff_vtk._native`
   matches each call against), the SHA-256 of every module of the package, the
   processor's feature flags, and numba's and NumPy's versions.

A variant numba cannot export (a signature type with no spec) is left out;
its calls go to the JIT.  Needs numba and a C compiler; the package runs
without the extension.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from ._native import ENTRIES, MANIFEST, cpu_features, source_hashes


def argument_spec(numba_type) -> list:
    """The JSON spec of one numba argument type (see :mod:`abff_vtk._native`).

    Raises ``TypeError`` for a type the specs do not describe.
    """
    from numba.core import types
    from numba.np.numpy_support import as_dtype

    if isinstance(numba_type, types.Array):
        return [
            "array",
            as_dtype(numba_type.dtype).name,
            numba_type.ndim,
            numba_type.layout,
            not numba_type.mutable,
        ]
    if isinstance(numba_type, types.Boolean):
        return ["bool"]
    if isinstance(numba_type, types.Integer) and numba_type.bitwidth == 64 and numba_type.signed:
        return ["int"]
    if isinstance(numba_type, types.Float) and numba_type.bitwidth == 64:
        return ["float"]
    if isinstance(numba_type, types.BaseTuple):
        return ["tuple", [argument_spec(t) for t in numba_type.types]]
    raise TypeError(f"no argument spec for the numba type {numba_type}")


def build(folder: Path | None = None) -> Path:
    """Build the extension and its manifest in ``folder``; returns the manifest's path."""
    import numba
    from numba.pycc import CC

    from ._compile import warm_up

    folder = Path(folder) if folder is not None else MANIFEST.parent
    manifest_path = folder / MANIFEST.name
    manifest_path.unlink(missing_ok=True)  # a failed build leaves no manifest behind
    warm_up()
    cc = CC("_aot")
    cc.output_dir = str(folder)
    cc.target_cpu = "host"
    cc.verbose = False
    exports: dict[str, list] = {}
    for name, (module, function) in ENTRIES.items():
        dispatcher = getattr(importlib.import_module(module), function)
        for index, result in enumerate(dispatcher.overloads.values()):
            signature = result.signature
            try:
                specs = [argument_spec(t) for t in signature.args]
            except TypeError:
                continue
            exported = f"{name}_{index}"
            cc.export(exported, signature)(dispatcher.py_func)
            exports.setdefault(name, []).append([exported, specs])
    cc.compile()
    features = cpu_features()
    manifest = {
        "numba": numba.__version__,
        "numpy": np.__version__,
        "cpu_features": sorted(features) if features is not None else None,
        "sources": source_hashes(),
        "exports": exports,
    }
    manifest_path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest_path


if __name__ == "__main__":
    started = time.perf_counter()
    where = build(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
    count = sum(len(v) for v in json.loads(where.read_text())["exports"].values())
    print(
        f"abff-vtk: {count} kernels compiled ahead of time in {time.perf_counter() - started:.0f} s"
    )
