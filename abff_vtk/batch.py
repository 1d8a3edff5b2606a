"""Batch fitting: many pictures in, one curve JSON per contour and a results table out.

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

import argparse
import asyncio
import concurrent.futures as cf
import csv
import ctypes
import errno
import hashlib
import inspect
import io
import json
import logging
import multiprocessing
import os
import re
import signal
import socket
import stat
import sys
import threading
import time
import unicodedata
import urllib.parse
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX: no lock on OUTDIR
    fcntl = None  # type: ignore[assignment]

from .errors import AbffError, CurveFormatError, ExtractionError, InputError, OutputFileError
from .extraction import add_extraction_arguments, extract_contours, extraction_options
from .files import (
    atomic_path,
    check_input_file,
    check_output_file,
    check_output_folder,
    check_outputs,
)
from .fitting import METHODS, fit
from .fitting.api import check_fit_options, parse_size
from .io import (
    IMAGE_SUFFIXES,
    MAX_PIXELS,
    VOLUME_SUFFIXES,
    Volume,
    VolumeSlice,
    read_image,
    read_volume,
    too_many_pixels,
    volume_slice,
)
from .points import load_points
from .spline import ImplicitBSpline

__all__ = [
    "COLUMNS",
    "DEFAULT_MAX_POINTS",
    "DEFAULT_MAX_PIXELS",
    "MAX_CHUNK",
    "SliceSelection",
    "WorkItem",
    "WorkUnit",
    "BatchPlan",
    "ItemResult",
    "BatchSummary",
    "BatchOptionError",
    "BatchStopped",
    "DEFAULT_DASK_TIMEOUT",
    "LOCK_NAME",
    "sanitize_name",
    "plan_batch",
    "run_batch",
    "add_batch_arguments",
    "batch_options",
    "main_batch",
]

logger = logging.getLogger(__name__)

#: Columns of the results table, in order.
COLUMNS = (
    "source",
    "slice",
    "contour",
    "is_hole",
    "points",
    "G",
    "rms",
    "max",
    "branches",
    "additional_branches",
    "certified",
    "time",
    "status",
    "error",
    "output",
)

#: Contours with more points are refused before fitting.  A fit costs about
#: 80 microseconds and 1 kB per point (1e6 points: 83 s and 0.9 GB measured on
#: one core), so the default keeps a single fit under about 10 s.
DEFAULT_MAX_POINTS = 100_000

#: Pictures with more pixels are refused before extraction, which needs about
#: 36 bytes per pixel (a 10000 x 10000 mask: 3.5 GB and 11 s measured); the
#: default keeps one worker under about 1 GB.
DEFAULT_MAX_PIXELS = MAX_PIXELS

POINT_SUFFIXES = (".csv", ".txt", ".xy", ".npy")
"""File suffixes read as point lists (``.npy``: when it holds an ``(N, 2)`` array)."""

RESULTS_CSV = "results.csv"
RESULTS_JSONL = "results.jsonl"
#: The lock file a running batch holds (``fcntl.flock``) in OUTDIR; removed at the end.
LOCK_NAME = ".abff-batch.lock"
#: Seconds to wait for a Dask scheduler to answer, and for its first worker.
DEFAULT_DASK_TIMEOUT = 10.0
_STATUSES = ("done", "failed", "skipped")
_NO_CONTOUR = "no contour"
_NAME_LIMIT = 80
_WINDOWS_RESERVED = {"con", "prn", "aux", "nul"} | {
    f"{p}{i}" for p in ("com", "lpt") for i in range(1, 10)
}
# Temporary files of atomic_path: ".<name>.<random>.tmp" (older) or ".<name>.<random>.tmp.<suffix>"
_TMP_PATTERN = re.compile(
    r"^\..+\.(json|csv|jsonl|png|vti|vtp)\.[A-Za-z0-9_]+\.tmp(\.(json|csv|jsonl|png|vti|vtp))?$"
)
#: Exit statuses of ``abff-vtk batch`` (those of ``abff-vtk fit``, plus Ctrl-C).
EXIT_ERROR, EXIT_USAGE, EXIT_STRICT, EXIT_INTERRUPTED = 1, 2, 3, 130
_DIED = (
    "the worker process died while working on this item (killed, out of memory, or a crash "
    "in compiled code); it was retried alone and died again, so it was left out"
)


class BatchOptionError(InputError):
    """An option of the batch is invalid (a usage error: ``abff-vtk batch`` exits with 2)."""


class BatchStopped(OutputFileError):
    """The batch stopped part-way because OUTDIR could not be written (full, read-only, gone).

    The files written before the stop are complete, and the results table lists
    them (when the table itself could still be written; otherwise the table of
    the previous run is left as it was).  :attr:`summary` is what was done.
    """

    def __init__(self, message: str, summary: BatchSummary | None = None) -> None:
        super().__init__(message)
        self.summary = summary


class _Stop(Exception):
    """Raised inside the run loop when an output cannot be written: stop the batch."""

    def __init__(self, error: OutputFileError) -> None:
        super().__init__(str(error))
        self.error = error


# ------------------------------------------------------------------ slices
@dataclass(frozen=True)
class SliceSelection:
    """Which slices of a volume to fit: an axis and a Python-style range.

    Parameters
    ----------
    axis : {"x", "y", "z"}
        The axis the slices are perpendicular to.
    start, stop, step : int or None
        As in ``range(start, stop, step)`` over the slice indices (negative
        values count from the end; None means the whole axis).

    Examples
    --------
    >>> from abff_vtk.batch import SliceSelection
    >>> SliceSelection.parse("z:10:20:5").indices(100)
    [10, 15]
    >>> len(SliceSelection.parse("y").indices(64)), SliceSelection.parse("x:3").indices(8)
    (64, [3])
    """

    axis: str = "z"
    start: int | None = None
    stop: int | None = None
    step: int | None = None

    def __post_init__(self) -> None:
        axis = str(self.axis).strip().lower()
        if axis not in ("x", "y", "z"):
            raise InputError(f"slice axis must be x, y or z, got {self.axis!r}")
        for name in ("start", "stop", "step"):
            value = getattr(self, name)
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, (int, np.integer))
            ):
                raise InputError(f"slice {name} must be an integer or None, got {value!r}")
        if self.step == 0:
            raise InputError("slice step must not be 0")
        object.__setattr__(self, "axis", axis)

    @classmethod
    def parse(cls, spec: str | SliceSelection | Sequence[Any]) -> SliceSelection:
        """``"AXIS"``, ``"AXIS:INDEX"`` (one slice) or ``"AXIS:START:STOP[:STEP]"``."""
        if isinstance(spec, SliceSelection):
            return spec
        if not isinstance(spec, str):
            try:
                return cls(*spec)
            except TypeError:
                raise InputError(f"slices must be AXIS[:START:STOP[:STEP]], got {spec!r}") from None
        parts = [p.strip() for p in spec.split(":")]
        if not 1 <= len(parts) <= 4:
            raise InputError(
                f"slices must be AXIS[:START:STOP[:STEP]] such as z:0:100, got {spec!r}"
            )
        try:
            numbers = [int(p) if p else None for p in parts[1:]]
        except ValueError:
            raise InputError(f"slice bounds must be integers, got {spec!r}") from None
        if len(parts) == 2:
            if numbers[0] is None:
                return cls(parts[0])
            index = numbers[0]
            return cls(parts[0], index, None if index == -1 else index + 1)
        return cls(parts[0], *numbers)

    def indices(self, size: int) -> list[int]:
        """The selected indices of an axis with ``size`` samples."""
        return list(range(*slice(self.start, self.stop, self.step).indices(size)))

    def __str__(self) -> str:
        bounds = ["" if v is None else str(v) for v in (self.start, self.stop, self.step)]
        while bounds and not bounds[-1]:
            bounds.pop()
        return ":".join([self.axis, *bounds])


# -------------------------------------------------------------- work model
@dataclass(frozen=True)
class WorkItem:
    """The key of one batch item: one contour of one picture.

    Attributes
    ----------
    source : str
        The input as given (a path, or ``"array<i>"`` for an in-memory array).
    slice : str or None
        ``"AXIS:INDEX"`` for a volume slice.
    contour : int or None
        Index of the contour in the picture's extraction (None when the whole
        picture failed before its contours were known).
    """

    source: str
    slice: str | None
    contour: int | None


@dataclass(frozen=True)
class WorkUnit:
    """One picture to extract contours from: an image, a point file or a volume slice.

    Attributes
    ----------
    position : int
        Order in the plan; the results table follows it.
    source : str
        The input as given, for the table and messages.
    kind : str
        ``"image"``, ``"points"``, ``"npy-volume"`` (read by the worker, memory
        mapped), ``"volume"`` (a slice of a volume held by the caller),
        ``"image-array"``, ``"points-array"``, or ``"error"``.
    name : str
        Sanitised stem of the unit's output files (see :meth:`output_name`).
    path : str or None
        The file a worker reads.
    slice : (str, int) or None
        ``(axis, index)`` for volume slices.
    data : int or None
        Index into :attr:`BatchPlan.data` for data held by the caller.
    error : str or None
        Why the unit cannot run (for ``kind == "error"``).
    stamp : str or None
        Size and modification time of the input, so that ``resume`` does not
        keep the curves of a file that has changed since.
    """

    position: int
    source: str
    kind: str
    name: str
    path: str | None = None
    slice: tuple[str, int] | None = None
    data: int | None = None
    error: str | None = None
    stamp: str | None = None

    @property
    def slice_label(self) -> str | None:
        """``"z:12"``, or None for a picture that is not a slice."""
        return None if self.slice is None else f"{self.slice[0]}:{self.slice[1]}"

    def output_name(self, contour: int) -> str:
        """File name of contour ``contour``'s curve (inside OUTDIR)."""
        return f"{self.name}_c{int(contour):02d}.json"


