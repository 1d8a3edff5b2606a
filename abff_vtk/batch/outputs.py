"""What a batch writes in OUTDIR: curve files and their extras, results tables, resume state, lock.

Only the calling process writes, each file atomically
(:func:`abff_vtk.files.atomic_path`).  Before any work the destinations are
checked (:func:`_check_destinations`) and OUTDIR is locked (:class:`_OutdirLock`);
with ``resume``, the valid curve files of a previous run are found
(:func:`_resume_state`) and its stale temporaries removed.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import logging
import os
import re
import stat
from collections.abc import Mapping, Sequence
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX: no lock on OUTDIR
    fcntl = None  # type: ignore[assignment]

from ..errors import CurveFormatError, InputError, OutputFileError
from ..files import atomic_path, check_output_file, check_outputs
from ..spline import ImplicitBSpline
from .plan import BatchPlan, WorkUnit
from .results import COLUMNS, ItemResult, _message

__all__ = [
    "RESULTS_CSV",
    "RESULTS_JSONL",
    "LOCK_NAME",
    "EXTRA_OUTPUTS",
]

logger = logging.getLogger(__name__)


RESULTS_CSV = "results.csv"


RESULTS_JSONL = "results.jsonl"


#: The lock file a running batch holds (``fcntl.flock``) in OUTDIR; removed at the end.
LOCK_NAME = ".abff-batch.lock"


# Temporary files of atomic_path: ".<name>.<random>.tmp" (older) or ".<name>.<random>.tmp.<suffix>"
_TMP_PATTERN = re.compile(
    r"^\..+\.(json|csv|jsonl|png|vti|vtp)\.[A-Za-z0-9_]+\.tmp(\.(json|csv|jsonl|png|vti|vtp))?$"
)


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
            from ..interop.picture import draw_fit

            coords = curve.metadata.get("coordinates")
            draw_fit(curve, filename=target, y_down=coords == "pixel")
        else:
            from ..interop.vtk_files import write_vti, write_vtp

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


def _extras_error(row: ItemResult, kinds: Sequence[str], exc: BaseException) -> str:
    flags = ", ".join(_FLAGS.get(k, k) for k in kinds)
    return f"{row.output!r} is written, but not its {flags} output: {_message(exc)}"
