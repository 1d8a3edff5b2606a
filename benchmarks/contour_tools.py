"""Four contour tools on the same pictures: how well each recovers the objects' outlines.

The tools, each with the settings a user would reach for first:

1. VTK's ``vtkSurfaceNets2D`` (VTK >= 9.4) on the binary mask, its built-in smoothing
   at the default settings; its line segments chained into polylines.
2. ``skimage.measure.find_contours`` at the threshold, then
   ``scipy.interpolate.splprep(per=1)`` with ``s = 0.25 * m`` (``m`` points: an RMS
   residual of at most half a pixel) and ``splev`` at ``8 * m`` parameters.
3. OpenCV's ``cv2.findContours`` (``RETR_LIST``, ``CHAIN_APPROX_NONE``) on the mask,
   then ``cv2.approxPolyDP`` with ``epsilon = 0.5`` px.
4. Ours, as a user would run it, one process per picture::

       python -m abff_vtk fit IMAGE.png -o DIR/x.json --all-contours --json

   and the zero sets (:func:`abff_vtk.zeroset.zero_set`) of the curves it writes; its
   time is the whole process, Python's start-up included.

A fifth row per picture, ``find_contours`` alone (its polylines, no spline), is a
reference: it separates what the extraction gives from what the smoothing takes.

The pictures: anti-aliased renders of shapes whose boundary is known analytically
(8 x 8 supersampled, box-averaged, stored as 8-bit grey), the same renders thresholded
at half coverage (binary masks), and scikit-image masks whose truth is the mask
itself.  Every tool works in the same frame: pixel centres at integers, x = column,
y = row.  Run::

    python benchmarks/contour_tools.py docs/benchmarks          # writes contour_tools.md
    python benchmarks/contour_tools.py /tmp/out --quick         # a small subset

Per tool and picture: closed pieces against the truth's number of boundaries, pieces
that cross themselves, the enclosed-area error (renders: against the analytic area;
masks: against the mask's pixel count), the symmetric maximum distance
between the curve and the true boundary and the RMS distance from the curve to it
(analytic truths only), and the wall time.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import scipy
import skimage
from scipy.interpolate import splev, splprep
from scipy.spatial import cKDTree
from skimage.measure import find_contours, label

#: a parameter for the analytic boundaries, dense enough that resampling adds nothing
T = np.linspace(0.0, 2 * np.pi, 20000, endpoint=False)

TOOLS = ("vtkSurfaceNets2D", "find_contours+splprep", "findContours+approxPolyDP", "abff-vtk fit")
#: not one of the four: find_contours' polylines as they come, to separate the spline's share
REFERENCE = "find_contours alone (reference)"
KINDS = ("anti-aliased", "binary mask", "scikit-image mask")
SUPERSAMPLING = 8
MARGIN = 10  # background pixels around a render's shape
PAD = 8  # background pixels added around the scikit-image masks
SPLPREP_S_PER_POINT = 0.25  # splprep's s = 0.25 * m: residuals of at most 0.5 px RMS
APPROX_EPSILON = 0.5  # approxPolyDP's epsilon, pixels
TRUTH_SPACING = 0.01  # dense samples of a true boundary, pixels apart
CURVE_SPACING = 0.05  # a tool's polyline is sampled this finely (arc length)
TIMEOUT = 300.0
SMALL = 16  # px^2: abff-vtk fit's smallest default --min-area (see `abff-vtk fit --help`)
SEED = 20260101


# --------------------------------------------------------------------------- pictures


@dataclass
class Picture:
    name: str
    kind: str  # one of KINDS
    image: np.ndarray  # uint8, what is written to the PNG
    boundaries: list[np.ndarray] | None  # dense closed true boundaries (analytic), or None
    count: int  # number of true boundaries
    area: float  # true enclosed area, px^2
    info: dict = field(default_factory=dict)


def _resample(poly: np.ndarray, spacing: float, closed: bool = True) -> np.ndarray:
    """Points along the polyline, ``spacing`` apart in arc length (vertices not kept)."""
    ring = np.vstack([poly, poly[:1]]) if closed else poly
    step = np.hypot(*np.diff(ring, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] == 0.0:
        return poly[:1].copy()
    count = max(int(np.ceil(s[-1] / spacing)), 2)
    t = np.linspace(0.0, s[-1], count, endpoint=not closed)
    return np.column_stack([np.interp(t, s, ring[:, 0]), np.interp(t, s, ring[:, 1])])


def _shape(kind: str, r: float):
    """``(inside(u, v), boundaries(), area, extent)`` in the shape's own frame (centre 0)."""
    t = T
    if kind == "disc":

        def inside(u, v):
            return u * u + v * v < r * r

        def param():
            return [np.column_stack([r * np.cos(t), r * np.sin(t)])]

        return inside, param, np.pi * r * r, r
    if kind == "ellipse":
        a, b = r, 0.6 * r

        def inside(u, v):
            return (u / a) ** 2 + (v / b) ** 2 < 1.0

        def param():
            return [np.column_stack([a * np.cos(t), b * np.sin(t)])]

        return inside, param, np.pi * a * b, a
    if kind == "rounded square":
        h, rc = 0.75 * r, 0.25 * r  # half side, corner radius

        def inside(u, v):
            qx, qy = np.abs(u) - (h - rc), np.abs(v) - (h - rc)
            outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
            return outside + np.minimum(np.maximum(qx, qy), 0.0) - rc < 0.0

        def param():
            # four quarter circles; the chords joining them are the straight edges
            arcs = []
            for k, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
                phi = np.linspace(k * np.pi / 2, (k + 1) * np.pi / 2, 4000)
                arcs.append(np.column_stack([sx * (h - rc) + rc * np.cos(phi),
                                             sy * (h - rc) + rc * np.sin(phi)]))  # fmt: skip
            return [np.vstack(arcs)]

        return inside, param, (2 * h) ** 2 - (4 - np.pi) * rc**2, np.hypot(h - rc, h - rc) + rc
    if kind == "ring":
        r_in = 0.5 * r

        def inside(u, v):
            q = u * u + v * v
            return (q < r * r) & (q > r_in * r_in)

        def param():
            return [
                np.column_stack([r * np.cos(t), r * np.sin(t)]),
                np.column_stack([r_in * np.cos(t), r_in * np.sin(t)]),
            ]

        return inside, param, np.pi * (r * r - r_in * r_in), r
    if kind == "flower":

        def inside(u, v):
            return np.hypot(u, v) < r * (1.0 + 0.3 * np.cos(5.0 * np.arctan2(v, u)))

        def param():
            rho = r * (1.0 + 0.3 * np.cos(5.0 * t))
            return [np.column_stack([rho * np.cos(t), rho * np.sin(t)])]

        # (1/2) int r^2 dtheta = (1/2) r^2 (2 pi + 0.09 pi)
        return inside, param, np.pi * r * r * 1.045, 1.3 * r
    raise ValueError(kind)


