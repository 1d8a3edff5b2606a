"""Fault matrix of issue 12 ("Nothing lost, nothing crashes").

Usage::

    python benchmarks/fault_matrix.py docs/reliability.md [--jobs 2] [--only PATTERN]
                                                          [--keep DIR]

Every case of :data:`CASES` is built in a fresh temporary folder (points files,
images drawn with OpenCV/numpy, grey photographs from scikit-image's bundled
data when ``skimage`` imports, FIFOs, device nodes, hand-written NIfTI headers,
crafted PNG headers, sparse files, read-only and full file systems, TCP
listeners that never answer, ...) and run as a subprocess -- ``abff-vtk``'s
``main(argv)``, or the API case's Python code -- in its own session and
process group, with a 30 s timeout (the group is killed on timeout) and an
address-space cap of 4 GiB (so that a runaway allocation fails instead of
exhausting the machine).  By default each case is a fork of one process that
imported abff_vtk and loaded its compiled kernels once (:class:`Zygote`),
which saves 1-2 s of imports per case and keeps the whole run near 2.5
minutes on 2 cores; ``--no-fork`` runs every case as a fresh ``abff-vtk`` or
``python -c`` process instead (about 8 minutes).
Recorded per case: exit status, stdout/stderr, wall time, peak RSS, whether
any file that existed before the run changed or vanished (sha256, file type,
symlink target, device number), and which files the run left behind.

Each case declares what is right: ``"ok"`` (exit 0, or 3 for ``--strict``
cases, and its ``check`` holds), ``"error"`` (the project's own message --
a stderr line ``abff-vtk: error: ...``, or a batch's ``failed: ...`` rows --
with the declared exit status and no traceback), ``"any"`` (either, the check
applying to a success) or ``"warn"`` (an error, or exit 0 with a message
matching ``warn``). The outcome is the worst that applies, in this order:

``data loss``
    A file that existed before the run changed, vanished, or changed type (a
    device node or FIFO replaced by a regular file).
``hang``
    Still running after 30 s (or worker processes outlived a killed parent).
``traceback``
    A Python traceback on stderr, a crash by signal, or a batch row whose error
    is a non-project exception (``IndexError: ...``).
``resource exhaustion``
    A ``MemoryError``/allocation failure under the 4 GiB cap, or a peak RSS
    above the case's budget (an input that should have been refused from its
    header was decoded).
``silently wrong``
    Exit 0 where an error (or a warning) was required, or a stated property of
    the result fails (e.g. G = 0 for points scaled by 1e-300).
``partial output``
    A new file left after an error (or a temporary file left after success).
``wrongly refused``
    A clear error where a result was required.
``unclear error``
    A failure without traceback but without the project's message, or with
    the wrong exit status (1 for errors, 2 for usage errors).
``clear error``, ``ok``
    What the case expects.
``skipped``
    The case cannot run here (needs root, a mount, scikit-image), or its
    set-up failed (the message says which).

The script writes the Markdown report given on the command line, prints the
summary, and exits 0 whatever the outcomes (it is a report). ``CASES``,
:func:`run_case` and :data:`GOOD` are reused by ``tests/test_faults.py``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import fnmatch
import hashlib
import json
import os
import platform
import re
import resource
import shutil
import signal
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import zlib
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

TIMEOUT = 30.0
MEMORY_CAP = 4 << 30
RSS_BUDGET_MB = 2500.0
HASH_LIMIT = 64 << 20  # larger files are compared by size, inode and mtime

OUTCOMES = (
    "ok",
    "clear error",
    "traceback",
    "hang",
    "data loss",
    "partial output",
    "silently wrong",
    "resource exhaustion",
    "wrongly refused",
    "unclear error",
    "skipped",
)
GOOD = frozenset({"ok", "clear error"})
SEVERITY = (
    "data loss",
    "hang",
    "traceback",
    "resource exhaustion",
    "silently wrong",
    "partial output",
    "wrongly refused",
    "unclear error",
)
USAGE = (2,)
VALUE = (1, 2)  # a bad option value: an error (1) or a usage error (2) are both defensible

PROJECT_MESSAGE = re.compile(r"^abff-vtk(?: [a-z]+)?: error: ", re.M)
BATCH_FAILED = re.compile(r"^\s+failed: ", re.M)
FOREIGN = re.compile(
    r"^(?:[A-Za-z_][\w.]*\.)?(?:[A-Z]\w*(?:Error|Exception|Warning|Exit|Iteration)|error"
    r"|KeyboardInterrupt)(?::|$)"
)
MEMORY_MARKERS = re.compile(
    r"MemoryError|std::bad_alloc|Insufficient memory|Failed to allocate|Cannot allocate memory|"
    r"Unable to allocate|out of memory|OutOfMemory",
    re.I,
)
TEMPORARY = re.compile(r"(^\..*\.tmp|\.tmp$|\.tmp\.)")
ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False


# ----------------------------------------------------------------------------- data model
@dataclasses.dataclass
class Case:
    """One bad input or fault, and what the right reaction is."""

    id: str
    group: str
    title: str
    cli: list[str] | None = None  # arguments after ``abff-vtk``; {key} from the set-up's ctx
    api: str | None = None  # Python body run after API_PRELUDE (``emit(**values)`` reports)
    setup: Callable[[Path, dict], None] | None = None
    expect: str = "error"  # "ok" | "error" | "any" | "warn"
    exit: tuple[int, ...] = (1,)  # accepted exit statuses of an error
    ok_exit: int = 0
    check: Callable[[Run], str | None] | None = None  # problem with a success, or None
    warn: str | None = None
    allow: tuple[str, ...] = ()  # new files allowed after an error (globs, relative)
    mutable: tuple[str, ...] = ()  # pre-existing files the run may rewrite (globs)
    needs: tuple[str, ...] = ()  # "root", "mount", "skimage"
    runner: Callable[[Case, Path, dict], Run] | None = None
    idle: bool = False  # blocks without using the CPU (FIFO, silent listener)
    quick: bool = False  # in the fast subset of tests/test_faults.py
    rss_mb: float = RSS_BUDGET_MB
    timeout: float = TIMEOUT  # seconds before the case counts as a hang
    batch: bool = False  # batch "failed:" rows count as the project's message
    show: str | None = None  # the command as shown in the report

    @property
    def command(self) -> str:
        if self.show:
            return self.show
        if self.cli is not None:
            return "abff-vtk " + " ".join(self.cli)
        body = "; ".join(ln.strip() for ln in (self.api or "").strip().splitlines())
        return f"python -c '{body}'"

    @property
    def expectation(self) -> str:
        if self.expect == "ok":
            return f"ok (exit {self.ok_exit})"
        codes = "/".join(str(c) for c in self.exit)
        if self.expect == "error":
            return f"error (exit {codes})"
        if self.expect == "warn":
            return f"error (exit {codes}) or warning"
        return f"ok or error (exit {codes})"


@dataclasses.dataclass
class Run:
    """What happened when a case ran."""

    case: Case
    folder: Path
    ctx: dict
    exit: int | None = None
    stdout: str = ""
    stderr: str = ""
    seconds: float = 0.0
    timed_out: bool = False
    rss_mb: float = 0.0
    forced: tuple[str, str] | None = None  # (outcome, message) from a custom runner
    notes: list[str] = dataclasses.field(default_factory=list)

    def path(self, name: str) -> Path:
        return self.folder / name

    def result(self) -> dict:
        """The ``emit(...)`` values of an API case (last RESULT line)."""
        for line in reversed(self.stdout.splitlines()):
            if line.startswith("RESULT "):
                return json.loads(line[7:])
        return {}

    def summary(self) -> Any:
        """The ``--json`` summary printed by ``fit``/``eval``."""
        text = self.stdout
        start = min((i for i in (text.find("{"), text.find("[")) if i >= 0), default=-1)
        return json.loads(text[start:]) if start >= 0 else None


@dataclasses.dataclass
class Result:
    case: Case
    outcome: str
    message: str
    exit: int | None
    seconds: float
    rss_mb: float
    notes: list[str]


# ----------------------------------------------------------------------------- builders
def circle(count=200, radius=1.0, centre=(0.0, 0.0), turns=1):
    t = 2 * np.pi * np.arange(count * turns) / count
    return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]


def write_csv(path: Path, points) -> None:
    with open(path, "w", encoding="ascii") as fh:
        fh.write("x,y\n")
        fh.writelines(f"{float(x)!r},{float(y)!r}\n" for x, y in np.asarray(points))


def disc_image(size=160, radius=50, centre=None, value=255, dtype=np.uint8) -> np.ndarray:
    import cv2

    image = np.zeros((size, size), dtype)
    c = (size // 2, size // 2) if centre is None else centre
    cv2.circle(image, c, radius, int(value), -1, lineType=cv2.LINE_8)
    return image


def salt_pepper(image: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = image.copy()
    hit = rng.random(image.shape) < fraction
    out[hit] = rng.choice(np.array([0, 255], image.dtype), size=int(hit.sum()))
    return out


def imwrite(path: Path, image) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise RuntimeError(f"cv2.imwrite failed for {path}")


def base_curve(order=3, n=12, m=12, radius=1.0, extra_oval=False) -> dict:
    """``x^2 + y^2 - r^2`` held exactly by a quadratic spline (blossom coefficients)."""
    kx = np.linspace(-2.0, 2.0, n + order)
    ky = np.linspace(-2.0, 2.0, m + order)
    c = (kx[1 : n + 1] * kx[2 : n + 2])[None, :] + (ky[1 : m + 1] * ky[2 : m + 2])[:, None]
    c = c - radius**2
    if extra_oval:
        c[0:3, 0:3] = -1.0  # a second, separate negative region near a corner
    return {
        "format": "abff-vtk.implicit-bspline",
        "version": 1,
        "order": order,
        "knots_x": kx.tolist(),
        "knots_y": ky.tolist(),
        "coefficients": c.tolist(),
        "domain": [kx[order - 1], kx[n], ky[order - 1], ky[m]],
    }


def write_json(path: Path, doc, **kw) -> None:
    path.write_text(json.dumps(doc, **kw), encoding="utf-8")


def npy_header(shape, dtype="<f8") -> bytes:
    header = {"descr": dtype, "fortran_order": False, "shape": tuple(shape)}
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text = text + b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text


def sparse_npy(path: Path, shape, dtype="<f8") -> None:
    head = npy_header(shape, dtype)
    size = len(head) + int(np.prod(shape)) * np.dtype(dtype).itemsize
    with open(path, "wb") as fh:
        fh.write(head)
        fh.truncate(size)


def sparse_file(path: Path, size: int, head: bytes = b"") -> None:
    with open(path, "wb") as fh:
        fh.write(head)
        fh.truncate(size)


def nifti(path: Path, data: np.ndarray, spacing=(1.0, 1.0, 1.0, 1.0)) -> None:
    """A minimal NIfTI-1 single file; ``data`` is indexed [x, y, z(, t)] (x fastest on disk)."""
    data = np.asarray(data)
    codes = {
        np.dtype(np.uint8): (2, 8),
        np.dtype(np.int16): (4, 16),
        np.dtype(np.float32): (16, 32),
    }
    datatype, bitpix = codes[data.dtype]
    dims = [data.ndim, *data.shape] + [1] * (7 - data.ndim)
    header = bytearray(348)
    struct.pack_into("<i", header, 0, 348)
    header[38:39] = b"r"
    struct.pack_into("<8h", header, 40, *dims)
    struct.pack_into("<hh", header, 70, datatype, bitpix)
    struct.pack_into("<8f", header, 76, 1.0, *spacing, 0.0, 0.0, 0.0)
    struct.pack_into("<f", header, 108, 352.0)
    struct.pack_into("<f", header, 112, 1.0)  # scl_slope
    header[123] = 2  # xyzt_units: mm
    header[344:348] = b"n+1\x00"
    with open(path, "wb") as fh:
        fh.write(bytes(header) + b"\x00" * 4)
        fh.write(np.asfortranarray(data).tobytes(order="F"))


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + kind
        + data
        + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


_SHARED: dict[str, Path] = {}
_SHARED_LOCK = threading.Lock()


def shared(name: str, make: Callable[[Path], None]) -> Path:
    """A file built once per run (in the run's shared folder) and hard-linked into cases."""
    with _SHARED_LOCK:
        if name not in _SHARED:
            folder = Path(os.environ["FAULT_MATRIX_SHARED"])
            target = folder / name
            make(target)
            _SHARED[name] = target
        return _SHARED[name]


def huge_png(path: Path, side: int = 30000) -> None:
    """A valid 8-bit grey PNG of side x side zeros (about 0.9 MB): 900 M pixels."""
    comp = zlib.compressobj(6)
    row = b"\x00" * (side + 1)
    parts = [comp.compress(row) for _ in range(side)]
    parts.append(comp.flush())
    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr)
    data += png_chunk(b"IDAT", b"".join(parts)) + png_chunk(b"IEND", b"")
    path.write_bytes(data)


def claimed_png(path: Path, side: int = 30000) -> None:
    """A real 1 x 1 PNG whose IHDR is patched to claim side x side (CRC recomputed)."""
    import cv2

    ok, buf = cv2.imencode(".png", np.zeros((1, 1), np.uint8))
    data = bytearray(buf.tobytes())
    struct.pack_into(">II", data, 16, side, side)
    struct.pack_into(">I", data, 29, zlib.crc32(bytes(data[12:29])) & 0xFFFFFFFF)
    path.write_bytes(bytes(data))


def link_shared(d: Path, name: str, source: Path) -> None:
    try:
        os.link(source, d / name)
    except OSError:
        shutil.copyfile(source, d / name)


