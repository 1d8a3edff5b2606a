"""How results show in a notebook: one-line reprs and HTML summaries holding the numbers (issue 16)."""

from __future__ import annotations

import base64
import re
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

import abff_vtk
from abff_vtk import ABFFOptions, fit, load_shape


class _Cells(HTMLParser):
    """The text of every table cell, and the images, of an HTML fragment (a real parser)."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[str] = []
        self.images: list[str] = []
        self._open = False

    def handle_starttag(self, tag, attrs):
        self._open = tag in ("td", "th")
        if self._open:
            self.cells.append("")
        if tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        self._open = False

    def handle_data(self, data):
        if self._open:
            self.cells[-1] += data


def cells(text: str) -> _Cells:
    parser = _Cells()
    parser.feed(text)
    return parser


@pytest.fixture(scope="module")
def result():
    return fit(load_shape("fork").points, size=17, options=ABFFOptions(strategy="fast"))


def test_reprs_are_one_short_line(result):
    for obj in (result, result.report, result.curve, result.report.branches, result.report.error):
        text = repr(obj)
        assert len(text) < 200 and "\n" not in text, text
    assert repr(result).startswith("FitResult(method='abff', order=3, size=(17, 17), G=")
    assert f"rms={result.report.error.rms:.3g}" in repr(result.report)


def test_repr_without_measures_is_short_too():
    report = fit(load_shape("cncv1").points, "dff", size=13, measure=False).report
    assert report.error is None and report.branches is None
    assert (
        repr(report)
        == f"FitReport(method='dff', order=3, size=(13, 13), seconds={report.seconds:.3g})"
    )


def test_html_summary_holds_the_numbers(result):
    report = result.report
    found = cells(result._repr_html_())
    row = dict(zip(found.cells[::2], found.cells[1::2], strict=True))
    assert row["grid (m x n)"] == "17 x 17"
    assert float(row["G (mean squared distance)"]) == pytest.approx(report.error.G, rel=5e-3)
    assert float(row["RMS distance"]) == pytest.approx(report.error.rms, rel=5e-3)
    assert row["branches"].startswith(f"{report.branches.count} (1 expected, 0 additional")
    assert row["certified"] == "True"
    assert float(row["time"].removesuffix(" s")) == pytest.approx(report.seconds, rel=5e-3)
    # the small picture: a PNG of the curve, drawn in the main colour
    (uri,) = found.images
    picture = cv2.imdecode(np.frombuffer(base64.b64decode(uri.split(",", 1)[1]), np.uint8), 1)
    assert picture.shape[2] == 3 and max(picture.shape[:2]) == 160
    blue = (picture[..., 0] > 150) & (picture[..., 2] < 100)
    assert blue.sum() > 100
    assert "certified" in cells(report._repr_html_()).cells


def test_curve_html_escapes_its_metadata():
    curve = abff_vtk.ImplicitBSpline.from_function(lambda x, y: x - 0.5, order=3, size=(5, 5))
    curve = abff_vtk.ImplicitBSpline(
        3, curve.knots_x, curve.knots_y, curve.coefficients, {"source": "<b>x</b>"}
    )
    text = curve._repr_html_()
    assert "<b>x</b>" not in text and "&lt;b&gt;" in text
    assert "5 x 5 coefficients" in cells(text).cells
    assert re.search(r"ImplicitBSpline\(order=3, shape=\(5, 5\)", repr(curve))
