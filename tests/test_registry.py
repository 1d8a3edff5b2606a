"""Tests of abff_vtk.registry: plugins found through entry points, as pip installs them."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from abff_vtk import InputError

EXAMPLE_PLUGIN = Path(__file__).resolve().parents[1] / "plugins" / "example_plugin"


def _install_example_plugin(target: Path, module_value: str) -> None:
    """Install the example plugin into ``target`` as pip would: package + dist-info."""
    import shutil

    package = EXAMPLE_PLUGIN / "abff_vtk_example_plugin"
    shutil.copytree(package, target / "abff_vtk_example_plugin")
    info = target / "abff_vtk_example_plugin-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: abff-vtk-example-plugin\nVersion: 0.1.0\n"
    )
    (info / "entry_points.txt").write_text(
        textwrap.dedent(
            f"""\
            [abff_vtk.point_sources]
            example_star = {module_value}
            broken_source = abff_vtk_no_such_module:nothing

            [abff_vtk.selection_methods]
            heaviest_row = abff_vtk_example_plugin:HEAVIEST_ROW
            """
        )
    )


def test_registry_finds_an_installed_plugin(tmp_path, monkeypatch):
    from abff_vtk import registry

    # the example plugin's own pyproject declares exactly the entry point we install
    assert (
        'example_star = "abff_vtk_example_plugin:star_points"'
        in (EXAMPLE_PLUGIN / "pyproject.toml").read_text()
    )
    _install_example_plugin(tmp_path, "abff_vtk_example_plugin:star_points")
    monkeypatch.syspath_prepend(str(tmp_path))
    found = registry.available(registry.POINT_SOURCES)
    assert {"example_star", "broken_source"} <= set(found)
    star = registry.load(registry.POINT_SOURCES, "example_star")
    points = star(count=100, arms=5, depth=0.2, centre=(0.5, 0.5), radius=0.3)
    radius = np.hypot(points[:, 0] - 0.5, points[:, 1] - 0.5)
    assert points.shape == (100, 2)
    assert radius.max() == pytest.approx(0.36) and radius.min() == pytest.approx(0.24, abs=2e-3)
    with pytest.raises(registry.PluginError, match="abff-vtk-example-plugin"):
        registry.load(registry.POINT_SOURCES, "broken_source")
    with pytest.raises(InputError, match="example_star"):
        registry.load(registry.POINT_SOURCES, "no_such_source")
    with pytest.raises(InputError, match="unknown plugin group"):
        registry.available("abff_vtk.colours")


def test_a_plugin_selection_method_runs_in_a_fit(tmp_path, monkeypatch):
    from abff_vtk import ABFFOptions, Strategy, fit, load_shape, registry

    _install_example_plugin(tmp_path, "abff_vtk_example_plugin:star_points")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "heaviest_row" in registry.available(registry.SELECTION_METHODS)
    # the built-ins are registered in the same group
    assert {"1O", "4IOLR", "M"} <= set(registry.available(registry.SELECTION_METHODS))
    pts = load_shape("cncv1").points
    strategy = Strategy(selection=("heaviest_row",) * 2, distance="geometric", damping=1e-4)
    result = fit(pts, options=ABFFOptions(strategy=strategy))
    dff = fit(pts, method="dff")
    # the plugin's steps ran (K coefficients each) and improved on the DFF start
    assert result.report.rounds[0].attempted > 0
    assert result.report.error.G < 0.5 * dff.report.error.G
    assert result.report.branches.count == 1
    with pytest.raises(InputError, match="unknown selection method"):
        Strategy(selection=("no_such_method",))
