"""Bad input at the public boundary: every case gets the project's own error, naming what is wrong.

Covers ``fit`` options, point arrays (types, masks, extreme coordinates, outlines
that are not simple), grid and work limits, curve evaluation at NaN, and strict
curve files.  Each refusal asserts the error type *and* that the message names
the parameter or field; each acceptance asserts a correct result.
"""

from __future__ import annotations

import json
import os
import time
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import abff_vtk
from abff_vtk import (
    AbffError,
    ABFFOptions,
    AFOptions,
    AutoSize,
    CurveFormatError,
    ImplicitBSpline,
    InputError,
    PointsFileError,
    branch_report,
    fit,
    geometric_error,
    load_points,
)
from abff_vtk.basis import uniform_knots
from abff_vtk.fitting import autosize
from abff_vtk.fitting.af import MAX_AF_COEFFICIENTS
from abff_vtk.fitting.options import check_fit_options, fit_arguments, parse_size
from abff_vtk.points import (
    MAX_COORDINATE,
    MIN_EXTENT,
    MIN_RELATIVE_EXTENT,
    as_contours,
)
from abff_vtk.spline import MAX_COEFFICIENTS, MAX_GRID_SIDE
from abff_vtk.validation import as_point_array

FEW = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SOME = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NAN = float("nan")


def circle(count=80, radius=1.0, centre=(0.0, 0.0)):
    t = 2 * np.pi * np.arange(count) / count
    return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]


@pytest.fixture(scope="module")
def cncv1():
    return abff_vtk.load_shape("cncv1").points


@pytest.fixture(scope="module")
def small_curve():
    return ImplicitBSpline.from_function(
        lambda x, y: x**2 + y**2 - 0.25, order=3, size=(6, 7), domain=(-1, 1, -1, 1)
    )


def raises_naming(error, words, call, *args, **kwargs):
    """``call(*args, **kwargs)`` raises ``error`` whose message contains every word."""
    with pytest.raises(error) as info:
        call(*args, **kwargs)
    message = str(info.value).lower()
    for word in (words,) if isinstance(words, str) else words:
        assert word.lower() in message, message
    return info.value


# ------------------------------------------------------------ fit options
BAD_OPTIONS = [
    (dict(order=3.0), "order"),
    (dict(order=np.float64(4)), "order"),
    (dict(order="3"), "order"),
    (dict(order=None), "order"),
    (dict(margin="0.1"), "margin"),
    (dict(margin=np.nan), "margin"),
    (dict(margin=[0.1]), "margin"),
    (dict(size=(float("inf"), 17)), "size"),
    (dict(size=(9.5, 17)), "size"),
    (dict(size=9.0), "size"),
    (dict(size=(True, 9)), "size"),
    (dict(size="9x9x9"), "size"),
    (dict(size="\u0661\u0667"), "size"),  # Arabic-Indic digits are not a size
    (dict(size="-9"), "size"),
    (dict(size=(5, 50_000)), "size"),
    (dict(size=MAX_GRID_SIDE + 1), "size"),
    (dict(size=(MAX_GRID_SIDE, MAX_GRID_SIDE)), "size"),  # over MAX_COEFFICIENTS in all
    (dict(size=10**30), "size"),
    (dict(method="af", size=300), "size"),
    (dict(order=4, size=AutoSize(max_size=6)), "max_size"),  # below 2K - 1 = 7
    (dict(size=AutoSize(tolerance=1e-300)), "tolerance"),  # below 1e-12 of the shape
    (dict(method=3), "method"),
    (dict(method=None), "method"),
    (dict(method="af", options=ABFFOptions()), "ABFFOptions"),
    (dict(method="abff", options=AFOptions()), "AFOptions"),
    (dict(method="dff", options=ABFFOptions()), "dff"),
    (dict(options={"seed": 1}), "options"),
    (dict(measure="yes"), "measure"),
    (dict(check_outline=None), "check_outline"),
    (dict(metadata={"level": NAN}), "metadata"),
    (dict(metadata={1: "one"}), "metadata"),
    (dict(metadata=[("a", 1)]), "metadata"),
    (dict(metadata={"f": print}), "metadata"),
]


@pytest.mark.parametrize("options,name", BAD_OPTIONS, ids=[f"{o}" for o, _ in BAD_OPTIONS])
def test_bad_fit_options_are_refused_naming_the_option(options, name, cncv1):
    start = time.perf_counter()
    error = raises_naming(InputError, name, fit, cncv1, **options)
    assert isinstance(error, AbffError) and isinstance(error, ValueError)
    assert time.perf_counter() - start < 2.0  # refused before any heavy work


