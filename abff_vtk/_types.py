"""Type aliases of the public signatures (for type checkers and readers; nothing at run time).

The aliases are strings (:pep:`613` type aliases), so that this module imports nothing
of the package: every module may use them under ``from __future__ import annotations``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeAlias

if TYPE_CHECKING:  # the names the aliases refer to
    import collections.abc
    import os
    import typing

    import numpy.typing

    import abff_vtk

__all__ = ["PointsLike", "CurveLike", "SizeLike", "ResolutionLike", "PairLike"]

#: One contour (an ``(N, 2)`` array, or ``(N, 3)`` in a plane ``z = constant``) or a
#: list of contours: anything :func:`abff_vtk.points.as_contours` accepts.
PointsLike: TypeAlias = "numpy.typing.ArrayLike | collections.abc.Sequence[numpy.typing.ArrayLike]"
#: A curve, its :meth:`~abff_vtk.ImplicitBSpline.to_dict` form, or the path of its JSON file.
CurveLike: TypeAlias = (
    "abff_vtk.ImplicitBSpline | collections.abc.Mapping[str, typing.Any] | str | os.PathLike"
)
#: A coefficient grid: ``N``, ``(m, n)``, ``"MxN"``, ``"auto"`` or an :class:`~abff_vtk.AutoSize`.
SizeLike: TypeAlias = "int | tuple[int, int] | str | abff_vtk.AutoSize"
#: Samples ``(rows, columns)`` = ``(ny, nx)``, or one int for both.
ResolutionLike: TypeAlias = "int | tuple[int, int]"
#: Two numbers, ``(x, y)``.
PairLike: TypeAlias = "tuple[float, float] | collections.abc.Sequence[float]"
