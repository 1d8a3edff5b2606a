"""One zero set for every output (issue 13): report, PNG, VTP, plots and filters agree.

``fit`` certifies the branches with :mod:`abff_vtk.zeroset` and reports them in
``result.report.branches``; the picture (:func:`abff_vtk.interop.draw_fit`), the
``.vtp`` file (:func:`abff_vtk.interop.write_vtp`), :func:`plot_fit` and port 1
of :class:`~abff_vtk.interop.FitFilter` must all label every branch as that
report does.  The bug: a ring (an outline and its hole, two contours) fitted with
one curve was reported as "2 branches, 0 additional" while the ``.vtp`` file,
rebuilt from a sampled field with ``expected=1``, marked the hole additional.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import pyvista as pv
from vtkmodules.vtkIOImage import vtkPNGReader

import abff_vtk
from abff_vtk.cli import main
from abff_vtk.interop import (
    ADDITIONAL_COLOR,
    MAIN_COLOR,
    FitFilter,
    count_branches_vtk,
    plot_fit,
    sampled_zero_lines,
    write_vtp,
    zero_set_lines,
)
from abff_vtk.interop.picture import _EXTRA, _MAIN, TITLE_HEIGHT


# ----------------------------------------------------------------- helpers
def circle(radius, count=200, clockwise=False):
    t = 2 * np.pi * np.arange(count) / count
    if clockwise:
        t = -t
    return np.column_stack([radius * np.cos(t), radius * np.sin(t)])


def ring_image(path):
    """A 200 x 200 binary ring: a filled disc of radius 70 minus one of radius 35."""
    image = np.zeros((200, 200), np.uint8)
    cv2.circle(image, (100, 100), 70, 255, -1)
    cv2.circle(image, (100, 100), 35, 0, -1)
    cv2.imwrite(str(path), image)
    return path


def two_objects_image(path):
    """Two objects, one with a hole: a ring about (80, 100) and a disc about (220, 100)."""
    image = np.zeros((200, 300), np.uint8)
    cv2.circle(image, (80, 100), 60, 255, -1)
    cv2.circle(image, (80, 100), 25, 0, -1)
    cv2.circle(image, (220, 100), 45, 255, -1)
    cv2.imwrite(str(path), image)
    return path


def labels(lines):
    """``(branch_id, additional, closed)`` of every cell of a contour PolyData."""
    return [
        (int(b), int(a), int(c))
        for b, a, c in zip(lines["branch_id"], lines["additional"], lines["closed"], strict=True)
    ]


def report_labels(report):
    """The same triples from a BranchReport, in rank order (as ``contour`` writes them)."""
    order = np.argsort(report.branch_ids)
    return [
        (int(report.branch_ids[i]), int(report.is_additional[i]), int(report.closed[i]))
        for i in order
    ]


def assert_lines_are_report(lines, report):
    """Every cell is the report's component of that rank, with the report's labels."""
    assert lines.n_cells == report.count
    assert labels(lines) == report_labels(report)
    order = np.argsort(report.branch_ids)
    for cell, component in enumerate(order):
        ids = np.asarray(lines.get_cell(cell).point_ids)
        if report.closed[component]:
            assert ids[0] == ids[-1]
            ids = ids[:-1]
        np.testing.assert_array_equal(lines.points[ids, :2], report.components[component])
        assert np.all(lines.points[ids, 2] == 0)


def red_pixels(bgr):
    """Pixels of draw_fit's additional colour (anti-aliased edges included)."""
    b, g, r = (bgr[..., k].astype(int) for k in range(3))
    return (r > 150) & (g < 120) & (b < 120)


def blue_pixels(bgr):
    b, g, r = (bgr[..., k].astype(int) for k in range(3))
    return (b > 150) & (r < 100)


def centroids(lines, flip_height=None):
    """Mean vertex of each branch id (``y -> flip_height - 1 - y`` to compare frames)."""
    out = {}
    for b in np.unique(lines["branch_id"]):
        xy = lines.extract_cells(np.flatnonzero(lines["branch_id"] == b)).points[:, :2].copy()
        if flip_height is not None:
            xy[:, 1] = flip_height - 1 - xy[:, 1]
        out[int(b)] = xy.mean(axis=0)
    return out


