"""Grid sizes that represent a shape: its narrowest feature, and sizes that let the start hold it.

The smallest feature of an outline is its thinnest part or narrowest gap.  It
is measured with *shrinking balls* (Ma et al.): at each raw point, the largest
disc tangent to the outline there (on the inner side, then on the outer side)
that holds no other raw point.  A ball that touches the outline again far away
along it (more than a half-turn of its own circumference) spans a thin part or
a gap; one that touches it nearby is only following curvature or a corner and
is ignored.  Candidate knot spacings start at a fraction of the smallest such
width and grow by :data:`GROWTH`; a size *represents* the shape when its
distance-field fit (the ABFF start) has exactly the expected number of zero-set
components.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..points import Frame, outward_normals
from ..spline import MAX_GRID_SIDE, ImplicitBSpline
from ..zeroset import ZeroSet, zero_set
from .dff import field_sampling, fit_distance_field
from .layout import GridLayout

__all__ = [
    "feature_width",
    "size_for_spacing",
    "representable_size",
    "candidate_sizes",
    "CalibrationStart",
    "distance_start",
    "start_components",
    "layout_zeros",
    "pixel_max_size",
    "PICTURE_MIN_SIZE",
    "PICTURE_TOLERANCE",
]

#: Knot intervals across the thinnest part that the first size allows.
INTERVALS_PER_FEATURE = 1.0


#: Factor by which the grid grows between tries.
GROWTH = 1.25


#: Fraction of the raw points whose balls must be at least the feature width.
WIDTH_FRACTION = 0.2


def _shrinking_balls(points: np.ndarray, normals: np.ndarray, arc: np.ndarray, perimeter: float):
    """Radius of the empty ball tangent at each point on the side of ``-normals``."""
    from scipy.spatial import cKDTree  # only auto sizing needs it (and it costs 0.08 s to import)

    tree = cKDTree(points)
    n = len(points)
    radius = np.full(n, 0.5 * np.ptp(points, axis=0).max())
    touch = np.full(n, -1)
    for _ in range(30):
        centre = points - radius[:, None] * normals
        dist, idx = tree.query(centre, k=2)
        # the nearest other point (the ball's own point is at distance radius)
        q = np.where(idx[:, 0] == np.arange(n), idx[:, 1], idx[:, 0])
        dq = np.where(idx[:, 0] == np.arange(n), dist[:, 1], dist[:, 0])
        inside = dq < radius * (1 - 1e-9)
        if not np.any(inside):
            break
        d = points[q] - points
        denom = 2.0 * np.einsum("ij,ij->i", d, -normals)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(denom > 0, np.einsum("ij,ij->i", d, d) / denom, radius)
        radius = np.where(inside, np.minimum(new, radius), radius)
        touch = np.where(inside, q, touch)
    along = np.abs(arc[np.maximum(touch, 0)] - arc)
    along = np.minimum(along, perimeter - along)
    far = (touch >= 0) & (along > np.pi * radius)
    return radius, far


def feature_width(contours: Sequence[np.ndarray]) -> float:
    """Width of the thinnest part or narrowest gap of the outline(s).

    The width is the diameter of the "far" balls (see the module notes) at a
    low quantile: :data:`WIDTH_FRACTION` of all raw points have thinner ones.
    Returns ``inf`` when fewer balls than that span a part (a convex outline).
    """
    pts, nrm, arc, owner = [], [], [], []
    for i, c in enumerate(contours):
        seg = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
        pts.append(c)
        nrm.append(outward_normals(c))
        arc.append(np.r_[0.0, np.cumsum(seg)[:-1]] + i * 1e9)  # contours far apart in arc
        owner.append(np.full(len(c), np.sum(seg)))
    pts, nrm, arc = np.concatenate(pts), np.concatenate(nrm), np.concatenate(arc)
    perimeter = float(np.max(np.concatenate(owner))) + 2e9 * len(contours)
    widths = []
    for side in (1.0, -1.0):  # inner balls (thickness), outer balls (gaps)
        r, far = _shrinking_balls(pts, side * nrm, arc, perimeter)
        widths.append(2.0 * r[far])
    widths = np.concatenate(widths)
    if widths.size < max(3, WIDTH_FRACTION * len(pts)):
        return float("inf")
    # a low percentile, not the minimum: the tips of sharp spikes are thin too
    # but only over a few points, and they do not break the topology
    return float(np.quantile(widths, WIDTH_FRACTION * len(pts) / widths.size))


def size_for_spacing(
    layout_domain, spacing: float, order: int, cell_aspect: float = 1.0
) -> tuple[int, int]:
    """``(m, n)`` giving knot intervals of at most ``spacing`` over the domain.

    With ``cell_aspect`` ``a`` (the ratio of the y interval to the x one; for a
    picture, the pixel's height over its width, so that the cells are square in
    pixels) the intervals are at most ``spacing / sqrt(a)`` along x and
    ``spacing * sqrt(a)`` along y.

    Examples
    --------
    >>> size_for_spacing((0.0, 10.0, 0.0, 10.0), 1.0, 3)
    (12, 12)
    >>> size_for_spacing((0.0, 10.0, 0.0, 10.0), 1.0, 3, cell_aspect=4.0)
    (7, 22)
    """
    x0, x1, y0, y1 = layout_domain
    root = float(np.sqrt(cell_aspect))
    n = int(np.ceil((x1 - x0) * root / spacing)) + order - 1
    m = int(np.ceil((y1 - y0) / (spacing * root))) + order - 1
    return (max(m, 2 * order - 1), max(n, 2 * order - 1))


#: Pixels per knot interval at the finest grid the size search tries on a picture's contour
#: (chosen with ``python benchmarks/real_images.py``: more curves come within the fidelity
#: tolerance of their outline at 3 than at 4, see the closing notes of issue 14).
#: (And the default RMS tolerance of that search, in pixels: :data:`PICTURE_TOLERANCE`.)
PIXELS_PER_KNOT = 3.0

#: Default RMS tolerance of the command line's size search on a picture's contour, in pixels:
#: thresholded outlines carry about this much pixel noise, which no grid should chase.
PICTURE_TOLERANCE = 0.25

#: The smallest grid side the command line's size search tries on a picture's contour (the
#: fixed default), and the floor of :func:`pixel_max_size`.
PICTURE_MIN_SIZE = 17

#: Pixels per knot interval that :func:`pixel_max_size` allows on a small contour ...
FINE_PIXELS_PER_KNOT = 1.5

#: ... up to this grid side (a contour of about 120 pixels), where fits cost tenths of a second.
SMALL_PICTURE_SIZE = 97


def pixel_max_size(
    contours: Sequence[np.ndarray],
    *,
    pixel_spacing: Sequence[float] = (1.0, 1.0),
    order: int = 3,
    margin: float = 0.1,
) -> int:
    """The largest grid side worth trying on contours traced in a picture.

    Knot intervals of :data:`PIXELS_PER_KNOT` pixels resolve features of a
    few pixels (the horse's legs need about five), and finer grids cost
    more than they resolve in a pixel outline, so the cap follows the
    contours' extent in pixels (with the domain margin):
    ``ceil(extent * (1 + 2 margin) / 3) + K - 1``,
    at least :data:`PICTURE_MIN_SIZE` and at most the largest grid side.  A
    small contour may go finer, to a knot interval per
    :data:`FINE_PIXELS_PER_KNOT` pixels up to :data:`SMALL_PICTURE_SIZE`: its
    fits cost little, and a 17 x 17 grid on a 30-pixel coin is two
    pixels per knot, coarser than its outline's corners.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> pixel_max_size([np.c_[200 * np.cos(t), 50 * np.sin(t)]])   # 400 x 100 pixels
    162
    >>> pixel_max_size([np.c_[2 * np.cos(t), np.sin(t)]], pixel_spacing=(0.01, 0.01))
    162
    >>> pixel_max_size([np.c_[10 * np.cos(t), 10 * np.sin(t)]])   # a 20-pixel disc
    18
    """
    points = np.concatenate([np.asarray(c, dtype=float) for c in contours])
    sx, sy = (float(v) for v in pixel_spacing)
    extent = max(np.ptp(points[:, 0]) / sx, np.ptp(points[:, 1]) / sy)
    side = int(np.ceil(extent * (1.0 + 2.0 * margin) / PIXELS_PER_KNOT)) + order - 1
    # small contours are cheap to fit finely: a knot per 1.5 pixels, up to SMALL_PICTURE_SIZE
    fine = int(np.ceil(extent * (1.0 + 2.0 * margin) / FINE_PIXELS_PER_KNOT)) + order - 1
    floor = max(PICTURE_MIN_SIZE, min(fine, SMALL_PICTURE_SIZE))
    return int(min(max(side, floor), MAX_GRID_SIDE))


def layout_zeros(coef: np.ndarray, layout: GridLayout) -> ZeroSet:
    """The zero set of the coefficients ``coef`` on ``layout`` (normalised frame)."""
    # the layout's knots are uniform by construction; a fit calls this once per cycle
    kx, ky = layout.knots_x, layout.knots_y
    spacing = ((kx[-1] - kx[0]) / (kx.size - 1), (ky[-1] - ky[0]) / (ky.size - 1))
    return zero_set(ImplicitBSpline._unchecked(layout.order, kx, ky, coef, spacing))


@dataclass(frozen=True)
class CalibrationStart:
    """Coefficients calibration starts from at one size, and their zero set (normalised frame).

    The distance-field fit (the paper's ABFF start) is computed once per
    size: the size search counts its components, and the fit at that size
    starts from it.  ``seconds`` holds the time of the ``"dff"`` fit and of
    its ``"initial_branches"`` (the zero set).  The other start, an algebraic
    fit, is :func:`abff_vtk.fitting.starts.algebraic_start`.
    """

    layout: GridLayout
    coefficients: np.ndarray
    zeros: ZeroSet
    seconds: tuple[tuple[str, float], ...] = ()
    #: what the coefficients are, for the report (:mod:`abff_vtk.fitting.starts`)
    name: str = "distance-field fit"


def distance_start(local, order, size, margin) -> CalibrationStart:
    """The distance-field fit of the normalised contours ``local`` at ``size``, with its zero set."""
    t0 = time.perf_counter()
    layout = GridLayout.around(local, order=order, size=size, margin=margin)
    coef = fit_distance_field(local, layout, field_sampling(local, layout))
    coef.setflags(write=False)  # shared by the size search and the fit: nobody changes it
    t1 = time.perf_counter()
    zeros = layout_zeros(coef, layout)
    t2 = time.perf_counter()
    return CalibrationStart(layout, coef, zeros, (("dff", t1 - t0), ("initial_branches", t2 - t1)))


def start_components(local, order, size, margin) -> int:
    """Zero-set components of the distance-field fit (the ABFF start) at ``size``."""
    return distance_start(local, order, size, margin).zeros.count


def candidate_sizes(contours, order, margin, max_size, min_size=None, cell_aspect=1.0):
    """Candidate sizes: from the feature width (at least 8 intervals), growing by GROWTH.

    Each side is at least ``min_size`` (when given) and at most ``max_size``; the
    knot cells have the shape ``cell_aspect`` asks for (:func:`size_for_spacing`).
    """
    frame = Frame.of(contours)
    local = [frame.to_normalised(c) for c in contours]
    probe = GridLayout.around(local, order=order, size=(2 * order, 2 * order), margin=margin)
    extent = max(probe.domain[1] - probe.domain[0], probe.domain[3] - probe.domain[2])
    width = feature_width(local)
    spacing = min(max(width / INTERVALS_PER_FEATURE, extent / 60.0), extent / 8.0)
    size = size_for_spacing(probe.domain, spacing, order, cell_aspect)
    if min_size is not None:
        size = (max(size[0], min_size), max(size[1], min_size))
    while True:
        size = (min(size[0], max_size), min(size[1], max_size))
        yield local, size
        if max(size) >= max_size:
            return
        size = (int(np.ceil(size[0] * GROWTH)), int(np.ceil(size[1] * GROWTH)))


def representable_size(
    contours: Sequence[np.ndarray], *, order: int, margin: float, max_size: int = 65, known=None
) -> tuple[tuple[int, int] | None, list[tuple[int, int]]]:
    """Smallest candidate size whose distance-field fit has the expected topology.

    ``known`` maps sizes to their :class:`CalibrationStart` when some are already
    computed (they are not computed again).  Returns that size (``None`` if
    none up to ``max_size``) and the sizes tried.
    """
    known = known or {}
    tried = []
    for local, size in candidate_sizes(contours, order, margin, max_size):
        tried.append(size)
        start = known.get(size) or distance_start(local, order, size, margin)
        if start.zeros.count == len(contours):
            return size, tried
    return None, tried
