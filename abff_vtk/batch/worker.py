"""The work of one unit, in a worker: read the picture, extract its contours, fit each one.

A points file's contour is fitted with the batch's fit options as given
(:func:`abff_vtk.fit`); a picture's contours (images, image arrays, volume
slices) as ``abff-vtk fit IMAGE`` fits them, each with
:func:`~abff_vtk.fitting.pictures.fit_picture_contour` (the picture's size
defaults, and a contour whose fit keeps an additional branch simplified
further), which needs the extraction result: it is kept from the extraction
to the fits of the unit, in the worker, and not sent back.

Also the initializer of the pool's worker processes: they ignore Ctrl-C and
exit with the batch (``PR_SET_PDEATHSIG`` on Linux, a watchdog thread
everywhere).  Everything here runs in the worker; nothing writes a file.
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ExtractionError, InputError
from ..extraction import extract_contours
from ..extraction.field import VolumeSide, volume_side
from ..fitting import fit
from ..io import VolumeSlice, read_image, too_many_pixels
from ..points import load_points
from .plan import WorkUnit
from .results import ItemResult, _message

_NO_CONTOUR = "no contour"


@dataclass(frozen=True)
class _Job:
    """Settings every task carries (small, picklable)."""

    fit_options: dict[str, Any]  # keyword arguments of fit() (but metadata)
    extraction_options: dict[str, Any]
    max_points: int
    max_pixels: int
    fingerprint: str  # of points files' fits
    # keyword arguments of fit_picture_contour (but extraction and index), see
    # options._picture_options; None: pictures are fitted as points are
    picture_options: dict[str, Any] | None = None
    picture_fingerprint: str | None = None

    def fingerprint_of(self, unit: WorkUnit) -> str:
        """The fingerprint of the options a unit's curves are made with (``resume`` compares it)."""
        if _is_picture(unit) and self.picture_fingerprint is not None:
            return self.picture_fingerprint
        return self.fingerprint


def _is_picture(unit: WorkUnit) -> bool:
    return unit.kind not in ("points", "points-array")


@dataclass(frozen=True)
class _Task:
    unit: WorkUnit
    payload: Any = None  # VolumeSlice or ndarray for data held by the caller
    done: frozenset[int] = frozenset()  # contours whose valid output exists (resume)
    side: VolumeSide | None = None  # of the caller's volume this slice is of, if decided


@functools.lru_cache(maxsize=8)
def _npy_side(path: str, stamp: str | None, level, invert) -> VolumeSide:
    """The level and side of a ``.npy`` volume, once per file (and options) in a process."""
    return volume_side(np.load(path, mmap_mode="r", allow_pickle=False), level=level, invert=invert)


def _slice_side(task: _Task, options: dict) -> VolumeSide | None:
    """The side a volume slice takes: decided for its whole volume (``None`` with a label)."""
    if options.get("label") is not None:
        return None
    if task.side is not None:
        return task.side
    unit = task.unit
    return _npy_side(unit.path, unit.stamp, options.get("level"), options.get("invert"))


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


def _pictures(task: _Task, job: _Job):
    """The contours of a unit (points, is_hole), the metadata to store with them, and the
    :class:`~abff_vtk.extraction.ExtractionResult` they come from (``None`` for points)."""
    unit = task.unit
    options = dict(job.extraction_options)
    if not _is_picture(unit):
        points = (
            load_points(unit.path)
            if unit.kind == "points"
            else np.asarray(task.payload, dtype=float)
        )
        return [(points, False)], {"source": unit.source, "coordinates": "input"}, None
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
            side = _slice_side(task, options)
        except ExtractionError:  # a constant volume: each slice says so (and is empty)
            side = None
        if side is not None:  # one level and one side for the whole volume
            options.pop("level", None)
            options.pop("invert", None)
        try:
            result = extract_contours(
                image,
                pixel_spacing=picture.pixel_spacing,
                origin=picture.origin,
                source=f"{unit.source} slice {axis}:{index}",
                side=side,
                **options,
            )
        except ExtractionError as exc:
            decided = options if side is None else {**options, "level": side.level,
                                                    "invert": side.invert}  # fmt: skip
            if _empty_slice(image, decided):
                raise _NoContour(str(exc)) from None
            raise
        result = replace(result, slice=(axis, int(index)))
    else:
        raise InputError(unit.error or f"cannot process a unit of kind {unit.kind!r}")
    return [(c.points, c.is_hole) for c in result], result.metadata(), result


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


def _fit_picture(extraction, k: int, options: Mapping[str, Any]):
    """Contour ``k`` of a picture fitted by :func:`~abff_vtk.fitting.pictures.fit_picture_contour`."""
    from ..fitting.pictures import fit_picture_contour

    options = dict(options)
    return fit_picture_contour(
        extraction, k, tolerance_px=options.pop("tolerance_px"), size=options.pop("size"),
        tolerance=options.pop("tolerance"), max_size=options.pop("max_size"),
        min_size=options.pop("min_size", None), **options,
    )  # fmt: skip


def _fit_item(
    unit: WorkUnit, k: int, count: int, points, is_hole: bool, meta, job: _Job, extraction=None
):
    """Fit one contour: ``(row, curve dict or None)``.

    With ``extraction`` (a picture's, and the job's ``picture_options``) the
    contour is fitted as :func:`_fit_picture` does, and the curve's ``batch``
    record gains the fidelity tolerance, the width of what was removed, the
    number of outlines fitted and the fit's notes; ``points`` is then the
    number of points fitted (those of the outlines left).
    """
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
    extra: dict[str, Any] = {}
    try:
        if extraction is not None and job.picture_options is not None:
            fitted = _fit_picture(extraction, k, job.picture_options)
            result = fitted.result
            n = int(sum(len(p) for p in fitted.points))
            extra = {
                "tolerance_px": float(job.picture_options["tolerance_px"]),
                "min_width_px": float(fitted.min_width),
                "outlines": len(fitted.points),
                "notes": [str(note) for note in result.report.notes],
            }
        else:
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
        "options": job.fingerprint_of(unit),
        "input": unit.stamp,
        **measures,
        **extra,
    }
    row = ItemResult(
        **base, status="done", points=n, time=seconds, output=unit.output_name(k), **measures
    )
    return row, curve


def _run_task(task: _Task, job: _Job) -> _Outcome:
    unit = task.unit
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        pictures, meta, extraction = _pictures(task, job)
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
        row, curve = _fit_item(unit, k, len(pictures), points, is_hole, meta, job, extraction)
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
