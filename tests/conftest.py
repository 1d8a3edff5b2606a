"""Shared fixtures of the test suite: seeded generators, simple contours and references.

The references here are deliberately independent of :mod:`abff_vtk`: B-spline
bases come from :mod:`scipy.interpolate`, distances from brute force, so that a
test comparing against them can fail when the package is wrong.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import settings
from scipy.interpolate import BSpline

# The property tests draw their examples at random.  In CI (``CI`` set) they draw
# the same ones on every run and machine, so that a red run is reproducible and not
# the luck of one draw; elsewhere each run explores new ones (and hypothesis's
# example database replays what failed before).
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_configure(config):
    """ComplexWarning is an error, whichever module numpy keeps it in.

    ``numpy.exceptions`` is new in numpy 1.25, and numpy 2 has no
    ``numpy.ComplexWarning`` any more; pyproject.toml's ``filterwarnings``
    would fail on one or the other, so the filter is added here.
    """
    where = "numpy.exceptions" if hasattr(np, "exceptions") else "numpy"
    config.addinivalue_line("filterwarnings", f"error::{where}.ComplexWarning")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator (a new one per test, so tests do not depend on order)."""
    return np.random.default_rng(20240611)


@pytest.fixture(scope="session")
def make_circle():
    """``make_circle(count=200, radius=0.3, centre=(0.5, 0.5), clockwise=False)``.

    Points evenly spaced on a circle, ordered (counter-clockwise by default).
    """

    def make(count=200, radius=0.3, centre=(0.5, 0.5), clockwise=False, phase=0.0):
        t = phase + 2 * np.pi * np.arange(count) / count
        if clockwise:
            t = -t
        return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]

    return make


@pytest.fixture(scope="session")
def scipy_basis():
    """``scipy_basis(x, knots, order, derivative=0)``: all basis functions at x, by SciPy.

    Returns the dense ``(len(x), len(knots) - order)`` matrix of
    ``N_j^{(derivative)}(x_i)``, with SciPy's extrapolation of the boundary
    polynomial pieces outside ``[t_{K-1}, t_n]``.
    """

    def basis(x, knots, order, derivative=0):
        knots = np.asarray(knots, dtype=float)
        count = knots.size - order
        spline = BSpline(knots, np.eye(count), order - 1, extrapolate=True)
        if derivative:
            spline = spline.derivative(derivative)
        return np.asarray(spline(np.asarray(x, dtype=float)))

    return basis


@pytest.fixture(scope="session")
def reference_eval(scipy_basis):
    """``reference_eval(curve, points, dx=0, dy=0)``: a partial derivative of f, by SciPy.

    ``sum_s sum_t c[s, t] N_s^{(dy)}(y) N_t^{(dx)}(x)``, rows of the grid indexing y.
    """

    def evaluate(curve, points, dx=0, dy=0):
        pts = np.asarray(points, dtype=float)
        bx = scipy_basis(pts[:, 0], curve.knots_x, curve.order, dx)
        by = scipy_basis(pts[:, 1], curve.knots_y, curve.order, dy)
        return np.einsum("ns,st,nt->n", by, np.asarray(curve.coefficients), bx)

    return evaluate


