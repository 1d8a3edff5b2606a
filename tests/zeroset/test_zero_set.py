"""Certified zero-set components: constructed curves with known branches, tiny ovals included."""

from __future__ import annotations

from fractions import Fraction
from math import comb

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from abff_vtk import ImplicitBSpline, ZeroSet, fit, zero_set
from abff_vtk.basis import UNIFORM_BASIS, local_basis, uniform_knots
from abff_vtk.errors import InputError
from abff_vtk.shapes import load_shape
from abff_vtk.zeroset import bernstein_maps, cells, crossings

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


MAPPED_CURVES = {
    "two ovals, 0.01 and 0.002": lambda: make(("small", "tiny-a")),
    "arc and oval": lambda: ImplicitBSpline.from_function(
        product((1.0, 0.0, 0.5), (-0.4, 0.1, 0.2)), order=4, size=(17, 17), domain=DOMAIN
    ),
    "two lines, order 3": lambda: ImplicitBSpline.from_function(
        lambda x, y: (x - 0.3) * (x + 0.45), order=3, size=(13, 11), domain=DOMAIN
    ),
    "fitted crown1": lambda: fit(load_shape("crown1").points, size=17, order=4).curve,
}


@pytest.mark.parametrize("scale,offset", [(3.7, (12.5, -40.25)), (1e-3, (0.1, 0.2)),
                                          (250.0, (-1e4, 3e3))])  # fmt: skip
@pytest.mark.parametrize("case", list(MAPPED_CURVES))
def test_mapped_is_the_zero_set_of_the_curve_in_the_other_frame(case, scale, offset):
    curve = MAPPED_CURVES[case]()
    other = ImplicitBSpline(curve.order, curve.knots_x * scale + offset[0],
                            curve.knots_y * scale + offset[1], curve.coefficients * scale)  # fmt: skip
    zs = zero_set(curve)
    expected, got = zero_set(other), zs.mapped(scale, offset)
    assert (got.closed, got.certified, got.level, got.unresolved) == (
        expected.closed, expected.certified, expected.level, expected.unresolved)  # fmt: skip
    assert got.count == expected.count == zs.count > 0
    size = scale * max(curve.domain[1] - curve.domain[0], curve.domain[3] - curve.domain[2])
    for mine, theirs, before in zip(got.components, expected.components, zs.components,
                                    strict=True):  # fmt: skip
        assert mine.shape == theirs.shape and mine is not before
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-9 * size)
    np.testing.assert_array_equal(zs.components[0], zero_set(curve).components[0])  # untouched


def test_mapped_keeps_read_only_arrays_read_only_and_checks_its_arguments():
    zs = zero_set(make(("big",)))
    frozen = ZeroSet(tuple(c.copy() for c in zs.components), zs.closed, zs.certified, zs.level,
                     zs.unresolved)  # fmt: skip
    for comp in frozen.components:
        comp.setflags(write=False)
    assert all(c.flags.writeable for c in zs.mapped(2.0, (1.0, 1.0)).components)
    assert not any(c.flags.writeable for c in frozen.mapped(2.0, (1.0, 1.0)).components)
    assert zero_set(ImplicitBSpline.from_function(lambda x, y: x * x + y * y + 1, order=3,
                                                  size=(9, 9), domain=DOMAIN)).mapped(
        2.0, (0.0, 0.0)).count == 0  # fmt: skip
    for scale, offset in [(0.0, (0, 0)), (-1.0, (0, 0)), (np.nan, (0, 0)), (True, (0, 0)),
                          (1.0, (0,)), (1.0, "xy"), (1.0, (np.inf, 0)), (1.0, [1, [2, 3]])]:  # fmt: skip
        with pytest.raises(InputError):
            zs.mapped(scale, offset)


# --- the compiled kernels against an independent dense-sampling reference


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


