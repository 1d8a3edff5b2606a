"""Sweep rounds: the banded Gauss–Newton model, its solver, the sign rule and the guard."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk.fitting._kernels.bundles import (
    ACCEPTED,
    ATTEMPTED,
    DISCARDED,
    MODIFIED,
    Model,
    SweepSettings,
)
from abff_vtk.fitting._kernels.inputs import GRADIENT_FLOOR, PointTable, SignRegions
from abff_vtk.fitting._kernels.sweep_round import gauss_seidel, normal_equations, sweep_round
from abff_vtk.fitting.calibration import calibrate
from abff_vtk.fitting.dff import fit_distance_field
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY, Strategy
from abff_vtk.points import Frame
from abff_vtk.shapes import load_shape


def start(name: str, order: int, size: int = 9):
    pts = load_shape(name).points
    local = Frame.of([pts]).to_normalised(pts)
    layout = GridLayout.around([local], order=order, size=(size, size), margin=0.1)
    return fit_distance_field([local], layout).ravel().copy(), layout, local


def residuals(coef, table, layout, distance_residuals=True):
    m, n = layout.size
    f, gx, gy = table.jet(coef, m, n, layout.order)
    if not distance_residuals:
        return f
    return f / np.maximum(np.hypot(gx, gy), GRADIENT_FLOOR)


def model_at(coef, layout, pts, distance_residuals):
    """The point table and the banded ``J^T J``, ``J^T r`` and ``sum r^2`` at ``coef``."""
    m, n = layout.size
    order = layout.order
    table = PointTable(pts, layout)
    jet = table.jet(coef, m, n, order)
    w = 2 * order - 1
    normal = np.zeros((m * n, w * w))
    rhs = np.zeros(m * n)
    total = normal_equations(
        n, order, table.basis, jet, distance_residuals, GRADIENT_FLOOR, normal, rhs
    )
    return table, normal, rhs, total


def dense_from_banded(normal, m, n, order):
    w = 2 * order - 1
    dense = np.zeros((m * n, m * n))
    for j in range(m * n):
        s, t = divmod(j, n)
        for da in range(-order + 1, order):
            for db in range(-order + 1, order):
                if 0 <= s + da < m and 0 <= t + db < n:
                    dense[j, (s + da) * n + t + db] = normal[
                        j, (da + order - 1) * w + db + order - 1
                    ]
    return dense


@pytest.mark.parametrize("order", [3, 4])
@pytest.mark.parametrize("distance_residuals", [True, False])
def test_banded_normal_equations_are_those_of_the_jacobian(order, distance_residuals):
    coef, layout, pts = start("cncv1", order)
    m, n = layout.size
    table, normal, rhs, total = model_at(coef, layout, pts, distance_residuals)
    r = residuals(coef, table, layout, distance_residuals)
    # the Jacobian by central differences (the residual is smooth away from the floor)
    h = 1e-6
    jac = np.empty((len(pts), m * n))
    for j in range(m * n):
        e = np.zeros(m * n)
        e[j] = h
        jac[:, j] = (
            residuals(coef + e, table, layout, distance_residuals)
            - residuals(coef - e, table, layout, distance_residuals)
        ) / (2 * h)
    assert total == pytest.approx(np.sum(r * r), rel=1e-12)
    np.testing.assert_allclose(rhs, jac.T @ r, rtol=0, atol=1e-7 * np.abs(rhs).max())
    dense = dense_from_banded(normal, m, n, order)
    expected = jac.T @ jac
    np.testing.assert_allclose(dense, expected, rtol=0, atol=1e-6 * np.abs(expected).max())
    np.testing.assert_array_equal(dense, dense.T)  # symmetric by construction


def damped_model(name: str, order: int, size: int = 9):
    """The DFF start of a shape and the banded Gauss–Newton model there."""
    coef, layout, pts = start(name, order, size)
    _, normal, rhs, _ = model_at(coef, layout, pts, True)
    w = 2 * order - 1
    active = np.flatnonzero(normal[:, (order - 1) * w + order - 1] > 0).astype(np.int64)
    return coef, layout, normal, rhs, active


def test_gauss_seidel_solves_the_unconstrained_damped_model():
    coef, layout, normal, rhs, active = damped_model("crown1", 3)
    m, n = layout.size
    k = layout.order
    damping = 1e-3
    delta = np.zeros(m * n)
    held = np.zeros(m * n, dtype=bool)
    no_sign = np.zeros(m * n)  # no reference sign: nothing constrains the step
    settings = SweepSettings(True, True, damping, 0.0, GRADIENT_FLOOR, True, 0, 20000, 0.0, 1.0)
    model = Model(normal, rhs, damping)
    sweeps = gauss_seidel(coef, no_sign, m, n, k, model, active, len(active), held, delta, settings)
    assert sweeps > 1
    a = dense_from_banded(normal, m, n, k)[np.ix_(active, active)] + damping * np.eye(len(active))
    expected = np.linalg.solve(a, -rhs[active])
    np.testing.assert_allclose(delta[active], expected, rtol=0, atol=1e-8 * np.abs(expected).max())
    assert np.all(delta[np.setdiff1d(np.arange(m * n), active)] == 0)


def run_sweep(coef, layout, pts, *, modify=True, guard=True, frozen=None, exact_damping=0.0):
    m, n = layout.size
    k = layout.order
    table = PointTable(pts, layout)
    jet = table.jet(coef, m, n, k)
    probe = SignRegions(layout)
    stats = np.zeros(6, dtype=np.int64)
    grid = probe.grid()
    grid.regions[:] = probe(coef)  # in: the regions at the start
    settings = SweepSettings(
        True, modify, 1e-4, exact_damping, GRADIENT_FLOOR, guard, np.iinfo(np.int64).max, 50,
        1e-2, 1.5,
    )  # fmt: skip
    out = coef.copy()
    outcome = sweep_round(
        out, np.sign(coef), m, n, k, table.coords, table.basis, jet, table.frame, settings, grid,
        np.zeros(m * n, dtype=bool) if frozen is None else frozen, np.zeros(m * n, dtype=bool),
        True, -1.0, stats, np.full(16, -1, dtype=np.int64),
    )  # fmt: skip
    # the round refreshed f and grad f to its result
    np.testing.assert_allclose(jet.f, table.jet(out, m, n, k).f, rtol=0, atol=1e-14)
    return out, stats, tuple(int(v) for v in grid.regions), probe, outcome


@pytest.mark.parametrize("name", ["cncv1", "crown2", "triangle"])
@pytest.mark.parametrize("modify", [True, False])
@pytest.mark.parametrize("exact_damping", [0.0, 1e-4])
def test_a_sweep_round_keeps_signs_lowers_the_error_and_reports_its_regions(
    name, modify, exact_damping
):
    coef, layout, pts = start(name, 3, 17)
    out, stats, regions, probe, outcome = run_sweep(
        coef, layout, pts, modify=modify, exact_damping=exact_damping
    )
    table = PointTable(pts, layout)
    before = np.sum(residuals(coef, table, layout) ** 2)
    after = np.sum(residuals(out, table, layout) ** 2)
    assert after < 0.9 * before
    assert np.all(out * np.sign(coef) >= 0)  # no coefficient took the opposite sign
    zeroed = int(np.sum((out == 0) & (coef != 0)))
    assert stats[MODIFIED] == zeroed
    if not modify:
        assert zeroed == 0
    assert stats[ATTEMPTED] == stats[ACCEPTED] + stats[MODIFIED] + stats[DISCARDED]
    # the guard kept the sign regions of the probe, and the round says what they are
    assert regions == probe(out) == probe(coef)


def test_frozen_coefficients_do_not_move():
    coef, layout, pts = start("cncv1", 3, 17)
    frozen = np.zeros(coef.size, dtype=bool)
    frozen[::3] = True
    out, stats, _, _, _ = run_sweep(coef, layout, pts, frozen=frozen)
    np.testing.assert_array_equal(out[frozen], coef[frozen])
    assert np.any(out[~frozen] != coef[~frozen])


def test_sweep_strategy_beats_its_start_by_far_and_keeps_the_topology():
    coef, layout, pts = start("xinzang", 3, 17)
    result = calibrate(coef.reshape(17, 17), layout, pts, GEOMETRIC_STRATEGY)
    table = PointTable(pts, layout)
    before = np.mean(residuals(coef, table, layout) ** 2)
    after = np.mean(residuals(result.coefficients.ravel(), table, layout) ** 2)
    assert after < before / 100
    probe = SignRegions(layout)
    assert probe(result.coefficients.ravel()) == probe(coef)
    assert {r.selection for r in result.rounds} == {"SWEEP"}


def test_sweep_is_a_known_round_name_and_mixes_with_point_rounds():
    s = Strategy(selection=("sweep", "4IOLR"), distance="geometric", damping=1e-4)
    assert s.selection == ("SWEEP", "4IOLR")
    coef, layout, pts = start("cncv1", 3)
    result = calibrate(coef.reshape(layout.size), layout, pts, s.with_(cycles=2))
    assert [r.selection for r in result.rounds] == ["SWEEP", "4IOLR"] * 2
    assert result.rounds[-1].first_order_error < result.rounds[0].first_order_error


def test_locate_names_the_coefficients_under_a_new_component():
    from abff_vtk.fitting.fixed import _spurious_coefficients, _zeros

    pts = load_shape("circle").points
    local = Frame.of([pts]).to_normalised(pts)
    # a wide margin: the circle sits in the middle of the grid, the corners are far
    layout = GridLayout.around([local], order=3, size=(17, 17), margin=0.6)
    good = fit_distance_field([local], layout)
    bad = good.copy()
    bad[2:4, 12:14] = -1.0  # a small inside-region far from the circle, near a corner
    assert _zeros(good, layout).count == 1 and _zeros(bad, layout).count == 2
    mask = _spurious_coefficients(good, bad, layout, target=1).reshape(17, 17)
    assert mask[2:4, 12:14].all()
    # nothing near the circle itself is frozen
    assert not mask[6:11, 6:11].any()
    assert mask.sum() <= 36
    # a failure that adds no component has no place to freeze
    assert _spurious_coefficients(good, good, layout, target=1) is None