def skimage_picture(name: str) -> np.ndarray:
    import skimage.data

    image = getattr(skimage.data, name)()
    if image.ndim == 3:
        image = image[..., ::-1][..., :3].copy()  # RGB -> BGR
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    return image


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listener(ctx: dict, mode: str) -> None:
    """A TCP listener on loopback (in a thread) that never answers, or answers garbage."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(64)
    srv.settimeout(0.2)
    stop = threading.Event()
    conns: list[socket.socket] = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conns.append(conn)
            if mode == "garbage":
                try:
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" * 50)
                    conn.close()
                except OSError:
                    pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    ctx["port"] = srv.getsockname()[1]

    def close():
        stop.set()
        thread.join(2)
        srv.close()
        for c in conns:
            try:
                c.close()
            except OSError:
                pass

    ctx["cleanup"].append(close)


def mount_readonly(d: Path, ctx: dict, name: str = "ro", content: dict | None = None) -> None:
    folder = d / name
    folder.mkdir()
    for key, value in (content or {}).items():
        (folder / key).write_bytes(value)
    _mount(ctx, ["mount", "--bind", str(folder), str(folder)], folder)
    _mount(ctx, ["mount", "-o", "remount,ro,bind", str(folder), str(folder)], None)


def mount_full(d: Path, ctx: dict, name: str = "full", size_kb=64, fill_kb=None) -> None:
    folder = d / name
    folder.mkdir()
    _mount(ctx, ["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(folder)], folder)
    filler = folder / "filler.bin"
    with open(filler, "wb") as fh:
        try:
            fh.write(b"\xff" * ((fill_kb or size_kb) * 1024))
            fh.flush()
        except OSError:  # ENOSPC: the disk is full, as intended
            pass


def _mount(ctx: dict, argv: list[str], unmount: Path | None) -> None:
    if not ROOT:
        raise Skip("needs root to mount")
    proc = subprocess.run(argv, capture_output=True, text=True)
    if proc.returncode != 0:
        raise Skip(f"mount failed: {proc.stderr.strip()}")
    if unmount is not None:
        ctx["cleanup"].insert(0, lambda: subprocess.run(["umount", "-l", str(unmount)]))


class Skip(Exception):
    """The case cannot run on this machine."""


def mknod_char(path: Path) -> None:
    if not ROOT:
        raise Skip("needs root for mknod")
    os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # like /dev/null


def unix_socket(path: Path, ctx: dict) -> None:
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    ctx["cleanup"].append(s.close)


# ----------------------------------------------------------------------------- checks
def strict_json(path: Path):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def curve_eval(doc: dict, points) -> np.ndarray:
    """f at the points, from the curve JSON, with SciPy's B-spline basis (independent code)."""
    from scipy.interpolate import BSpline

    k = int(doc["order"])
    kx = np.asarray(doc["knots_x"], float)
    ky = np.asarray(doc["knots_y"], float)
    c = np.asarray(doc["coefficients"], float)
    pts = np.asarray(points, float)
    bx = BSpline.design_matrix(pts[:, 0], kx, k - 1, extrapolate=True).toarray()
    by = BSpline.design_matrix(pts[:, 1], ky, k - 1, extrapolate=True).toarray()
    return np.einsum("ns,st,nt->n", by, c, bx)


def ring_problem(doc: dict, centre, radius: float, tol: float = 0.15) -> str | None:
    """None when f < 0 inside, > 0 outside and changes sign within tol*radius of the circle."""
    centre = np.asarray(centre, float)
    x0, x1, y0, y1 = (float(v) for v in doc["domain"])
    for a in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        u = np.array([np.cos(a), np.sin(a)])
        # stay inside the domain (outside it f is an extrapolation, not the curve)
        reach = min(
            ((x1 if u[0] > 0 else x0) - centre[0]) / (radius * u[0])
            if abs(u[0]) > 1e-12
            else np.inf,
            ((y1 if u[1] > 0 else y0) - centre[1]) / (radius * u[1])
            if abs(u[1]) > 1e-12
            else np.inf,
        )
        s = np.linspace(0.3, min(1.6, 0.999 * reach), 151)
        if s[-1] <= 1.02:
            return f"the curve's domain ends {s[-1]:.2f} x the radius from the centre"
        ray = centre + radius * s[:, None] * u
        f = curve_eval(doc, ray)
        if not np.all(np.isfinite(f)):
            return "the curve evaluates to NaN/inf near the shape"
        change = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
        if f[0] >= 0 or f[-1] <= 0 or not len(change):
            return "the curve's zero set does not surround the shape (f has the wrong signs)"
        r = s[change[0]]
        if abs(r - 1) > tol:
            return f"the zero set crosses a ray at {r:.2f} x the radius (expected 1 +- {tol})"
    return None


def check_curve_file(name: str, centre=None, radius=None, tol=0.15) -> Callable[[Run], str | None]:
    def check(run: Run) -> str | None:
        path = run.path(name)
        if not path.is_file():  # several contours: NAME_0.json is the first (the outline)
            path = run.path(name).with_name(f"{Path(name).stem}_0{Path(name).suffix}")
        if not path.is_file():
            return f"exit 0 but {name} was not written"
        name_ = path.name
        try:
            doc = strict_json(path)
        except ValueError as exc:
            return f"{name_} is not valid JSON: {exc}"
        values = np.asarray(doc.get("coefficients", []), float)
        if values.size == 0 or not np.all(np.isfinite(values)):
            return f"{name_} holds non-finite or no coefficients"
        if centre is not None:
            return ring_problem(doc, centre, radius, tol)
        return None

    return check


def check_measures(name: str, centre, radius, *, rel=1e-2) -> Callable[[Run], str | None]:
    """A fit of a circle: the reported G, RMS, max are positive, finite and small."""
    curve_check = check_curve_file(name, centre, radius)

    def check(run: Run) -> str | None:
        try:
            s = run.summary()
        except ValueError as exc:
            return f"--json output is not JSON: {exc}"
        s = s[0] if isinstance(s, list) else s
        if not isinstance(s, dict):
            return "no --json summary on stdout"
        for key in ("G", "rms", "max"):
            v = s.get(key)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                return f"reported {key} = {v!r} (must be a positive finite number)"
        if s["rms"] > rel * radius or s["max"] > 10 * rel * radius:
            return f"reported RMS {s['rms']:.3g} for a circle of radius {radius:.3g}"
        return curve_check(run)

    return check


def check_rms(
    limit: float, also: Callable[[Run], str | None] | None = None
) -> Callable[[Run], str | None]:
    """Every fitted contour's reported RMS is at most ``limit`` (input units), or a note says why."""

    def check(run: Run) -> str | None:
        worst = 0.0
        for line in run.stdout.splitlines():
            m = re.search(r"RMS=([-+0-9.eE]+|nan|inf)", line)
            if m:
                worst = max(worst, float(m.group(1)) if m.group(1) not in ("nan",) else np.inf)
        if worst > limit and "note:" not in run.stdout + run.stderr:
            return f"reported RMS {worst:.3g} (more than {limit:g}) and no note saying why"
        return also(run) if also else None

    return check


def check_result(predicate: Callable[[dict], str | None]) -> Callable[[Run], str | None]:
    def check(run: Run) -> str | None:
        values = run.result()
        if not values:
            return "exit 0 without a RESULT line"
        return predicate(values)

    return check


def read_table(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def batch_consistency(outdir: str, *, need_png=False, statuses=("done", "skipped")):
    """Rows that say done have their own file, holding their own curve (no collisions)."""

    def check(run: Run) -> str | None:
        out = run.path(outdir)
        table = out / "results.csv"
        if not table.is_file():
            return f"{outdir}/results.csv is missing"
        rows = read_table(table)
        written = [r for r in rows if r["status"] in statuses and r.get("output")]
        names = [r["output"] for r in written]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            return f"{len(dup)} output name(s) shared by several items: {', '.join(dup[:3])}"
        for r in written:
            path = out / r["output"]
            if not path.is_file():
                return f"row {r['source']} {r['slice']} says {r['status']} but {r['output']} is missing"
            meta = strict_json(path).get("metadata", {}).get("batch", {})
            if meta.get("source") != r["source"] or (meta.get("slice") or "") != (r["slice"] or ""):
                return (
                    f"{r['output']} holds the curve of {meta.get('source')} {meta.get('slice')}, "
                    f"not of {r['source']} {r['slice']}"
                )
            if need_png and not path.with_suffix(".png").is_file():
                return (
                    f"{r['output']} kept by --resume but {path.with_suffix('.png').name} not drawn"
                )
        files = sorted(p.name for p in out.glob("*_c[0-9][0-9].json"))
        if len(files) != len(set(names)):
            return f"the table lists {len(set(names))} curve files, the folder holds {len(files)}"
        return None

    return check


# ----------------------------------------------------------------------------- running
API_PRELUDE = """\
import json, math, sys
import numpy as np
import abff_vtk
from abff_vtk import ABFFOptions, AbffError, AFOptions, AutoSize, ImplicitBSpline
t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
CIRCLE = np.c_[0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t)]
def emit(**values):
    print("RESULT " + json.dumps(values, default=lambda v: float(v) if np.ndim(v) == 0 else np.asarray(v).tolist()))
try:
{body}
except AbffError as exc:
    print(f"abff-vtk: error: {{exc}} ({{type(exc).__name__}})", file=sys.stderr)
    sys.exit(1)
"""


def abff_command() -> list[str]:
    exe = Path(sys.executable).with_name("abff-vtk")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "abff_vtk.cli"]


def child_env() -> dict:
    env = dict(os.environ)
    for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(key, "1")
    env.pop("FAULT_MATRIX_SHARED", None)
    env["PYTHONUNBUFFERED"] = "1"
    env["TQDM_DISABLE"] = "1"
    return env


class Proc:
    """A subprocess in its own process group, capped at MEMORY_CAP bytes of address space."""

    def __init__(self, argv: list[str], cwd: Path, logs: Path, label: str, cap=MEMORY_CAP):
        logs.mkdir(parents=True, exist_ok=True)
        self.out_path, self.err_path = logs / f"{label}.out", logs / f"{label}.err"
        self.out, self.err = open(self.out_path, "wb"), open(self.err_path, "wb")
        self.start = time.monotonic()
        self.popen = subprocess.Popen(
            argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=self.out, stderr=self.err,
            env=child_env(), start_new_session=True,
        )  # fmt: skip
        self.pid = self.popen.pid
        try:
            resource.prlimit(self.pid, resource.RLIMIT_AS, (cap, cap))
        except (OSError, ValueError, AttributeError):
            pass
        self.code: int | None = None
        self.rss_mb = 0.0
        self.timed_out = False
        self.seconds = 0.0

    def poll(self) -> bool:
        if self.code is not None:
            return True
        pid, status, usage = os.wait4(self.pid, os.WNOHANG)
        if pid == 0:
            return False
        self._finish(status, usage)
        return True

    def _finish(self, status, usage) -> None:
        self.seconds = time.monotonic() - self.start
        self.code = os.waitstatus_to_exitcode(status)
        self.popen.returncode = self.code
        self.rss_mb = usage.ru_maxrss / 1024.0
        self.out.close()
        self.err.close()

    def wait(self, timeout: float = TIMEOUT) -> None:
        deadline = self.start + timeout
        while not self.poll():
            if time.monotonic() > deadline:
                self.timed_out = True
                self.kill_group()
                _, status, usage = os.wait4(self.pid, 0)
                self._finish(status, usage)
                return
            time.sleep(0.02)

    def kill_group(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    def group_alive(self) -> list[int]:
        return [p for p in _pids() if _pgrp(p) == self.pid and _state(p) not in ("Z", "X", None)]

    @property
    def stdout(self) -> str:
        return self.out_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")


ZYGOTE_SRC = r"""
import json, os, resource, select, signal, sys
import numpy
import abff_vtk, abff_vtk.cli, abff_vtk.extraction, abff_vtk.io, abff_vtk.points, abff_vtk.spline
for _name in ("abff_vtk.batch", "abff_vtk.interop.vtk_files", "abff_vtk.interop.picture", "scipy.spatial"):
    try:
        __import__(_name)
    except Exception:
        pass
# load the numba-compiled kernels once (no threads are started: fork stays safe)
try:
    _t = numpy.linspace(0, 2 * numpy.pi, 60, endpoint=False)
    _c = numpy.c_[numpy.cos(_t), numpy.sin(_t)]
    for _kw in ({}, {"order": 4}, {"method": "af"}, {"method": "dff"},
                {"options": abff_vtk.ABFFOptions("paper")}):
        _r = abff_vtk.fit(_c, size=9, **_kw)
        _r.curve(_c)
        _r.curve.gradient(_c)
except Exception:
    pass
_proto = os.fdopen(os.dup(1), "w", buffering=1)
_null = os.open(os.devnull, os.O_WRONLY)
os.dup2(_null, 1)


def _reply(**values):
    _proto.write(json.dumps(values) + "\n")
    _proto.flush()


def _child(req):
    os.setsid()
    resource.setrlimit(resource.RLIMIT_AS, (req["cap"], req["cap"]))
    os.chdir(req["cwd"])
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    os.dup2(os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 1)
    os.dup2(os.open(req["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
    _proto.close()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    # what the interpreter does for a script -- the exit status of SystemExit, a
    # traceback and status 1 for any other exception, non-daemon threads joined,
    # atexit handlers run, stdio flushed -- without the module teardown (0.6 s here)
    code = 0
    try:
        if req["kind"] == "cli":
            sys.argv = ["abff-vtk", *req["argv"]]
            sys.exit(abff_vtk.cli.main(req["argv"]))
        sys.argv = ["-c"]
        exec(compile(req["code"], "<string>", "exec"), {"__name__": "__main__"})
    except SystemExit as exc:
        if exc.code is None:
            code = 0
        elif isinstance(exc.code, int):
            code = exc.code
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:
        sys.excepthook(*sys.exc_info())
        code = 1
    try:
        import atexit, threading
        threading._shutdown()
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code & 0xFF)


_running = {}
_buffer = b""
_reply(ready=True)
while True:
    ready, _, _ = select.select([0], [], [], 0.02)
    if ready:
        data = os.read(0, 1 << 16)
        if not data:
            break
        _buffer += data
        while b"\n" in _buffer:
            line, _buffer = _buffer.split(b"\n", 1)
            req = json.loads(line)
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                _child(req)
            _running[pid] = req["id"]
            _reply(id=req["id"], pid=pid)
    while _running:
        try:
            pid, status, usage = os.wait4(-1, os.WNOHANG)
        except ChildProcessError:
            break
        if pid == 0:
            break
        ident = _running.pop(pid, None)
        if ident is not None:
            _reply(id=ident, status=status, maxrss=usage.ru_maxrss)
"""


class Zygote:
    """A Python process that has imported abff_vtk once and forks one child per case.

    Each child is a separate process in its own session and process group, with
    the address-space cap, the case folder as working directory and its own
    stdout/stderr files; it runs ``abff_vtk.cli.main(argv)`` (what the
    ``abff-vtk`` script runs) or the API case's code, and exits as a script
    would (an uncaught exception prints a traceback and exits 1).  This saves
    the 1-2 s of imports per case; ``--no-fork`` runs every case as a fresh
    ``abff-vtk`` / ``python -c`` process instead.
    """

    def __init__(self, logs: Path):
        logs.mkdir(parents=True, exist_ok=True)
        self.err = open(logs / "zygote.err", "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", ZYGOTE_SRC], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=self.err, env=child_env(), start_new_session=True,
        )  # fmt: skip
        self.lock = threading.Lock()
        self.waiting: dict[int, dict] = {}
        self.counter = 0
        self.ready = threading.Event()
        self.alive = True
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(180):
            self.close()
            raise RuntimeError("the zygote did not start within 180 s")

    def _read(self) -> None:
        for line in self.proc.stdout:
            msg = json.loads(line)
            if msg.get("ready"):
                self.ready.set()
                continue
            with self.lock:
                slot = self.waiting.get(msg["id"])
            if slot is None:
                continue
            slot.update(msg)
            (slot["started"] if "pid" in msg else slot["done"]).set()
        self.alive = False
        with self.lock:
            for slot in self.waiting.values():
                slot["started"].set()
                slot["done"].set()

    def spawn(self, request: dict) -> dict:
        with self.lock:
            self.counter += 1
            ident = self.counter
            slot = {"started": threading.Event(), "done": threading.Event()}
            self.waiting[ident] = slot
            self.proc.stdin.write((json.dumps({**request, "id": ident}) + "\n").encode())
            self.proc.stdin.flush()
        slot["t0"] = time.monotonic()
        slot["started"].wait(30)
        return slot

    def close(self) -> None:
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.err.close()


