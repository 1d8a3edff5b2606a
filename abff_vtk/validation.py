"""Checks of values at the public boundary: integers, reals, flags, point arrays, JSON-safe metadata.

The argument checks (:func:`check_integer`, :func:`check_real`,
:func:`check_flag`, :func:`as_point_array`) are the one place where the public
functions of the package validate plain values.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import AbffError, InputError

__all__ = ["as_point_array", "check_flag", "check_integer", "check_real"]

_MAX_METADATA_DEPTH = 32


# ------------------------------------------------------------ argument checks
def _kind(value) -> str:
    return type(value).__name__


def check_integer(
    value, name: str, *, minimum: int | None = None, maximum: int | None = None, hint: str = ""
) -> int:
    """``value`` as an ``int``: Python and NumPy integers only (not bools, floats or text).

    Raises
    ------
    InputError
        Naming ``name``, when ``value`` is not an integer or is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> check_integer(np.int32(3), "order")
    3
    >>> check_integer(3.0, "order")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: order must be an integer, got 3.0 (float)
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r} ({_kind(value)}){hint}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {value}{hint}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} must be at most {maximum}, got {value}{hint}")
    return value


def check_real(
    value,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: bool = False,
    hint: str = "",
) -> float:
    """``value`` as a finite ``float``: Python or NumPy integers and floats (not bools or text).

    ``minimum`` is inclusive unless ``exclusive_minimum``; ``maximum`` is inclusive.

    Raises
    ------
    InputError
        Naming ``name``, when ``value`` is not a real number, is NaN or
        infinite, or is out of range.

    Examples
    --------
    >>> check_real(1e-4, "omega1", minimum=0.0)
    0.0001
    >>> check_real("0.1", "margin")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: margin must be a number, got '0.1' (str)
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (numbers.Real, np.integer, np.floating)
    ):
        raise InputError(f"{name} must be a number, got {value!r} ({_kind(value)}){hint}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range
        number = math.copysign(math.inf, value)
    if not math.isfinite(number):
        raise InputError(f"{name} must be a finite number, got {value!r}{hint}")
    if minimum is not None and (number <= minimum if exclusive_minimum else number < minimum):
        relation = "greater than" if exclusive_minimum else "at least"
        raise InputError(f"{name} must be {relation} {minimum:g}, got {number:g}{hint}")
    if maximum is not None and number > maximum:
        raise InputError(f"{name} must be at most {maximum:g}, got {number:g}{hint}")
    return number


def check_flag(value, name: str) -> bool:
    """``value`` as a ``bool``: ``True``/``False`` (Python or NumPy) only.

    Examples
    --------
    >>> check_flag(False, "measure")
    False
    """
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be True or False, got {value!r} ({_kind(value)})")
    return bool(value)


def _real_array(raw, what: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``raw`` as a float64 array, refusing what is not real numbers.

    Returns the array and, for a masked array, its mask (else ``None``); masked
    entries of the array are NaN.
    """
    mask = None
    if np.ma.isMaskedArray(raw):
        mask = np.ma.getmaskarray(raw)
        raw = np.ma.getdata(raw)
    try:
        array = np.asarray(raw)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise InputError(f"{what}: points must be numbers of shape (N, 2): {exc}") from None
    kind = array.dtype.kind
    if kind == "c":
        raise InputError(
            f"{what}: points are complex numbers; pass real (x, y) pairs "
            "(for points stored as x + iy: np.c_[z.real, z.imag])"
        )
    if kind == "b":
        raise InputError(f"{what}: points are booleans; pass (x, y) numbers")
    if kind not in "iuf":
        described = {"U": "text", "S": "bytes", "O": "Python objects", "V": "structured records"}
        raise InputError(
            f"{what}: points must be numbers (int or float), got an array of "
            f"{described.get(kind, str(array.dtype))}; convert them to an (N, 2) float array"
        )
    with np.errstate(over="ignore"):  # a long double beyond the float range becomes inf
        array = np.array(array, dtype=np.float64)
    if mask is not None:
        mask = np.broadcast_to(mask, array.shape)
        array[mask] = np.nan
    return array, mask


def as_point_array(points, *, name: str = "points", finite: bool = True) -> np.ndarray:
    """``points`` as an ``(N, 2)`` float64 array; one ``(2,)`` pair is one point.

    Masked entries of a masked array become NaN.  With ``finite`` (the default)
    NaN or infinite coordinates are refused; without, they are kept (the
    curve's evaluation returns NaN for them).

    Raises
    ------
    InputError
        Not real numbers, not ``(N, 2)``, or (with ``finite``) not finite.
    """
    pts, _ = _real_array(points, name)
    if pts.ndim == 1 and pts.size == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{name} must have shape (N, 2), got {pts.shape}")
    if finite and not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise InputError(f"{name}: {bad} point(s) are NaN, infinite or masked; remove them first")
    return pts