BAD_VALUES = [
    (ABFFOptions, dict(seed="abc"), "seed"),
    (ABFFOptions, dict(seed=1.5), "seed"),
    (ABFFOptions, dict(seed=-1), "seed"),
    (ABFFOptions, dict(seed=True), "seed"),
    (ABFFOptions, dict(seed=2**64), "seed"),
    (ABFFOptions, dict(strategy="unknown"), "strategy"),
    (ABFFOptions, dict(strategy=5), "strategy"),
    (ABFFOptions, dict(track_error=1), "track_error"),
    (AFOptions, dict(omega1="x"), "omega1"),
    (AFOptions, dict(omega1=-1.0), "omega1"),
    (AFOptions, dict(omega1=NAN), "omega1"),
    (AFOptions, dict(omega1=0.0), "omega1"),
    (AFOptions, dict(omega2="x"), "omega2"),
    (AFOptions, dict(omega2=-1e-6), "omega2"),
    (AFOptions, dict(omega2=float("inf")), "omega2"),
    (AFOptions, dict(normalize_sums="no"), "normalize_sums"),
    (AutoSize, dict(max_size=-5), "max_size"),
    (AutoSize, dict(max_size=3.5), "max_size"),
    (AutoSize, dict(max_size=100_000), "max_size"),
    (AutoSize, dict(max_size=4), "max_size"),  # below 2K - 1 = 5 of any order
    (AutoSize, dict(tolerance=-1.0), "tolerance"),
    (AutoSize, dict(tolerance=NAN), "tolerance"),
    (AutoSize, dict(tolerance="1e-3"), "tolerance"),
    (AutoSize, dict(tolerance=0.0), "tolerance"),
]


@pytest.mark.parametrize(
    "kind,values,name", BAD_VALUES, ids=[f"{k.__name__}{v}" for k, v, _ in BAD_VALUES]
)
def test_each_option_object_checks_its_own_values(kind, values, name):
    error = raises_naming(InputError, name, kind, **values)
    assert isinstance(error, ValueError)
    # the same values one by one, as the command line passes them: the same message
    fields = dict(values)
    if kind is AFOptions:
        fields["method"] = "af"
    with pytest.raises(InputError) as again:
        fit_arguments(size="auto", **fields)
    assert str(again.value) == str(error)


def test_option_objects_are_frozen_and_normalise_their_values():
    options = ABFFOptions(strategy="paper", seed=np.uint8(3), track_error=np.bool_(True))
    assert options.strategy is abff_vtk.PAPER_STRATEGY and type(options.seed) is int
    assert options.track_error is True
    assert ABFFOptions(strategy=None) == ABFFOptions() == ABFFOptions(abff_vtk.GEOMETRIC_STRATEGY)
    af = AFOptions(omega1=np.float32(1e-3), omega2=0)
    assert type(af.omega1) is float and af.omega2 == 0.0
    assert AutoSize(max_size=np.int64(9)).max_size == 9
    assert parse_size("auto") == AutoSize() and parse_size(AutoSize(max_size=9)).max_size == 9
    for frozen in (options, af, AutoSize()):
        with pytest.raises(AttributeError):
            frozen.seed = 1  # type: ignore[misc]
    custom = abff_vtk.GEOMETRIC_STRATEGY.with_(cycles=2, name="mine")
    assert "cycles=2" in repr(ABFFOptions(custom))
    assert repr(ABFFOptions()) == "ABFFOptions(strategy='geometric', seed=0, track_error=False, start='best')"


def test_the_options_of_a_method_must_be_its_own(cncv1):
    for method, wrong in (("abff", AFOptions()), ("af", ABFFOptions()), ("dff", AFOptions())):
        error = raises_naming(InputError, [method, type(wrong).__name__], fit, cncv1, method,
                              options=wrong)  # fmt: skip
        assert isinstance(error, ValueError)
    # None is the method's defaults; the method may be given by position
    default = fit(cncv1, "abff", size=9)
    explicit = fit(cncv1, "abff", size=9, options=ABFFOptions(strategy="geometric", seed=0))
    np.testing.assert_array_equal(default.curve.coefficients, explicit.curve.coefficients)
    af = fit(cncv1, "af", size=9, options=AFOptions())
    np.testing.assert_array_equal(
        af.curve.coefficients, fit(cncv1, "af", size=9).curve.coefficients
    )
    assert default.report.strategy is abff_vtk.GEOMETRIC_STRATEGY and af.report.strategy is None


def test_the_flat_keywords_are_gone(cncv1):
    for old in (dict(seed=0), dict(strategy="paper"), dict(omega2=0.0), dict(tolerance=1e-3),
                dict(max_size=9), dict(check_order=False), dict(track_error=True)):  # fmt: skip
        with pytest.raises(TypeError):
            fit(cncv1, size=9, **old)


def test_the_same_checks_serve_callers_that_queue_fits():
    raises_naming(InputError, "seed", fit_arguments, seed="abc")
    checked = fit_arguments(order=np.int64(4), size="12x9", seed=np.uint8(3))
    assert (checked["order"], checked["size"], checked["options"].seed) == (4, (12, 9), 3)
    assert type(checked["order"]) is int and type(checked["options"].seed) is int
    # every value is checked whatever the method; the options built are the method's
    raises_naming(InputError, "omega1", fit_arguments, method="dff", omega1=-1.0)
    raises_naming(InputError, "max_size", fit_arguments, order=4, size=9, max_size=6)
    assert fit_arguments(method="dff")["options"] is None
    assert fit_arguments(method="af", omega2=0.0)["options"] == AFOptions(omega2=0.0)
    assert fit_arguments(size=" AUTO ", max_size=9)["size"] == AutoSize(max_size=9)
    assert fit_arguments(size=AutoSize(max_size=9))["size"] == AutoSize(max_size=9)
    again = check_fit_options(**checked)
    assert again == checked