class ForkedProc(Proc):
    """The Proc interface over a child of the :class:`Zygote`."""

    def __init__(self, zygote: Zygote, request: dict, logs: Path, label: str):
        logs.mkdir(parents=True, exist_ok=True)
        self.out_path, self.err_path = logs / f"{label}.out", logs / f"{label}.err"
        self.start = time.monotonic()
        self.slot = zygote.spawn({**request, "out": str(self.out_path), "err": str(self.err_path)})
        if "pid" not in self.slot:
            raise RuntimeError("the zygote did not fork")
        self.pid = self.slot["pid"]
        self.code = None
        self.rss_mb = 0.0
        self.timed_out = False
        self.seconds = 0.0

    def poll(self) -> bool:
        if self.code is None and self.slot["done"].is_set():
            self._done()
        return self.code is not None

    def _done(self) -> None:
        self.seconds = time.monotonic() - self.start
        status = self.slot.get("status")
        self.code = os.waitstatus_to_exitcode(status) if status is not None else -9
        self.rss_mb = self.slot.get("maxrss", 0) / 1024.0

    def wait(self, timeout: float = TIMEOUT) -> None:
        if not self.slot["done"].wait(max(0.0, self.start + timeout - time.monotonic())):
            self.timed_out = True
            self.kill_group()
            self.slot["done"].wait(20)
        self._done()
        if self.timed_out:
            self.seconds = max(self.seconds, timeout)


_ZYGOTE: Zygote | None = None


def use_zygote(logs: Path | None) -> Zygote | None:
    """Start (or, with None, stop) the zygote that default_runner forks cases from."""
    global _ZYGOTE
    if _ZYGOTE is not None:
        _ZYGOTE.close()
        _ZYGOTE = None
    if logs is not None:
        _ZYGOTE = Zygote(logs)
    return _ZYGOTE


def _pids() -> list[int]:
    return [int(p) for p in os.listdir("/proc") if p.isdigit()]


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rfind(")") + 2 :].split()


def _state(pid: int) -> str | None:
    s = _stat(pid)
    return s[0] if s else None


def _pgrp(pid: int) -> int | None:
    s = _stat(pid)
    return int(s[2]) if s else None


def _ppid(pid: int) -> int | None:
    s = _stat(pid)
    return int(s[1]) if s else None


def descendants(pid: int) -> list[int]:
    found, frontier = [], [pid]
    table = {p: _ppid(p) for p in _pids()}
    while frontier:
        parent = frontier.pop()
        kids = [p for p, pp in table.items() if pp == parent]
        found += kids
        frontier += kids
    return found


def argv_of(case: Case, ctx: dict) -> list[str]:
    if case.cli is not None:
        return abff_command() + [a.format(**ctx) for a in case.cli]
    body = textwrap.indent(textwrap.dedent(case.api or "pass").strip("\n"), "    ")
    return [sys.executable, "-c", API_PRELUDE.format(body=body)]


def default_runner(case: Case, d: Path, ctx: dict) -> Run:
    zygote = _ZYGOTE
    if zygote is not None and zygote.alive:
        if case.cli is not None:
            request = {"kind": "cli", "argv": [a.format(**ctx) for a in case.cli]}
        else:
            request = {"kind": "api", "code": argv_of(case, ctx)[-1]}
        request.update(cwd=str(d), cap=MEMORY_CAP)
        proc: Proc = ForkedProc(zygote, request, ctx["logs"], case.id)
    else:
        proc = Proc(argv_of(case, ctx), d, ctx["logs"], case.id)
    proc.wait(case.timeout)
    run = Run(case, d, ctx, proc.code, proc.stdout, proc.stderr, proc.seconds, proc.timed_out,
              proc.rss_mb)  # fmt: skip
    left = proc.group_alive()
    deadline = time.monotonic() + 3.0
    while left and not proc.timed_out and time.monotonic() < deadline:
        time.sleep(0.1)
        left = proc.group_alive()
    if left and not proc.timed_out:
        names = ", ".join(sorted({_short_cmd(p) for p in left}))
        run.notes.append(
            f"{len(left)} process(es) of the case still running 3 s after it exited: {names}"
        )
    proc.kill_group()
    return run


def _short_cmd(pid: int) -> str:
    words = _cmdline(pid).split()
    text = " ".join(w if len(w) < 40 else "..." + w[-30:] for w in words[:4])
    return text[:90]


def snapshot(folder: Path) -> dict[str, tuple]:
    """Type and content stamp of every path under ``folder`` (symlinks not followed)."""
    out: dict[str, tuple] = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            try:
                st = os.lstat(path)
            except OSError:
                continue
            mode = st.st_mode
            if stat.S_ISLNK(mode):
                out[rel] = ("link", os.readlink(path))
            elif stat.S_ISDIR(mode):
                out[rel] = ("dir",)
            elif stat.S_ISREG(mode):
                if st.st_size <= HASH_LIMIT:
                    try:
                        with open(path, "rb") as fh:
                            digest = hashlib.sha256(fh.read()).hexdigest()
                    except OSError as exc:
                        digest = f"unreadable: {exc}"
                    out[rel] = ("file", digest)
                else:
                    out[rel] = ("file", st.st_size, st.st_ino, st.st_mtime_ns)
            elif stat.S_ISFIFO(mode):
                out[rel] = ("fifo", st.st_ino)
            elif stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
                out[rel] = ("device", st.st_rdev, st.st_ino)
            elif stat.S_ISSOCK(mode):
                out[rel] = ("socket", st.st_ino)
    return out


def _matches(rel: str, patterns) -> bool:
    return any(fnmatch.fnmatch(rel, p) for p in patterns)


def first_line(text: str) -> str:
    for line in text.splitlines():
        if line.strip():
            return line.strip()
    return ""


def traceback_line(text: str) -> str:
    """The exception line of the last traceback, with its innermost abff_vtk frame."""
    lines = text.splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith("Traceback (most recent call last)")]
    block = lines[starts[-1] + 1 :] if starts else lines
    where, exc = "", ""
    for ln in block:
        m = re.match(r'\s+File "(.*)", line (\d+), in (.*)', ln)
        if m:
            if "abff_vtk" in m.group(1):
                path = m.group(1)[m.group(1).rfind("abff_vtk") :]
                where = f"{path}:{m.group(2)} in {m.group(3)}"
            continue
        if ln and not ln.startswith((" ", "\t")) and not exc:
            exc = ln.strip()
    if not exc:
        exc = first_line(text)
    return f"{exc} [{where}]" if where else exc


def batch_rows(folder: Path) -> list[dict]:
    rows = []
    for table in folder.rglob("results.jsonl"):
        try:
            for line in table.read_text(encoding="utf-8").splitlines():
                if line.strip():
                    rows.append(json.loads(line))
        except (OSError, ValueError):
            continue
    return rows


def classify(case: Case, run: Run, before: dict, after: dict) -> tuple[str, str]:
    problems: dict[str, str] = {}

    def flag(outcome: str, message: str) -> None:
        problems.setdefault(outcome, message)

    # data loss: a pre-existing path changed, vanished, or changed type
    for rel, stamp in before.items():
        if stamp[0] == "dir" or _matches(rel, case.mutable):
            continue
        now = after.get(rel)
        if now is None:
            flag("data loss", f"{rel} vanished")
        elif now[0] != stamp[0]:
            flag("data loss", f"{rel} was a {stamp[0]}, is now a {now[0]}")
        elif now != stamp:
            flag("data loss", f"{rel} was overwritten")
    if run.forced:
        flag(*run.forced)
    err = run.stderr
    if run.timed_out:
        last = [ln for ln in (err + run.stdout).splitlines() if ln.strip()]
        flag(
            "hang",
            f"killed after {case.timeout:.0f} s"
            + (f"; last output: {last[-1].strip()[:120]}" if last else ", no output"),
        )
    if "Traceback (most recent call last)" in err:
        line = traceback_line(err)
        flag("resource exhaustion" if MEMORY_MARKERS.search(line) else "traceback", line)
    elif run.exit is not None and run.exit < 0 and not run.timed_out:
        sig = (
            signal.Signals(-run.exit).name
            if -run.exit in signal.Signals._value2member_map_
            else run.exit
        )
        flag("resource exhaustion" if MEMORY_MARKERS.search(err) else "traceback",
             f"killed by {sig}: {first_line(err)[:120]}")  # fmt: skip
    if case.batch:
        for row in batch_rows(run.folder):
            message = row.get("error") or ""
            if row.get("status") == "failed" and FOREIGN.match(message):
                kind = "resource exhaustion" if MEMORY_MARKERS.search(message) else "traceback"
                flag(
                    kind, f"batch row {row.get('source')} {row.get('slice') or ''}: {message[:160]}"
                )
                break
    if run.rss_mb > case.rss_mb:
        flag("resource exhaustion", f"peak RSS {run.rss_mb:.0f} MB (budget {case.rss_mb:.0f} MB)")
    if (MEMORY_MARKERS.search(err) and run.exit not in (0, None)
            and not PROJECT_MESSAGE.search(err)):  # fmt: skip
        flag(
            "resource exhaustion",
            first_line([ln for ln in err.splitlines() if MEMORY_MARKERS.search(ln)][0]),
        )

    new = [rel for rel in after if rel not in before and after[rel][0] != "dir"]
    temporaries = [rel for rel in new if TEMPORARY.search(os.path.basename(rel))]
    success = run.exit in (0, case.ok_exit) and not run.timed_out
    message_line = ""
    for line in err.splitlines():
        if PROJECT_MESSAGE.match(line) or (case.batch and BATCH_FAILED.match(line)):
            message_line = line.strip()
            break
    if success:
        if run.exit != case.ok_exit and case.expect == "ok":
            flag("silently wrong", f"exit {run.exit}; --strict should have exited {case.ok_exit}")
        elif case.expect == "error":
            flag(
                "silently wrong",
                f"exit {run.exit}: an error was required; {first_line(run.stdout)[:100]}",
            )
        elif case.expect == "warn" and not re.search(case.warn or "$^", err + run.stdout, re.I):
            flag("silently wrong", f"exit {run.exit} without a warning matching /{case.warn}/")
        elif case.expect == "ok" and run.exit == 0 and case.ok_exit != 0:
            flag("silently wrong", f"exit 0; expected {case.ok_exit}")
        if case.check is not None and "silently wrong" not in problems:
            try:
                problem = case.check(run)
            except Exception as exc:  # noqa: BLE001 - a check that cannot read the output
                problem = f"the output could not be checked: {type(exc).__name__}: {exc}"
            if problem:
                flag("silently wrong", problem)
        if temporaries:
            flag("partial output", f"temporary file(s) left: {', '.join(temporaries[:3])}")
    elif not run.timed_out:
        left = [rel for rel in new if not _matches(rel, case.allow) or rel in temporaries]
        if left:
            flag("partial output", f"left after exit {run.exit}: {', '.join(sorted(left)[:4])}")
        if message_line and case.expect == "ok":
            flag("wrongly refused", message_line)
        elif not message_line:
            flag(
                "unclear error",
                f"exit {run.exit} without an 'abff-vtk: error:' line: {first_line(err)[:140]}",
            )
        elif run.exit not in case.exit:
            flag(
                "unclear error",
                f"exit {run.exit}, expected {'/'.join(map(str, case.exit))}: {message_line[:140]}",
            )
    for outcome in SEVERITY:
        if outcome in problems:
            others = [f"{k}: {v}" for k, v in problems.items() if k != outcome]
            if others:
                run.notes.append("also " + "; ".join(others))
            return outcome, problems[outcome]
    if success:
        return "ok", first_line(run.stdout)[:160] or first_line(err)[:160]
    return "clear error", message_line


def run_case(case: Case, workdir: str | os.PathLike | None = None, keep: bool = False) -> Result:
    """Build the case in a fresh folder, run it, classify what happened."""
    base = Path(tempfile.mkdtemp(prefix=f"fault-{case.id}-", dir=workdir))
    d = base / "case"
    d.mkdir()
    ctx: dict[str, Any] = {"cleanup": [], "logs": base / "logs", "dir": str(d)}
    if not os.environ.get("FAULT_MATRIX_SHARED"):  # files built once and linked into cases
        os.environ["FAULT_MATRIX_SHARED"] = tempfile.mkdtemp(prefix="fault-shared-")
    try:
        try:
            if "root" in case.needs and not ROOT:
                raise Skip("needs root")
            if "skimage" in case.needs:
                try:
                    import skimage.data  # noqa: F401
                except ImportError as exc:
                    raise Skip(f"scikit-image is not installed: {exc}") from None
            if case.setup is not None:
                case.setup(d, ctx)
        except Skip as exc:
            return Result(case, "skipped", str(exc), None, 0.0, 0.0, [])
        except Exception as exc:  # noqa: BLE001 - a broken set-up is reported, not raised
            return Result(case, "skipped", f"set-up failed: {type(exc).__name__}: {exc}", None,
                          0.0, 0.0, [])  # fmt: skip
        before = snapshot(d)
        run = (case.runner or default_runner)(case, d, ctx)
        after = snapshot(d)
        if run.forced and run.forced[0] == "skipped":
            return Result(case, "skipped", run.forced[1], run.exit, run.seconds, run.rss_mb, [])
        outcome, message = classify(case, run, before, after)
        return Result(case, outcome, message, run.exit, run.seconds, run.rss_mb, run.notes)
    finally:
        for action in ctx["cleanup"]:
            try:
                action()
            except Exception:  # noqa: BLE001
                pass
        if not keep:
            shutil.rmtree(base, ignore_errors=True)


