"""ImplicitBSpline: construction, the JSON format, and refusal of malformed curves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from abff_vtk import AbffError, CurveFormatError, ImplicitBSpline, InputError
from abff_vtk.basis import greville_abscissae, uniform_knots

FORMAT_KEYS = {"format", "version", "order", "knots_x", "knots_y", "coefficients", "domain"}


@pytest.fixture(params=[(3, 7, 11), (4, 12, 5)], ids=["K3-7x11", "K4-12x5"])
def curve(request, rng):
    order, m, n = request.param
    kx = uniform_knots(-0.35, 1.9, n, order)
    ky = uniform_knots(2.0, 2.7, m, order)
    # values that do not survive a short decimal representation
    return ImplicitBSpline(order, kx, ky, rng.normal(size=(m, n)) * 1e3 / 7.0)


def valid_dict(order=3, m=5, n=6):
    kx = uniform_knots(0.0, 1.0, n, order)
    ky = uniform_knots(0.0, 2.0, m, order)
    return {
        "format": "abff-vtk.implicit-bspline",
        "version": 1,
        "order": order,
        "knots_x": kx.tolist(),
        "knots_y": ky.tolist(),
        "coefficients": np.arange(m * n, dtype=float).reshape(m, n).tolist(),
        "domain": [kx[order - 1], kx[n], ky[order - 1], ky[m]],
    }


def test_valid_dict_is_accepted():
    ImplicitBSpline.from_dict(valid_dict())  # the base of the malformed cases below


def test_to_dict_has_exactly_the_format_keys_and_shapes(curve):
    data = curve.to_dict()
    assert set(data) == FORMAT_KEYS
    m, n = curve.shape
    k = curve.order
    assert data["format"] == "abff-vtk.implicit-bspline"
    assert data["version"] == 1
    assert data["order"] == k and type(data["order"]) is int
    assert len(data["knots_x"]) == n + k
    assert len(data["knots_y"]) == m + k
    assert len(data["coefficients"]) == m
    assert all(len(row) == n for row in data["coefficients"])
    kx, ky = data["knots_x"], data["knots_y"]
    assert data["domain"] == [kx[k - 1], kx[n], ky[k - 1], ky[m]]
    # plain JSON types only
    json.dumps(data, allow_nan=False)


def test_dict_round_trip_is_bit_exact(curve):
    back = ImplicitBSpline.from_dict(json.loads(json.dumps(curve.to_dict())))
    assert back.order == curve.order
    np.testing.assert_array_equal(back.coefficients, curve.coefficients)
    np.testing.assert_array_equal(back.knots_x, curve.knots_x)
    np.testing.assert_array_equal(back.knots_y, curve.knots_y)
    assert back.domain == curve.domain


def test_save_load_round_trip_is_bit_exact(curve, tmp_path):
    path = tmp_path / "curve.json"
    curve.save(path)
    with open(path, encoding="utf-8") as fh:
        raw = json.load(fh)
    assert set(raw) == FORMAT_KEYS
    back = ImplicitBSpline.load(path)
    np.testing.assert_array_equal(back.coefficients, curve.coefficients)
    np.testing.assert_array_equal(back.knots_x, curve.knots_x)
    np.testing.assert_array_equal(back.knots_y, curve.knots_y)
    pts = np.c_[np.linspace(-0.3, 1.8, 9), np.linspace(2.05, 2.65, 9)]
    np.testing.assert_array_equal(back(pts), curve(pts))
    assert [p.name for p in tmp_path.iterdir()] == ["curve.json"]  # no temporary left behind


def test_metadata_round_trip(tmp_path):
    data = valid_dict()
    data["metadata"] = {"coordinates": "pixel", "source": "scan.png"}
    curve = ImplicitBSpline.from_dict(data)
    curve.save(tmp_path / "c.json")
    back = ImplicitBSpline.load(tmp_path / "c.json")
    assert dict(back.metadata) == data["metadata"]
    assert set(back.to_dict()) == FORMAT_KEYS | {"metadata"}


def test_hand_written_file_is_read_with_rows_as_y(tmp_path):
    # a file another tool could write: f(x, y) = 2 y - x through the Greville abscissae
    order, m, n = 3, 6, 8
    kx = uniform_knots(0.0, 4.0, n, order)
    ky = uniform_knots(-1.0, 1.0, m, order)
    gx, gy = greville_abscissae(kx, order), greville_abscissae(ky, order)
    coef = [[2 * gy[s] - gx[t] for t in range(n)] for s in range(m)]
    text = json.dumps({
        "format": "abff-vtk.implicit-bspline", "version": 1, "order": order,
        "knots_x": list(kx), "knots_y": list(ky), "coefficients": coef,
        "domain": [0.0, 4.0, -1.0, 1.0],
    })  # fmt: skip
    (tmp_path / "hand.json").write_text(text, encoding="utf-8")
    curve = ImplicitBSpline.load(tmp_path / "hand.json")
    assert curve.shape == (m, n)
    pts = np.array([[0.5, 0.5], [3.5, -0.75], [2.0, 0.0]])
    np.testing.assert_allclose(curve(pts), 2 * pts[:, 1] - pts[:, 0], atol=1e-12)


def _mutations():
    def set_(key, value):
        def apply(d):
            d[key] = value

        return apply

    def drop(key):
        def apply(d):
            del d[key]

        return apply

    def nonuniform(d):
        d["knots_x"][3] += 0.01

    def nan_coef(d):
        d["coefficients"][1][2] = float("nan")

    def inf_knot(d):
        d["knots_y"][0] = float("-inf")

    def ragged(d):
        d["coefficients"][2] = d["coefficients"][2][:-1]

    def shifted_domain(d):
        d["domain"][1] += 0.5

    def decreasing(d):
        d["knots_x"] = d["knots_x"][::-1]

    return {
        "format string": (set_("format", "abff-vtk.spline"), "format"),
        "no format": (drop("format"), "format"),
        "version 2": (set_("version", 2), "version"),
        "version as string": (set_("version", "1"), "version"),
        "order 5": (set_("order", 5), "order"),
        "order 2": (set_("order", 2), "order"),
        "order as string": (set_("order", "3"), "order"),
        "order as float": (set_("order", 3.5), "order"),
        "order true": (set_("order", True), "order"),
        "knot count x": (set_("knots_x", uniform_knots(0.0, 1.0, 7, 3).tolist()), "knots"),
        "knot count y": (set_("knots_y", uniform_knots(0.0, 2.0, 4, 3).tolist()), "knots"),
        "non-uniform knots": (nonuniform, "uniform"),
        "decreasing knots": (decreasing, "increasing"),
        "domain mismatch": (shifted_domain, "domain"),
        "domain too short": (set_("domain", [0.0, 1.0, 0.0]), "domain"),
        "NaN coefficient": (nan_coef, "finite"),
        "infinite knot": (inf_knot, "finite"),
        "ragged rows": (ragged, "coefficients"),
        "coefficients 1-D": (set_("coefficients", [1.0, 2.0, 3.0]), "coefficients"),
        "text coefficient": (set_("coefficients", [["a"] * 6] * 5), "coefficients"),
        "missing coefficients": (drop("coefficients"), "coefficients"),
        "missing domain": (drop("domain"), "domain"),
        "metadata not object": (set_("metadata", [1, 2]), "metadata"),
        "grid too small": (set_("coefficients", [[0.0, 1.0], [2.0, 3.0]]), "coefficients"),
        "all coefficients 0": (set_("coefficients", [[0.0] * 6] * 5), "all 0"),
    }


MUTATIONS = _mutations()


@pytest.mark.parametrize("case", list(MUTATIONS))
def test_malformed_dict_raises_curve_format_error(case):
    mutate, word = MUTATIONS[case]
    data = valid_dict()
    mutate(data)
    with pytest.raises(CurveFormatError) as info:
        ImplicitBSpline.from_dict(data)
    assert isinstance(info.value, AbffError)
    assert word in str(info.value).lower()


@pytest.mark.parametrize(
    "case", ["NaN coefficient", "order 5", "non-uniform knots", "domain mismatch"]
)
def test_malformed_file_raises_and_names_the_file(case, tmp_path):
    mutate, word = MUTATIONS[case]
    data = valid_dict()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data), encoding="utf-8")  # NaN is written as the token NaN
    with pytest.raises(CurveFormatError) as info:
        ImplicitBSpline.load(path)
    assert "bad.json" in str(info.value)
    assert word in str(info.value).lower()


@pytest.mark.parametrize(
    "content",
    [
        "this is not json",
        '{"format": "abff-vtk.implicit-bspline", "version": 1,',
        "[1, 2, 3]",
        '"abff-vtk.implicit-bspline"',
        "null",
        "",
    ],
    ids=["text", "truncated", "list", "string", "null", "empty"],
)
def test_not_a_curve_file_raises(content, tmp_path):
    path = tmp_path / "curve.json"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(CurveFormatError):
        ImplicitBSpline.load(path)


def test_binary_file_raises(tmp_path):
    path = tmp_path / "curve.json"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(CurveFormatError):
        ImplicitBSpline.load(path)


def test_missing_file_raises_with_its_name(tmp_path):
    path = tmp_path / "nowhere" / "curve.json"
    with pytest.raises(CurveFormatError) as info:
        ImplicitBSpline.load(path)
    assert "curve.json" in str(info.value)


def test_list_instead_of_object_in_from_dict():
    with pytest.raises(CurveFormatError):
        ImplicitBSpline.from_dict([valid_dict()])


def test_constructor_validates():
    kx = uniform_knots(0.0, 1.0, 6, 3)
    ky = uniform_knots(0.0, 1.0, 5, 3)
    with pytest.raises(InputError):
        ImplicitBSpline(5, kx, ky, np.zeros((5, 6)))
    with pytest.raises(CurveFormatError):
        ImplicitBSpline(3, kx, ky, np.zeros((6, 5)))  # rows are y: 5 rows expected
    with pytest.raises(CurveFormatError):
        ImplicitBSpline(3, kx, ky, np.zeros(30))
    with pytest.raises(CurveFormatError):
        ImplicitBSpline(3, kx, ky, np.full((5, 6), np.inf))


def test_arrays_are_read_only_copies():
    kx = uniform_knots(0.0, 1.0, 6, 3)
    ky = uniform_knots(0.0, 1.0, 5, 3)
    coef = np.ones((5, 6))
    curve = ImplicitBSpline(3, kx, ky, coef)
    coef[0, 0] = 99.0
    kx[0] = -5.0
    assert curve.coefficients[0, 0] == 1.0
    assert curve.knots_x[0] != -5.0
    with pytest.raises(ValueError):
        curve.coefficients[0, 0] = 2.0
    with pytest.raises(ValueError):
        curve.knots_y[1] = 2.0


@pytest.mark.parametrize(
    "order,func",
    [
        (3, lambda x, y: x**2 + y**2 - 0.25),
        (3, lambda x, y: x**2 * y**2 - 3 * x * y + 1),  # degree 2 in each variable
        (4, lambda x, y: x**3 - 3 * x * y**2 + y - 0.1),
        (4, lambda x, y: x**3 * y**3 + x**2 - y),  # degree 3 in each variable
    ],
)
def test_from_function_reproduces_tensor_polynomials(order, func, rng):
    domain = (-1.0, 1.0, -0.5, 2.0)
    curve = ImplicitBSpline.from_function(func, order=order, size=(9, 11), domain=domain)
    pts = np.c_[rng.uniform(-1, 1, 200), rng.uniform(-0.5, 2.0, 200)]
    np.testing.assert_allclose(curve(pts), func(pts[:, 0], pts[:, 1]), atol=1e-11)
    assert curve.shape == (9, 11)
    assert curve.domain == pytest.approx(domain, abs=1e-14)


def test_bad_points_raise_input_error():
    curve = ImplicitBSpline.from_dict(valid_dict())
    for bad in ([[1.0, 2.0, 3.0]], np.zeros((4, 3)), [["a", "b"]]):
        with pytest.raises(InputError):
            curve.evaluate(bad)
    assert curve.evaluate([0.5, 0.5]).shape == (1,)  # one point as a pair


def test_with_coefficients_keeps_knots():
    curve = ImplicitBSpline.from_dict(valid_dict())
    other = curve.with_coefficients(-np.asarray(curve.coefficients))
    np.testing.assert_array_equal(other.knots_x, curve.knots_x)
    pts = np.array([[0.2, 0.3], [0.9, 1.7]])
    np.testing.assert_allclose(other(pts), -curve(pts), atol=1e-12)
