"""Bernstein forms: exact subdivision maps, the power matrix, fused multiply-adds.

The maps take the ``K`` local B-spline basis functions of a knot interval to
their Bernstein coefficients on each of ``P`` equal sub-intervals; they are
computed in integer arithmetic and rounded once (:func:`bernstein_maps`), so
they do not depend on a linear solver or on the machine.  The nets and power
forms built from them are accumulated as chains of fused multiply-adds
(:func:`abff_vtk.zeroset.fused.fma`) in a fixed order.
"""

from __future__ import annotations

from fractions import Fraction
from functools import lru_cache
from math import comb, factorial

import numpy as np


@lru_cache(maxsize=32)
def bernstein_maps(order: int, pieces: int) -> np.ndarray:
    """``W[i, j, q]``: Bernstein coefficient q on sub-interval i of local basis j.

    The entries are rationals, computed exactly (:func:`_exact_bernstein_maps`)
    and each rounded once to the nearest float, so the maps do not depend on a
    linear solver (LAPACK) or on the machine.  Returns a new C-contiguous
    ``float64`` array of shape ``(pieces, order, order)``.
    """
    numerators, denominator = _exact_bernstein_maps(order, pieces)
    return np.array(
        [[[float(Fraction(n, denominator)) for n in row] for row in piece] for piece in numerators],
        dtype=np.float64,
    ).reshape(pieces, order, order)


def _exact_bernstein_maps(order: int, pieces: int) -> tuple[tuple, int]:
    """The maps of :func:`bernstein_maps` as integers over one common denominator.

    Local basis function ``j`` (``N_{i-K+1+j}`` on a knot interval) is the
    uniform cardinal B-spline ``M`` on its piece ``[r, r + 1]``, ``r = K - 1 - j``:
    ``d! M(r + tau) = sum_{l <= r} (-1)**l C(K, l) (tau + r - l)**d``, ``d = K - 1``.
    On sub-interval ``i`` of ``P`` pieces, ``tau = (i + s) / P`` gives its power
    coefficients in ``s`` over ``d! P**d``, and the power-to-Bernstein map
    ``beta_q = sum_{m <= q} C(q, m) / C(d, m) b_m`` multiplies the denominator by
    ``d!``.  Everything is integer arithmetic; returns the numerators
    ``N[i][j][q]`` and the denominator ``d!**2 P**d`` (uncached: its one caller is).
    """
    deg = order - 1
    fact = factorial(deg)
    # local[j][p]: d! times the coefficient of tau**p in local basis function j
    local = [
        [
            sum(
                (-1) ** l * comb(order, l) * comb(deg, p) * (r - l) ** (deg - p)
                for l in range(r + 1)
            )
            for p in range(order)
        ]
        for r in range(deg, -1, -1)  # r = d - j
    ]
    # to_bern[q][m]: d! C(q, m) / C(d, m) = C(q, m) m! (d - m)!
    to_bern = [
        [comb(q, m) * factorial(m) * factorial(deg - m) for m in range(order)] for q in range(order)
    ]
    maps = []
    for i in range(pieces):
        piece = []
        for a in local:
            # d! P**d times the coefficient of s**m
            power = [
                sum(a[p] * pieces ** (deg - p) * comb(p, m) * i ** (p - m) for p in range(m, order))
                for m in range(order)
            ]
            piece.append(
                tuple(sum(to_bern[q][m] * power[m] for m in range(q + 1)) for q in range(order))
            )
        maps.append(tuple(piece))
    return tuple(maps), fact * fact * pieces**deg


def _power_matrix(deg: int) -> np.ndarray:
    """``conv[q, p]``: power-basis coefficient ``p`` of the Bernstein polynomial ``q``."""
    conv = np.zeros((deg + 1, deg + 1))
    for q in range(deg + 1):
        for p in range(q, deg + 1):
            conv[q, p] = comb(deg, q) * comb(deg - q, p - q) * (-1) ** (p - q)
    return conv


@lru_cache(maxsize=32)
def _level_maps(order: int, first: int, last: int) -> np.ndarray:
    """``bernstein_maps(order, 2**L)`` for ``L = first..last``, zero-padded into one array."""
    maps = np.zeros((last - first + 1, 1 << last, order, order))
    for level in range(first, last + 1):
        maps[level - first, : 1 << level] = bernstein_maps(order, 1 << level)
    maps.setflags(write=False)
    return maps


@lru_cache(maxsize=8)
def _constants(order: int) -> tuple[np.ndarray, np.ndarray]:
    """The level-0 Bernstein map and the Bernstein-to-power matrix of one order."""
    conv = _power_matrix(order - 1)
    conv.setflags(write=False)
    return bernstein_maps(order, 1)[0], conv