# ----------------------------------------------------------------------------- set-ups
def files(**spec: Callable[[Path], None] | bytes | str):
    """A set-up writing several files: name=bytes/str or name=callable(path)."""

    def setup(d: Path, ctx: dict) -> None:
        for name, what in spec.items():
            name = name.replace("__", ".").replace("_SLASH_", "/")
            path = d / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if callable(what):
                what(path)
            elif isinstance(what, bytes):
                path.write_bytes(what)
            else:
                path.write_text(what, encoding="utf-8")

    return setup


def chain(*steps: Callable[[Path, dict], None]):
    def setup(d: Path, ctx: dict) -> None:
        for step in steps:
            step(d, ctx)

    return setup


def at(name: str, make: Callable[[Path], None]):
    def step(d: Path, ctx: dict) -> None:
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        make(path)

    return step


def circle_csv(path: Path) -> None:
    write_csv(path, circle(200, 1.0))


def disc_png(path: Path) -> None:
    imwrite(path, disc_image())


def curve_json(path: Path) -> None:
    write_json(path, base_curve())


CIRCLE_AND_DISC = files(in__csv=circle_csv, img__png=disc_png)


def with_dirs(*names: str, afile: bool = False):
    def step(d: Path, ctx: dict) -> None:
        for n in names:
            (d / n).mkdir(parents=True, exist_ok=True)
        if afile:
            (d / "afile").write_text("not a folder\n")

    return step


def step_hardlink(src: str, dst: str):
    return lambda d, ctx: os.link(d / src, d / dst)


def step_symlink(target: str, name: str):
    return lambda d, ctx: os.symlink(target, d / name)


def step_fifo(name: str):
    return lambda d, ctx: os.mkfifo(d / name)


def step_mknod(name: str):
    return lambda d, ctx: mknod_char(d / name)


def step_socket(name: str):
    return lambda d, ctx: unix_socket(d / name, ctx)


def step_ro(name="ro"):
    return lambda d, ctx: mount_readonly(d, ctx, name)


def step_full(name="full", size_kb=64, fill_kb=None):
    return lambda d, ctx: mount_full(d, ctx, name, size_kb, fill_kb)


def step_shared(name: str, shared_name: str, make: Callable[[Path], None]):
    return lambda d, ctx: link_shared(d, name, shared(shared_name, make))


def step_listener(mode: str):
    return lambda d, ctx: listener(ctx, mode)


def step_run_cli(*args: str, timeout=120):
    """Run abff-vtk once as part of the set-up (e.g. a first batch before --resume)."""

    def step(d: Path, ctx: dict) -> None:
        proc = Proc(abff_command() + list(args), d, ctx["logs"], "setup")
        proc.wait(timeout)
        if proc.code != 0:
            raise RuntimeError(
                f"abff-vtk {' '.join(args)} exited {proc.code}: {first_line(proc.stderr)}"
            )

    return step


def step_dask_scheduler(d: Path, ctx: dict) -> None:
    port = free_port()
    argv = [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
            "--port", str(port), "--no-dashboard"]  # fmt: skip
    proc = Proc(argv, d.parent, ctx["logs"], "scheduler", cap=8 << 30)
    ctx["cleanup"].append(proc.kill_group)
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline:
        if proc.poll():
            raise RuntimeError(f"dask scheduler exited: {first_line(proc.stderr)}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            ctx["port"] = port
            time.sleep(0.5)
            return
        except OSError:
            time.sleep(0.3)
    raise RuntimeError("dask scheduler did not start within 40 s")


def shape_csv(name: str):
    def make(path: Path) -> None:
        from abff_vtk import load_shape

        write_csv(path, load_shape(name).points)

    return make


def multipage(path: Path) -> None:
    import cv2

    small, big = disc_image(radius=20), disc_image(radius=60)
    if not cv2.imwritemulti(str(path), [small, big]):
        raise RuntimeError("cv2.imwritemulti failed")


def nifti_volume(frames: int):
    """[x, y, z(, t)] uint8 ball slices; frame t has radius 12 + 16 t (frames tell apart)."""

    def make(path: Path) -> None:
        x, y = np.mgrid[0:64, 0:64]
        vols = []
        for t in range(max(1, frames)):
            r = 12 + 16 * t
            plane = ((x - 31.5) ** 2 + (y - 31.5) ** 2 <= r * r).astype(np.uint8) * 255
            vols.append(np.repeat(plane[:, :, None], 4, axis=2))
        data = np.stack(vols, axis=3) if frames > 1 else vols[0]
        nifti(path, data)

    return make


def collision_volume(path: Path) -> None:
    vol = np.stack([disc_image(64, 12 + 6 * k) for k in range(3)]).astype(np.float32)
    np.save(path, vol)


def empty_slices_volume(path: Path) -> None:
    vol = np.zeros((3, 64, 64), np.float32)
    vol[1] = disc_image(64, 20)
    np.save(path, vol)


def figure_eight(path: Path) -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    write_csv(path, np.c_[np.sin(t), np.sin(t) * np.cos(t)])


def bow_tie(path: Path) -> None:
    corners = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)
    pts = [corners[i] + s * (corners[(i + 1) % 4] - corners[i])
           for i in range(4) for s in np.linspace(0, 1, 50, endpoint=False)]  # fmt: skip
    write_csv(path, np.array(pts))


def twice_round(path: Path) -> None:
    write_csv(path, circle(150, 1.0, turns=2))


def big_grid_curve(path: Path) -> None:
    """A 5 x 300000 curve file (about 3 MB): mostly 1, a few negative coefficients."""
    m, n, k = 5, 300000, 3
    with open(path, "w", encoding="ascii") as fh:
        fh.write('{"format": "abff-vtk.implicit-bspline", "version": 1, "order": 3, ')
        fh.write('"knots_x": [' + ",".join(str(i) for i in range(n + k)) + "], ")
        fh.write('"knots_y": [' + ",".join(str(i) for i in range(m + k)) + "], ")
        rows = []
        for s in range(m):
            row = ["1"] * n
            if s == 2:
                row[100:104] = ["-1"] * 4
            rows.append("[" + ",".join(row) + "]")
        fh.write('"coefficients": [' + ",".join(rows) + "], ")
        fh.write(f'"domain": [2, {n}, 2, {m}]}}')


def big_grid_points(path: Path) -> None:
    write_csv(path, circle(100, 1.0, (102.0, 3.5)))


def curve_variant(mutate: Callable[[dict], Any], raw: Callable[[str], str] | None = None):
    def make(path: Path) -> None:
        doc = base_curve()
        result = mutate(doc)
        doc = doc if result is None else result
        text = json.dumps(doc)
        path.write_text(raw(text) if raw else text, encoding="utf-8")

    return make


def _set(key, value):
    def mutate(doc):
        doc[key] = value

    return mutate


def _coef_strings(doc):
    doc["coefficients"] = [[repr(v) for v in row] for row in doc["coefficients"]]


def _knot_strings(doc):
    doc["knots_x"] = [str(v) for v in doc["knots_x"]]


def _huge_integer(text: str) -> str:
    return text.replace('"coefficients": [[', '"coefficients": [[' + "9" * 5000 + ", ", 1)


def _nan_coef(text: str) -> str:
    return text.replace('"coefficients": [[', '"coefficients": [[NaN, ', 1)


def _drop_first_coef(doc):
    doc["coefficients"][0] = doc["coefficients"][0][1:]  # the NaN replaces it in the raw text


def noisy_disc(fraction: float, seed: int) -> Callable[[Path], None]:
    return lambda path: imwrite(path, salt_pepper(disc_image(), fraction, seed))


def scaled_circle_csv(scale: float = 1.0, offset: float = 0.0, radius: float = 1.0):
    return lambda path: write_csv(path, circle(200, radius) * scale + offset)


# ----------------------------------------------------------------------------- the cases
CASES: list[Case] = []


def case(**kw) -> Case:
    c = Case(**kw)
    if any(other.id == c.id for other in CASES):
        raise ValueError(f"duplicate case id {c.id}")
    CASES.append(c)
    return c


# --- 1. outputs never destroy anything ----------------------------------------------
G = "outputs"
case(
    id="out-fit-o-is-input",
    group=G,
    title="fit in.csv -o in.csv",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "in.csv"],
    quick=True,
)
case(
    id="out-png-is-input",
    group=G,
    title="fit img.png --png img.png",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "img.png", "-o", "c.json", "--png", "img.png"],
)
case(
    id="out-extract-o-is-input",
    group=G,
    title="extract img.png -o img.png",
    setup=CIRCLE_AND_DISC,
    cli=["extract", "img.png", "-o", "img.png"],
    quick=True,
)
case(
    id="out-fit-image-o-is-input",
    group=G,
    title="fit img.png -o img.png",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "img.png", "-o", "img.png"],
)
case(
    id="out-vtp-is-input",
    group=G,
    title="--vtp is the input",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--vtp", "in.csv"],
)
case(
    id="out-vtk-is-input",
    group=G,
    title="--vtk is the input",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--vtk", "in.csv"],
)
case(
    id="out-hardlink-of-input",
    group=G,
    title="-o is a hard link of the input (same inode)",
    setup=chain(CIRCLE_AND_DISC, step_hardlink("in.csv", "alias.json")),
    mutable=("alias.json",),
    cli=["fit", "in.csv", "-o", "alias.json"],
)
case(
    id="out-symlink-to-input",
    group=G,
    title="-o is a symlink to the input",
    setup=chain(CIRCLE_AND_DISC, step_symlink("in.csv", "alias.json")),
    mutable=("alias.json",),
    cli=["fit", "in.csv", "-o", "alias.json"],
)
case(
    id="out-two-outputs-same",
    group=G,
    title="-o and --png name the same file",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--png", "c.json"],
)
case(
    id="out-chardev",
    group=G,
    title="-o is a character device (mknod 1,3)",
    needs=("root",),
    setup=chain(CIRCLE_AND_DISC, step_mknod("dev.json")),
    cli=["fit", "in.csv", "-o", "dev.json"],
)
case(
    id="out-chardev-png",
    group=G,
    title="--png is a character device",
    needs=("root",),
    setup=chain(CIRCLE_AND_DISC, step_mknod("dev.png")),
    cli=["fit", "in.csv", "-o", "c.json", "--png", "dev.png"],
)
case(
    id="out-chardev-extract",
    group=G,
    title="extract -o a character device",
    needs=("root",),
    setup=chain(CIRCLE_AND_DISC, step_mknod("dev.csv")),
    cli=["extract", "img.png", "-o", "dev.csv"],
)
case(
    id="out-chardev-vtp",
    group=G,
    title="--vtp is a character device",
    needs=("root",),
    setup=chain(CIRCLE_AND_DISC, step_mknod("dev.vtp")),
    cli=["fit", "in.csv", "-o", "c.json", "--vtp", "dev.vtp"],
)
case(
    id="out-fifo",
    group=G,
    title="-o is a FIFO",
    idle=True,
    setup=chain(CIRCLE_AND_DISC, step_fifo("out.json")),
    cli=["fit", "in.csv", "-o", "out.json"],
)
case(
    id="out-socket",
    group=G,
    title="-o is a UNIX socket",
    setup=chain(CIRCLE_AND_DISC, step_socket("out.json")),
    cli=["fit", "in.csv", "-o", "out.json"],
)
case(
    id="out-missing-folder",
    group=G,
    title="-o in a missing folder (made when the curve is written)",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "nodir/c.json"],
    expect="ok",
    quick=True,
    check=lambda run: None if run.path("nodir/c.json").is_file() else "nodir/c.json missing",
)
case(
    id="out-missing-folder-png",
    group=G,
    title="--png in a missing folder (made when the picture is written)",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--png", "nodir/p.png"],
    expect="ok",
    check=lambda run: None if run.path("nodir/p.png").is_file() else "nodir/p.png missing",
)
case(
    id="out-missing-folder-vtk",
    group=G,
    title="--vtk in a missing folder (made)",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--vtk", "nodir/f.vti"],
    expect="ok",
    check=lambda run: None if run.path("nodir/f.vti").is_file() else "nodir/f.vti missing",
)
case(
    id="out-missing-folder-vtp",
    group=G,
    title="--vtp in a missing folder (made)",
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--vtp", "nodir/c.vtp"],
    expect="ok",
    check=lambda run: None if run.path("nodir/c.vtp").is_file() else "nodir/c.vtp missing",
)
case(
    id="out-extract-missing-folder",
    group=G,
    title="extract -o in a missing folder (made)",
    setup=CIRCLE_AND_DISC,
    cli=["extract", "img.png", "-o", "nodir/p.csv"],
    expect="ok",
    check=lambda run: None if run.path("nodir/p.csv").is_file() else "nodir/p.csv missing",
)
case(
    id="out-shape-missing-folder",
    group=G,
    title="shape -o in a missing folder (made)",
    cli=["shape", "cncv1", "-o", "nodir/c.csv"],
    expect="ok",
    check=lambda run: None if run.path("nodir/c.csv").is_file() else "nodir/c.csv missing",
)
case(
    id="out-parent-is-file",
    group=G,
    title="-o under a regular file",
    setup=chain(CIRCLE_AND_DISC, with_dirs(afile=True)),
    cli=["fit", "in.csv", "-o", "afile/c.json"],
)
case(
    id="out-parent-is-file-png",
    group=G,
    title="--png under a regular file",
    setup=chain(CIRCLE_AND_DISC, with_dirs(afile=True)),
    cli=["fit", "in.csv", "-o", "c.json", "--png", "afile/p.png"],
)
case(
    id="out-is-folder",
    group=G,
    title="-o is an existing folder",
    setup=chain(CIRCLE_AND_DISC, with_dirs("adir")),
    cli=["fit", "in.csv", "-o", "adir"],
)
case(
    id="out-extract-is-folder",
    group=G,
    title="extract -o is an existing folder",
    setup=chain(CIRCLE_AND_DISC, with_dirs("adir")),
    cli=["extract", "img.png", "-o", "adir"],
)
case(
    id="out-readonly",
    group=G,
    title="-o in a read-only folder",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_ro()),
    cli=["fit", "in.csv", "-o", "ro/c.json"],
)
case(
    id="out-readonly-png",
    group=G,
    title="--png in a read-only folder (no JSON left)",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_ro()),
    cli=["fit", "in.csv", "-o", "c.json", "--png", "ro/p.png"],
)
case(
    id="out-readonly-vtp",
    group=G,
    title="--vtp in a read-only folder",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_ro()),
    cli=["fit", "in.csv", "-o", "c.json", "--vtp", "ro/c.vtp"],
)
case(
    id="out-readonly-extract",
    group=G,
    title="extract -o in a read-only folder",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_ro()),
    cli=["extract", "img.png", "-o", "ro/p.csv"],
)
case(
    id="out-full-disk",
    group=G,
    title="-o on a full disk (tmpfs 64k, filled)",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_full()),
    cli=["fit", "in.csv", "-o", "full/c.json"],
)
case(
    id="out-full-disk-vtk",
    group=G,
    title="--vtk on a nearly full disk (no JSON left)",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_full(size_kb=64, fill_kb=40)),
    cli=["fit", "in.csv", "-o", "c.json", "--vtk", "full/f.vti"],
)
case(
    id="out-full-disk-vtp",
    group=G,
    title="--vtp on a nearly full disk (no JSON left)",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_full(size_kb=16, fill_kb=12)),
    cli=["fit", "in.csv", "-o", "c.json", "--vtp", "full/c.vtp"],
)
case(
    id="out-full-disk-png",
    group=G,
    title="--png on a full disk (no JSON left)",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_full()),
    cli=["fit", "in.csv", "-o", "c.json", "--png", "full/p.png"],
)
case(
    id="out-full-disk-extract",
    group=G,
    title="extract -o on a full disk",
    needs=("mount",),
    setup=chain(CIRCLE_AND_DISC, step_full()),
    cli=["extract", "img.png", "-o", "full/p.csv"],
)
case(
    id="out-demo-existing-file",
    group=G,
    title="demo -o EXISTING_FILE",
    setup=chain(with_dirs(afile=True)),
    cli=["demo", "-o", "afile"],
    quick=True,
)
case(
    id="out-demo-readonly",
    group=G,
    title="demo -o a read-only folder",
    needs=("mount",),
    setup=step_ro(),
    cli=["demo", "-o", "ro"],
)


