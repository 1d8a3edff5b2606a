"""Interoperation of fitted curves with VTK, PyVista and OpenCV: data sets, pipeline algorithms, files, plots, pictures.

``vtk_data``
    The sampled field image, the exact Lagrange mesh and the implicit function
    of a curve; the curve stored in (and read from) a data set's field data.
``vtk_lines``
    The certified zero set as labelled polylines, one per branch
    (:func:`zero_set_lines`), and the sampled cross-checks
    (:func:`sampled_zero_lines`, :func:`count_branches_vtk`).
``vtk_files``
    ``.vti`` and ``.vtp`` files for ParaView, written atomically.
``vtk_contours``
    The closed contours of a ``vtkPolyData`` (:func:`contours_from_polydata`):
    polylines, line soup and broken strips chained into loops.
``vtk_algorithms``
    ``VTKPythonAlgorithmBase`` algorithms: :class:`FitFilter`, :class:`CurveSource`.
``plots``
    PyVista pictures of a fit, off-screen or into a plotter's subplot (:func:`plot_fit`).
``accessor``
    The ``abff`` namespace of PyVista data sets: ``mesh.abff.fit()`` on
    ``PolyData`` (:class:`PolyDataAccessor`), ``image.abff.fit(level=...)``
    on ``ImageData`` (:class:`ImageDataAccessor`).
``reader``
    ``pyvista.read("curve.json")``: curve files as polylines (:func:`read_curve`).
``picture``
    A quick OpenCV PNG of a fit (:func:`draw_fit`), no rendering needed.
``svg``
    The zero set as an SVG drawing for drawing tools (:func:`write_svg`), no rendering needed.

Words: a *contour* is a list of points along an outline (what a fit takes,
what :func:`contours_from_polydata` returns); a curve's zero set is made of
*branches*, drawn as *lines*.  A ``resolution`` is ``(rows, columns)`` =
``(ny, nx)``, rows first like a grid's ``size``.

VTK and PyVista take about a second to import, so the names below load their
module on first use: ``import abff_vtk.interop`` imports neither.
"""

from __future__ import annotations

import importlib

#: Public name -> the module of this package that defines it (imported on first use).
_LAZY = {
    "DEFAULT_RESOLUTION": "vtk_data",
    "MAX_RESOLUTION": "vtk_data",
    "as_curve": "vtk_data",
    "curve_z": "vtk_data",
    "to_image_data": "vtk_data",
    "to_lagrange_grid": "vtk_data",
    "to_implicit_function": "vtk_data",
    "curve_from_field_data": "vtk_data",
    "zero_set_lines": "vtk_lines",
    "sampled_zero_lines": "vtk_lines",
    "count_branches_vtk": "vtk_lines",
    "write_vti": "vtk_files",
    "write_vtp": "vtk_files",
    "FitFilter": "vtk_algorithms",
    "CurveSource": "vtk_algorithms",
    "contours_from_polydata": "vtk_contours",
    "plot_fit": "plots",
    "IMAGE_CMAP": "plots",
    "PolyDataAccessor": "accessor",
    "ImageDataAccessor": "accessor",
    "read_curve": "reader",
    "MAIN_COLOR": "plots",
    "ADDITIONAL_COLOR": "plots",
    "POINT_COLOR": "plots",
    "FIELD_CMAP": "plots",
    "draw_fit": "picture",
    "curve_y_down": "picture",
    "draw_fits": "picture",
    "write_picture": "picture",
    "check_picture_name": "picture",
    "svg_text": "svg",
    "write_svg": "svg",
}
__all__ = list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