def test_numpy_scalars_are_accepted_where_python_numbers_are(cncv1):
    plain = fit(
        cncv1, size=9, margin=0.25, method="af", options=AFOptions(omega1=1e-4, omega2=1e-6)
    )
    numpy = fit(
        cncv1, size=(np.int64(9), np.int32(9)), order=np.int64(3), margin=np.float32(0.25),
        method="af", options=AFOptions(omega1=np.float64(1e-4), omega2=np.float64(1e-6)),
        measure=np.bool_(True),
    )  # fmt: skip
    assert numpy.report.order == 3 and type(numpy.report.order) is int
    np.testing.assert_array_equal(numpy.curve.coefficients, plain.curve.coefficients)


@pytest.mark.parametrize("text,size", [("17", (17, 17)), (" 9X13 ", (9, 13)), ("auto", AutoSize())])
def test_size_text(text, size):
    assert parse_size(text) == size


# ------------------------------------------------------------- point arrays
BAD_POINTS = [
    (circle().astype(complex) + 1j, "complex"),
    (circle().astype(object), "number"),
    (circle().astype(str), "number"),
    (circle() > 0, "boolean"),
    ([[0, 0], [1, 0], [None, 1]], "number"),
    ([[0, 0], [1, 0], [1, 1, 1]], "number"),
    ([[Decimal(0), Decimal(0)], [Decimal(1), Decimal(0)], [Decimal(1), Decimal(1)]], "number"),
    ([[0, 0], [1, 0], [10**400, 1]], "number"),
    (np.zeros((4, 2), dtype=[("x", "f8"), ("y", "f8")]), "number"),
]


@pytest.mark.parametrize(
    "points,word", BAD_POINTS, ids=[w + str(i) for i, (_, w) in enumerate(BAD_POINTS)]
)
def test_points_that_are_not_real_numbers_are_refused(points, word):
    raises_naming(InputError, ["contour 0", word], fit, points, size=9)


def test_masked_points_are_dropped_and_the_outlier_under_the_mask_is_not_fitted():
    pts = circle(100)
    with_outlier = np.vstack([pts[:50], [[8.0, 8.0]], pts[50:]])
    mask = np.zeros(with_outlier.shape, dtype=bool)
    mask[50] = True
    masked = fit(np.ma.masked_array(with_outlier, mask=mask), size=9)
    clean = fit(pts, size=9)
    np.testing.assert_array_equal(masked.curve.coefficients, clean.curve.coefficients)
    assert masked.report.error.rms < 1e-3
    assert any("1 masked point" in note for note in masked.report.notes)
    # a mask on one coordinate only drops the whole point
    mask = np.zeros(with_outlier.shape, dtype=bool)
    mask[50, 1] = True
    (contour,) = as_contours(np.ma.masked_array(with_outlier, mask=mask))
    np.testing.assert_array_equal(contour, pts)


def test_a_fully_masked_contour_is_refused():
    raises_naming(InputError, ["contour 0", "masked"], fit, np.ma.masked_all((10, 2)), size=9)


# ----------------------------------------------------- extreme coordinates
def relative_error(points, **options):
    extent = float(np.max(np.ptp(points, axis=0)))
    result = fit(points, size=9, **options)
    json.dumps(result.curve.to_dict(), allow_nan=False)  # the file stays strict JSON
    assert result.report.branches.count == 1
    return result.report.error.G / extent**2, result.report.error.rms / extent


@pytest.mark.parametrize("method", ["abff", "af", "dff"])
@pytest.mark.parametrize("scale", [1e150, 1e100, 1e-100, 1e-129])
def test_extreme_scales_fit_as_well_as_the_unit_shape(cncv1, scale, method):
    g0, rms0 = relative_error(cncv1, method=method)
    g, rms = relative_error(cncv1 * scale, method=method)
    assert g > 0 and rms > 0  # no underflow to 0
    assert g0 / 10 <= g <= 10 * g0 and rms0 / 10 <= rms <= 10 * rms0


@pytest.mark.parametrize("offset", [1e5, 1e8, 1e9])
def test_a_shape_far_from_the_origin_fits_as_well(cncv1, offset):
    g0, _ = relative_error(cncv1)
    g, _ = relative_error(cncv1 + offset)
    assert g0 / 10 <= g <= 10 * g0


def test_distances_are_measured_to_convergence_at_an_offset():
    """|f|/|grad f| at a footpoint rounds to a few ulps of its coordinates: not 'unconverged'."""
    result = fit(circle() + 1e8, size=9)
    assert result.report.error.unconverged == 0
    assert result.report.error.rms < 1e-6