@dataclass(frozen=True, eq=False)
class BatchPlan:
    """The units of a batch, plus the data the calling process holds for them.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.batch import plan_batch
    >>> plan = plan_batch([np.zeros((3, 16, 16))], slices="z:1:3")
    >>> [(u.kind, u.slice_label, u.output_name(0)) for u in plan.units]
    [('volume', 'z:1', 'array0_z0001_c00.json'), ('volume', 'z:2', 'array0_z0002_c00.json')]
    """

    units: tuple[WorkUnit, ...]
    data: tuple[Any, ...] = ()
    #: Every input given as a path (files of folders included, unusable ones too).
    paths: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.units)


@dataclass(frozen=True)
class ItemResult:
    """One row of the results table.

    ``status`` is ``"done"`` (fitted and written), ``"failed"`` (``error`` says
    why) or ``"skipped"``: either ``resume`` found a valid output (the measures
    come from that file), or a volume slice has nothing to contour (nothing
    above the level; ``contour`` is None and ``error`` starts with
    ``"no contour"``).  ``time`` is the seconds spent fitting the item in this
    run; ``output`` the curve's file name in OUTDIR.
    """

    source: str
    slice: str | None
    contour: int | None
    status: str
    is_hole: bool | None = None
    points: int | None = None
    G: float | None = None
    rms: float | None = None
    max: float | None = None
    branches: int | None = None
    additional_branches: int | None = None
    certified: bool | None = None
    time: float = 0.0
    error: str | None = None
    output: str | None = None

    @property
    def item(self) -> WorkItem:
        """The item's key."""
        return WorkItem(self.source, self.slice, self.contour)

    def to_row(self) -> dict[str, Any]:
        """The row as a plain dict in :data:`COLUMNS` order."""
        return {name: getattr(self, name) for name in COLUMNS}


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did.

    Attributes
    ----------
    rows : tuple of ItemResult
        Every item, in plan order.
    outdir, table_csv, table_jsonl : str
        Where the outputs are.
    engine : str
        Which engine ran the batch, and its size.
    workers : int
        Worker processes (or Dask threads).
    chunk_size : int
        Units per task (the largest, with guided chunking).
    units : int
        Pictures planned.
    total_time : float
        Wall-clock seconds, planning to table.
    compute_time : float
        Seconds the workers spent on units (reading, extraction, fitting).
    cpu_time : float
        CPU seconds of the worker processes over those units; well below
        ``compute_time`` when other jobs compete for the cores.
    retried : int
        Units re-run alone after a worker died.
    restarts : int
        Times the process pool was recreated.
    interrupted : bool
        True when the batch was stopped by Ctrl-C (the table holds the items
        finished by then).
    """

    rows: tuple[ItemResult, ...]
    outdir: str
    table_csv: str
    table_jsonl: str
    engine: str
    workers: int
    chunk_size: int
    units: int
    total_time: float
    compute_time: float
    retried: int = 0
    restarts: int = 0
    interrupted: bool = False
    cpu_time: float = 0.0

    def _count(self, status: str) -> int:
        return sum(1 for r in self.rows if r.status == status)

    @property
    def done(self) -> int:
        """Items fitted in this run."""
        return self._count("done")

    @property
    def failed(self) -> int:
        """Items (or whole pictures) that failed."""
        return self._count("failed")

    @property
    def skipped(self) -> int:
        """Items whose valid output was kept (``resume``), and empty slices."""
        return self._count("skipped")

    @property
    def empty(self) -> int:
        """Volume slices skipped because they have nothing to contour."""
        return sum(1 for r in self.rows if r.status == "skipped" and r.contour is None)

    @property
    def flagged(self) -> tuple[ItemResult, ...]:
        """Done or kept rows whose curve has additional branches (``--strict`` fails on them)."""
        return tuple(
            r
            for r in self.rows
            if r.status in ("done", "skipped") and (r.additional_branches or 0) > 0
        )

    @property
    def failures(self) -> tuple[ItemResult, ...]:
        """The failed rows."""
        return tuple(r for r in self.rows if r.status == "failed")

    @property
    def throughput(self) -> float:
        """Fits per second of wall-clock time."""
        return self.done / self.total_time if self.total_time > 0 else 0.0

    @property
    def ok(self) -> bool:
        """True when nothing failed and the batch was not interrupted."""
        return self.failed == 0 and not self.interrupted

    @property
    def exit_code(self) -> int:
        """0 when everything is done or skipped, 1 when something failed, 130 if interrupted."""
        return self.exit_status()

    def exit_status(self, strict: bool = False) -> int:
        """The command's exit status: 130 interrupted, 1 something failed, 3 with ``strict``
        when a curve has additional branches, else 0 (as ``abff-vtk fit``)."""
        if self.interrupted:
            return EXIT_INTERRUPTED
        if self.failed:
            return EXIT_ERROR
        if strict and self.flagged:
            return EXIT_STRICT
        return 0

    def __str__(self) -> str:
        empty = self.empty
        return (
            f"{self.done} done, {self.failed} failed, {self.skipped} skipped"
            + (f" ({empty} with no contour)" if empty else "")
            + f" ({self.units} picture(s)) in {self.total_time:.2f} s, "
            f"{self.throughput:.1f} fits/s on {self.engine}; results in {self.table_csv}"
            + (" [interrupted]" if self.interrupted else "")
        )


# ------------------------------------------------------------------ naming
def sanitize_name(text: str) -> str:
    """A file-name stem made from arbitrary text that stays inside its folder.

    Letters and digits (ASCII, after NFKD folding), ``.``, ``_`` and ``-`` are
    kept; everything else (path separators included) becomes ``_``.  Leading
    dots and dashes are dropped (no hidden files, no ``..``, no options),
    Windows device names are prefixed, and long names are cut and given a short
    hash so that different long names stay different.

    Examples
    --------
    >>> from abff_vtk.batch import sanitize_name
    >>> sanitize_name("../../etc/passwd"), sanitize_name("Tomographie n°1 (épaule).png")
    ('etc_passwd', 'Tomographie_n1_epaule_.png')
    >>> sanitize_name(""), sanitize_name("NUL")
    ('input', '_NUL')
    """
    folded = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", folded)
    name = re.sub(r"_+", "_", name)
    name = re.sub(r"^[._-]+", "", name)
    name = re.sub(r"\.{2,}", ".", name)
    if not name:
        name = "input"
    if name.split(".")[0].lower() in _WINDOWS_RESERVED:
        name = "_" + name
    if len(name) > _NAME_LIMIT:
        digest = hashlib.sha1(str(text).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        name = f"{name[: _NAME_LIMIT - 9]}-{digest}"
    return name


def _stem(path: str) -> str:
    base = os.path.basename(os.path.normpath(path))
    lower = base.lower()
    for suffix in (".nii.gz", *IMAGE_SUFFIXES, *VOLUME_SUFFIXES, *POINT_SUFFIXES):
        if lower.endswith(suffix) and len(base) > len(suffix):
            return base[: -len(suffix)]
    return base


def _extension(path: str) -> str:
    """What :func:`_stem` strips from a file name (``"png"``, ``"nii_gz"``), or ``""``."""
    base = os.path.basename(os.path.normpath(path))
    stem = _stem(path)
    return base[len(stem) :].lstrip(".").replace(".", "_") if base != stem else ""


_LEVELS = 4  # plain name, + extension, + 8-digit hash of the path, + 16-digit hash


def _unit_names(raw: Sequence[Mapping[str, Any]], from_paths: set[str]) -> list[str]:
    """Output stems, one per unit, distinct over the whole plan (ignoring case).

    Every unit's name is its sanitised stem plus, for a volume slice,
    ``_<axis><index>``.  Where two sources would share a name (``scan.npy``
    slice 1 and ``scan_z0001.png``; ``a/scan.png`` and ``b/scan.png``; ``scan.png``
    and ``scan.csv``), every source involved moves up one level, and again
    until no name is shared: first the input's extension is appended to the
    stem (``scan_npy_z0001``, ``scan_z0001_png``), then a short hash of its
    absolute path (``scan-1f2e3d4c``).  The names depend only on the set of
    inputs and slices, not on their order, so a rerun (``--resume``) finds the
    same files.  Within one unit, contour ``k`` is ``<name>_c<kk>.json``, and
    that map is injective too (the digits after the last ``_c`` are the contour).
    """
    sources: dict[str, dict[str, Any]] = {}
    for r in raw:
        source = r["source"]
        if source not in sources:
            key = os.path.abspath(source) if source in from_paths else source
            sources[source] = {
                "stem": r["stem"],
                "ext": _extension(source) if source in from_paths else "",
                "key": key.encode("utf-8", "surrogatepass"),
                "level": 0,
            }

    def base(info: Mapping[str, Any]) -> str:
        level = info["level"]
        stem = info["stem"]
        if level == 1 and info["ext"]:
            stem = f"{stem}_{info['ext']}"
        name = sanitize_name(stem)
        if level >= 2:
            digest = hashlib.sha1(info["key"]).hexdigest()[: 8 if level == 2 else 16]
            name = f"{name[: _NAME_LIMIT - 1 - len(digest)]}-{digest}"
        return name

    def names() -> list[str]:
        out = []
        for r in raw:
            name = base(sources[r["source"]])
            sl = r.get("slice")
            if sl is not None:
                name = f"{name}_{sl[0]}{sl[1]:0{max(4, r['width'])}d}"
            out.append(name)
        return out

    while True:
        current = names()
        owners: dict[str, set[str]] = {}
        for r, name in zip(raw, current, strict=True):
            owners.setdefault(name.casefold(), set()).add(r["source"])
        clashing = {s for group in owners.values() if len(group) > 1 for s in group}
        movable = [s for s in clashing if sources[s]["level"] < _LEVELS - 1]
        if not movable:
            break
        for s in movable:
            sources[s]["level"] += 1
    if clashing:  # pragma: no cover - needs a 64-bit hash collision
        seen: set[str] = set()
        for i, name in enumerate(current):
            while name.casefold() in seen:
                name = f"{name}-{i}"
            seen.add(name.casefold())
            current[i] = name
    return current


def _inside(outdir: str, filename: str) -> str:
    """``outdir/filename``, refusing anything that would land elsewhere."""
    root = os.path.realpath(outdir)
    target = os.path.realpath(os.path.join(root, filename))
    if (
        os.sep in filename
        or (os.altsep and os.altsep in filename)
        or os.path.dirname(target) != root
    ):
        raise InputError(f"output name {filename!r} would leave the output folder {outdir!r}")
    return os.path.join(root, filename)


# ---------------------------------------------------------------- planning
def _suffix_kind(name: str) -> str | None:
    lower = name.lower()
    if lower.endswith(IMAGE_SUFFIXES):
        return "image"
    if lower.endswith(VOLUME_SUFFIXES):
        return "volume-file"
    if lower.endswith(".npy"):
        return "npy"
    if lower.endswith(POINT_SUFFIXES):
        return "points"
    return None


def _expand_folder(folder: str, outdir: str | None) -> list[str] | None:
    """Supported files of a folder (sorted, not recursive), or None for a DICOM series."""
    skip = os.path.realpath(outdir) if outdir else None
    entries = []
    for entry in sorted(os.listdir(folder)):
        path = os.path.join(folder, entry)
        if entry.startswith(".") or not os.path.isfile(path):
            continue
        if skip and os.path.dirname(os.path.realpath(path)) == skip:
            continue
        if _suffix_kind(entry) is not None:
            entries.append(path)
    return entries or None


def _stamp(path: str) -> str | None:
    try:
        info = os.stat(path)
    except OSError:
        return None
    return f"{info.st_size}-{info.st_mtime_ns}"


def _npy_header(path: str) -> tuple[tuple[int, ...], np.dtype]:
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - a damaged header can raise almost anything
        raise InputError(f"cannot read {path!r} as a .npy array: {exc}") from exc
    if not isinstance(array, np.ndarray):
        raise InputError(f"{path!r} is not a .npy array (it looks like an .npz archive)")
    return array.shape, array.dtype


def plan_batch(
    inputs: Any,
    *,
    slices: str | SliceSelection | None = None,
    outdir: str | os.PathLike[str] | None = None,
) -> BatchPlan:
    """Turn inputs into the batch's units (no fitting, no output).

    Parameters
    ----------
    inputs : path, array, Volume, or a sequence of them
        Image files; point files (``.csv``/``.txt``/``.xy``, or ``.npy`` holding
        ``(N, 2)``); volumes (``.npy`` holding ``[z, y, x]``, ``.vti``,
        ``.mha``, ``.mhd``, ``.nii``, ``.nii.gz``, a DICOM folder); folders
        (their supported files, sorted, not recursive; a folder without any is
        read as a DICOM series); in-memory arrays: ``[z, y, x]`` volumes or
        :class:`~abff_vtk.io.Volume` s, ``(N, 2)`` point lists, other
        2-D arrays as images.
    slices : str or SliceSelection, optional
        Which slices of every volume: ``"AXIS"``, ``"AXIS:INDEX"`` or
        ``"AXIS:START:STOP[:STEP]"``.  Default: every z slice.
    outdir : path, optional
        The output folder, so that a folder input does not pick up its files.

    Returns
    -------
    BatchPlan
        Inputs that cannot be planned (missing, unsupported, unreadable
        volumes, FIFOs and devices) become units of kind ``"error"``, recorded
        as failures.  Every unit's :attr:`~WorkUnit.name` is distinct from the
        others (ignoring case): where two inputs would share one, the input's
        extension is appended to each (``scan_npy_z0001``, ``scan_z0001_png``),
        then, if needed, a short hash of its path (``scan-1f2e3d4c``).  The
        names depend on the set of inputs, not on their order.

    Examples
    --------
    >>> from abff_vtk.batch import plan_batch
    >>> plan = plan_batch(["a/scan.png", "b/scan.png", "notes.doc"])
    >>> [u.kind for u in plan.units]
    ['error', 'error', 'error']
    >>> plan.units[0].name != plan.units[1].name
    True
    """
    if isinstance(inputs, (str, os.PathLike, np.ndarray, Volume)):
        inputs = [inputs]
    try:
        inputs = list(inputs)
    except TypeError:
        raise InputError(f"inputs must be paths or arrays, got {type(inputs).__name__}") from None
    if not inputs:
        raise InputError("no inputs given: pass image files, folders, point files or volumes")
    selection = SliceSelection.parse(slices) if slices is not None else SliceSelection("z")
    raw: list[dict[str, Any]] = []  # kind, source, stem, path, slice, data, error
    data: list[Any] = []
    seen: set[str] = set()
    from_paths: set[str] = set()

    def add(**fields):
        raw.append(fields)

    def add_volume_slices(source, stem, shape, **extra):
        axis = selection.axis
        size = shape[2 - "xyz".index(axis)]
        chosen = selection.indices(size)
        if not chosen:
            add(
                kind="error",
                source=source,
                stem=stem,
                error=f"slices {selection} select no slice of {source} (shape z, y, x = {shape})",
            )
        for index in chosen:
            add(source=source, stem=stem, slice=(axis, index), width=len(str(size - 1)), **extra)

    def plan_path(source: str, top: bool) -> None:
        from_paths.add(source)
        key = os.path.realpath(source)
        if key in seen:
            return
        seen.add(key)
        stem = _stem(source)
        if not os.path.exists(source):
            add(
                kind="error",
                source=source,
                stem=stem,
                error=f"{source!r} does not exist: check the path",
            )
            return
        if os.path.isdir(source):
            files = _expand_folder(source, outdir) if top else None
            if files:
                for path in files:
                    plan_path(path, top=False)
                return
            try:
                volume = read_volume(source)
            except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
                add(
                    kind="error",
                    source=source,
                    stem=stem,
                    error=f"{source!r} holds no image, point or volume file and is not a "
                    f"DICOM series: {exc}",
                )
                return
            data.append(volume)
            add_volume_slices(source, stem, volume.shape, kind="volume", data=len(data) - 1)
            return
        try:  # a FIFO or a device is refused before anything opens it (sizes: the readers)
            check_input_file(source, error=InputError, what="input", max_bytes=sys.maxsize)
        except InputError as exc:
            add(kind="error", source=source, stem=stem, error=str(exc))
            return
        kind = _suffix_kind(source)
        if kind == "image":
            add(kind="image", source=source, stem=stem, path=source)
        elif kind == "points":
            add(kind="points", source=source, stem=stem, path=source)
        elif kind == "npy":
            try:
                shape, _ = _npy_header(source)
            except InputError as exc:
                add(kind="error", source=source, stem=stem, error=str(exc))
                return
            if len(shape) == 3:
                add_volume_slices(source, stem, shape, kind="npy-volume", path=source)
            else:
                add(kind="points", source=source, stem=stem, path=source)
        elif kind == "volume-file":
            try:
                volume = read_volume(source)
            except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
                add(kind="error", source=source, stem=stem, error=str(exc))
                return
            data.append(volume)
            add_volume_slices(source, stem, volume.shape, kind="volume", data=len(data) - 1)
        else:
            add(
                kind="error",
                source=source,
                stem=stem,
                error=f"{source!r} is not a supported input: use images (.png, .jpg, .tif, "
                ".bmp, ...), point files (.csv, .txt, .npy), volumes (.npy, .vti, .mha, .nii) "
                "or folders",
            )

    for i, item in enumerate(inputs):
        if isinstance(item, (str, os.PathLike)):
            plan_path(os.fspath(item), top=True)
            continue
        source = f"array{i}"
        if isinstance(item, Volume):
            volume = item
        else:
            try:
                array = np.asarray(item)
            except (TypeError, ValueError) as exc:
                raise InputError(f"input {i} is neither a path nor an array: {exc}") from exc
            if array.dtype == object or not (
                np.issubdtype(array.dtype, np.number) or array.dtype == bool
            ):
                raise InputError(
                    f"input {i} must be a path or a numeric array, got dtype {array.dtype}"
                )
            if array.ndim == 2:
                data.append(array)
                kind = "points-array" if array.shape[1] == 2 else "image-array"
                add(kind=kind, source=source, stem=source, data=len(data) - 1)
                continue
            if array.ndim != 3:
                raise InputError(
                    f"input {i}: arrays must be (N, 2) points, 2-D images or 3-D volumes, "
                    f"got shape {array.shape}"
                )
            volume = Volume(array, source=source)
        data.append(volume)
        add_volume_slices(source, source, volume.shape, kind="volume", data=len(data) - 1)

    names = _unit_names(raw, from_paths)
    units = []
    for position, (r, name) in enumerate(zip(raw, names, strict=True)):
        sl = r.get("slice")
        units.append(
            WorkUnit(
                position,
                r["source"],
                r["kind"],
                name,
                r.get("path"),
                sl,
                r.get("data"),
                r.get("error"),
                _stamp(r["source"]) if r["source"] in from_paths and r["kind"] != "error" else None,
            )
        )
    return BatchPlan(tuple(units), tuple(data), tuple(sorted(from_paths)))


# ------------------------------------------------------------ worker side
@dataclass(frozen=True)
class _Job:
    """Settings every task carries (small, picklable)."""

    fit_options: dict[str, Any]
    extraction_options: dict[str, Any]
    max_points: int
    max_pixels: int
    fingerprint: str


@dataclass(frozen=True)
class _Task:
    unit: WorkUnit
    payload: Any = None  # VolumeSlice or ndarray for data held by the caller
    done: frozenset[int] = frozenset()  # contours whose valid output exists (resume)


@dataclass(frozen=True)
class _Outcome:
    position: int
    rows: tuple[ItemResult, ...]
    curves: dict[int, dict[str, Any]]
    contours: int | None
    seconds: float
    cpu: float = 0.0


def _refuse_pixels(rows: int, cols: int, source: str, limit: int) -> None:
    if rows * cols > limit:
        raise too_many_pixels(rows, cols, source, limit)


def _plane(array: np.ndarray, axis: str, index: int) -> np.ndarray:
    """One slice of a ``[z, y, x]`` array, in :func:`abff_vtk.io.volume_slice`'s layout."""
    size = array.shape[2 - "xyz".index(axis)]
    if not 0 <= index < size:
        raise InputError(f"slice index {index} is out of range for axis {axis} (0..{size - 1})")
    if axis == "z":
        return np.array(array[index, :, :])
    if axis == "y":
        return np.array(array[:, index, :])
    return np.array(array[:, :, index])