def image_filter(path, mode):
    """vtkPNGReader -> FitFilter (``SetContours(mode)``), updated."""
    reader = vtkPNGReader()
    reader.SetFileName(str(path))
    fit_filter = FitFilter()
    fit_filter.SetInputConnection(reader.GetOutputPort())
    fit_filter.SetContours(mode)
    assert fit_filter.Update(), fit_filter.last_error
    return fit_filter, pv.wrap(fit_filter.GetOutputDataObject(1))


@pytest.fixture
def spy(monkeypatch):
    """Record what the CLI passes to draw_fit and write_vtp (and let them run)."""
    import abff_vtk.interop.picture as picture
    import abff_vtk.interop.vtk_files as vtk_files

    draw, write = picture.draw_fit, vtk_files.write_vtp
    seen = {"png": [], "vtp": [], "draw_fit": draw}

    def draw_spy(curve, points=None, **options):
        seen["png"].append((curve, points, options))
        return draw(curve, points, **options)

    def write_spy(curve, path, **options):
        seen["vtp"].append((curve, options))
        return write(curve, path, **options)

    monkeypatch.setattr(picture, "draw_fit", draw_spy)
    monkeypatch.setattr(vtk_files, "write_vtp", write_spy)
    return seen


def run_fit(capsys, *argv):
    code = main(["fit", *(str(a) for a in argv), "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    summary = json.loads(out.out)
    return summary if isinstance(summary, list) else [summary]


def check_cli_outputs(spy, summaries, vtp_names, png_names):
    """For each curve the CLI wrote: the report, the VTP and the PNG agree; return the reports."""
    draw_fit = spy["draw_fit"]  # the real one: redrawing must not record another call
    assert len(spy["png"]) == len(spy["vtp"]) == len(summaries) == len(vtp_names)
    reports = []
    for (curve, points, options), (vtp_curve, vtp_options), summary, vtp, png in zip(
        spy["png"], spy["vtp"], summaries, vtp_names, png_names, strict=True
    ):
        report = options["branches"]
        # the picture and the polylines were given the very same report
        assert isinstance(report, abff_vtk.BranchReport)
        assert vtp_options["branches"] is report and vtp_curve is curve
        assert (summary["branches"], summary["additional"]) == (report.count, report.additional)
        # the .vtp file is that report: every branch, its label, its vertices
        lines = pv.read(vtp)
        assert_lines_are_report(lines, report)
        assert int(lines["additional"].sum()) == summary["additional"]
        stored = abff_vtk.interop.curve_from_field_data(lines)
        assert np.array_equal(stored.coefficients, curve.coefficients)
        # the .png file is draw_fit of that report, pixel for pixel
        picture = cv2.imread(str(png))
        redrawn = draw_fit(curve, points, **{k: v for k, v in options.items() if k != "filename"})
        assert np.array_equal(picture, redrawn)
        # the curve below the title band (whose legend shows both colours)
        below = picture[TITLE_HEIGHT:] if options.get("title") else picture
        assert blue_pixels(below).sum() > 100
        assert red_pixels(below).any() == (report.additional > 0)
        reports.append(report)
    return reports


# ------------------------------------------------------------- (a) the ring
@pytest.fixture(scope="module")
def ring_fit():
    return abff_vtk.fit([circle(1.0), circle(0.5, clockwise=True)], size=17)


def test_ring_fit_report_and_contour_agree(ring_fit):
    report = ring_fit.report.branches
    assert (report.count, report.expected, report.additional) == (2, 2, 0)
    assert report.certified and report.closed == (True, True)
    assert sorted(report.branch_ids) == [0, 1] and not any(report.is_additional)
    lines = zero_set_lines(ring_fit.curve, branches=report)
    assert lines.n_cells == 2
    assert set(lines["branch_id"]) == {0, 1}
    assert np.all(lines["additional"] == 0) and np.all(lines["closed"] == 1)
    assert_lines_are_report(lines, report)
    # both circles are there, each once
    radii = sorted(
        float(np.mean(np.hypot(*lines.extract_cells([i]).points[:, :2].T))) for i in range(2)
    )
    assert radii == pytest.approx([0.5, 1.0], abs=0.01)
    # without the fit's report, one expected branch makes the hole additional:
    # that is why every output takes the report
    assert list(zero_set_lines(ring_fit.curve)["additional"]) == [0, 1]


def test_ring_vtp_and_plot_use_the_report(ring_fit, tmp_path):
    report = ring_fit.report.branches
    path = write_vtp(ring_fit.curve, tmp_path / "ring.vtp", branches=report)
    assert_lines_are_report(pv.read(path), report)
    points = np.concatenate([circle(1.0), circle(0.5)])
    picture = plot_fit(ring_fit.curve, points, branches=report, window_size=(240, 240),
                       legend=False)  # fmt: skip
    rgb = np.array(pv.Color(ADDITIONAL_COLOR).int_rgb)
    assert not np.all(np.abs(picture.astype(int) - rgb) <= 40, axis=-1).any()
    rgb = np.array(pv.Color(MAIN_COLOR).int_rgb)
    assert np.all(np.abs(picture.astype(int) - rgb) <= 40, axis=-1).sum() > 200


@pytest.mark.integration
def test_ring_image_cli_and_filter_agree(tmp_path, capsys, spy):
    image = ring_image(tmp_path / "ring.png")
    (summary,) = run_fit(
        capsys, image, "-o", tmp_path / "c.json", "--one-curve",
        "--vtp", tmp_path / "c.vtp", "--png", tmp_path / "c.png",
    )  # fmt: skip
    assert (summary["branches"], summary["expected"], summary["additional"]) == (2, 2, 0)
    (report,) = check_cli_outputs(spy, [summary], [tmp_path / "c.vtp"], [tmp_path / "c.png"])
    lines = pv.read(tmp_path / "c.vtp")
    assert list(lines["additional"]) == [0, 0] and list(lines["closed"]) == [1, 1]
    assert not red_pixels(cv2.imread(str(tmp_path / "c.png"))[TITLE_HEIGHT:]).any()

    # the same picture through VTK: the largest object with its hole, one curve
    fit_filter, port1 = image_filter(image, "largest")
    own = fit_filter.GetResult().report.branches
    assert_lines_are_report(port1, own)
    assert labels(port1) == labels(lines) == report_labels(report)
    # the same branches: VTK's rows run up, the CLI's pixel rows down
    vtk_centres, cli_centres = centroids(port1, flip_height=200), centroids(lines)
    for b in cli_centres:
        assert np.linalg.norm(vtk_centres[b] - cli_centres[b]) < 2.0


# ----------------------------------------------- (b) two objects, one hole
@pytest.mark.integration
def test_two_objects_one_curve_per_contour(tmp_path, capsys, spy):
    image = two_objects_image(tmp_path / "two.png")
    summaries = run_fit(
        capsys, image, "-o", tmp_path / "c.json", "--all-contours", "--size", "17",
        "--vtp", tmp_path / "c.vtp", "--png", tmp_path / "c.png",
    )  # fmt: skip
    assert len(summaries) == 3  # (--size 17: FitFilter's default for points, compared below)
    vtps = [tmp_path / f"c_{i}.vtp" for i in range(3)]
    pngs = [tmp_path / f"c_{i}.png" for i in range(3)]
    reports = check_cli_outputs(spy, summaries, vtps, pngs)
    assert all(r.count == 1 and r.additional == 0 and r.closed == (True,) for r in reports)

    # FitFilter port 1 on each contour (as vtkPolyData) gives the same curve and labels
    contours = [c.points for c in abff_vtk.contours_from_file(str(image), contours="all")]
    assert len(contours) == 3
    for points, (curve, _, _), report, vtp in zip(contours, spy["png"], reports, vtps,
                                                  strict=True):  # fmt: skip
        ids = np.r_[np.arange(len(points)), 0]
        polydata = pv.PolyData(np.column_stack([points, np.zeros(len(points))]),
                               lines=np.r_[len(ids), ids])  # fmt: skip
        fit_filter = FitFilter()
        fit_filter.SetInputData(polydata)
        assert fit_filter.Update(), fit_filter.last_error
        np.testing.assert_allclose(fit_filter.GetCurve().coefficients, curve.coefficients,
                                   rtol=0, atol=1e-12 * np.abs(curve.coefficients).max())  # fmt: skip
        port1 = pv.wrap(fit_filter.GetOutputDataObject(1))
        assert_lines_are_report(port1, fit_filter.GetResult().report.branches)
        assert labels(port1) == labels(pv.read(vtp)) == report_labels(report)


@pytest.mark.integration
def test_two_objects_with_one_curve(tmp_path, capsys, spy):
    image = two_objects_image(tmp_path / "two.png")
    (summary,) = run_fit(
        capsys, image, "-o", tmp_path / "c.json", "--all-contours", "--one-curve",
        "--vtp", tmp_path / "c.vtp", "--png", tmp_path / "c.png",
    )  # fmt: skip
    assert (summary["branches"], summary["expected"], summary["additional"]) == (3, 3, 0)
    (report,) = check_cli_outputs(spy, [summary], [tmp_path / "c.vtp"], [tmp_path / "c.png"])
    lines = pv.read(tmp_path / "c.vtp")
    assert labels(lines) == [(0, 0, 1), (1, 0, 1), (2, 0, 1)]

    fit_filter, port1 = image_filter(image, "all")  # every object with its holes, one curve
    assert_lines_are_report(port1, fit_filter.GetResult().report.branches)
    assert labels(port1) == labels(lines) == report_labels(report)
    vtk_centres, cli_centres = centroids(port1, flip_height=200), centroids(lines)
    for b in cli_centres:
        assert np.linalg.norm(vtk_centres[b] - cli_centres[b]) < 2.0


@pytest.mark.integration
def test_additional_branches_agree_everywhere(tmp_path, capsys, spy):
    """A plain algebraic fit with additional branches: red in the PNG, flagged in the VTP."""
    points_file = tmp_path / "fork.csv"
    assert main(["shape", "fork", "-o", str(points_file)]) == 0
    capsys.readouterr()
    (summary,) = run_fit(
        capsys, points_file, "-o", tmp_path / "c.json", "--method", "af",
        "--vtp", tmp_path / "c.vtp", "--png", tmp_path / "c.png",
    )  # fmt: skip
    assert summary["additional"] >= 1
    (report,) = check_cli_outputs(spy, [summary], [tmp_path / "c.vtp"], [tmp_path / "c.png"])
    # the polydata stand-in for FitFilter: the same points, the same fit and labels
    points = abff_vtk.load_points(points_file)
    fit_filter = FitFilter()
    fit_filter.SetMethod("af")
    fit_filter.SetInputData(pv.PolyData(np.column_stack([points, np.zeros(len(points))])))
    assert fit_filter.Update(), fit_filter.last_error
    port1 = pv.wrap(fit_filter.GetOutputDataObject(1))
    assert labels(port1) == report_labels(report) == labels(pv.read(tmp_path / "c.vtp"))


def test_draw_fit_colours_follow_the_report(ring_fit):
    from abff_vtk.interop import draw_fit

    report = ring_fit.report.branches
    picture = draw_fit(ring_fit.curve, branches=report, size=300)
    assert not red_pixels(picture).any() and blue_pixels(picture).sum() > 100
    assert _MAIN == (191, 95, 31) and _EXTRA[2] > 200  # the colours red_pixels looks for
    # the same zero set labelled with one expected branch: the hole turns red
    one = abff_vtk.branch_report(ring_fit.curve, expected=1)
    assert red_pixels(draw_fit(ring_fit.curve, branches=one, size=300)).sum() > 100


# ------------------------------------------- (c) the sampled cross-check
def _curves(ovals, ring):
    two_circles = abff_vtk.ImplicitBSpline.from_function(
        lambda x, y: ((x - 0.3) ** 2 + y**2 - 0.04) * ((x + 0.3) ** 2 + y**2 - 0.04),
        order=4, size=(20, 20), domain=(-1, 1, -1, 1),
    )  # fmt: skip
    three_lines = abff_vtk.ImplicitBSpline.from_function(
        lambda x, y: (y - 0.2) * (y - 0.5) * (y - 0.8), order=4, size=(8, 8)
    )
    return {
        "one oval": ovals(0),
        "two ovals": ovals(1),
        "three ovals": ovals(2),
        "two circles": two_circles,
        "three open lines": three_lines,
        "ring fit": ring,
    }


def test_sampled_and_certified_contours_agree(ovals, ring_fit):
    for name, curve in _curves(ovals, ring_fit.curve).items():
        certified = zero_set_lines(curve)
        sampled = sampled_zero_lines(curve, resolution=256)
        n_sampled = len(np.unique(sampled["branch_id"]))
        assert certified.n_cells == n_sampled == count_branches_vtk(curve, resolution=256), name
        closed = {int(b): int(c) for b, c in zip(sampled["branch_id"], sampled["closed"],
                                                  strict=True)}  # fmt: skip
        assert sorted(certified["closed"]) == sorted(closed.values()), name
        # the same places: every sampled vertex is near a certified one
        from scipy.spatial import cKDTree

        d, _ = cKDTree(certified.points[:, :2]).query(sampled.points[:, :2])
        assert np.max(d) < 0.05, name
