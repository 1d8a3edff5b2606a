"""The ``abff-vtk`` command line: argument parsing only; the work is done by the API.

Exit status: 0 success; 1 an error (bad input, unreadable file, an output that
cannot be written safely, failed fit); 2 a usage error (unknown option, bad
choice); 3 with ``--strict`` when a fitted curve has additional branches (or
misses one).

Outputs destroy nothing.  Every command checks all the files it will write
before any work (:func:`abff_vtk.files.check_outputs`): an output that is the
input (the same file, by inode), that is not a regular file (a device, a FIFO),
that another output of the command also names, or whose folder is missing, not
a folder, read-only or full, is an error before anything is read or fitted.  The
files are then written beside their destinations under temporary names and
renamed into place together once all of them are complete, so a failure (a full
disk, Ctrl-C, a fit that fails on the third contour) leaves every destination as
it was.  Each file written is printed (``wrote c.json``), or listed under
``"outputs"`` in the ``--json`` summary.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Iterator, Sequence

import numpy as np

from . import __version__
from .errors import AbffError, ExtractionError, InputError, OutputFileError
from .files import atomic_path, check_output_folder, check_outputs

__all__ = ["main", "build_parser"]

POINT_SUFFIXES = (".csv", ".txt", ".xy", ".dat", ".npy")
EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_BRANCHES = 3


class _UsageError(Exception):
    """A combination of arguments that argparse cannot refuse by itself (exit status 2)."""


class _Outputs:
    """The files one command writes, staged and then renamed into place together.

    ``with _Outputs() as outputs:`` then, for each file, ``with outputs.file(name)
    as temporary:`` and write ``temporary``.  When the outer block ends without an
    exception every temporary is renamed to its destination; on an exception all
    of them are removed and no destination changes.
    """

    def __init__(self) -> None:
        self._stack = contextlib.ExitStack()
        self.names: list[str] = []

    def __enter__(self) -> _Outputs:
        self._stack.__enter__()
        return self

    def __exit__(self, *exc_info) -> bool:
        return bool(self._stack.__exit__(*exc_info))

    @contextlib.contextmanager
    def file(self, name: str) -> Iterator[str]:
        temporary = self._stack.enter_context(atomic_path(name))
        try:
            yield temporary
        except AbffError as exc:  # name the destination, not the temporary
            text = str(exc)
            if temporary not in text:
                raise
            raise type(exc)(text.replace(temporary, name)) from exc
        self.names.append(name)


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
    from .extraction import contours_from_file, extraction_options

    result = contours_from_file(path, max_pixels=args.max_pixels, **extraction_options(args))
    _report_extraction(path, result, quiet=getattr(args, "json", False))
    if len(result) == 0:
        raise ExtractionError(f"no contour was found in {path!r}: check the extraction options")
    return [c.points for c in result], result.metadata()


def _report_extraction(path: str, result, *, quiet: bool = False) -> None:
    """One line: what was kept, dropped below the minimum area, and skipped (not with --json)."""
    if quiet:
        return
    unit = "px^2" if result.coordinates == "pixel" else "units^2"
    holes = sum(c.is_hole for c in result)
    line = (
        f"{path}: {len(result) - holes} outline(s) and {holes} hole(s) kept; "
        f"{result.dropped} below the minimum area {result.min_area:.6g} {unit} dropped "
        "(--min-area sets it)"
    )
    if result.skipped:
        line += f"; {len(result.skipped)} unusable skipped, the first: {result.skipped[0].reason}"
    print(line)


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


def _output_names(out: str, count: int, default_suffix: str = ".json") -> list[str]:
    """``out`` for one contour, else ``STEM_0.EXT``, ``STEM_1.EXT``... (one per contour)."""
    if count == 1:
        return [out]
    stem, ext = os.path.splitext(out)
    return [f"{stem}_{i}{ext or default_suffix}" for i in range(count)]


#: The files ``fit`` writes per curve: (key, what for messages, option attribute).
_FIT_OUTPUTS = (
    ("curve", "curve JSON (-o)", "output"),
    ("png", "picture (--png)", "png"),
    ("vtk", "field (--vtk)", "vtk"),
    ("vtp", "curve polylines (--vtp)", "vtp"),
)


def _fit_outputs(args, count: int) -> list[dict[str, tuple[str, str]]]:
    """Per curve, ``{key: (what, file name)}`` of every file ``fit`` writes."""
    per: list[dict[str, tuple[str, str]]] = [{} for _ in range(count)]
    for key, what, attribute in _FIT_OUTPUTS:
        base = getattr(args, attribute)
        if base is None:
            continue
        for files, name in zip(per, _output_names(base, count), strict=True):
            files[key] = (what, name)
    return per


def _check_fit_outputs(args, count: int) -> list[dict[str, tuple[str, str]]]:
    """Check every destination of ``fit`` for ``count`` curves, before any work."""
    if count == 1:  # the names themselves: their suffixes
        if args.png is not None:
            from .picture import check_picture_name

            check_picture_name(args.png)
        for option, suffix in (("vtk", ".vti"), ("vtp", ".vtp")):
            name = getattr(args, option)
            if name is not None and not name.lower().endswith(suffix):
                raise InputError(f"--{option} {name!r}: the file name must end in {suffix}")
    per = _fit_outputs(args, count)
    check_outputs([item for files in per for item in files.values()], inputs=[args.input])
    return per


def _cmd_fit(args) -> int:
    from .fitting import fit

    _check_fit_outputs(args, 1)
    contours, metadata = _load_contours(args.input, args)
    groups = [contours] if (args.one_curve or len(contours) == 1) else [[c] for c in contours]
    # the number of curves is known now: check their numbered names, still before fitting
    per = _check_fit_outputs(args, len(groups)) if len(groups) > 1 else _fit_outputs(args, 1)
    y_down = metadata.get("coordinates") == "pixel"
    strict_failed = False
    summaries = []
    with _Outputs() as outputs:
        for i, (group, files) in enumerate(zip(groups, per, strict=True)):
            label = "curve" if len(groups) == 1 else f"contour {i}"
            result = fit(
                group if len(group) > 1 else group[0], metadata=metadata, **fit_keywords(args)
            )
            points = np.concatenate(group)
            with outputs.file(files["curve"][1]) as temporary:
                result.curve.save(temporary)
            if "png" in files:
                from .picture import draw_fit

                with outputs.file(files["png"][1]) as temporary:
                    draw_fit(result.curve, points, filename=temporary,
                             branches=result.report.branches, y_down=y_down)  # fmt: skip
            if "vtk" in files or "vtp" in files:
                from .vtk_bridge import write_vti, write_vtp

                if "vtk" in files:
                    with outputs.file(files["vtk"][1]) as temporary:
                        write_vti(result.curve, temporary)
                if "vtp" in files:
                    with outputs.file(files["vtp"][1]) as temporary:
                        write_vtp(result.curve, temporary, branches=result.report.branches,
                                  points=points, expected=len(group))  # fmt: skip
            s = _summary(label, len(points), result.report)
            s["output"] = files["curve"][1]
            s["outputs"] = [name for _, name in files.values()]
            summaries.append(s)
            if not args.json:
                _print_summary(s)
            if result.report.branches is not None and not result.report.branches.ok:
                strict_failed = True
    # every file is in place now
    if args.json:
        print(json.dumps(summaries if len(summaries) > 1 else summaries[0], indent=1))
    else:
        _print_written(outputs.names)
    return EXIT_BRANCHES if (args.strict and strict_failed) else 0


def _print_written(names: Sequence[str]) -> None:
    for name in names:
        print(f"wrote {name}")


def _cmd_eval(args) -> int:
    from .measures import branch_report, geometric_error
    from .spline import ImplicitBSpline
    from .zeroset import zero_set

    curve = ImplicitBSpline.load(args.curve)
    contours, _ = _load_contours(args.input, args)
    if not contours:
        raise ExtractionError(f"no contour was found in {args.input!r}")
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
    from .extraction import contours_from_file, extraction_options
    from .io import write_points_csv

    what = "points CSV (-o)"
    check_outputs([(what, args.output)], inputs=[args.input])
    result = contours_from_file(
        args.input, max_pixels=args.max_pixels, **extraction_options(args)
    )
    if len(result) == 0:
        raise ExtractionError(f"no contour was found in {args.input!r}")
    names = _output_names(args.output, len(result), ".csv")
    if len(names) > 1:  # still before writing anything
        check_outputs([(what, name) for name in names], inputs=[args.input])
    with _Outputs() as outputs:
        for contour, name in zip(result, names, strict=True):
            with outputs.file(name) as temporary:
                write_points_csv(temporary, contour.points)
    for contour, name in zip(result, names, strict=True):
        kind = "hole" if contour.is_hole else "outline"
        print(f"wrote {name}: {len(contour.points)} points ({kind}, area {contour.area:.6g})")
    _report_extraction(args.input, result)
    return 0


def _nearest_folder(path: str) -> str:
    """The nearest existing ancestor of ``path`` (the folder ``makedirs`` would write in)."""
    folder = os.path.dirname(os.path.abspath(path))
    while not os.path.lexists(folder) and os.path.dirname(folder) != folder:
        folder = os.path.dirname(folder)
    return folder


def _cmd_demo(args) -> int:
    from .fitting import fit
    from .picture import draw_fit
    from .shapes import load_shape

    folder = args.output
    what = "demo output folder (-o)"
    if not folder:
        raise InputError(f"{what}: the name is empty")
    shape = load_shape(args.shape)
    curve_path = os.path.join(folder, f"{shape.name}.json")
    picture_path = os.path.join(folder, f"{shape.name}.png")
    exists = os.path.lexists(folder)
    if exists and not os.path.isdir(folder):
        raise OutputFileError(f"{what} {folder!r} exists and is not a folder; choose another -o")
    if exists:
        check_outputs([("demo curve JSON", curve_path), ("demo picture", picture_path)])
    else:  # made after the fit; check where it will be made
        check_output_folder(_nearest_folder(folder), what=what, path=folder)
    result = fit(shape.points, order=args.order)
    if not exists:
        try:
            os.makedirs(folder)
        except OSError as exc:
            raise OutputFileError(f"cannot make {what} {folder!r}: {exc.strerror or exc}") from None
    try:
        with _Outputs() as outputs:
            with outputs.file(curve_path) as temporary:
                result.curve.save(temporary)
            with outputs.file(picture_path) as temporary:
                draw_fit(result.curve, shape.points, filename=temporary,
                         branches=result.report.branches)  # fmt: skip
    except BaseException:
        if not exists:  # leave no empty folder behind
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        raise
    _print_summary(_summary(shape.name, len(shape.points), result.report))
    _print_written(outputs.names)
    return 0


def _cmd_shape(args) -> int:
    from .io import write_points_csv
    from .shapes import SHAPE_NAMES, load_shape

    if args.name is None:
        if args.output is not None:
            raise _UsageError("shape: -o needs a shape NAME (abff-vtk shape NAME -o FILE)")
        for name in SHAPE_NAMES:
            print(f"{name}: {load_shape(name).description}")
        return 0
    out = args.output or f"{args.name}.csv"
    check_outputs([("points CSV (-o)", out)])
    points = load_shape(args.name).points
    with _Outputs() as outputs:
        with outputs.file(out) as temporary:
            write_points_csv(temporary, points)
    _print_written(outputs.names)
    return 0


def _pixel_limit(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number of pixels, got {text!r}")
    return value


def _add_pixel_limit(parser: argparse.ArgumentParser) -> None:
    from .io import MAX_PIXELS

    parser.add_argument(
        "--max-pixels", type=_pixel_limit, default=MAX_PIXELS, metavar="N",
        help=f"refuse larger pictures, from their header (default {MAX_PIXELS})",
    )  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``abff-vtk`` (exposed for documentation and tests)."""
    from .extraction import add_extraction_arguments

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
    add_extraction_arguments(p)
    _add_pixel_limit(p)
    p.set_defaults(run=_cmd_eval)

    p = sub.add_parser("extract", help="extract contour points from an image or a volume slice")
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

    try:
        from .batch import add_batch_arguments, main_batch
    except ImportError:  # batch extras not installed
        pass
    else:
        p = sub.add_parser("batch", help="fit many images, folders or volume slices")
        add_batch_arguments(p)
        p.set_defaults(run=main_batch)
    return parser


