"""The compiled kernels as Python calls them: the ahead-of-time extension and numba's JIT.

The extension is built by ``python -m abff_vtk._aot_build`` (``pip install .``
does it for the installed package; ``.ci/run`` for the source tree); tests that
need it are skipped where it is not built.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from abff_vtk import _native
from abff_vtk._native import ENTRIES, _decode, _matches, kernel, kernel_status, unusable_because

AOT = kernel_status() == "compiled extension"
needs_aot = pytest.mark.skipif(
    not AOT, reason=f"the kernel extension is {kernel_status()}: python -m abff_vtk._aot_build"
)


def _spec(*parts):
    return _decode(list(parts))


def test_array_specs_refuse_what_an_extension_would_misread():
    spec = _spec("array", "float64", 2, "C", False)
    good = np.zeros((3, 2))
    assert _matches(spec, good)
    assert not _matches(spec, good.astype(np.int64))  # read as floats: garbage
    assert not _matches(spec, np.zeros(6))  # wrong dimensions
    assert not _matches(spec, np.zeros((3, 4))[:, ::2])  # strided, the extension ignores strides
    assert not _matches(spec, np.asfortranarray(np.zeros((3, 2))))
    readonly = np.zeros((3, 2))
    readonly.setflags(write=False)
    assert not _matches(spec, readonly)  # the kernel may write into it
    assert _matches(_spec("array", "float64", 2, "C", True), readonly)
    assert _matches(
        _spec("array", "float64", 2, "C", True), good
    )  # writable where read-only is typed
    assert _matches(_spec("array", "float64", 2, "F", False), np.asfortranarray(np.zeros((3, 2))))
    assert _matches(_spec("array", "float64", 2, "A", False), np.zeros((3, 4))[:, ::2])
    assert not _matches(spec, [[0.0, 0.0]])  # a list is not an array


def test_scalar_and_tuple_specs():
    assert _matches(_spec("int"), 3) and _matches(_spec("int"), np.int64(3))
    assert not _matches(_spec("int"), 3.0) and not _matches(_spec("int"), True)
    assert _matches(_spec("float"), 0.5) and not _matches(_spec("float"), "0.5")
    assert _matches(_spec("bool"), np.bool_(True)) and not _matches(_spec("bool"), 1)
    pair = _spec("tuple", [["float"], ["float"]])
    assert _matches(pair, (0.0, 1.0))
    assert not _matches(pair, (0.0,)) and not _matches(pair, [0.0, 1.0])


def test_a_bundle_seen_before_is_not_checked_again_but_a_new_one_is():
    from abff_vtk._native import _Kernel

    spec = (_spec("tuple", [["array", "float64", 1, "C", False]]), _spec("int"))
    probe = _Kernel("trace")
    bundle = (np.zeros(3),)
    assert probe._fits(0, spec, (bundle, 1))
    assert probe._fits(0, spec, (bundle, 2))  # the same object: its check is kept
    assert not probe._fits(0, spec, ((np.zeros(3, dtype=np.int64),), 1))  # a new one is checked
    assert not probe._fits(0, spec, (bundle, 1.5))  # scalars always are


def test_a_manifest_of_other_sources_numpy_or_processor_is_not_used():
    sources = _native.source_hashes()
    here = _native.cpu_features()
    ok = {"sources": sources, "cpu_features": sorted(here or ()), "numpy": np.__version__}
    if here is not None:
        assert unusable_because(ok) is None
    edited = dict(sources)
    edited["distance.py"] = "0" * 64
    assert "other sources" in unusable_because({**ok, "sources": edited})
    assert "another processor" in unusable_because({**ok, "cpu_features": ["no-such-feature"]})
    assert "another processor" in unusable_because({**ok, "cpu_features": None})
    other = f"{int(np.__version__.split('.')[0]) + 1}.0.0"
    assert "NumPy" in unusable_because({**ok, "numpy": other})


def test_a_manifest_that_names_what_the_module_lacks_is_refused():
    from types import SimpleNamespace

    from abff_vtk._native import exported_functions

    module = SimpleNamespace(trace_0=len)
    manifest = {"exports": {"trace": [["trace_0", [["int"]]]]}}
    assert exported_functions(module, manifest) == {"trace": [(len, (("int",),))]}
    with pytest.raises(AttributeError):
        exported_functions(module, {"exports": {"trace": [["trace_1", [["int"]]]]}})
    with pytest.raises(KeyError):
        exported_functions(module, {})


def test_every_entry_names_a_kernel_of_its_module():
    numba = pytest.importorskip("numba")
    import importlib

    for name, (module, function) in ENTRIES.items():
        dispatcher = getattr(importlib.import_module(module), function)
        assert isinstance(dispatcher, numba.core.dispatcher.Dispatcher), name
        assert kernel(name).jit is dispatcher


def test_argument_specs_of_numba_types():
    pytest.importorskip("numba")
    from numba.core import types

    from abff_vtk._aot_build import argument_spec

    assert argument_spec(types.Array(types.float64, 2, "C", readonly=True)) == [
        "array", "float64", 2, "C", True,
    ]  # fmt: skip
    assert argument_spec(types.UniTuple(types.float64, 2)) == ["tuple", [["float"], ["float"]]]
    assert argument_spec(types.int64) == ["int"] and argument_spec(types.boolean) == ["bool"]
    with pytest.raises(TypeError):
        argument_spec(types.int32)


def test_a_call_no_variant_matches_goes_to_the_jit():
    """int32 segments: no exported signature takes them; numba's dispatcher does."""
    starts = np.array([[0, 0], [1, 0]], dtype=np.int32)
    ends = np.array([[1, 0], [1, 1]], dtype=np.int32)
    boxes, leaves = kernel("build_boxes")(starts, ends)
    assert boxes[1].tolist() == [0.0, 1.0, 0.0, 1.0] and leaves == 1


