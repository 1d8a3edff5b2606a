"""fit(): the paper's claims on the built-in suite, invariance, options and several contours."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import (
    ABFFOptions,
    AutoSize,
    FitResult,
    ImplicitBSpline,
    InputError,
    branch_report,
    fit,
    geometric_error,
    load_shape,
    shape_suite,
    zero_set,
)

ORDERS = (3, 4)


def geometric_mean(values):
    return float(np.exp(np.mean(np.log(values))))


@pytest.fixture(scope="module")
def suite():
    """ABFF, AF (w2 = 1e-6) and DFF on the 16 shapes, m = n = 17, K = 3 and 4 (run once)."""
    out = {}
    for order in ORDERS:
        for shape in shape_suite():
            for method in ("abff", "af", "dff"):
                # AF with its default weights (w2 = 1e-6)
                out[method, order, shape.name] = fit(shape.points, method, order=order, size=17)
    return out


def errors(suite, method, order):
    return np.array([suite[method, order, s.name].report.error.G for s in shape_suite()])


@pytest.mark.parametrize("order", ORDERS)
def test_abff_has_no_additional_branch_on_the_suite(suite, order):
    for shape in shape_suite():
        report = suite["abff", order, shape.name].report
        assert report.branches.count == 1 and report.branches.additional == 0, shape.name
        assert not report.has_additional_branches
        # the count is certified: confirmed with a deeper refinement floor
        deep = zero_set(suite["abff", order, shape.name].curve, max_level=10)
        assert deep.certified and deep.count == 1, shape.name


@pytest.mark.parametrize("order", ORDERS)
def test_abff_branch_reports_are_certified(suite, order):
    uncertified = [s.name for s in shape_suite()
                   if not suite["abff", order, s.name].report.branches.certified]  # fmt: skip
    assert uncertified == []


@pytest.mark.parametrize("order", ORDERS)
def test_abff_is_more_precise_than_af(suite, order):
    abff, af = errors(suite, "abff", order), errors(suite, "af", order)
    assert abff.mean() <= 0.7 * af.mean()
    assert geometric_mean(abff) <= 0.7 * geometric_mean(af)


@pytest.mark.parametrize("order", ORDERS)
def test_abff_is_a_hundred_times_more_precise_than_dff(suite, order):
    abff, dff = errors(suite, "abff", order), errors(suite, "dff", order)
    assert geometric_mean(abff) <= geometric_mean(dff) / 100.0
    # calibration starts from DFF and never ends worse on any shape
    assert np.all(abff <= dff)


@pytest.mark.parametrize("order", ORDERS)
def test_reports_are_consistent(suite, order):
    for shape in shape_suite():
        for method in ("abff", "af", "dff"):
            result = suite[method, order, shape.name]
            curve, report = result  # a FitResult unpacks
            assert isinstance(result, FitResult) and curve is result.curve
            assert report.method == method and report.order == order and report.size == (17, 17)
            assert curve.order == order and curve.shape == (17, 17)
            err = geometric_error(curve, shape.points)
            assert report.error.G == pytest.approx(err.G, rel=1e-9), (method, shape.name)
            if method == "abff":
                assert report.rounds and report.strategy is not None
                for r in report.rounds:
                    assert r.accepted + r.discarded + r.modified == r.attempted
                assert report.initial_branches == 1
            else:
                assert report.rounds == ()
            # the curve is in the input's coordinates: it encloses the points
            x0, x1, y0, y1 = curve.domain
            p = shape.points
            assert x0 < p[:, 0].min() and p[:, 0].max() < x1
            assert y0 < p[:, 1].min() and p[:, 1].max() < y1


def test_af_has_additional_branches_somewhere(suite):
    # the reason ABFF exists: AF at w2 = 1e-6 does add branches on the sharp shapes
    extra = [(o, s.name) for o in ORDERS for s in shape_suite()
             if suite["af", o, s.name].report.branches.additional > 0]  # fmt: skip
    assert extra


@pytest.mark.parametrize("method", ["abff", "af", "dff"])
def test_scale_and_translation_invariance(method):
    pts = load_shape("xinzang").points
    s, t = 375.0, np.array([-1200.0, 40.5])
    base = fit(pts, method=method, order=3, size=17)
    moved = fit(pts * s + t, method=method, order=3, size=17)
    if method == "abff":
        # The normalised points of the two inputs differ in the last bits, and the
        # calibration's discrete choices (selection, accept/discard, topology
        # checks) amplify such differences into a different but equally good fit.
        # The invariance that must hold is that of quality and topology: G scales
        # by s^2 up to the spread between equally good fits.
        assert moved.report.error.G == pytest.approx(base.report.error.G * s**2, rel=0.25)
        assert moved.report.branches.count == base.report.branches.count == 1
        np.testing.assert_allclose(moved.curve.knots_x, base.curve.knots_x * s + t[0], rtol=1e-12)
        return
    assert moved.report.error.G == pytest.approx(base.report.error.G * s**2, rel=1e-6)
    assert moved.report.error.rms == pytest.approx(base.report.error.rms * s, rel=1e-6)
    np.testing.assert_allclose(moved.curve.knots_x, base.curve.knots_x * s + t[0], rtol=1e-12)
    np.testing.assert_allclose(moved.curve.knots_y, base.curve.knots_y * s + t[1], rtol=1e-12)
    # the zero set maps: vertices of one, mapped, are zeros of the other
    zs = zero_set(moved.curve)
    assert zs.count == zero_set(base.curve).count == 1
    back = (np.concatenate(zs.components) - t) / s
    d = np.abs(base.curve(back)) / np.hypot(*base.curve.gradient(back).T)
    assert np.max(d) < 1e-8
    # f itself scales with the coordinates (it approximates a distance)
    probe = pts[::37]
    np.testing.assert_allclose(moved.curve(probe * s + t), base.curve(probe) * s,
                               atol=1e-7 * s)  # fmt: skip


@pytest.mark.parametrize("method", ["abff", "af", "dff"])
def test_exact_scaling_gives_exactly_the_mapped_fit(method):
    # scaling by a power of two is exact in floating point: the fit must be exactly mapped
    pts = load_shape("crown1").points
    base = fit(pts, method=method, order=4, size=17)
    moved = fit(pts * 1024.0, method=method, order=4, size=17)
    np.testing.assert_array_equal(moved.curve.coefficients, base.curve.coefficients * 1024.0)
    np.testing.assert_array_equal(moved.curve.knots_x, base.curve.knots_x * 1024.0)
    assert moved.report.error.G == pytest.approx(base.report.error.G * 1024.0**2, rel=1e-9)


def test_the_curve_approximates_the_signed_distance():
    pts = load_shape("cncv2").points
    curve = fit(pts, order=4).curve
    from abff_vtk.distance import signed_distance_grid

    xs = np.linspace(0.3, 0.7, 9)
    ys = np.linspace(0.35, 0.65, 7)
    field = signed_distance_grid([pts], xs, ys)
    assert np.all(np.sign(curve.evaluate_grid(xs, ys)) == np.sign(field))


BAD_OPTIONS = [
    dict(order=5),
    dict(order=2),
    dict(order=True),
    dict(order=4, size=3),
    dict(order=3, size=(17, 4)),
    dict(size=0),
    dict(method="x"),
    dict(method="jüttler"),
    dict(size="abc"),
    dict(size="17x"),
    dict(size=(17, 17, 17)),
    dict(size=None),
    dict(margin=0.0),
    dict(margin=-0.1),
    dict(margin=float("nan")),
    dict(margin=2.0),
    dict(options=ABFFOptions(), method="af"),
]


@pytest.mark.parametrize("options", BAD_OPTIONS, ids=[str(o) for o in BAD_OPTIONS])
def test_bad_options_raise_input_error(options, make_circle):
    with pytest.raises(InputError) as info:
        fit(make_circle(60), **options)
    key = next(iter(options))
    words = {"size": ("size", "grid"), "strategy": ("strategy",)}.get(key, (key,))
    assert any(w in str(info.value).lower() for w in words)


def test_size_error_says_what_to_use(make_circle):
    with pytest.raises(InputError, match="7 x 7"):
        fit(make_circle(60), order=4, size=3)


@pytest.mark.parametrize(
    "points",
    [
        [[0.0, 0.0], [1.0, 1.0]],
        np.ones((20, 2)),
        np.c_[np.arange(10.0), np.arange(10.0)],
        [[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]],
        np.zeros((5, 3)),
    ],
    ids=["two points", "coincident", "collinear", "nan", "three columns"],
)
def test_bad_points_raise_input_error(points):
    with pytest.raises(InputError):
        fit(points)


def test_unordered_points_are_refused(make_circle, rng):
    pts = make_circle(150)
    with pytest.raises(InputError, match="order"):
        fit(pts[rng.permutation(150)])


@pytest.mark.parametrize("method", ["abff", "af", "dff"])
def test_annulus_gives_two_expected_and_found_branches(method, make_circle):
    outer = make_circle(240, radius=0.4)
    inner = make_circle(120, radius=0.18, clockwise=True)
    result = fit([outer, inner], method=method, order=3, size=17)
    b = result.report.branches
    assert (b.expected, b.count, b.additional) == (2, 2, 0) and b.certified and b.ok
    assert sorted(b.footpoint_counts) == [120, 240]
    # even-odd: negative in the ring, positive in the hole and outside
    f = result.curve([[0.5, 0.5], [0.5 + 0.29, 0.5], [0.5, 0.5 - 0.29], [0.05, 0.05]])
    assert f[0] > 0 and f[1] < 0 and f[2] < 0 and f[3] > 0
    # DFF fits the distance field, whose ridge halfway across the ring costs precision
    assert result.report.error.rms < (5e-3 if method == "dff" else 1e-3)


def test_annulus_orientation_does_not_matter(make_circle):
    outer = make_circle(240, radius=0.4)
    inner = make_circle(120, radius=0.18)
    a = fit([outer, inner], method="af")
    b = fit([outer, inner[::-1]], method="af")
    assert a.report.error.G == pytest.approx(b.report.error.G, rel=1e-6)


def test_measure_false_skips_the_measures(make_circle):
    result = fit(make_circle(100), method="dff", measure=False)
    assert result.report.error is None and result.report.branches is None


def test_metadata_is_stored_in_the_curve(make_circle, tmp_path):
    result = fit(make_circle(100), method="af", metadata={"coordinates": "mm"})
    result.curve.save(tmp_path / "c.json")
    assert ImplicitBSpline.load(tmp_path / "c.json").metadata["coordinates"] == "mm"


def test_track_error_records_g_per_round(make_circle):
    pts = load_shape("cncv1").points
    result = fit(pts, size=13, options=ABFFOptions(track_error=True))
    tracked = [r.geometric_error for r in result.report.rounds]
    assert all(g is not None and g >= 0 for g in tracked)
    # the last tracked value of a kept round is the G of some snapshot; the result's
    # G is no worse than DFF's start
    dff = fit(pts, method="dff", size=13)
    assert result.report.error.G <= dff.report.error.G


def test_seed_is_reproducible(make_circle):
    pts = load_shape("crown1").points
    a = fit(pts, options=ABFFOptions(strategy="paper", seed=0))
    b = fit(pts, options=ABFFOptions(strategy="paper", seed=0))
    np.testing.assert_array_equal(a.curve.coefficients, b.curve.coefficients)


def test_size_auto_gives_a_valid_fit():
    pts = load_shape("table").points
    result = fit(pts, size="auto")
    assert result.report.sizes_tried
    assert result.report.branches.ok and result.report.branches.certified


def test_branch_report_of_the_fit_matches_a_fresh_one():
    pts = load_shape("vase").points
    result = fit(pts, order=4)
    fresh = branch_report(result.curve, expected=1, points=pts)
    assert fresh.count == result.report.branches.count
    assert fresh.footpoint_counts == result.report.branches.footpoint_counts


@pytest.mark.parametrize("order", ORDERS)
def test_the_reported_zero_set_is_that_of_the_curve(suite, order):
    """The report reuses the fit's own zero set, mapped to input units: the same as a fresh one."""
    from scipy.spatial import cKDTree

    for shape in shape_suite():
        for method in ("abff", "af", "dff"):
            curve, report = suite[method, order, shape.name]
            fresh = branch_report(curve, expected=1, points=shape.points)
            mine = report.branches
            assert (mine.count, mine.certified, mine.level, mine.closed, mine.branch_ids) == (
                fresh.count, fresh.certified, fresh.level, fresh.closed, fresh.branch_ids,
            ), (method, shape.name)  # fmt: skip
            assert mine.footpoint_counts == fresh.footpoint_counts, (method, shape.name)
            for a, b in zip(mine.components, fresh.components, strict=True):
                # the same polyline up to rounding (an exact circle may keep a vertex or
                # two that the input frame merges, 1e-10 from the others)
                near = cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()
                assert max(near) <= 1e-9, (method, shape.name, near)
                assert not a.flags.writeable  # a frozen report holds read-only arrays


