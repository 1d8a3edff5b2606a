"""Dense points on the curve along zero-set components (what pictures and benchmarks draw)."""

import numpy as np

from abff_vtk import ImplicitBSpline, fit, load_shape, zero_set
from abff_vtk.zeroset import refine_polyline


def _distance_to_curve(curve, points):
    value = curve.evaluate(points)
    gradient = curve.gradient(points)
    return np.abs(value) / np.hypot(gradient[:, 0], gradient[:, 1])


def _chord_midpoints(loop):
    return (loop + np.roll(loop, -1, axis=0)) / 2


def test_refined_points_lie_on_the_curve_where_the_chords_do_not():
    points = load_shape("cncv1").points
    curve = fit(points, size=9).curve
    (loop,) = zero_set(curve).components
    spacing = 0.002
    dense = refine_polyline(curve, loop, True, spacing)
    assert np.max(_distance_to_curve(curve, dense)) < 1e-10
    # the chords' midpoints are off the curve by much more
    assert np.max(_distance_to_curve(curve, _chord_midpoints(loop))) > 1e-5
    # dense and in order: neighbours about one spacing apart, never a jump
    gaps = np.hypot(*np.diff(np.vstack([dense, dense[:1]]), axis=0).T)
    assert np.max(gaps) < 3 * spacing
    assert len(dense) > len(loop)
    # samples much closer together than the chords are far from the curve still reach it
    sag = np.max(_distance_to_curve(curve, _chord_midpoints(loop)))
    fine = refine_polyline(curve, loop, True, sag / 10)
    assert np.max(_distance_to_curve(curve, fine)) < 1e-10


def test_open_branches_stay_open_and_near_branches_do_not_jump():
    # two parallel lines 0.02 apart, crossing the whole domain
    curve = ImplicitBSpline.from_function(
        lambda x, y: (y - 0.49) * (y - 0.51), order=3, size=(9, 9)
    )
    zeros = zero_set(curve)
    assert zeros.count == 2 and not any(zeros.closed)
    for comp in zeros.components:
        dense = refine_polyline(curve, comp, False, 0.01)
        level = np.median(comp[:, 1])
        assert np.allclose(dense[:, 1], level, atol=1e-6)  # each stays on its own line
        assert np.isclose(dense[0, 0], comp[0, 0]) and np.isclose(dense[-1, 0], comp[-1, 0])
