"""The zero set of an implicit B-spline (being split into modules, issue 13)."""

from .crossings import (  # noqa: F401
    _COEF,
    _HI,
    _LO,
    _POS,
    MERGE_TOLERANCE,
    ZeroSet,
    _bisect,
    _clear_of_zero,
    _knot_cell_nets,
    _sub_nets,
    bernstein_maps,
    zero_set,
)

__all__ = ["ZeroSet", "zero_set"]