def render(kind: str, r: float, rng: np.random.Generator) -> tuple[Picture, Picture]:
    """The anti-aliased render of one shape and its mask at half coverage."""
    inside, param, area, extent = _shape(kind, r)
    side = 2 * int(np.ceil(extent)) + 2 * MARGIN
    cx, cy = (side - 1) / 2 + rng.uniform(-0.5, 0.5, size=2)
    angle = rng.uniform(0.0, np.pi)
    cos, sin = np.cos(angle), np.sin(angle)
    ss = SUPERSAMPLING
    sub = (np.arange(side * ss) + 0.5) / ss - 0.5  # sub-pixel centres, pixel centres at integers
    cover = np.empty((side, side))
    rows = 16
    for r0 in range(0, side, rows):
        r1 = min(r0 + rows, side)
        y, x = np.meshgrid(sub[r0 * ss : r1 * ss], sub, indexing="ij")
        u = (x - cx) * cos + (y - cy) * sin
        v = -(x - cx) * sin + (y - cy) * cos
        block = inside(u, v).reshape(r1 - r0, ss, side, ss).mean(axis=(1, 3))
        cover[r0:r1] = block
    grey = np.round(cover * 255).astype(np.uint8)
    truth = []
    for b in param():
        world = np.column_stack([cx + b[:, 0] * cos - b[:, 1] * sin,
                                 cy + b[:, 0] * sin + b[:, 1] * cos])  # fmt: skip
        truth.append(_resample(world, TRUTH_SPACING))
    name = f"{kind} r={r:g}"
    info = {"centre": (float(cx), float(cy)), "angle": float(angle), "side": side}
    mask = np.where(grey >= 128, 255, 0).astype(np.uint8)  # coverage >= 0.5 (grey 127.5)
    return (
        Picture(name, "anti-aliased", grey, truth, len(truth), area, info),
        # a mask's area is its own (pixel count): what users compare a smoothed outline with
        Picture(name, "binary mask", mask, truth, len(truth), float(np.count_nonzero(mask)), info),
    )


def _mask_boundaries(mask: np.ndarray) -> dict:
    """Boundaries of a binary mask (components + holes) with the foreground 8- and
    4-connected, the 2 x 2 blocks connected only diagonally (where the two differ), and
    the 8-connected components and holes of fewer than SMALL pixels."""

    def pieces(fg_conn: int) -> np.ndarray:
        fg = label(mask, connectivity=fg_conn)
        bg = label(np.pad(~mask, 1, constant_values=True), connectivity=3 - fg_conn)
        outside = bg[0, 0]  # the background touching the border (after the pad): no boundary
        sizes = np.bincount(fg.ravel())[1:]
        holes = np.bincount(bg.ravel())[1:]
        return np.concatenate([sizes, np.delete(holes, outside - 1)])

    a, b, c, d = mask[:-1, :-1], mask[:-1, 1:], mask[1:, :-1], mask[1:, 1:]
    sizes = pieces(2)
    return {
        "boundaries_8": len(sizes),
        "boundaries_4": len(pieces(1)),
        "diagonal": int(np.sum((a & d & ~b & ~c) | (b & c & ~a & ~d))),
        "small": sorted(int(v) for v in sizes[sizes < SMALL]),
    }


