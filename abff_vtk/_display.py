"""How results show in a notebook: one-line ``repr`` pieces and small HTML tables.

The results (:class:`~abff_vtk.FitResult`, :class:`~abff_vtk.FitReport`,
:class:`~abff_vtk.ImplicitBSpline`, :class:`~abff_vtk.BranchReport`,
:class:`~abff_vtk.GeometricError`) hold arrays of thousands of numbers; their
``repr`` is one line of what a reader looks at first (grid, error, branches,
time) and their ``_repr_html_`` a small table of it, which Jupyter shows.
Every text put into the HTML is escaped.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Mapping
from typing import Any

__all__: list[str] = []


def number(value: float | None) -> str:
    """``value`` with 3 significant digits (``"n/a"`` for None)."""
    return "n/a" if value is None else f"{value:.3g}"


def seconds(timings: Mapping[str, float]) -> float:
    """The total of a report's timings (seconds per stage)."""
    return float(sum(timings.values()))


def table(title: str, rows: Iterable[tuple[str, Any]], *, picture: str | None = None) -> str:
    """An HTML table with a caption; ``picture``: a PNG data URI shown beside it."""
    cells = "".join(
        f"<tr><th style='text-align:left;padding-right:1em'>{html.escape(str(key))}</th>"
        f"<td style='text-align:left'>{html.escape(str(value))}</td></tr>"
        for key, value in rows
    )
    body = (
        f"<table><caption style='text-align:left;font-weight:bold'>{html.escape(title)}"
        f"</caption>{cells}</table>"
    )
    if picture is None:
        return f"<div>{body}</div>"
    image = f"<img src='{picture}' alt='the fitted curve' style='margin-left:1em'/>"
    return f"<div style='display:flex;align-items:flex-start'>{body}{image}</div>"


def png_data_uri(bgr) -> str:
    """A BGR picture as a ``data:image/png;base64,...`` URI (OpenCV encodes it)."""
    import cv2

    ok, data = cv2.imencode(".png", bgr)
    if not ok:  # pragma: no cover - OpenCV always encodes an 8-bit BGR array as PNG
        raise ValueError("cannot encode the picture as PNG")
    return "data:image/png;base64," + base64.b64encode(data.tobytes()).decode("ascii")


def branch_text(branches) -> str:
    """``"1 (1 expected, 0 additional, certified)"``, or ``"n/a"``."""
    if branches is None:
        return "n/a"
    state = "certified" if branches.certified else "sampled"
    return (
        f"{branches.count} ({branches.expected} expected, {branches.additional} additional, "
        f"{state})"
    )
