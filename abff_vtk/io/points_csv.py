"""Points files written by the package: ``(N, 2)`` points as an ``x,y`` CSV file, atomically."""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from ..files import atomic_path

__all__ = ["write_points_csv"]


def write_points_csv(path: str | os.PathLike[str], points: ArrayLike) -> None:
    """Write ``(N, 2)`` points to a CSV file with an ``x,y`` header, atomically.

    The file is written next to its destination under a temporary name and
    moved into place with :func:`os.replace`, so a reader never sees half a file.

    Examples
    --------
    >>> import os, tempfile
    >>> from abff_vtk.io import write_points_csv
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> write_points_csv(path, [[0.5, 1.0], [2.0, 3.25]])
    >>> print(open(path).read().strip())
    x,y
    0.5,1.0
    2.0,3.25
    """
    name = os.fspath(path)
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or not np.all(np.isfinite(array)):
        raise InputError(f"points must be a finite (N, 2) array, got shape {array.shape}")
    with atomic_path(name) as temporary:  # failures become OutputFileError
        with open(temporary, "w", encoding="ascii", newline="") as stream:
            stream.write("x,y\n")
            # repr: the shortest text that reads back to the same double
            stream.writelines(f"{float(x)!r},{float(y)!r}\n" for x, y in array)
