"""The documentation against the code: the API list, the command-line options, the examples.

* ``docs/api/index.rst`` is the one list of public names: every name in the
  ``__all__`` of a public module must be on it (the Sphinx build, in ``.ci/run``,
  then fails on any docstring it cannot render).
* Every option of every subcommand is described in ``docs/user/cli.md`` (batch:
  ``docs/user/batch.md``), and every option those pages name exists.
* The ```` ```python ```` blocks of the README and the user guide run, in order,
  in a temporary folder (```` ```py ```` blocks are shown, not run: they need
  something the tests do not have, such as ParaView or an installed plugin).
* Relative links of the README lead to files that exist.
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

import pytest

import abff_vtk

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
API_INDEX = DOCS / "api" / "index.rst"
PUBLIC_MODULES = (
    "abff_vtk",
    "abff_vtk.interop",
    "abff_vtk.extraction",
    "abff_vtk.io",
    "abff_vtk.batch",
    "abff_vtk.field_quality",
    "abff_vtk.random_shapes",
    "abff_vtk.registry",
    "abff_vtk.errors",
    "abff_vtk.cli",
)


def documented_names() -> set[str]:
    """``module.name`` of every autosummary entry of docs/api/index.rst."""
    names, module, in_autosummary = set(), None, False
    for line in API_INDEX.read_text(encoding="utf-8").splitlines():
        if line.startswith(".. currentmodule::"):
            module = line.split("::", 1)[1].strip()
        elif line.startswith(".. autosummary::"):
            in_autosummary = True
        elif in_autosummary and line.strip() and not line.startswith("   "):
            in_autosummary = False
        elif in_autosummary and line.strip() and not line.strip().startswith(":"):
            names.add(f"{module}.{line.strip()}")
    return names


def resolve(dotted: str):
    module, name = dotted.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def test_api_reference_lists_every_public_name():
    listed = documented_names()
    objects = [resolve(name) for name in sorted(listed)]  # every entry exists
    missing = []
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            if f"{module_name}.{name}" in listed:
                continue
            obj = getattr(module, name)
            if not any(obj is other for other in objects):  # listed under another module
                missing.append(f"{module_name}.{name}")
    assert not missing, f"add these to docs/api/index.rst: {', '.join(missing)}"


def subcommand_options() -> dict[str, set[str]]:
    from abff_vtk.cli import build_parser

    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {
        name: {o for action in p._actions for o in action.option_strings if o.startswith("--")}
        - {"--help"}
        for name, p in sub.choices.items()
    }


def test_every_option_is_documented_and_every_documented_option_exists():
    options = subcommand_options()
    cli = (DOCS / "user" / "cli.md").read_text(encoding="utf-8")
    batch = (DOCS / "user" / "batch.md").read_text(encoding="utf-8")
    undocumented = {
        f"{command} {option}"
        for command, names in options.items()
        for option in names
        if f"`{option}" not in cli and not (command == "batch" and f"`{option}" in batch)
    }
    assert not undocumented, f"describe in docs/user/cli.md: {sorted(undocumented)}"
    known = set().union(*options.values()) | {"--version", "--help"}
    named = set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", cli))
    assert named <= known, f"docs/user/cli.md names unknown options: {sorted(named - known)}"


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(encoding="utf-8"), re.S | re.M)


def run_blocks(path: Path, folder: Path, monkeypatch) -> None:
    monkeypatch.chdir(folder)
    monkeypatch.setenv("DISPLAY", "")  # render off screen whatever the caller has
    namespace: dict = {"__name__": "__docs__"}
    blocks = python_blocks(path)
    assert blocks
    for i, block in enumerate(blocks):
        exec(compile(block, f"{path.name}, python block {i}", "exec"), namespace)  # noqa: S102


@pytest.mark.slow
def test_readme_examples_run(tmp_path, monkeypatch):
    run_blocks(ROOT / "README.md", tmp_path, monkeypatch)
    assert (tmp_path / "curve.json").is_file() and (tmp_path / "fit.png").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("page", ["python.md", "vtk-pyvista-paraview.md"])
def test_user_guide_examples_run(page, tmp_path, monkeypatch):
    if page == "python.md" and not hasattr(abff_vtk, "ABFFOptions"):
        pytest.skip("the option objects of fit() (issue 13) are not in this tree yet")
    run_blocks(DOCS / "user" / page, tmp_path, monkeypatch)


@pytest.mark.slow
def test_vtk_users_page_example_runs(tmp_path, monkeypatch):
    """docs/user/vtk.md: a clip built before the first fit follows two fits (VTK only).

    The ParaView page's example is ``plugins/paraview/check_in_pvpython.py``,
    run by ``tests/interop/test_paraview.py::test_plugin_in_pvpython``.
    """
    run_blocks(DOCS / "user" / "vtk.md", tmp_path, monkeypatch)


def test_readme_links_exist():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    relative = [t for t in targets if "://" not in t]
    assert relative
    missing = [t for t in relative if not (ROOT / t).exists()]
    assert not missing, f"README.md links to missing files: {missing}"


def test_pyvista_page_examples_run(tmp_path, monkeypatch):
    """docs/user/pyvista.md, headless: every block, and the pictures it says it writes."""
    run_blocks(DOCS / "user" / "pyvista.md", tmp_path, monkeypatch)
    for name in ("blob.json", "fork_and_blob.png", "fork.png"):
        assert (tmp_path / name).stat().st_size > 0, name
