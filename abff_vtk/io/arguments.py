"""Checks every reader makes first (a path, a size limit), and numbers as messages show them."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import ImageFileError, InputError


def _limit(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _file_name(path: Any, what: str) -> str:
    try:
        name = os.fspath(path)
    except TypeError:
        raise ImageFileError(
            f"{what} path must be a string or path-like, got {type(path).__name__}"
        ) from None
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    if "\0" in name:
        raise ImageFileError(f"{what} path {name!r} contains a NUL character: check the path")
    return name


def _fmt(value: float) -> str:
    return f"{value:.6g}"