@pytest.mark.parametrize(
    "points,words",
    [
        (abff_vtk.load_shape("cncv1").points * 1e300, ["coordinates", "rescale"]),
        (abff_vtk.load_shape("cncv1").points * 2 * MAX_COORDINATE, ["coordinates"]),
        (abff_vtk.load_shape("cncv1").points * 1e-300, ["span", "rescale"]),
        (circle() * MIN_EXTENT / 4, ["span"]),
        (circle() + 1e15, ["offset", "precision"]),
        (circle() * 1e-4 + 1e8, ["offset"]),
    ],
    ids=["x1e300", "over the limit", "x1e-300", "under the extent", "offset 1e15", "tiny at 1e8"],
)
def test_unrepresentable_coordinates_are_refused_clearly(points, words):
    raises_naming(InputError, words, fit, points, size=9)


@FEW
@given(
    exponent=st.integers(-125, 145),
    offset=st.sampled_from([0.0, 1.0, 1e3, 1e6]),
    method=st.sampled_from(["abff", "dff"]),
)
def test_any_scale_in_range_fits_or_is_refused_clearly(exponent, offset, method):
    base = abff_vtk.load_shape("cncv1").points
    points = (base + offset) * 10.0**exponent
    extent = float(np.max(np.ptp(points, axis=0)))
    largest = float(np.max(np.abs(points)))
    representable = (
        largest <= MAX_COORDINATE
        and extent >= MIN_EXTENT
        and extent >= MIN_RELATIVE_EXTENT * largest
    )
    try:
        g, _ = relative_error(points, method=method)
    except InputError:
        assert not representable
        return
    assert representable
    g0, _ = relative_error(base, method=method)
    assert g0 / 10 <= g <= 10 * g0


# ------------------------------------------- outlines that are not simple
T = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
NOT_SIMPLE = {
    "figure-eight": (np.c_[np.sin(T + 0.01), np.sin(T + 0.01) * np.cos(T + 0.01)],
                     ["contour 0 crosses itself", "split"]),
    "figure-eight through a vertex": (np.c_[np.sin(T), np.sin(T) * np.cos(T)],
                                      ["contour 0 meets itself", "split"]),
    "bow-tie": (np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]),
                ["contour 0 crosses itself at (0.5, 0.5)"]),
    "two identical contours": ([circle(), circle()], ["contours 0 and 1 coincide"]),
    "the same contour reversed": ([circle(), circle()[::-1]], ["contours 0 and 1 coincide"]),
    "overlapping contours": ([circle(), circle(centre=(1.0, 0.0))],
                             ["contours 0 and 1 cross each other"]),
    "a hole crossing its outline": ([circle(), circle(radius=0.5, centre=(0.8, 0.0))],
                                    ["contours 0 and 1 cross"]),
    "squares sharing an edge": ([SQUARE, SQUARE + [1.0, 0.0]], ["contours 0 and 1 coincide along"]),
    "squares touching at a corner": ([SQUARE, SQUARE + 1.0], ["contours 0 and 1 touch at (1, 1)"]),
    "keyhole": (np.array([[0, 0], [4, 0], [4, 4], [0, 4], [0, 2], [1, 2], [1, 3], [3, 3],
                          [3, 1], [1, 1], [1, 2], [0, 2]], float),
                ["contour 0 runs back along itself", "hole"]),
    "a small twist": (circle(100)[[*range(10), 11, 10, *range(12, 100)]],
                      ["contour 0 crosses itself", "twist"]),
    "third of three crosses the first": ([circle(), circle(radius=0.2, centre=(5.0, 0.0)), circle(radius=0.5, centre=(1.2, 0.0))],
                                         ["contours 0 and 2 cross"]),
}  # fmt: skip


@pytest.mark.parametrize("case", list(NOT_SIMPLE))
def test_outlines_that_are_not_simple_are_refused_saying_why(case):
    points, words = NOT_SIMPLE[case]
    error = raises_naming(InputError, words, fit, points, size=9)
    assert "grid" not in str(error)  # the note that blamed the grid is gone


def test_the_crossing_is_located_in_input_units():
    bow = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]) * 1e6 + [3e6, -2e6]
    raises_naming(InputError, "at (3.5e+06, -1.5e+06)", as_contours, bow)


SIMPLE = {
    "nested (a hole)": [circle(), circle(radius=0.5)],
    "hole clockwise": [circle(), circle(radius=0.5)[::-1]],
    "two objects": [circle(), circle(centre=(3.0, 0.0))],
    "nearly touching (1e-9 apart)": [circle(), circle(centre=(2.0 + 1e-9, 0.0))],
    "nearly touching squares": [SQUARE, SQUARE + [1.0 + 1e-9, 0.0]],
    "a hole nearly touching": [SQUARE * 4, np.array([[1e-9, 1.0], [1.0, 2.0], [1.0, 1.0]])],
}


@pytest.mark.parametrize("case", list(SIMPLE))
def test_simple_disjoint_contours_are_accepted(case):
    assert len(as_contours(SIMPLE[case])) == len(SIMPLE[case])


def test_check_outline_false_skips_the_outline_checks():
    eight = NOT_SIMPLE["figure-eight"][0]
    assert len(as_contours(eight, check_outline=False)) == 1


