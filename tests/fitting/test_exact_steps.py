"""Exact sweep steps: the envelope solve, the sign-held model minimiser, the projected
distance, the local topology test, the damping schedule and what they buy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from abff_vtk import ABFFOptions, ImplicitBSpline, fit, geometric_error
from abff_vtk.basis import UNIFORM_BASIS
from abff_vtk.fitting._kernels.bundles import Jet, KnotFrame, Model
from abff_vtk.fitting._kernels.dense import cholesky_solve
from abff_vtk.fitting._kernels.evaluation import projected_error
from abff_vtk.fitting._kernels.exact import (
    active_couplings,
    envelope_factor,
    envelope_substitute,
    exact_start,
)
from abff_vtk.fitting._kernels.inputs import GRADIENT_FLOOR
from abff_vtk.fitting._kernels.topology import (
    components,
    flips_are_simple,
    grid_components,
    is_simple,
)
from abff_vtk.fitting.calibration import EXACT_DAMPING_FLOOR, calibrate, next_exact_damping
from abff_vtk.fitting.dff import fit_distance_field
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY, SWEEPS_STRATEGY
from abff_vtk.points import Frame
from abff_vtk.shapes import load_shape

from .test_sweep import damped_model, dense_from_banded


def model(name="cncv1", order=3, size=17):
    return damped_model(name, order, size)


@pytest.mark.parametrize("order", [3, 4])
def test_the_envelope_factor_solves_the_free_block_of_the_damped_matrix(order):
    coef, layout, normal, rhs, active = model(order=order)
    m, n = layout.size
    ptr, cols, vals = active_couplings(normal, active, len(active), m, n, order)
    rng = np.random.default_rng(7)
    free = rng.random(len(active)) < 0.8
    damping = 1e-6
    where, rows, first, offsets, env = envelope_factor(ptr, cols, vals, damping, free)
    f = np.flatnonzero(free)
    np.testing.assert_array_equal(rows, f)  # the free rows, in order
    assert np.all(where[f] == np.arange(f.size)) and np.all(where[~free] == -1)
    # the envelope is far smaller than the dense triangle
    assert env.size < 0.5 * f.size * (f.size + 1) / 2
    b = rng.normal(size=f.size)
    x = b.copy()
    envelope_substitute(first, offsets, env, x)
    a = dense_from_banded(normal, m, n, order)[np.ix_(active, active)]
    a += damping * np.eye(len(active))
    expected = np.linalg.solve(a[np.ix_(f, f)], b)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_the_exact_start_solves_the_model_and_holds_what_would_change_sign():
    coef, layout, normal, rhs, active = model("crown2")
    m, n = layout.size
    held = np.zeros(m * n, dtype=bool)
    delta = np.zeros(m * n)
    # no reference sign: nothing constrains the step, one solve is the model's minimiser
    damped = Model(normal, rhs, 1e-6)
    passes = exact_start(coef, np.zeros(m * n), m, n, 3, damped, active, len(active), held, delta)
    assert passes == 1
    a = dense_from_banded(normal, m, n, 3)[np.ix_(active, active)] + 1e-6 * np.eye(len(active))
    expected = np.linalg.solve(a, -rhs[active])
    np.testing.assert_allclose(delta[active], expected, atol=1e-8 * np.abs(expected).max())
    # with the reference signs, no coefficient crosses to the other sign
    sign = np.sign(coef)
    crossing = (coef + delta) * sign < 0
    assert crossing.any()  # the unconstrained minimiser would flip some
    exact_start(coef, sign, m, n, 3, damped, active, len(active), held, delta)
    assert np.all((coef + delta) * sign >= 0)
    assert np.all(delta[np.setdiff1d(np.arange(m * n), active)] == 0)


def circle_curve(order=3):
    # x^2 + y^2 - 0.09 is a quadratic: an order-3 spline holds it exactly
    return ImplicitBSpline.from_function(
        lambda x, y: x * x + y * y - 0.09, order=order, size=(11, 11), domain=(-1, 1, -1, 1)
    )


def projected(curve, pts, coef=None):
    c = curve.coefficients.ravel().copy() if coef is None else coef
    m, n = curve.shape
    k = curve.order
    f = curve.evaluate(pts)
    g = curve.gradient(pts)
    frame = KnotFrame(curve.knots_x[0], curve.knots_y[0], *curve.spacing, UNIFORM_BASIS[k])
    px, py = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    jet = Jet(f, np.ascontiguousarray(g[:, 0]), np.ascontiguousarray(g[:, 1]))
    return projected_error(c, m, n, k, px, py, jet, jet, 0.0, frame, GRADIENT_FLOOR)


def test_the_projected_error_is_the_distance_where_the_first_order_one_is_not():
    curve = circle_curve()
    angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    for distance in (1e-4, 0.02):
        pts = np.c_[np.cos(angles), np.sin(angles)] * (0.3 + distance)
        # radial Newton steps on a circle: exact up to the second order of the last step
        assert projected(curve, pts) == pytest.approx(distance**2, rel=1e-2 * distance / 1e-4)
    # farther from the circle, f / |grad f| is off by 14 %; one Newton step by 0.4 %
    pts = np.c_[np.cos(angles), np.sin(angles)] * 0.42
    f = curve.evaluate(pts)
    first_order = np.mean((f / np.hypot(*curve.gradient(pts).T)) ** 2)
    assert first_order == pytest.approx((0.0864 / 0.84) ** 2, rel=1e-9)
    assert projected(curve, pts) == pytest.approx(0.12**2, rel=0.01)
    true = geometric_error(curve, pts).G
    assert abs(projected(curve, pts) - true) < 0.05 * abs(first_order - true)


def test_the_projected_error_counts_a_flat_patch_as_far():
    curve = circle_curve()
    pts = np.array([[0.6, 0.6], [0.65, 0.62]])
    coef = curve.coefficients.copy()
    coef[7:11, 7:11] = 0.0  # f = 0 on an area around the points: no curve there
    flat = projected(curve, pts, np.ascontiguousarray(coef.ravel()))
    assert flat >= (0.5 * min(curve.spacing)) ** 2


def test_run_based_components_are_those_of_a_flood_fill():
    rng = np.random.default_rng(11)
    eight = np.ones((3, 3), dtype=bool)
    for trial in range(400):
        ny, nx = rng.integers(1, 25, 2)
        grid = rng.normal(size=(ny, nx)) + rng.normal(scale=0.7)
        if trial % 3 == 0:
            grid = np.round(grid)  # exact zeros belong to f <= 0
        expected = (ndimage.label(grid > 0, eight)[1], ndimage.label(grid <= 0)[1])
        got = components(grid.ravel(), ny, nx, np.empty(ny * nx, np.int64),
                          np.empty(ny * nx, np.int8))  # fmt: skip
        assert tuple(int(v) for v in got) == expected


def test_a_simple_sample_is_exactly_one_whose_flip_keeps_the_region_counts():
    rng = np.random.default_rng(5)
    simple_seen = other_seen = 0
    for _ in range(3000):
        ny, nx = rng.integers(3, 9, 2)
        grid = np.where(rng.random((ny, nx)) < rng.random(), 1.0, -1.0)
        r, c = rng.integers(1, ny - 1), rng.integers(1, nx - 1)
        flipped = grid.copy()
        flipped[r, c] = -flipped[r, c]
        keeps = grid_components(grid) == grid_components(flipped)
        simple = is_simple(grid > 0, r, c)
        assert simple == keeps
        assert flips_are_simple(grid, flipped) == keeps
        simple_seen += simple
        other_seen += not simple
    assert simple_seen > 500 and other_seen > 500


def test_several_flips_are_judged_in_turn_and_edges_are_left_to_the_count():
    grid = -np.ones((7, 7))
    grid[2:5, 2:5] = 1.0
    grown = grid.copy()
    grown[2:5, 5] = 1.0  # the square grows by a column: one simple flip after another
    assert flips_are_simple(grid, grown)
    split = grid.copy()
    split[3, 2:5] = -1.0  # cut in two: the middle flip is not simple
    assert not flips_are_simple(grid, split)
    assert grid_components(split) != grid_components(grid)
    edge = grid.copy()
    edge[0, 3] = 1.0  # on the edge: not judged here, even though it adds a region
    assert not flips_are_simple(grid, edge)


def test_the_damping_schedule():
    start_damping = 1e-4
    assert next_exact_damping(1e-4, True, True, start_damping) == pytest.approx(1e-5)
    assert next_exact_damping(EXACT_DAMPING_FLOOR, True, True, start_damping) == (
        EXACT_DAMPING_FLOOR
    )
    assert next_exact_damping(1e-6, True, False, start_damping) == pytest.approx(1e-5)
    assert next_exact_damping(1e-4, True, False, start_damping) == start_damping
    assert next_exact_damping(1e-6, False, False, start_damping) == pytest.approx(1e-5)
    assert next_exact_damping(1e-4, False, False, start_damping) == 0.0  # no more exact steps


@pytest.mark.parametrize("order", [3, 4])
def test_exact_steps_fit_a_smooth_shape_far_better_than_sweeps_alone(order):
    pts = load_shape("cncv1").points
    exact = fit(pts, order=order, options=ABFFOptions(strategy=GEOMETRIC_STRATEGY)).report
    sweeps = fit(pts, order=order, options=ABFFOptions(strategy=SWEEPS_STRATEGY)).report
    assert exact.error.G < 0.5 * sweeps.error.G
    assert exact.branches.additional == 0 and exact.branches.certified
    assert len(exact.rounds) < len(sweeps.rounds)


def test_a_failed_certificate_undoes_back_to_the_last_certified_state():
    pts = load_shape("cncv1").points
    local = Frame.of([pts]).to_normalised(pts)
    layout = GridLayout.around([local], order=3, size=(17, 17), margin=0.1)
    coef = fit_distance_field([local], layout)
    calls = []

    def certify(c):
        calls.append(c.copy())
        return len(calls) != 1  # the first certificate fails, whatever it is asked

    result = calibrate(coef, layout, local, GEOMETRIC_STRATEGY, certify=certify)
    reverted = [r.reverted for r in result.rounds]
    cycle = GEOMETRIC_STRATEGY.rounds
    assert reverted[:cycle] == [True] * cycle and not any(reverted[cycle:])
    # undone to the start (the last certified state), which the snapshots show
    assert all(np.array_equal(s, coef) for s in result.snapshots[:cycle])
    # the replayed cycle certified every round it kept (a quiet cycle after
    # it may leave its certificate to ``fit``)
    assert len(calls) >= 1 + cycle
    assert result.rounds[-1].distance_error < result.rounds[0].distance_error


def test_quiet_cycles_leave_their_certificate_to_the_fit_which_gives_it():
    calls = []
    pts = load_shape("cncv1").points
    local = Frame.of([pts]).to_normalised(pts)
    layout = GridLayout.around([local], order=3, size=(17, 17), margin=0.1)
    coef = fit_distance_field([local], layout)
    result = calibrate(coef, layout, local, GEOMETRIC_STRATEGY,
                       certify=lambda c: calls.append(1) or True)  # fmt: skip
    cycles = len(result.rounds) // GEOMETRIC_STRATEGY.rounds
    assert len(calls) < cycles  # some cycle changed no probe sample's sign
    report = fit(pts).report
    assert report.branches.certified and report.branches.additional == 0


def test_a_lower_exact_stop_ratio_buys_precision_with_rounds():
    pts = load_shape("cncv1").points
    default = fit(pts).report
    patient = fit(
        pts, options=ABFFOptions(strategy=GEOMETRIC_STRATEGY.with_(exact_stop_ratio=1.002))
    ).report
    assert len(patient.rounds) > len(default.rounds)
    assert patient.error.G < default.error.G
    assert patient.branches.additional == 0


def test_one_cholesky_solves_spd_systems_and_fails_or_clamps_on_a_bad_pivot():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(16, 16))
    a = a @ a.T + 1e-3 * np.eye(16)
    b = rng.normal(size=16)
    for size in (1, 5, 16):
        x = b.copy()
        assert cholesky_solve(a.copy(), x, size, False)
        np.testing.assert_allclose(a[:size, :size] @ x[:size], b[:size], atol=1e-9)
        np.testing.assert_array_equal(x[size:], b[size:])  # only the leading block
    singular = np.ones((3, 3))  # rank one: the second pivot is zero
    assert not cholesky_solve(singular.copy(), np.ones(3), 3, False)
    x = np.ones(3)
    assert cholesky_solve(singular.copy(), x, 3, True)  # clamped, goes on
    assert np.all(np.isfinite(x))
