"""Look at a fit with PyVista: the field, its zero set, and the additional branches.

For someone who explores results visually: fit the toolkit's ``fork``
outline twice, with the plain algebraic method ("af") and with the
additional-branch-free one ("abff"), and draw one picture with three views::

    python examples/pyvista_visual.py --output results/

1. AF: the field ``f`` as a coloured image with its colour bar, the curve, its
   additional branches in red (the branches are the fit's certified report,
   drawn by :func:`abff_vtk.interop.plot_fit` into the subplot; the count from
   PyVista's own iso-lines and connectivity is shown beside it as a cross-check);
2. ABFF: the same for the additional-branch-free curve;
3. ABFF in 3-D: the field as a height map, the curve drawn on it.

It writes ``pyvista_views.png`` (and ``pyvista_abff.png`` from
:func:`abff_vtk.interop.plot_fit`, the one-call version).  Rendering is off
screen (``off_screen=True`` on the plotter; no global setting is touched).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyvista as pv

import abff_vtk
from abff_vtk.interop import (
    FIELD_CMAP,
    MAIN_COLOR,
    count_branches_vtk,
    plot_fit,
    to_image_data,
    zero_set_lines,
)


def add_fit_view(plotter: pv.Plotter, result, points, name: str) -> None:
    """Field image (with its colour bar), zero-set branches (main / additional), data points.

    :func:`abff_vtk.interop.plot_fit` draws into the plotter's active subplot; the title adds
    the count of PyVista's own iso-lines and connectivity, an independent cross-check.
    """
    branches = result.report.branches
    sampled = count_branches_vtk(result.curve, resolution=256)
    title = (
        f"{name}: {branches.count} branch(es), {branches.additional} additional (certified); "
        f"PyVista's iso-lines: {sampled}"
    )
    plot_fit(result, points, plotter=plotter, show_field=True, resolution=256, title=title)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=Path("."), help="folder for the pictures")
    parser.add_argument("--shape", default="fork", help="built-in shape name")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)

    points = abff_vtk.load_shape(args.shape).points
    af = abff_vtk.fit(points, method="af")
    abff_result = abff_vtk.fit(points, method="abff")
    abff = abff_result.curve

    plotter = pv.Plotter(off_screen=True, shape=(1, 3), window_size=(1500, 520), border=False)
    plotter.subplot(0, 0)
    add_fit_view(plotter, af, points, "AF")
    plotter.subplot(0, 1)
    add_fit_view(plotter, abff_result, points, "ABFF")

    plotter.subplot(0, 2)
    plotter.renderer.set_background("white")
    field = to_image_data(abff, 200)
    scale = 0.3 / float(np.max(np.abs(field["f"])))
    surface = field.warp_by_scalar("f", factor=scale)
    bar = {"title": "f (height)", "color": "black", "fmt": "%.2g", "unique_bar": True}
    plotter.add_mesh(surface, scalars="f", cmap=FIELD_CMAP, smooth_shading=True,
                     scalar_bar_args=bar)  # fmt: skip
    lines = zero_set_lines(abff, branches=abff_result.report.branches)
    plotter.add_mesh(lines.translate((0, 0, 0.002)), color=MAIN_COLOR, line_width=4)
    plotter.add_text("ABFF: the field f as a height map, f = 0 in blue", font_size=10,
                     color="black")  # fmt: skip
    plotter.camera_position = "iso"
    plotter.camera.elevation = -15
    plotter.screenshot(args.output / "pyvista_views.png")
    plotter.close()

    plot_fit(abff, points, branches=abff_result.report.branches, show_field=True,
             filename=args.output / "pyvista_abff.png")  # fmt: skip
    print(f"pictures in {args.output.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
