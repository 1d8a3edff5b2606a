"""The seeded random outlines of abff_vtk.random_shapes and the rotated crowns."""

from __future__ import annotations

import numpy as np
import pytest

from abff_vtk import InputError, fit, load_shape
from abff_vtk.points import as_contours
from abff_vtk.random_shapes import (
    CROWN_ANGLES,
    KINDS,
    MIN_WIDTH,
    corner_tip,
    crown_rotations,
    random_shapes,
    rotated_shape,
)


@pytest.fixture(scope="module")
def suite():
    return random_shapes()


@pytest.fixture(scope="module")
def crowns():
    return crown_rotations()


def test_same_seed_same_arrays_and_another_seed_other_arrays(suite):
    again = random_shapes(seed=2027)
    assert list(again) == list(suite)
    for name, shape in suite.items():
        assert np.array_equal(shape.points, again[name].points)
    other = random_shapes(seed=2028, per_kind=2)
    assert all(not np.array_equal(other[n].points, suite[n].points) for n in other)


def test_first_shapes_do_not_depend_on_how_many_are_asked_for(suite):
    few = random_shapes(per_kind=2, kinds=("polygon", "noisy"))
    assert list(few) == ["polygon00", "polygon01", "noisy00", "noisy01"]
    for name, shape in few.items():
        assert np.array_equal(shape.points, suite[name].points)


def test_kinds_and_counts(suite):
    assert len(KINDS) >= 5 and len(suite) == 12 * len(KINDS) >= 60
    for kind in KINDS:
        names = [n for n, s in suite.items() if s.kind == kind]
        assert names == [f"{kind}{i:02d}" for i in range(12)]
    assert {"smooth_star", "spiky_star", "corner_spike", "polygon", "thin", "noisy"} <= set(KINDS)


def test_every_outline_is_a_clean_ccw_outline_in_the_unit_square(suite, crowns):
    for shape in list(suite.values()) + list(crowns.values()):
        p = shape.points
        assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 2
        assert not p.flags.writeable
        assert p.min() >= 0.1 - 1e-12 and p.max() <= 0.9 + 1e-12, shape.name
        assert np.max(np.ptp(p, axis=0)) == pytest.approx(0.8)
        x, y = p[:, 0], p[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0, shape.name
    assert all(s.points.shape == (300, 2) for s in suite.values())


def test_points_are_evenly_spaced_by_arc_length(suite):
    for shape in suite.values():
        step = np.hypot(*(np.roll(shape.points, -1, axis=0) - shape.points).T)
        median = np.median(step)
        assert step.max() < 3.0 * median and step.min() > 0.2 * median, shape.name


def test_every_outline_is_simple_wide_enough_and_accepted_by_fit(suite, crowns, self_intersections):
    for shape in list(suite.values()) + list(crowns.values()):
        assert self_intersections(shape.points) == 0, shape.name
        as_contours(shape.points, check_outline=True)
        result = fit(shape.points, "dff", size=9, measure=False)
        assert result.curve.order == 3
    assert all(s.width >= MIN_WIDTH for s in suite.values())


def extreme_in_both(p: np.ndarray) -> bool:
    """Some point is the largest or smallest in x and, the same point, in y."""
    x, y = p[:, 0], p[:, 1]
    ix = {int(np.argmax(x)), int(np.argmin(x))} | set(
        np.flatnonzero((x == x.max()) | (x == x.min()))
    )
    iy = set(np.flatnonzero((y == y.max()) | (y == y.min())))
    return bool(ix & iy)


def test_corner_spikes_have_their_tip_at_a_corner_of_the_box(suite):
    spikes = [s for s in suite.values() if s.kind == "corner_spike"]
    assert len(spikes) == 12
    corners = set()
    for shape in spikes:
        p = shape.points
        assert extreme_in_both(p), shape.name
        tip = corner_tip(p)
        assert tip is not None
        corners.add((p[tip, 0] == p[:, 0].max(), p[tip, 1] == p[:, 1].max()))
        assert sharp_at(p, tip), shape.name
    assert len(corners) >= 3  # the tips are not all in one corner


def sharp_at(p: np.ndarray, i: int) -> bool:
    """The outline turns by more than 90 degrees at point ``i`` (neighbours three points away)."""
    u, v = p[i - 3] - p[i], p[(i + 3) % len(p)] - p[i]
    return bool(np.dot(u, v) > 0.0)


def test_spiky_stars_have_a_sharp_tip_alone_at_an_extreme(suite):
    for shape in (s for s in suite.values() if s.kind == "spiky_star"):
        p = shape.points
        tips = [
            int(np.argmax(v))
            for v in (p[:, 0], -p[:, 0], p[:, 1], -p[:, 1])
            if np.sum(v == v.max()) == 1
        ]
        assert any(sharp_at(p, i) for i in tips), shape.name


def test_rotations_by_quarter_turns_are_exact_and_keep_the_shape():
    crown = load_shape("crown1").points
    assert np.allclose(rotated_shape(crown, 0.0), crown, atol=1e-12)
    turned = rotated_shape(crown, 90)
    assert corner_tip(turned) is not None
    # a rotation and a uniform scaling: pairwise distances keep their ratios
    d0 = np.hypot(*(crown[:, None] - crown[None]).transpose(2, 0, 1))
    for angle in (90, 37.5):
        p = rotated_shape(crown, angle)
        d1 = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
        ratio = d1[d0 > 0] / d0[d0 > 0]
        assert np.ptp(ratio) < 1e-9 * ratio.mean()


def test_crown_rotations(crowns):
    assert list(crowns) == [f"crown1_rot{a:03.0f}" for a in CROWN_ANGLES]
    assert all(s.kind == "crown_rotation" for s in crowns.values())
    assert all(corner_tip(crowns[f"crown1_rot{a:03d}"].points) is not None for a in (90, 180, 270))


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(seed=-1), "seed"),
        (dict(seed=1.5), "seed"),
        (dict(per_kind=0), "per_kind"),
        (dict(points=10), "points"),
        (dict(kinds=("spiral",)), "kinds"),
        (dict(kinds="thin"), "kinds"),
    ],
)
def test_bad_arguments_are_refused(kwargs, word):
    with pytest.raises(InputError, match=word):
        random_shapes(**kwargs)


def test_rotated_shape_refuses_bad_input():
    with pytest.raises(InputError, match="angle"):
        rotated_shape(load_shape("crown1").points, float("nan"))
    with pytest.raises(InputError):
        rotated_shape(np.zeros((5, 3)), 10.0)


def test_noise_is_the_rms_offset_of_noisy_outlines_only(suite):
    # a noisy outline is a smooth star moved along its normals by the noise: its points
    # zig-zag about their neighbours' mean by about the noise (a smooth one by far less)
    for shape in suite.values():
        pts = shape.points
        wiggle = pts - 0.5 * (np.roll(pts, 1, axis=0) + np.roll(pts, -1, axis=0))
        rms = float(np.sqrt(np.mean(np.sum(wiggle**2, axis=1))))
        if shape.kind == "noisy":
            # 0.1 % to 0.5 % of the box's larger side (0.8), as drawn
            assert 0.0005 < shape.noise < 0.006
            # second differences of independent offsets: sqrt(1.5) times their RMS
            assert 0.6 * shape.noise < rms < 2.0 * shape.noise
        else:
            assert shape.noise == 0.0
