"""The compiled calibration kernels (numba, nopython), private to :mod:`abff_vtk.fitting`.

One concept per module, imported in this order (no module imports a later one):

``bundles``
    Named slots and bundles of the kernels' arguments and results.
``evaluation``
    ``f`` and ``grad f`` of the spline at points, basis values, the error measures.
``topology``
    The topology guard: sampled ``f`` and its sign components.
``exact``
    Exact (Levenberg–Marquardt) steps of sweep rounds and the banded model's algebra.
``point_round``
    One point round (local steps, point by point).
``sweep_round``
    One sweep round (one model of all points, Gauss–Seidel or exact steps).

The documented side is :func:`abff_vtk.fitting.calibration.calibrate`.
"""
