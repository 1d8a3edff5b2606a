"""benchmarks/precision_shapes.py on a handful of shapes: the tables are there, failures are rows."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from abff_vtk import FitError

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # its markdown_report
    name = "abff_precision_shapes"
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / "precision_shapes.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    full = module.benchmark_shapes

    def few(seed, per_kind, quick):
        shapes = full(seed, 1, True)
        return [s for s in shapes if s.name in ("corner_spike00", "circle", "crown1_rot030")]

    monkeypatch.setattr(module, "benchmark_shapes", few)
    return module


def test_quick_run_writes_the_tables_and_reports_a_failed_fit(bench, tmp_path, capsys):
    dff = bench.METHODS["DFF"]

    def failing(points, order):
        if len(points) == 200:  # the circle
            raise FitError("simulated failure")
        return dff(points, order)

    bench.METHODS["DFF"] = failing
    try:
        assert bench.main([str(tmp_path), "--quick", "--seed", "2027"]) == 0
    finally:
        bench.METHODS["DFF"] = dff
    text = (tmp_path / "precision_shapes.md").read_text()
    for heading in ("## Findings", "### Summary, K = 3", "### Summary, K = 4",
                    "### Field quality, K = 4", "### Per shape, K = 3",
                    "Geometric mean of G / AF per kind"):  # fmt: skip
        assert heading in text
    assert "--quick --seed 2027" in text
    assert "| corner_spike00 | corner_spike |" in text and "| crown1_rot030 |" in text
    assert "failed" in text and "DFF, circle: FitError: simulated failure" in text
    data = json.loads((tmp_path / "precision_shapes.json").read_text())
    assert [s["name"] for s in data["shapes"]] == ["corner_spike00", "circle", "crown1_rot030"]
    per_shape = data["orders"]["3"]["per_shape"]
    assert set(per_shape) == set(bench.METHODS)
    assert per_shape["DFF"]["circle"]["G"] is None and per_shape["DFF"]["circle"]["failure"]
    default = per_shape["ABFF default"]["corner_spike00"]
    assert default["G"] > 0 and default["field"]["relative"]["0.05"]["median"] >= 0
    assert data["orders"]["4"]["summary"]["DFF"]["failed"] == ["circle"]
    assert "K=4 [3/3]" in capsys.readouterr().err
