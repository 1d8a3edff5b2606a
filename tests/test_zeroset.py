"""Certified zero-set components: constructed curves with known branches, tiny ovals included."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from abff_vtk import ImplicitBSpline, zero_set, zeroset
from abff_vtk.zeroset import bernstein_maps

DOMAIN = (-1.0, 1.0, -1.0, 1.0)  # a domain of size 2
MAIN = (0.013, -0.021, 0.47)  # the main circle (centre, radius)
OVALS = {
    "big": (-0.55, 0.62, 0.1),
    "small": (-0.55, 0.62, 0.01),
    "tiny-a": (0.63, -0.41, 0.002),  # 0.002: 1/70 of a knot interval of 17 x 17, order 4
    "tiny-b": (-0.55, 0.62, 0.002),
    "small-b": (0.63, -0.41, 0.01),
}
CASES = {
    "no extra oval": (),
    "one big oval": ("big",),
    "one oval of radius 0.01": ("small-b",),
    "one oval of radius 0.002": ("tiny-a",),
    "two ovals, 0.1 and 0.01": ("big", "small-b"),
    "two ovals, 0.01 and 0.002": ("small", "tiny-a"),
    "two ovals of radius 0.002": ("tiny-b", "tiny-a"),
}


def circle(a, b, r):
    return lambda x, y: (x - a) ** 2 + (y - b) ** 2 - r**2


def product(*circles):
    funcs = [circle(*c) for c in circles]
    return lambda x, y: np.prod([f(x, y) for f in funcs], axis=0)


def make(ovals, order=4, size=(17, 17)):
    return ImplicitBSpline.from_function(
        product(MAIN, *[OVALS[o] for o in ovals]), order=order, size=size, domain=DOMAIN
    )


def enclosed_negative_region(curve, a, b, half, count=601):
    """Dense local sampling: does f < 0 form one region inside a box with f > 0 on its rim?"""
    xs = np.linspace(a - half, a + half, count)
    ys = np.linspace(b - half, b + half, count)
    grid = curve.evaluate_grid(xs, ys)
    rim = np.r_[grid[0], grid[-1], grid[:, 0], grid[:, -1]]
    return bool(np.all(rim > 0)) and ndimage.label(grid < 0)[1] == 1


def check_rest_of_domain(curve, boxes, count=1001):
    """Dense global sampling with the oval boxes blanked: one negative disc, one positive rest."""
    xs = np.linspace(*DOMAIN[:2], count)
    ys = np.linspace(*DOMAIN[2:], count)
    grid = curve.evaluate_grid(xs, ys)
    X, Y = np.meshgrid(xs, ys)
    for a, b, half in boxes:
        grid[(np.abs(X - a) <= half) & (np.abs(Y - b) <= half)] = 1.0
    assert ndimage.label(grid < 0)[1] == 1
    assert ndimage.label(grid > 0)[1] == 1


@pytest.mark.parametrize("case", list(CASES))
def test_branch_count_of_constructed_curves(case):
    ovals = CASES[case]
    curve = make(ovals)
    # independent evidence of what the spline holds (it only approximates the product)
    boxes = []
    for name in ovals:
        a, b, r = OVALS[name]
        half = min(5 * r, 2 * r + 0.01)
        assert enclosed_negative_region(curve, a, b, half), name
        boxes.append((a, b, half))
    check_rest_of_domain(curve, boxes)
    zs = zero_set(curve)
    assert zs.certified and zs.unresolved == 0
    assert zs.count == 1 + len(ovals)
    assert all(zs.closed)
    # each oval is one of the components, the main circle another
    centres = [np.mean(c, axis=0) for c in zs.components]
    for name in ovals:
        a, b, r = OVALS[name]
        near = [i for i, c in enumerate(centres) if np.hypot(c[0] - a, c[1] - b) < 2 * r + 1e-3]
        assert len(near) == 1, name
        comp = zs.components[near[0]]
        assert np.max(np.hypot(comp[:, 0] - a, comp[:, 1] - b)) < 3 * r
    main = [c for c in zs.components if len(c) > 20 and np.ptp(c[:, 0]) > 0.8]
    assert len(main) == 1
    r = np.hypot(main[0][:, 0] - MAIN[0], main[0][:, 1] - MAIN[1])
    np.testing.assert_allclose(r, MAIN[2], atol=5e-3)


@pytest.mark.parametrize("case", ["one oval of radius 0.002", "two ovals, 0.01 and 0.002"])
def test_tiny_ovals_are_invisible_to_a_knot_sampling(case):
    # why certification matters: 8 samples per knot interval miss the tiny oval
    curve = make(CASES[case])
    nodes = np.linspace(-1.0, 1.0, 8 * 14 + 1)
    grid = curve.evaluate_grid(nodes, nodes)
    sampled = ndimage.label(grid < 0)[1] + ndimage.label(grid > 0)[1] - 1
    assert sampled < zero_set(curve).count


@pytest.mark.parametrize("case", list(CASES))
def test_zero_set_vertices_are_zeros(case):
    curve = make(CASES[case])
    zs = zero_set(curve)
    pts = np.concatenate(zs.components)
    f = curve(pts)
    g = np.hypot(*curve.gradient(pts).T)
    assert np.max(np.abs(f) / g) < 1e-10  # first-order distance to the curve
    x0, x1, y0, y1 = curve.domain
    assert np.all((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))


def test_no_zero_set():
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 + 0.1, order=4, size=(9, 9),
                                          domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 0 and zs.certified
    assert zs.segments()[0].shape == (0, 2)


@pytest.mark.parametrize("order", [3, 4])
@pytest.mark.parametrize(
    "func,count",
    [
        (lambda x, y: x - 0.3, 1),  # a straight line across the domain
        (lambda x, y: (x - 1.0) ** 2 + y**2 - 0.25, 1),  # a half circle on the right edge
        (lambda x, y: (x + 1.0) ** 2 + (y + 1.0) ** 2 - 0.63**2, 1),  # a quarter circle at a corner
        (lambda x, y: (x - 0.3) * (x + 0.45), 2),  # two lines
    ],
    ids=["line", "half circle", "quarter circle", "two lines"],
)
def test_open_arcs_through_the_boundary(order, func, count):
    curve = ImplicitBSpline.from_function(func, order=order, size=(13, 11), domain=DOMAIN)
    zs = zero_set(curve)
    assert zs.count == count and zs.certified
    assert zs.closed == (False,) * count
    for comp in zs.components:
        # an open arc runs from the domain's edge to the domain's edge
        for end in (comp[0], comp[-1]):
            assert min(abs(end[0] - 1), abs(end[0] + 1), abs(end[1] - 1), abs(end[1] + 1)) < 1e-9
        np.testing.assert_allclose(func(comp[:, 0], comp[:, 1]), 0.0, atol=1e-9)


@pytest.mark.parametrize("radius", [0.8, 0.6])
def test_arc_through_a_knot_vertex_on_the_edge(radius):
    # the quarter circle meets the domain's edge x = -1 exactly at the knot y = -1 + radius
    # (knots every 0.2): still one open arc, with no lone extra vertex
    curve = ImplicitBSpline.from_function(lambda x, y: (x + 1.0) ** 2 + (y + 1.0) ** 2 - radius**2,
                                          order=4, size=(13, 11), domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 1, [c.tolist() for c in zs.components if len(c) < 3]
    assert zs.closed == (False,)


def test_arc_and_closed_oval_together():
    curve = ImplicitBSpline.from_function(
        product((1.0, 0.0, 0.5), (-0.4, 0.1, 0.2)), order=4, size=(17, 17), domain=DOMAIN
    )
    zs = zero_set(curve)
    assert zs.count == 2 and zs.certified
    assert sorted(zs.closed) == [False, True]


@pytest.mark.parametrize(
    "order,size,radius",
    [(3, (12, 12), 0.5), (4, (17, 17), 0.5), (3, (17, 17), 0.5), (4, (16, 16), 0.5)],
)
def test_exact_circle_is_one_closed_component(order, size, radius):
    # x^2 + y^2 - r^2 is held exactly; for some grids the circle touches sub-cell
    # edges tangentially (x = +-r, y = +-r lie on sub-cell lines), which must not
    # split it or add components
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - radius**2, order=order,
                                          size=size, domain=DOMAIN)  # fmt: skip
    zs = zero_set(curve)
    assert zs.count == 1, [len(c) for c in zs.components]
    assert zs.closed == (True,)
    np.testing.assert_allclose(np.hypot(*zs.components[0].T), radius, atol=1e-12)


def test_segments_are_chords_of_the_components():
    curve = make(("big",))
    zs = zero_set(curve)
    starts, ends = zs.segments()
    assert len(starts) == sum(len(c) for c in zs.components)  # closed: one chord per vertex
    chord = np.hypot(*(ends - starts).T)
    assert np.max(chord) < max(curve.spacing)  # vertices lie on sub-cell edges


# --- the compiled kernels reproduce the numpy formulation they replaced


def grid_curve(seed, order, size, kind):
    """A seeded random coefficient grid on [-1, 1]^2: small integers (many exact zeros),
    or values spread over 30 decades with a fifth of them zero."""
    rng = np.random.default_rng(seed)
    if kind == "integers":
        coef = rng.integers(-2, 3, size=size).astype(float)
    else:
        coef = rng.standard_normal(size) * 10.0 ** rng.integers(-30, 1, size=size)
        coef[rng.random(size) < 0.2] = 0.0
    knots = []
    for count in (size[1], size[0]):
        inner = np.linspace(-1, 1, count - order + 2)
        h = inner[1] - inner[0]
        knots.append(np.r_[inner[0] - h * np.arange(order - 1, 0, -1), inner,
                           inner[-1] + h * np.arange(1, order)])  # fmt: skip
    return ImplicitBSpline(order, knots[0], knots[1], coef)


REFERENCE = {
    # name: (curve, keywords), (count, certified, level, unresolved, sizes, closed, checksums)
    # recorded from the numpy implementation the compiled kernels replaced
    "circle and two ovals": (
        (lambda: make(("big", "small-b")), {}),
        (3, True, 4, 0, (104, 24, 8), (True,) * 3, (5.174607199, -47.878136197, 25.491443231)),
    ),
    "two tiny ovals, order 3": (
        (lambda: make(("tiny-b", "tiny-a"), order=3), {}),
        (3, True, 4, 0, (112, 8, 10), (True,) * 3, (5.335398199, 25.313220112, -19.38282431)),
    ),
    "integer grid, order 4": (
        (lambda: grid_curve(1, 4, (13, 11), "integers"), {}),
        (10, True, 3, 0, (2, 3, 16, 6, 44, 20, 58, 11, 44, 13), (False,) * 9 + (True,),
         (-19.706700225, -11.231600769, -51.687034618, 23.419166556, -220.166603132,
          122.807369418, 130.198052837, -77.077653685, -185.513505963, 51.17459063)),
    ),
    "integer grid, order 3": (
        (lambda: grid_curve(2, 3, (9, 12), "integers"), {}),
        (10, True, 3, 0, (8, 29, 13, 10, 11, 26, 27, 82, 16, 60), (False,) * 9 + (True,),
         (-30.489682616, 108.782442056, 104.246513771, -39.557700138, 41.297477361,
          147.742799052, -18.098504909, -190.419397835, -140.894124549, -329.162583916)),
    ),
    "values over 30 decades": (
        (lambda: grid_curve(3, 4, (12, 12), "tiny"), {}),
        (5, False, 7, 3, (43, 414, 4, 281, 74), (False, False, True, False, False),
         (16.445826233, 1809.76011751, -13.340448361, 655.468441123, -454.426869806)),
    ),
    "levels 0 to 3": (
        (lambda: make(("big",)), {"min_level": 0, "max_level": 3}),
        (2, True, 1, 0, (28, 8), (True, True), (0.393140141, -14.58400528)),
    ),
    "min level above max level": (
        (lambda: make(("small-b",)), {"min_level": 3, "max_level": 2}),
        (2, False, 3, 1, (212, 4), (True, True), (10.533637453, 12.655372588)),
    ),
    "one level, unresolved left": (
        (lambda: grid_curve(1, 4, (13, 11), "integers"), {"min_level": 1, "max_level": 1}),
        (11, False, 1, 9, (2, 13, 5, 2, 8, 3, 11, 29, 24, 2, 6), (False,) * 9 + (True, True),
         (-19.706700225, -59.744133714, -35.336260481, -7.628880355, -25.990799454,
          11.789904067, 67.376280763, 65.278569002, -121.022247584, -5.624815326,
          23.673110947)),
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(REFERENCE))
def test_same_components_as_the_reference_implementation(case):
    (build, keywords), expected = REFERENCE[case]
    count, certified, level, unresolved, sizes, closed, checksums = expected
    zs = zero_set(build(), **keywords)
    assert (zs.count, zs.certified) == (count, certified)
    assert (zs.level, zs.unresolved) == (level, unresolved)
    assert tuple(len(c) for c in zs.components) == sizes
    assert zs.closed == closed
    sums = [np.sum(7.0 * c[:, 0] + 3.0 * c[:, 1]) for c in zs.components]
    np.testing.assert_allclose(sums, checksums, rtol=1e-9, atol=1e-9)


def lone_bisection(power, lo, hi, positive):
    """The bisection of one root, step by step as in the original per-root loop."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        value = 0.0
        for c in power[::-1]:
            value = value * mid + c
        if (value >= 0.0) == positive:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("order", [3, 4])
