"""Check the ParaView plugin for real: ``PNGSeriesReader -> ABFF Curve Fit -> Contour`` under pvpython.

Run it with ParaView's own Python, the abff-vtk core and its numerical
dependencies importable (see ``docs/user/paraview.md``; no second VTK)::

    PYTHONPATH=/path/to/abff-vtk:/path/to/deps pvpython plugins/paraview/check_in_pvpython.py

It renders an anti-aliased annulus to a PNG with ParaView's VTK
(``vtkPNGWriter``), loads the plugin with ``LoadPlugin``, reads the PNG with
ParaView's *PNGSeriesReader*, fits it with *ABFF Curve Fit* (defaults: the
picture's size search) and contours the fitted field at 0 with ParaView's
*Contour*.  Checks, each printed as ``ok`` or ``FAILED``:

* no PyVista was imported and there is one VTK, ParaView's;
* the properties read back the CLI's defaults (Strategy, Order 3, AutoSize);
* the curve has the annulus's two branches (outer edge and hole), none
  additional, all closed;
* the contour's points lie on the annulus's edges (within a pixel) and
  around both of them;
* ``Order = 7`` is refused: the filter reports it and produces nothing,
  until ``Order = 4`` fits again.

Exits with status 0 when every check passed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PLUGIN = HERE / "abff_vtk_paraview.py"

#: The annulus, in pixels of the image (VTK's frame: x = column i, y = row j, upwards).
WIDTH, HEIGHT = 160, 120
CENTRE = (78.4, 61.7)
OUTER, INNER = 44.3, 19.6
#: How far the contour's points may be from the edges, in pixels.
EDGE_TOLERANCE = 1.0


def write_annulus_png(path: Path) -> None:
    """An anti-aliased grey annulus (white on black) as an 8-bit PNG, with ParaView's VTK."""
    import numpy as np
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter

    j, i = np.mgrid[0:HEIGHT, 0:WIDTH]
    r = np.hypot(i - CENTRE[0], j - CENTRE[1])
    coverage = np.clip(OUTER - r + 0.5, 0, 1) * np.clip(r - INNER + 0.5, 0, 1)
    image = vtkImageData()
    image.SetDimensions(WIDTH, HEIGHT, 1)
    values = numpy_to_vtk(np.round(255 * coverage).astype(np.uint8).ravel(), deep=True)
    values.SetName("PNGImage")
    image.GetPointData().SetScalars(values)
    writer = vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    writer.Write()


def allow_python_plugins() -> bool:
    """Let ParaView 5.11.0 load Python plugins under Python 3.11+; True if it was needed.

    ParaView 5.11.0's plugin decorators (``paraview.detail.pythonalgorithm``)
    import ``inspect.getargspec``, which Python 3.11 removed (ParaView 5.11.1
    uses ``getfullargspec``): every Python plugin then fails to load with
    "invalid ELF header".  They only read ``.args``, which ``getfullargspec``
    has too.
    """
    import inspect

    if hasattr(inspect, "getargspec"):
        return False
    inspect.getargspec = inspect.getfullargspec
    return True