def skimage_pictures(names) -> list[Picture]:
    from skimage.data import binary_blobs, horse

    made = {"horse": lambda: ~horse(), "binary_blobs": lambda: binary_blobs(256, rng=1)}
    out = []
    for name in names:
        mask = np.pad(made[name]().astype(bool), PAD, constant_values=False)
        info = _mask_boundaries(mask)
        image = np.where(mask, 255, 0).astype(np.uint8)
        out.append(Picture(name, "scikit-image mask", image, None, info["boundaries_8"],
                           float(mask.sum()), info))  # fmt: skip
    return out


# --------------------------------------------------------------------------- the tools


@dataclass
class Result:
    pieces: list[np.ndarray] = field(default_factory=list)  # (M, 2), x = column, y = row
    closed: list[bool] = field(default_factory=list)
    seconds: float = 0.0
    input: str = ""
    notes: list[str] = field(default_factory=list)
    error: str | None = None


def _vtk_version() -> tuple[int, ...]:
    import vtk

    return tuple(int(p) for p in vtk.vtkVersion.GetVTKVersion().split(".")[:2])


def _chain(segments: np.ndarray, count: int) -> tuple[list[np.ndarray], list[bool]]:
    """Point-index polylines from 2-point line cells (closed when they come back)."""
    neighbours: list[list[int]] = [[] for _ in range(count)]
    for e, (a, b) in enumerate(segments.tolist()):
        neighbours[a].append(e)
        neighbours[b].append(e)
    used = np.zeros(len(segments), bool)
    chains, closed = [], []

    def walk(start: int) -> list[int]:
        path, p = [start], start
        while True:
            free = [e for e in neighbours[p] if not used[e]]
            if not free:
                return path
            e = free[0]
            used[e] = True
            a, b = segments[e]
            p = int(b if a == p else a)
            if p == start:
                return path + [p]
            path.append(p)

    # open chains first (from their ends), then the loops
    for p in [i for i in range(count) if len(neighbours[i]) % 2 == 1]:
        if any(not used[e] for e in neighbours[p]):
            chains.append(walk(p))
            closed.append(False)
    for e in range(len(segments)):
        if not used[e]:
            path = walk(int(segments[e][0]))
            is_closed = len(path) > 2 and path[-1] == path[0]
            chains.append(path[:-1] if is_closed else path)
            closed.append(is_closed)
    return chains, closed


def tool_surface_nets(picture: Picture) -> Result:
    try:
        if _vtk_version() < (9, 4):
            return Result(error=f"VTK {_vtk_version()} < 9.4: no vtkSurfaceNets2D")
        from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
        from vtkmodules.vtkCommonDataModel import vtkImageData
        from vtkmodules.vtkFiltersCore import vtkSurfaceNets2D
    except ImportError as exc:
        return Result(error=f"vtkSurfaceNets2D unavailable: {exc}")
    t0 = time.perf_counter()
    mask = (picture.image >= 128).astype(np.uint8)
    rows, cols = mask.shape
    image = vtkImageData()
    image.SetDimensions(cols, rows, 1)  # point (i, j) at x = i (column), y = j (row)
    image.SetOrigin(0.0, 0.0, 0.0)
    image.SetSpacing(1.0, 1.0, 1.0)
    scalars = numpy_to_vtk(mask.ravel(), deep=True)
    scalars.SetName("labels")
    image.GetPointData().SetScalars(scalars)
    nets = vtkSurfaceNets2D()
    nets.SetInputData(image)
    nets.SetValue(0, 1)
    nets.Update()
    out = nets.GetOutput()
    result = Result(input="mask (grey >= 0.5)")
    if out.GetNumberOfPoints():
        points = vtk_to_numpy(out.GetPoints().GetData())[:, :2].astype(float)
        cells = out.GetLines()
        offsets = vtk_to_numpy(cells.GetOffsetsArray())
        if np.any(np.diff(offsets) != 2):
            result.notes.append("line cells of more than 2 points")
        connectivity = vtk_to_numpy(cells.GetConnectivityArray())
        segments = np.column_stack([connectivity[offsets[:-1]], connectivity[offsets[:-1] + 1]])
        chains, closed = _chain(segments, len(points))
        result.pieces = [points[c] for c in chains]
        result.closed = closed
    result.seconds = time.perf_counter() - t0
    return result


def surface_nets_settings() -> str:
    try:
        from vtkmodules.vtkFiltersCore import vtkSurfaceNets2D
    except ImportError:
        return "unavailable"
    nets = vtkSurfaceNets2D()
    sm = nets.GetSmoother()
    return (
        f"smoothing {'on' if nets.GetSmoothing() else 'off'}: {sm.GetClassName()} with "
        f"{sm.GetNumberOfIterations()} iterations, relaxation factor "
        f"{sm.GetRelaxationFactor():g}, constraint distance {sm.GetConstraintDistance():g}"
    )