def _pictures(task: _Task, job: _Job) -> tuple[list[tuple[np.ndarray, bool]], dict[str, Any]]:
    """The contours of a unit (points, is_hole) and the metadata to store with them."""
    unit = task.unit
    options = dict(job.extraction_options)
    if unit.kind in ("points", "points-array"):
        points = (
            load_points(unit.path)
            if unit.kind == "points"
            else np.asarray(task.payload, dtype=float)
        )
        return [(points, False)], {"source": unit.source, "coordinates": "input"}
    if unit.kind in ("image", "image-array"):
        if unit.kind == "image":
            image = read_image(unit.path, max_pixels=job.max_pixels)
        else:
            image = np.asarray(task.payload)
            _refuse_pixels(image.shape[0], image.shape[1], repr(unit.source), job.max_pixels)
        result = extract_contours(image, source=repr(unit.source), **options)
    elif unit.kind in ("npy-volume", "volume"):
        for key in ("pixel_spacing", "origin"):
            if options.pop(key, None) is not None:
                raise InputError(f"{key} comes from the volume; do not pass it for volume slices")
        axis, index = unit.slice
        if unit.kind == "npy-volume":
            array = np.load(unit.path, mmap_mode="r", allow_pickle=False)
            rows, cols = (dim for k, dim in enumerate(array.shape) if k != 2 - "xyz".index(axis))
            _refuse_pixels(rows, cols, f"slice {axis}:{index} of {unit.source}", job.max_pixels)
            picture = VolumeSlice(_plane(array, axis, index), (1.0, 1.0), (0.0, 0.0))
        else:
            picture = task.payload
        image = picture.image
        _refuse_pixels(
            image.shape[0], image.shape[1], f"slice {axis}:{index} of {unit.source}", job.max_pixels
        )
        try:
            result = extract_contours(
                image,
                pixel_spacing=picture.pixel_spacing,
                origin=picture.origin,
                source=f"{unit.source} slice {axis}:{index}",
                **options,
            )
        except ExtractionError as exc:
            if _empty_slice(image, options):
                raise _NoContour(str(exc)) from None
            raise
        result = replace(result, slice=(axis, int(index)))
    else:
        raise InputError(unit.error or f"cannot process a unit of kind {unit.kind!r}")
    return [(c.points, c.is_hole) for c in result], result.metadata()