class Checks:
    def __init__(self) -> None:
        self.failed = 0

    def __call__(self, ok: bool, what: str) -> None:
        print(f"{'ok    ' if ok else 'FAILED'} {what}", flush=True)
        self.failed += not ok


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=None, help="folder for the PNG")
    args = parser.parse_args(argv)
    folder = args.output or Path(tempfile.mkdtemp(prefix="abff-pvpython-"))
    folder.mkdir(parents=True, exist_ok=True)
    png = folder / "annulus.png"

    import numpy as np
    from paraview import servermanager
    from paraview import simple as pv_simple
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkVersion

    check = Checks()
    source = getattr(pv_simple, "GetParaViewSourceVersion", pv_simple.GetParaViewVersion)
    print(f"{source()}; VTK {vtkVersion.GetVTKVersion()}; Python {sys.version.split()[0]}")
    write_annulus_png(png)
    if allow_python_plugins():
        print("(inspect.getargspec provided for this ParaView's plugin decorators)")
    namespace = globals()  # as documented (an empty dict would count as no namespace)
    pv_simple.LoadPlugin(str(PLUGIN), ns=namespace)
    import abff_vtk

    print(f"plugin {PLUGIN}, abff_vtk {abff_vtk.__version__} from {Path(abff_vtk.__file__).parent}")
    check(
        "ABFFCurveFit" in namespace and "ABFFCurveReader" in namespace,
        "LoadPlugin adds ABFFCurveFit and ABFFCurveReader",
    )

    reader = pv_simple.PNGSeriesReader(FileNames=[str(png)])
    fit = namespace["ABFFCurveFit"](Input=reader)
    defaults = {
        "Method": "abff", "Order": "3", "AutoSize": 1, "Strategy": "geometric", "Seed": 0,
        "TolerancePx": 0.5, "Contours": "largest", "Holes": 1, "MaskSmoothing": 20,
        "Channel": "gray",
    }  # fmt: skip
    values = {name: fit.GetProperty(name).GetData() for name in defaults}
    check(values == defaults, f"the command line's defaults: {values}")
    start = time.perf_counter()
    fit.UpdatePipeline()
    elapsed = time.perf_counter() - start
    curve = servermanager.Fetch(fit, idx=1)
    cells = curve.GetNumberOfCells()
    data = curve.GetCellData()
    additional = vtk_to_numpy(data.GetArray("additional")) if cells else np.zeros(0)
    closed = vtk_to_numpy(data.GetArray("closed")) if cells else np.zeros(0)
    check(
        cells == 2 and additional.sum() == 0 and closed.all(),
        f"fit in {elapsed:.1f} s: {cells} branch(es) (expected 2: edge and hole), "
        f"{int(additional.sum())} additional, {int(closed.sum())} closed",
    )

    contour = pv_simple.Contour(Input=pv_simple.OutputPort(fit, 0))
    contour.ContourBy = ["POINTS", "f"]
    contour.Isosurfaces = [0.0]
    contour.UpdatePipeline()
    lines = servermanager.Fetch(contour)
    n = lines.GetNumberOfPoints()
    xy = vtk_to_numpy(lines.GetPoints().GetData())[:, :2] if n else np.zeros((0, 2))
    r = np.hypot(xy[:, 0] - CENTRE[0], xy[:, 1] - CENTRE[1])
    off = np.minimum(np.abs(r - OUTER), np.abs(r - INNER))
    worst = float(off.max()) if n else float("inf")
    check(
        n > 100 and worst < EDGE_TOLERANCE,
        f"Contour of f = 0: {n} points, at most {worst:.3f} px from the annulus's edges "
        f"(tolerance {EDGE_TOLERANCE} px)",
    )
    on_outer, on_inner = int(np.sum(np.abs(r - OUTER) < 1)), int(np.sum(np.abs(r - INNER) < 1))
    check(
        on_outer > 50 and on_inner > 20,
        f"both edges are contoured: {on_outer} points on the outer, {on_inner} on the inner",
    )

    fit.Order = 7  # refused: reported, and nothing is computed until it is fixed
    fit.UpdatePipeline()
    refused = servermanager.Fetch(fit, idx=1).GetNumberOfCells()
    check(refused == 0, f"Order = 7 is refused: {refused} branch(es) produced")
    fit.Order = 4
    fit.UpdatePipeline()
    again = servermanager.Fetch(fit, idx=1).GetNumberOfCells()
    check(again == 2, f"Order = 4 fits again: {again} branch(es)")

    pyvista = sorted(m for m in sys.modules if m == "pyvista" or m.startswith("pyvista."))
    check(not pyvista, f"no PyVista imported ({len(pyvista)} pyvista modules)")
    import paraview
    import vtkmodules

    vtk_home = Path(vtkmodules.__file__).resolve().parent.parent
    paraview_home = Path(paraview.__file__).resolve().parent.parent
    check(
        vtk_home == paraview_home,
        f"one VTK, ParaView's: vtkmodules from {vtk_home} (paraview from {paraview_home})",
    )
    print("all checks passed" if not check.failed else f"{check.failed} check(s) FAILED")
    return 1 if check.failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