#: name: curve, keywords of zero_set, and what the curve's geometry fixes whatever the
#: rounding: whether the count is certified, the number of branches and of closed ones
#: (as the dense reference below sees them), and boxes where that reference samples
#: finer.  Vertex counts and positions are not fixed: they move with the last bits of
#: the nets and roots.
THIRD = 1.0 / 3.0
REFERENCE = {
    "circle and two ovals": (lambda: make(("big", "small-b")), {}, (True, 3, 3)),
    "two tiny ovals, order 3": (lambda: make(("tiny-b", "tiny-a"), order=3), {}, (True, 3, 3)),
    "integer grid, order 4": (lambda: grid_curve(1, 4, (13, 11), "integers"), {}, (True, 10, 1)),
    # a branch touches the top edge at the knot vertex (-0.8, 1), where f has a double
    # root along the edge: its two halves meet there (counted as one branch below)
    "integer grid, order 3": (lambda: grid_curve(2, 3, (9, 12), "integers"), {}, (True, 9, 1)),
    # four open arcs and a thin oval (1e-3 by 6e-5, inside it 0 < f < 3e-17, also in exact
    # rational arithmetic) at the knot vertex (-1/3, -1/3); sub-cells are left unresolved
    "values over 30 decades": (
        lambda: grid_curve(3, 4, (12, 12), "tiny"), {}, (False, 5, 1),
        [((-THIRD - 4e-3, -THIRD - 4e-3), (-THIRD + 4e-3, -THIRD + 4e-3))],
    ),
    "levels 0 to 3": (lambda: make(("big",)), {"min_level": 0, "max_level": 3}, (True, 2, 2)),
    "min level above max level": (
        lambda: make(("small-b",)), {"min_level": 3, "max_level": 2}, (False, 2, 2)
    ),
    # the curve of "integer grid, order 4", cut short at level 1
    "one level, unresolved left": (
        lambda: grid_curve(1, 4, (13, 11), "integers"), {"min_level": 1, "max_level": 1},
        (False, 10, 1),
    ),
}  # fmt: skip


class DenseReference:
    """The zero set as dense sampling sees it, with SciPy's B-spline evaluation.

    ``f`` is sampled on a grid; its sign changes along the grid lines, placed
    by linear interpolation, are the reference *crossings*.  The grid cells
    whose corners do not all share one sign, 8-connected, are the reference
    *branches* (so branches closer than a cell or two are seen as one, and a
    branch that touches itself or the domain's edge in one point is one
    branch); a branch with a crossing on the domain's edge is open.  Inside
    ``boxes`` (``(lower, upper)`` corners) the grid is replaced by a finer one
    of its own, for features smaller than the global cell.
    """

    def __init__(self, curve, scipy_basis, count=1601, boxes=()):
        self.curve, self.basis = curve, scipy_basis
        x0, x1, y0, y1 = curve.domain
        xs, ys = np.linspace(x0, x1, count), np.linspace(y0, y1, count)
        self.cell = max(xs[1] - xs[0], ys[1] - ys[0])
        cx, cy = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])
        keep = np.ones((count - 1, count - 1), dtype=bool)
        for lo, hi in boxes:  # cells meeting a box are left to its own grid
            inside_y = (cy > lo[1] - self.cell) & (cy < hi[1] + self.cell)
            inside_x = (cx > lo[0] - self.cell) & (cx < hi[0] + self.cell)
            keep &= ~(inside_y[:, None] & inside_x[None, :])
        parts = [self._sample(xs, ys, keep)]
        self.box_rims_one_sign = []
        for lo, hi in boxes:
            bx, by = np.linspace(lo[0], hi[0], 801), np.linspace(lo[1], hi[1], 801)
            grid = self.field(bx, by)
            rim = np.r_[grid[0], grid[-1], grid[:, 0], grid[:, -1]] < 0
            self.box_rims_one_sign.append(bool(rim.all() or not rim.any()))
            parts.append(self._sample(bx, by, np.ones((800, 800), dtype=bool)))
        self.points, self.labels, self.open = [], [], set()
        offset = 0
        for points, labels, on_edge, branches in parts:
            self.points.append(points)
            self.labels.append(labels + offset)
            self.open |= set((labels[on_edge] + offset).tolist())
            offset += branches
        self.points = np.concatenate(self.points)
        self.labels = np.concatenate(self.labels)
        self.count = offset
        self.tree = cKDTree(self.points)

    def field(self, xs, ys):
        """``f`` on the grid ``xs`` x ``ys`` (rows: y)."""
        c = self.curve
        bx = self.basis(xs, c.knots_x, c.order)
        by = self.basis(ys, c.knots_y, c.order)
        return by @ np.asarray(c.coefficients) @ bx.T

    def at(self, pts, dx=0, dy=0):
        """A partial derivative of ``f`` at the points ``pts``."""
        c = self.curve
        bx = self.basis(pts[:, 0], c.knots_x, c.order, dx)
        by = self.basis(pts[:, 1], c.knots_y, c.order, dy)
        return np.einsum("ns,st,nt->n", by, np.asarray(c.coefficients), bx)

    def _sample(self, xs, ys, keep):
        grid = self.field(xs, ys)
        neg = grid < 0
        corners = neg[:-1, :-1].astype(int) + neg[:-1, 1:] + neg[1:, :-1] + neg[1:, 1:]
        cells, branches = ndimage.label((corners % 4 != 0) & keep, np.ones((3, 3)))
        x0, x1, y0, y1 = self.curve.domain
        points, labels, on_edge = [], [], []
        last_row, last_col = len(ys) - 2, len(xs) - 2
        r, c = np.nonzero(neg[:, :-1] != neg[:, 1:])  # along rows
        a, b = grid[r, c], grid[r, c + 1]
        points.append(np.c_[xs[c] + (xs[c + 1] - xs[c]) * a / (a - b), ys[r]])
        labels.append(np.maximum(cells[np.minimum(r, last_row), c], cells[np.maximum(r - 1, 0), c]))
        on_edge.append((ys[r] == y0) | (ys[r] == y1))
        r, c = np.nonzero(neg[:-1, :] != neg[1:, :])  # along columns
        a, b = grid[r, c], grid[r + 1, c]
        points.append(np.c_[xs[c], ys[r] + (ys[r + 1] - ys[r]) * a / (a - b)])
        labels.append(np.maximum(cells[r, np.minimum(c, last_col)], cells[r, np.maximum(c - 1, 0)]))
        on_edge.append((xs[c] == x0) | (xs[c] == x1))
        points, labels, on_edge = (np.concatenate(p) for p in (points, labels, on_edge))
        kept = labels > 0
        return points[kept], labels[kept] - 1, on_edge[kept], branches