@pytest.fixture(scope="session")
def brute_segments():
    """``brute_segments(queries, starts, ends)``: distance and foot to the nearest segment.

    Plain numpy over all (query, segment) pairs, in chunks.
    """

    def nearest(queries, starts, ends):
        queries = np.asarray(queries, dtype=float)
        a = np.asarray(starts, dtype=float)
        d = np.asarray(ends, dtype=float) - a
        dd = np.sum(d * d, axis=1)
        dist = np.empty(len(queries))
        foot = np.empty((len(queries), 2))
        step = max(1, 2_000_000 // max(1, len(a)))
        for lo in range(0, len(queries), step):
            q = queries[lo : lo + step, None, :]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.sum((q - a) * d, axis=2) / dd
            t = np.where(dd > 0, np.clip(t, 0.0, 1.0), 0.0)
            f = a + t[..., None] * d
            r = np.hypot(*(q - f).transpose(2, 0, 1))
            j = np.argmin(r, axis=1)
            rows = np.arange(len(j))
            dist[lo : lo + step] = r[rows, j]
            foot[lo : lo + step] = f[rows, j]
        return dist, foot

    return nearest


@pytest.fixture(scope="session")
def unit_circle_curve():
    """``x^2 + y^2 - 1`` held exactly by an order-3 spline on ``[-2, 2]^2`` (12 x 12)."""
    from abff_vtk import ImplicitBSpline

    return ImplicitBSpline.from_function(
        lambda x, y: x**2 + y**2 - 1.0, order=3, size=(12, 12), domain=(-2.0, 2.0, -2.0, 2.0)
    )


@pytest.fixture(scope="session")
def ovals():
    """Factory ``ovals(extra)``: a circle of radius 0.3 at the centre of the unit
    square plus ``extra`` (0, 1 or 2) small separate ovals near two corners, as
    one cubic 17 x 17 spline (a minimum of disc distances)."""
    from abff_vtk import ImplicitBSpline

    def disc(cx, cy, r):
        return lambda x, y: np.hypot(x - cx, y - cy) - r

    pieces = [disc(0.5, 0.5, 0.3), disc(0.13, 0.13, 0.07), disc(0.87, 0.87, 0.07)]

    def make(extra: int) -> ImplicitBSpline:
        chosen = pieces[: extra + 1]
        return ImplicitBSpline.from_function(
            lambda x, y: np.minimum.reduce([p(x, y) for p in chosen]), order=4, size=(17, 17)
        )

    return make


@pytest.fixture(scope="module")
def distributed():
    """``dask.distributed``, for the Dask tests only (marked ``dask``).

    The test extra installs it, so in CI (``CI`` set) a missing one is an error;
    elsewhere the Dask tests alone are skipped and the rest of their module runs.
    """
    if os.environ.get("CI"):
        import distributed

        return distributed
    return pytest.importorskip("distributed", reason="dask.distributed is not installed")


@pytest.fixture
def tmpfs(tmp_path):
    """``tmpfs(size, readonly=False)``: a fresh tmpfs mounted in ``tmp_path`` (root only).

    Skips where mounting is not possible; every mount is undone after the test
    (lazily, if a process still holds it).
    """
    mounted = []

    def mount(size: str, *, readonly: bool = False):
        if not (hasattr(os, "geteuid") and os.geteuid() == 0) or shutil.which("mount") is None:
            pytest.skip("mounting a tmpfs needs root and mount(8)")
        folder = tmp_path / f"mnt{len(mounted)}"
        folder.mkdir()
        options = f"size={size}" + (",ro" if readonly else "")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                              capture_output=True, text=True, timeout=30)  # fmt: skip
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(folder)
        return folder

    yield mount
    for folder in reversed(mounted):
        if subprocess.run(["umount", str(folder)], capture_output=True, timeout=30).returncode:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=30)


def _self_intersections(p: np.ndarray) -> int:
    """Pairs of non-adjacent edges of the closed polygon that touch or cross (brute force)."""
    a, b = p, np.roll(p, -1, axis=0)
    n = len(p)

    def orient(p0, p1, q):
        return np.sign((p1[..., 0] - p0[..., 0]) * (q[..., 1] - p0[..., 1])
                       - (p1[..., 1] - p0[..., 1]) * (q[..., 0] - p0[..., 0]))  # fmt: skip

    A, B = a[:, None, :], b[:, None, :]
    C, D = a[None, :, :], b[None, :, :]
    o1, o2 = orient(A, B, C), orient(A, B, D)
    o3, o4 = orient(C, D, A), orient(C, D, B)
    crossing = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    # collinear, non-overlapping edges also give o = 0 everywhere: check the boxes overlap
    lo1, hi1 = np.minimum(A, B), np.maximum(A, B)
    lo2, hi2 = np.minimum(C, D), np.maximum(C, D)
    boxes = np.all((lo1 <= hi2) & (lo2 <= hi1), axis=-1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    gap = np.abs(i - j)
    adjacent = (gap <= 1) | (gap == n - 1)
    return int(np.sum(crossing & boxes & ~adjacent & (j > i)))


@pytest.fixture(scope="session")
def self_intersections():
    """Pairs of non-adjacent edges of a closed polygon that touch or cross: an
    independent brute-force oracle (``abff_vtk.simplicity`` is what it checks)."""
    return _self_intersections
