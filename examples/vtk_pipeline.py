"""Embed the fitting in a plain VTK pipeline: reader -> ABFF fit filter -> contour / clip -> render.

For someone who builds VTK pipelines: the fit is a pipeline stage
(:class:`abff_vtk.interop.FitFilter`, a ``VTKPythonAlgorithmBase``)
connected with ``SetInputConnection``; its field output feeds a
``vtkContourFilter``, its implicit function clips a ``vtkPlaneSource`` mesh,
its curve output goes to a mapper coloured by the ``additional`` flag, and
XML writers save both outputs.  Changing a parameter re-executes the filter on
the next render; rendering again without a change does not::

    python examples/vtk_pipeline.py --output results/

Writes ``points.vtp`` (the input, read back by ``vtkXMLPolyDataReader``),
``pipeline_abff.png`` and ``pipeline_af.png`` (the same pipeline after
``SetMethod("af")``), ``field.vti`` and ``curve.vtp``.  Only VTK classes are
used downstream of the filter; rendering is off screen.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (registers the OpenGL render window)
from vtkmodules.util.numpy_support import numpy_to_vtk
from vtkmodules.vtkCommonCore import vtkLookupTable, vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData, vtkPolyLine
from vtkmodules.vtkFiltersCore import vtkClipPolyData, vtkContourFilter
from vtkmodules.vtkFiltersSources import vtkPlaneSource
from vtkmodules.vtkIOImage import vtkPNGWriter
from vtkmodules.vtkIOXML import (
    vtkXMLImageDataWriter,
    vtkXMLPolyDataReader,
    vtkXMLPolyDataWriter,
)
from vtkmodules.vtkRenderingCore import (
    vtkActor,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkTextActor,
    vtkWindowToImageFilter,
)

import abff_vtk
from abff_vtk.interop import FitFilter


def write_input(points: np.ndarray, path: Path) -> None:
    """Store an outline as one closed polyline in a .vtp file (the pipeline's source)."""
    vtk_points = vtkPoints()
    vtk_points.SetData(numpy_to_vtk(np.column_stack([points, np.zeros(len(points))]), deep=True))
    line = vtkPolyLine()
    line.GetPointIds().SetNumberOfIds(len(points) + 1)
    for i in range(len(points)):
        line.GetPointIds().SetId(i, i)
    line.GetPointIds().SetId(len(points), 0)
    cells = vtkCellArray()
    cells.InsertNextCell(line)
    polydata = vtkPolyData()
    polydata.SetPoints(vtk_points)
    polydata.SetLines(cells)
    writer = vtkXMLPolyDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(polydata)
    writer.Write()


def build_scene(fit_filter: FitFilter, bounds):
    """Clip region, iso-line of the field and the labelled curve, in one off-screen window.

    Returns the window, its caption and the clip filter (whose implicit
    function is the fitted curve's field).
    """
    xmin, xmax, ymin, ymax = bounds
    plane = vtkPlaneSource()
    plane.SetOrigin(xmin, ymin, 0.0)
    plane.SetPoint1(xmax, ymin, 0.0)
    plane.SetPoint2(xmin, ymax, 0.0)
    plane.SetResolution(300, 300)
    inside = vtkClipPolyData()  # keep f < 0: the inside of the curve
    inside.SetInputConnection(plane.GetOutputPort())
    inside.SetClipFunction(fit_filter.GetImplicitFunction())
    inside.InsideOutOn()
    inside_actor = vtkActor()
    inside_mapper = vtkPolyDataMapper()
    inside_mapper.SetInputConnection(inside.GetOutputPort())
    inside_mapper.ScalarVisibilityOff()
    inside_actor.SetMapper(inside_mapper)
    inside_actor.GetProperty().SetColor(0.85, 0.88, 0.95)
    inside_actor.GetProperty().LightingOff()

    iso = vtkContourFilter()  # the field output, contoured by VTK itself
    iso.SetInputConnection(fit_filter.GetOutputPort(0))
    iso.SetValue(0, 0.0)
    iso_mapper = vtkPolyDataMapper()
    iso_mapper.SetInputConnection(iso.GetOutputPort())
    iso_mapper.ScalarVisibilityOff()
    iso_actor = vtkActor()
    iso_actor.SetMapper(iso_mapper)
    iso_actor.GetProperty().SetColor(0.2, 0.2, 0.2)
    iso_actor.GetProperty().SetLineWidth(1.0)
    iso_actor.SetPosition(0, 0, 0.01)

    lut = vtkLookupTable()  # additional = 0: blue, 1: red
    lut.SetNumberOfTableValues(2)
    lut.SetTableValue(0, 0.12, 0.37, 0.75, 1.0)
    lut.SetTableValue(1, 0.89, 0.10, 0.11, 1.0)
    lut.SetTableRange(0, 1)
    lut.Build()
    curve_mapper = vtkPolyDataMapper()
    curve_mapper.SetInputConnection(fit_filter.GetOutputPort(1))
    curve_mapper.SetScalarModeToUseCellFieldData()
    curve_mapper.SelectColorArray("additional")
    curve_mapper.SetLookupTable(lut)
    curve_mapper.SetScalarRange(0, 1)
    curve_actor = vtkActor()
    curve_actor.SetMapper(curve_mapper)
    curve_actor.GetProperty().SetLineWidth(4.0)
    curve_actor.GetProperty().SetRenderLinesAsTubes(True)
    curve_actor.SetPosition(0, 0, 0.02)

    text = vtkTextActor()
    text.GetTextProperty().SetColor(0, 0, 0)
    text.GetTextProperty().SetFontSize(18)
    text.SetPosition(10, 10)

    renderer = vtkRenderer()
    renderer.SetBackground(1, 1, 1)
    for actor in (inside_actor, iso_actor, curve_actor, text):
        renderer.AddActor(actor)
    window = vtkRenderWindow()
    window.SetOffScreenRendering(True)
    window.SetSize(700, 700)
    window.AddRenderer(renderer)
    camera = renderer.GetActiveCamera()
    camera.ParallelProjectionOn()
    camera.SetFocalPoint((xmin + xmax) / 2, (ymin + ymax) / 2, 0)
    camera.SetPosition((xmin + xmax) / 2, (ymin + ymax) / 2, 10)
    camera.SetViewUp(0, 1, 0)
    renderer.ResetCamera(xmin, xmax, ymin, ymax, 0, 0.02)
    return window, text, inside


def save_png(window: vtkRenderWindow, path: Path) -> None:
    grab = vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.ReadFrontBufferOff()
    writer = vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputConnection(grab.GetOutputPort())
    writer.Write()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=Path("."), help="folder for the results")
    parser.add_argument("--shape", default="triangle", help="built-in shape name")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)

    points = abff_vtk.load_shape(args.shape).points
    write_input(points, args.output / "points.vtp")

    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(args.output / "points.vtp"))
    fit_filter = FitFilter()
    fit_filter.SetInputConnection(reader.GetOutputPort())
    fit_filter.SetMethod("abff")
    fit_filter.SetResolution(256)
    fit_filter.Update()  # the curve's domain is needed to place the clip mesh
    if fit_filter.last_error:
        raise SystemExit(f"fit failed: {fit_filter.last_error}")
    window, text, _ = build_scene(fit_filter, fit_filter.GetCurve().domain)

    for method in ("abff", "af"):
        fit_filter.SetMethod(method)  # Modified() only if it changes
        fit_filter.Update()  # the clip's function (the same object) follows the new curve
        lines = fit_filter.GetOutputDataObject(1)
        additional = lines.GetCellData().GetArray("additional")
        n_extra = int(sum(additional.GetValue(i) for i in range(additional.GetNumberOfTuples())))
        text.SetInput(f"{args.shape}, method {method}: {n_extra} additional branch(es)")
        window.Render()
        runs = fit_filter.execution_count
        window.Render()  # nothing changed: no re-execution
        assert fit_filter.execution_count == runs
        save_png(window, args.output / f"pipeline_{method}.png")
        print(f"{method}: {lines.GetNumberOfCells()} branch(es), filter ran {runs} time(s)")

    fit_filter.SetMethod("abff")
    for writer, port, name in (
        (vtkXMLImageDataWriter(), 0, "field.vti"),
        (vtkXMLPolyDataWriter(), 1, "curve.vtp"),
    ):
        writer.SetInputConnection(fit_filter.GetOutputPort(port))
        writer.SetFileName(str(args.output / name))
        writer.Write()
    print(f"results in {args.output.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
