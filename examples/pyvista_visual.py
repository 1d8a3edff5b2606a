"""Look at a fit with PyVista: the field, its zero set, and the additional branches.

For someone who explores results visually: fit the toolkit's ``fork``
outline twice, with the plain algebraic method ("af") and with the
additional-branch-free one ("abff"), and draw one picture with three views::

    python examples/pyvista_visual.py --output results/

1. AF: the field ``f`` as a coloured image, the curve, its additional branches
   in red (the branches are the fit's certified report, drawn with
   :func:`abff_vtk.interop.zero_set_lines`; the count from PyVista's own
   iso-lines and connectivity is shown beside it as a cross-check);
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
    ADDITIONAL_COLOR,
    FIELD_CMAP,
    MAIN_COLOR,
    count_branches_vtk,
    plot_fit,
    to_image_data,
    zero_set_lines,
)


def add_fit_view(plotter: pv.Plotter, result, points, title: str) -> None:
    """Field image, zero-set branches (main / additional) and the data points."""
    curve, branches = result.curve, result.report.branches
    field = to_image_data(curve, 256)
    bound = float(np.percentile(np.abs(field["f"]), 98))
    plotter.add_mesh(field, scalars="f", cmap=FIELD_CMAP, clim=(-bound, bound),
                     lighting=False, show_scalar_bar=False)  # fmt: skip
    lines = zero_set_lines(curve, branches=branches)  # labelled as the fit's report says
    lift = (0.0, 0.0, 0.01)
    for flag, color in ((0, MAIN_COLOR), (1, ADDITIONAL_COLOR)):
        ids = np.flatnonzero(lines["additional"] == flag)
        if ids.size:
            plotter.add_mesh(lines.extract_cells(ids).translate(lift), color=color,
                             line_width=3, render_lines_as_tubes=True)  # fmt: skip
    cloud = pv.PolyData(np.column_stack([points, np.full(len(points), 0.005)]))
    plotter.add_mesh(cloud, color="#606060", point_size=3)
    sampled = count_branches_vtk(curve, resolution=256)  # an independent cross-check
    plotter.add_text(f"{title}: {branches.count} branch(es) (PyVista: {sampled})",
                     font_size=10, color="black")  # fmt: skip
    plotter.view_xy()
    plotter.enable_parallel_projection()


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
    plotter.set_background("white")
    plotter.subplot(0, 0)
    add_fit_view(plotter, af, points, "AF")
    plotter.subplot(0, 1)
    add_fit_view(plotter, abff_result, points, "ABFF")

    plotter.subplot(0, 2)
    field = to_image_data(abff, 200)
    scale = 0.3 / float(np.max(np.abs(field["f"])))
    surface = field.warp_by_scalar("f", factor=scale)
    plotter.add_mesh(surface, scalars="f", cmap=FIELD_CMAP, show_scalar_bar=False,
                     smooth_shading=True)  # fmt: skip
    lines = zero_set_lines(abff, branches=abff_result.report.branches)
    plotter.add_mesh(lines.translate((0, 0, 0.002)), color=MAIN_COLOR, line_width=4)
    plotter.add_text("ABFF field as a height map", font_size=10, color="black")
    plotter.camera_position = "iso"
    plotter.camera.elevation = -15
    plotter.screenshot(args.output / "pyvista_views.png")
    plotter.close()

    plot_fit(abff, points, branches=abff_result.report.branches, show_field=True,
             filename=args.output / "pyvista_abff.png", title=f"{args.shape}: ABFF")  # fmt: skip
    print(f"pictures in {args.output.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