# --- 2. batch -------------------------------------------------------------------------
G = "batch"
COLLIDE = chain(
    at("scan.npy", collision_volume), at("scan_z0001.png", lambda p: imwrite(p, disc_image(64, 22)))
)
BATCH = ["--workers", "1", "-q", "--size", "11"]
case(
    id="batch-name-collision",
    group=G,
    title="scan.npy (3 slices) + scan_z0001.png",
    setup=COLLIDE,
    cli=["batch", "scan.npy", "scan_z0001.png", "-o", "out", *BATCH],
    expect="ok",
    check=batch_consistency("out"),
    batch=True,
    quick=True,
)
case(
    id="batch-name-collision-resume",
    group=G,
    title="the same, run again with --resume",
    setup=chain(COLLIDE, step_run_cli("batch", "scan.npy", "scan_z0001.png", "-o", "out", *BATCH)),
    cli=["batch", "scan.npy", "scan_z0001.png", "-o", "out", "--resume", *BATCH],
    expect="ok",
    check=batch_consistency("out"),
    batch=True,
    mutable=("out/*",),
    allow=("out/*",),
)
case(
    id="batch-input-named-results",
    group=G,
    title="an input named results.csv in OUTDIR",
    expect="any",
    batch=True,
    allow=("data/*",),
    setup=files(data_SLASH_results__csv=circle_csv, data_SLASH_disc__png=disc_png),
    cli=["batch", "data/results.csv", "data/disc.png", "-o", "data", *BATCH],
)
case(
    id="batch-resume-new-png",
    group=G,
    title="--resume with a new --png draws the kept items",
    setup=chain(
        files(a__png=disc_png, b__png=lambda p: imwrite(p, disc_image(radius=30))),
        step_run_cli("batch", "a.png", "b.png", "-o", "out", *BATCH),
    ),
    cli=["batch", "a.png", "b.png", "-o", "out", "--resume", "--png", *BATCH],
    expect="ok",
    check=batch_consistency("out", need_png=True),
    batch=True,
    mutable=("out/*",),
    allow=("out/*",),
)
case(
    id="batch-empty-slices",
    group=G,
    title="empty volume slices are skipped, not failed",
    setup=files(vol__npy=empty_slices_volume),
    cli=["batch", "vol.npy", "-o", "out", *BATCH],
    expect="ok",
    batch=True,
    allow=("out/*",),
    check=batch_consistency("out"),
)
case(
    id="batch-outdir-readonly",
    group=G,
    title="read-only OUTDIR",
    needs=("mount",),
    setup=chain(files(a__png=disc_png), step_ro()),
    cli=["batch", "a.png", "-o", "ro", *BATCH],
    batch=True,
)
case(
    id="batch-outdir-full",
    group=G,
    title="full OUTDIR (tmpfs)",
    needs=("mount",),
    setup=chain(files(a__png=disc_png, b__png=disc_png), step_full()),
    cli=["batch", "a.png", "b.png", "-o", "full", *BATCH],
    batch=True,
    allow=("full/*",),
)
case(
    id="batch-outdir-is-file",
    group=G,
    title="OUTDIR is a regular file",
    setup=chain(files(a__png=disc_png), with_dirs(afile=True)),
    cli=["batch", "a.png", "-o", "afile", *BATCH],
    batch=True,
)
case(
    id="batch-missing-input",
    group=G,
    title="an input that does not exist",
    cli=["batch", "nosuch.png", "-o", "out", *BATCH],
    batch=True,
    allow=("out/*",),
)
case(
    id="batch-noisy-discs",
    group=G,
    title="three salt-and-pepper discs",
    expect="any",
    setup=files(**{f"n{k}__png": noisy_disc(0.05, k) for k in range(3)}),
    cli=["batch", "n0.png", "n1.png", "n2.png", "-o", "out", *BATCH],
    batch=True,
    allow=("out/*",),
)
case(
    id="batch-photographs",
    group=G,
    title="grey photographs (camera, coins)",
    expect="any",
    needs=("skimage",),
    batch=True,
    allow=("out/*",),
    setup=files(
        camera__png=lambda p: imwrite(p, skimage_picture("camera")),
        coins__png=lambda p: imwrite(p, skimage_picture("coins")),
    ),
    cli=["batch", "camera.png", "coins.png", "-o", "out", *BATCH],
)
case(
    id="batch-fifo-input",
    group=G,
    title="a FIFO named pts.csv among the inputs",
    idle=True,
    setup=chain(files(a__png=disc_png), step_fifo("pts.csv")),
    batch=True,
    allow=("out/*",),
    cli=["batch", "a.png", "pts.csv", "-o", "out", *BATCH],
)
case(
    id="batch-huge-png",
    group=G,
    title="PNG header claiming 30000 x 30000",
    batch=True,
    setup=step_shared("huge.png", "huge.png", huge_png),
    allow=("out/*",),
    rss_mb=1200,
    cli=["batch", "huge.png", "-o", "out", *BATCH],
)
case(
    id="batch-sparse-volume",
    group=G,
    title="sparse .npy volume (1, 20000, 20000) float64",
    setup=files(vol__npy=lambda p: sparse_npy(p, (1, 20000, 20000))),
    batch=True,
    allow=("out/*",),
    rss_mb=1200,
    cli=["batch", "vol.npy", "-o", "out", *BATCH],
)
case(
    id="batch-multipage-tiff",
    group=G,
    title="multi-page TIFF",
    expect="warn",
    warn=r"page|frame",
    setup=files(mp__tif=multipage),
    batch=True,
    allow=("out/*",),
    cli=["batch", "mp.tif", "-o", "out", *BATCH],
)
case(
    id="batch-nifti-4d",
    group=G,
    title="4-D NIfTI",
    expect="warn",
    warn=r"4-?d|frame|time|volume",
    setup=files(scan__nii=nifti_volume(2)),
    batch=True,
    allow=("out/*",),
    cli=["batch", "scan.nii", "-o", "out", *BATCH],
)
case(
    id="batch-workers-zero",
    group=G,
    title="--workers 0",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "--workers", "0"],
    allow=("out/*",),
)
case(
    id="batch-chunk-zero",
    group=G,
    title="--chunk-size 0",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "--chunk-size", "0", *BATCH],
    allow=("out/*",),
)
case(
    id="batch-max-points-negative",
    group=G,
    title="--max-points -1",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "--max-points", "-1", *BATCH],
    allow=("out/*",),
)
case(
    id="batch-max-pixels-zero",
    group=G,
    title="--max-pixels 0",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "--max-pixels", "0", *BATCH],
    allow=("out/*",),
)
case(
    id="batch-slices-bad",
    group=G,
    title="--slices w",
    exit=VALUE,
    setup=files(vol__npy=collision_volume),
    cli=["batch", "vol.npy", "-o", "out", "--slices", "w", *BATCH],
    allow=("out/*",),
)
case(
    id="batch-size-zero",
    group=G,
    title="batch --size 0",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "--workers", "1", "-q", "--size", "0"],
    allow=("out/*",),
    batch=True,
)
case(
    id="batch-no-inputs",
    group=G,
    title="batch without inputs (usage)",
    exit=USAGE,
    cli=["batch", "-o", "out"],
)


def run_concurrent_batches(case: Case, d: Path, ctx: dict) -> Run:
    """Two batches with different inputs into one OUTDIR at once: no row may be lost."""
    procs = [
        Proc(
            abff_command() + ["batch", part, "-o", "out", *BATCH],
            d,
            ctx["logs"],
            f"{case.id}-{part}",
        )
        for part in ("a", "b")
    ]
    for p in procs:
        p.wait()
    run = Run(case, d, ctx, max((p.code or 0 for p in procs), key=abs),
              "\n".join(p.stdout for p in procs), "\n".join(p.stderr for p in procs),
              max(p.seconds for p in procs), any(p.timed_out for p in procs),
              max(p.rss_mb for p in procs))  # fmt: skip
    table = d / "out" / "results.csv"
    rows = read_table(table) if table.is_file() else []
    sources = {r["source"] for r in rows}
    for part, p in zip(("a", "b"), procs, strict=True):
        mine = {f"{part}/{k}.png" for k in range(3)}
        have = {m for m in mine if any(s.replace(os.sep, "/").endswith(m) for s in sources)}
        if p.code == 0 and have != mine:
            lost = sorted(mine - have)
            run.forced = (
                "data loss",
                f"batch {part}/ exited 0 but results.csv lost its row(s) {', '.join(lost)}",
            )
            break
        if p.code != 0 and not PROJECT_MESSAGE.search(p.stderr):
            run.forced = ("unclear error", f"batch {part}/ exited {p.code}: {first_line(p.stderr)}")
    if run.forced is None and all(p.code == 0 for p in procs):
        run.exit = 0
    return run


def concurrent_setup(d: Path, ctx: dict) -> None:
    for part in ("a", "b"):
        (d / part).mkdir()
        for k in range(3):
            imwrite(
                d / part / f"{k}.png", disc_image(radius=30 + 8 * k + (4 if part == "b" else 0))
            )


case(
    id="batch-concurrent-outdir",
    group=G,
    title="two batches into one OUTDIR at once",
    setup=concurrent_setup,
    runner=run_concurrent_batches,
    expect="any",
    batch=True,
    allow=("out/*",),
    show="abff-vtk batch a -o out & abff-vtk batch b -o out",
)


