"""The built-in suite of test shapes."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import InputError, load_shape, shape_suite
from abff_vtk.points import as_contours
from abff_vtk.shapes import EXTRA_SHAPES, PAPER_SHAPES, SHAPE_NAMES

PAPER_NAMES = [
    "bigcycle", "circle", "cncv1", "cncv2", "concave", "crown1", "crown2", "fork",
    "leftcycle", "littlecycle", "rectangle", "revs", "triangle", "vase", "vers1", "xinzang",
]  # fmt: skip


def test_the_sixteen_paper_shapes_and_extras():
    assert sorted(PAPER_SHAPES) == sorted(PAPER_NAMES)
    assert len(EXTRA_SHAPES) >= 1 and not set(EXTRA_SHAPES) & set(PAPER_SHAPES)
    assert list(SHAPE_NAMES) == list(PAPER_SHAPES) + list(EXTRA_SHAPES)
    assert [s.name for s in shape_suite()] == list(PAPER_SHAPES)
    assert [s.name for s in shape_suite(["vase", "fork"])] == ["vase", "fork"]


def test_point_counts_named_in_the_paper():
    assert load_shape("leftcycle").points.shape == (54, 2)
    assert load_shape("cncv1").points.shape == (300, 2)


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_shape_is_a_clean_counter_clockwise_outline_in_the_unit_square(name, self_intersections):
    shape = load_shape(name)
    p = shape.points
    assert shape.name == name and shape.description
    assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 2 and len(p) >= 50
    assert np.all(np.isfinite(p))
    assert p.min() >= 0.0 and p.max() <= 1.0
    x, y = p.T
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
    assert len(np.unique(p, axis=0)) == len(p)  # no repeated point
    assert self_intersections(p) == 0
    # fairly even spacing along the outline (no huge gaps)
    step = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
    assert step.max() < 10 * np.median(step)
    assert not p.flags.writeable
    (clean,) = as_contours(p)  # the package's own validation accepts it unchanged
    np.testing.assert_array_equal(clean, p)


def test_self_intersection_check_works(self_intersections):
    bowtie = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    assert self_intersections(bowtie) == 1
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert self_intersections(square) == 0


@pytest.mark.parametrize("name,radius", [("bigcycle", 0.42), ("circle", 0.3), ("littlecycle", 0.15),
                                         ("leftcycle", 0.25)])  # fmt: skip
def test_circles_have_their_radius(name, radius):
    p = load_shape(name).points
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    np.testing.assert_allclose(np.hypot(*(p - centre).T), radius, rtol=0, atol=1e-3 * radius)


def test_shapes_are_deterministic():
    from abff_vtk import shapes

    again = shapes._build()
    for name in SHAPE_NAMES:
        np.testing.assert_array_equal(again[name].points, load_shape(name).points)


def test_unknown_shape():
    with pytest.raises(InputError, match="xinzang"):
        load_shape("dodecahedron")
