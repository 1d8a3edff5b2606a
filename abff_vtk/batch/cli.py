"""The ``abff-vtk batch`` command: its options (argparse), their run_batch keywords, main_batch."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from typing import Any

from ..errors import AbffError, InputError
from ..extraction import add_extraction_arguments, extraction_options
from ..fitting import METHODS
from ..fitting.pictures import DEFAULT_TOLERANCE_PX, tolerance_px_arg
from .engines import DEFAULT_DASK_TIMEOUT
from .options import DEFAULT_MAX_PIXELS, DEFAULT_MAX_POINTS
from .plan import SliceSelection
from .results import (
    EXIT_ERROR,
    EXIT_INTERRUPTED,
    EXIT_STRICT,
    EXIT_USAGE,
    BatchOptionError,
    BatchStopped,
)
from .run import run_batch

__all__ = [
    "add_batch_arguments",
    "batch_options",
    "main_batch",
]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not 0 < value < 1e6:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def _slices_arg(text: str) -> SliceSelection:
    try:
        return SliceSelection.parse(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_batch_arguments(parser: argparse.ArgumentParser, *, fit_arguments: bool = True) -> None:
    """Add the options of ``abff-vtk batch`` to a command-line parser.

    Adds the inputs, ``-o/--outdir``, the engine and resume options, the
    extraction options of :func:`abff_vtk.extraction.add_extraction_arguments`
    and (with ``fit_arguments``) the fit options ``--method``, ``--order``,
    ``--size``, ``--strategy``, ``--seed``, ``--tolerance-px``,
    ``--tolerance``, ``--max-size``.  Pass ``fit_arguments=False`` when the
    caller adds its own fit options with the same destinations.

    As with ``abff-vtk fit``, the contours of pictures (images and volume
    slices) get the picture's defaults (``--size auto`` from 17 up to one knot
    interval per 3 pixels of the contour's extent, an RMS tolerance of half
    ``--tolerance-px``; a contour whose fit would keep an additional branch is
    simplified further), points files those of :func:`abff_vtk.fit` (17 x 17).

    Examples
    --------
    >>> import argparse
    >>> from abff_vtk.batch import add_batch_arguments, batch_options
    >>> parser = argparse.ArgumentParser(prog="abff-vtk batch")
    >>> add_batch_arguments(parser)
    >>> args = parser.parse_args(["ct.npy", "-o", "out", "--slices", "z:0:50", "--size", "21"])
    >>> options = batch_options(args)
    >>> str(options["slices"]), options["fit_options"]["size"], options["workers"]
    ('z:0:50', '21', None)
    """
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="image files, folders of images, point files (.csv, .txt, .xy, .dat, .npy) or volumes "
        "(.npy, .vti, .mha, .nii, DICOM folder)",
    )
    parser.add_argument(
        "-o",
        "--outdir",
        required=True,
        metavar="OUTDIR",
        help="output folder: one curve JSON per contour, results.csv, results.jsonl",
    )
    engine = parser.add_argument_group("batch engine")
    engine.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        metavar="N",
        help="worker processes (default: one per CPU)",
    )
    engine.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on Dask: 'local-dask' starts a LocalCluster for the run, tcp://HOST:PORT "
        "uses a running cluster (default: a local process pool)",
    )
    engine.add_argument(
        "--dask-timeout",
        type=_positive_float,
        default=DEFAULT_DASK_TIMEOUT,
        metavar="SECONDS",
        help="seconds to wait for a Dask scheduler to answer, and for its first worker "
        f"(default {DEFAULT_DASK_TIMEOUT:g})",
    )
    engine.add_argument(
        "--slices",
        type=_slices_arg,
        default=None,
        metavar="AXIS[:START:STOP]",
        help="volumes: the slices to fit, e.g. z or z:0:100 (default: every z slice)",
    )
    engine.add_argument(
        "--resume",
        action="store_true",
        help="keep items whose curve file exists and loads; compute the others",
    )
    engine.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    engine.add_argument("--png", action="store_true", help="also draw each fit to a PNG")
    engine.add_argument("--vtk", action="store_true", help="also write each sampled field as .vti")
    engine.add_argument("--vtp", action="store_true", help="also write each curve as .vtp")
    engine.add_argument(
        "--chunk-size",
        type=_positive_int,
        default=None,
        metavar="N",
        help="pictures per task (default: automatic)",
    )
    engine.add_argument(
        "--max-points",
        type=_positive_int,
        default=DEFAULT_MAX_POINTS,
        metavar="N",
        help=f"refuse contours with more points (default {DEFAULT_MAX_POINTS})",
    )
    engine.add_argument(
        "--max-pixels",
        type=_positive_int,
        default=DEFAULT_MAX_PIXELS,
        metavar="N",
        help=f"refuse larger pictures (default {DEFAULT_MAX_PIXELS})",
    )
    if fit_arguments:
        fitting = parser.add_argument_group("fitting")
        fitting.add_argument(
            "--method", choices=METHODS, default=None, help="fit method (default abff)"
        )
        fitting.add_argument(
            "--order",
            type=int,
            choices=(3, 4),
            default=None,
            help="B-spline order: 3 quadratic (default), 4 cubic",
        )
        fitting.add_argument(
            "--size",
            default=None,
            metavar="N|MxN|auto",
            help="coefficient grid (default: auto for images and volume slices, 17 for points "
            "files)",
        )
        fitting.add_argument("--strategy", default=None, help="ABFF calibration strategy by name")
        fitting.add_argument(
            "--seed", type=int, default=None, help="seed of random choices (default 0)"
        )
        fitting.add_argument(
            "--tolerance-px",
            type=tolerance_px_arg,
            default=None,
            metavar="PX",
            help=f"pictures: the fidelity tolerance in pixels (default {DEFAULT_TOLERANCE_PX:g}): "
            "parts and gaps up to twice as wide are removed before tracing (unless --min-width "
            "is given), more from a contour whose fit would keep an additional branch (its curve's "
            "notes say so), and the size search aims at an RMS distance of half of it",
        )
        fitting.add_argument(
            "--tolerance",
            type=float,
            default=None,
            help="with --size auto: target RMS distance in input units (default: 0.1%% of the "
            "points' extent; half of --tolerance-px for pictures)",
        )
        fitting.add_argument(
            "--max-size",
            type=int,
            default=None,
            help="with --size auto: largest grid side tried (default: 65 for points files; for "
            "a picture's contour, one knot interval per 3 pixels of its extent, at least 17)",
        )
        fitting.add_argument(
            "--strict",
            action="store_true",
            help=f"exit with status {EXIT_STRICT} when a curve has additional branches",
        )
    add_extraction_arguments(parser)


def batch_options(args: argparse.Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`run_batch`, plus ``inputs`` and ``outdir``, from parsed options.

    Examples
    --------
    >>> from abff_vtk.batch import batch_options
    >>> options = batch_options({"inputs": ["a.png"], "outdir": "out", "seed": 3})
    >>> options["fit_options"], options["resume"]
    ({'seed': 3}, False)
    """
    values = dict(args) if isinstance(args, Mapping) else vars(args)
    fit_opts = {}
    names = ("method", "order", "size", "strategy", "seed", "tolerance_px", "tolerance", "max_size")
    for name in names:
        if values.get(name) is not None:
            fit_opts[name] = values[name]
    return {
        "inputs": list(values["inputs"]),
        "outdir": values["outdir"],
        "workers": values.get("workers"),
        "scheduler": values.get("scheduler"),
        "slices": values.get("slices"),
        "resume": bool(values.get("resume", False)),
        "quiet": bool(values.get("quiet", False)),
        "chunk_size": values.get("chunk_size"),
        "max_points": values.get("max_points") or DEFAULT_MAX_POINTS,
        "max_pixels": values.get("max_pixels") or DEFAULT_MAX_PIXELS,
        "fit_options": fit_opts,
        "extraction_options": extraction_options(values),
        "outputs": tuple(
            kind
            for kind, flag in (("png", "png"), ("vti", "vtk"), ("vtp", "vtp"))
            if values.get(flag)
        ),
        "dask_timeout": values.get("dask_timeout") or DEFAULT_DASK_TIMEOUT,
    }


