"""The argument parser of ``abff-vtk``: subcommands, option groups and argparse type helpers."""

from __future__ import annotations

import argparse

from .. import __version__
from .commands import _cmd_demo, _cmd_eval, _cmd_extract, _cmd_fit, _cmd_shape
from .status import EXIT_BRANCHES

__all__ = ["build_parser"]


class _NotLight(Exception):
    """The light parser (``build_parser(light=True)``) cannot take these arguments."""


class _LightParser(argparse.ArgumentParser):
    """An argument parser (and its subcommands' parsers) that takes no abbreviated
    option and raises :class:`_NotLight` instead of printing an error and exiting."""

    def __init__(self, *args, **keywords):
        keywords.setdefault("allow_abbrev", False)
        super().__init__(*args, **keywords)

    def error(self, message):
        raise _NotLight(message)


def _add_fit_options(parser: argparse.ArgumentParser) -> None:
    from ..fitting.pictures import DEFAULT_TOLERANCE_PX, tolerance_px_arg

    group = parser.add_argument_group("fitting")
    group.add_argument("--method", choices=("abff", "af", "dff"), default="abff")
    group.add_argument("--order", type=int, choices=(3, 4), default=3, help="B-spline order K")
    group.add_argument(
        "--size", default=None,
        help="coefficient grid: N, MxN (rows y x columns x) or 'auto' (default: auto for "
        "images and volume slices, 17 for points files)",
    )  # fmt: skip
    group.add_argument(
        "--tolerance-px", type=tolerance_px_arg, default=None, metavar="PX",
        help=f"pictures: the fidelity tolerance in pixels (default {DEFAULT_TOLERANCE_PX:g}): "
        "parts and gaps up to twice as wide are simplified away (more, for a contour whose "
        "fit would keep an additional branch; its notes say so) and the size search aims at "
        "an RMS distance of half of it",
    )  # fmt: skip
    group.add_argument(
        "--tolerance", type=float, default=None,
        help="with --size auto: target RMS distance in input units (default: 0.1%% of the "
        "points' extent; half of --tolerance-px for pictures)",
    )  # fmt: skip
    group.add_argument(
        "--max-size", type=int, default=None,
        help="with --size auto: largest m or n (default: 65 for points files; for a "
        "picture's contour, one knot interval per 3 pixels of its extent, at least 17)",
    )  # fmt: skip
    group.add_argument(
        "--strategy",
        default=None,
        help="ABFF strategy: geometric (default), sweeps, fast, local or paper",
    )
    group.add_argument(
        "--start", choices=("best", "distance", "algebraic"), default="best",
        help="what ABFF calibrates: the better of both starts (default), the distance-field "
        "fit only (the paper), or an algebraic fit with the expected topology",
    )  # fmt: skip
    group.add_argument("--omega1", type=float, default=1e-4, help="AF normal-term weight")
    group.add_argument("--omega2", type=float, default=1e-6, help="AF thin-plate weight")
    group.add_argument("--seed", type=int, default=0, help="seed of random choices")
    group.add_argument(
        "--strict", action="store_true",
        help=f"exit with status {EXIT_BRANCHES} when a curve has additional branches",
    )  # fmt: skip


def _pixel_limit(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"expected a positive whole number of pixels, got {text!r}"
        )
    return value


def _add_pixel_limit(parser: argparse.ArgumentParser) -> None:
    from ..io import MAX_PIXELS

    parser.add_argument(
        "--max-pixels", type=_pixel_limit, default=MAX_PIXELS, metavar="N",
        help=f"refuse larger pictures, from their header (default {MAX_PIXELS})",
    )  # fmt: skip


def build_parser(*, light: bool = False) -> argparse.ArgumentParser:
    """The argument parser of ``abff-vtk`` (exposed for documentation and tests).

    With ``light=True``, the parser of the commands that read no picture: ``fit``
    and ``eval`` without the contour-extraction options, ``demo`` and ``shape``;
    no ``extract`` or ``batch``.  It imports neither OpenCV nor SciPy's ndimage
    nor the batch engines (about 0.4 s), takes no abbreviated option and raises
    instead of exiting on any error; :func:`abff_vtk.cli.main` tries it first
    and parses again with the whole parser whatever it refuses, or when the
    input is not a points file.
    """
    if light:
        add_extraction_arguments, kind = None, _LightParser
    else:
        from ..extraction import add_extraction_arguments

        kind = argparse.ArgumentParser
    parser = kind(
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
    p.add_argument(
        "--y-down", action="store_true",
        help="points files: y grows downwards (image rows); recorded in the curve's metadata "
        "and used to draw --png the right way up (contours traced in a picture always are)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--png", default=None, help="also draw the fit to this PNG")
    p.add_argument("--vtk", default=None, help="also write the sampled field as .vti")
    p.add_argument("--vtp", default=None, help="also write the curve as .vtp polylines")
    p.add_argument(
        "--svg", default=None,
        help="also write the curve as an SVG drawing (.svg) for drawing tools, the picture's "
        "way up (over the picture, for an image input)",
    )  # fmt: skip
    if add_extraction_arguments is not None:
        add_extraction_arguments(p)
        _add_pixel_limit(p)
    p.set_defaults(run=_cmd_fit)

    p = sub.add_parser(
        "eval", help="measure a curve against points: G, RMS, max distance, branches"
    )
    p.add_argument("curve", help="curve JSON")
    p.add_argument("input", help="points file or image / volume")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--strict", action="store_true",
                   help=f"exit with status {EXIT_BRANCHES} on additional or missing branches")  # fmt: skip
    if add_extraction_arguments is not None:
        add_extraction_arguments(p)
        _add_pixel_limit(p)
    p.set_defaults(run=_cmd_eval)

    if add_extraction_arguments is not None:
        p = sub.add_parser(
            "extract", help="extract contour points from an image or a volume slice"
        )
        p.add_argument("input", help="image or volume")
        p.add_argument("-o", "--output", required=True, help="points CSV (x,y) to write")
        add_extraction_arguments(p)
        _add_pixel_limit(p)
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

    if light:
        return parser
    try:
        from ..batch import add_batch_arguments, main_batch
    except ImportError:  # batch extras not installed
        pass
    else:
        p = sub.add_parser("batch", help="fit many images, folders or volume slices")
        add_batch_arguments(p)
        p.set_defaults(run=main_batch)
    return parser
