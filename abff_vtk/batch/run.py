"""Running a batch: run_batch, the parent's loop (chunks, submit, collect, write), progress.

Batch fitting: many pictures in, one curve JSON per contour and a results table out.

Work model
----------
A batch is *planned* into :class:`WorkUnit` s, one per picture: an image file,
a point file, or one slice of a volume.  Each unit yields *items*, one per
extracted contour, keyed by :class:`WorkItem` ``(source, slice, contour)``.
Units are grouped into chunks (several units per task, so that scheduling
overhead stays small for thousands of tiny fits) and run by an *engine*:

``scheduler=None`` (the default)
    a local :class:`concurrent.futures.ProcessPoolExecutor` sized to the machine;
``scheduler="local-dask"``
    a :class:`dask.distributed.LocalCluster` started for the run;
``scheduler="tcp://HOST:PORT"`` or a :class:`dask.distributed.Client`
    an existing Dask cluster;
``scheduler="serial"``
    the calling process, one unit after the other (debugging; no isolation).

Where data lives
----------------
Workers read image files, point files and ``.npy`` volumes themselves, by path
(``.npy`` volumes memory-mapped, so a slice costs one slice of I/O), so with a
multi-machine cluster the inputs must be on storage every worker sees.  VTK
volumes (``.vti``, ``.mha``, ``.nii``, DICOM folders) and in-memory arrays are
read once in the calling process and their slices travel with the tasks.
Workers return the curves and their measures; **only the calling process writes
files**, each one atomically (temporary file in ``OUTDIR``, then
:func:`os.replace`), so a crash or Ctrl-C leaves only complete files, and
workers need no access to ``OUTDIR``.

Outputs
-------
``OUTDIR/<name>[_<axis><index>]_c<contour>.json``
    one curve per contour (the ``abff-vtk.implicit-bspline`` format); its
    ``metadata`` holds the extraction's coordinate description and a
    ``"batch"`` record (item key, options fingerprint, measures), which is how
    ``resume`` recognises a finished item.  ``<name>`` is derived from the
    input's file name by :func:`sanitize_name` and never leaves ``OUTDIR``;
    names are unique per item over the whole plan, ignoring case (see
    :func:`plan_batch`: ``scan.npy`` slice 1 and ``scan_z0001.png`` get
    different files).
``OUTDIR/results.csv`` and ``OUTDIR/results.jsonl``
    one row per item (:data:`COLUMNS`), in plan order whatever the engine.

Before any work, OUTDIR is checked (a folder, writable, not full:
:func:`abff_vtk.files.check_output_folder`), locked against a second batch
(``fcntl.flock`` on :data:`LOCK_NAME`, non-blocking: the second one is refused
with the pid of the first), and every output that would replace an input (the
same file, by inode) or something that is not a regular file is refused.

Results are identical to the last bit whatever the engine and the number of
workers: every fit is deterministic for a given ``seed``, and the files are
written by one process from the workers' values.

Failures
--------
An item that cannot be read, has no contour, is refused (too many points or
pixels) or whose fit raises is recorded with its error and the batch goes on.
A volume slice with nothing to contour (nothing above the level: the ends of a
stack) is ``"skipped"`` with the reason ``"no contour: ..."``, not failed.
An output that cannot be written (a full disk) stops the batch: the files
written so far are complete, the results table lists exactly them, and
:class:`BatchStopped` says so.  Pool workers exit when the calling process
dies, even by ``kill -9``.
A worker process that dies (killed, out of memory, a crash in compiled code)
breaks a process pool: the pool is recreated and every unit that was in flight
is re-run alone, so that the unit that kills its worker again is identified and
recorded as failed while the others complete.  Dask's ``KilledWorker`` is
handled the same way.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import AbffError, ExtractionError, InputError, OutputFileError
from ..extraction.field import VolumeSide, volume_side
from ..files import check_output_folder
from ..io import Volume, volume_slice
from ..spline import ImplicitBSpline
from .engines import DEFAULT_DASK_TIMEOUT, _check_engine, _make_engine
from .options import (
    _PICTURE_DEFAULTS,
    _PICTURE_PARAMETERS,
    DEFAULT_MAX_PIXELS,
    DEFAULT_MAX_POINTS,
    _check_extraction_options,
    _check_fit_options,
    _fingerprint,
    _picture_options,
)
from .outputs import (
    EXTRA_OUTPUTS,
    RESULTS_CSV,
    RESULTS_JSONL,
    _atomic_write,
    _check_destinations,
    _curve_text,
    _extras_error,
    _inside,
    _missing_extras,
    _OutdirLock,
    _remove_stale_temporaries,
    _resume_state,
    _write_extras,
    _write_tables,
)
from .plan import BatchPlan, SliceSelection, WorkUnit, plan_batch
from .results import (
    BatchOptionError,
    BatchStopped,
    BatchSummary,
    ItemResult,
    _message,
    _stopped_message,
)
from .worker import _Job, _Outcome, _Task

__all__ = [
    "MAX_CHUNK",
    "run_batch",
]

logger = logging.getLogger(__name__)


_DIED = (
    "the worker process died while working on this item (killed, out of memory, or a crash "
    "in compiled code); it was retried alone and died again, so it was left out"
)


class _Stop(Exception):
    """Raised inside the run loop when an output cannot be written: stop the batch."""

    def __init__(self, error: OutputFileError) -> None:
        super().__init__(str(error))
        self.error = error


def _progress(total: int, quiet: bool):
    enabled = not quiet and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    if enabled:
        try:
            from tqdm import tqdm
        except ImportError:
            enabled = False
        else:
            return tqdm(
                total=total,
                unit="picture",
                file=sys.stderr,
                dynamic_ncols=True,
                desc="abff-vtk batch",
            )
    return None


#: Guided chunking: a task gets about 1/(4 x workers) of the units still to
#: submit, at most this many.
MAX_CHUNK = 16


def _guided(remaining: int, capacity: int) -> int:
    return max(1, min(MAX_CHUNK, remaining // (4 * capacity)))


def _chunks(
    units: Sequence[WorkUnit],
    size: Callable[[int], int],
    make_task: Callable[[WorkUnit], _Task | None],
) -> Iterator[list[_Task]]:
    """Chunks of tasks; ``size(remaining)`` says how many units the next one gets."""
    chunk: list[_Task] = []
    target = size(len(units))
    for consumed, unit in enumerate(units, start=1):
        task = make_task(unit)
        if task is not None:
            chunk.append(task)
        if len(chunk) >= target:
            yield chunk
            chunk = []
            target = size(len(units) - consumed)
    if chunk:
        yield chunk


def run_batch(
    inputs: Any,
    outdir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: Any = None,
    slices: str | SliceSelection | None = None,
    resume: bool = False,
    quiet: bool = False,
    fit_options: Mapping[str, Any] | None = None,
    extraction_options: Mapping[str, Any] | None = None,
    chunk_size: int | None = None,
    max_points: int = DEFAULT_MAX_POINTS,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    mp_context: Any = None,
    outputs: Sequence[str] = (),
    dask_timeout: float = DEFAULT_DASK_TIMEOUT,
) -> BatchSummary:
    """Fit every contour of many pictures; write one curve per contour and a results table.

    Parameters
    ----------
    inputs : path, array, Volume, or a sequence of them
        See :func:`plan_batch`.
    outdir : path
        Output folder (created if needed).
    workers : int, optional
        Worker processes of the local pool, or of ``"local-dask"``.  Default:
        the CPUs this process may use.
    scheduler : None, "local-dask", "serial", str address or dask.distributed.Client
        The engine (see the module notes).  A Client passed in is left open.
    slices : str or SliceSelection, optional
        Slices of volumes: ``"z"``, ``"z:12"``, ``"z:0:100[:2]"`` (default: all
        z slices).
    resume : bool
        Keep the items whose curve file exists, loads with
        :meth:`~abff_vtk.ImplicitBSpline.load` and was made for the same item
        from the same input file (size and modification time) with the same
        options (fit and extraction options, and for pictures the fidelity
        tolerance and the version of their defaults); compute the others.
    quiet : bool
        No progress bar (there is none either when stderr is not a terminal).
    fit_options : mapping, optional
        Keyword arguments of :func:`abff_vtk.fit` (``method``, ``order``,
        ``size``, ``options``, ``margin``, ...), or the options of the method
        and of the size search one by one, as the command line gives them
        (``strategy``, ``seed``, ``track_error``, ``omega1``, ``omega2``,
        ``normalize_sums``, ``tolerance``, ``max_size``: see
        :func:`abff_vtk.fitting.options.fit_arguments`), not both ways for the
        same settings; and ``tolerance_px``, the fidelity tolerance of the
        contours of pictures (pixels, default
        :data:`~abff_vtk.fitting.pictures.DEFAULT_TOLERANCE_PX`).

        A points file's contour is fitted with these options, with
        :func:`abff_vtk.fit`'s defaults (a 17 x 17 grid) for the others.
        The contours of pictures (images, image arrays, volume slices) are
        fitted as ``abff-vtk fit IMAGE`` fits them
        (:func:`abff_vtk.fitting.pictures.fit_picture_contour`): ``size``,
        ``tolerance`` and ``max_size`` default to the picture's size search
        (``"auto"`` from 17 up to
        :func:`~abff_vtk.fitting.sizing.pixel_max_size` of the contour, to an
        RMS distance of half ``tolerance_px`` pixels), and a contour whose fit
        keeps an additional branch is simplified further, in its own region,
        until none is; the curve's ``batch`` metadata then says so
        (``notes``, ``min_width_px``, ``outlines``).
    extraction_options : mapping, optional
        Keyword arguments of :func:`abff_vtk.extraction.extract_contours`
        (``level``, ``contours``, ``num_points``, ...), as returned by
        :func:`abff_vtk.extraction.extraction_options`; a ``slice`` entry there
        selects one slice of every volume.  ``min_width`` defaults to twice
        ``tolerance_px`` (as ``--tolerance-px`` sets ``--min-width``; with the
        default tolerance, the extractor's default).
    chunk_size : int, optional
        Units per task.  Default: guided, each task gets a quarter of the
        units still to submit divided by the workers, at most
        :data:`MAX_CHUNK` and at least 1: large tasks keep the scheduling
        overhead small, small last tasks keep the workers busy to the end.
    max_points, max_pixels : int
        Contours and pictures larger than this are refused (recorded as
        failed) before the expensive step; see :data:`DEFAULT_MAX_POINTS`,
        :data:`DEFAULT_MAX_PIXELS`.
    mp_context : str or multiprocessing context, optional
        Start method of the local pool (default ``"spawn"``).  With spawn and
        forkserver, a script that calls ``run_batch`` must guard its top level
        with ``if __name__ == "__main__":``.
    outputs : sequence of {"png", "vti", "vtp"}
        Also write, beside each curve JSON, a picture of the fit (OpenCV) and the
        sampled field / the branches as VTK files (atomically, like the JSON).
        With ``resume``, those missing beside a kept curve (or older than it)
        are written from the kept file.
    dask_timeout : float
        Seconds to wait for a Dask scheduler to answer (``tcp://`` addresses)
        and for a cluster without workers to get its first one.

    Returns
    -------
    BatchSummary

    Raises
    ------
    BatchOptionError
        Invalid options (a usage error): no inputs, unknown fit or extraction
        options, a malformed scheduler address, ``tls://`` without
        certificates in Dask's configuration.
    InputError
        An unreachable Dask scheduler, something at the address that is not
        one, a cluster without workers after ``dask_timeout`` seconds.
    OutputFileError
        Before any work: OUTDIR is a file, cannot be created, is read-only or
        full, is in use by another batch (a lock), or one of the outputs would
        replace an input (the same file, by inode) or something that is not a
        regular file.
    BatchStopped
        An output could not be written part-way (a full disk): the batch
        stopped; the finished files are complete and the results table lists
        them.  Per-item problems are never raised: they are rows with
        ``status == "failed"``, and the other items still run.
    KeyboardInterrupt
        After the finished items' files and the table have been written.

    Examples
    --------
    Two slices of a small ball volume, fitted in this process:

    >>> import tempfile
    >>> import numpy as np
    >>> from abff_vtk.batch import run_batch
    >>> z, y, x = np.mgrid[0:4, 0:24, 0:24]
    >>> ball = 9.0 - np.sqrt((x - 12.0) ** 2 + (y - 11.5) ** 2 + (z - 1.5) ** 2)
    >>> summary = run_batch([ball], tempfile.mkdtemp(), scheduler="serial", slices="z:1:3",
    ...                     fit_options={"size": 11}, extraction_options={"level": 0.0})
    >>> summary.done, summary.failed, [r.output for r in summary.rows]
    (2, 0, ['array0_z0001_c00.json', 'array0_z0002_c00.json'])
    >>> all(r.additional_branches == 0 and r.rms < 0.05 for r in summary.rows)
    True
    """
    started = time.perf_counter()
    # Option values the fit and the extraction check themselves (a --size that is not
    # a size) are InputErrors, exit status 1 as with `abff-vtk fit`; what only the
    # batch takes, or what a command line cannot even express, is a usage error.
    fit_opts, fit_arguments = _check_fit_options(fit_options)
    ext_opts, single = _check_extraction_options(extraction_options)
    picture_options = _picture_options(fit_opts, fit_arguments)
    given_extraction = dict(ext_opts)
    if ext_opts.get("min_width") is None:  # twice the tolerance, as --tolerance-px sets it
        ext_opts["min_width"] = 2.0 * picture_options["tolerance_px"]
    try:
        if slices is None and single is not None:
            slices = SliceSelection.parse(
                single if isinstance(single, str) else f"{single[0]}:{single[1]}"
            )
        elif slices is not None:
            slices = SliceSelection.parse(slices)
        for name, value in (("max_points", max_points), ("max_pixels", max_pixels)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        if chunk_size is not None and (
            isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
        ):
            raise InputError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        if isinstance(outputs, str):
            outputs = (outputs,)
        try:
            outputs = tuple(str(o).lower().lstrip(".") for o in outputs)
        except TypeError:
            raise InputError(f"outputs must be a sequence of {EXTRA_OUTPUTS}") from None
        for kind in outputs:
            if kind not in EXTRA_OUTPUTS:
                raise InputError(f"outputs must be among {EXTRA_OUTPUTS}, got {kind!r}")
        _check_engine(scheduler, workers, dask_timeout)
        try:
            outdir = os.fspath(outdir)
        except TypeError:
            raise InputError(f"outdir must be a path, got {type(outdir).__name__}") from None
    except BatchOptionError:
        raise
    except InputError as exc:
        raise BatchOptionError(str(exc)) from exc

    if os.path.exists(outdir) and not os.path.isdir(outdir):
        raise OutputFileError(f"the output folder {outdir!r} is a file: choose a folder")
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(
            f"cannot create the output folder {outdir!r}: {exc.strerror or exc}"
        ) from None
    root = os.path.realpath(outdir)
    check_output_folder(root, what="batch")
    lock = _OutdirLock(root, outdir)
    lock.acquire()
    try:
        try:
            plan = plan_batch(inputs, slices=slices, outdir=root)
        except BatchOptionError:
            raise
        except InputError as exc:
            raise BatchOptionError(str(exc)) from exc
        # points files: the fingerprint of the options as given, that of the versions before
        # pictures had their own defaults (points are fitted as they were); pictures: with
        # the extraction's width, the tolerance and the version of the picture defaults
        plain = {k: v for k, v in fit_opts.items() if k not in _PICTURE_PARAMETERS}
        fingerprint = _fingerprint(plain, given_extraction)
        pictures = {"tolerance_px": picture_options["tolerance_px"], "defaults": _PICTURE_DEFAULTS}
        job = _Job(
            fit_arguments, ext_opts, int(max_points), int(max_pixels), fingerprint,
            picture_options, _fingerprint(plain, ext_opts, pictures),
        )  # fmt: skip
        tables = (os.path.join(root, RESULTS_CSV), os.path.join(root, RESULTS_JSONL))
        _check_destinations(plan, root, outputs, [("results table", t) for t in tables])
        if resume:
            removed = _remove_stale_temporaries(root)
            if removed:
                logger.info("removed %d temporary file(s) left by an interrupted run", removed)
        engine = _make_engine(scheduler, workers, mp_context, dask_timeout)
        return _execute(
            plan,
            engine,
            job,
            root,
            tables,
            resume=resume,
            outputs=outputs,
            chunk_size=chunk_size,
            quiet=quiet,
            started=started,
        )
    finally:
        lock.release()


def _execute(
    plan: BatchPlan,
    engine: Any,
    job: _Job,
    root: str,
    tables: tuple[str, str],
    *,
    resume: bool,
    outputs: tuple[str, ...],
    chunk_size: int | None,
    quiet: bool,
    started: float,
) -> BatchSummary:
    """Run a checked plan on an engine: the parent's loop (submit, collect, write)."""
    capacity = engine.capacity
    if chunk_size is None:
        sizes = lambda remaining: _guided(remaining, capacity)  # noqa: E731
        chunk_size = sizes(len(plan))
    else:
        sizes = lambda remaining: chunk_size  # noqa: E731
    rows: dict[int, list[ItemResult]] = {}
    compute = cpu = 0.0
    retried = failed = 0
    bar = _progress(len(plan), quiet)

    def finish(position: int, new_rows: Iterable[ItemResult]) -> None:
        nonlocal failed
        new_rows = list(new_rows)
        rows.setdefault(position, []).extend(new_rows)
        failed += sum(r.status == "failed" for r in new_rows)
        if bar is not None:
            bar.update(1)
            if failed:
                bar.set_postfix(failed=failed, refresh=False)

    resumed: dict[int, dict[int, ItemResult]] = {}

    def keep_extras(kept: dict[int, ItemResult]) -> OutputFileError | None:
        """Write the extra outputs missing beside kept curves (``--png`` added on a rerun)."""
        for k, row in sorted(kept.items()):
            path = os.path.join(root, row.output)
            missing = _missing_extras(path, outputs)
            if not missing:
                continue
            try:
                _write_extras(ImplicitBSpline.load(path), path, missing)
            except OutputFileError as exc:
                kept[k] = replace(row, status="failed", error=_extras_error(row, missing, exc))
                return exc
            except (AbffError, OSError, ValueError) as exc:
                kept[k] = replace(row, status="failed", error=_extras_error(row, missing, exc))
        return None

    sides: dict[int, VolumeSide | None] = {}

    def held_side(index: int) -> VolumeSide | None:
        """The level and side of the caller's volume ``index``, decided once for its slices."""
        if index not in sides:
            options = job.extraction_options
            sides[index] = None
            if options.get("label") is None:
                try:
                    sides[index] = volume_side(
                        plan.data[index].array, level=options.get("level"),
                        invert=options.get("invert"),
                    )  # fmt: skip
                except ExtractionError:  # a constant volume: each slice says so
                    pass
        return sides[index]

    def make_task(unit: WorkUnit) -> _Task | None:
        if unit.kind == "error":
            finish(
                unit.position,
                [ItemResult(unit.source, unit.slice_label, None, "failed", error=unit.error)],
            )
            return None
        done: dict[int, ItemResult] = {}
        if resume:
            complete, done = _resume_state(unit, root, job.fingerprint_of(unit))
            stop = keep_extras(done)
            if complete or stop is not None:
                finish(unit.position, [done[k] for k in sorted(done)])
                if stop is not None:
                    raise _Stop(stop)
                return None
            resumed[unit.position] = done
        payload = side = None
        if unit.data is not None:
            held = plan.data[unit.data]
            if isinstance(held, Volume):
                payload = volume_slice(held, *unit.slice)
                side = held_side(unit.data)
            else:
                payload = held
        return _Task(unit, payload, frozenset(done), side)

    def write(row: ItemResult, curve: Mapping[str, Any]):
        """Write one fitted item: ``(row, the error that stops the batch or None)``."""
        try:
            path = _inside(root, row.output)
            _atomic_write(path, _curve_text(curve))
        except OutputFileError as exc:
            return replace(row, status="failed", output=None, error=str(exc)), exc
        except (OSError, ValueError) as exc:
            error = f"cannot write {row.output!r}: {_message(exc)}"
            return replace(row, status="failed", output=None, error=error), None
        try:
            _write_extras(curve, path, outputs)
        except OutputFileError as exc:
            return replace(row, status="failed", error=_extras_error(row, outputs, exc)), exc
        except (AbffError, OSError, ValueError) as exc:
            return replace(row, status="failed", error=_extras_error(row, outputs, exc)), None
        return row, None

    def accept(outcome: _Outcome) -> None:
        nonlocal compute, cpu
        compute += outcome.seconds
        cpu += outcome.cpu
        unit = plan.units[outcome.position]
        kept = resumed.pop(outcome.position, {})
        new = []
        stop = None
        for row in outcome.rows:
            if row.status == "done":
                if stop is None:
                    row, stop = write(row, outcome.curves[row.contour])
                else:
                    row = replace(
                        row,
                        status="failed",
                        output=None,
                        error=f"not written: the batch stopped ({stop})",
                    )
            new.append(row)
        if outcome.contours is not None:
            new.extend(kept[k] for k in kept if k < outcome.contours)
        new.sort(key=lambda r: -1 if r.contour is None else r.contour)
        finish(unit.position, new)
        if stop is not None:
            raise _Stop(stop)

    def fail(tasks: Iterable[_Task], message: str) -> None:
        for task in tasks:
            unit = task.unit
            resumed.pop(unit.position, None)
            finish(
                unit.position,
                [ItemResult(unit.source, unit.slice_label, None, "failed", error=message)],
            )

    chunks = _chunks(plan.units, sizes, make_task)
    in_flight: dict[Any, tuple[list[_Task], bool]] = {}
    suspects: deque[_Task] = deque()
    interrupted = False
    stopped: OutputFileError | None = None
    table_error: OutputFileError | None = None
    try:
        exhausted = False
        while True:
            if suspects:
                if not in_flight:
                    task = suspects.popleft()
                    retried += 1
                    in_flight[engine.submit([task], job)] = ([task], True)
            else:
                while not exhausted and len(in_flight) < 2 * capacity:
                    chunk = next(chunks, None)
                    if chunk is None:
                        exhausted = True
                        break
                    in_flight[engine.submit(chunk, job)] = (chunk, False)
            if not in_flight:
                if exhausted and not suspects:
                    break
                continue
            died = False
            for future in engine.wait(list(in_flight)):
                tasks, alone = in_flight.pop(future)
                status, value = engine.outcome(future)
                if status == "ok":
                    for outcome in value:
                        accept(outcome)
                elif status == "died":
                    died = True
                    if alone:
                        fail(tasks, _DIED)
                    else:
                        suspects.extend(tasks)
                else:
                    fail(tasks, f"the engine could not run this item: {value}")
            if died and engine.breaks_all:
                engine.wait_all(list(in_flight))
                for future, (tasks, alone) in list(in_flight.items()):
                    status, value = engine.outcome(future)
                    if status == "ok":
                        for outcome in value:
                            accept(outcome)
                    elif alone:
                        fail(tasks, _DIED)
                    else:
                        suspects.extend(tasks)
                in_flight.clear()
                engine.recover()
    except _Stop as exc:  # an output could not be written: stop, keep what is done
        stopped = exc.error
        engine.close(cancel=True)
    except BaseException as exc:  # Ctrl-C, or a bug: stop the workers, keep what is done
        interrupted = isinstance(exc, KeyboardInterrupt)
        engine.close(cancel=True)
        raise
    else:
        engine.close()
    finally:
        if bar is not None:
            bar.close()
        ordered = tuple(r for position in sorted(rows) for r in rows[position])
        csv_path, jsonl_path = tables
        try:
            _write_tables(ordered, csv_path, jsonl_path)
        except OutputFileError as exc:  # the previous tables are left as they were
            table_error = exc
            if interrupted:  # otherwise BatchStopped below says it
                logger.warning("the results table could not be written: %s", exc)
        summary = BatchSummary(
            ordered,
            root,
            csv_path,
            jsonl_path,
            engine.description,
            capacity,
            chunk_size,
            len(plan),
            time.perf_counter() - started,
            compute,
            retried,
            engine.restarts,
            interrupted,
            cpu,
        )
        if interrupted:
            logger.warning("batch interrupted: %s", summary)
    if stopped is not None or table_error is not None:
        raise BatchStopped(_stopped_message(summary, stopped, table_error), summary)
    return summary
