"""Exact steps of sweep rounds: the minimiser of the banded model with sign holds.

*Exact steps* (``exact_damping > 0``; the default strategy) go for the
model's minimiser instead of the Gauss–Seidel sweeps' cut-off solve, a
Levenberg–Marquardt step:

* **Solve.**  ``(J^T J + lambda) delta = -J^T r`` on the active coefficients by
  Cholesky in the envelope of the banded matrix (:func:`envelope_factor`),
  never a dense ``(m n)^2`` one; a coefficient that would change sign is held
  and the rest solved again (:func:`exact_start`); the Gauss–Seidel sweeps
  then start from that solution and apply the round's decision.
* **Trust.**  The step is tried only if the first-order objective falls by at
  least ``MIN_AGREEMENT`` of what the model predicts.  Where the model is no
  guide (sharp corners: large residuals, strong nonlinearity), this round
  sweeps from zero instead, and the calibration raises ``lambda``.
* **Judge by distance.**  Its line search and its acceptance use
  :func:`abff_vtk.fitting._kernels.evaluation.projected_error`, the distance
  along Newton steps to ``f = 0``: an exact step can make ``|grad f|`` steep at
  the points and flat at the curve, which lowers ``f / |grad f|`` but not the
  distance.

The calibration lowers ``lambda`` tenfold after a whole exact step (down to
``1e-8``), raises it after a cut-back one, and ends exact steps when one
fails at the strategy's damping (:func:`next_exact_damping`, plain Python,
called between rounds by :func:`abff_vtk.fitting.calibration.calibrate`).
On smooth shapes a few exact rounds reach what the sweeps reach in sixty,
and go further; on sharp
ones the trust test sends the rounds back to sweeps, which fit them better.

Also here: the banded model restricted to the active coefficients
(:func:`active_couplings`) and its gradient (:func:`model_gradient`), which
the Gauss–Seidel sweeps share.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .dense import cholesky_solve

#: Active-set passes of the exact model solve at most.
ACTIVE_SET_PASSES = 6
#: Coefficients an exact solve holds at most (each costs one more substitution).
MAX_HOLDS = 64
#: An exact step is tried only if the objective falls by at least this share of
#: what the model predicts (the trust-region ratio).
MIN_AGREEMENT = 0.75


@njit(cache=True)
def active_couplings(normal, active, count, m, n, order):
    """The banded normal matrix restricted to the active coefficients, as CSR.

    Row ``q`` (the ``q``-th active coefficient) lists the active coefficients
    whose supports overlap its own, itself included, by position in
    ``active``, with their entries of ``J^T J``.
    """
    w = 2 * order - 1
    where = np.full(m * n, -1, dtype=np.int64)
    for q in range(count):
        where[active[q]] = q
    ptr = np.zeros(count + 1, dtype=np.int64)
    cols = np.empty(count * w * w, dtype=np.int64)
    vals = np.empty(count * w * w)
    e = 0
    for q in range(count):
        j = active[q]
        s, t = j // n, j % n
        for da in range(max(-order + 1, -s), min(order, m - s)):
            row = (s + da) * n + t
            o = (da + order - 1) * w + order - 1
            for db in range(max(-order + 1, -t), min(order, n - t)):
                other = where[row + db]
                if other >= 0:
                    cols[e] = other
                    vals[e] = normal[j, o + db]
                    e += 1
        ptr[q + 1] = e
    return ptr, cols, vals


@njit(cache=True)
def model_gradient(m, n, order, model, delta, grad):
    """``grad = rhs + (J^T J + damping) delta`` from scratch (a :class:`~.bundles.Model`)."""
    normal, rhs, damping = model
    w = 2 * order - 1
    for j in range(m * n):
        acc = rhs[j] + damping * delta[j]
        s, t = j // n, j % n
        for da in range(max(-order + 1, -s), min(order, m - s)):
            row = (s + da) * n + t
            o = (da + order - 1) * w + order - 1
            for db in range(max(-order + 1, -t), min(order, n - t)):
                acc += normal[j, o + db] * delta[row + db]
        grad[j] = acc


@njit(cache=True)
def envelope_factor(ptr, cols, vals, damping, free):
    """Cholesky factor of ``A + damping I`` on the ``free`` rows, in its envelope.

    ``A`` is the CSR ``(ptr, cols, vals)`` of :func:`active_couplings` (columns
    ascending, compact numbering).  The compact numbering follows the
    coefficient grid row by row, so the envelope of a row reaches back at most
    ``2K - 2`` grid rows of active coefficients: the factor costs about
    ``count * band^2``, never ``count^3``.  Returns ``(where, order, first,
    start, env)``: the position of each compact row among the free ones (-1:
    not free) and back, and row ``i`` of the factor, columns ``first[i]`` to
    ``i``, at ``env[start[i]:start[i + 1]]``.
    """
    count = free.shape[0]
    where = np.full(count, -1, dtype=np.int64)
    order = np.empty(count, dtype=np.int64)
    size = 0
    for q in range(count):
        if free[q]:
            where[q] = size
            order[size] = q
            size += 1
    first = np.empty(size, dtype=np.int64)
    start = np.zeros(size + 1, dtype=np.int64)
    for i in range(size):
        q = order[i]
        lo = i
        for e in range(ptr[q], ptr[q + 1]):
            wc = where[cols[e]]
            if 0 <= wc < lo:
                lo = wc
        first[i] = lo
        start[i + 1] = start[i] + i - lo + 1
    env = np.zeros(start[size])
    for i in range(size):
        q = order[i]
        for e in range(ptr[q], ptr[q + 1]):
            wc = where[cols[e]]
            if 0 <= wc <= i:
                env[start[i] + wc - first[i]] += vals[e]
        env[start[i] + i - first[i]] += damping
    # row-oriented Cholesky inside the envelope
    for i in range(size):
        fi = first[i]
        si = start[i] - fi
        for j in range(fi, i):
            fj = first[j]
            sj = start[j] - fj
            acc = env[si + j]
            for k in range(max(fi, fj), j):
                acc -= env[si + k] * env[sj + k]
            env[si + j] = acc / env[sj + j]
        acc = env[si + i]
        for k in range(fi, i):
            acc -= env[si + k] * env[si + k]
        env[si + i] = np.sqrt(max(acc, 1e-300))
    return where, order[:size], first, start, env


@njit(cache=True)
def envelope_substitute(first, start, env, b):
    """Solve ``L L^T x = b`` in place with the factor of :func:`envelope_factor`."""
    size = first.shape[0]
    for i in range(size):  # L y = b
        fi = first[i]
        si = start[i] - fi
        acc = b[i]
        for k in range(fi, i):
            acc -= env[si + k] * b[k]
        b[i] = acc / env[si + i]
    for i in range(size - 1, -1, -1):  # L^T x = y
        si = start[i] - first[i]
        b[i] /= env[si + i]
        v = b[i]
        for k in range(first[i], i):
            b[k] -= env[si + k] * v


@njit(cache=True)
def exact_start(start, ref_sign, m, n, order, model, active, count, held, delta):
    """The damped model's minimiser with the coefficients that would change sign held.

    Solves ``(J^T J + damping) delta = -J^T r`` (the :class:`~.bundles.Model`)
    on the ``count`` coefficients of ``active`` not
    ``held``; a coefficient whose solution takes the opposite of its reference
    sign is held at its value and the rest solved again, at most
    ``ACTIVE_SET_PASSES`` times.  One factor serves the passes while few are
    held: holding the set ``H`` is solving ``A x = b + E_H y`` with ``y``
    chosen so that ``x_H = 0``, a ``|H| x |H|`` positive definite system on the columns
    ``A^{-1} E_H``; past ``MAX_HOLDS`` the held ones leave the factor.
    ``delta`` (full numbering) gets the result; the projected Gauss–Seidel
    sweeps that follow apply the round's decision ("modify" sets such a
    coefficient to zero) and release a hold that should not be one.  Returns
    the number of passes.
    """
    normal, rhs, damping = model
    ptr, cols, vals = active_couplings(normal, active, count, m, n, order)
    free = np.empty(count, dtype=np.bool_)
    for q in range(count):
        free[q] = not held[active[q]]
    passes = 0
    x = np.zeros(0)
    rows = np.zeros(0, dtype=np.int64)
    while passes < ACTIVE_SET_PASSES:
        where, rows, first, offsets, env = envelope_factor(ptr, cols, vals, damping, free)
        size = first.shape[0]
        base = np.empty(size)
        for i in range(size):
            base[i] = -rhs[active[rows[i]]]
        envelope_substitute(first, offsets, env, base)
        x = base.copy()
        passes += 1
        columns = np.empty((MAX_HOLDS, size))  # A^{-1} e_h for the held rows h
        hold = np.empty(MAX_HOLDS, dtype=np.int64)
        is_held = np.zeros(size, dtype=np.bool_)
        k = 0
        refactor = False
        while True:
            fresh = 0
            for i in range(size):
                j = active[rows[i]]
                if not is_held[i] and (start[j] + x[i]) * ref_sign[j] < 0.0:
                    fresh += 1
                    if k + fresh > MAX_HOLDS:
                        refactor = True
                    else:
                        hold[k + fresh - 1] = i
            if fresh == 0 or passes >= ACTIVE_SET_PASSES:
                break
            if refactor:
                # too many to hold with one factor: they leave it
                for i in range(size):
                    j = active[rows[i]]
                    if is_held[i] or (start[j] + x[i]) * ref_sign[j] < 0.0:
                        free[rows[i]] = False
                break
            for a in range(k, k + fresh):
                i = hold[a]
                is_held[i] = True
                columns[a, :] = 0.0
                columns[a, i] = 1.0
                envelope_substitute(first, offsets, env, columns[a])
            k += fresh
            passes += 1
            # y from (E^T A^{-1} E) y = -E^T A^{-1} b, then x = A^{-1} b + A^{-1} E y
            capacitance = np.empty((k, k))
            y = np.empty(k)
            for a in range(k):
                y[a] = -base[hold[a]]
                for b in range(k):
                    capacitance[a, b] = columns[b, hold[a]]
            # positive definite in exact arithmetic: a pivot lost to rounding is clamped
            cholesky_solve(capacitance, y, k, True)
            for i in range(size):
                acc = base[i]
                for b in range(k):
                    acc += columns[b, i] * y[b]
                x[i] = acc
            for a in range(k):
                x[hold[a]] = 0.0  # exactly, not up to rounding
        if not refactor:
            break
    for q in range(count):
        delta[active[q]] = 0.0
    for i in range(rows.shape[0]):
        delta[active[rows[i]]] = x[i]
    return passes