_RUN = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from abff_vtk import ABFFOptions, fit
    from abff_vtk._native import kernel_status
    from abff_vtk.shapes import load_shape
    from abff_vtk.zeroset import zero_set
    out = {"status": kernel_status(), "fits": []}
    for name, order, method, strategy in [
        ("cncv1", 3, "abff", "geometric"), ("vase", 4, "abff", "geometric"),
        ("crown1", 3, "af", None), ("xinzang", 3, "abff", "local"), ("fork", 4, "dff", None),
    ]:
        options = ABFFOptions(strategy=strategy) if strategy else None
        r = fit(load_shape(name).points, method, order=order, options=options)
        out["fits"].append({
            "coef": r.curve.coefficients.ravel().tolist(),
            "branches": r.report.branches.count,
            "certified": r.report.branches.certified,
            "G": r.report.error.G,
            "pieces": zero_set(r.curve).count,
        })
    out["numba"] = "numba" in sys.modules
    print(json.dumps(out))
    """
)


def _run(env_kernels: str | None) -> dict:
    env = dict(os.environ)
    env.pop("ABFF_VTK_KERNELS", None)
    if env_kernels is not None:
        env["ABFF_VTK_KERNELS"] = env_kernels
    done = subprocess.run(
        [sys.executable, "-c", _RUN], capture_output=True, text=True, env=env, timeout=900
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@needs_aot
def test_the_extension_and_the_jit_fit_alike_and_the_extension_needs_no_numba():
    compiled, jit = _run(None), _run("jit")
    assert compiled["status"] == "compiled extension" and jit["status"] == "ABFF_VTK_KERNELS=jit"
    assert compiled["numba"] is False  # nothing imported numba: every call matched an export
    assert jit["numba"] is True
    for a, b in zip(compiled["fits"], jit["fits"], strict=True):
        assert (a["branches"], a["certified"], a["pieces"]) == (
            b["branches"],
            b["certified"],
            b["pieces"],
        )
        np.testing.assert_allclose(
            a["coef"], b["coef"], rtol=1e-9, atol=1e-12 * max(map(abs, b["coef"]))
        )
        assert a["G"] == pytest.approx(b["G"], rel=1e-6)


@needs_aot
def test_a_command_line_fit_of_points_and_of_a_picture_imports_no_numba(tmp_path):
    import cv2

    picture = np.full((60, 80), 255, np.uint8)
    cv2.ellipse(picture, (40, 30), (25, 15), 20, 0, 360, 0, -1)
    cv2.imwrite(str(tmp_path / "blob.png"), picture)
    np.savetxt(
        tmp_path / "p.txt", np.c_[np.cos(np.linspace(0, 6, 80)), np.sin(np.linspace(0, 6, 80))]
    )
    script = textwrap.dedent(
        f"""
        import sys
        from abff_vtk.cli import main
        assert main(["fit", {str(tmp_path / "p.txt")!r}, "-o", {str(tmp_path / "p.json")!r}]) == 0
        assert main(["fit", {str(tmp_path / "blob.png")!r}, "-o", {str(tmp_path / "b.json")!r}]) == 0
        assert main(["eval", {str(tmp_path / "p.json")!r}, {str(tmp_path / "p.txt")!r}]) == 0
        print("numba" in sys.modules)
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "ABFF_VTK_KERNELS"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "False"