def touching_groups(zs, tol):
    """Components joined where an open end lies within ``tol`` of another component.

    Where a branch touches the domain's edge (or itself) at a double root of
    ``f``, the touching point is a root located only to about sqrt(eps), and
    the two halves may come out as two components.
    """
    parent = list(range(zs.count))

    def find(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for i, (comp, closed) in enumerate(zip(zs.components, zs.closed, strict=True)):
        if closed:
            continue
        for j, other in enumerate(zs.components):
            if j != i and min(np.min(np.hypot(*(other - end).T)) for end in comp[[0, -1]]) <= tol:
                parent[find(i)] = find(j)
    groups = {}
    for i in range(zs.count):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


@pytest.mark.parametrize("case", list(REFERENCE))
def test_components_agree_with_a_dense_sampling_reference(case, scipy_basis, brute_segments):
    build, keywords, (certified, branches, closed_branches), *boxes = REFERENCE[case]
    curve = build()
    zs = zero_set(curve, **keywords)
    low = keywords.get("min_level", 2)
    high = max(low, keywords.get("max_level", 7))
    # what the refinement itself fixes
    assert zs.certified == certified and zs.certified == (zs.unresolved == 0)
    if certified:
        assert low <= zs.level <= high
    else:
        assert zs.level == high and zs.unresolved > 0  # left at the floor
    assert len(zs.closed) == zs.count > 0

    spacing = max(curve.spacing)
    scale = np.max(np.abs(curve.coefficients))
    pts = np.concatenate(zs.components)
    ref = DenseReference(curve, scipy_basis, boxes=boxes[0] if boxes else ())
    # the reference sees the branches the case describes, each box holding an oval
    assert all(ref.box_rims_one_sign)
    assert ref.count == branches and ref.count - len(ref.open) == closed_branches
    # every vertex is a zero of f (SciPy's evaluation): to rounding, or to first order
    # within 1e-8 of a knot interval (crossings at exact zeros of f on a sub-cell vertex
    # are placed a hair inside the sub-cell)
    f = ref.at(pts)
    gradient = np.hypot(ref.at(pts, dx=1), ref.at(pts, dy=1))
    assert np.all(np.abs(f) <= 1e-13 * scale + 1e-8 * spacing * gradient)
    x0, x1, y0, y1 = curve.domain
    margin = 1e-12 * spacing
    assert np.all((pts[:, 0] >= x0 - margin) & (pts[:, 0] <= x1 + margin))
    assert np.all((pts[:, 1] >= y0 - margin) & (pts[:, 1] <= y1 + margin))

    # every vertex is within two cells of a reference crossing
    distance, nearest = ref.tree.query(pts)
    assert np.max(distance) < 2 * ref.cell, np.max(distance) / ref.cell
    # every reference crossing is near the polylines: within a sub-cell diagonal at
    # the coarsest level (an arc and its chord share a sub-cell)
    sub_cell = np.hypot(*curve.spacing) / 2**low
    gap, _ = brute_segments(ref.points, *zs.segments())
    assert np.max(gap) < sub_cell + 2 * ref.cell, (np.max(gap), sub_cell)

    # components: branches of the reference, one to one (certified) or all reached
    touch = 1e-6 * spacing
    groups = touching_groups(zs, touch)
    first = np.cumsum([0] + [len(c) for c in zs.components])
    seen = []
    for members in groups:
        idx = np.concatenate([np.arange(first[i], first[i + 1]) for i in members])
        seen.append(set(ref.labels[nearest[idx]].tolist()))
    reached = set().union(*seen)
    assert reached == set(range(ref.count))  # no branch the sampling sees is missed
    for comp, closed in zip(zs.components, zs.closed, strict=True):
        if closed:  # a loop: its last vertex is a chord away from its first
            assert np.hypot(*(comp[-1] - comp[0])) < sub_cell
        else:  # an arc from edge to edge, unless it ends on another piece
            for end in comp[[0, -1]]:
                on_edge = np.min(np.abs(np.r_[end[0] - x0, end[0] - x1, end[1] - y0, end[1] - y1]))
                others = [np.min(np.hypot(*(c - end).T)) for c in zs.components if c is not comp]
                assert on_edge < 1e-8 * spacing or min(others, default=np.inf) <= touch
    if not certified:
        return
    assert len(groups) == ref.count == branches
    assert all(len(s) == 1 for s in seen)  # one reference branch per group, all different
    assert len(reached) == len(groups)
    for members, labels in zip(groups, seen, strict=True):
        (label,) = labels
        assert any(not zs.closed[i] for i in members) == (label in ref.open)
    assert sum(all(zs.closed[i] for i in m) for m in groups) == closed_branches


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
    tasks = np.zeros((n, crossings._COEF + order))
    scale = 10.0 ** rng.integers(-8, 8, (n, 1))
    tasks[:, crossings._COEF :] = rng.standard_normal((n, order)) * scale
    lo = rng.uniform(0, 0.5, n)
    tasks[:, crossings._LO], tasks[:, crossings._HI] = lo, lo + rng.uniform(1e-9, 0.5, n)
    tasks[:, crossings._POS] = rng.random(n) < 0.5
    roots = crossings._bisect(tasks)
    for t in range(n):
        expected = lone_bisection(tasks[t, crossings._COEF :], tasks[t, crossings._LO],
                                  tasks[t, crossings._HI], bool(tasks[t, crossings._POS]))  # fmt: skip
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
    np.testing.assert_allclose(cells._knot_cell_nets(coef, ci, cj, m0), expected,
                               rtol=1e-14, atol=1e-15 * scale)  # fmt: skip
    pieces = 1 << level
    maps = bernstein_maps(order, pieces)
    expected = np.einsum("yap,uab,xbq->uyxpq", maps, blocks, maps, optimize=True)
    tmp, nets = np.empty((pieces, order, order)), np.empty((pieces, pieces, order, order))
    for u in range(len(ci)):
        cells._sub_nets(coef, ci[u], cj[u], maps, pieces, tmp, nets)
        np.testing.assert_allclose(nets, expected[u], rtol=1e-14, atol=1e-15 * scale)


def exact_solve(a, b):
    """``a x = b`` in rationals (Gauss-Jordan with Fractions; ``a`` square and regular)."""
    n = len(a)
    rows = [list(a[i]) + list(b[i]) for i in range(n)]
    for col in range(n):
        pivot = next(r for r in range(col, n) if rows[r][col] != 0)
        rows[col], rows[pivot] = rows[pivot], rows[col]
        rows[col] = [v / rows[col][col] for v in rows[col]]
        for r in range(n):
            if r != col and rows[r][col] != 0:
                rows[r] = [v - rows[r][col] * w for v, w in zip(rows[r], rows[col], strict=True)]
    return [row[n:] for row in rows]


def solved_maps(order, pieces):
    """The maps as they were built before: interpolation at K nodes, solved by LAPACK."""
    deg = order - 1
    sigma = (np.arange(order) + 0.5) / order
    bern = np.array([[comb(deg, q) * s**q * (1 - s) ** (deg - q) for q in range(order)]
                     for s in sigma])  # fmt: skip
    return np.array([np.linalg.solve(bern, local_basis((i + sigma) / pieces, order)).T
                     for i in range(pieces)])  # fmt: skip


@pytest.mark.parametrize("order", [3, 4])
@pytest.mark.parametrize("level", [0, 1, 3, 7])
def test_bernstein_maps_are_exact(order, level):
    pieces = 1 << level
    maps = bernstein_maps(order, pieces)
    assert maps.dtype == np.float64 and maps.flags.c_contiguous
    assert maps.shape == (pieces, order, order)
    # the local basis is a partition of unity, so on every sub-interval the Bernstein
    # coefficients of the K functions sum to one
    sums = maps.sum(axis=1)
    if order == 3:  # denominators 4 P**2: powers of two, every entry and sum exact
        assert np.all(sums == 1.0)
        assert np.all(maps * (4 * pieces**2) == np.round(maps * (4 * pieces**2)))
    else:
        np.testing.assert_allclose(sums, 1.0, rtol=0, atol=4 * np.finfo(float).eps)
    # symmetry N_j(tau) = N_{K-1-j}(1 - tau), exact because each entry is rounded once
    assert np.array_equal(maps, maps[::-1, ::-1, ::-1])
    # the end coefficients are the values at the sub-interval's ends (to the rounding
    # of local_basis)
    ends = np.arange(pieces + 1) / pieces
    np.testing.assert_allclose(maps[:, :, 0], local_basis(ends[:-1], order), rtol=0, atol=4e-16)
    np.testing.assert_allclose(maps[:, :, -1], local_basis(ends[1:], order), rtol=0, atol=4e-16)
    # the former LAPACK construction agrees to rounding
    np.testing.assert_allclose(maps, solved_maps(order, pieces), rtol=0, atol=1e-14)
    if level > 3:
        return
    # each entry is the float nearest to the rational that an exact interpolation
    # solve gives (the uniform basis with denominators 2 and 6, nodes (q + 1/2) / K)
    deg = order - 1
    basis = [[Fraction(round(v * 6), 6) for v in row] for row in UNIFORM_BASIS[order]]
    nodes = [Fraction(2 * q + 1, 2 * order) for q in range(order)]
    bern = [[comb(deg, q) * s**q * (1 - s) ** (deg - q) for q in range(order)] for s in nodes]
    for i in range(pieces):
        tau = [(i + s) / pieces for s in nodes]
        values = [[sum(basis[p][j] * t**p for p in range(order)) for j in range(order)]
                  for t in tau]  # fmt: skip
        exact = exact_solve(bern, values)  # exact[q][j]
        expected = np.array([[float(exact[q][j]) for q in range(order)] for j in range(order)])
        assert np.array_equal(maps[i], expected), i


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
    assert crossings._clear_of_zero(np.array(values), positive) == clear


@pytest.mark.parametrize("order", [3, 4])
def test_the_values_at_the_knots_are_the_splines(order):
    # the signs that seed the trace are those of f at the knots, every knot
    from abff_vtk.zeroset.compute import _at_knots

    rng = np.random.default_rng(3)
    curve = ImplicitBSpline(order, uniform_knots(0.0, 2.0, 9, order),
                            uniform_knots(-1.0, 1.0, 7, order), rng.normal(size=(7, 9)))  # fmt: skip
    k = order
    xs = curve.knots_x[k - 1 : curve.knots_x.size - k + 1]
    ys = curve.knots_y[k - 1 : curve.knots_y.size - k + 1]
    values = _at_knots(_at_knots(curve.coefficients, k).T, k).T
    X, Y = np.meshgrid(xs, ys)
    assert values.shape == X.shape
    f = curve(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    assert np.allclose(values, f, rtol=0, atol=1e-12)
