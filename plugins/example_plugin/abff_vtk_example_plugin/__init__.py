"""An example abff-vtk plugin: a star-shaped point-cloud source and a selection method.

Installed (``pip install plugins/example_plugin``), they are found by
``abff_vtk.registry.load("abff_vtk.point_sources", "example_star")`` and by
naming ``"heaviest_row"`` in a calibration strategy, without any change to
abff-vtk itself.
"""

from __future__ import annotations

import numpy as np

__all__ = ["star_points", "HEAVIEST_ROW"]


def star_points(
    *, count: int = 240, arms: int = 5, depth: float = 0.25, centre=(0.5, 0.5), radius=0.35
) -> np.ndarray:
    """An ordered closed star outline ``r(t) = radius (1 + depth cos(arms t))``.

    Returns
    -------
    numpy.ndarray
        ``(count, 2)`` points, counter-clockwise, the first point not repeated.

    Examples
    --------
    >>> star_points(count=4, arms=2, depth=0.0, centre=(0, 0), radius=1.0).round(12)
    array([[ 1.,  0.],
           [ 0.,  1.],
           [-1.,  0.],
           [-0., -1.]])
    """
    if isinstance(count, bool) or int(count) != count or count < 3:
        raise ValueError(f"count must be an integer >= 3, got {count!r}")
    t = np.linspace(0.0, 2.0 * np.pi, int(count), endpoint=False)
    r = radius * (1.0 + depth * np.cos(arms * t))
    return np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])


def _heaviest_row(point, gradient, block, basis, coefficients, order):
    """The row of the influence block with the largest basis value in y."""
    row = block[0] + int(np.argmax(basis[0]))
    return [(row, block[1] + b) for b in range(order)]


def _selection_method():
    from abff_vtk.fitting.selection import SelectionMethod

    return SelectionMethod("heaviest_row", _heaviest_row)


#: A coefficient-selection method: the whole row of the influence block that
#: weighs most at the point (an M-N calibration of K coefficients).
HEAVIEST_ROW = _selection_method()
