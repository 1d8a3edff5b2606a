"""Small dense Cholesky solve, shared by the point rounds and the exact steps.

The point rounds solve their ``count x count`` (at most 16) damped normal
equations, the exact steps their ``|H| x |H|`` capacitance systems
(:func:`~.exact.exact_start`).  One factorisation, one operation order: the
factor is built column by column, and each entry is its own fixed sum, so the
result does not depend on who calls it; only the rule for a pivot that is not
positive differs (``clamp``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: ``clamp`` raises every pivot to at least this (as the envelope factor does).
PIVOT_FLOOR = 1e-300


@njit(cache=True)
def cholesky_solve(a, b, size, clamp):
    """Solve ``a x = b`` for a small symmetric positive definite ``a``, in place.

    The leading ``size x size`` block of ``a`` is overwritten by its Cholesky
    factor (lower triangle) and ``b[:size]`` by ``x``.  A pivot ``<= 0`` (``a``
    not positive definite in floating point) stops the solve and returns
    ``False``, unless ``clamp``: then every pivot is raised to at least
    ``PIVOT_FLOOR`` and the solve goes on (for a matrix that is positive
    definite in exact arithmetic, where rounding can only spoil a pivot).
    Returns ``True`` once solved.
    """
    for j in range(size):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if clamp:
            d = max(d, PIVOT_FLOOR)
        elif d <= 0.0:
            return False
        d = np.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, size):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    for i in range(size):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
    for i in range(size - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, size):
            s -= a[k, i] * b[k]
        b[i] = s / a[i, i]
    return True
