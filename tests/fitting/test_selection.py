"""Coefficient-selection methods of the calibration (Fig. 3 of the paper)."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import ImplicitBSpline, InputError
from abff_vtk.basis import greville_abscissae, knot_spans, local_basis
from abff_vtk.fitting._kernels.select import greville_value, select
from abff_vtk.fitting.selection import SELECTION_METHODS, method_code

COS_FAN = np.cos(np.pi / 4)


class Setting:
    """A curve (an ellipse-like closed zero set) and random points near it."""

    def __init__(self, order, rng, count=400):
        self.curve = ImplicitBSpline.from_function(
            lambda x, y: (x / 0.6) ** 2 + (y / 0.45) ** 2 - 1.0 + 0.1 * x * y,
            order=order, size=(11, 13), domain=(-1.0, 1.0, -0.8, 0.8),
        )  # fmt: skip
        c = self.curve
        t = rng.uniform(0, 2 * np.pi, count)
        r = rng.uniform(0.8, 1.2, count)
        pts = np.c_[0.6 * r * np.cos(t), 0.45 * r * np.sin(t)]
        # plus points anywhere, near the domain's edges too
        anywhere = np.c_[rng.uniform(-0.99, 0.99, count // 2), rng.uniform(-0.79, 0.79, count // 2)]
        pts = np.r_[pts, anywhere]
        self.points = pts
        self.order = order
        self.m, self.n = c.shape
        hx, hy = c.spacing
        self.fx0, tx = knot_spans(pts[:, 0], c.knots_x[0], hx, self.n, order)
        self.fy0, ty = knot_spans(pts[:, 1], c.knots_y[0], hy, self.m, order)
        self.bx, self.by = local_basis(tx, order), local_basis(ty, order)
        self.ux = (pts[:, 0] - c.knots_x[0]) / hx
        self.uy = (pts[:, 1] - c.knots_y[0]) / hy
        self.gvx = greville_abscissae(c.knots_x, order)
        self.gvy = greville_abscissae(c.knots_y, order)
        self.grad = c.gradient(pts)
        self.coef = np.ascontiguousarray(c.coefficients).ravel()

    def run(self, method, k, rng_state=None):
        out = np.full(16, -1, dtype=np.int64)
        state = np.array([7], dtype=np.uint64) if rng_state is None else rng_state
        count = select(
            SELECTION_METHODS[method], k, self.points[k, 0], self.points[k, 1],
            self.grad[k, 0], self.grad[k, 1], int(self.fy0[k]), int(self.fx0[k]),
            self.by[k], self.bx[k], self.coef, self.m, self.n, self.order,
            self.gvx, self.gvy, self.ux[k], self.uy[k], state, out,
        )  # fmt: skip
        chosen = out[:count]
        return [(int(j // self.n), int(j % self.n)) for j in chosen]

    def weight(self, k, s, t):
        """N_s(y) N_t(x) at point k, from the basis (0 outside the influence block)."""
        a, b = s - self.fy0[k], t - self.fx0[k]
        if 0 <= a < self.order and 0 <= b < self.order:
            return self.by[k, a] * self.bx[k, b]
        return 0.0

    def block(self, k):
        s0, t0, k_ = int(self.fy0[k]), int(self.fx0[k]), self.order
        return [(s0 + a, t0 + b) for a in range(k_) for b in range(k_)]

    def fan(self, k, sign):
        """Block members in the 45-degree fan around sign * grad f (nearest first), best aligned."""
        p = self.points[k]
        g = sign * self.grad[k] / np.linalg.norm(self.grad[k])
        members, best = [], None
        for s, t in self.block(k):
            v = np.array([self.gvx[t], self.gvy[s]]) - p
            d = np.linalg.norm(v)
            cos = v @ g / d
            if best is None or cos > best[0]:
                best = (cos, (s, t))
            if cos >= COS_FAN:
                members.append((d, (s, t)))
        return [st for _, st in sorted(members)], best[1]


@pytest.fixture(params=[3, 4], ids=["K3", "K4"])
def setting(request, rng):
    return Setting(request.param, rng)


@pytest.mark.parametrize("method", list(SELECTION_METHODS))
def test_every_method_selects_coefficients_that_influence_the_point(method, setting):
    for k in range(len(setting.points)):
        chosen = setting.run(method, k)
        assert 1 <= len(chosen) <= setting.order**2
        assert len(set(chosen)) == len(chosen), (method, k, chosen)
        for s, t in chosen:
            assert setting.weight(k, s, t) > 0, (method, k, (s, t))


def test_4iolr_greville_abscissae_surround_the_point(setting):
    for k, (px, py) in enumerate(setting.points):
        chosen = sorted(setting.run("4IOLR", k))
        s0, t0 = chosen[0]
        assert chosen == [(s0, t0), (s0, t0 + 1), (s0 + 1, t0), (s0 + 1, t0 + 1)]
        assert setting.gvx[t0] <= px <= setting.gvx[t0 + 1]
        assert setting.gvy[s0] <= py <= setting.gvy[s0 + 1]


def test_1h_has_the_largest_basis_value(setting):
    for k in range(len(setting.points)):
        ((s, t),) = setting.run("1H", k)
        weights = [setting.weight(k, *st) for st in setting.block(k)]
        assert setting.weight(k, s, t) == pytest.approx(max(weights), abs=1e-15)


@pytest.mark.parametrize("method,sign", [("1O", 1.0), ("1I", -1.0)])
def test_1o_1i_in_the_outer_inner_fan(method, sign, setting):
    in_fan = 0
    for k in range(len(setting.points)):
        ((s, t),) = setting.run(method, k)
        fan, best = setting.fan(k, sign)
        if fan:
            in_fan += 1
            assert (s, t) == fan[0], (k, fan)  # the nearest Greville point in the fan
        else:
            assert (s, t) == best  # otherwise the one best aligned with the normal
    assert in_fan > 0.8 * len(setting.points)


def test_1o_is_outside_and_1i_inside_the_curve_on_the_curve(setting):
    # for points right on the curve, the outer choice has f > 0 at its Greville point
    c = setting.curve
    outside = inside = total = 0
    for k, p in enumerate(setting.points[:400]):
        if abs(c([p])[0]) > 0.05:
            continue
        total += 1
        ((so, to),) = setting.run("1O", k)
        ((si, ti),) = setting.run("1I", k)
        outside += c([[setting.gvx[to], setting.gvy[so]]])[0] > 0
        inside += c([[setting.gvx[ti], setting.gvy[si]]])[0] < 0
    assert total > 20
    assert outside >= 0.9 * total and inside >= 0.9 * total


@pytest.mark.parametrize("method,sign", [("2O", 1.0), ("2I", -1.0)])
def test_2o_2i_are_the_two_nearest_in_the_fan(method, sign, setting):
    for k in range(len(setting.points)):
        chosen = setting.run(method, k)
        fan, best = setting.fan(k, sign)
        assert chosen == (fan[:2] if fan else [best])


def test_2io_is_1o_and_1i(setting):
    for k in range(len(setting.points)):
        expected = setting.run("1O", k) + setting.run("1I", k)
        expected = list(dict.fromkeys(expected))
        assert setting.run("2IO", k) == expected


def test_m_excludes_low_weight_rows_and_columns(setting):
    excluded_somewhere = False
    for k in range(len(setting.points)):
        chosen = set(setting.run("M", k))
        by, bx = setting.by[k], setting.bx[k]
        rows = [a for a in range(setting.order) if by[a] >= 0.1 * by.max()]
        cols = [b for b in range(setting.order) if bx[b] >= 0.1 * bx.max()]
        expected = {(int(setting.fy0[k] + a), int(setting.fx0[k] + b)) for a in rows for b in cols}
        assert chosen == expected
        excluded_somewhere |= len(chosen) < setting.order**2
        # what is left out weighs less than what is kept
        kept = min(setting.weight(k, *st) for st in chosen)
        dropped = [setting.weight(k, *st) for st in setting.block(k) if st not in chosen]
        if dropped:
            assert max(dropped) < kept or max(dropped) < 0.1 * max(by.max(), bx.max())
    assert excluded_somewhere


def test_1r_is_uniform_and_reproducible(setting):
    k = 5
    block = set(setting.block(k))
    state = np.array([123], dtype=np.uint64)
    draws = [setting.run("1R", k, state)[0] for _ in range(4000)]
    assert set(draws) == block
    counts = np.array([draws.count(st) for st in sorted(block)])
    expected = 4000 / len(block)
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))
    again = np.array([123], dtype=np.uint64)
    assert [setting.run("1R", k, again)[0] for _ in range(4000)] == draws


def test_greville_value_is_f_at_the_greville_point(setting):
    c = setting.curve
    for s in range(1, setting.m - 1):
        for t in range(1, setting.n - 1):
            v = greville_value(setting.coef, s, t, setting.m, setting.n, setting.order)
            assert v == pytest.approx(c([[setting.gvx[t], setting.gvy[s]]])[0], abs=1e-12)


def test_4iioo_straddles_the_curve_when_it_can(setting):
    c = setting.curve
    sign_at = {}

    def inside(s, t):
        if (s, t) not in sign_at:
            sign_at[s, t] = c([[setting.gvx[t], setting.gvy[s]]])[0] < 0
        return sign_at[s, t]

    for k in range(len(setting.points)):
        chosen = set(setting.run("4IIOO", k))
        assert 2 <= len(chosen) <= 4
        # candidate 2 x 2 blocks (sticking out of the influence block by at most
        # one), with their members that influence the point and their inside count
        candidates = []
        for a in range(int(setting.fy0[k]) - 1, int(setting.fy0[k]) + setting.order):
            for b in range(int(setting.fx0[k]) - 1, int(setting.fx0[k]) + setting.order):
                if a < 0 or b < 0 or a + 1 >= setting.m or b + 1 >= setting.n:
                    continue
                cells = [(a, b), (a, b + 1), (a + 1, b), (a + 1, b + 1)]
                members = {st for st in cells if setting.weight(k, *st) > 0}
                if len(members) >= 2:
                    candidates.append((members, sum(inside(*st) for st in cells)))
        matching = [count for members, count in candidates if members == chosen]
        assert matching, (k, chosen)  # the choice is one block's influencing members
        counts = {count for _, count in candidates}
        if 2 in counts:
            assert 2 in matching, k  # a two-two split is preferred
        elif 1 in counts:
            assert 1 in matching, k  # then a one-three split


def test_method_names():
    paper = {"1O", "1I", "1R", "1H", "2IO", "4IIOO", "4IOLR", "M", "2O", "2I"}
    assert set(SELECTION_METHODS) >= paper
    assert method_code("4iolr") == SELECTION_METHODS["4IOLR"]
    with pytest.raises(InputError, match="4IOLR"):
        method_code("5X")