def test_batched_bisection_is_a_lone_bisection_per_root(order):
    rng = np.random.default_rng(order)
    n = 200
    tasks = np.zeros((n, zeroset._COEF + order))
    scale = 10.0 ** rng.integers(-8, 8, (n, 1))
    tasks[:, zeroset._COEF :] = rng.standard_normal((n, order)) * scale
    lo = rng.uniform(0, 0.5, n)
    tasks[:, zeroset._LO], tasks[:, zeroset._HI] = lo, lo + rng.uniform(1e-9, 0.5, n)
    tasks[:, zeroset._POS] = rng.random(n) < 0.5
    roots = zeroset._bisect(tasks)
    for t in range(n):
        expected = lone_bisection(tasks[t, zeroset._COEF :], tasks[t, zeroset._LO],
                                  tasks[t, zeroset._HI], bool(tasks[t, zeroset._POS]))  # fmt: skip
        assert roots[t] == expected  # bit for bit


@pytest.mark.parametrize("order", [3, 4])
@pytest.mark.parametrize("level", [0, 2, 5])
def test_bernstein_nets_match_the_einsum_formulation(order, level):
    # bit for bit where numpy's BLAS accumulates with fused multiply-adds (x86-64 OpenBLAS);
    # to rounding elsewhere
    rng = np.random.default_rng(level)
    coef = rng.standard_normal((7, 8)) * 10.0 ** rng.integers(-6, 6, (7, 8))
    ci, cj = np.array([0, 2, 3]), np.array([1, 4, 0])
    blocks = np.array([coef[i : i + order, j : j + order] for i, j in zip(ci, cj, strict=True)])
    m0 = bernstein_maps(order, 1)[0]
    scale = np.max(np.abs(coef))
    expected = np.einsum("ap,uab,bq->upq", m0, blocks, m0)
    np.testing.assert_allclose(zeroset._knot_cell_nets(coef, ci, cj, m0), expected,
                               rtol=1e-14, atol=1e-15 * scale)  # fmt: skip
    pieces = 1 << level
    maps = bernstein_maps(order, pieces)
    expected = np.einsum("yap,uab,xbq->uyxpq", maps, blocks, maps, optimize=True)
    tmp, nets = np.empty((pieces, order, order)), np.empty((pieces, pieces, order, order))
    for u in range(len(ci)):
        zeroset._sub_nets(coef, ci[u], cj[u], maps, pieces, tmp, nets)
        np.testing.assert_allclose(nets, expected[u], rtol=1e-14, atol=1e-15 * scale)


@pytest.mark.parametrize(
    "values,positive,clear",
    [
        ([1.0, 0.5, 2.0], True, True),
        ([1.0, 1e-11, 1.0], True, True),
        ([1.0, 1e-13, 1.0], True, False),  # within the rounding margin: not clear
        ([1.0, 0.0, 1.0], True, False),
        ([1.0, 0.5, 2.0], False, False),  # the wrong sign
        ([-1.0, -0.5, -2.0, -1.0], False, True),
        ([1e-290, 2e-290, 1e-290], True, False),  # too close to underflow to judge
    ],
)
def test_clear_of_zero_margin(values, positive, clear):
    assert zeroset._clear_of_zero(np.array(values), positive) == clear