def run_kill_parent(case: Case, d: Path, ctx: dict) -> Run:
    """SIGKILL the batch parent while its workers run: the workers must exit too."""
    proc = Proc(abff_command() + ["batch", "in", "-o", "out", "--workers", "2", "-q", "--size", "33"],
                d, ctx["logs"], case.id)  # fmt: skip
    deadline = time.monotonic() + 20
    kids: list[int] = []
    while time.monotonic() < deadline and not proc.poll():
        kids = [k for k in descendants(proc.pid) if "python" in _cmdline(k)]
        if len(kids) >= 2:
            break
        time.sleep(0.2)
    run = Run(case, d, ctx)
    if proc.code is not None or len(kids) < 2:
        proc.wait()
        run.exit, run.stdout, run.stderr = proc.code, proc.stdout, proc.stderr
        run.forced = (
            ("skipped", "the batch finished before two workers were seen")
            if proc.code == 0
            else None
        )
        return run
    time.sleep(1.0)
    kids = descendants(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(4.0)
    alive = [k for k in kids if _state(k) not in (None, "Z", "X")]
    names = "; ".join(sorted({_short_cmd(k) for k in alive}))
    run.exit, run.stdout, run.stderr, run.seconds = 0, proc.stdout, proc.stderr, proc.seconds
    proc.kill_group()
    for k in alive:  # started by this case: make sure they are gone
        try:
            os.kill(k, signal.SIGKILL)
        except OSError:
            pass
    if alive:
        run.forced = (
            "hang",
            f"{len(alive)} process(es) still running 4 s after the parent was killed: {names}",
        )
    return run


def _cmdline(pid: int) -> str:
    try:
        return (
            Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        )
    except OSError:
        return ""


def many_discs(d: Path, ctx: dict) -> None:
    (d / "in").mkdir()
    for k in range(12):
        imwrite(d / "in" / f"{k:02d}.png", salt_pepper(disc_image(200, 60 + k), 0.0, k))


case(
    id="batch-workers-die-with-parent",
    group=G,
    title="SIGKILL the parent: workers exit",
    setup=many_discs,
    runner=run_kill_parent,
    expect="ok",
    mutable=("out/*",),
    allow=("out/*",),
    show="abff-vtk batch in -o out --workers 2 & kill -9 PARENT",
)


# --- 3. Dask -------------------------------------------------------------------------------
G = "dask"
case(
    id="dask-silent-tcp",
    group=G,
    title="tcp:// listener that never answers",
    idle=True,
    setup=chain(files(a__png=disc_png), step_listener("silent")),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "tcp://127.0.0.1:{port}"],
    show="abff-vtk batch a.png -o out --scheduler tcp://127.0.0.1:PORT (silent)",
    allow=("out/*",),
)
case(
    id="dask-garbage-tcp",
    group=G,
    title="tcp:// listener that answers HTTP garbage",
    idle=True,
    setup=chain(files(a__png=disc_png), step_listener("garbage")),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "tcp://127.0.0.1:{port}"],
    show="abff-vtk batch a.png -o out --scheduler tcp://127.0.0.1:PORT (garbage)",
    allow=("out/*",),
)
case(
    id="dask-tls",
    group=G,
    title="tls:// address (silent listener)",
    idle=True,
    exit=VALUE,
    setup=chain(files(a__png=disc_png), step_listener("silent")),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "tls://127.0.0.1:{port}"],
    show="abff-vtk batch a.png -o out --scheduler tls://127.0.0.1:PORT",
    allow=("out/*",),
)
case(
    id="dask-closed-port",
    group=G,
    title="tcp:// with nothing listening",
    setup=lambda d, ctx: (files(a__png=disc_png)(d, ctx), ctx.update(port=free_port())),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "tcp://127.0.0.1:{port}"],
    show="abff-vtk batch a.png -o out --scheduler tcp://127.0.0.1:CLOSED",
    allow=("out/*",),
)
case(
    id="dask-bad-scheme",
    group=G,
    title="--scheduler foo://x",
    exit=VALUE,
    setup=files(a__png=disc_png),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "foo://x"],
    allow=("out/*",),
)
case(
    id="dask-no-workers",
    group=G,
    title="a Dask scheduler without workers",
    idle=True,
    setup=chain(files(a__png=disc_png), step_dask_scheduler),
    cli=["batch", "a.png", "-o", "out", "-q", "--scheduler", "tcp://127.0.0.1:{port}"],
    show="abff-vtk batch a.png -o out --scheduler tcp://127.0.0.1:PORT (no workers)",
    allow=("out/*",),
)


# --- 4. inputs are bounded before they are read ---------------------------------------------
G = "bounded inputs"
case(
    id="in-fifo-csv",
    group=G,
    title="a FIFO named pts.csv",
    idle=True,
    setup=step_fifo("pts.csv"),
    cli=["fit", "pts.csv", "-o", "c.json"],
)
case(
    id="in-fifo-png",
    group=G,
    title="a FIFO named img.png",
    idle=True,
    setup=step_fifo("img.png"),
    cli=["fit", "img.png", "-o", "c.json"],
)
case(
    id="in-fifo-eval",
    group=G,
    title="eval with a FIFO named curve.json",
    idle=True,
    setup=chain(files(in__csv=circle_csv), step_fifo("curve.json")),
    cli=["eval", "curve.json", "in.csv"],
)
case(
    id="in-devzero-csv",
    group=G,
    title="pts.csv -> /dev/zero",
    setup=step_symlink("/dev/zero", "pts.csv"),
    cli=["fit", "pts.csv", "-o", "c.json"],
    rss_mb=1000,
)
case(
    id="in-devzero-png",
    group=G,
    title="img.png -> /dev/zero",
    setup=step_symlink("/dev/zero", "img.png"),
    cli=["fit", "img.png", "-o", "c.json"],
    rss_mb=1000,
)
case(
    id="in-devzero-npy",
    group=G,
    title="pts.npy -> /dev/zero",
    setup=step_symlink("/dev/zero", "pts.npy"),
    cli=["fit", "pts.npy", "-o", "c.json"],
    rss_mb=1000,
)
case(
    id="in-devzero-curve",
    group=G,
    title="eval curve.json -> /dev/zero",
    rss_mb=1000,
    setup=chain(files(in__csv=circle_csv), step_symlink("/dev/zero", "curve.json")),
    cli=["eval", "curve.json", "in.csv"],
)
case(
    id="in-devurandom-extract",
    group=G,
    title="extract img.png -> /dev/urandom",
    rss_mb=1000,
    setup=step_symlink("/dev/urandom", "img.png"),
    cli=["extract", "img.png", "-o", "p.csv"],
)
case(
    id="in-sparse-csv",
    group=G,
    title="a 3 GiB sparse pts.csv",
    rss_mb=1000,
    setup=files(pts__csv=lambda p: sparse_file(p, 3 << 30, b"x,y\n0,0\n1,0\n0,1\n")),
    cli=["fit", "pts.csv", "-o", "c.json"],
)
case(
    id="in-sparse-npy-points",
    group=G,
    title="sparse .npy of (100000000, 2) float64 (1.6 GB)",
    setup=files(pts__npy=lambda p: sparse_npy(p, (100_000_000, 2))),
    rss_mb=1000,
    cli=["fit", "pts.npy", "-o", "c.json"],
)
case(
    id="in-sparse-curve",
    group=G,
    title="eval a 3 GiB sparse curve.json",
    rss_mb=1000,
    setup=files(in__csv=circle_csv, curve__json=lambda p: sparse_file(p, 3 << 30, b"{")),
    cli=["eval", "curve.json", "in.csv"],
)
case(
    id="in-huge-png-fit",
    group=G,
    title="fit: PNG claiming 30000 x 30000 (valid, 0.9 MB)",
    setup=step_shared("huge.png", "huge.png", huge_png),
    rss_mb=1200,
    cli=["fit", "huge.png", "-o", "c.json"],
)
case(
    id="in-huge-png-extract",
    group=G,
    title="extract: the same PNG",
    rss_mb=1200,
    setup=step_shared("huge.png", "huge.png", huge_png),
    cli=["extract", "huge.png", "-o", "p.csv"],
)
case(
    id="in-claimed-png",
    group=G,
    title="1x1 PNG whose IHDR claims 30000 x 30000 (CRC fixed)",
    setup=files(claim__png=claimed_png),
    rss_mb=1200,
    cli=["fit", "claim.png", "-o", "c.json"],
)
case(
    id="grid-5x50000",
    group=G,
    title="fit --size 5x50000",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    cli=["fit", "in.csv", "-o", "c.json", "--size", "5x50000"],
    rss_mb=1500,
)
case(
    id="grid-50000x5",
    group=G,
    title="fit --size 50000x5",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    cli=["fit", "in.csv", "-o", "c.json", "--size", "50000x5"],
    rss_mb=1500,
)
case(
    id="grid-api-5x50000",
    group=G,
    title="fit(size=(5, 50000))",
    rss_mb=1500,
    api="r = abff_vtk.fit(CIRCLE, size=(5, 50000))\nemit(size=r.report.size)",
)
case(
    id="grid-eval-5x300000",
    group=G,
    title="eval a curve file with a 5 x 300000 grid",
    rss_mb=1500,
    setup=files(big__json=big_grid_curve, in__csv=big_grid_points),
    cli=["eval", "big.json", "in.csv"],
)
case(
    id="grid-auto-unbounded",
    group=G,
    title="--size auto --max-size 100000 --tolerance 1e-300",
    setup=CIRCLE_AND_DISC,
    expect="warn",
    warn=r"toleran|budget|limit|not (met|reach)",
    exit=VALUE,
    cli=[
        "fit",
        "in.csv",
        "-o",
        "c.json",
        "--size",
        "auto",
        "--max-size",
        "100000",
        "--tolerance",
        "1e-300",
    ],
)
case(
    id="grid-num-points-huge",
    group=G,
    title="--num-points 1000000000",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    cli=["fit", "img.png", "-o", "c.json", "--num-points", "1000000000"],
    rss_mb=1500,
)
case(
    id="grid-spacing-tiny",
    group=G,
    title="--spacing 1e-9",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    cli=["fit", "img.png", "-o", "c.json", "--spacing", "1e-9"],
    rss_mb=1500,
)
case(
    id="grid-mask-smoothing-huge",
    group=G,
    title="--mask-smoothing 1000000000",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    cli=["fit", "img.png", "-o", "c.json", "--mask-smoothing", "1000000000"],
)
case(
    id="grid-extract-num-points-huge",
    group=G,
    title="extract --num-points 1000000000",
    setup=CIRCLE_AND_DISC,
    exit=VALUE,
    rss_mb=1500,
    cli=["extract", "img.png", "-o", "p.csv", "--num-points", "1000000000"],
)


# --- 5. option values ----------------------------------------------------------------------
G = "option values"
for ident, args, where in (
    ("size-zero", ["--size", "0"], "in.csv"),
    ("size-negative", ["--size", "-3"], "in.csv"),
    ("size-too-small", ["--size", "3"], "in.csv"),
    ("size-trailing-x", ["--size", "17x"], "in.csv"),
    ("size-nan", ["--size", "nan"], "in.csv"),
    ("size-float", ["--size", "17.5"], "in.csv"),
    ("size-three-parts", ["--size", "9x9x9"], "in.csv"),
    ("max-size-negative", ["--size", "auto", "--max-size", "-5"], "in.csv"),
    ("max-size-zero", ["--size", "auto", "--max-size", "0"], "in.csv"),
    ("tolerance-nan", ["--size", "auto", "--tolerance", "nan"], "in.csv"),
    ("tolerance-negative", ["--size", "auto", "--tolerance", "-1"], "in.csv"),
    ("omega2-nan", ["--method", "af", "--omega2", "nan"], "in.csv"),
    ("omega2-inf", ["--method", "af", "--omega2", "inf"], "in.csv"),
    ("omega1-negative", ["--method", "af", "--omega1", "-1"], "in.csv"),
    ("strategy-unknown", ["--strategy", "nosuch"], "in.csv"),
    ("num-points-zero", ["--num-points", "0"], "img.png"),
    ("num-points-negative", ["--num-points", "-5"], "img.png"),
    ("spacing-zero", ["--spacing", "0"], "img.png"),
    ("spacing-nan", ["--spacing", "nan"], "img.png"),
    ("spacing-inf", ["--spacing", "inf"], "img.png"),
    ("mask-smoothing-negative", ["--mask-smoothing", "-1"], "img.png"),
    ("level-nan", ["--level", "nan"], "img.png"),
    ("level-inf", ["--level", "inf"], "img.png"),
    ("min-area-nan", ["--min-area", "nan"], "img.png"),
    ("pixel-spacing-zero", ["--pixel-spacing", "0"], "img.png"),
    ("pixel-spacing-nan", ["--pixel-spacing", "nan"], "img.png"),
    ("pixel-spacing-inf", ["--pixel-spacing", "inf"], "img.png"),
    ("origin-nan", ["--origin", "nan,0"], "img.png"),
    ("channel-absent", ["--channel", "7"], "img.png"),
    ("label-absent", ["--label", "999"], "img.png"),
    ("slice-on-image", ["--slice", "z:0"], "img.png"),
):
    case(
        id=f"opt-{ident}",
        group=G,
        title=" ".join(args),
        setup=CIRCLE_AND_DISC,
        exit=VALUE,
        cli=["fit", where, "-o", "c.json", *args],
        quick=ident in ("size-zero", "spacing-nan"),
    )
case(
    id="opt-tolerance-inf",
    group=G,
    title="--size auto --tolerance inf (any grid meets it)",
    setup=CIRCLE_AND_DISC,
    expect="any",
    exit=VALUE,
    check=check_curve_file("c.json"),
    cli=["fit", "in.csv", "-o", "c.json", "--size", "auto", "--tolerance", "inf"],
)
for ident, arg in (("negative", "-1"), ("huge", str(2**70))):
    case(
        id=f"opt-seed-{ident}",
        group=G,
        title=f"--seed {arg}",
        setup=CIRCLE_AND_DISC,
        expect="any",
        exit=VALUE,
        check=check_curve_file("c.json"),
        cli=["fit", "in.csv", "-o", "c.json", "--seed", arg, "--strategy", "paper"],
    )
for ident, spec in (("negative", "z:-1"), ("past-end", "z:99999"), ("bad-axis", "q:0")):
    case(
        id=f"opt-slice-{ident}",
        group=G,
        title=f"--slice {spec} on a NIfTI volume",
        exit=VALUE,
        setup=files(scan__nii=nifti_volume(1)),
        cli=["fit", "scan.nii", "-o", "c.json", "--slice", spec],
    )


# --- 6. exit statuses ------------------------------------------------------------------------
G = "exit statuses"
case(id="exit-no-arguments", group=G, title="abff-vtk fit (no arguments)", exit=USAGE, cli=["fit"])
case(
    id="exit-no-output",
    group=G,
    title="fit without -o",
    exit=USAGE,
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv"],
    quick=True,
)
case(
    id="exit-bad-order",
    group=G,
    title="--order 5",
    exit=USAGE,
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--order", "5"],
)
case(
    id="exit-unknown-option",
    group=G,
    title="--bogus",
    exit=USAGE,
    setup=CIRCLE_AND_DISC,
    cli=["fit", "in.csv", "-o", "c.json", "--bogus"],
)
case(id="exit-unknown-command", group=G, title="abff-vtk nosuch", exit=USAGE, cli=["nosuch"])
case(
    id="exit-missing-input",
    group=G,
    title="fit nosuch.csv",
    cli=["fit", "nosuch.csv", "-o", "c.json"],
)
case(
    id="exit-extract-missing-input",
    group=G,
    title="extract nosuch.png",
    cli=["extract", "nosuch.png", "-o", "p.csv"],
)
case(
    id="exit-strict-branches",
    group=G,
    title="fit --strict, AF with additional branches -> 3",
    setup=files(fork__csv=shape_csv("fork")),
    expect="ok",
    ok_exit=3,
    quick=True,
    cli=["fit", "fork.csv", "-o", "c.json", "--method", "af", "--omega2", "1e-8", "--strict"],
)
case(
    id="exit-strict-clean",
    group=G,
    title="fit --strict on a clean circle -> 0",
    expect="ok",
    setup=CIRCLE_AND_DISC,
    check=check_curve_file("c.json", (0, 0), 1.0, 0.02),
    cli=["fit", "in.csv", "-o", "c.json", "--strict"],
)
case(
    id="exit-eval-strict",
    group=G,
    title="eval --strict, curve with an extra oval -> 3",
    expect="ok",
    ok_exit=3,
    setup=files(in__csv=circle_csv, c__json=lambda p: write_json(p, base_curve(extra_oval=True))),
    cli=["eval", "c.json", "in.csv", "--strict"],
)
case(
    id="exit-eval-valid",
    group=G,
    title="eval of a valid hand-made curve",
    expect="ok",
    setup=files(in__csv=circle_csv, c__json=curve_json),
    cli=["eval", "c.json", "in.csv", "--json"],
    check=lambda run: (
        None
        if run.summary()["branches"] == 1 and run.summary()["rms"] < 1e-6
        else f"eval reported {run.summary()}"
    ),
)


