"""The compiled calibration kernels (numba, nopython), private to :mod:`abff_vtk.fitting`.

One concept per module, each importing only the ones above it:

``bundles``
    Named slots and bundles of the kernels' arguments and results.
``dense``
    The small dense Cholesky solve.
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
``algebraic``
    AF's normal equations in banded tensor form and their envelope Cholesky solve.
``inputs``
    What the rounds are given, built from a layout and a strategy (NumPy).

The kernels' flag ``distance_residuals`` chooses residuals ``f / |grad f|``
(first-order distances; the strategies' ``distance="geometric"``) over ``f``.
The documented side is :func:`abff_vtk.fitting.calibration.calibrate`.
"""
