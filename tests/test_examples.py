"""Smoke tests of the example scripts: each runs headless and writes its files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOImage import vtkPNGReader
from vtkmodules.vtkIOXML import vtkXMLImageDataReader, vtkXMLPolyDataReader

import abff_vtk

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# each script runs in a process of its own (several seconds each, most of it imports)
pytestmark = [pytest.mark.integration, pytest.mark.slow]


def run(script: str, tmp_path: Path) -> str:
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--output", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        # headless, whatever the caller has; this tree's abff_vtk (sys.path[0] is examples/)
        env={**os.environ, "DISPLAY": "", "PYTHONPATH": str(EXAMPLES.parent)},
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def read_png(path: Path) -> np.ndarray:
    assert path.is_file() and path.stat().st_size > 0, path
    reader = vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    return vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, -1)


def read_xml(path: Path, reader):
    assert path.is_file() and path.stat().st_size > 0, path
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def test_fit_image_contour(tmp_path):
    out = run("fit_image_contour.py", tmp_path)
    assert "ABFF: 1 branch(es)" in out
    for name in ("demo_input.png", "fit_abff.png", "fit_af.png"):
        picture = read_png(tmp_path / name)
        assert picture.std() > 5  # not a blank picture
    curve = abff_vtk.ImplicitBSpline.load(tmp_path / "curve.json")
    field = read_xml(tmp_path / "field.vti", vtkXMLImageDataReader())
    assert field.GetDimensions() == (256, 256, 1)
    lines = read_xml(tmp_path / "curve.vtp", vtkXMLPolyDataReader())
    assert lines.GetNumberOfCells() == 1
    # the stored curve and the written polyline agree: the vertices are on f = 0
    xy = vtk_to_numpy(lines.GetPoints().GetData())[:, :2]
    assert np.max(np.abs(curve.evaluate(xy))) < 1e-9


def test_pyvista_visual(tmp_path):
    run("pyvista_visual.py", tmp_path)
    views = read_png(tmp_path / "pyvista_views.png")
    assert views.shape[:2] == (520, 1500)
    assert read_png(tmp_path / "pyvista_abff.png").std() > 5


def test_vtk_pipeline(tmp_path):
    out = run("vtk_pipeline.py", tmp_path)
    assert "abff: 1 branch(es), filter ran 1 time(s)" in out
    assert "filter ran 2 time(s)" in out  # SetMethod("af") re-executed it once
    for name in ("pipeline_abff.png", "pipeline_af.png"):
        assert read_png(tmp_path / name).shape[:2] == (700, 700)
    points = read_xml(tmp_path / "points.vtp", vtkXMLPolyDataReader())
    assert points.GetNumberOfPoints() == len(abff_vtk.load_shape("triangle").points)
    field = read_xml(tmp_path / "field.vti", vtkXMLImageDataReader())
    assert field.GetPointData().GetArray("f") is not None
    assert read_xml(tmp_path / "curve.vtp", vtkXMLPolyDataReader()).GetNumberOfCells() >= 1