class _NoContour(Exception):
    """A volume slice has nothing to contour: the unit is skipped, not failed."""


def _empty_slice(image: np.ndarray, options: Mapping[str, Any]) -> bool:
    """Whether a slice has no foreground at all for these extraction options.

    Nothing above ``level`` (below, with ``invert``), a ``label`` that does not
    occur, or a constant slice with Otsu's threshold: the ends of a volume,
    gaps between objects.  Anything else that yields no contour (contours
    below ``min_area``, a level below every pixel) is a failure.
    """
    plane = np.asarray(image)
    if (
        plane.ndim != 2
        or plane.size == 0
        or not (np.issubdtype(plane.dtype, np.number) or plane.dtype == bool)
    ):
        return False
    if np.issubdtype(plane.dtype, np.floating) and not np.isfinite(plane).all():
        return False
    invert = bool(options.get("invert"))
    label = options.get("label")
    if label is not None:
        return not invert and not bool((plane == label).any())
    vmin, vmax = float(plane.min()), float(plane.max())
    level = options.get("level")
    if level is None:
        return vmin == vmax
    level = float(level)
    return level <= vmin if invert else level >= vmax


def _message(exc: BaseException) -> str:
    text = str(exc).strip() or "(no message)"
    return text if isinstance(exc, AbffError) else f"{type(exc).__name__}: {text}"