def test_the_shape_suite_is_simple():
    for name in abff_vtk.shapes.SHAPE_NAMES:
        as_contours(abff_vtk.load_shape(name).points)


def exact_contact(points: list[tuple[int, int]]) -> bool:
    """Whether two non-adjacent edges of the closed integer polygon meet (exactly, brute force)."""
    n = len(points)

    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on(a, b, c):  # c on segment ab, given collinear
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(
            a[1], b[1]
        )

    def meet(p1, p2, q1, q2):
        o1, o2, o3, o4 = (
            orient(p1, p2, q1),
            orient(p1, p2, q2),
            orient(q1, q2, p1),
            orient(q1, q2, p2),
        )
        if o1 * o2 < 0 and o3 * o4 < 0:
            return True
        return (
            (o1 == 0 and on(p1, p2, q1)) or (o2 == 0 and on(p1, p2, q2))
            or (o3 == 0 and on(q1, q2, p1)) or (o4 == 0 and on(q1, q2, p2))
        )  # fmt: skip

    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if meet(points[i], points[(i + 1) % n], points[j], points[(j + 1) % n]):
                return True
    return False


@SOME
@given(st.lists(st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=4, max_size=12))
def test_the_crossing_test_agrees_with_exact_arithmetic(vertices):
    cleaned = [v for i, v in enumerate(vertices) if i == 0 or v != vertices[i - 1]]
    while len(cleaned) > 1 and cleaned[-1] == cleaned[0]:
        cleaned.pop()
    assume(len(set(cleaned)) >= 3)
    try:
        as_contours(np.array(cleaned, dtype=float))
        refused = None
    except InputError as exc:
        refused = str(exc)
        assume("collinear" not in refused)
    assert (refused is not None) == exact_contact(cleaned), refused


def test_the_crossing_test_is_fast_on_many_points():
    n = 100_000
    t = 2 * np.pi * np.arange(n) / n
    outline = np.c_[np.cos(t), np.sin(t) * (1.2 + np.cos(3 * t) * 0.3)]
    start = time.perf_counter()
    as_contours(outline)
    eight = np.c_[np.sin(t + 1e-3), np.sin(t + 1e-3) * np.cos(t + 1e-3)]
    with pytest.raises(InputError, match="crosses itself"):
        as_contours(eight)
    assert time.perf_counter() - start < 20.0  # about 1 s each on the project's machine


# ---------------------------------------------------------- size="auto" budget
def test_auto_stops_with_a_note_when_the_tolerance_is_not_reached():
    points = abff_vtk.load_shape("xinzang").points
    floor = autosize.MIN_RELATIVE_TOLERANCE * float(np.max(np.ptp(points, axis=0)))
    result = fit(points, size=AutoSize(tolerance=floor, max_size=13))
    (note,) = [n for n in result.report.notes if "tolerance" in n]
    m, n = result.report.size
    assert "not reached" in note and f"{m} x {n}" in note and "RMS" in note
    assert max(max(s) for s in result.report.sizes_tried) <= 13


def test_auto_stops_at_its_work_limit(monkeypatch):
    points = abff_vtk.load_shape("xinzang").points
    monkeypatch.setattr(autosize, "WORK_LIMIT", 700)
    result = fit(points, size=AutoSize(tolerance=1e-9, max_size=1025))
    note = " ".join(result.report.notes)
    assert "work limit" in note and "not reached" in note
    assert sum(m * n for m, n in result.report.sizes_tried) <= 700


def test_auto_stops_at_its_time_limit(monkeypatch):
    monkeypatch.setattr(autosize, "TIME_LIMIT", 0.0)
    result = fit(abff_vtk.load_shape("xinzang").points, size=AutoSize(tolerance=1e-9))
    assert len(result.report.sizes_tried) == 1
    assert "time limit" in " ".join(result.report.notes)


def test_auto_af_stays_under_the_af_limit(monkeypatch):
    monkeypatch.setattr(autosize, "MAX_AF_COEFFICIENTS", 200)  # where the search reads it
    result = fit(abff_vtk.load_shape("xinzang").points, "af", size=AutoSize(tolerance=1e-9))
    assert all(m * n <= 200 for m, n in result.report.sizes_tried)
    assert "AF limit" in " ".join(result.report.notes)
    assert MAX_AF_COEFFICIENTS >= 256 * 256


# ------------------------------------------------------------ the curve object
def test_evaluation_at_nan_points_is_nan_and_leaves_the_others_alone(small_curve):
    good = np.array([[0.1, 0.2], [0.5, -0.3]])
    mixed = np.array([[0.1, 0.2], [NAN, 0.0], [0.5, -0.3], [0.0, np.inf]])
    for method in (small_curve.evaluate, small_curve.gradient, small_curve.hessian):
        out, ref = method(mixed), method(good)
        assert np.all(np.isnan(out[[1, 3]]))
        np.testing.assert_array_equal(out[[0, 2]], ref)
    f, g, h = small_curve.jet(mixed)
    assert np.isnan(f[1]) and np.all(np.isnan(g[3])) and np.all(np.isnan(h[1]))
    np.testing.assert_array_equal(small_curve([[NAN, 0.0]]), [NAN])
    masked = np.ma.masked_array(good, mask=[[False, False], [True, False]])
    out = small_curve(masked)
    assert out[0] == small_curve(good[:1])[0] and np.isnan(out[1])
    grid = small_curve.evaluate_grid([0.0, NAN, 0.5], [0.2, np.inf])
    assert np.all(np.isnan(grid[:, 1])) and np.all(np.isnan(grid[1]))
    assert grid[0, 0] == small_curve.evaluate_grid([0.0], [0.2])[0, 0]