# --- 7. images and extraction --------------------------------------------------------------
G = "images"
for frac in (0.02, 0.10, 0.30):
    ident = f"img-salt-pepper-{int(frac * 100):02d}"
    case(
        id=ident,
        group=G,
        title=f"disc r=50 with {frac:.0%} salt-and-pepper noise",
        expect="any",
        setup=files(n__png=noisy_disc(frac, 7)),
        cli=["fit", "n.png", "-o", "c.json"],
        quick=frac == 0.10,
        check=check_curve_file("c.json", (80, 80), 50, 0.2)
        if frac < 0.3
        else check_curve_file("c.json"),
    )
case(
    id="img-salt-pepper-extract",
    group=G,
    title="extract a 10% salt-and-pepper disc",
    expect="any",
    setup=files(n__png=lambda p: imwrite(p, salt_pepper(disc_image(), 0.10, 3))),
    cli=["extract", "n.png", "-o", "p.csv"],
)
#: A whole photograph is real work (brick: 45 curves, one of 5 470 points searched up to
#: 156 x 156, about 35 s on a 2-core machine): these cases look for hangs, not speed.
PHOTO_TIMEOUT = 120.0

for name in ("camera", "coins", "moon", "page", "text", "astronaut", "brick", "grass"):
    case(
        id=f"img-photo-{name}",
        group=G,
        title=f"scikit-image {name}",
        expect="any",
        needs=("skimage",),
        timeout=PHOTO_TIMEOUT,
        setup=files(photo__png=(lambda n: lambda p: imwrite(p, skimage_picture(n)))(name)),
        cli=["fit", "photo.png", "-o", "c.json"],
        check=check_curve_file("c.json"),
    )
case(
    id="img-photo-camera-extract",
    group=G,
    title="extract scikit-image camera",
    expect="any",
    needs=("skimage",),
    setup=files(photo__png=lambda p: imwrite(p, skimage_picture("camera"))),
    cli=["extract", "photo.png", "-o", "p.csv"],
)


def specks(path):
    image = np.zeros((100, 100), np.uint8)
    image[[10, 30, 50, 70, 90], [15, 80, 40, 20, 60]] = 255
    imwrite(path, image)


def line_image(kind):
    def make(path):
        import cv2

        image = np.zeros((100, 100), np.uint8)
        if kind == "h":
            image[50, 10:90] = 255
        elif kind == "diag":
            cv2.line(image, (10, 10), (90, 90), 255, 1)
        elif kind == "ring":
            cv2.circle(image, (50, 50), 30, 255, 1)
        imwrite(path, image)

    return make


def nan_tiff(path):
    image = disc_image().astype(np.float32)
    image[40:60, 40:60] = np.nan
    imwrite(path, image)


for ident, title, make, expect, chk in (
    ("specks", "isolated single-pixel specks", specks, "any", check_rms(2.0)),
    ("line-1px", "a 1-pixel horizontal line", line_image("h"), "any", check_rms(2.0)),
    ("line-diagonal", "a 1-pixel diagonal line", line_image("diag"), "any", check_rms(2.0)),
    ("ring-1px", "a 1-pixel ring", line_image("ring"), "any", check_rms(2.0)),
    (
        "blank",
        "an all-black image",
        lambda p: imwrite(p, np.zeros((50, 50), np.uint8)),
        "error",
        None,
    ),
    (
        "white",
        "an all-white image",
        lambda p: imwrite(p, np.full((50, 50), 255, np.uint8)),
        "any",
        None,
    ),
    ("1x1", "a 1 x 1 image", lambda p: imwrite(p, np.full((1, 1), 255, np.uint8)), "error", None),
    (
        "2x2",
        "a 2 x 2 image",
        lambda p: imwrite(p, np.array([[0, 255], [255, 0]], np.uint8)),
        "any",
        None,
    ),
    (
        "uniform-noise",
        "uniform random noise",
        lambda p: imwrite(p, np.random.default_rng(1).integers(0, 256, (120, 120), dtype=np.uint8)),
        "any",
        None,
    ),
    (
        "disc-16bit",
        "16-bit disc (sanity)",
        lambda p: imwrite(p, disc_image(value=60000, dtype=np.uint16)),
        "ok",
        check_curve_file("c.json", (80, 80), 50, 0.05),
    ),
    (
        "disc-border",
        "disc cut by the image border",
        lambda p: imwrite(p, disc_image(centre=(20, 80))),
        "any",
        None,
    ),
):
    case(
        id=f"img-{ident}",
        group=G,
        title=title,
        setup=files(img__png=make),
        expect=expect,
        cli=["fit", "img.png", "-o", "c.json"],
        check=chk or check_curve_file("c.json"),
    )
case(
    id="img-nan-float-tiff",
    group=G,
    title="float32 TIFF with NaN pixels",
    expect="any",
    setup=files(img__tif=nan_tiff),
    cli=["fit", "img.tif", "-o", "c.json"],
    check=check_curve_file("c.json"),
)
case(
    id="img-chessboard",
    group=G,
    title="scikit-image chessboard",
    expect="any",
    needs=("skimage",),
    setup=files(img__png=lambda p: imwrite(p, skimage_picture("checkerboard"))),
    cli=["fit", "img.png", "-o", "c.json", "--all-contours"],
    check=None,
)


# --- 8. extreme coordinates ----------------------------------------------------------------
G = "coordinates"
for ident, scale, offset, radius, rel in (
    ("x1e300", 1e300, 0.0, 1e300, 1e-2),
    ("x1e-300", 1e-300, 0.0, 1e-300, 1e-2),
    ("x1e150", 1e150, 0.0, 1e150, 1e-2),
    ("x1e-150", 1e-150, 0.0, 1e-150, 1e-2),
    # at 1e15 the coordinates are rounded to 1/8: the circle itself is that noisy
    ("offset-1e15", 1.0, 1e15, 1.0, 0.08),
    ("offset-1e8", 1.0, 1e8, 1.0, 1e-2),
):
    case(
        id=f"coord-{ident}",
        group=G,
        title=f"unit circle x{scale:g} + {offset:g}",
        expect="any",
        setup=files(in__csv=scaled_circle_csv(scale, offset)),
        cli=["fit", "in.csv", "-o", "c.json", "--json"],
        quick=ident == "offset-1e15",
        check=check_measures("c.json", (offset, offset), radius, rel=rel),
    )
case(
    id="coord-offset-1e300",
    group=G,
    title="unit circle at 1e300 (no distinct points)",
    setup=files(in__csv=scaled_circle_csv(1.0, 1e300)),
    cli=["fit", "in.csv", "-o", "c.json"],
)
for ident, spacing, origin in (
    ("1e300", "1e300", None),
    ("1e-300", "1e-300", None),
    ("origin-1e300", None, "1e300,1e300"),
):
    extra = (["--pixel-spacing", spacing] if spacing else []) + (
        ["--origin", origin] if origin else []
    )
    sp = float(spacing) if spacing else 1.0
    o = 1e300 if origin else 0.0
    case(
        id=f"coord-pixel-{ident}",
        group=G,
        title=" ".join(extra),
        expect="any",
        setup=CIRCLE_AND_DISC,
        cli=["fit", "img.png", "-o", "c.json", "--json", *extra],
        check=check_measures("c.json", (o + 80 * sp, o + 80 * sp), 50 * sp, rel=2e-2)
        if not origin
        else check_curve_file("c.json"),
    )


# --- 9. not one simple closed outline -------------------------------------------------------
G = "topology"
TOPO_WARN = (
    r"self-?intersect|cross(es|ing)?\b|figure|twice|duplicat|overlap|identical|not (a )?simple"
)
case(
    id="topo-figure-eight",
    group=G,
    title="figure-eight (self-intersecting)",
    expect="warn",
    warn=TOPO_WARN,
    setup=files(in__csv=figure_eight),
    cli=["fit", "in.csv", "-o", "c.json"],
    quick=True,
)
case(
    id="topo-bow-tie",
    group=G,
    title="bow-tie polygon",
    expect="warn",
    warn=TOPO_WARN,
    setup=files(in__csv=bow_tie),
    cli=["fit", "in.csv", "-o", "c.json"],
)
case(
    id="topo-traversed-twice",
    group=G,
    title="a circle traversed twice in one file",
    expect="warn",
    warn=TOPO_WARN,
    setup=files(in__csv=twice_round),
    cli=["fit", "in.csv", "-o", "c.json"],
)
case(
    id="topo-identical-contours",
    group=G,
    title="fit([c, c]): two identical contours",
    expect="warn",
    warn=TOPO_WARN,
    api="r = abff_vtk.fit([CIRCLE, CIRCLE.copy()], size=13)\nemit(notes=list(r.report.notes))",
)
case(
    id="topo-overlapping-contours",
    group=G,
    title="fit([c, c + 0.15]): overlapping contours",
    expect="warn",
    warn=TOPO_WARN,
    api="r = abff_vtk.fit([CIRCLE, CIRCLE + 0.15], size=13)\nemit(notes=list(r.report.notes))",
)
case(
    id="topo-nested-ring",
    group=G,
    title="fit([outer, inner]): a ring (valid)",
    expect="ok",
    api="inner = 0.5 + (CIRCLE - 0.5) * 0.5\nr = abff_vtk.fit([CIRCLE, inner[::-1]], size=17)\n"
    "emit(branches=r.report.branches.count, rms=r.report.error.rms)",
    check=check_result(lambda v: None if v["branches"] == 2 and v["rms"] < 0.01 else f"result {v}"),
)


# --- 10. file formats ------------------------------------------------------------------------
G = "formats"
case(
    id="fmt-multipage-tiff-fit",
    group=G,
    title="fit a multi-page TIFF (pages differ)",
    expect="warn",
    warn=r"page|frame",
    setup=files(mp__tif=multipage),
    cli=["fit", "mp.tif", "-o", "c.json"],
)
case(
    id="fmt-multipage-tiff-extract",
    group=G,
    title="extract a multi-page TIFF",
    expect="warn",
    warn=r"page|frame",
    setup=files(mp__tif=multipage),
    cli=["extract", "mp.tif", "-o", "p.csv"],
)
case(
    id="fmt-nifti-3d",
    group=G,
    title="3-D NIfTI written by hand (sanity)",
    expect="ok",
    setup=files(scan__nii=nifti_volume(1)),
    cli=["fit", "scan.nii", "--slice", "z:1", "-o", "c.json"],
    check=check_curve_file("c.json", (31.5, 31.5), 12.0, 0.15),
)
case(
    id="fmt-nifti-4d-fit",
    group=G,
    title="fit a 4-D NIfTI (2 frames differ)",
    expect="warn",
    warn=r"4-?d|frame|time|component",
    setup=files(scan__nii=nifti_volume(2)),
    cli=["fit", "scan.nii", "--slice", "z:1", "-o", "c.json"],
)
case(
    id="fmt-nifti-4d-extract",
    group=G,
    title="extract a 4-D NIfTI",
    expect="warn",
    warn=r"4-?d|frame|time|component",
    setup=files(scan__nii=nifti_volume(2)),
    cli=["extract", "scan.nii", "--slice", "z:1", "-o", "p.csv"],
)
case(
    id="fmt-npy-object",
    group=G,
    title="an object-dtype .npy (pickle)",
    setup=files(p__npy=lambda p: np.save(p, np.array([None, 1], dtype=object), allow_pickle=True)),
    cli=["fit", "p.npy", "-o", "c.json"],
)
case(
    id="fmt-csv-utf16",
    group=G,
    title="a UTF-16 points CSV",
    expect="any",
    setup=files(p__csv=lambda p: p.write_text("x,y\n0,0\n1,0\n1,1\n0,1\n", encoding="utf-16")),
    cli=["fit", "p.csv", "-o", "c.json"],
)
case(
    id="fmt-csv-huge-number",
    group=G,
    title="a points CSV with 1e400",
    setup=files(p__csv="x,y\n0,0\n1e400,0\n1,1\n0,1\n"),
    cli=["fit", "p.csv", "-o", "c.json"],
)


# --- 11. curve files ---------------------------------------------------------------------------
G = "curve files"
for ident, title, make in (
    ("version-true", '"version": true', curve_variant(_set("version", True))),
    ("version-float", '"version": 1.0', curve_variant(_set("version", 1.0))),
    ("version-string", '"version": "1"', curve_variant(_set("version", "1"))),
    ("order-float", '"order": 3.0', curve_variant(_set("order", 3.0))),
    ("coef-strings", "coefficients as strings", curve_variant(_coef_strings)),
    ("knot-strings", "knots as strings", curve_variant(_knot_strings)),
    (
        "coef-5000-digits",
        "a 5000-digit integer coefficient",
        curve_variant(_drop_first_coef, _huge_integer),
    ),
    ("coef-nan", "NaN coefficient", curve_variant(_drop_first_coef, _nan_coef)),
    (
        "coef-1e999",
        "coefficient 1e999 (inf)",
        curve_variant(
            _drop_first_coef,
            lambda t: t.replace('"coefficients": [[', '"coefficients": [[1e999, ', 1),
        ),
    ),
    (
        "coef-bool",
        "a boolean coefficient",
        curve_variant(lambda d: d["coefficients"][0].__setitem__(0, True)),
    ),
    ("coef-ragged", "ragged coefficient rows", curve_variant(lambda d: d["coefficients"][1].pop())),
    ("top-level-list", "a JSON list", curve_variant(lambda d: [d])),
    ("empty-file", "an empty file", lambda p: p.write_bytes(b"")),
    ("binary", "binary garbage", lambda p: p.write_bytes(bytes(range(256)) * 4)),
    ("deep-nesting", "100000 nested lists", lambda p: p.write_text("[" * 100000 + "]" * 100000)),
    ("metadata-string", '"metadata": "x"', curve_variant(_set("metadata", "x"))),
):
    case(
        id=f"curve-{ident}",
        group=G,
        title=title,
        setup=files(in__csv=circle_csv, c__json=make),
        cli=["eval", "c.json", "in.csv"],
        quick=ident in ("version-true", "coef-5000-digits"),
    )
