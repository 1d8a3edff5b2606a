"""Extension points: third-party coefficient-selection methods and point-cloud sources.

A distribution extends abff-vtk by declaring Python entry points in one of the
groups below (in its ``pyproject.toml``)::

    [project.entry-points."abff_vtk.point_sources"]
    star = "my_package.sources:star_points"

    [project.entry-points."abff_vtk.selection_methods"]
    nearest3 = "my_package.selection:NEAREST3"

Nothing is imported until a plugin is asked for by name (like PyVista's
``pyvista.accessors`` group), so a broken plugin cannot break
``import abff_vtk``; loading it reports which distribution failed.  The
toolkit's built-in sources and methods are declared in abff-vtk's own
``pyproject.toml`` the same way, so they are found by the same lookup.

Protocols
---------
``abff_vtk.point_sources``
    A callable taking keyword options and returning the points of one shape:
    an ``(N, 2)`` array of an ordered closed contour or a list of them.
``abff_vtk.selection_methods``
    A :class:`abff_vtk.fitting.selection.SelectionMethod` (a Python function the
    compiled calibration engine calls in object mode), named in strategies like
    a built-in; the built-in methods are entries of this group too.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points
from typing import Any

from .errors import AbffError, InputError

__all__ = ["GROUPS", "POINT_SOURCES", "SELECTION_METHODS", "PluginError", "available", "load"]

POINT_SOURCES = "abff_vtk.point_sources"
SELECTION_METHODS = "abff_vtk.selection_methods"
GROUPS = (POINT_SOURCES, SELECTION_METHODS)


class PluginError(AbffError, ImportError):
    """A registered plugin could not be imported."""


def _check_group(group: str) -> None:
    if group not in GROUPS:
        raise InputError(f"unknown plugin group {group!r}; the groups are {', '.join(GROUPS)}")


def available(group: str) -> dict[str, EntryPoint]:
    """The plugins registered in ``group``, by name, without importing any of them.

    Parameters
    ----------
    group : str
        :data:`POINT_SOURCES` or :data:`SELECTION_METHODS`.

    Returns
    -------
    dict of str to importlib.metadata.EntryPoint
        Sorted by name.  When two distributions register the same name, the
        first one found wins (as for console scripts).

    Examples
    --------
    >>> from abff_vtk import registry
    >>> isinstance(registry.available(registry.POINT_SOURCES), dict)
    True
    """
    _check_group(group)
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=group):
        found.setdefault(ep.name, ep)
    return dict(sorted(found.items()))


def load(group: str, name: str) -> Any:
    """Import and return the plugin ``name`` of ``group``.

    Raises
    ------
    InputError
        No plugin of that name is registered (the message lists those that are).
    PluginError
        The plugin is registered but importing it failed.

    Examples
    --------
    >>> from abff_vtk import registry
    >>> registry.load(registry.POINT_SOURCES, "no-such-source")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: no plugin 'no-such-source' in abff_vtk.point_sources; ...
    """
    plugins = available(group)
    if name not in plugins:
        names = ", ".join(plugins) or "none installed"
        raise InputError(f"no plugin {name!r} in {group}; available: {names}")
    ep = plugins[name]
    try:
        return ep.load()
    except Exception as exc:  # any import-time failure of third-party code
        dist = getattr(ep.dist, "name", None) or "an unknown distribution"
        raise PluginError(
            f"plugin {name!r} of {group} ({ep.value}, from {dist}) failed to load: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