def test_outside_the_domain_the_value_is_positive_and_grows_with_the_distance(small_curve):
    x0, x1, y0, y1 = small_curve.domain
    width = x1 - x0
    edge = np.array([[x1, 0.5 * (y0 + y1)]])
    steps = np.array([0.0, 0.01, 0.1, 1.0, 10.0]) * width
    values = small_curve(edge + np.c_[steps, np.zeros_like(steps)])
    assert np.all(values[1:] > 0) and np.all(np.diff(values) > 0)
    assert values[-1] == pytest.approx(small_curve.outside_value + steps[-1])
    assert small_curve.outside_value >= max(values[0], 0.0)
    # far away: finite while the distance is, infinite beyond, never an error
    assert small_curve([[1e300, 0.0]])[0] > 1e299
    assert small_curve([[1e308, 1e308]])[0] > 1e308
    assert np.isnan(small_curve([[np.nan, 0.0], [np.inf, 0.0]])).all()


@pytest.mark.parametrize(
    "points",
    [np.ones((3, 2), complex), [["a", "b"]], np.zeros((3, 3)), [[0.0, None]]],
    ids=["complex", "text", "three columns", "None"],
)
def test_evaluation_refuses_what_are_not_points(small_curve, points):
    raises_naming(InputError, "points", small_curve, points)
    raises_naming(InputError, "points", small_curve.gradient, points)


def test_measures_refuse_nan_points(small_curve):
    raises_naming(InputError, ["points", "nan"], geometric_error, small_curve, [[0.5, NAN]])
    raises_naming(InputError, "points", branch_report, small_curve, points=[[0.5, NAN]])
    raises_naming(InputError, "expected", branch_report, small_curve, expected="1")
    raises_naming(InputError, "expected", branch_report, small_curve, expected=-1)


def test_geometric_error_does_not_underflow_for_a_tiny_curve():
    for unit in (1e-120, 1.0, 1e140):
        curve = ImplicitBSpline.from_function(
            lambda x, y, u=unit: (x * x + y * y - u * u) / u, order=3, size=(12, 12),
            domain=(-2 * unit, 2 * unit, -2 * unit, 2 * unit),
        )  # fmt: skip
        err = geometric_error(curve, [[1.5 * unit, 0.0], [0.0, 0.5 * unit]])
        assert err.G / unit**2 == pytest.approx(0.25, rel=1e-9)
        assert err.rms / unit == pytest.approx(0.5, rel=1e-9)


@pytest.mark.parametrize(
    "order",
    [3.0, np.float64(3), "3", True, None],
    ids=["float", "np.float64", "str", "bool", "None"],
)
def test_the_constructor_refuses_a_non_integer_order(order):
    kx, ky = uniform_knots(0.0, 1.0, 6, 3), uniform_knots(0.0, 1.0, 5, 3)
    raises_naming(InputError, "order", ImplicitBSpline, order, kx, ky, np.zeros((5, 6)))


def test_the_constructor_accepts_a_numpy_integer_order():
    kx, ky = uniform_knots(0.0, 1.0, 6, 3), uniform_knots(0.0, 1.0, 5, 3)
    curve = ImplicitBSpline(np.int64(3), kx, ky, np.zeros((5, 6)))
    assert type(curve.order) is int and type(curve.to_dict()["order"]) is int


@pytest.mark.parametrize(
    "coefficients,word",
    [
        (np.full((5, 6), "1.5"), "coefficients"),
        (np.zeros((5, 6), dtype=object), "coefficients"),
        (np.zeros((5, 6), dtype=complex), "coefficients"),
        ([["1.5"] * 6] * 5, "coefficients"),
        ([[True] * 6] * 5, "coefficients"),
        (np.ma.masked_all((5, 6)), "masked"),
    ],
    ids=["text array", "object array", "complex", "text list", "bools", "masked"],
)
def test_the_constructor_refuses_coefficients_that_are_not_numbers(coefficients, word):
    kx, ky = uniform_knots(0.0, 1.0, 6, 3), uniform_knots(0.0, 1.0, 5, 3)
    raises_naming(CurveFormatError, word, ImplicitBSpline, 3, kx, ky, coefficients)


def test_the_constructor_refuses_grids_over_the_limits():
    for m, n in ((5, MAX_GRID_SIDE + 1), (MAX_GRID_SIDE, MAX_GRID_SIDE)):
        kx, ky = uniform_knots(0.0, 1.0, n, 3), uniform_knots(0.0, 1.0, m, 3)
        raises_naming(CurveFormatError, "too large", ImplicitBSpline, 3, kx, ky, np.zeros((m, n)))
    assert MAX_COEFFICIENTS < MAX_GRID_SIDE**2