def test_the_report_is_read_only_and_pickles(make_circle):
    import copy
    import pickle

    result = fit(make_circle(80), size=9)
    timings = result.report.timings
    assert {"dff", "calibration", "measure"} <= set(timings)
    with pytest.raises(TypeError):
        timings["dff"] = 0.0  # type: ignore[index]
    for again in (pickle.loads(pickle.dumps(result)), copy.deepcopy(result)):
        assert dict(again.report.timings) == dict(timings)
        with pytest.raises(TypeError):
            again.report.timings["x"] = 1.0  # type: ignore[index]
        np.testing.assert_array_equal(again.curve.coefficients, result.curve.coefficients)
        assert again.report.notes == result.report.notes
    with pytest.raises(ValueError):
        result.report.error.distances[0] = 1.0


def test_measures_share_one_search_and_agree_with_the_public_functions():
    from abff_vtk.measures import _measure

    pts = load_shape("vers1").points
    curve = fit(pts, "dff", size=9).curve
    zeros = zero_set(curve)
    branches, error = _measure(curve, pts, expected=1, zeros=zeros)
    fresh_b = branch_report(curve, expected=1, points=pts, zeros=zeros)
    fresh_e = geometric_error(curve, pts, zeros=zeros)
    same = ("count", "certified", "level", "closed", "branch_ids", "footpoint_counts")
    assert all(getattr(branches, n) == getattr(fresh_b, n) for n in same)
    assert all(
        np.array_equal(a, b) for a, b in zip(branches.components, fresh_b.components, strict=True)
    )
    assert error.G == fresh_e.G and np.array_equal(error.footpoints, fresh_e.footpoints)


