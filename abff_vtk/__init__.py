"""abff-vtk: additional-branch-free algebraic B-spline curve fitting."""

from .errors import (
    AbffError,
    CurveFormatError,
    ExtractionError,
    FitError,
    InputError,
    PointsFileError,
)
from .spline import ImplicitBSpline

__all__ = [
    "AbffError",
    "CurveFormatError",
    "ExtractionError",
    "FitError",
    "InputError",
    "PointsFileError",
    "ImplicitBSpline",
]
__version__ = "0.1.0"