case(
    id="curve-save-nan-metadata",
    group=G,
    title="fit(metadata={'v': nan}).curve.save()",
    expect="any",
    check=lambda run: _valid_json_if_saved(run),
    api="r = abff_vtk.fit(CIRCLE, size=9, metadata={'v': float('nan')})\nr.curve.save('c.json')\nemit(saved=True)",
)
case(
    id="curve-load-int",
    group=G,
    title="ImplicitBSpline.load(0)",
    api="c = ImplicitBSpline.load(0)\nemit(loaded=repr(c))",
)
case(
    id="curve-load-none",
    group=G,
    title="ImplicitBSpline.load(None)",
    api="c = ImplicitBSpline.load(None)\nemit(loaded=repr(c))",
)
case(
    id="curve-from-dict-version-true",
    group=G,
    title="from_dict with version True",
    setup=files(c__json=curve_variant(_set("version", True))),
    api="c = ImplicitBSpline.from_dict(json.load(open('c.json')))\nemit(loaded=repr(c))",
)


def _valid_json_if_saved(run: Run) -> str | None:
    path = run.path("c.json")
    if not path.exists():
        return "emit said saved but c.json is missing"
    try:
        strict_json(path)
    except ValueError as exc:
        return f"save() wrote invalid JSON: {exc}"
    return None


# --- 12. API argument types ----------------------------------------------------------------------
G = "API types"
FIT_OUT = (
    "emit(order=r.curve.order, size=r.report.size, rms=r.report.error.rms, domain=r.curve.domain)"
)
for ident, call, expect, chk in (
    ("order-3.0", "order=3.0", "any", lambda v: None if v["order"] == 3 else f"order {v['order']}"),
    ("order-string", "order='3'", "error", None),
    ("order-nan", "order=float('nan')", "error", None),
    ("seed-abc", "options=ABFFOptions(seed='abc')", "error", None),
    ("seed-float", "options=ABFFOptions(seed=1.5)", "error", None),
    ("seed-negative", "options=ABFFOptions(seed=-1, strategy='paper')", "any", None),
    (
        "margin-string",
        "margin='0.1'",
        "any",
        lambda v: None if v["rms"] < 1e-3 else f"rms {v['rms']}",
    ),
    ("margin-list", "margin=[0.1]", "error", None),
    ("size-inf", "size=(float('inf'), 17)", "error", None),
    ("size-nan", "size=(float('nan'), 17)", "error", None),
    ("size-fraction", "size=(17.5, 17)", "error", None),
    ("size-triple", "size=(9, 9, 9)", "error", None),
    ("size-list-one", "size=[17]", "error", None),
    ("size-huge-int", "size=10**30", "error", None),
    ("size-bool", "size=True", "error", None),
    ("max-size-negative", "size=AutoSize(max_size=-5)", "error", None),
    ("max-size-fraction", "size=AutoSize(max_size=3.5)", "error", None),
    ("max-size-string", "size=AutoSize(max_size='65')", "error", None),
    ("tolerance-string", "size=AutoSize(tolerance='x')", "error", None),
    ("tolerance-nan", "size=AutoSize(tolerance=float('nan'))", "error", None),
    ("omega2-string", "method='af', options=AFOptions(omega2='x')", "error", None),
    ("omega1-nan", "method='af', options=AFOptions(omega1=float('nan'))", "error", None),
    ("omega2-negative", "method='af', options=AFOptions(omega2=-1.0)", "error", None),
    ("method-none", "method=None", "error", None),
    ("strategy-int", "options=ABFFOptions(strategy=5)", "error", None),
    ("normalize-string", "method='af', options=AFOptions(normalize_sums='no')", "error", None),
    ("options-of-another-method", "method='dff', options=AFOptions()", "error", None),
    ("metadata-list", "metadata=[1, 2]", "error", None),
):
    case(
        id=f"api-fit-{ident}",
        group=G,
        title=f"fit(CIRCLE, {call})",
        expect=expect,
        api=f"r = abff_vtk.fit(CIRCLE, {call})\n{FIT_OUT}",
        check=check_result(chk) if chk else None,
        quick=ident in ("seed-abc", "size-inf", "max-size-fraction"),
    )
for ident, points, expect in (
    ("complex", "CIRCLE + 0.05j", "error"),
    ("complex-zero-imag", "CIRCLE + 0j", "any"),
    ("strings", "[['a', 'b'], ['c', 'd'], ['e', 'f']]", "error"),
    ("object-none", "np.array([[0, 0], [1, None], [1, 1]], dtype=object)", "error"),
    ("three-columns", "np.c_[CIRCLE, CIRCLE[:, 0]]", "error"),
    ("bool-array", "CIRCLE > 0.5", "any"),
    ("empty", "np.zeros((0, 2))", "error"),
    ("scalar", "3.0", "error"),
    ("none", "None", "error"),
    ("float16", "CIRCLE.astype(np.float16)", "any"),
    ("dict", "{'x': 1}", "error"),
):
    case(
        id=f"api-points-{ident}",
        group=G,
        title=f"fit({points})",
        expect=expect,
        api=f"r = abff_vtk.fit({points}, size=9)\n{FIT_OUT}",
    )
case(
    id="api-masked-outlier",
    group=G,
    title="masked array, an outlier under the mask",
    expect="any",
    quick=True,
    api="pts = np.ma.masked_array(np.r_[CIRCLE, [[5.0, 5.0]]], mask=np.r_[np.zeros((120, 2), bool), [[True, True]]])\n"
    "r = abff_vtk.fit(pts, size=13)\nemit(max=r.report.error.max, domain=r.curve.domain)",
    check=check_result(
        lambda v: (
            None
            if v["max"] < 0.05 and v["domain"][1] < 1.5
            else f"the masked outlier was fitted: max distance {v['max']:.3g}, domain {v['domain']}"
        )
    ),
)
case(
    id="api-masked-all-false-mask",
    group=G,
    title="masked array, nothing masked (sanity)",
    expect="any",
    api="pts = np.ma.masked_array(CIRCLE, mask=False)\nr = abff_vtk.fit(pts, size=13)\nemit(max=r.report.error.max)",
    check=check_result(lambda v: None if v["max"] < 0.01 else f"max {v['max']}"),
)
for ident, call, expect, chk in (
    ("nan-point", "c([[float('nan'), 0.0]])", "any", lambda v: _nonfinite(v, "f(nan, 0)")),
    ("inf-point", "c([[float('inf'), 0.0]])", "any", lambda v: _nonfinite(v, "f(inf, 0)")),
    ("gradient-nan", "c.gradient([[float('nan'), 0.0]])", "any", None),
    ("string-point", "c([['a', 'b']])", "error", None),
    ("empty-points", "c(np.zeros((0, 2)))", "ok", None),
    ("complex-point", "c([[0.5 + 1j, 0.5]])", "error", None),
):
    case(
        id=f"api-curve-{ident}",
        group=G,
        title=call,
        expect=expect,
        api=f"c = abff_vtk.fit(CIRCLE, size=9).curve\nv = {call}\n"
        "emit(value=[None if not np.isfinite(x) else float(x) for x in np.ravel(v)])",
        check=check_result(chk) if chk else None,
    )
case(
    id="api-load-points-int", group=G, title="load_points(0)", api="emit(p=abff_vtk.load_points(0))"
)
case(
    id="api-load-points-folder",
    group=G,
    title="load_points('.') (a folder)",
    api="emit(p=abff_vtk.load_points('.'))",
)
case(
    id="api-read-image-int",
    group=G,
    title="read_image(0)",
    api="from abff_vtk.io import read_image\nemit(shape=read_image(0).shape)",
)
case(
    id="api-read-image-none",
    group=G,
    title="read_image(None)",
    api="from abff_vtk.io import read_image\nemit(shape=read_image(None).shape)",
)


def _nonfinite(values: dict, label: str) -> str | None:
    """A value at a non-finite point must be NaN (emitted as None), not a guessed number."""
    got = values.get("value") or []
    return (
        None
        if all(v is None for v in got)
        else f"{label} = {got} (a number for a non-finite point)"
    )


GROUPS = list(dict.fromkeys(c.group for c in CASES))


# ----------------------------------------------------------------------------- report
def _cell(text: Any) -> str:
    text = str(text).replace("|", "\\|").replace("\n", " ")
    return text if len(text) <= 220 else text[:217] + "..."


def report(results: list[Result], seconds: float, jobs: int) -> str:
    counts = Counter(r.outcome for r in results)
    lines = [
        "# Reliability: the fault matrix of issue 12",
        "",
        f"Generated by `python benchmarks/fault_matrix.py` on {time.strftime('%Y-%m-%d %H:%M')} "
        f"({platform.machine()} {platform.system()}, Python {platform.python_version()}, "
        f"{'root' if ROOT else 'not root'}, {jobs} parallel cases, {seconds:.0f} s in all). "
        f"{len(results)} cases in {len(GROUPS)} classes; each ran as a subprocess in its own "
        f"process group with a {TIMEOUT:.0f} s timeout and a {MEMORY_CAP >> 30} GiB address-space cap. "
        "Outcomes are defined in the script's docstring: `ok` and `clear error` are right, "
        "everything else is a fault.",
        "",
        "## Summary",
        "",
        "| outcome | cases |",
        "|---|---|",
    ]
    for outcome in OUTCOMES:
        if counts.get(outcome):
            lines.append(f"| {outcome} | {counts[outcome]} |")
    lines.append(f"| **total** | {len(results)} |")
    lines += [
        "",
        "| class | cases | ok | clear error | faults | skipped |",
        "|---|---|---|---|---|---|",
    ]
    for group in GROUPS:
        rs = [r for r in results if r.case.group == group]
        c = Counter(r.outcome for r in rs)
        faults = sum(v for k, v in c.items() if k not in GOOD and k != "skipped")
        lines.append(
            f"| {group} | {len(rs)} | {c['ok']} | {c['clear error']} | {faults} | {c['skipped']} |"
        )
    for group in GROUPS:
        lines += ["", f"## {group}", "",
                  "| case | command | expected | outcome | exit | seconds | message |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in (r for r in results if r.case.group == group):
            outcome = (
                r.outcome if r.outcome in GOOD or r.outcome == "skipped" else f"**{r.outcome}**"
            )
            message = r.message + (f" — {'; '.join(r.notes)}" if r.notes else "")
            lines.append(
                f"| `{r.case.id}`: {_cell(r.case.title)} | `{_cell(r.case.command)}` | "
                f"{r.case.expectation} | {outcome} | {'' if r.exit is None else r.exit} | "
                f"{r.seconds:.1f} | {_cell(message)} |"
            )
    return "\n".join(lines) + "\n"


def warm_up(workdir: Path) -> float:
    """One fit, untimed: compiles or loads the numba cache before the timed cases."""
    d = Path(tempfile.mkdtemp(prefix="fault-warmup-", dir=workdir))
    write_csv(d / "in.csv", circle(100))
    t0 = time.monotonic()
    proc = Proc(abff_command() + ["fit", "in.csv", "-o", "c.json"], d, d / "logs", "warmup")
    proc.wait(600)
    shutil.rmtree(d, ignore_errors=True)
    return time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("output", help="Markdown report to write (e.g. docs/reliability.md)")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    parser.add_argument("--only", default=None, help="run the cases whose id matches this glob")
    parser.add_argument("--keep", default=None, help="keep the case folders under this folder")
    parser.add_argument(
        "--no-fork",
        action="store_true",
        help="run every case as a fresh process (slower: 1-2 s of imports each)",
    )
    args = parser.parse_args(argv)
    cases = [c for c in CASES if args.only is None or fnmatch.fnmatch(c.id, args.only)]
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="fault-matrix-"))
    workdir.mkdir(parents=True, exist_ok=True)
    os.environ["FAULT_MATRIX_SHARED"] = str(Path(tempfile.mkdtemp(prefix="shared-", dir=workdir)))
    started = time.monotonic()
    print(f"warm-up fit: {warm_up(workdir):.1f} s", file=sys.stderr)
    if not args.no_fork:
        try:
            use_zygote(workdir / "zygote")
        except Exception as exc:  # noqa: BLE001 - fall back to fresh processes
            print(f"no zygote ({exc}): every case runs as a fresh process", file=sys.stderr)
    results: dict[str, Result] = {}

    def one(c: Case) -> None:
        r = run_case(c, workdir, keep=bool(args.keep))
        results[c.id] = r
        print(f"[{len(results):3d}/{len(cases)}] {c.id}: {r.outcome} ({r.seconds:.1f} s) {r.message[:100]}",
              file=sys.stderr, flush=True)  # fmt: skip

    # cases that block without CPU (FIFOs, silent listeners) run beside the others
    busy = [c for c in cases if not c.idle]
    idle = [c for c in cases if c.idle]
    with ThreadPoolExecutor(max(1, args.jobs)) as pool, ThreadPoolExecutor(4) as waiting:
        futures = [waiting.submit(one, c) for c in idle] + [pool.submit(one, c) for c in busy]
        for f in futures:
            f.result()
    use_zygote(None)
    ordered = [results[c.id] for c in cases]
    seconds = time.monotonic() - started
    text = report(ordered, seconds, args.jobs)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    counts = Counter(r.outcome for r in ordered)
    print(f"{len(ordered)} cases in {seconds:.0f} s; report: {out}")
    for outcome in OUTCOMES:
        if counts.get(outcome):
            print(f"  {outcome:20s} {counts[outcome]}")
    bad = [r for r in ordered if r.outcome not in GOOD and r.outcome != "skipped"]
    if bad:
        print("not ok / clear error:")
        for r in bad:
            print(f"  {r.case.id} [{r.outcome}] {r.message[:200]}")
    skipped = [r for r in ordered if r.outcome == "skipped"]
    for r in skipped:
        print(f"  skipped {r.case.id}: {r.message}")
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
