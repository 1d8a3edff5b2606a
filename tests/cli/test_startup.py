"""What a command costs before it fits: the modules it imports, and its word when it compiles."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from abff_vtk.cli import _parse_light, build_parser

#: Imported only by the commands that need them (pictures, VTK files, drawings, batches).
HEAVY = ("vtk", "vtkmodules", "pyvista", "cv2", "dask", "distributed", "matplotlib",
         "scipy.ndimage", "abff_vtk.extraction", "abff_vtk.batch", "abff_vtk.interop")  # fmt: skip


def _loaded_after(code: str, **env) -> list[str]:
    """The modules of HEAVY that a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **env}, check=True)  # fmt: skip
    modules = set(json.loads(done.stdout.splitlines()[-1]))
    return [name for name in HEAVY if name in modules]


@pytest.fixture()
def points_file(tmp_path):
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    path = tmp_path / "c.txt"
    np.savetxt(path, np.c_[np.cos(t), np.sin(t)])
    return path


def test_importing_the_package_and_the_cli_loads_nothing_heavy():
    assert _loaded_after("import abff_vtk, abff_vtk.cli") == []


def test_parsing_a_points_file_command_loads_nothing_heavy(points_file, tmp_path):
    code = (f"from abff_vtk.cli import _parse_light\n"
            f"assert _parse_light(['fit', {str(points_file)!r}, '-o', {str(tmp_path / 'c.json')!r},"
            f" '--size', '13']) is not None")  # fmt: skip
    assert _loaded_after(code) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["fit", "picture.png", "-o", "c.json"],  # not a points file: the extraction options apply
        ["fit", "{points}", "-o", "c.json", "--level", "0.5"],  # a picture option
        ["fit", "{points}", "-o", "c.json", "--meth", "af"],  # abbreviated: the whole parser decides
        ["fit", "{points}", "-o", "c.json", "--max-pixels", "10"],
        ["fit", "{points}", "-o", "c.json", "--order", "5"],  # an error: printed by the whole parser
        ["fit", "{points}", "--help"],
        ["extract", "picture.png", "-o", "p.csv"],
        ["batch", "--help"],
    ],
)
def test_the_whole_parser_takes_what_the_light_one_does_not(argv, points_file):
    assert _parse_light([a.format(points=points_file) for a in argv]) is None


@pytest.mark.parametrize(
    "argv",
    [
        ["fit", "{points}", "-o", "c.json", "--method", "af", "--size", "9x11", "--json"],
        ["fit", "{points}", "-o", "c.json", "--strategy", "fast", "--png", "c.png", "--strict"],
        ["eval", "c.json", "{points}", "--json"],
        ["demo", "-o", "out", "--order", "4"],
        ["shape", "cncv1"],
    ],
)
def test_the_light_parser_reads_what_the_whole_one_reads(argv, points_file):
    argv = [a.format(points=points_file) for a in argv]
    light = vars(_parse_light(argv))
    whole = vars(build_parser().parse_args(argv))
    assert light == {key: whole[key] for key in light}


def test_a_cold_cache_is_told_and_compiles_nothing(tmp_path):
    """Under numba's JIT (the kernel extension, when built, compiles nothing to tell)."""
    code = ("from abff_vtk._compile import compile_notice, _ENTRY_KERNELS\n"
            "import importlib\n"
            "print(compile_notice())\n"
            "print(sum(len(getattr(importlib.import_module(m), n).signatures)"
            " for m, n in _ENTRY_KERNELS))")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path),
                               "ABFF_VTK_KERNELS": "jit"}, check=True)  # fmt: skip
    notice, compiled = done.stdout.splitlines()[-2:]
    assert notice.startswith("compiling the fitting kernels, once, about ")
    assert compiled == "0"


@pytest.mark.slow
def test_the_compile_notice_appears_with_a_cold_cache_only(tmp_path, points_file):
    """Two runs of ``abff-vtk fit`` with one new cache folder: the first says it compiles.

    Under numba's JIT; with the kernel extension nothing compiles (tests/test_native.py).
    """
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "ABFF_VTK_KERNELS": "jit"}
    command = [sys.executable, "-m", "abff_vtk.cli", "fit", str(points_file), "-o",
               str(tmp_path / "c.json"), "--size", "9"]  # fmt: skip
    first, second = (subprocess.run(command, capture_output=True, text=True, timeout=1200,
                                    env=env, check=True) for _ in range(2))  # fmt: skip
    assert "compiling the fitting kernels, once" in first.stderr
    assert "compiling" not in second.stderr
    assert second.stdout.splitlines()[0] == first.stdout.splitlines()[0]