def _fit_item(unit: WorkUnit, k: int, count: int, points, is_hole: bool, meta, job: _Job):
    """Fit one contour: ``(row, curve dict or None)``."""
    base = {
        "source": unit.source,
        "slice": unit.slice_label,
        "contour": k,
        "is_hole": bool(is_hole),
    }
    n = int(len(points))
    if n > job.max_points:
        return ItemResult(
            **base,
            status="failed",
            points=n,
            error=(
                f"the contour has {n:,} points, more than max_points={job.max_points:,} (a fit "
                f"takes about 80 us and 1 kB per point, {n * 8e-5:.0f} s here): resample it "
                "(--num-points or --spacing) or raise --max-points"
            ),
        ), None
    t0 = time.perf_counter()
    try:
        result = fit(points, metadata=dict(meta), **job.fit_options)
        report = result.report
        err, br = report.error, report.branches
        if err is None or br is None or br.count == 0:
            raise InputError(
                "the fitted curve has no zero set in its domain; try another size or method"
            )
        curve = result.curve.to_dict()
    except Exception as exc:  # noqa: BLE001 - every failure is recorded, the batch goes on
        return ItemResult(
            **base, status="failed", points=n, time=time.perf_counter() - t0, error=_message(exc)
        ), None
    seconds = time.perf_counter() - t0
    measures = {
        "G": float(err.G),
        "rms": float(err.rms),
        "max": float(err.max),
        "branches": int(br.count),
        "additional_branches": int(br.additional),
        "certified": bool(br.certified),
    }
    curve.setdefault("metadata", {})["batch"] = {
        **base,
        "contours": count,
        "points": n,
        "options": job.fingerprint,
        "input": unit.stamp,
        **measures,
    }
    row = ItemResult(
        **base, status="done", points=n, time=seconds, output=unit.output_name(k), **measures
    )
    return row, curve


def _run_task(task: _Task, job: _Job) -> _Outcome:
    unit = task.unit
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        pictures, meta = _pictures(task, job)
    except _NoContour as exc:
        row = ItemResult(
            unit.source,
            unit.slice_label,
            None,
            "skipped",
            error=f"{_NO_CONTOUR}: {exc}",
            time=time.perf_counter() - t0,
        )
        return _Outcome(
            unit.position, (row,), {}, None, time.perf_counter() - t0, time.process_time() - c0
        )
    except Exception as exc:  # noqa: BLE001 - a picture that fails is recorded
        row = ItemResult(
            unit.source,
            unit.slice_label,
            None,
            "failed",
            error=_message(exc),
            time=time.perf_counter() - t0,
        )
        return _Outcome(
            unit.position, (row,), {}, None, time.perf_counter() - t0, time.process_time() - c0
        )
    rows, curves = [], {}
    for k, (points, is_hole) in enumerate(pictures):
        if k in task.done:
            continue
        row, curve = _fit_item(unit, k, len(pictures), points, is_hole, meta, job)
        rows.append(row)
        if curve is not None:
            curves[k] = curve
    return _Outcome(
        unit.position,
        tuple(rows),
        curves,
        len(pictures),
        time.perf_counter() - t0,
        time.process_time() - c0,
    )


def _run_chunk(tasks: Sequence[_Task], job: _Job) -> list[_Outcome]:
    """What a worker runs: every unit of a chunk, each failure caught and recorded."""
    return [_run_task(task, job) for task in tasks]


_PR_SET_PDEATHSIG = 1
_WATCH_INTERVAL = 0.5