def count_distance_fits(monkeypatch):
    """Sizes at which a distance-field fit is computed, from now on."""
    from abff_vtk.fitting import sizing

    sizes = []
    real = sizing.fit_distance_field

    def counting(local, layout, sampling=None):
        sizes.append(layout.size)
        return real(local, layout, sampling)

    monkeypatch.setattr(sizing, "fit_distance_field", counting)
    return sizes


@pytest.mark.parametrize("method", ["abff", "dff"])
def test_size_auto_fits_each_distance_field_once(monkeypatch, method):
    sizes = count_distance_fits(monkeypatch)
    result = fit(load_shape("xinzang").points, method, size=AutoSize(tolerance=1e-9, max_size=21))
    assert len(result.report.sizes_tried) > 1
    assert sizes == list(result.report.sizes_tried)  # each size once, in the order tried


def test_a_search_that_finds_no_size_fits_the_closest_one_from_its_start():
    """No size represents the shape: the fit is at the size whose start had the fewest wrong
    components (missing ones weighing more), checked against every size's own start."""
    from abff_vtk.fitting.sizing import distance_start
    from abff_vtk.points import Frame

    # two thin rings close together: 17 x 17 and the sizes after it cannot hold them apart
    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    rings = [np.c_[np.cos(t), np.sin(t)], np.c_[0.97 * np.cos(t), 0.97 * np.sin(-t)]]
    # (from the distance field alone: an algebraic start holds them apart at 17 x 17)
    result = fit(rings, size=AutoSize(max_size=25), options=ABFFOptions(start="distance"))
    report = result.report
    assert any("whose start came closest" in note for note in report.notes)
    frame = Frame.of(rings)
    local = [frame.to_normalised(c) for c in rings]
    off = {}
    for size in report.sizes_tried:
        count = distance_start(local, 3, size, 0.1).zeros.count
        off[size] = abs(count - 2) + (0.5 if count < 2 else 0.0)
    assert off[report.size] == min(off.values())
    assert report.size == max(s for s in report.sizes_tried if off[s] == min(off.values()))