def tool_find_contours(picture: Picture, spline: bool = True) -> Result:
    t0 = time.perf_counter()
    result = Result(
        input="grey, level 0.5" if picture.kind == "anti-aliased" else "mask, level 0.5"
    )
    for c in find_contours(picture.image / 255.0, 0.5):
        xy = c[:, ::-1]  # (row, column) -> (x = column, y = row)
        closed = len(xy) > 3 and np.array_equal(xy[0], xy[-1])
        if not spline:
            result.pieces.append(xy[:-1] if closed else xy)
            result.closed.append(closed)
            continue
        if not closed:
            result.pieces.append(xy)
            result.closed.append(False)
            continue
        keep = np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0, axis=1)])
        xy = xy[keep]
        m = len(xy)
        if m < 6:  # too few points for a periodic cubic spline: the contour itself
            result.pieces.append(xy[:-1])
            result.closed.append(True)
            continue
        tck, _ = splprep([xy[:, 0], xy[:, 1]], s=SPLPREP_S_PER_POINT * m, per=1, quiet=2)
        u = np.linspace(0.0, 1.0, 8 * m, endpoint=False)
        result.pieces.append(np.column_stack(splev(u, tck)))
        result.closed.append(True)
    result.seconds = time.perf_counter() - t0
    return result


def tool_opencv(picture: Picture) -> Result:
    t0 = time.perf_counter()
    mask = (picture.image >= 128).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    result = Result(input="mask (grey >= 0.5)")
    for c in contours:
        approx = cv2.approxPolyDP(c, APPROX_EPSILON, True)
        result.pieces.append(approx[:, 0, :].astype(float))  # (x = column, y = row)
        result.closed.append(True)
    result.seconds = time.perf_counter() - t0
    return result


def tool_ours(picture: Picture, png: Path, work: Path) -> Result:
    from abff_vtk import AbffError

    out = work / "fit"
    out.mkdir()
    cmd = [sys.executable, "-m", "abff_vtk", "fit", str(png), "-o", str(out / "x.json"),
           "--all-contours", "--json"]  # fmt: skip
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, cwd=work)
    except subprocess.TimeoutExpired:
        return Result(seconds=TIMEOUT, error=f"timeout after {TIMEOUT:g} s")
    result = Result(seconds=time.perf_counter() - t0, input="PNG, its own level")
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["?"])[-1][:200]
        result.error = f"exit {done.returncode}: {last}"
        return result
    try:
        _read_fits(done.stdout, work, result)
    except (ValueError, KeyError, TypeError, AbffError) as exc:  # a CLI that changed under us
        result.error = f"cannot read the fit's output: {type(exc).__name__}: {exc}"[:200]
    return result


def _read_fits(stdout: str, work: Path, result: Result) -> None:
    """The zero sets of the curves the CLI wrote, and its notes, into ``result``."""
    from abff_vtk import ImplicitBSpline
    from abff_vtk.zeroset import refine_polyline, zero_set

    summaries = json.loads(stdout)
    summaries = summaries if isinstance(summaries, list) else [summaries]
    levels = set()
    for s in summaries:
        curve = ImplicitBSpline.load(work / s["output"])
        meta = curve.metadata
        if meta.get("coordinates") != "pixel" or list(meta.get("origin", [0, 0])) != [0, 0]:
            result.notes.append(f"curve frame {meta.get('coordinates')} {meta.get('origin')}")
        if meta.get("level") is not None:
            levels.add(meta["level"])
        zeros = zero_set(curve)
        if zeros.count != s["branches"]:
            result.notes.append(
                f"{s['contour']}: zero set has {zeros.count} components, summary {s['branches']}"
            )
        # on the curve itself, not on the zero set's chords (several pixels long on a
        # coarse grid): resampled every 0.05 px and moved onto f = 0
        result.pieces += [
            refine_polyline(curve, np.asarray(c, float), closed, 0.05)
            for c, closed in zip(zeros.components, zeros.closed, strict=True)
        ]
        result.closed += list(zeros.closed)
        if s["additional"]:
            result.notes.append(f"{s['contour']}: {s['additional']} additional branch(es)")
        if not s["certified"]:
            result.notes.append(f"{s['contour']}: uncertified")
        result.notes += [f"{s['contour']}: {n}" for n in s["notes"]]
    grids = sorted({f"{s['size'][0]}x{s['size'][1]}" for s in summaries})
    result.notes.insert(0, f"{len(summaries)} curve(s), grid {', '.join(grids)}")
    if levels:
        result.notes.insert(1, "level " + ", ".join(f"{v:g}" for v in sorted(levels)))


# --------------------------------------------------------------------------- measures


def _segments(pieces, closed):
    starts, ends, piece, index, size = [], [], [], [], []
    for k, (p, c) in enumerate(zip(pieces, closed, strict=True)):
        if len(p) < 2:
            continue
        q = np.roll(p, -1, axis=0) if c else p[1:]
        a = p if c else p[:-1]
        starts.append(a)
        ends.append(q)
        piece.append(np.full(len(a), k))
        index.append(np.arange(len(a)))
        size.append(np.full(len(a), len(a)))
    if not starts:
        return None
    return tuple(np.concatenate(v) for v in (starts, ends, piece, index, size))