def _worker_init(parent: int | None = None) -> None:
    """Initializer of the pool's workers.

    Ctrl-C is the parent's business (it stops submitting and writes the table),
    so workers ignore SIGINT.  A worker must not outlive the batch: when the
    parent is killed (``kill -9``, the OOM killer) its workers get SIGTERM from
    the kernel (Linux ``prctl(PR_SET_PDEATHSIG)``), and a watchdog thread exits
    the worker as soon as it is reparented (every platform).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    ppid = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)  # the process's own symbols: libc's
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog does it
            pass
    if parent is not None and ppid != parent and not _alive(parent):
        os._exit(1)  # the batch died before the worker started (before prctl took effect)
    threading.Thread(
        target=_watch_parent, args=(ppid,), name="abff-batch-parent-watch", daemon=True
    ).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, but belongs to someone else
        return True
    return True


def _watch_parent(ppid: int) -> None:
    """Exit this worker when its parent is gone (it has been reparented)."""
    while True:
        time.sleep(_WATCH_INTERVAL)
        if os.getppid() != ppid:
            os._exit(1)


# ----------------------------------------------------------------- engines
class _PoolEngine:
    """A local process pool; a dead worker breaks it, so it is recreated."""

    breaks_all = True

    def __init__(self, workers: int, mp_context: Any) -> None:
        if isinstance(mp_context, str) or mp_context is None:
            mp_context = multiprocessing.get_context(mp_context or "spawn")
        self.context = mp_context
        self.capacity = workers
        self.description = f"process pool ({workers} worker{'s' if workers != 1 else ''})"
        self.restarts = 0
        self.pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            self.capacity,
            mp_context=self.context,
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )

    def submit(self, tasks, job):
        try:
            return self.pool.submit(_run_chunk, tasks, job)
        except BrokenProcessPool as exc:  # broke since the last wait
            future: cf.Future = cf.Future()
            future.set_exception(exc)
            return future

    def wait(self, futures):
        return cf.wait(futures, timeout=1.0, return_when=cf.FIRST_COMPLETED)[0]

    def wait_all(self, futures) -> None:
        cf.wait(futures)

    def outcome(self, future) -> tuple[str, Any]:
        exc = future.exception()
        if exc is None:
            return "ok", future.result()
        if isinstance(exc, BrokenProcessPool):
            return "died", str(exc)
        return "error", _message(exc)

    def recover(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = self._new()
        self.restarts += 1
        logger.warning("a worker process died; the process pool was recreated")

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _SerialEngine:
    """The calling process, one chunk after the other."""

    breaks_all = False
    restarts = 0
    capacity = 1
    description = "the calling process (serial)"

    def submit(self, tasks, job):
        future: cf.Future = cf.Future()
        try:
            future.set_result(_run_chunk(tasks, job))
        except Exception as exc:  # noqa: BLE001
            future.set_exception(exc)
        return future

    def wait(self, futures):
        return set(futures)

    def wait_all(self, futures) -> None:
        pass

    def outcome(self, future):
        exc = future.exception()
        return ("ok", future.result()) if exc is None else ("error", _message(exc))

    def recover(self) -> None:
        pass

    def close(self, cancel: bool = False) -> None:
        pass


class _DaskEngine:
    """A Dask distributed cluster: an existing Client, an address, or a LocalCluster.

    Nothing here waits without a bound: an address is probed first (a TCP
    connection, then Dask's handshake and an ``identity`` request, all within
    ``timeout`` seconds), and a cluster without workers is given ``timeout``
    seconds for the first one to join.
    """

    breaks_all = False
    restarts = 0

    def __init__(self, scheduler: Any, workers: int | None, timeout: float) -> None:
        try:
            import distributed
        except ImportError:
            raise InputError(
                "the Dask engine needs dask.distributed: pip install 'abff-vtk[batch]'"
            ) from None
        self.distributed = distributed
        self.owned: list[Any] = []
        if isinstance(scheduler, distributed.Client):
            self.client = scheduler
            where = f"Dask client {scheduler.scheduler.address}"
            address = scheduler.scheduler.address
        elif scheduler == "local-dask":
            cluster = distributed.LocalCluster(
                n_workers=workers or _cpu_count(),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.owned.append(cluster)
            self.client = distributed.Client(cluster)
            self.owned.insert(0, self.client)
            where = address = "Dask LocalCluster"
            timeout = max(timeout, 60.0)  # its worker processes are starting
        elif not isinstance(scheduler, str):
            raise BatchOptionError(
                "scheduler must be None, 'local-dask', 'serial', a Dask address or a "
                f"dask.distributed.Client; got {type(scheduler).__name__}"
            )
        else:
            address = scheduler
            security = _dask_security(distributed, address)
            _probe(address, timeout, security)
            try:
                self.client = distributed.Client(address, timeout=f"{timeout}s", security=security)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(
                    f"cannot connect to the Dask scheduler {address!r}: {exc}"
                ) from exc
            self.owned.append(self.client)
            where = f"Dask cluster {address}"
        try:
            threads = sum(self.client.nthreads().values())
            if threads == 0:
                try:
                    self.client.wait_for_workers(1, timeout=timeout)
                except (TimeoutError, asyncio.TimeoutError):
                    raise InputError(
                        f"the Dask scheduler {address!r} has no workers: none joined within "
                        f"{timeout:g} s; start some with `dask worker {address}`, or wait "
                        "longer with --dask-timeout"
                    ) from None
                threads = sum(self.client.nthreads().values())
        except BaseException:
            self.close()
            raise
        self.capacity = max(1, threads)
        self.description = f"{where} ({self.capacity} worker thread{'s' if threads != 1 else ''})"
        try:
            from distributed.scheduler import KilledWorker
        except ImportError:  # pragma: no cover - moved in some versions
            KilledWorker = type("KilledWorker", (Exception,), {})  # noqa: N806
        self.killed = KilledWorker
        self.run = uuid.uuid4().hex[:12]
        self.counter = 0

    def submit(self, tasks, job):
        self.counter += 1
        key = f"abff-batch-{self.run}-{self.counter}"
        return self.client.submit(_run_chunk, list(tasks), job, pure=False, key=key)

    def wait(self, futures):
        try:
            return self.distributed.wait(futures, timeout=1.0, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            return set()

    def wait_all(self, futures) -> None:
        self.distributed.wait(futures)

    def outcome(self, future):
        status = future.status
        if status == "finished":
            value = future.result()
            future.release()
            return "ok", value
        if status == "cancelled":
            return "error", "the Dask task was cancelled (scheduler or workers lost)"
        exc = future.exception()
        future.release()
        if isinstance(exc, self.killed):
            return "died", str(exc)
        return "error", _message(exc)

    def recover(self) -> None:
        pass

    def close(self, cancel: bool = False) -> None:
        for thing in self.owned:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing is best effort
                logger.debug("closing %r failed", thing, exc_info=True)


#: Address schemes of Dask schedulers that ``scheduler=`` accepts as a string.
_DASK_SCHEMES = ("tcp", "tls", "inproc")


def _dask_address(address: str) -> str:
    """Check the form of a scheduler address (a usage error when it is wrong)."""
    parts = urllib.parse.urlsplit(address)
    if parts.scheme not in _DASK_SCHEMES:
        raise BatchOptionError(
            f"the Dask scheduler address must be tcp://HOST:PORT (or tls://HOST:PORT with "
            f"certificates in Dask's configuration), got {address!r}"
        )
    if parts.scheme != "inproc":
        try:
            port = parts.port
        except ValueError:
            port = -1
        if not parts.hostname or port == -1 or parts.path not in ("", "/"):
            raise BatchOptionError(
                f"the Dask scheduler address must be {parts.scheme}://HOST:PORT, got {address!r}"
            )
    return address


def _dask_security(distributed: Any, address: str) -> Any:
    """The TLS settings for a ``tls://`` address (from Dask's configuration), else None."""
    if not address.startswith("tls://"):
        return None
    security = distributed.Security()
    if not (security.tls_ca_file and (security.tls_client_cert or security.tls_cert)):
        raise BatchOptionError(
            f"the Dask scheduler {address!r} uses TLS, which needs certificates that "
            "`abff-vtk batch` does not take as options: set distributed.comm.tls.ca-file and "
            "distributed.comm.tls.client.cert/key in Dask's configuration (or the "
            "DASK_DISTRIBUTED__COMM__TLS__* variables), or, in Python, pass "
            "run_batch(scheduler=distributed.Client(address, security=...))"
        )
    return security


