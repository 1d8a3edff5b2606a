"""The ``abff-vtk`` command line: argument parsing only; the work is done by the API.

Exit status: 0 success; 1 an error (bad input, unreadable file, failed fit);
3 with ``--strict`` when a fitted curve has additional branches (or misses one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

import numpy as np

from . import __version__
from .errors import AbffError

__all__ = ["main", "build_parser"]

POINT_SUFFIXES = (".csv", ".txt", ".xy", ".dat", ".npy")
EXIT_ERROR = 1
EXIT_BRANCHES = 3


def _add_fit_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("fitting")
    group.add_argument("--method", choices=("abff", "af", "dff"), default="abff")
    group.add_argument("--order", type=int, choices=(3, 4), default=3, help="B-spline order K")
    group.add_argument(
        "--size", default="17", help="coefficient grid: N, MxN (rows y x columns x) or 'auto'"
    )
    group.add_argument(
        "--tolerance", type=float, default=None,
        help="with --size auto: target RMS distance in input units",
    )  # fmt: skip
    group.add_argument("--max-size", type=int, default=65, help="with --size auto: largest m or n")
    group.add_argument(
        "--strategy",
        default=None,
        help="ABFF strategy: geometric (default), sweeps, fast, local or paper",
    )
    group.add_argument("--omega1", type=float, default=1e-4, help="AF normal-term weight")
    group.add_argument("--omega2", type=float, default=1e-6, help="AF thin-plate weight")
    group.add_argument("--seed", type=int, default=0, help="seed of random choices")
    group.add_argument(
        "--strict", action="store_true",
        help=f"exit with status {EXIT_BRANCHES} when a curve has additional branches",
    )  # fmt: skip


def fit_keywords(args: argparse.Namespace) -> dict:
    """Keyword arguments of :func:`abff_vtk.fit` from parsed fit options."""
    return dict(
        method=args.method, order=args.order, size=args.size, strategy=args.strategy,
        omega1=args.omega1, omega2=args.omega2, seed=args.seed, tolerance=args.tolerance,
        max_size=args.max_size,
    )  # fmt: skip


def _is_points_file(path: str) -> bool:
    return path.lower().endswith(POINT_SUFFIXES)


def _load_contours(path: str, args) -> tuple[list[np.ndarray], dict]:
    """Contours and curve metadata from a points file or an image/volume."""
    from .points import load_points

    if _is_points_file(path):
        return [load_points(path)], {}
    from .extract import contours_from_file, extraction_options

    result = contours_from_file(path, **extraction_options(args))
    for item in result.skipped:
        print(f"skipped a contour of {path}: {item.reason}", file=sys.stderr)
    return [c.points for c in result], result.metadata()


def _summary(label: str, npts: int, report) -> dict:
    b = report.branches
    e = report.error
    return {
        "contour": label,
        "points": npts,
        "G": e.G if e else None,
        "rms": e.rms if e else None,
        "max": e.max if e else None,
        "branches": b.count if b else None,
        "expected": b.expected if b else None,
        "additional": b.additional if b else None,
        "certified": b.certified if b else None,
        "size": list(report.size),
        "notes": list(report.notes),
    }


def _print_summary(s: dict) -> None:
    cert = "certified" if s["certified"] else "sampled"
    g = "n/a" if s["G"] is None else f"{s['G']:.6g}"
    rms = "n/a" if s["rms"] is None else f"{s['rms']:.6g}"
    print(
        f"{s['contour']}: {s['points']} points, G={g}, RMS={rms}, branches={s['branches']} "
        f"(expected {s['expected']}, additional {s['additional']}, {cert}), "
        f"grid {s['size'][0]}x{s['size'][1]}"
    )
    for note in s["notes"]:
        print(f"  note: {note}")


def _output_names(out: str, count: int) -> list[str]:
    if count == 1:
        return [out]
    stem, ext = os.path.splitext(out)
    return [f"{stem}_{i}{ext or '.json'}" for i in range(count)]


def _cmd_fit(args) -> int:
    from .fitting import fit

    contours, metadata = _load_contours(args.input, args)
    groups = [contours] if (args.one_curve or len(contours) == 1) else [[c] for c in contours]
    names = _output_names(args.output, len(groups))
    strict_failed = False
    summaries = []
    for i, (group, name) in enumerate(zip(groups, names, strict=True)):
        label = "curve" if len(groups) == 1 else f"contour {i}"
        result = fit(group if len(group) > 1 else group[0], metadata=metadata, **fit_keywords(args))
        result.curve.save(name)
        points = np.concatenate(group)
        s = _summary(label, len(points), result.report)
        s["output"] = name
        summaries.append(s)
        if not args.json:
            _print_summary(s)
        if result.report.branches is not None and not result.report.branches.ok:
            strict_failed = True
        if args.png:
            from .picture import draw_fit

            draw_fit(result.curve, points, filename=_output_names(args.png, len(groups))[i],
                     branches=result.report.branches,
                     y_down=metadata.get("coordinates") == "pixel")  # fmt: skip
        if args.vtk or args.vtp:
            from .vtk_bridge import write_vti, write_vtp

            if args.vtk:
                write_vti(result.curve, _output_names(args.vtk, len(groups))[i])
            if args.vtp:
                write_vtp(result.curve, _output_names(args.vtp, len(groups))[i], points=points)
    if args.json:
        print(json.dumps(summaries if len(summaries) > 1 else summaries[0], indent=1))
    return EXIT_BRANCHES if (args.strict and strict_failed) else 0


def _cmd_eval(args) -> int:
    from .measures import branch_report, geometric_error
    from .spline import ImplicitBSpline
    from .zeroset import zero_set

    curve = ImplicitBSpline.load(args.curve)
    contours, _ = _load_contours(args.input, args)
    points = np.concatenate(contours)
    zeros = zero_set(curve)
    branches = branch_report(curve, expected=len(contours), points=points, zeros=zeros)
    out = {"points": int(len(points)), "branches": branches.count, "expected": branches.expected,
           "additional": branches.additional, "certified": branches.certified}  # fmt: skip
    if zeros.count:
        err = geometric_error(curve, points, zeros=zeros)
        out.update(G=err.G, rms=err.rms, max=err.max)
    else:
        out.update(G=None, rms=None, max=None)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for key in ("G", "rms", "max"):
            print(f"{key}: {out[key]!r}" if out[key] is not None else f"{key}: n/a (no zero set)")
        cert = "certified" if out["certified"] else "sampled"
        print(f"branches: {out['branches']} (expected {out['expected']}, "
              f"additional {out['additional']}, {cert})")  # fmt: skip
    return EXIT_BRANCHES if (args.strict and out["branches"] != out["expected"]) else 0


def _cmd_extract(args) -> int:
    from .extract import contours_from_file, extraction_options, write_points_csv

    result = contours_from_file(args.input, **extraction_options(args))
    names = _output_names(args.output, len(result))
    for contour, name in zip(result, names, strict=True):
        write_points_csv(name, contour.points)
        kind = "hole" if contour.is_hole else "outline"
        print(f"{name}: {len(contour.points)} points ({kind}, area {contour.area:.6g})")
    for item in result.skipped:
        print(f"skipped a contour: {item.reason}", file=sys.stderr)
    return 0


def _cmd_demo(args) -> int:
    from .fitting import fit
    from .picture import draw_fit
    from .shapes import load_shape

    os.makedirs(args.output, exist_ok=True)
    shape = load_shape(args.shape)
    result = fit(shape.points, order=args.order)
    curve_path = os.path.join(args.output, f"{shape.name}.json")
    picture_path = os.path.join(args.output, f"{shape.name}.png")
    result.curve.save(curve_path)
    draw_fit(result.curve, shape.points, filename=picture_path, branches=result.report.branches)
    _print_summary(_summary(shape.name, len(shape.points), result.report))
    print(f"wrote {curve_path} and {picture_path}")
    return 0


def _cmd_shape(args) -> int:
    from .extract import write_points_csv
    from .shapes import SHAPE_NAMES, load_shape

    if args.name is None:
        for name in SHAPE_NAMES:
            print(f"{name}: {load_shape(name).description}")
        return 0
    write_points_csv(args.output or f"{args.name}.csv", load_shape(args.name).points)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``abff-vtk`` (exposed for documentation and tests)."""
    from .extract import add_extraction_arguments

    parser = argparse.ArgumentParser(
        prog="abff-vtk",
        description="Fit additional-branch-free implicit B-spline curves to closed contours.",
    )
    parser.add_argument("--version", action="version", version=f"abff-vtk {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "fit", help="fit a curve to points (CSV/TXT/NPY) or to an image/volume slice"
    )
    p.add_argument("input", help="points file (x,y CSV, 2-column text, .npy) or image / volume")
    p.add_argument("-o", "--output", required=True, help="curve JSON to write")
    _add_fit_options(p)
    p.add_argument("--one-curve", action="store_true",
                   help="fit all contours of the input with one curve (holes included)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--png", default=None, help="also draw the fit to this PNG")
    p.add_argument("--vtk", default=None, help="also write the sampled field as .vti")
    p.add_argument("--vtp", default=None, help="also write the curve as .vtp polylines")
    add_extraction_arguments(p)
    p.set_defaults(run=_cmd_fit)

    p = sub.add_parser(
        "eval", help="measure a curve against points: G, RMS, max distance, branches"
    )
    p.add_argument("curve", help="curve JSON")
    p.add_argument("input", help="points file or image / volume")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--strict", action="store_true",
                   help=f"exit with status {EXIT_BRANCHES} on additional or missing branches")  # fmt: skip
    add_extraction_arguments(p)
    p.set_defaults(run=_cmd_eval)

    p = sub.add_parser("extract", help="extract contour points from an image or a volume slice")
    p.add_argument("input", help="image or volume")
    p.add_argument("-o", "--output", required=True, help="points CSV (x,y) to write")
    add_extraction_arguments(p)
    p.set_defaults(run=_cmd_extract)

    p = sub.add_parser("demo", help="fit a built-in shape; write its curve JSON and a picture")
    p.add_argument("-o", "--output", default="abff-demo", help="folder for the outputs")
    p.add_argument("--shape", default="xinzang", help="built-in shape name")
    p.add_argument("--order", type=int, choices=(3, 4), default=3)
    p.set_defaults(run=_cmd_demo)

    p = sub.add_parser("shape", help="list the built-in shapes, or write one as points CSV")
    p.add_argument("name", nargs="?", default=None)
    p.add_argument("-o", "--output", default=None, help="points CSV (default NAME.csv)")
    p.set_defaults(run=_cmd_shape)

    try:
        from .batch import add_batch_arguments, main_batch
    except ImportError:  # batch extras not installed
        pass
    else:
        p = sub.add_parser("batch", help="fit many images, folders or volume slices")
        add_batch_arguments(p)
        p.set_defaults(run=main_batch)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``abff-vtk`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except AbffError as exc:
        print(f"abff-vtk: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("abff-vtk: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
