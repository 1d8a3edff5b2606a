"""The ``abff-vtk`` command line: its entry point :func:`main`, which runs a parsed command and maps errors to exit statuses.

The modules: ``parser`` (:func:`build_parser`, option groups, argparse types),
``commands`` (the bodies of the subcommands; each imports the toolkit when it
runs, so ``abff-vtk --help`` stays fast), ``outputs`` (output names, their
checks and their atomic commit), ``summary`` (what is printed) and ``status``
(exit statuses).  Argument parsing only: the work is done by the API.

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

import os
import sys
from collections.abc import Sequence

from ..errors import AbffError
from .parser import build_parser
from .status import EXIT_BRANCHES as EXIT_BRANCHES  # re-exported
from .status import EXIT_ERROR, EXIT_USAGE, _UsageError
from .words import cli_words

__all__ = ["main", "build_parser"]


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


#: The commands that run the compiled kernels in this process.
_COMPILING_COMMANDS = ("fit", "eval", "demo")


def _say_if_compiling() -> None:
    """Before a run whose kernels are not in numba's cache: say that it compiles them."""
    from .._compile import compile_notice

    notice = compile_notice()
    if notice is not None:
        print(f"abff-vtk: {notice}", file=sys.stderr, flush=True)


def _parse_light(argv: Sequence[str] | None):
    """The parsed arguments of a command that reads no picture, or None.

    The light parser (:func:`build_parser` with ``light=True``) imports no
    OpenCV, SciPy ndimage or batch engine; whatever it does not take (help, an
    abbreviated or a picture option, an error, an input that is not a points
    file) is left to the whole parser, which parses it as always.
    """
    from .commands import _is_points_file
    from .parser import _NotLight

    argv = sys.argv[1:] if argv is None else list(argv)
    if "-h" in argv or "--help" in argv:
        return None
    try:
        args = build_parser(light=True).parse_args(argv)
    except _NotLight:
        return None
    if args.command in ("fit", "eval") and not _is_points_file(args.input):
        return None
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``abff-vtk`` console script; returns the exit status.

    Errors of the toolkit, and operating-system errors (a file that cannot be
    read or written), print ``abff-vtk: error: ...`` and give status 1; usage
    errors give status 2 (argparse exits with it).  Anything else is a bug and
    keeps its traceback.
    """
    args = _parse_light(argv)
    parser = None
    if args is None:
        parser = build_parser()
        args = parser.parse_args(argv)
    try:
        if args.command in _COMPILING_COMMANDS:
            _say_if_compiling()
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe fails here, not at exit
        return code
    except _UsageError as exc:
        (parser or build_parser()).error(cli_words(str(exc)))  # exits with status 2
    except AbffError as exc:
        print(f"abff-vtk: error: {cli_words(str(exc))}", file=sys.stderr)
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