def _probe(address: str, timeout: float = DEFAULT_DASK_TIMEOUT, security: Any = None) -> None:
    """Fail fast, with a clear message, unless a Dask scheduler answers at ``address``.

    A TCP connection first (nothing listening is refused at once), then Dask's
    handshake and an ``identity`` request, within ``timeout`` seconds: a
    listener that never answers, or that speaks another protocol, or a Dask
    worker's address, is an error instead of a hang.
    """
    parts = urllib.parse.urlsplit(address)
    if parts.scheme in ("tcp", "tls") and parts.hostname is not None:
        try:
            port = parts.port or 8786
            socket.create_connection((parts.hostname, port), timeout=min(5.0, timeout)).close()
        except (OSError, ValueError) as exc:
            raise InputError(
                f"cannot connect to the Dask scheduler {address!r}: {exc}; start one with "
                "`dask scheduler` (and workers with `dask worker ADDRESS`), or use "
                "--scheduler local-dask"
            ) from exc
    import distributed.comm

    async def ask() -> Any:
        kwargs = security.get_connection_args("client") if security is not None else {}
        comm = await distributed.comm.connect(address, timeout=timeout, **kwargs)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    box: dict[str, Any] = {}

    def run() -> None:  # a thread of its own: the caller may be inside an event loop
        try:
            box["answer"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    thread = threading.Thread(target=run, name="abff-batch-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)
    answer, error = box.get("answer"), box.get("error")
    if thread.is_alive() or isinstance(error, (TimeoutError, asyncio.TimeoutError)):
        raise InputError(
            f"something listens at {address!r}, but it did not answer as a Dask scheduler "
            f"within {timeout:g} s: check the address (a scheduler's port is 8786 by "
            "default), or wait longer with --dask-timeout"
        )
    if error is not None:
        why = (
            "it closed the connection"
            if isinstance(error, OSError)
            else "it speaks another protocol"
        )
        raise InputError(
            f"{address!r} does not answer as a Dask scheduler ({why}): check the address "
            "(a scheduler's port is 8786 by default)"
        )
    kind = answer.get("type") if isinstance(answer, Mapping) else None
    if kind != "Scheduler":
        what = (
            f"a Dask {kind.lower()}, not a scheduler"
            if isinstance(kind, str)
            else ("not a Dask scheduler")
        )
        raise InputError(
            f"{address!r} is {what}: pass the scheduler's address (`dask scheduler` prints it)"
        )


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _check_engine(scheduler: Any, workers: Any, timeout: Any) -> None:
    """Check the engine options before any work (usage errors)."""
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise BatchOptionError(f"workers must be a positive integer, got {workers!r}")
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not (0 < timeout < 1e6)
    ):
        raise BatchOptionError(
            f"dask_timeout must be a positive number of seconds, got {timeout!r}"
        )
    if scheduler is None or (isinstance(scheduler, str) and scheduler in ("serial", "local-dask")):
        return
    if not isinstance(scheduler, str):
        if not (hasattr(scheduler, "submit") and hasattr(scheduler, "scheduler")):
            raise BatchOptionError(
                "scheduler must be None, 'local-dask', 'serial', a Dask address or a "
                f"dask.distributed.Client; got {type(scheduler).__name__}"
            )
    else:
        if "://" not in scheduler:
            raise BatchOptionError(
                "scheduler must be 'local-dask', 'serial', a Dask address such as "
                f"tcp://HOST:8786, or a dask.distributed.Client; got {scheduler!r}"
            )
        _dask_address(scheduler)


def _make_engine(
    scheduler: Any, workers: int | None, mp_context: Any, timeout: float = DEFAULT_DASK_TIMEOUT
):
    _check_engine(scheduler, workers, timeout)
    if scheduler is None:
        return _PoolEngine(workers or _cpu_count(), mp_context)
    if isinstance(scheduler, str) and scheduler == "serial":
        return _SerialEngine()
    return _DaskEngine(scheduler, workers, float(timeout))


# ------------------------------------------------------------ parent side
def _atomic_write(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`abff_vtk.files.atomic_path`)."""
    with atomic_path(path) as temporary:
        with open(temporary, "w", encoding="utf-8", newline="") as stream:
            stream.write(text)


#: Optional outputs beside each curve JSON: suffix -> writer(curve, path).
EXTRA_OUTPUTS = ("png", "vti", "vtp")


def _write_extras(
    curve: Mapping[str, Any] | ImplicitBSpline, json_path: str, outputs: Sequence[str]
) -> None:
    """The picture (PNG) and VTK files of one fitted curve, atomically, beside its JSON.

    Every writer goes through :func:`abff_vtk.files.atomic_path`: a full disk
    or a read-only folder is an :class:`~abff_vtk.errors.OutputFileError`.
    """
    if not outputs:
        return
    if not isinstance(curve, ImplicitBSpline):
        curve = ImplicitBSpline.from_dict(curve)
    stem = os.path.splitext(json_path)[0]
    for kind in outputs:
        target = f"{stem}.{kind}"
        if kind == "png":
            from .picture import draw_fit

            coords = curve.metadata.get("coordinates")
            draw_fit(curve, filename=target, y_down=coords == "pixel")
        else:
            from .vtk_bridge import write_vti, write_vtp

            (write_vti if kind == "vti" else write_vtp)(curve, target)


def _missing_extras(json_path: str, outputs: Sequence[str]) -> list[str]:
    """The extra outputs of a kept curve that are missing or older than its JSON."""
    if not outputs:
        return []
    try:
        written = os.stat(json_path).st_mtime_ns
    except OSError:
        return list(outputs)
    stem = os.path.splitext(json_path)[0]
    missing = []
    for kind in outputs:
        try:
            info = os.stat(f"{stem}.{kind}")
        except OSError:
            missing.append(kind)
            continue
        if not stat.S_ISREG(info.st_mode) or info.st_mtime_ns < written:
            missing.append(kind)
    return missing


class _OutdirLock:
    """An exclusive, non-blocking ``flock`` on ``OUTDIR/.abff-batch.lock``.

    The holder writes its pid into the file (for the message a second batch
    gets) and removes the file when it releases the lock.  A batch that opened
    the file just before it was removed checks, once it holds the lock, that
    the name still leads to the file it locked, and starts over otherwise.
    The kernel drops the lock when the holder dies, whatever the cause.
    """

    def __init__(self, root: str, shown: str) -> None:
        self.path = os.path.join(root, LOCK_NAME)
        self.shown = shown
        self.fd: int | None = None

    def acquire(self) -> None:
        if fcntl is None:  # pragma: no cover - not on POSIX
            logger.warning("no file locking here: do not run two batches into one OUTDIR")
            return
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as exc:
                raise OutputFileError(
                    f"cannot create the lock file {self.path!r} in OUTDIR {self.shown!r}: "
                    f"{exc.strerror or exc}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                    raise OutputFileError(
                        f"OUTDIR {self.shown!r} is in use by another batch (pid {self._holder()}): "
                        "wait for it to finish, or write to another folder"
                    ) from None
                logger.warning(  # a file system without flock (some network mounts)
                    "cannot lock OUTDIR %r (%s): do not run two batches into it at once",
                    self.shown,
                    exc.strerror or exc,
                )
                return
            try:
                current = os.stat(self.path)
            except FileNotFoundError:
                current = None
            held = os.fstat(fd)
            if current is None or (current.st_dev, current.st_ino) != (held.st_dev, held.st_ino):
                os.close(fd)  # released and removed by its previous holder meanwhile
                continue
            try:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
            except OSError:  # a full disk: the pid is only for the message
                pass
            self.fd = fd
            return

    def _holder(self) -> str:
        try:
            with open(self.path, encoding="ascii", errors="replace") as stream:
                text = stream.read(32).strip()
        except OSError:
            text = ""
        return text if text.isdigit() else "unknown"

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.remove(self.path)
        except OSError:
            pass
        os.close(self.fd)  # releases the lock
        self.fd = None


_FLAGS = {"png": "--png", "vti": "--vtk", "vtp": "--vtp"}
_OUTPUT_NAME = re.compile(r"^(?P<name>.+)_c\d{2,}\.(?P<kind>json|png|vti|vtp)$")


def _check_destinations(
    plan: BatchPlan, root: str, outputs: Sequence[str], tables: Sequence[tuple[str, str]]
) -> None:
    """Refuse, before any work, a destination that is an input or not a regular file.

    The results tables are checked with :func:`abff_vtk.files.check_outputs`.
    The curve files and their extras are not known one by one before the
    extraction (how many contours?), so the entries of OUTDIR that such an
    output could replace are found by name (``<unit name>_c<kk>.<kind>``) and
    each suspicious one (an input, by inode; a FIFO, a device) is handed to
    :func:`abff_vtk.files.check_output_file` for the verdict and the message.
    """
    inputs = list(plan.paths)
    check_outputs(tables, inputs=inputs)
    by_inode: dict[tuple[int, int], list[str]] = {}
    for source in inputs:
        try:
            info = os.stat(source)
        except OSError:
            continue
        if stat.S_ISREG(info.st_mode):
            by_inode.setdefault((info.st_dev, info.st_ino), []).append(source)
    names = {u.name for u in plan.units}
    kinds = {"json", *outputs}
    try:
        entries = list(os.scandir(root))
    except OSError as exc:
        raise OutputFileError(f"cannot list OUTDIR {root!r}: {exc.strerror or exc}") from None
    for entry in entries:
        match = _OUTPUT_NAME.match(entry.name)
        if not match or match["kind"] not in kinds or match["name"] not in names:
            continue
        try:
            info = os.stat(entry.path)
        except OSError:
            continue
        same = by_inode.get((info.st_dev, info.st_ino), [])
        if same or not stat.S_ISREG(info.st_mode):
            what = "curve JSON" if match["kind"] == "json" else f"{_FLAGS[match['kind']]} output"
            check_output_file(entry.path, inputs=same, what=what)


def _curve_text(curve: Mapping[str, Any]) -> str:
    return json.dumps(curve, indent=1, allow_nan=False) + "\n"


def _valid_output(path: str, unit: WorkUnit, k: int, fingerprint: str) -> dict[str, Any] | None:
    """The ``batch`` metadata of a curve file that loads and belongs to this item."""
    if not os.path.isfile(path):
        return None
    try:
        curve = ImplicitBSpline.load(path)
    except (CurveFormatError, OSError, ValueError):
        return None
    record = curve.metadata.get("batch")
    if not isinstance(record, Mapping):
        return None
    expected = {
        "source": unit.source,
        "slice": unit.slice_label,
        "contour": k,
        "options": fingerprint,
        "input": unit.stamp,
    }
    if any(record.get(key) != value for key, value in expected.items()):
        return None
    return dict(record)


def _skipped_row(unit: WorkUnit, k: int, record: Mapping[str, Any]) -> ItemResult:
    def pick(name, kind):
        value = record.get(name)
        return kind(value) if isinstance(value, (int, float, bool)) else None

    return ItemResult(
        unit.source,
        unit.slice_label,
        k,
        "skipped",
        is_hole=pick("is_hole", bool),
        points=pick("points", int),
        G=pick("G", float),
        rms=pick("rms", float),
        max=pick("max", float),
        branches=pick("branches", int),
        additional_branches=pick("additional_branches", int),
        certified=pick("certified", bool),
        output=unit.output_name(k),
    )


def _resume_state(
    unit: WorkUnit, outdir: str, fingerprint: str
) -> tuple[bool, dict[int, ItemResult]]:
    """``(complete, rows of valid outputs)`` for a unit from a previous run."""
    valid: dict[int, ItemResult] = {}
    count = None
    k = 0
    while True:
        path = os.path.join(outdir, unit.output_name(k))
        if not os.path.exists(path):
            break
        record = _valid_output(path, unit, k, fingerprint)
        if record is not None:
            valid[k] = _skipped_row(unit, k, record)
            if isinstance(record.get("contours"), int):
                count = record["contours"]
        k += 1
    complete = count is not None and all(i in valid for i in range(count))
    return complete, valid


def _remove_stale_temporaries(outdir: str) -> int:
    removed = 0
    for entry in os.listdir(outdir):
        if _TMP_PATTERN.match(entry):
            try:
                os.remove(os.path.join(outdir, entry))
                removed += 1
            except OSError:
                pass
    return removed


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _write_tables(rows: Sequence[ItemResult], csv_path: str, jsonl_path: str) -> None:
    """Both tables, or neither: each is written to a temporary file, and the two are
    renamed into place only once both are complete (a full disk leaves the old pair)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        values = row.to_row()
        writer.writerow([_csv_value(values[c]) for c in COLUMNS])
    lines = "".join(json.dumps(row.to_row(), allow_nan=True) + "\n" for row in rows)
    with atomic_path(csv_path) as csv_temporary, atomic_path(jsonl_path) as jsonl_temporary:
        for temporary, text in ((csv_temporary, buffer.getvalue()), (jsonl_temporary, lines)):
            with open(temporary, "w", encoding="utf-8", newline="") as stream:
                stream.write(text)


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


def _fingerprint(fit_options: Mapping[str, Any], extraction: Mapping[str, Any]) -> str:
    text = json.dumps(
        {
            "fit": {k: repr(v) for k, v in sorted(fit_options.items())},
            "extraction": {k: repr(v) for k, v in sorted(extraction.items())},
        },
        sort_keys=True,
    )
    return hashlib.sha1(text.encode()).hexdigest()[:16]


_FIT_PARAMETERS = tuple(
    p for p in inspect.signature(fit).parameters if p not in ("points", "metadata")
)
_EXTRACT_PARAMETERS = tuple(
    p for p in inspect.signature(extract_contours).parameters if p not in ("image", "source")
)


def _check_fit_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"fit_options must be a mapping, got {type(options).__name__}"
        ) from None
    unknown = sorted(set(options) - set(_FIT_PARAMETERS))
    if unknown:
        raise BatchOptionError(
            f"unknown fit option(s) {', '.join(unknown)}; fit accepts {', '.join(_FIT_PARAMETERS)}"
        )
    check_fit_options(**options)  # refuses bad values before any item runs
    if "size" in options:
        options["size"] = parse_size(options["size"])
    return options


