"""Local topology-preserving calibration: sign rules, reports, seeds and the local step."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import InputError
from abff_vtk.basis import greville_abscissae
from abff_vtk.fitting.calibration import Calibration, calibrate
from abff_vtk.fitting.dff import fit_distance_field
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.fitting.selection import SELECTION_METHODS
from abff_vtk.fitting.strategy import (
    GEOMETRIC_STRATEGY,
    PAPER_STRATEGY,
    STRATEGIES,
    Strategy,
    get_strategy,
)
from abff_vtk.points import Frame
from abff_vtk.shapes import load_shape

SHAPES = ("cncv1", "crown1", "fork", "xinzang")
ALL_METHODS = tuple(SELECTION_METHODS)


@pytest.fixture(scope="module")
def starts():
    """DFF starting grids of some suite shapes (normalised frame), K = 3 and 4."""
    out = {}
    for name in SHAPES:
        pts = load_shape(name).points
        local = Frame.of([pts]).to_normalised(pts)
        for order in (3, 4):
            layout = GridLayout.around([local], order=order, size=(17, 17), margin=0.1)
            out[name, order] = (fit_distance_field([local], layout), layout, local)
    return out


DISCARD_STRATEGIES = {
    "all methods, algebraic": Strategy(selection=ALL_METHODS, decision="discard", cycles=2),
    "all methods, geometric, static, point": Strategy(
        selection=ALL_METHODS, decision="discard", distance="geometric", damping=1e-4,
        order="static", objective="point",
    ),  # fmt: skip
    "paper cycle, all discard": PAPER_STRATEGY.with_(decision="discard"),
    "geometric default, all discard": GEOMETRIC_STRATEGY.with_(decision="discard", cycles=4),
}

MODIFY_STRATEGIES = {
    "all methods, algebraic": Strategy(selection=ALL_METHODS, decision="modify", cycles=2),
    "1R and 4IIOO, geometric": Strategy(
        selection=("1R", "4IIOO", "1R", "2IO"), decision="modify", distance="geometric",
        damping=1e-4, cycles=3,
    ),  # fmt: skip
    "paper strategy": PAPER_STRATEGY,
    "geometric default, all modify": GEOMETRIC_STRATEGY.with_(decision="modify", cycles=4),
}


@pytest.mark.parametrize("strategy", list(DISCARD_STRATEGIES))
def test_discard_never_flips_a_sign(strategy, starts):
    strat = DISCARD_STRATEGIES[strategy]
    discarded = 0
    for (name, order), (coef, layout, pts) in starts.items():
        before = coef.copy()
        result = calibrate(coef, layout, pts, strat, seed=1)
        np.testing.assert_array_equal(coef, before)  # the input is not touched
        reference = np.sign(coef)
        for i, snap in enumerate(result.snapshots + (result.coefficients,)):
            flipped = np.argwhere(snap * reference < 0)
            where = f"{name} K={order} snapshot {i}: flipped {flipped[:5].tolist()}"
            assert flipped.size == 0, where
        if all(d == "discard" for d in strat.decision):
            assert all(r.modified == 0 for r in result.rounds)
        discarded += sum(r.discarded for r in result.rounds)
    assert discarded > 0  # the rule was exercised


@pytest.mark.parametrize("strategy", list(MODIFY_STRATEGIES))
def test_modify_zeroes_and_a_zeroed_coefficient_never_regrows_opposite(strategy, starts):
    strat = MODIFY_STRATEGIES[strategy]
    modified = regrown = 0
    for (name, order), (coef, layout, pts) in starts.items():
        result = calibrate(coef, layout, pts, strat, seed=1)
        reference = np.sign(coef)
        zeroed_before = np.zeros(coef.shape, dtype=bool)
        for i, snap in enumerate(result.snapshots):
            opposite = np.argwhere(snap * reference < 0)
            assert opposite.size == 0, f"{name} K={order} round {i}: {opposite[:5].tolist()}"
            now_zero = (snap == 0) & (reference != 0)
            regrown += int(np.sum(zeroed_before & ~now_zero))
            zeroed_before |= now_zero
        assert np.all(result.coefficients * reference >= 0)
        modified += sum(r.modified for r in result.rounds)
    assert modified > 0  # coefficients were set to zero ...
    if strategy != "paper strategy":
        assert regrown > 0  # ... and some grew back: always with their starting sign


def test_advancing_in_pieces_is_calibrating_in_one_go(starts, geometric_runs):
    """The race of starts runs a calibration a few cycles, then on: nothing may differ."""
    for key in [("crown1", 3), ("fork", 4)]:
        coef, layout, pts = starts[key]
        run = Calibration(coef, layout, pts, GEOMETRIC_STRATEGY, seed=0)
        done = [run.advance(1), run.advance(2)]
        assert run.cycles_run <= 3 and not any(done[:-1])
        assert run.advance() and run.finished
        whole, pieces = geometric_runs[key], run.result()
        assert np.array_equal(whole.coefficients, pieces.coefficients)
        assert [r.distance_error for r in whole.rounds] == [
            r.distance_error for r in pieces.rounds
        ]
        assert whole.stop_reason == pieces.stop_reason


@pytest.fixture(scope="module")
def geometric_runs(starts):
    """The default strategy run on every start (the costly one: run it once)."""
    return {key: calibrate(*value, GEOMETRIC_STRATEGY, seed=0) for key, value in starts.items()}


def check_reports(strategy, starts, results):
    for (name, order), (coef, _layout, pts) in starts.items():
        result = results[name, order]
        assert len(result.rounds) == len(result.snapshots) >= 1
        for i, r in enumerate(result.rounds):
            assert r.index == i
            assert r.accepted + r.discarded + r.modified == r.attempted, (name, order, r)
            if r.selection == "SWEEP":
                # a sweep round tries every coefficient at most once
                assert r.attempted <= coef.size and r.skipped == 0, (name, order, r)
            else:
                # every round visits every raw point at most once, calibrated or skipped;
                # without the step guard a round is never cut short, so exactly once
                assert r.attempted + r.skipped <= len(pts), (name, order, r)
                if not strategy.guard:
                    assert r.attempted + r.skipped == len(pts), (name, order, r)
            assert r.selection == strategy.selection[i % strategy.rounds]
            assert r.decision == strategy.decision[i % strategy.rounds]
            assert r.algebraic_error >= 0 and r.first_order_error >= 0
            if r.reverted:
                before = result.snapshots[i - 1] if i else coef
                np.testing.assert_array_equal(result.snapshots[i], before)
        assert result.stop_reason in ("converged", "max_rounds", "topology")
        if result.stop_reason == "max_rounds":
            assert len(result.rounds) == strategy.cycles * strategy.rounds


@pytest.mark.parametrize("strategy", [PAPER_STRATEGY] + list(DISCARD_STRATEGIES.values()),
                         ids=lambda s: s.name)  # fmt: skip
def test_round_reports_add_up(strategy, starts):
    results = {key: calibrate(*value, strategy, seed=0) for key, value in starts.items()}
    check_reports(strategy, starts, results)


def test_round_reports_add_up_for_the_default_strategy(starts, geometric_runs):
    check_reports(GEOMETRIC_STRATEGY, starts, geometric_runs)


def test_round_errors_are_those_of_the_snapshots(starts):
    from abff_vtk import ImplicitBSpline

    coef, layout, pts = starts["xinzang", 3]
    result = calibrate(coef, layout, pts, PAPER_STRATEGY)
    for r, snap in zip(result.rounds, result.snapshots, strict=True):
        curve = ImplicitBSpline(layout.order, layout.knots_x, layout.knots_y, snap)
        f = curve(pts)
        g = np.maximum(np.hypot(*curve.gradient(pts).T), 1e-2)
        assert r.algebraic_error == pytest.approx(np.mean(f * f), rel=1e-9)
        assert r.first_order_error == pytest.approx(np.mean((f / g) ** 2), rel=1e-9)
    # the result is the best round (or the start)
    best = min([r.first_order_error for r in result.rounds if not r.reverted])
    curve = ImplicitBSpline(layout.order, layout.knots_x, layout.knots_y, result.coefficients)
    f = curve(pts)
    g = np.maximum(np.hypot(*curve.gradient(pts).T), 1e-2)
    assert np.mean((f / g) ** 2) == pytest.approx(min(best, np.inf), rel=1e-9)


def test_calibration_improves_on_the_start(starts, geometric_runs):
    from abff_vtk import ImplicitBSpline

    for (name, order), (coef, layout, pts) in starts.items():
        result = geometric_runs[name, order]

        def error(c, layout=layout, pts=pts):
            curve = ImplicitBSpline(layout.order, layout.knots_x, layout.knots_y, c)
            f = curve(pts)
            return np.mean((f / np.maximum(np.hypot(*curve.gradient(pts).T), 1e-2)) ** 2)

        assert error(result.coefficients) < 0.5 * error(coef), (name, order)


def test_1r_is_reproducible_with_a_seed(starts):
    coef, layout, pts = starts["cncv1", 4]
    strat = Strategy(selection=("1R", "1R", "1R"), decision="discard")
    a = calibrate(coef, layout, pts, strat, seed=1)
    b = calibrate(coef, layout, pts, strat, seed=1)
    c = calibrate(coef, layout, pts, strat, seed=0)
    for sa, sb in zip(a.snapshots, b.snapshots, strict=True):
        np.testing.assert_array_equal(sa, sb)
    assert [r.accepted for r in a.rounds] == [r.accepted for r in b.rounds]
    assert any(not np.array_equal(sa, sc) for sa, sc in zip(a.snapshots, c.snapshots, strict=False))
    # a strategy without random choices does not depend on the seed
    det = Strategy(selection=("4IOLR", "1H"))
    np.testing.assert_array_equal(
        calibrate(coef, layout, pts, det, seed=0).coefficients,
        calibrate(coef, layout, pts, det, seed=1).coefficients,
    )


@pytest.mark.parametrize("seed", [2, 42, 2**31 + 7])
def test_any_seed_works_without_warnings(seed, starts):
    # the seed is documented as any int; pytest turns RuntimeWarning into errors
    coef, layout, pts = starts["cncv1", 3]
    strat = Strategy(selection=("1R",))
    a = calibrate(coef, layout, pts, strat, seed=seed)
    b = calibrate(coef, layout, pts, strat, seed=seed)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)
    c = calibrate(coef, layout, pts, strat, seed=seed + 1)
    assert not np.array_equal(a.snapshots[0], c.snapshots[0])


# ------------------------------------------------ the local step, by hand
def tiny_problem():
    """f = x - 1/2 on a 7 x 7 order-3 grid of the unit square; column 3 sits on the line.

    The coefficients are the Greville abscissae minus 1/2 (linear precision), and
    column 3, whose Greville abscissa is x = 1/2, is exactly zero, so it has no
    reference sign and any step on it is accepted.
    """
    layout = GridLayout(3, (7, 7), (0.0, 1.0, 0.0, 1.0))
    gx = greville_abscissae(layout.knots_x, 3)
    coef = np.tile(gx - 0.5, (7, 1))
    coef[:, 3] = 0.0
    return layout, coef


def values(pts, layout, coef, scipy_basis):
    bx = scipy_basis(pts[:, 0], layout.knots_x, layout.order)
    by = scipy_basis(pts[:, 1], layout.knots_y, layout.order)
    return bx, by, np.einsum("ps,st,pt->p", by, coef, bx)


def test_one_n_step_is_equation_10(rng, scipy_basis):
    layout, coef = tiny_problem()
    gy = greville_abscissae(layout.knots_y, 3)
    # points clustered around the Greville point of c[3, 3]: 1H picks it for all of them
    pts = np.c_[0.5 + rng.uniform(-0.02, 0.02, 9), gy[3] + rng.uniform(-0.02, 0.02, 9)]
    bx, by, f = values(pts, layout, coef, scipy_basis)
    weight = by[:, 3] * bx[:, 3]
    expected = coef.copy()
    expected[3, 3] -= np.sum(f * weight) / np.sum(weight**2)  # eq. (10)
    result = calibrate(coef, layout, pts, Strategy(selection=("1H",), objective="influenced"))
    r = result.rounds[0]
    assert (r.attempted, r.accepted, r.skipped, r.reverted) == (1, 1, 8, False)
    np.testing.assert_allclose(result.snapshots[0], expected, rtol=0, atol=1e-14)


def test_one_one_step_is_equation_8(rng, scipy_basis):
    layout, coef = tiny_problem()
    gy = greville_abscissae(layout.knots_y, 3)
    pts = np.c_[0.5 + rng.uniform(-0.02, 0.02, 9), gy[3] + rng.uniform(-0.02, 0.02, 9)]
    bx, by, f = values(pts, layout, coef, scipy_basis)
    first = int(np.argmax(np.abs(f)))  # the largest error is calibrated first
    expected = coef.copy()
    expected[3, 3] -= f[first] / (by[first, 3] * bx[first, 3])  # eq. (8)
    for order in ("dynamic", "static"):
        strat = Strategy(selection=("1H",), objective="point", order=order)
        result = calibrate(coef, layout, pts, strat)
        assert result.rounds[0].attempted == 1
        np.testing.assert_allclose(result.snapshots[0], expected, rtol=0, atol=1e-14)
        _, _, after = values(pts, layout, result.snapshots[0], scipy_basis)
        assert abs(after[first]) < 1e-14  # that point is now on the curve


def test_m_n_step_is_equation_11(rng, scipy_basis):
    layout, coef = tiny_problem()
    coef[:, 4] = 0.0  # both columns of the 4IOLR block free of a reference sign
    gy = greville_abscissae(layout.knots_y, 3)
    # points between the Greville abscissae of columns 3, 4 and rows 3, 4
    pts = np.c_[rng.uniform(0.51, 0.69, 12), rng.uniform(gy[3] + 0.01, gy[4] - 0.01, 12)]
    bx, by, f = values(pts, layout, coef, scipy_basis)
    block = [(3, 3), (3, 4), (4, 3), (4, 4)]
    u = np.stack([by[:, s] * bx[:, t] for s, t in block], axis=1)
    delta = np.linalg.solve(u.T @ u, -u.T @ f)  # eq. (11)
    expected = coef.copy()
    for (s, t), d in zip(block, delta, strict=True):
        expected[s, t] += d
    result = calibrate(coef, layout, pts, Strategy(selection=("4IOLR",)))
    r = result.rounds[0]
    assert (r.attempted, r.accepted, r.reverted) == (1, 1, False)
    np.testing.assert_allclose(result.snapshots[0], expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("decision", ["discard", "modify"])
def test_sign_changing_step_is_discarded_or_modified(decision, rng, scipy_basis):
    layout, coef = tiny_problem()  # column 4 is +0.2: the step below would make it negative
    gy = greville_abscissae(layout.knots_y, 3)
    pts = np.c_[rng.uniform(0.51, 0.59, 12), rng.uniform(gy[3] + 0.01, gy[4] - 0.01, 12)]
    bx, by, f = values(pts, layout, coef, scipy_basis)
    block = [(3, 3), (3, 4), (4, 3), (4, 4)]
    u = np.stack([by[:, s] * bx[:, t] for s, t in block], axis=1)
    delta = np.linalg.lstsq(u, -f, rcond=None)[0]
    new = np.array([coef[s, t] for s, t in block]) + delta
    old_sign = np.sign([coef[s, t] for s, t in block])
    assert np.any(new * old_sign < 0)  # precondition: the unconstrained step flips a sign
    result = calibrate(coef, layout, pts, Strategy(selection=("4IOLR",), decision=decision))
    r = result.rounds[0]
    expected = coef.copy()
    if decision == "discard":
        assert (r.attempted, r.discarded, r.accepted, r.modified) == (1, 1, 0, 0)
    else:
        assert (r.attempted, r.discarded, r.accepted, r.modified) == (1, 0, 0, 1)
        for (s, t), v, sg in zip(block, new, old_sign, strict=True):
            expected[s, t] = 0.0 if v * sg < 0 else v
    np.testing.assert_allclose(result.snapshots[0], expected, rtol=0, atol=1e-13)


# ------------------------------------------------------------ the strategy
def test_paper_strategy_is_the_papers_five_tuple():
    s = PAPER_STRATEGY
    assert s.rounds == 6
    assert s.selection == ("4IOLR", "4IIOO", "1R", "4IOLR", "4IIOO", "2IO")
    assert s.order == ("dynamic",) * 6
    assert s.objective == ("influenced",) * 6
    assert s.decision == ("discard", "discard", "modify", "discard", "discard", "discard")
    assert s.distance == "algebraic"
    assert get_strategy("paper") == s and STRATEGIES["paper"] is s
    assert get_strategy(None) == GEOMETRIC_STRATEGY
    local = get_strategy("local")
    assert local.selection == s.selection and local.decision == s.decision
    assert local.distance == "geometric" and local.guard
    assert GEOMETRIC_STRATEGY.selection == ("SWEEP",) * 3 and GEOMETRIC_STRATEGY.guard


def test_strategy_is_a_value_object():
    a = Strategy(selection=("1o", "m"), decision="modify")
    b = Strategy(selection=("1O", "M"), decision=("modify", "modify"))
    assert a == b and hash(a) == hash(b)
    assert a.selection == ("1O", "M") and a.order == ("dynamic", "dynamic")
    assert "1O" in repr(a)
    c = a.with_(cycles=3)
    assert c.cycles == 3 and a.cycles == 1 and c != a


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(selection=("1X",)),
        dict(selection=()),
        dict(selection=("1O", "1I"), decision=("discard",)),
        dict(selection=("1O",), decision="keep"),
        dict(selection=("1O",), order="random"),
        dict(selection=("1O",), objective="all"),
        dict(selection=("1O",), distance="euclid"),
        dict(selection=("1O",), cycles=0),
        dict(selection=("1O",), damping=-1.0),
        dict(selection=("1O",), stop_ratio=0.5),
        dict(selection=("SWEEP",), exact_steps=True, exact_stop_ratio=0.9),
    ],
)
def test_bad_strategies_raise_input_error(kwargs):
    with pytest.raises(InputError):
        Strategy(**kwargs)


def test_unknown_strategy_name():
    with pytest.raises(InputError, match="paper"):
        get_strategy("fastest")
