"""Coefficient-selection methods of the calibration (section 3.2, Fig. 3 of the paper).

Given a raw point ``P`` and the current curve, a method chooses which of the
``K x K`` coefficients whose basis functions are non-zero at ``P`` (its
*influence block*) one calibration adjusts.  Our reading of each method, where
the paper leaves room:

``1O`` / ``1I``
    The coefficient whose Greville abscissa is nearest to ``P`` inside the
    quarter-plane fan (half-angle 45 degrees) around the outer (``grad f``) /
    inner (``-grad f``) normal at ``P``; if the fan holds none, the one best
    aligned with that normal.  (``f < 0`` inside, so ``grad f`` points out.)
``1R``
    A uniformly random coefficient of the influence block (seeded generator).
``1H``
    The coefficient with the largest basis value ``N_s(y) N_t(x)`` at ``P``.
``2IO``
    The ``1O`` and the ``1I`` coefficient (one if they coincide).
``2O`` / ``2I``
    The two coefficients nearest to ``P`` in the outer / inner fan.
``4IIOO``
    A 2 x 2 block of adjacent coefficients whose Greville points straddle the
    curve: at least one and at most two of them inside (``f < 0`` at the
    Greville point, evaluated with the current coefficients when the point is
    calibrated), preferring a two-two split, then the largest basis weight at
    ``P``.  Blocks may stick out of the influence block by one; members that
    do not influence ``P`` are dropped (Fig. 3g).
``4IOLR``
    The 2 x 2 block whose Greville abscissae surround ``P``.
``M``
    The influence block without the rows and columns *near its boundary*: those
    whose one-dimensional basis value at ``P`` is below a tenth of the largest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["SELECTION_METHODS", "SelectionMethod", "method_code", "is_known_method"]

#: Name -> integer code used inside the compiled engine.
SELECTION_METHODS = {
    "1O": 0,
    "1I": 1,
    "1R": 2,
    "1H": 3,
    "2IO": 4,
    "2O": 5,
    "2I": 6,
    "4IIOO": 7,
    "4IOLR": 8,
    "M": 9,
}

#: The fan of the ``1O`` / ``1I`` methods (cosine of its half-angle) and the
#: fraction of ``M`` (see the module docstring).
COS_FAN = float(np.cos(np.pi / 4))
M_FRACTION = 0.1


# The built-in methods are declared in abff-vtk's own pyproject.toml in the
# ``abff_vtk.selection_methods`` entry-point group, like a plugin's, through
# these module attributes (their values are the method names).
for _name in SELECTION_METHODS:
    globals()[f"BUILTIN_{_name}"] = _name
del _name

#: Codes of plugin methods start here; the compiled engine calls them in object mode.
PLUGIN_CODE_BASE = 100
_PLUGIN_METHODS: dict[int, SelectionMethod] = {}


@dataclass(frozen=True)
class SelectionMethod:
    """A coefficient-selection method written in Python, registered by a plugin.

    Declare an instance in the ``abff_vtk.selection_methods`` entry-point group
    (see :mod:`abff_vtk.registry`); a strategy then names it like a built-in.

    Parameters
    ----------
    name : str
        Name used in strategies.
    select : callable
        ``select(point, gradient, block, basis, coefficients, order)`` with
        ``point = (x, y)``, ``gradient = (fx, fy)`` at the point, ``block =
        (s0, t0)`` the first row and column of the point's influence block,
        ``basis = (by, bx)`` the ``K`` non-zero basis values in y and x, and the
        current ``(m, n)`` coefficient grid; returns ``(s, t)`` pairs.  Pairs
        outside the influence block are ignored, at most 16 are used.

    Examples
    --------
    >>> heaviest_row = SelectionMethod("row", lambda point, gradient, block, basis,
    ...     coefficients, order: [(block[0] + int(basis[0].argmax()), block[1] + b)
    ...                           for b in range(order)])
    >>> heaviest_row.name
    'row'
    """

    name: str
    select: Callable


def _plugin_code(name: str) -> int | None:
    from .. import registry

    for code, method in _PLUGIN_METHODS.items():
        if method.name == name:
            return code
    if name not in registry.available(registry.SELECTION_METHODS):
        return None
    method = registry.load(registry.SELECTION_METHODS, name)
    if isinstance(method, str) and method.upper() in SELECTION_METHODS:
        return SELECTION_METHODS[method.upper()]  # a built-in, registered the same way
    if not isinstance(method, SelectionMethod):
        from ..errors import InputError

        raise InputError(
            f"the plugin selection method {name!r} must be an abff_vtk SelectionMethod, "
            f"got {type(method).__name__}"
        )
    code = PLUGIN_CODE_BASE + len(_PLUGIN_METHODS)
    _PLUGIN_METHODS[code] = method
    return code


def is_known_method(name: str) -> bool:
    """A built-in method or one registered by a plugin."""
    return str(name).upper() in SELECTION_METHODS or _plugin_code(str(name)) is not None


def method_code(name: str) -> int:
    """Integer code of a selection method name (built-ins case-insensitive)."""
    from ..errors import InputError

    key = str(name).upper()
    if key in SELECTION_METHODS:
        return SELECTION_METHODS[key]
    code = _plugin_code(str(name))
    if code is None:
        raise InputError(
            f"unknown coefficient-selection method {name!r}; choose from "
            f"{', '.join(SELECTION_METHODS)} or a registered plugin method"
        )
    return code


def _plugin_select(code, px, py, gx, gy, fy0, fx0, by, bx, coef, m, n, order, out) -> int:
    """Run a plugin method (object mode) and keep its picks inside the influence block."""
    picks = _PLUGIN_METHODS[int(code)].select(
        point=(float(px), float(py)), gradient=(float(gx), float(gy)), block=(int(fy0), int(fx0)),
        basis=(np.asarray(by), np.asarray(bx)), coefficients=np.asarray(coef).reshape(m, n),
        order=int(order),
    )  # fmt: skip
    count = 0
    for s, t in picks:
        if fy0 <= s < fy0 + order and fx0 <= t < fx0 + order and count < out.shape[0]:
            j = int(s) * n + int(t)
            if j not in out[:count]:
                out[count] = j
                count += 1
    return count