def _check_extraction_options(options: Mapping[str, Any] | None) -> tuple[dict[str, Any], Any]:
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"extraction_options must be a mapping, got {type(options).__name__}"
        ) from None
    single = options.pop("slice", None)
    unknown = sorted(set(options) - set(_EXTRACT_PARAMETERS))
    if unknown:
        raise BatchOptionError(
            f"unknown extraction option(s) {', '.join(unknown)}; "
            f"extraction accepts {', '.join(_EXTRACT_PARAMETERS)}"
        )
    return options, single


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
        options; compute the others.
    quiet : bool
        No progress bar (there is none either when stderr is not a terminal).
    fit_options : mapping, optional
        Keyword arguments of :func:`abff_vtk.fit` (``method``, ``order``,
        ``size``, ``strategy``, ``seed``, ...).
    extraction_options : mapping, optional
        Keyword arguments of :func:`abff_vtk.extraction.extract_contours`
        (``level``, ``contours``, ``num_points``, ...), as returned by
        :func:`abff_vtk.extraction.extraction_options`; a ``slice`` entry there
        selects one slice of every volume.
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
    fit_opts = _check_fit_options(fit_options)
    ext_opts, single = _check_extraction_options(extraction_options)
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
        fingerprint = _fingerprint(fit_opts, ext_opts)
        job = _Job(fit_opts, ext_opts, int(max_points), int(max_pixels), fingerprint)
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

    def make_task(unit: WorkUnit) -> _Task | None:
        if unit.kind == "error":
            finish(
                unit.position,
                [ItemResult(unit.source, unit.slice_label, None, "failed", error=unit.error)],
            )
            return None
        done: dict[int, ItemResult] = {}
        if resume:
            complete, done = _resume_state(unit, root, job.fingerprint)
            stop = keep_extras(done)
            if complete or stop is not None:
                finish(unit.position, [done[k] for k in sorted(done)])
                if stop is not None:
                    raise _Stop(stop)
                return None
            resumed[unit.position] = done
        payload = None
        if unit.data is not None:
            held = plan.data[unit.data]
            payload = volume_slice(held, *unit.slice) if isinstance(held, Volume) else held
        return _Task(unit, payload, frozenset(done))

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


def _extras_error(row: ItemResult, kinds: Sequence[str], exc: BaseException) -> str:
    flags = ", ".join(_FLAGS.get(k, k) for k in kinds)
    return f"{row.output!r} is written, but not its {flags} output: {_message(exc)}"


def _stopped_message(
    summary: BatchSummary, stopped: OutputFileError | None, table_error: OutputFileError | None
) -> str:
    finished = summary.done + summary.skipped
    if stopped is not None:
        text = f"the batch stopped: {stopped}; "
        if table_error is None:
            text += (
                f"the {finished} item(s) finished before are complete and listed in "
                f"{summary.table_csv}"
            )
        else:
            text += (
                f"the results table could not be written either ({table_error}), so "
                f"{summary.table_csv} is still that of the previous run (if any); the curve "
                "files written are complete"
            )
        return text + "; make room in OUTDIR (or make it writable), then run again with --resume"
    return (
        f"every item was processed, but the results table could not be written: {table_error}; "
        f"{summary.table_csv} is still that of the previous run (if any); make room, then run "
        "again with --resume"
    )


# -------------------------------------------------------------------- CLI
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
    ``--size``, ``--strategy``, ``--seed``, ``--tolerance``, ``--max-size``.
    Pass ``fit_arguments=False`` when the caller adds its own fit options
    with the same destinations.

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
        help="image files, folders of images, point files (.csv, .txt, .npy) or volumes "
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
            "--size", default=None, metavar="N|MxN|auto", help="coefficient grid (default 17x17)"
        )
        fitting.add_argument("--strategy", default=None, help="ABFF calibration strategy by name")
        fitting.add_argument(
            "--seed", type=int, default=None, help="seed of random choices (default 0)"
        )
        fitting.add_argument(
            "--tolerance",
            type=float,
            default=None,
            help="with --size auto: target RMS distance in input units",
        )
        fitting.add_argument(
            "--max-size", type=int, default=None, help="with --size auto: largest grid side tried"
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
    for name in ("method", "order", "size", "strategy", "seed", "tolerance", "max_size"):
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
