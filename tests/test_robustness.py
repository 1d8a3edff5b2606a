"""Robustness: similarity invariance, random curves, malformed files, very large input.

Numbers this file establishes (printed in the terminal summary of a run):

* exact invariance of the whole ABFF pipeline under power-of-two scalings and
  dyadic translations of dyadic points (coefficients equal bit for bit);
* invariance of the linear methods (AF, DFF) under arbitrary similarities to
  rounding level;
* how far ABFF moves under arbitrary similarities (its calibration takes
  discrete accept/reject decisions, so a one-ulp change of the input can lead
  it down another path: observed G ratios up to 1.7 in exploratory runs);
* the rate of additional branches on random star-shaped and smooth closed
  curves, for ABFF, its DFF start and AF;
* that the curve-JSON, CSV/NPY point and image loaders let only the project's
  own exceptions escape on malformed bytes (fuzzing found three escapes, now
  fixed and pinned below: ``tokenize.TokenError`` from a damaged ``.npy``
  header, an ``NpzFile`` returned for zip data, ``cv2.error`` from image
  headers claiming too many pixels).
"""

from __future__ import annotations

import io
import json
import struct
import time
import zlib
from collections import defaultdict
from functools import cache

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from abff_vtk import AbffError, ImplicitBSpline, fit, load_points, load_shape
from abff_vtk.batch import DEFAULT_MAX_PIXELS, DEFAULT_MAX_POINTS, run_batch
from abff_vtk.errors import CurveFormatError, ImageFileError, PointsFileError
from abff_vtk.io import read_image

EPS = np.finfo(float).eps
SHAPES = ("circle", "cncv1", "cncv2", "concave", "vase", "xinzang", "noisy", "leftcycle")
FEW = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SOME = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TALLY: dict[str, list] = defaultdict(list)


@pytest.fixture(scope="module", autouse=True)
def report_numbers(request):
    """Print what the property tests observed, once, at the end of the module."""
    yield
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None:
        return
    lines = []
    for method in ("abff", "dff-start", "af"):
        for family in ("star", "smooth"):
            seen = TALLY[f"{family}:{method}"]
            if seen:
                lines.append(
                    f"additional branches, {family:6s} curves, {method:9s}: "
                    f"{sum(seen)}/{len(seen)} = {100 * sum(seen) / len(seen):.0f}%"
                )
    labels = {
        "abff-ratio": "ABFF G ratio under general similarity",
        "linear-coef": "AF/DFF relative coefficient change under general similarity",
    }
    for key, label in labels.items():
        if TALLY[key]:
            values = np.array(TALLY[key])
            lines.append(f"{label}: worst {values.max():.3g} over {len(values)} examples")
    if lines:
        capture = request.config.pluginmanager.get_plugin("capturemanager")
        with capture.global_and_fixture_disabled():
            reporter.write_line("")
            reporter.write_sep("-", "robustness numbers")
            for line in lines:
                reporter.write_line(line)


# ------------------------------------------------------ similarity invariance
def dyadic(points: np.ndarray) -> np.ndarray:
    """Points rounded to multiples of 2**-20, so that dyadic similarities are exact."""
    return np.round(points * 2.0**20) / 2.0**20


@cache
def reference(name: str, method: str, rounded: bool):
    points = load_shape(name).points
    return fit(dyadic(points) if rounded else points, method=method)


def g_tolerance(t: np.ndarray, rms: float) -> float:
    """Relative tolerance on G after a similarity with translation ``a * t``.

    The shapes live in the unit square, so ``rms`` is also relative to their
    size.  Footpoints and distances are computed in input coordinates, whose
    magnitude is up to ``a * (1 + |t|)``; each carries a rounding error of
    ``eps`` times that, so a distance of size ``a * rms`` has a relative error
    of about ``eps * (1 + |t|) / rms`` and G (a mean of squares) twice that.
    The factor 64 covers the Newton refinement's few operations per point.
    """
    return 1e-12 + 64 * EPS * (1.0 + float(np.max(np.abs(t)))) / rms


