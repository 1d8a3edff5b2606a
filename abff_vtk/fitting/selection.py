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
from numba import njit, objmode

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

_COS_FAN = np.cos(np.pi / 4)
_M_FRACTION = 0.1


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


@njit(cache=True, inline="always")
def _next_random(rng):
    """splitmix64 step; returns a float in [0, 1)."""
    z = rng[0] + np.uint64(0x9E3779B97F4A7C15)
    rng[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _fan(k, sign, count, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, start):
    """Up to ``count`` coefficients nearest to P in the fan around sign*normal."""
    norm = np.sqrt(gx * gx + gy * gy)
    nx, ny = 0.0, 0.0
    if norm > 0.0:
        nx, ny = sign * gx / norm, sign * gy / norm
    best_d = np.full(count, np.inf)
    best_j = np.full(count, -1, dtype=np.int64)
    # fallback: best aligned
    fb_c = -np.inf
    fb_j = -1
    for a in range(order):
        s = fy0 + a
        for b in range(order):
            t = fx0 + b
            vx, vy = gvx[t] - px, gvy[s] - py
            d = np.sqrt(vx * vx + vy * vy)
            c = (vx * nx + vy * ny) / d if d > 0.0 else 1.0
            j = s * n + t
            if c > fb_c:
                fb_c, fb_j = c, j
            if c >= _COS_FAN:
                # insertion into the sorted best list
                for slot in range(count):
                    if d < best_d[slot]:
                        for q in range(count - 1, slot, -1):
                            best_d[q] = best_d[q - 1]
                            best_j[q] = best_j[q - 1]
                        best_d[slot] = d
                        best_j[slot] = j
                        break
    found = 0
    for slot in range(count):
        if best_j[slot] >= 0:
            out[start + found] = best_j[slot]
            found += 1
    if found == 0:
        out[start] = fb_j
        found = 1
    return found


@njit(cache=True)
def greville_value(coef, s, t, m, n, order):
    """f at the Greville abscissa of c[s, t] (a fixed 3 x 3 stencil on uniform knots)."""
    if order == 3:
        w0, w1 = 0.125, 0.75
    else:
        w0, w1 = 1.0 / 6.0, 2.0 / 3.0
    if s < 1 or t < 1 or s > m - 2 or t > n - 2:
        return coef[s * n + t]
    total = 0.0
    for da in range(-1, 2):
        wa = w1 if da == 0 else w0
        for db in range(-1, 2):
            wb = w1 if db == 0 else w0
            total += wa * wb * coef[(s + da) * n + (t + db)]
    return total


@njit(cache=True)
def select(
    code, k, px, py, gx, gy, fy0, fx0, by, bx, coef, m, n, order, gvx, gvy, ux, uy, rng, out
):
    """Fill ``out`` with the flat indices ``s * n + t`` chosen for point k; return the count."""
    if code >= PLUGIN_CODE_BASE:
        with objmode(count="int64"):
            count = _plugin_select(code, px, py, gx, gy, fy0, fx0, by, bx, coef, m, n, order, out)
        return count
    if code == 0 or code == 1:
        return _fan(
            k, 1.0 if code == 0 else -1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0
        )
    if code == 2:
        a = min(int(_next_random(rng) * order), order - 1)
        b = min(int(_next_random(rng) * order), order - 1)
        out[0] = (fy0 + a) * n + fx0 + b
        return 1
    if code == 3:
        best = -1.0
        for a in range(order):
            for b in range(order):
                w = by[a] * bx[b]
                if w > best:
                    best = w
                    out[0] = (fy0 + a) * n + fx0 + b
        return 1
    if code == 4:
        c1 = _fan(k, 1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0)
        c2 = _fan(k, -1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, c1)
        if out[1] == out[0]:
            return 1
        return c1 + c2
    if code == 5 or code == 6:
        return _fan(
            k, 1.0 if code == 5 else -1.0, 2, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0
        )
    if code == 7:
        best_score = -np.inf
        best_s, best_t = fy0, fx0
        for s0 in range(fy0 - 1, fy0 + order):
            if s0 < 0 or s0 + 1 >= m:
                continue
            for t0 in range(fx0 - 1, fx0 + order):
                if t0 < 0 or t0 + 1 >= n:
                    continue
                inside = 0
                weight = 0.0
                members = 0
                for da in range(2):
                    for db in range(2):
                        s, t = s0 + da, t0 + db
                        if greville_value(coef, s, t, m, n, order) < 0.0:
                            inside += 1
                        a, b = s - fy0, t - fx0
                        if 0 <= a < order and 0 <= b < order:
                            weight += by[a] * bx[b]
                            members += 1
                if members < 2:
                    continue
                score = weight
                if inside == 2:
                    score += 20.0
                elif inside == 1:
                    score += 10.0
                elif inside > 2:
                    score -= 100.0
                if score > best_score:
                    best_score, best_s, best_t = score, s0, t0
        count = 0
        for da in range(2):
            for db in range(2):
                a, b = best_s + da - fy0, best_t + db - fx0
                if 0 <= a < order and 0 <= b < order:
                    out[count] = (best_s + da) * n + best_t + db
                    count += 1
        return count
    if code == 8:
        # Greville abscissa of basis t sits at t + K/2 in knot units
        t0 = int(np.floor(ux - 0.5 * order))
        s0 = int(np.floor(uy - 0.5 * order))
        t0 = min(max(t0, fx0), fx0 + order - 2)
        s0 = min(max(s0, fy0), fy0 + order - 2)
        count = 0
        for da in range(2):
            for db in range(2):
                out[count] = (s0 + da) * n + t0 + db
                count += 1
        return count
    # code == 9: M
    mx_b = 0.0
    mx_a = 0.0
    for a in range(order):
        mx_a = max(mx_a, by[a])
        mx_b = max(mx_b, bx[a])
    count = 0
    for a in range(order):
        if by[a] < _M_FRACTION * mx_a:
            continue
        for b in range(order):
            if bx[b] < _M_FRACTION * mx_b:
                continue
            out[count] = (fy0 + a) * n + fx0 + b
            count += 1
    return count