# ------------------------------------------- arrays of numbers, JSON values
def _is_real_type(kind: type) -> bool:
    return issubclass(kind, numbers.Real) and not issubclass(kind, (bool, np.bool_))


def _numbers(value: Any, name: str, ndim: int, *, longest: int, most: int, error: type[AbffError]):
    """Nested lists (or an array) of real numbers as a float64 array, strictly.

    Refuses text (even "1.5"), bools, None, numbers too large for a double and
    NaN or infinity, and checks the lengths (at most ``longest`` per axis, and
    ``most`` in all) before anything is allocated.
    """
    shape_hint = "a list of numbers" if ndim == 1 else "a list of rows of numbers"
    if np.ma.isMaskedArray(value) and np.ma.getmaskarray(value).any():
        raise error(f'"{name}" has masked entries: every number must be given')
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise error(f'"{name}" must hold numbers, got an array of {value.dtype}')
        if value.ndim != ndim:
            raise error(f'"{name}" must be {shape_hint}, got shape {value.shape}')
        if max(value.shape, default=0) > longest or value.size > most:
            raise error(
                f'"{name}" is too large: shape {value.shape}, over the limit of {longest} per '
                f"side and {most:,} in all"
            )
        with np.errstate(over="ignore"):
            array = value.astype(float)
    else:
        if not isinstance(value, (list, tuple)):
            raise error(f'"{name}" must be {shape_hint}, got {type(value).__name__}')
        rows = [value] if ndim == 1 else value
        if len(rows) > longest:
            raise error(f'"{name}" is too large: {len(rows)} rows, over the limit of {longest}')
        total = 0
        for row in rows:
            if ndim == 2 and not isinstance(row, (list, tuple, np.ndarray)):
                raise error(f'"{name}" must be {shape_hint}, got a row of {type(row).__name__}')
            if len(row) > longest:
                what = "a row of " if ndim == 2 else ""
                raise error(
                    f'"{name}" is too large: {what}{len(row)} numbers, over the limit of {longest}'
                )
            total += len(row)
            for kind in set(map(type, row)):
                if not _is_real_type(kind):
                    example = next(v for v in row if type(v) is kind)
                    raise error(
                        f'"{name}" must hold only numbers, got {example!r} ({kind.__name__})'
                    )
        if total > most:
            raise error(f'"{name}" is too large: {total} numbers, over the limit of {most:,}')
        if ndim == 2 and len({len(row) for row in rows}) > 1:
            raise error(f'"{name}" must be a rectangular grid: its rows differ in length')
        try:
            array = np.array(value, dtype=float)
        except OverflowError:
            raise error(f'"{name}" holds a number too large for a double') from None
        except (TypeError, ValueError) as exc:
            raise error(f'"{name}" must hold only numbers: {exc}') from None
        if array.ndim != ndim:
            raise error(f'"{name}" must be {shape_hint}, got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise error(f'"{name}" must hold only finite numbers (no NaN or infinity)')
    return array


def _json_safe(value: Any, where: str, error: type[AbffError], depth: int = 0) -> Any:
    """A plain-JSON copy of ``value``: str-keyed objects, lists, str, finite numbers, bools, None.

    NumPy scalars become Python numbers and tuples lists; anything else, NaN or
    infinity, and nesting deeper than 32 levels are refused.
    """
    if depth > _MAX_METADATA_DEPTH:
        raise error(f"{where} is nested more than {_MAX_METADATA_DEPTH} levels deep")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (numbers.Integral, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise error(
                f"{where} is {float(value)!r}: metadata must hold finite numbers (JSON has no "
                "NaN or infinity); use null (None) for a missing value"
            )
        return float(value)
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise error(f"{where} has the key {key!r}: metadata keys must be strings")
            out[key] = _json_safe(item, f"{where}[{key!r}]", error, depth + 1)
        return out
    if isinstance(value, (list, tuple)):
        return [_json_safe(item, f"{where}[{i}]", error, depth + 1) for i, item in enumerate(value)]
    raise error(
        f"{where} is a {type(value).__name__}: metadata may hold only objects with string "
        "keys, lists, strings, finite numbers, booleans and None"
    )


class _NonFiniteToken(Exception):
    """A NaN or Infinity token met while reading JSON (see :func:`_refuse_constant`)."""


def _refuse_constant(token: str):
    """A ``parse_constant`` hook for :func:`json.load`: refuse NaN and Infinity."""
    raise _NonFiniteToken(token)


def _array_input(value, *, flat: bool = False):
    """Constructor input as given (a list or tuple) or as an array (other array-likes)."""
    if isinstance(value, (list, tuple)):
        return value
    if not np.ma.isMaskedArray(value):  # (whose mask _numbers checks)
        try:
            value = np.asarray(value)
        except (TypeError, ValueError):
            return value
    return value.ravel() if flat else value