def _describe_os_error(exc: OSError) -> str:
    """``"No space left on device: 'c.json'"``: the system's reason and the file(s)."""
    text = exc.strerror or str(exc) or type(exc).__name__
    names = [n for n in (exc.filename, exc.filename2) if n is not None]
    if names:
        text += ": " + " -> ".join(repr(os.fsdecode(n)) for n in names)
    return text


def _silence_stdout() -> None:
    """After a broken pipe, send what is left of stdout nowhere (no error at exit)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, AttributeError, ValueError):  # stdout is not a real file (tests)
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``abff-vtk`` console script; returns the exit status.

    Errors of the toolkit, and operating-system errors (a file that cannot be
    read or written), print ``abff-vtk: error: ...`` and give status 1; usage
    errors give status 2 (argparse exits with it).  Anything else is a bug and
    keeps its traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe fails here, not at exit
        return code
    except _UsageError as exc:
        parser.error(str(exc))  # exits with status 2
    except AbffError as exc:
        print(f"abff-vtk: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # the reader went away (abff-vtk shape | head -1)
        _silence_stdout()
        return EXIT_ERROR
    except OSError as exc:
        print(f"abff-vtk: error: {_describe_os_error(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("abff-vtk: interrupted", file=sys.stderr)
        return 130
    return EXIT_USAGE  # not reached: parser.error exits


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
