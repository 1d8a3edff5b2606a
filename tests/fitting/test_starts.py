"""Where calibration starts: the distance field, an algebraic fit, or the better of both."""

import numpy as np
import pytest

from abff_vtk import ABFFOptions, AFOptions, fit
from abff_vtk.errors import InputError
from abff_vtk.fitting.layout import GridLayout
from abff_vtk.fitting.sizing import distance_start
from abff_vtk.fitting.starts import algebraic_start, starts_of
from abff_vtk.shapes import _polygon, load_shape

#: a crown whose outermost spike has its tip at the top right corner of its bounding box
CORNER_CROWN = _polygon(
    [
        (0.1, 0.2), (0.8, 0.2), (0.8, 0.6), (0.9, 0.9), (0.7, 0.62), (0.6, 0.8),
        (0.5, 0.62), (0.4, 0.8), (0.3, 0.62), (0.2, 0.8), (0.1, 0.62),
    ],
    260,
)  # fmt: skip


def _g(points, start, order=3):
    result = fit(points, order=order, size=17, options=ABFFOptions(start=start))
    assert result.report.branches.additional == 0 and result.report.branches.certified
    return result


def test_the_corner_tip_is_reached_from_the_algebraic_start():
    # the distance field cuts the tip at the box corner and the sign rule holds the
    # curve out of it: the distance start alone loses to AF; the default does not
    af = fit(CORNER_CROWN, "af", size=17, options=AFOptions(omega2=1e-6)).report.error
    distance = _g(CORNER_CROWN, "distance")
    best = _g(CORNER_CROWN, "best")
    assert distance.report.error.G > af.G
    assert best.report.error.G < 0.5 * af.G
    assert best.report.error.max < 0.5 * distance.report.error.max
    assert best.report.start.startswith("algebraic fit")
    assert distance.report.start == "distance-field fit"


@pytest.mark.parametrize("name", ["triangle", "fork", "vase", "crown2"])
@pytest.mark.parametrize("order", [3, 4])
def test_best_finishes_the_leading_start(name, order):
    points = load_shape(name).points
    best = _g(points, "best", order).report
    one = {r.start: r for r in (_g(points, s, order).report for s in ("distance", "algebraic"))}
    # the race finishes one start's calibration exactly as that start alone would
    assert best.start in one
    assert best.error.G == pytest.approx(one[best.start].error.G, rel=1e-9)
    assert len(best.rounds) == len(one[best.start].rounds)
    af = fit(points, "af", order=order, size=17, options=AFOptions(omega2=1e-6)).report.error
    assert best.error.G <= af.G


def test_race_leader_is_the_closer_after_its_cycles():
    from abff_vtk.fitting.fixed import RACE_CYCLES

    points = load_shape("vase").points
    runs = {s: _g(points, s, 3).report for s in ("distance", "algebraic")}
    best = _g(points, "best", 3).report

    def lead(report):
        head = report.rounds[: 3 * RACE_CYCLES]
        return min(r.distance_error for r in head if not r.reverted)

    assert best.start == min(runs.values(), key=lead).start


def test_starts_of_each_choice():
    points = load_shape("vase").points
    local = [points - 0.5]
    distance = distance_start(local, 3, (17, 17), 0.1)
    assert starts_of("distance", local, distance) == (distance,)
    both = starts_of("best", local, distance)
    assert both[0] is distance and both[1].name.startswith("algebraic fit")
    (algebraic,) = starts_of("algebraic", local, distance)
    assert algebraic.zeros.count == 1 and algebraic.zeros.certified
    assert algebraic.layout == distance.layout


def test_no_algebraic_start_on_fine_grids():
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    circle = [0.4 * np.c_[np.cos(t), np.sin(t)]]
    layout = GridLayout.around(circle, order=3, size=(65, 66), margin=0.1)
    assert algebraic_start(circle, layout, expected=1) is None
    layout = GridLayout.around(circle, order=3, size=(65, 65), margin=0.1)
    assert algebraic_start(circle, layout, expected=1) is not None


def test_an_algebraic_start_keeps_the_expected_topology_or_is_none():
    # two nested contours (a ring): the start must have both components, certified
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    ring = [0.4 * np.c_[np.cos(t), np.sin(t)], 0.2 * np.c_[np.cos(-t), np.sin(-t)]]
    layout = GridLayout.around(ring, order=3, size=(17, 17), margin=0.1)
    start = algebraic_start(ring, layout, expected=2)
    assert start is not None and start.zeros.count == 2 and start.zeros.certified
    assert not start.coefficients.flags.writeable
    result = fit(ring, size=17)
    assert result.report.branches.count == 2 and result.report.branches.additional == 0


def test_a_bad_start_is_refused():
    with pytest.raises(InputError, match="start must be one of 'best', 'distance', 'algebraic'"):
        ABFFOptions(start="af")
    with pytest.raises(InputError, match="start must be one of"):
        ABFFOptions(start=None)


def test_algebraic_start_only_when_something_held_the_distance_start():
    # a circle: no step of the distance start's race is held back, so no second start
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.c_[np.cos(t), np.sin(t)]
    smooth = fit(circle, size=17).report
    assert "algebraic_start" not in smooth.timings
    assert smooth.start == "distance-field fit"
    assert sum(r.modified + r.discarded for r in smooth.rounds) == 0
    # the corner crown: the sign rule holds the distance start out of the tip
    held = fit(CORNER_CROWN, size=17).report
    assert "algebraic_start" in held.timings
    assert held.start.startswith("algebraic fit")


def test_many_points_calibrate_on_a_thinned_set_and_measure_on_all():
    from abff_vtk.fitting.fixed import THIN_ABOVE

    t = np.linspace(0, 2 * np.pi, 3 * THIN_ABOVE, endpoint=False)
    r = 1 + 0.3 * np.cos(3 * t)
    points = np.c_[r * np.cos(t), r * np.sin(t)]
    many = fit(points, size=33).report
    assert many.calibration_points < len(points) // 4
    assert len(many.error.distances) == len(points)  # G is of all points
    assert many.branches.additional == 0 and many.branches.certified
    # as close as calibrating on a tenth of the points (below the threshold: all of them)
    tenth = fit(points[::10], size=33).report
    assert tenth.calibration_points == len(points[::10])
    assert many.error.rms < 2 * tenth.error.rms + 1e-9


def test_thinned_keeps_one_point_per_cell_in_order():
    from abff_vtk.points import thinned

    rng = np.random.default_rng(3)
    points = rng.random((5000, 2))
    few = thinned(points, 0.1)
    assert len(few) == 100  # every cell of a 10 x 10 grid is visited
    index = [int(np.flatnonzero((points == p).all(axis=1))[0]) for p in few]
    assert index == sorted(index)
    cells = np.floor(few / 0.1).astype(int)
    assert len({tuple(c) for c in cells}) == len(few)