def crossings(pieces, closed) -> tuple[int, int]:
    """Pieces that properly cross themselves, and proper crossings between pieces.

    Two segments cross properly when each one's ends lie strictly on both sides of the
    other; touching at a vertex and collinear overlaps are not counted.  Candidate
    pairs come from a sweep over x (segments sorted by their smallest x).
    """
    segs = _segments(pieces, closed)
    if segs is None:
        return 0, 0
    a, b, piece, index, size = segs
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.argsort(lo[:, 0], kind="stable")
    a, b, piece, index, size, lo, hi = (v[order] for v in (a, b, piece, index, size, lo, hi))
    n = len(a)
    stop = np.searchsorted(lo[:, 0], hi[:, 0], side="right")
    counts = np.maximum(stop - np.arange(n) - 1, 0)
    selfish, between = set(), 0
    chunk = 2_000_000
    first = 0
    while first < n:
        # as many rows i as keep the pairs of this chunk under `chunk`
        cum = np.cumsum(counts[first:])
        last = first + max(int(np.searchsorted(cum, chunk, side="right")), 1)
        i = np.repeat(np.arange(first, last), counts[first:last])
        if i.size:
            starts = np.repeat(
                np.cumsum(counts[first:last]) - counts[first:last], counts[first:last]
            )
            j = i + 1 + (np.arange(i.size) - starts)
            ok = (lo[j, 1] <= hi[i, 1]) & (lo[i, 1] <= hi[j, 1])
            same = piece[i] == piece[j]
            gap = np.abs(index[i] - index[j])
            ok &= ~(same & ((gap == 1) | (gap == size[i] - 1)))
            i, j = i[ok], j[ok]

            def side(p, q, r):
                return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (
                    r[:, 0] - p[:, 0]
                )

            cross = (side(a[i], b[i], a[j]) * side(a[i], b[i], b[j]) < 0) & (
                side(a[j], b[j], a[i]) * side(a[j], b[j], b[i]) < 0
            )
            same = piece[i] == piece[j]
            selfish.update(piece[i][cross & same].tolist())
            between += int(np.sum(cross & ~same))
        first = last
    return len(selfish), between


def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd ray casting: which points lie inside the closed polygon."""
    x, y = points[:, 0:1], points[:, 1:2]
    xa, ya = polygon[:, 0], polygon[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    straddle = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = xa + (y - ya) * (xb - xa) / (yb - ya)
    return np.sum(straddle & (x < at), axis=1) % 2 == 1


def enclosed_area(pieces, closed) -> float:
    """Area inside the closed pieces: each piece's area, signed by its nesting depth."""
    loops = [p for p, c in zip(pieces, closed, strict=True) if c and len(p) >= 3]
    areas = [0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))
             for p in loops]  # fmt: skip
    total = 0.0
    for k, p in enumerate(loops):
        probe = p[np.linspace(0, len(p) - 1, min(len(p), 15)).astype(int)]
        depth = 0
        for m, q in enumerate(loops):
            if m != k and areas[m] > areas[k] and np.mean(_inside(probe, q)) > 0.5:
                depth += 1
        total += areas[k] * (-1) ** depth
    return total


