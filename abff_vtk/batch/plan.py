"""Planning a batch: inputs to work units (WorkUnit, BatchPlan, plan_batch), slices, output names.

A plan does no fitting and writes nothing: every input becomes one
:class:`WorkUnit` per picture (an image, a point file, one slice of a volume),
each with a file-name stem that is unique over the plan (:func:`sanitize_name`,
:func:`_unit_names`).  What a path holds is decided by
:func:`abff_vtk.io.input_kind`, the classifier every front door shares.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..files import check_input_file
from ..io import (
    IMAGE_SUFFIXES,
    POINT_SUFFIXES,
    VOLUME_SUFFIXES,
    Volume,
    has_input_suffix,
    input_kind,
    npy_shape,
    read_volume,
)

__all__ = [
    "SliceSelection",
    "WorkItem",
    "WorkUnit",
    "BatchPlan",
    "sanitize_name",
    "plan_batch",
]


_NAME_LIMIT = 80


_WINDOWS_RESERVED = {"con", "prn", "aux", "nul"} | {
    f"{p}{i}" for p in ("com", "lpt") for i in range(1, 10)
}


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
        if has_input_suffix(entry):
            entries.append(path)
    return entries or None


def _stamp(path: str) -> str | None:
    try:
        info = os.stat(path)
    except OSError:
        return None
    return f"{info.st_size}-{info.st_mtime_ns}"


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
        Image files; point files (``.csv``/``.txt``/``.xy``/``.dat``, or ``.npy``
        holding ``(N, 2)``); volumes (``.npy`` holding ``[z, y, x]``, ``.vti``,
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
        try:
            kind = input_kind(source)
        except InputError as exc:  # an unknown suffix, a .npy whose header cannot be read
            add(kind="error", source=source, stem=stem, error=str(exc))
            return
        if kind == "image":
            add(kind="image", source=source, stem=stem, path=source)
        elif kind == "points":
            add(kind="points", source=source, stem=stem, path=source)
        elif source.lower().endswith(".npy"):  # a 3-D array: read by the workers, memory-mapped
            try:
                shape = npy_shape(source)
            except InputError as exc:
                add(kind="error", source=source, stem=stem, error=str(exc))
                return
            add_volume_slices(source, stem, shape, kind="npy-volume", path=source)
        else:  # a volume file
            try:
                volume = read_volume(source)
            except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
                add(kind="error", source=source, stem=stem, error=str(exc))
                return
            data.append(volume)
            add_volume_slices(source, stem, volume.shape, kind="volume", data=len(data) - 1)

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