def test_missing_components_weigh_more_than_extra_ones():
    from types import SimpleNamespace

    from abff_vtk.fitting.autosize import _off

    def start(count):
        return SimpleNamespace(zeros=SimpleNamespace(count=count))

    two = [None, None]  # two contours expected
    assert _off(start(2), two) == 0
    assert _off(start(3), two) < _off(start(1), two) < _off(start(4), two)
    assert _off(start(0), two) > _off(start(4), two)


def test_a_search_that_finds_no_size_fits_the_last_one_from_its_start(monkeypatch):
    sizes = count_distance_fits(monkeypatch)
    result = fit(load_shape("crown1").points, size=AutoSize(max_size=5))
    assert any("no grid up to 5 x 5" in note for note in result.report.notes)
    assert sizes == [(5, 5)] and result.report.size == (5, 5)


def test_a_too_coarse_grid_names_the_size_that_would_do(monkeypatch):
    from abff_vtk.fitting import fixed

    pts = load_shape("crown1").points
    sizes = count_distance_fits(monkeypatch)
    (note,) = [n for n in fit(pts, "dff", size=5).report.notes if "too coarse" in n]
    assert "would represent it" in note
    assert sizes.count((5, 5)) == 1  # the fit's own start serves the search too
    # the limit of that search is the one in force, and the note says which
    monkeypatch.setattr(fixed, "DEFAULT_MAX_SIZE", 6)
    vers1 = load_shape("vers1").points
    (note,) = [n for n in fit(vers1, "dff", size=5).report.notes if "too coarse" in n]
    assert "no size up to 6 does" in note


def test_a_grid_beyond_the_search_limit_is_not_called_too_coarse(monkeypatch):
    # a search of the sizes up to the limit cannot speak for a grid at or above it:
    # the note states the start's count and runs no search
    from abff_vtk.fitting import fixed

    pts = load_shape("crown1").points
    monkeypatch.setattr(fixed, "DEFAULT_MAX_SIZE", 5)
    sizes = count_distance_fits(monkeypatch)
    notes = fit(pts, "dff", size=5).report.notes
    (note,) = [n for n in notes if "distance-field fit has" in n]
    assert "at 5 x 5" in note and "where 1 expected" in note
    assert not any("too coarse" in n or "no size up to" in n for n in notes)
    assert sizes == [(5, 5)]