def _distances(query: np.ndarray, lines: list[np.ndarray], closed: list[bool]) -> np.ndarray:
    """Distance from each query point to the nearest of the polylines (exact on segments
    next to the nearest vertex of the polylines, resampled at most CURVE_SPACING apart)."""
    verts, prev, nxt = [], [], []
    offset = 0
    for line, c in zip(lines, closed, strict=True):
        dense = _resample(line, CURVE_SPACING / 2, closed=c) if len(line) > 1 else line
        k = np.arange(len(dense))
        verts.append(dense)
        if c:
            prev.append(offset + (k - 1) % len(dense))
            nxt.append(offset + (k + 1) % len(dense))
        else:
            prev.append(offset + np.maximum(k - 1, 0))
            nxt.append(offset + np.minimum(k + 1, len(dense) - 1))
        offset += len(dense)
    verts, prev, nxt = np.vstack(verts), np.concatenate(prev), np.concatenate(nxt)
    dist, near = cKDTree(verts).query(query)

    def to_segment(p, a, b):
        d = b - a
        t = np.clip(np.sum((p - a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0, 1)
        return np.hypot(*(p - a - t[:, None] * d).T)

    v = verts[near]
    return np.minimum.reduce(
        [dist, to_segment(query, v, verts[prev[near]]), to_segment(query, v, verts[nxt[near]])]
    )


def measure(picture: Picture, result: Result) -> dict:
    row = {"picture": picture.name, "kind": picture.kind, "seconds": result.seconds,
           "input": result.input, "notes": list(result.notes), "truth": picture.count}  # fmt: skip
    if result.error:
        row["error"] = result.error
        return row
    n_closed = sum(result.closed)
    n_open = len(result.closed) - n_closed
    selfish, between = crossings(result.pieces, result.closed)
    area = enclosed_area(result.pieces, result.closed)
    row.update(pieces=n_closed, open=n_open, pieces_ok=n_closed == picture.count and n_open == 0,
               self_intersecting=selfish, crossings_between=between,
               area_error=float(100.0 * (area - picture.area) / picture.area))  # fmt: skip
    if picture.boundaries is not None and result.pieces:
        usable = [(p, c) for p, c in zip(result.pieces, result.closed, strict=True) if len(p)]
        lines, flags = [p for p, _ in usable], [c for _, c in usable]
        samples = np.vstack([_resample(p, CURVE_SPACING, c) if len(p) > 1 else p
                             for p, c in usable])  # fmt: skip
        to_truth = _distances(samples, picture.boundaries, [True] * picture.count)
        to_curve = _distances(np.vstack(picture.boundaries), lines, flags)
        row.update(max_distance=float(max(to_truth.max(), to_curve.max())),
                   rms=float(np.sqrt(np.mean(to_truth**2))),
                   max_to_truth=float(to_truth.max()), max_to_curve=float(to_curve.max()))  # fmt: skip
    return row


# --------------------------------------------------------------------------- report


def _fmt(value, digits=3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.1e}"
    return str(value)


def _stat(rows, key, fn, absolute=False):
    values = [r[key] for r in rows if r.get(key) is not None]
    if not values:
        return None
    values = np.abs(values) if absolute else np.asarray(values)
    return float(fn(values))


def summary_rows(rows):
    out = []
    for kind in KINDS:
        for tool in (*TOOLS, REFERENCE):
            group = [r for r in rows if r["kind"] == kind and r["tool"] == tool]
            if not group:
                continue
            done = [r for r in group if "error" not in r]
            out.append({
                "kind": kind, "tool": tool, "pictures": len(group), "failed": len(group) - len(done),
                "pieces_ok": sum(r["pieces_ok"] for r in done),
                "self_intersecting": sum(r["self_intersecting"] > 0 for r in done),
                "area_med": _stat(done, "area_error", np.median, True),
                "area_max": _stat(done, "area_error", np.max, True),
                "max_med": _stat(done, "max_distance", np.median),
                "max_max": _stat(done, "max_distance", np.max),
                "rms_med": _stat(done, "rms", np.median),
                "rms_max": _stat(done, "rms", np.max),
                "time_med": _stat(group, "seconds", np.median),
                "time_max": _stat(group, "seconds", np.max),
            })  # fmt: skip
    return out


def findings(rows, summary, startup, pictures) -> list[str]:
    lines = []
    by = {(s["kind"], s["tool"]): s for s in summary}
    for kind in ("anti-aliased", "binary mask"):
        group = [s for s in summary if s["kind"] == kind and s["max_med"] is not None
                 and s["tool"] != REFERENCE]  # fmt: skip
        if group:
            best = min(group, key=lambda s: s["max_med"])
            lines.append(
                f"{kind}: smallest median max distance: {best['tool']} ({best['max_med']:.3g} px); "
                + "; ".join(f"{s['tool']} {s['max_med']:.3g}" for s in group if s is not best)
                + " px."
            )
            best = min(group, key=lambda s: s["rms_med"])
            lines.append(
                f"{kind}: smallest median RMS curve -> truth: {best['tool']} ({best['rms_med']:.3g} px)."
            )
    for s in summary:
        wrong = s["pictures"] - s["failed"] - s["pieces_ok"]
        if wrong or s["failed"] or s["self_intersecting"]:
            bad = [r["picture"] for r in rows if r["kind"] == s["kind"] and r["tool"] == s["tool"]
                   and "error" not in r and not r["pieces_ok"]]  # fmt: skip
            text = f"{s['tool']} on {s['kind']} pictures: "
            parts = []
            if wrong:
                parts.append(
                    f"wrong number of pieces on {wrong} of {s['pictures']} ({', '.join(bad)})"
                )
            if s["self_intersecting"]:
                parts.append(f"a self-intersecting piece on {s['self_intersecting']}")
            if s["failed"]:
                parts.append(f"failed on {s['failed']}")
            lines.append(text + "; ".join(parts) + ".")
    between = [r for r in rows if r.get("crossings_between")]
    if between:
        lines.append(
            "Pieces crossing each other: "
            + ", ".join(
                f"{r['tool']} on {r['picture']} ({r['kind']}): {r['crossings_between']}"
                for r in between
            )
            + "."
        )
    else:
        lines.append("No tool's pieces cross each other on any picture.")
    for kind in ("anti-aliased", "binary mask"):
        ref, spl = by.get((kind, REFERENCE)), by.get((kind, "find_contours+splprep"))
        if ref and spl and ref["max_med"] is not None:
            lines.append(
                f"{kind}: find_contours alone (no spline) has median max distance "
                f"{ref['max_med']:.3g} px and RMS {ref['rms_med']:.3g} px; with splprep "
                f"(s = {SPLPREP_S_PER_POINT:g} m) {spl['max_med']:.3g} and {spl['rms_med']:.3g} px."
            )
    disc = [r for r in rows if r["tool"] == REFERENCE and r["kind"] == "anti-aliased"
            and r["picture"].startswith("disc") and "max_distance" in r]  # fmt: skip
    if disc:
        lines.append(
            "Frame check: find_contours alone on the anti-aliased discs is within "
            + ", ".join(f"{r['max_distance']:.3g}" for r in disc)
            + " px of the true circle (max; every tool's polylines are in this frame)."
        )
    cv = by.get(("anti-aliased", "findContours+approxPolyDP"))
    if cv and cv["area_med"] is not None:
        signed = _stat([r for r in rows if r["tool"] == "findContours+approxPolyDP"
                        and r["kind"] != "scikit-image mask"], "area_error", np.median)  # fmt: skip
        lines.append(
            f"findContours traces the centres of the outermost foreground pixels, half a pixel "
            f"inside the half-coverage boundary: its median signed area error on the renders is "
            f"{signed:.3g} %."
        )
    sn = [r for r in rows if r["tool"] == "vtkSurfaceNets2D" and "max_distance" in r]
    if sn:
        lines.append(
            f"vtkSurfaceNets2D default {surface_nets_settings()}: its median max distance on the "
            f"renders is {np.median([r['max_distance'] for r in sn]):.3g} px (it sees only the mask)."
        )
    ours = [r for r in rows if r["tool"] == "abff-vtk fit"]
    extra = [r for r in ours if any("additional" in n for n in r["notes"])]
    unc = [r for r in ours if any("uncertified" in n for n in r["notes"])]
    lines.append(
        f"abff-vtk fit: {len(extra)} of {len(ours)} pictures with a curve reporting additional "
        f"branches{': ' + ', '.join(r['picture'] + ' (' + r['kind'] + ')' for r in extra) if extra else ''}; "
        f"{len(unc)} with an uncertified curve; "
        f"{sum('error' in r for r in ours)} failed."
    )
    levels = sorted({n for r in ours if r["kind"] == "anti-aliased" for n in r["notes"]
                     if n.startswith("level ")})  # fmt: skip
    if levels:
        lines.append(
            "abff-vtk fit picks its own level on the grey renders (Otsu's threshold; the others "
            f"use 127.5 of 255): {', '.join(v.split(' ', 1)[1] for v in levels)}."
        )
    grids = sorted({g for r in ours if r["kind"] != "scikit-image mask" for n in r["notes"]
                    if "grid" in n for g in n.split("grid ", 1)[1].split(", ")})  # fmt: skip
    if grids:
        lines.append(
            f"abff-vtk fit's automatic grids on the renders and their masks: {', '.join(grids)}."
        )
    worst = []
    for tool in (*TOOLS, REFERENCE):
        measured = [r for r in rows if r["tool"] == tool and "max_distance" in r]
        if measured:
            w = max(measured, key=lambda r: r["max_distance"])
            worst.append(f"{tool} {w['max_distance']:.3g} px ({w['picture']}, {w['kind']})")
    if worst:
        lines.append("Largest max distance of each tool: " + "; ".join(worst) + ".")
    if startup is not None:
        t = _stat(ours, "seconds", np.median)
        lines.append(
            f"abff-vtk fit times are whole processes: `python -m abff_vtk --version` alone takes "
            f"{startup:.2f} s here, the median fit process {t:.2f} s."
        )
    for p in pictures:
        if p.kind == "scikit-image mask":
            n8, n4, diag = p.info["boundaries_8"], p.info["boundaries_4"], p.info["diagonal"]
            small = p.info["small"]
            lines.append(
                f"{p.name}: {n8} boundaries with 8-connected foreground ({n4} with 4-connected; "
                f"{diag} diagonal-only 2 x 2 blocks); the table counts {n8}. "
                + (
                    f"{len(small)} of them {'encloses' if len(small) == 1 else 'enclose'} fewer "
                    f"than {SMALL} pixels ({', '.join(map(str, small))} px), under abff-vtk "
                    f"fit's default `--min-area` of {SMALL} px^2."
                    if small
                    else f"None encloses fewer than {SMALL} pixels."
                )
            )
    return lines


def report(rows, pictures, seconds, startup, command) -> str:
    summary = summary_rows(rows)
    lines = [
        "# Contour tools on the same pictures",
        "",
        f"Generated by `{command}` on {time.strftime('%Y-%m-%d')} "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"VTK {_vtk_string()}, OpenCV {cv2.__version__}, scikit-image {skimage.__version__}, "
        f"SciPy {scipy.__version__}), {seconds:.0f} s in all.",
        "",
        "Tools: `vtkSurfaceNets2D` (default smoothing) on the mask; `find_contours` at 0.5 + "
        f"`splprep(per=1, s={SPLPREP_S_PER_POINT:g} * points)` + `splev` at 8 x points; "
        f"`cv2.findContours(RETR_LIST, CHAIN_APPROX_NONE)` on the mask + "
        f"`approxPolyDP(epsilon={APPROX_EPSILON:g} px)`; "
        "`python -m abff_vtk fit IMAGE.png -o DIR/x.json --all-contours --json` (one process "
        "per picture, time including Python's start-up) and the zero sets of its curves.",
        f"Renders: {SUPERSAMPLING} x {SUPERSAMPLING} supersampled, box-averaged, 8-bit; the mask "
        f"is coverage >= 0.5; random sub-pixel centre and rotation (seed {SEED}). Area errors: "
        "renders against the analytic area, masks against their pixel count (the mask, as "
        f"users compare). scikit-image masks are padded with {PAD} background pixels; their "
        "truth is the mask.",
        "Frame: pixel centres at integers, x = column, y = row, for every tool and the truth.",
        "Distances (px): max = symmetric (truth -> curve and curve -> truth), RMS = curve -> "
        f"truth over the curve sampled every {CURVE_SPACING:g} px; truths sampled every "
        f"{TRUTH_SPACING:g} px. Self-int. = pieces that cross themselves (proper crossings).",
        "",
        "## Summary",
        "",
        "Median / max over the pictures of each kind (area error in absolute value).",
        "",
        "| pictures | tool | n | pieces right | self-int. | area err % | max dist (px) | "
        "RMS (px) | time (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        failed = f" ({s['failed']} failed)" if s["failed"] else ""
        lines.append(
            f"| {s['kind']} | {s['tool']} | {s['pictures']}{failed} | {s['pieces_ok']} | "
            f"{s['self_intersecting']} | {_fmt(s['area_med'])} / {_fmt(s['area_max'])} | "
            f"{_fmt(s['max_med'])} / {_fmt(s['max_max'])} | {_fmt(s['rms_med'])} / "
            f"{_fmt(s['rms_max'])} | {_fmt(s['time_med'])} / {_fmt(s['time_max'])} |"
        )
    lines += ["", "## Findings", ""] + [
        f"- {f}" for f in findings(rows, summary, startup, pictures)
    ]
    lines += [
        "",
        "## Per picture",
        "",
        "| picture | kind | tool | input | pieces (truth) | self-int. | area err % | "
        "max dist (px) | RMS (px) | time (s) | notes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(
                f"| {r['picture']} | {r['kind']} | {r['tool']} | {r['input']} | n/a ({r['truth']}) "
                f"| n/a | n/a | n/a | n/a | {r['seconds']:.3g} | {r['error']} |"
            )
            continue
        pieces = f"{r['pieces']}" + (f" + {r['open']} open" if r["open"] else "")
        mark = "" if r["pieces_ok"] else " **x**"
        notes = list(r["notes"])
        if r["crossings_between"]:
            notes.append(f"{r['crossings_between']} crossings between pieces")
        lines.append(
            f"| {r['picture']} | {r['kind']} | {r['tool']} | {r['input']} | {pieces} "
            f"({r['truth']}){mark} | {r['self_intersecting']} | {_fmt(r['area_error'])} | "
            f"{_fmt(r.get('max_distance'))} | {_fmt(r.get('rms'))} | {r['seconds']:.3g} | "
            f"{'; '.join(notes)[:300]} |"
        )
    return "\n".join(lines) + "\n"


def _vtk_string() -> str:
    try:
        import vtk

        return vtk.vtkVersion.GetVTKVersion()
    except ImportError:
        return "not installed"


def _startup() -> float | None:
    """Median wall time of ``python -m abff_vtk --version`` (three runs)."""
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "abff_vtk", "--version"], capture_output=True)
        if done.returncode != 0:
            return None
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path, help="folder for contour_tools.md")
    parser.add_argument("--quick", action="store_true", help="a small subset (under a minute)")
    args = parser.parse_args(argv)
    command = "python benchmarks/contour_tools.py DIR" + (" --quick" if args.quick else "")
    rng = np.random.default_rng(SEED)
    if args.quick:
        shapes, sizes, masks = ("disc", "ring", "flower"), (25.0,), ("binary_blobs",)
    else:
        shapes = ("disc", "ellipse", "rounded square", "ring", "flower")
        sizes, masks = (15.0, 40.0, 80.0), ("horse", "binary_blobs")
    t0 = time.perf_counter()
    renders = [render(kind, r, rng) for kind in shapes for r in sizes]
    pictures = [p for pair in renders for p in pair if p.kind == "anti-aliased"]
    pictures += [p for pair in renders for p in pair if p.kind == "binary mask"]
    pictures += skimage_pictures(masks)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, picture in enumerate(pictures):
            work = Path(tmp) / f"p{k:03d}"
            work.mkdir()
            png = work / "picture.png"
            cv2.imwrite(str(png), picture.image)
            results = {
                "vtkSurfaceNets2D": tool_surface_nets(picture),
                "find_contours+splprep": tool_find_contours(picture),
                "findContours+approxPolyDP": tool_opencv(picture),
                "abff-vtk fit": tool_ours(picture, png, work),
                REFERENCE: tool_find_contours(picture, spline=False),
            }
            for tool, result in results.items():
                row = measure(picture, result)
                row["tool"] = tool
                rows.append(row)
                brief = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()
                         if k not in ("notes", "picture", "kind")}  # fmt: skip
                print(f"[contour_tools] {picture.name} ({picture.kind}) {tool}: {brief}",
                      file=sys.stderr, flush=True)  # fmt: skip
    startup = _startup()
    total = time.perf_counter() - t0
    args.output.mkdir(parents=True, exist_ok=True)
    path = args.output / "contour_tools.md"
    path.write_text(report(rows, pictures, total, startup, command))
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