def g_floor(t: np.ndarray) -> float:
    """Absolute tolerance on G / a**2: the square of that distance rounding.

    Where the curve holds the shape exactly (the circles), the distances are
    themselves rounding, of the size ``64 eps (1 + |t|)`` after the move, and
    G is their square whatever the relative bound of :func:`g_tolerance` says.
    """
    return (64 * EPS * (1.0 + float(np.max(np.abs(t))))) ** 2


@FEW
@given(
    name=st.sampled_from(SHAPES),
    k=st.integers(-12, 12),
    t=st.tuples(st.integers(-16384, 16384), st.integers(-16384, 16384)),
)
def test_abff_is_exactly_invariant_under_dyadic_similarities(name, k, t):
    """Scale 2**k, translation by multiples of a/16: the normalised input is bit-identical.

    ``fit`` maps the points' bounding box to a unit frame, so the same fit must
    come out, with coefficients multiplied by exactly ``a`` (f approximates the
    signed distance, which scales with the input).
    """
    a = 2.0**k
    t = np.array(t) / 16.0
    base = reference(name, "abff", True)
    moved = fit(a * dyadic(load_shape(name).points) + a * t)
    assert np.array_equal(moved.curve.coefficients, a * base.curve.coefficients)
    for new, old, shift in (
        (moved.curve.knots_x, base.curve.knots_x, t[0]),
        (moved.curve.knots_y, base.curve.knots_y, t[1]),
    ):
        assert np.max(np.abs(new - a * (old + shift))) <= 8 * EPS * a * (1 + abs(shift))
    assert moved.report.branches.count == base.report.branches.count
    g_old, g_new = base.report.error.G, moved.report.error.G
    assert abs(g_new / a**2 - g_old) <= g_tolerance(t, base.report.error.rms) * g_old + g_floor(t)


@SOME
@given(
    name=st.sampled_from(SHAPES),
    method=st.sampled_from(["af", "dff"]),
    log_a=st.floats(-3, 3),
    t=st.tuples(st.floats(-1000, 1000), st.floats(-1000, 1000)),
)
def test_linear_methods_are_invariant_under_any_similarity(name, method, log_a, t):
    """AF and DFF are least-squares solves: continuous in the input.

    The transformed points differ from exact images by rounding, a relative
    change of about ``eps * (1 + |t|) <= 2.3e-13`` in the unit frame; the
    solve amplifies it by the system's condition number.  The coefficient
    tolerance 1e-8 allows a condition number up to about 4e4 (observed
    changes: ~1e-11).  The curve moves by the coefficient change over the
    gradient (~1), so G's relative change is bounded by twice that over the
    relative RMS, plus the footpoint rounding of :func:`g_tolerance`.
    """
    a, t = 10.0**log_a, np.array(t)
    base = reference(name, method, False)
    moved = fit(a * load_shape(name).points + a * t, method=method)
    old = base.curve.coefficients
    change = np.max(np.abs(moved.curve.coefficients / a - old)) / np.max(np.abs(old))
    TALLY["linear-coef"].append(change)
    assert change <= 1e-8
    rms = base.report.error.rms
    g_old, g_new = base.report.error.G, moved.report.error.G
    assert abs(g_new / a**2 - g_old) <= (2e-8 / rms + g_tolerance(t, rms)) * g_old + g_floor(t)
    assert moved.report.branches.count == base.report.branches.count


@FEW
@given(
    name=st.sampled_from(SHAPES),
    log_a=st.floats(-3, 3),
    t=st.tuples(st.floats(-1000, 1000), st.floats(-1000, 1000)),
)
def test_abff_under_any_similarity_gives_an_equally_good_curve(name, log_a, t):
    """ABFF under arbitrary similarities: same topology, G within a factor 4.

    Not bit-invariant: the calibration accepts a coefficient step when it
    lowers the error, a discrete decision that a one-ulp change of the input
    can flip, after which the two runs follow different (equally valid)
    paths.  Exploratory runs over 40 random similarities of the built-in
    shapes gave G ratios between 0.33 and 1.67; the factor 4 is that spread
    with a margin.  Distances below 1e-7 of the shape's size (the circles,
    which a quadratic spline holds exactly) are rounding noise, so G is
    compared above a floor of (1e-7)**2.  What must not change is the
    topology: the certified branch count.
    """
    a, t = 10.0**log_a, np.array(t)
    base = reference(name, "abff", False)
    moved = fit(a * load_shape(name).points + a * t)
    floor = 1e-14  # the shapes fill most of the unit square
    g_old, g_new = base.report.error.G + floor, moved.report.error.G / a**2 + floor
    ratio = g_new / g_old
    TALLY["abff-ratio"].append(max(ratio, 1 / ratio))
    assert 0.25 <= ratio <= 4.0
    assert moved.report.branches.count == base.report.branches.count
    assert moved.report.branches.additional == 0


