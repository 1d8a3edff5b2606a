"""A study of coffee's worst curve: does simplifying its region more let a fixed grid follow it?

    python benchmarks/coffee_study.py [--size M N]

scikit-image's ``coffee`` (grey, the command line's extraction defaults), its
largest contour (the wood-grain region round the cup): the region is
simplified at 2 to 6 px in each mode of ``abff_vtk.extraction.simplify.MODES``
and fitted at one grid (default 58 x 78, the size the command line's search
keeps); prints the outlines left, the area, the max and RMS distance of the
fit to the outline it fitted, and its branches.  Issue 14's note: even at
6 px the max distance stays above 3 px, so the search's fit is not a missing
simplification step.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from abff_vtk import fit
from abff_vtk.errors import AbffError
from abff_vtk.extraction import extract_contours
from abff_vtk.extraction.simplify import MODES, contour_region, simplify_contour


def main(argv=None) -> int:
    import skimage.data

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=(58, 78), metavar=("M", "N"))
    args = parser.parse_args(argv)
    grey = cv2.cvtColor(np.ascontiguousarray(skimage.data.coffee()[..., ::-1]), cv2.COLOR_BGR2GRAY)
    found = extract_contours(grey, contours="all")
    largest = int(np.argmax([abs(c.area) for c in found]))
    region = contour_region(found, largest)
    print(f"coffee: {len(found)} contours; the largest, {abs(found[largest].area):.0f} px^2, "
          f"fitted at {args.size[0]} x {args.size[1]}")  # fmt: skip
    print(
        "| width (px) | mode | outlines | area (px^2) | max (px) | RMS (px) | branches (expected) |"
    )
    print("|---:|---|---:|---:|---:|---:|---|")
    for width in (2.0, 3.0, 4.0, 5.0, 6.0):
        for mode in MODES:
            pieces = simplify_contour(found, largest, width, mode=mode, region=region)
            points = [np.asarray(p.points) for p in pieces]
            area = sum(abs(float(p.area)) for p in pieces)
            try:
                result = fit(points if len(points) > 1 else points[0], size=tuple(args.size))
            except AbffError as exc:
                print(f"| {width:g} | {mode} | {len(points)} | {area:.0f} | {exc} | | |")
                continue
            error, branches = result.report.error, result.report.branches
            print(f"| {width:g} | {mode} | {len(points)} | {area:.0f} | {error.max:.3g} | "
                  f"{error.rms:.3g} | {branches.count} ({branches.expected}) |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
