"""Batch results: one row of the results table (ItemResult), the summary (BatchSummary), errors.

Also the table's :data:`COLUMNS`, the exit statuses of ``abff-vtk batch``, and
how an exception becomes a row's error text.  Shared by every other module of
the package; it imports only :mod:`.plan` (for :class:`WorkItem`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import AbffError, InputError, OutputFileError
from .plan import WorkItem

__all__ = [
    "COLUMNS",
    "EXIT_ERROR",
    "EXIT_USAGE",
    "EXIT_STRICT",
    "EXIT_INTERRUPTED",
    "BatchOptionError",
    "BatchStopped",
    "ItemResult",
    "BatchSummary",
]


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


#: Exit statuses of ``abff-vtk batch`` (those of ``abff-vtk fit``, plus Ctrl-C).
EXIT_ERROR, EXIT_USAGE, EXIT_STRICT, EXIT_INTERRUPTED = 1, 2, 3, 130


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


def _message(exc: BaseException) -> str:
    text = str(exc).strip() or "(no message)"
    return text if isinstance(exc, AbffError) else f"{type(exc).__name__}: {text}"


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