@pytest.mark.parametrize(
    "kwargs,word",
    [
        (dict(order=3.0), "order"),
        (dict(size=(9.0, 9)), "size"),
        (dict(size=(3000, 9)), "too large"),
        (dict(domain=(0, NAN, 0, 1)), "domain"),
        (dict(domain=(1, 0, 0, 1)), "domain"),
        (dict(domain="unit"), "domain"),
    ],
)
def test_from_function_refuses_bad_arguments(kwargs, word):
    raises_naming(InputError, word, ImplicitBSpline.from_function, lambda x, y: x + y, **kwargs)


def test_from_function_refuses_a_function_with_nan_values():
    raises_naming(
        InputError,
        "func",
        ImplicitBSpline.from_function,
        lambda x, y: np.where(x > 0.5, np.nan, x),
        size=(5, 5),
    )


@pytest.mark.parametrize(
    "metadata,word",
    [({"level": NAN}, "nan"), ({"s": [1.0, np.inf]}, "inf"), ({2: "x"}, "key"), ({"x": object()}, "object"),
     ({"a": {"b": np.array([1.0])}}, "ndarray"), ("not a mapping", "mapping")],
)  # fmt: skip
def test_metadata_that_is_not_strict_json_is_refused(small_curve, metadata, word):
    c = small_curve
    raises_naming(
        CurveFormatError, ["metadata", word], ImplicitBSpline, 3, c.knots_x, c.knots_y,
        c.coefficients, metadata,
    )  # fmt: skip


def test_numpy_metadata_is_saved_as_plain_json(small_curve, tmp_path):
    c = small_curve
    curve = ImplicitBSpline(
        3, c.knots_x, c.knots_y, c.coefficients,
        {"spacing": (np.float32(0.5), np.int64(2)), "binary": np.bool_(True), "none": None},
    )  # fmt: skip
    curve.save(tmp_path / "c.json")
    text = (tmp_path / "c.json").read_text()
    json.loads(text, parse_constant=lambda token: pytest.fail(f"{token} in the file"))
    loaded = ImplicitBSpline.load(tmp_path / "c.json")
    assert loaded.metadata == {"spacing": [0.5, 2], "binary": True, "none": None}


def test_a_fit_cannot_store_nan_metadata(cncv1):
    raises_naming(InputError, ["metadata", "level"], fit, cncv1, size=9, metadata={"level": NAN})


# --------------------------------------------------------------- curve files
def with_first_coefficient(small_curve, token: str) -> str:
    """The curve's JSON with its first coefficient written as ``token``."""
    data = small_curve.to_dict()
    data["coefficients"][0][0] = "@"
    return json.dumps(data).replace('"@"', token, 1)


def edit(small_curve, **fields) -> str:
    data = small_curve.to_dict()
    data.update(fields)
    return json.dumps(data)


CURVE_FILES = {
    "version true": (lambda c: edit(c, version=True), "version"),
    "version 1.0": (lambda c: edit(c, version=1.0), "version"),
    "version '1'": (lambda c: edit(c, version="1"), "version"),
    "order 3.0": (lambda c: edit(c, order=3.0), "order"),
    "order true": (lambda c: edit(c, order=True), "order"),
    "coefficient as text": (
        lambda c: with_first_coefficient(c, '"1.5"'), "coefficients"),
    "knots as text": (lambda c: edit(c, knots_x=[str(v) for v in c.knots_x]), "knots_x"),
    "coefficients as bools": (lambda c: edit(c, coefficients=[[True] * 7] * 6), "coefficients"),
    "a null coefficient": (
        lambda c: with_first_coefficient(c, "null"), "coefficients"),
    "a 5000-digit integer": (
        lambda c: with_first_coefficient(c, "7" * 5000), "digits"),
    "an integer beyond a double": (
        lambda c: with_first_coefficient(c, "1" + "0" * 400), "too large"),
    "a NaN token": (lambda c: with_first_coefficient(c, "NaN"), "nan"),
    "an Infinity token": (
        lambda c: with_first_coefficient(c, "-Infinity"), "infinity"),
    "NaN in metadata": (lambda c: json.dumps(c.to_dict())[:-1] + ', "metadata": {"level": NaN}}', "nan"),
    "domain as text": (lambda c: edit(c, domain=["-1", "1", "-1", "1"]), "domain"),
    "an unknown field": (lambda c: edit(c, comment="hi"), "comment"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CURVE_FILES))
def test_curve_files_are_strict(small_curve, tmp_path, case):
    make, word = CURVE_FILES[case]
    path = tmp_path / "bad.json"
    path.write_text(make(small_curve), encoding="utf-8")
    raises_naming(CurveFormatError, ["bad.json", word], ImplicitBSpline.load, path)


