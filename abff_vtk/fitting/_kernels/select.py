"""The coefficient-selection kernels (numba): which coefficients one point's calibration adjusts.

The methods, their codes and plugin methods are described in
:mod:`abff_vtk.fitting.selection`; :func:`select` runs one of them for one point.
"""

from __future__ import annotations

import numpy as np
from numba import njit, objmode

from ..selection import COS_FAN, M_FRACTION, PLUGIN_CODE_BASE, _plugin_select


@njit(cache=True, inline="always")
def _next_random(rng):
    """splitmix64 step; returns a float in [0, 1)."""
    z = rng[0] + np.uint64(0x9E3779B97F4A7C15)
    rng[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _fan(k, sign, count, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, start):
    """Up to ``count`` coefficients nearest to P in the fan around sign*normal."""
    norm = np.sqrt(gx * gx + gy * gy)
    nx, ny = 0.0, 0.0
    if norm > 0.0:
        nx, ny = sign * gx / norm, sign * gy / norm
    best_d = np.full(count, np.inf)
    best_j = np.full(count, -1, dtype=np.int64)
    # fallback: best aligned
    fb_c = -np.inf
    fb_j = -1
    for a in range(order):
        s = fy0 + a
        for b in range(order):
            t = fx0 + b
            vx, vy = gvx[t] - px, gvy[s] - py
            d = np.sqrt(vx * vx + vy * vy)
            c = (vx * nx + vy * ny) / d if d > 0.0 else 1.0
            j = s * n + t
            if c > fb_c:
                fb_c, fb_j = c, j
            if c >= COS_FAN:
                # insertion into the sorted best list
                for slot in range(count):
                    if d < best_d[slot]:
                        for q in range(count - 1, slot, -1):
                            best_d[q] = best_d[q - 1]
                            best_j[q] = best_j[q - 1]
                        best_d[slot] = d
                        best_j[slot] = j
                        break
    found = 0
    for slot in range(count):
        if best_j[slot] >= 0:
            out[start + found] = best_j[slot]
            found += 1
    if found == 0:
        out[start] = fb_j
        found = 1
    return found


@njit(cache=True)
def greville_value(coef, s, t, m, n, order):
    """f at the Greville abscissa of c[s, t] (a fixed 3 x 3 stencil on uniform knots)."""
    if order == 3:
        w0, w1 = 0.125, 0.75
    else:
        w0, w1 = 1.0 / 6.0, 2.0 / 3.0
    if s < 1 or t < 1 or s > m - 2 or t > n - 2:
        return coef[s * n + t]
    total = 0.0
    for da in range(-1, 2):
        wa = w1 if da == 0 else w0
        for db in range(-1, 2):
            wb = w1 if db == 0 else w0
            total += wa * wb * coef[(s + da) * n + (t + db)]
    return total


@njit(cache=True)
def select(
    code, k, px, py, gx, gy, fy0, fx0, by, bx, coef, m, n, order, gvx, gvy, ux, uy, rng, out
):
    """Fill ``out`` with the flat indices ``s * n + t`` chosen for point k; return the count."""
    if code >= PLUGIN_CODE_BASE:
        with objmode(count="int64"):
            count = _plugin_select(code, px, py, gx, gy, fy0, fx0, by, bx, coef, m, n, order, out)
        return count
    if code == 0 or code == 1:
        return _fan(
            k, 1.0 if code == 0 else -1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0
        )
    if code == 2:
        a = min(int(_next_random(rng) * order), order - 1)
        b = min(int(_next_random(rng) * order), order - 1)
        out[0] = (fy0 + a) * n + fx0 + b
        return 1
    if code == 3:
        best = -1.0
        for a in range(order):
            for b in range(order):
                w = by[a] * bx[b]
                if w > best:
                    best = w
                    out[0] = (fy0 + a) * n + fx0 + b
        return 1
    if code == 4:
        c1 = _fan(k, 1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0)
        c2 = _fan(k, -1.0, 1, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, c1)
        if out[1] == out[0]:
            return 1
        return c1 + c2
    if code == 5 or code == 6:
        return _fan(
            k, 1.0 if code == 5 else -1.0, 2, px, py, gx, gy, fy0, fx0, order, gvx, gvy, n, out, 0
        )
    if code == 7:
        best_score = -np.inf
        best_s, best_t = fy0, fx0
        for s0 in range(fy0 - 1, fy0 + order):
            if s0 < 0 or s0 + 1 >= m:
                continue
            for t0 in range(fx0 - 1, fx0 + order):
                if t0 < 0 or t0 + 1 >= n:
                    continue
                inside = 0
                weight = 0.0
                members = 0
                for da in range(2):
                    for db in range(2):
                        s, t = s0 + da, t0 + db
                        if greville_value(coef, s, t, m, n, order) < 0.0:
                            inside += 1
                        a, b = s - fy0, t - fx0
                        if 0 <= a < order and 0 <= b < order:
                            weight += by[a] * bx[b]
                            members += 1
                if members < 2:
                    continue
                score = weight
                if inside == 2:
                    score += 20.0
                elif inside == 1:
                    score += 10.0
                elif inside > 2:
                    score -= 100.0
                if score > best_score:
                    best_score, best_s, best_t = score, s0, t0
        count = 0
        for da in range(2):
            for db in range(2):
                a, b = best_s + da - fy0, best_t + db - fx0
                if 0 <= a < order and 0 <= b < order:
                    out[count] = (best_s + da) * n + best_t + db
                    count += 1
        return count
    if code == 8:
        # Greville abscissa of basis t sits at t + K/2 in knot units
        t0 = int(np.floor(ux - 0.5 * order))
        s0 = int(np.floor(uy - 0.5 * order))
        t0 = min(max(t0, fx0), fx0 + order - 2)
        s0 = min(max(s0, fy0), fy0 + order - 2)
        count = 0
        for da in range(2):
            for db in range(2):
                out[count] = (s0 + da) * n + t0 + db
                count += 1
        return count
    # code == 9: M
    mx_b = 0.0
    mx_a = 0.0
    for a in range(order):
        mx_a = max(mx_a, by[a])
        mx_b = max(mx_b, bx[a])
    count = 0
    for a in range(order):
        if by[a] < M_FRACTION * mx_a:
            continue
        for b in range(order):
            if bx[b] < M_FRACTION * mx_b:
                continue
            out[count] = (fy0 + a) * n + fx0 + b
            count += 1
    return count
