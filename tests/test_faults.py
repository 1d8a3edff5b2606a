"""Fault-and-fuzz suite of issue 12: nothing lost, nothing crashes.

Two parts:

* every case of the fault matrix (``benchmarks/fault_matrix.py``, the one
  definition of the cases, loaded here by path) run as a subprocess and
  classified there; a case passes when its outcome is ``ok`` or ``clear error``
  as the case expects.  All are marked ``integration``; a representative
  subset (``Case.quick``, about 20 cases, well under a minute) is not marked
  ``slow``, the rest is; the Dask cases are also marked ``dask``.  Cases that
  need root, a mount or scikit-image are skipped where those are missing.
* Hypothesis, bounded in time: random and mutated bytes written to
  ``.csv``/``.npy``/``.png``/``.json`` files and passed to the loaders
  (:func:`abff_vtk.points.load_points`, :func:`abff_vtk.io.read_image`,
  :meth:`abff_vtk.ImplicitBSpline.load`), random argument values for
  :func:`abff_vtk.fit`, and random points for a curve's evaluation: only
  :class:`abff_vtk.errors.AbffError` (or success with a sane result) may come out.

Set ``FAULT_MATRIX_NO_FORK=1`` to run each matrix case as a fresh ``abff-vtk``
process rather than a fork of a pre-imported one (slower, same classification).
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import struct
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import abff_vtk
from abff_vtk import ImplicitBSpline
from abff_vtk.errors import AbffError
from abff_vtk.fitting.options import fit_arguments as fit_keywords
from abff_vtk.io import read_image
from abff_vtk.points import load_points

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fault_matrix.py"


def _load_matrix():
    name = "abff_fault_matrix"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while it executes
    spec.loader.exec_module(module)
    return module


fm = _load_matrix()


# ------------------------------------------------------------------ the fault matrix
@pytest.fixture(scope="module")
def matrix_runner(tmp_path_factory):
    """A folder for the cases, the shared built files, and (unless disabled) the zygote."""
    root = tmp_path_factory.mktemp("fault-matrix")
    shared = root / "shared"
    shared.mkdir()
    old = os.environ.get("FAULT_MATRIX_SHARED")
    os.environ["FAULT_MATRIX_SHARED"] = str(shared)
    fm._SHARED.clear()
    if os.environ.get("FAULT_MATRIX_NO_FORK") != "1":
        try:
            fm.use_zygote(root / "zygote")
        except Exception:  # noqa: BLE001 - fall back to fresh processes
            fm.use_zygote(None)
    yield root
    fm.use_zygote(None)
    fm._SHARED.clear()
    if old is None:
        os.environ.pop("FAULT_MATRIX_SHARED", None)
    else:
        os.environ["FAULT_MATRIX_SHARED"] = old


def _param(case):
    marks = [pytest.mark.integration]
    if not case.quick:
        marks.append(pytest.mark.slow)
    if case.group == "dask" or "--scheduler" in (case.cli or []):
        marks.append(pytest.mark.dask)
    return pytest.param(case, id=case.id, marks=marks)


def test_case_ids_are_unique_and_expectations_valid():
    ids = [c.id for c in fm.CASES]
    assert len(ids) == len(set(ids))
    for c in fm.CASES:
        assert c.expect in ("ok", "error", "any", "warn"), c.id
        assert (c.cli is None) != (c.api is None) or c.runner is not None, c.id
        assert c.expect != "warn" or c.warn, c.id
    assert 15 <= sum(c.quick for c in fm.CASES) <= 30


@pytest.mark.parametrize("case", [_param(c) for c in fm.CASES])
def test_fault_case(case, matrix_runner):
    result = fm.run_case(case, matrix_runner)
    if result.outcome == "skipped":
        pytest.skip(result.message)
    notes = f" ({'; '.join(result.notes)})" if result.notes else ""
    assert result.outcome in fm.GOOD, (
        f"{case.id} [{case.command}]: expected {case.expectation}, got {result.outcome} "
        f"(exit {result.exit}, {result.seconds:.1f} s): {result.message}{notes}"
    )


# Known faults, simulated: the matrix must see each for what it is (else a green
# matrix would prove nothing).
CONTROLS = [
    ("ok", dict(api="emit(a=1)", expect="ok")),
    ("clear error", dict(api="raise AbffError('bad input')")),
    ("traceback", dict(api="raise ValueError('deep numpy error')", expect="any")),
    ("hang", dict(api="import time\ntime.sleep(60)", timeout=1.5, expect="any")),
    ("data loss", dict(api="open('in.csv', 'w').write('x')\nemit(a=1)", expect="any")),
    ("data loss", dict(api="import os\nos.remove('in.csv')\nemit(a=1)", expect="any")),
    ("partial output", dict(api="open('half.json', 'w').write('{')\nraise AbffError('no')")),
    ("partial output", dict(api="open('.c.json.x.tmp', 'w')\nemit(a=1)", expect="ok")),
    ("silently wrong", dict(api="emit(a=1)")),
    ("silently wrong", dict(api="emit(a=1)", expect="warn", warn="self-intersect")),
    ("silently wrong", dict(api="emit(a=1)", expect="ok", check=lambda run: "G = 0")),
    ("resource exhaustion", dict(api="x = np.ones(10**10)", expect="any")),
    ("resource exhaustion", dict(api="x = np.ones(10**8)\nemit(a=1)", expect="any", rss_mb=300)),
    ("unclear error", dict(api="sys.exit(2)")),
    ("unclear error", dict(api="raise AbffError('bad')", exit=(2,))),
    ("wrongly refused", dict(api="raise AbffError('bad')", expect="ok")),
]


@pytest.mark.parametrize(
    "outcome,spec", CONTROLS, ids=[f"{o}-{i}" for i, (o, _) in enumerate(CONTROLS)]
)
def test_matrix_classifies_simulated_faults(outcome, spec, matrix_runner):
    case = fm.Case(
        id="control", group="controls", title=outcome, setup=fm.files(in__csv=fm.circle_csv), **spec
    )
    result = fm.run_case(case, matrix_runner)
    assert result.outcome == outcome, (result.outcome, result.message, result.notes)


# ------------------------------------------------------------------ Hypothesis: file bytes
def _valid_files() -> dict[str, bytes]:
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.c_[np.cos(t), np.sin(t)]
    csv_text = "x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in pts)
    buf = io.BytesIO()
    np.save(buf, pts)
    image = np.zeros((24, 24), np.uint8)
    cv2.circle(image, (12, 12), 7, 255, -1)
    ok, png = cv2.imencode(".png", image)
    assert ok
    curve = fm.base_curve(n=7, m=7)
    return {
        ".csv": csv_text.encode(),
        ".npy": buf.getvalue(),
        ".png": png.tobytes(),
        ".json": json.dumps(curve).encode(),
    }


VALID = _valid_files()
LOADERS = {
    ".csv": load_points,
    ".npy": load_points,
    ".png": read_image,
    ".json": ImplicitBSpline.load,
}


@st.composite
def file_bytes(draw, suffix: str) -> bytes:
    """Random bytes, or a valid file of that kind with some bytes changed, cut or added."""
    kind = draw(st.sampled_from(["random", "patched", "cut", "spliced"]))
    if kind == "random":
        return draw(st.binary(max_size=600))
    data = bytearray(VALID[suffix])
    if kind == "cut":
        return bytes(data[: draw(st.integers(0, len(data)))])
    if kind == "spliced":
        at = draw(st.integers(0, len(data)))
        return bytes(data[:at] + draw(st.binary(min_size=1, max_size=40)) + data[at:])
    patches = draw(st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(0, 255)),
                            min_size=1, max_size=6))  # fmt: skip
    for at, value in patches:
        data[at] = value
    if suffix == ".png" and draw(st.booleans()):  # keep the CRCs right so the decoder reads on
        data = bytearray(_fix_png_crcs(bytes(data)))
    return bytes(data)


def _fix_png_crcs(data: bytes) -> bytes:
    out, pos = bytearray(data[:8]), 8
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        end = pos + 8 + length
        if end + 4 > len(data):
            out += data[pos:]
            return bytes(out)
        body = data[pos + 4 : end]
        out += data[pos:end] + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
        pos = end + 4
    out += data[pos:]
    return bytes(out)


def _check_loaded(suffix: str, value) -> None:
    if suffix in (".csv", ".npy"):
        assert isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] == 2
        assert np.all(np.isfinite(value))
    elif suffix == ".png":
        assert isinstance(value, np.ndarray) and value.size > 0
    else:
        assert isinstance(value, ImplicitBSpline)
        assert np.all(np.isfinite(value.coefficients))


@pytest.mark.parametrize("suffix", sorted(LOADERS))
def test_loaders_raise_only_project_errors_on_random_bytes(suffix, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"fuzz{suffix.strip('.')}")
    path = folder / f"input{suffix}"
    loader = LOADERS[suffix]

    @settings(max_examples=120, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
    @given(data=file_bytes(suffix))
    def run(data):
        path.write_bytes(data)
        try:
            value = loader(path)
        except AbffError:
            return
        _check_loaded(suffix, value)

    run()


# ------------------------------------------------------------------ Hypothesis: fit arguments
_T = np.linspace(0, 2 * np.pi, 60, endpoint=False)
CIRCLE = np.c_[0.5 + 0.3 * np.cos(_T), 0.5 + 0.3 * np.sin(_T)]
OMIT = object()
NAN, INF = float("nan"), float("inf")
ARGUMENTS = {
    "method": ["abff", "af", "dff", "AF", "x", None, 3],
    "order": [3, 4, 3.0, "3", None, True, 5, NAN, -1, [3], np.int64(4)],
    "size": [
        9,
        (9, 11),
        "9x11",
        "auto",
        np.int64(9),
        0,
        -3,
        (INF, 9),
        (NAN, 9),
        ("a", 9),
        "x",
        "9x",
        9.5,
        (9.5, 9),
        None,
        [9],
        (9, 9, 9),
        10**20,
        True,
        "auto ",
    ],
    "seed": [0, 1, -1, 2**64, "abc", None, 1.5, NAN, np.int64(5), True],
    "margin": [0.1, 0.5, "0.1", 0, -1, NAN, INF, 2, None, [0.1]],
    "omega1": [1e-4, 0.0, -1.0, NAN, "x", None],
    "omega2": [1e-6, 0.0, -1.0, NAN, "x", None, INF],
    "tolerance": [None, 1e-3, 0.0, -1.0, NAN, INF, "x"],
    "max_size": [13, 17, -5, 3.5, 0, "x", None],
    "strategy": [None, "geometric", "paper", "fast", "nosuch", 5],
    "normalize_sums": [False, True, "no", None],
    "metadata": [None, {}, {"a": 1}, [1, 2], "x"],
    "options": [
        None,
        abff_vtk.ABFFOptions(),
        abff_vtk.ABFFOptions(strategy="paper", seed=3),
        abff_vtk.AFOptions(),
        abff_vtk.AFOptions(omega2=0.0),
        "x",
        {"seed": 1},
    ],
}
#: The options of one method (or of the size search), given one by one.
FIELDS = ("seed", "omega1", "omega2", "tolerance", "max_size", "strategy", "normalize_sums")


@st.composite
def fit_arguments(draw) -> dict:
    chosen = {}
    for key, values in ARGUMENTS.items():
        value = draw(st.sampled_from([OMIT, OMIT, *values]))
        if value is not OMIT:
            chosen[key] = value
    return chosen


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(kwargs=fit_arguments())
def test_fit_arguments_raise_only_project_errors(kwargs):
    try:
        if "options" in kwargs:  # an option object, of the method or not
            result = abff_vtk.fit(CIRCLE, **{k: v for k, v in kwargs.items() if k not in FIELDS})
        else:  # the options one by one, made into the method's object
            result = abff_vtk.fit(CIRCLE, **fit_keywords(**kwargs))
    except AbffError:
        return
    curve = result.curve
    assert curve.order in (3, 4)
    assert np.all(np.isfinite(curve.coefficients))
    m, n = curve.shape
    assert isinstance(m, int) and isinstance(n, int)
    if "order" in kwargs:  # honoured, not guessed: 3.0 is 3, "3" or True is not
        assert curve.order == kwargs["order"] and not isinstance(kwargs["order"], (str, bool))


@pytest.fixture(scope="module")
def small_curve():
    return abff_vtk.fit(CIRCLE, size=9).curve


COORD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.sampled_from([0.5, NAN, INF, -INF, 1e300, -1e300, 5e-324]),
)


@settings(max_examples=80, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])  # fmt: skip
@given(points=st.lists(st.tuples(COORD, COORD), min_size=0, max_size=6))
def test_curve_evaluation_never_guesses(small_curve, points):
    pts = np.array(points, dtype=float).reshape(-1, 2)
    for method in (small_curve.__call__, small_curve.gradient):
        try:
            value = np.asarray(method(pts))
        except AbffError:
            continue
        assert value.shape[0] == len(pts)
        if not len(pts):
            continue
        finite = np.all(np.isfinite(pts), axis=1)
        flat = value.reshape(len(pts), -1)
        # a point that is not a number has no value: NaN, never a made-up number
        assert np.all(~np.isfinite(flat[~finite])), (pts[~finite], flat[~finite])
        x0, x1, y0, y1 = small_curve.domain
        inside = (
            finite & (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
        )
        assert np.all(np.isfinite(flat[inside])), (pts[inside], flat[inside])
