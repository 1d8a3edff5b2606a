"""field_quality: is f a signed distance near the outline? (and the exact signed distance)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from abff_vtk import ImplicitBSpline, InputError, fit
from abff_vtk.field_quality import BAND_FRACTIONS, field_quality, signed_distance


def circle(count=200, radius=0.3, centre=(0.5, 0.5), clockwise=False):
    t = 2 * np.pi * np.arange(count) / count
    if clockwise:
        t = -t
    return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]


def brute_signed_distance(q, polygon):
    """Distance to every segment (numpy, all pairs) and matplotlib's inside test."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("qsi,si->qs", q[:, None] - a[None], d) / np.sum(d * d, axis=1), 0, 1)
    foot = a[None] + t[..., None] * d[None]
    dist = np.min(np.hypot(*(q[:, None] - foot).transpose(2, 0, 1)), axis=1)
    return np.where(Path(polygon).contains_points(q), -dist, dist)


@pytest.mark.parametrize("order", [3, 4])
def test_a_distance_field_fit_of_a_circle_is_a_signed_distance(order):
    pts = circle()
    quality = field_quality(fit(pts, "dff", order=order, size=17).curve, pts, band=0.05)
    assert quality.gradient_max < 0.01
    assert quality.relative_max < 0.01
    assert len(quality.gradient_deviation) == 200 and len(quality.relative_error) == 1600


def test_a_curve_ten_times_too_steep_fails_by_a_factor_nine():
    pts = circle()
    curve = fit(pts, "dff", size=17).curve
    steep = curve.with_coefficients(10 * curve.coefficients)
    quality = field_quality(steep, pts, band=0.05)
    assert quality.gradient_median == pytest.approx(9.0, abs=0.05)
    assert quality.relative_median == pytest.approx(9.0, abs=0.05)
    assert quality.gradient_p90 <= quality.gradient_max and quality.relative_max > 8.9


def test_band_samples_their_offsets_and_signs():
    pts = circle(count=400, clockwise=True)  # the normals point out whatever the direction
    f = ImplicitBSpline.from_function(lambda x, y: np.hypot(x - 0.5, y - 0.5) - 0.3, order=4,
                                      size=(33, 33), domain=(0, 1, 0, 1))  # fmt: skip
    quality = field_quality(f, pts, band=0.04)
    assert np.allclose(quality.offsets[:8], 0.04 * np.array(BAND_FRACTIONS))
    radius = np.hypot(*(quality.samples - 0.5).T)
    assert np.allclose(radius - 0.3, quality.offsets, atol=1e-12)
    # the true distance is to the polyline (chords): within the sagitta of the circle's
    assert np.allclose(quality.distance, quality.offsets, atol=0.3 * (np.pi / 400) ** 2)
    assert quality.relative_p90 < 0.01


def test_a_hole_gets_normals_into_it():
    outer, hole = circle(radius=0.4), circle(radius=0.15, clockwise=True)
    f = ImplicitBSpline.from_function(
        lambda x, y: 0.125 - np.abs(np.hypot(x - 0.5, y - 0.5) - 0.275), order=4,
        size=(33, 33), domain=(0, 1, 0, 1),
    )  # fmt: skip
    quality = field_quality(f, [outer, hole], band=0.05)
    assert np.all(np.sign(quality.distance) == np.sign(quality.offsets))
    assert np.allclose(np.abs(quality.distance), np.abs(quality.offsets), atol=1e-3)


def test_signed_distance_matches_brute_force(rng):
    angle = np.sort(rng.uniform(0, 2 * np.pi, 30))
    polygon = 0.5 + rng.uniform(0.1, 0.4, 30)[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    queries = rng.uniform(0, 1, (500, 2))
    assert np.allclose(signed_distance(queries, [polygon]), brute_signed_distance(queries, polygon))


def test_result_is_frozen_and_read_only_with_a_one_line_repr():
    pts = circle()
    quality = field_quality(fit(pts, "dff", size=17).curve, pts, band=0.05)
    for name in ("gradient_deviation", "samples", "offsets", "distance", "values",
                 "relative_error"):  # fmt: skip
        with pytest.raises(ValueError):
            getattr(quality, name)[0] = 1.0
    with pytest.raises(AttributeError):
        quality.band = 1.0
    text = repr(quality)
    assert "\n" not in text and text.startswith("FieldQuality(band=0.05") and "p90" in text
    assert set(quality.summary()) == {"gradient_median", "gradient_p90", "gradient_max",
                                      "relative_median", "relative_p90", "relative_max"}  # fmt: skip


@pytest.fixture(scope="module")
def curve():
    return fit(circle(), "dff", size=9).curve


@pytest.mark.parametrize("band", [0.0, -0.1, float("nan"), float("inf"), "0.1", None, True])
def test_a_bad_band_is_refused_by_name(curve, band):
    with pytest.raises(InputError, match="band"):
        field_quality(curve, circle(), band=band)


@pytest.mark.parametrize(
    "contours",
    [np.zeros((10, 3)), np.array([[0.0, 0.0], [np.nan, 1.0], [1.0, 1.0]]), [[0.0, 0.0]], "abc"],
)
def test_bad_contours_are_refused_by_name(curve, contours):
    with pytest.raises(InputError, match="contours"):
        field_quality(curve, contours, band=0.05)


def test_a_curve_that_is_not_a_spline_is_refused(curve):
    with pytest.raises(InputError, match="curve"):
        field_quality(curve.coefficients, circle(), band=0.05)