def main_batch(args: argparse.Namespace | Mapping[str, Any]) -> int:
    """Run ``abff-vtk batch`` from parsed options; return the exit status.

    Prints the summary (unless ``--quiet``) and the first ten failures (to
    stderr, even with ``--quiet``).  The exit statuses are those of
    ``abff-vtk fit``: 0 when every item is done or skipped; 1 on an error:
    some item failed (its row says why; the others ran), or the batch could
    not start or had to stop (unreachable scheduler, OUTDIR read-only, full or
    in use by another batch, an output that would replace an input); 2 on a
    usage error (invalid options); 3 with ``--strict`` when everything ran but
    a curve has additional branches; 130 when interrupted with Ctrl-C
    (finished files and the table are kept; run again with ``--resume``).
    """
    values = dict(args) if isinstance(args, Mapping) else vars(args)
    strict = bool(values.get("strict", False))
    try:
        options = batch_options(values)
    except (KeyError, TypeError, ValueError) as exc:
        print(f"abff-vtk batch: error: invalid options: {exc}", file=sys.stderr)
        return EXIT_USAGE
    quiet = options["quiet"]
    try:
        summary = run_batch(options.pop("inputs"), options.pop("outdir"), **options)
    except BatchOptionError as exc:
        print(f"abff-vtk batch: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BatchStopped as exc:
        print(f"abff-vtk batch: error: {exc}", file=sys.stderr)
        if exc.summary is not None and not quiet:
            print(f"abff-vtk batch: {exc.summary}")
        return EXIT_ERROR
    except AbffError as exc:
        print(f"abff-vtk batch: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(
            "abff-vtk batch: interrupted; finished outputs are kept, run again with --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if not quiet:
        print(f"abff-vtk batch: {summary}")
    for row in summary.failures[:10]:
        where = row.source + (f" slice {row.slice}" if row.slice else "")
        where += "" if row.contour is None else f" contour {row.contour}"
        print(f"  failed: {where}: {row.error}", file=sys.stderr)
    if summary.failed > 10:
        print(f"  ... and {summary.failed - 10} more (see {summary.table_csv})", file=sys.stderr)
    if strict and not summary.failed:
        flagged = summary.flagged
        for row in flagged[:10]:
            where = row.source + (f" slice {row.slice}" if row.slice else "")
            print(
                f"  additional branches: {where} contour {row.contour}: "
                f"{row.additional_branches} (--strict)",
                file=sys.stderr,
            )
    return summary.exit_status(strict)
