"""Fit a curve to the outline of an object in a picture.

For someone with images: read a picture, extract the object's sub-pixel
outline, fit an additional-branch-free algebraic B-spline curve to it, and
write the results for ParaView and a picture to look at::

    python examples/fit_image_contour.py --image my_picture.png --output results/

Without ``--image`` the script draws a demonstration picture (a grey,
anti-aliased fork) and uses that.  It writes, in the output folder:

``curve.json``
    The fitted curve (``ImplicitBSpline.load`` reads it back).
``field.vti``, ``curve.vtp``
    The field ``f`` and the curve's branches, for ParaView.
``fit_abff.png``, ``fit_af.png``
    The outline points and the fitted curves; the plain algebraic fit ("af")
    for comparison, with its additional branches in red.

Coordinates are pixels (``x`` = column, ``y`` = row, pointing down), and the
pictures are drawn the same way up as the image.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

import abff_vtk
from abff_vtk.extraction import extract_contours
from abff_vtk.interop import plot_fit, write_vti, write_vtp
from abff_vtk.io import read_image


def demo_picture(path: Path, size: int = 240) -> Path:
    """Draw a grey anti-aliased fork (the toolkit's ``fork`` shape) and save it."""
    outline = abff_vtk.load_shape("fork").points
    # unit square, y up -> pixels, y down, with a margin
    pixels = np.column_stack([outline[:, 0], 1.0 - outline[:, 1]]) * (0.8 * size) + 0.1 * size
    picture = np.full((size, size), 30, dtype=np.uint8)
    cv2.fillPoly(picture, [np.round(pixels * 16).astype(np.int32)], 220, cv2.LINE_AA, shift=4)
    picture = cv2.GaussianBlur(picture, (0, 0), 1.0)
    cv2.imwrite(str(path), picture)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", type=Path, help="picture to read (default: a demo picture)")
    parser.add_argument("--output", type=Path, default=Path("."), help="folder for the results")
    parser.add_argument("--level", type=float, help="grey level of the outline (default: Otsu)")
    parser.add_argument("--size", type=int, default=17, help="coefficients per axis")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)

    image_path = args.image or demo_picture(args.output / "demo_input.png")
    picture = read_image(image_path)
    contours = extract_contours(picture, level=args.level, source=str(image_path))
    points = contours[0].points
    print(f"{image_path}: outline of {len(points)} points")

    result = abff_vtk.fit(points, method="abff", size=(args.size, args.size))
    curve = result.curve
    curve.save(args.output / "curve.json")
    write_vti(curve, args.output / "field.vti", resolution=256)
    # the fit's own branch report labels the polylines and the pictures
    write_vtp(curve, args.output / "curve.vtp", branches=result.report.branches)
    plot_fit(
        curve, points, branches=result.report.branches,
        filename=args.output / "fit_abff.png", y_down=True,
        title=f"ABFF fit, max error {result.report.error.max:.3g} px",
    )  # fmt: skip

    plain = abff_vtk.fit(points, method="af", size=(args.size, args.size))
    branches = plain.report.branches
    plot_fit(
        plain.curve, points, branches=branches, filename=args.output / "fit_af.png", y_down=True,
        title=f"plain algebraic fit: {branches.additional} additional branch(es)",
    )  # fmt: skip
    abff_branches = result.report.branches
    print(f"ABFF: {abff_branches.count} branch(es); AF: {branches.count} branch(es)")
    print(f"results in {args.output.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
