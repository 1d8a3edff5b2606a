"""abff-vtk: additional-branch-free algebraic B-spline curve fitting.

The public API: :func:`fit` turns closed contour points into an
:class:`ImplicitBSpline` curve plus a report; the settings of one method are
one object (:class:`ABFFOptions`, :class:`AFOptions`) and an automatic grid
size is :class:`AutoSize`; :func:`geometric_error` and :func:`branch_report`
measure any curve against points.

>>> import abff_vtk
>>> result = abff_vtk.fit(abff_vtk.load_shape("cncv1").points, "abff", size=13,
...                       options=abff_vtk.ABFFOptions(strategy="fast"))
>>> result.report.branches.ok
True
"""

from .errors import (
    AbffError,
    CurveFormatError,
    ExtractionError,
    FitError,
    InputError,
    PointsFileError,
)
from .fitting import (
    GEOMETRIC_STRATEGY,
    PAPER_STRATEGY,
    STRATEGIES,
    ABFFOptions,
    AFOptions,
    AutoSize,
    FitReport,
    FitResult,
    RoundReport,
    Strategy,
    fit,
)
from .measures import BranchReport, GeometricError, branch_report, geometric_error
from .points import load_points
from .shapes import load_shape, shape_suite
from .spline import ImplicitBSpline
from .zeroset import ZeroSet, zero_set

__all__ = [
    "AbffError",
    "CurveFormatError",
    "ExtractionError",
    "FitError",
    "InputError",
    "PointsFileError",
    "ImplicitBSpline",
    "fit",
    "ABFFOptions",
    "AFOptions",
    "AutoSize",
    "FitResult",
    "FitReport",
    "RoundReport",
    "Strategy",
    "PAPER_STRATEGY",
    "GEOMETRIC_STRATEGY",
    "STRATEGIES",
    "geometric_error",
    "branch_report",
    "GeometricError",
    "BranchReport",
    "zero_set",
    "ZeroSet",
    "load_points",
    "load_shape",
    "shape_suite",
]
__version__ = "0.1.0"

#: VTK and PyVista take about a second to import: their parts load on first use.
_LAZY = {
    "to_image_data": "interop.vtk_data",
    "to_implicit_function": "interop.vtk_data",
    "count_branches_vtk": "interop.vtk_lines",
    "write_vti": "interop.vtk_files",
    "write_vtp": "interop.vtk_files",
    "plot_fit": "interop.plots",
    "FitFilter": "interop.vtk_algorithms",
    "CurveSource": "interop.vtk_algorithms",
    "extract_contours": "extraction",
    "contours_from_file": "extraction",
    "read_image": "io",
    "read_volume": "io",
    "volume_slice": "io",
    "extract_slice_contours": "extraction",
    "fit_picture_contour": "fitting.pictures",
    "PictureFit": "fitting.pictures",
}
__all__ += list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'abff_vtk' has no attribute {name!r}")