# ------------------------------------------------------------- random curves
harmonics = st.lists(
    st.tuples(st.integers(2, 10), st.floats(0.0, 1.0), st.floats(0.0, 2 * np.pi)),
    min_size=1,
    max_size=5,
)


def star_curve(terms, depth: float, n: int = 120) -> np.ndarray:
    """``r(t) = 1 + sum a_j cos(f_j t + p_j)`` with ``sum a_j = depth < 1``: star-shaped."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    weights = np.array([w for _, w, _ in terms]) + 1e-3
    weights *= depth / weights.sum()
    r = 1.0 + sum(w * np.cos(f * t + p) for w, (f, _, p) in zip(weights, terms, strict=True))
    return np.c_[r * np.cos(t), r * np.sin(t)]


def smooth_curve(terms, depth: float, warp) -> np.ndarray:
    """A star curve pushed through ``(x + e1 sin(w y), y + e2 sin(w x))``.

    The map is a diffeomorphism when ``e1 e2 w**2 < 1`` (its Jacobian
    determinant is ``1 - e1 e2 w**2 cos(w y) cos(w x) > 0``), so the image is
    a smooth simple closed curve, in general no longer star-shaped.
    """
    e1, e2, w = warp
    x, y = star_curve(terms, depth).T
    return np.c_[x + e1 * np.sin(w * y), y + e2 * np.sin(w * x)]


def check_random_curve(points: np.ndarray, family: str) -> None:
    size = float(np.max(np.ptp(points, axis=0)))
    result = fit(points, size=13)
    report = result.report
    assert report.branches.expected == 1 and report.branches.count >= 1
    # ABFF never adds a branch to its DFF start (certified topology guard)
    assert report.branches.count <= max(report.initial_branches, 1)
    assert report.branches.additional == report.branches.count - 1
    assert report.error.rms < 0.05 * size
    TALLY[f"{family}:abff"].append(report.branches.additional > 0)
    TALLY[f"{family}:dff-start"].append(report.initial_branches > 1)
    algebraic = fit(points, method="af", size=13).report
    TALLY[f"{family}:af"].append(algebraic.branches.additional > 0)


@FEW
@given(terms=harmonics, depth=st.floats(0.05, 0.8))
def test_random_star_shaped_curves(terms, depth):
    check_random_curve(star_curve(terms, depth), "star")


@FEW
@given(
    terms=harmonics,
    depth=st.floats(0.05, 0.6),
    warp=st.tuples(st.floats(0.0, 0.6), st.floats(0.0, 0.6), st.floats(0.3, 1.5)),
)
def test_random_smooth_closed_curves(terms, depth, warp):
    assume(warp[0] * warp[1] * warp[2] ** 2 < 0.9)
    check_random_curve(smooth_curve(terms, depth, warp), "smooth")


# ------------------------------------------------------------------ fuzzing
def valid_curve_text() -> str:
    curve = ImplicitBSpline.from_function(
        lambda x, y: x**2 + y**2 - 0.25, order=3, size=(5, 5), domain=(-1, 1, -1, 1)
    )
    return json.dumps(curve.to_dict())


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**400), 10**400)
    | st.floats()
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=30,
)


def expect_only_own_errors(call, *args):
    """``call(*args)``, or None if it raised an AbffError; anything else fails the test."""
    try:
        return call(*args)
    except AbffError:
        return None


@SOME
@given(data=st.binary(max_size=400))
def test_curve_loader_on_random_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("curve") / "c.json"
    path.write_bytes(data)
    with pytest.raises(CurveFormatError):
        ImplicitBSpline.load(path)


@SOME
@given(
    key=st.sampled_from(
        ["format", "version", "order", "knots_x", "knots_y", "coefficients", "domain", "metadata"]
    ),
    value=json_values,
    drop=st.booleans(),
)
def test_curve_loader_on_mutated_documents(tmp_path_factory, key, value, drop):
    document = json.loads(valid_curve_text())
    if drop:
        document.pop(key, None)
    else:
        document[key] = value
    path = tmp_path_factory.mktemp("curve") / "c.json"
    path.write_text(json.dumps(document, allow_nan=True))
    curve = expect_only_own_errors(ImplicitBSpline.load, path)
    if curve is not None:  # whatever loads must be a usable curve
        assert np.all(np.isfinite(curve.coefficients)) and curve.order in (3, 4)


@SOME
@given(cut=st.integers(0, 2000), position=st.integers(0, 2000), char=st.characters())
def test_curve_loader_on_damaged_text(tmp_path_factory, cut, position, char):
    text = valid_curve_text()
    text = (text[:position] + char + text[position + 1 :])[: max(cut, 1)]
    path = tmp_path_factory.mktemp("curve") / "c.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    expect_only_own_errors(ImplicitBSpline.load, path)


def test_curve_loader_on_deep_nesting(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(CurveFormatError):
        ImplicitBSpline.load(path)


def check_points(array) -> None:
    if array is not None:
        assert array.ndim == 2 and array.shape[1] == 2 and np.all(np.isfinite(array))


tokens = st.sampled_from(
    [
        "1",
        "-2.5",
        "1e3",
        "nan",
        "inf",
        "1e400",
        "",
        " ",
        "x",
        "y",
        '"',
        "#",
        "0x10",
        "\u0661",
        "\x00",
        ";",
        ",",
        "\t",
        "1_0",
        "--1",
    ]
)


@SOME
@given(lines=st.lists(st.lists(tokens, max_size=4).map("".join), max_size=12), header=st.booleans())
def test_text_points_loader_on_malformed_lines(tmp_path_factory, lines, header):
    path = tmp_path_factory.mktemp("points") / "p.csv"
    path.write_text(("x,y\n" if header else "") + "\n".join(lines), encoding="utf-8")
    check_points(expect_only_own_errors(load_points, path))


@SOME
@given(data=st.binary(max_size=300), suffix=st.sampled_from([".csv", ".txt", ".npy"]))
def test_points_loaders_on_random_bytes(tmp_path_factory, data, suffix):
    path = tmp_path_factory.mktemp("points") / f"p{suffix}"
    path.write_bytes(data)
    check_points(expect_only_own_errors(load_points, path))


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


mutations = st.lists(st.tuples(st.integers(0, 160), st.integers(0, 255)), min_size=1, max_size=6)


@SOME
@given(edits=mutations, cut=st.integers(1, 400))
def test_npy_points_loader_on_damaged_files(tmp_path_factory, edits, cut):
    data = bytearray(npy_bytes(np.arange(40.0).reshape(20, 2)))
    for position, value in edits:
        if position < len(data):
            data[position] = value
    path = tmp_path_factory.mktemp("points") / "p.npy"
    path.write_bytes(bytes(data[:cut]))
    check_points(expect_only_own_errors(load_points, path))


@pytest.mark.parametrize(
    "array",
    [
        np.array([[1, 2]], dtype=object),
        np.zeros((3, 2), "U3"),
        np.zeros((3, 2), complex),
        np.zeros((3, 2), [("a", "f8")]),
        np.zeros((3, 2), bool),
        np.zeros((2, 3, 2)),
    ],
    ids=["object", "unicode", "complex", "structured", "bool", "3-d"],
)
def test_npy_points_loader_refuses_other_arrays(tmp_path, array):
    path = tmp_path / "p.npy"
    with open(path, "wb") as fh:
        np.lib.format.write_array(fh, array, allow_pickle=True)
    with pytest.raises(PointsFileError):
        load_points(path)


def test_npy_points_loader_refuses_an_npz_archive(tmp_path):
    buffer = io.BytesIO()
    np.savez(buffer, a=np.zeros((3, 2)))
    (tmp_path / "p.npy").write_bytes(buffer.getvalue())
    with pytest.raises(PointsFileError):
        load_points(tmp_path / "p.npy")


def test_npy_points_loader_on_an_unbalanced_header(tmp_path):
    data = npy_bytes(np.arange(40.0).reshape(20, 2)).replace(b"(20, 2)", b"(20, 2 ")
    (tmp_path / "p.npy").write_bytes(data)
    with pytest.raises(PointsFileError):
        load_points(tmp_path / "p.npy")


def encoded_images() -> dict[str, bytes]:
    image = np.zeros((12, 10, 3), np.uint8)
    cv2.circle(image, (5, 6), 4, (40, 200, 90), -1)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    out = {}
    for suffix, picture in (
        (".png", image),
        (".bmp", image),
        (".tif", grey),
        (".jpg", image),
        (".pgm", grey),
        (".png", grey.astype(np.uint16) * 200),
    ):
        ok, data = cv2.imencode(suffix, picture)
        assert ok
        out.setdefault(suffix, data.tobytes())
    return out


IMAGES = encoded_images()


@SOME
@given(suffix=st.sampled_from(sorted(IMAGES)), edits=mutations, cut=st.integers(1, 2000))
def test_image_loader_on_damaged_files(tmp_path_factory, suffix, edits, cut):
    data = bytearray(IMAGES[suffix])
    for position, value in edits:
        if position < len(data):
            data[position] = value
    path = tmp_path_factory.mktemp("image") / f"i{suffix}"
    path.write_bytes(bytes(data[:cut]))
    image = expect_only_own_errors(read_image, path)
    if image is not None:
        assert image.ndim in (2, 3) and image.size > 0


@SOME
@given(data=st.binary(max_size=300))
def test_image_loader_on_random_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("image") / "i.png"
    path.write_bytes(data)
    expect_only_own_errors(read_image, path)


def png_declaring(width: int, height: int) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + body))
        return struct.pack(">I", len(body)) + kind + body + crc

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0" * 64))


def test_image_loader_on_a_truncated_large_png(tmp_path):
    (tmp_path / "big.png").write_bytes(png_declaring(20_000, 20_000))
    with pytest.raises(ImageFileError):
        read_image(tmp_path / "big.png")


def test_image_loader_on_a_decompression_bomb_header(tmp_path):
    (tmp_path / "bomb.png").write_bytes(png_declaring(60_000, 60_000))
    with pytest.raises(ImageFileError):
        read_image(tmp_path / "bomb.png")


def test_image_loader_on_a_bmp_with_huge_dimensions(tmp_path):
    data = bytearray(IMAGES[".bmp"])
    data[18:26] = struct.pack("<ii", 100_000, 100_000)
    (tmp_path / "big.bmp").write_bytes(bytes(data))
    with pytest.raises(ImageFileError):
        read_image(tmp_path / "big.bmp")


# -------------------------------------------------------------- large input
def test_a_million_points_are_refused_up_front(tmp_path):
    """``fit`` itself takes 83 s and 0.9 GB for 1e6 points (calibration ~76 us per
    point, measured on this machine); a batch refuses them before fitting."""
    t = np.linspace(0, 2 * np.pi, 1_000_000, endpoint=False)
    start = time.perf_counter()
    summary = run_batch([np.c_[np.cos(t), np.sin(t)]], tmp_path, scheduler="serial")
    assert time.perf_counter() - start < 10
    (row,) = summary.rows
    assert row.status == "failed" and row.points == 1_000_000
    assert f"max_points={DEFAULT_MAX_POINTS:,}" in row.error and "--num-points" in row.error


def test_a_10000_square_mask_is_refused_before_extraction(tmp_path):
    """Extraction needs ~36 bytes per pixel (10000 x 10000: 3.5 GB, 11 s measured)."""
    mask = np.zeros((10_000, 10_000), np.uint8)
    mask[2000:8000, 3000:7000] = 255
    start = time.perf_counter()
    summary = run_batch([mask], tmp_path, scheduler="serial")
    assert time.perf_counter() - start < 10
    (row,) = summary.rows
    assert row.status == "failed" and "max_pixels" in row.error and "3.6 GB" in row.error
    assert 10_000 * 10_000 > DEFAULT_MAX_PIXELS
