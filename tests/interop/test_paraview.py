"""The ParaView plugin: its import chain in plain Python, and the real thing under pvpython.

``test_plugin_in_pvpython`` runs ``plugins/paraview/check_in_pvpython.py``
(``PNGSeriesReader -> ABFF Curve Fit -> Contour`` with its checks) with
ParaView's own Python.  It finds ``pvpython`` through the environment
variable ``ABFF_PVPYTHON`` (a path), else on ``PATH``, and is skipped only
when there is none.  This repository is put first on ``PYTHONPATH``; the
core's dependencies (numpy, scipy, numba, OpenCV) must be importable there
already (see ``docs/user/paraview.md``), without a second VTK.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "plugins" / "paraview" / "abff_vtk_paraview.py"
CHECK = ROOT / "plugins" / "paraview" / "check_in_pvpython.py"

#: Imports the plugin module in a fresh interpreter with no-op stand-ins for
#: ParaView's decorators, then prints the PyVista modules that came with it.
_IMPORT_CHAIN = """
import importlib.util, sys, types

def decorator(*args, **kwargs):
    return lambda obj: obj

module = types.ModuleType("paraview.util.vtkAlgorithm")
for group in ("smproxy", "smproperty", "smdomain", "smhint"):
    setattr(module, group, types.SimpleNamespace(**{name: decorator for name in (
        "filter", "source", "reader", "xml", "input", "intvector", "doublevector",
        "stringvector", "datatype", "intrange", "doublerange", "filelist", "filechooser")}))
sys.modules["paraview"] = types.ModuleType("paraview")
sys.modules["paraview.util"] = types.ModuleType("paraview.util")
sys.modules["paraview.util.vtkAlgorithm"] = module
spec = importlib.util.spec_from_file_location("abff_vtk_paraview", sys.argv[1])
plugin = importlib.util.module_from_spec(spec)
spec.loader.exec_module(plugin)
plugin.ABFFCurveFit()
print(sorted(m for m in sys.modules if m.split(".")[0] == "pyvista"))
"""


def test_plugin_imports_no_pyvista():
    """The plugin needs VTK's own modules and the core only: PyVista wants a newer VTK."""
    result = subprocess.run(
        [sys.executable, "-c", _IMPORT_CHAIN, str(PLUGIN)],
        capture_output=True,
        text=True,
        timeout=300,
        env={
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        },
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "[]"


def _pvpython() -> str | None:
    given = os.environ.get("ABFF_PVPYTHON")
    if given:
        assert Path(given).is_file(), f"ABFF_PVPYTHON={given!r} is not a file"
        return given
    return shutil.which("pvpython")


@pytest.mark.integration
@pytest.mark.slow
def test_plugin_in_pvpython(tmp_path):
    pvpython = _pvpython()
    if pvpython is None:
        pytest.skip("pvpython not found (set ABFF_PVPYTHON or put it on PATH)")
    path = [str(ROOT), os.environ.get("PYTHONPATH", "")]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "VIRTUAL_ENV")}
    env.update(PYTHONPATH=os.pathsep.join(p for p in path if p), DISPLAY="")
    result = subprocess.run(
        [pvpython, "--no-mpi", str(CHECK), "--output", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,  # the first run compiles the core's numba kernels
        env=env,
        cwd=tmp_path,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    assert "all checks passed" in result.stdout, output[-4000:]
    assert "FAILED" not in result.stdout