@pytest.mark.parametrize(
    "path", [0, None, 3.5, ["a.json"], object()], ids=["int", "None", "float", "list", "object"]
)
def test_load_refuses_what_is_not_a_path(path):
    raises_naming(CurveFormatError, "path", ImplicitBSpline.load, path)
    raises_naming(PointsFileError, "path", load_points, path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_fifo_is_refused_before_it_is_opened(tmp_path):
    fifo = tmp_path / "curve.json"
    os.mkfifo(fifo)
    raises_naming(CurveFormatError, "fifo", ImplicitBSpline.load, fifo)
    points = tmp_path / "points.csv"
    os.mkfifo(points)
    raises_naming(PointsFileError, "fifo", load_points, points)


def test_oversized_files_are_refused_before_they_are_read(small_curve, tmp_path):
    path = tmp_path / "c.json"
    small_curve.save(path)
    raises_naming(CurveFormatError, "limit", ImplicitBSpline.load, path, max_bytes=100)
    points = tmp_path / "p.csv"
    points.write_text("x,y\n0,0\n1,0\n1,1\n")
    raises_naming(PointsFileError, "limit", load_points, points, max_bytes=10)


def test_a_huge_grid_in_a_curve_dict_is_refused_before_allocating():
    m, n = 5, 300_000
    kx = uniform_knots(0.0, 1.0, n, 3).tolist()
    ky = uniform_knots(0.0, 1.0, m, 3).tolist()
    row = [0.5] * n
    data = {
        "format": "abff-vtk.implicit-bspline", "version": 1, "order": 3, "knots_x": kx,
        "knots_y": ky, "coefficients": [row] * m, "domain": [kx[2], kx[n], ky[2], ky[m]],
    }  # fmt: skip
    start = time.perf_counter()
    raises_naming(CurveFormatError, "knots_x", ImplicitBSpline.from_dict, data)
    data["knots_x"] = kx[:9]
    raises_naming(CurveFormatError, "coefficients", ImplicitBSpline.from_dict, data)
    assert time.perf_counter() - start < 2.0


def test_saved_files_keep_the_format_byte_for_byte(small_curve, tmp_path):
    path = tmp_path / "c.json"
    small_curve.save(path)
    expected = json.dumps(small_curve.to_dict(), indent=1) + "\n"
    assert path.read_text(encoding="utf-8") == expected
    assert ImplicitBSpline.load(path).to_dict() == small_curve.to_dict()


# --------------------------------------------------------------- the API as data
@FEW
@given(
    name=st.sampled_from(
        ["order", "seed", "margin", "omega1", "omega2", "max_size", "tolerance", "size"]
    ),
    value=st.one_of(
        st.text(max_size=4), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
        st.none(), st.integers(-(10**20), 10**20), st.lists(st.integers(0, 20), max_size=3),
    ),
)  # fmt: skip
def test_any_option_value_gives_a_result_or_the_projects_error(name, value):
    options = {name: value}
    if name == "tolerance":
        options["size"] = "auto"
        options["max_size"] = 9
    elif name == "max_size":
        options["size"] = "auto"
    try:
        checked = fit_arguments(**options)
    except InputError as exc:
        assert name.split("_")[0] in str(exc).lower() or "size" in str(exc).lower()
        return
    # accepted: the value is a well-typed one, where fit() finds it
    assume(name != "size" or not isinstance(checked["size"], AutoSize))
    where = {
        "seed": lambda c: c["options"].seed,
        "omega1": lambda c: AFOptions(omega1=value).omega1,
        "omega2": lambda c: AFOptions(omega2=value).omega2,
        "max_size": lambda c: c["size"].max_size,
        "tolerance": lambda c: c["size"].tolerance,
    }
    found = where.get(name, lambda c: c[name])(checked)
    assert found is None or isinstance(found, (int, float, tuple, str))


def test_point_arrays_for_evaluation():
    assert as_point_array([0.5, 0.25]).shape == (1, 2)
    masked = as_point_array(np.ma.masked_array([[1.0, 2.0]], mask=[[True, False]]), finite=False)
    assert np.isnan(masked[0, 0]) and masked[0, 1] == 2.0
    raises_naming(InputError, ["points", "masked"], as_point_array, np.ma.masked_all((1, 2)))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "4", True])
def test_auto_size_refuses_a_cell_aspect_that_is_not_positive(bad):
    with pytest.raises(InputError, match="cell_aspect"):
        AutoSize(cell_aspect=bad)


def test_auto_size_cell_aspect_shapes_the_grids_it_tries():
    from abff_vtk.fitting.sizing import candidate_sizes

    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    disc = [np.c_[np.cos(t), np.sin(t)]]
    square = next(candidate_sizes(disc, 3, 0.1, 200))[1]
    tall = next(candidate_sizes(disc, 3, 0.1, 200, cell_aspect=4.0))[1]
    assert square[0] == square[1]
    # cells twice as tall and half as wide as the square ones: about half the rows, twice the columns
    assert tall[0] < 0.7 * square[0] and tall[1] > 1.6 * square[1]
    assert fit_arguments(size="auto", cell_aspect=4.0)["size"].cell_aspect == 4.0
