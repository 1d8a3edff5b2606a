"""Seeded random simple closed outlines of six kinds, and the built-in crown at several rotations.

Shapes for benchmarks that no setting of the package was tuned on.  Like the
built-in suite (:mod:`abff_vtk.shapes`) every outline lies in the unit square
(its larger side spans ``[0.1, 0.9]``, the other one is centred), runs
counter-clockwise, and its points are evenly spaced by arc length (the
vertices of a polygon are points of it).  The kinds (:data:`KINDS`):

``smooth_star``
    ``r(t) = 1 + sum_j a_j cos(f_j t + p_j)``, stretched along one axis.
``spiky_star``
    A star polygon of 4 to 8 spikes whose outermost tip points along an
    axis: it alone is the extreme of the bounding box on that side.
``corner_spike``
    A spike whose tip is a corner of the bounding box: the same point is the
    largest (or smallest) in both x and y.  Even indices are crowns whose
    tallest spike leans out over the base, odd ones stars whose longest
    spike points diagonally.  This is the class that the distance-field
    start cuts off (issue 15).
``polygon``
    Random simple polygons of 5 to 12 vertices: even indices star-shaped
    (vertices sorted by angle), odd ones random points untangled by 2-opt
    (not star-shaped in general).
``thin``
    Thin parts: even indices dumbbells with a narrow neck, odd ones a disc
    with two to four thin arms; the narrowest part is 0.05 to 0.12 of the
    larger side of the bounding box.
``noisy``
    A smooth star with seeded noise along its normals, of 0.1 % to 0.5 % of
    the box.

Every outline is checked to be simple (by :func:`abff_vtk.points.as_contours`,
the check of ``fit(check_outline=True)``), to have no corner sharper than
:data:`MIN_ANGLE` degrees (polygons) and no part narrower than
:data:`MIN_WIDTH` of the box (:func:`narrowest_width`); a draw that fails is
replaced by the next draw of the same generator.  Shape ``i`` of kind ``k``
comes from ``numpy.random.default_rng((seed, k, i))``, so the same seed gives
the same arrays, and the first shapes of a kind do not depend on how many are
asked for.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .points import as_contours, signed_area
from .validation import check_integer, check_real

__all__ = [
    "KINDS",
    "CROWN_ANGLES",
    "MIN_WIDTH",
    "MIN_ANGLE",
    "RandomShape",
    "random_shapes",
    "rotated_shape",
    "crown_rotations",
    "narrowest_width",
    "corner_tip",
]

#: The kinds of :func:`random_shapes`, in the order they are generated.
KINDS = ("smooth_star", "spiky_star", "corner_spike", "polygon", "thin", "noisy")
#: Rotations (degrees) of :func:`crown_rotations`: the multiples of 90 keep the
#: crown's spike tips at corners of the bounding box (other corners, other sweep
#: directions); the others turn it obliquely to the grid.
CROWN_ANGLES = (30.0, 60.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
#: Narrowest part accepted (:func:`narrowest_width`), as a fraction of the larger
#: side of the bounding box: about half a knot interval of a 17 x 17 grid.
MIN_WIDTH = 0.04
#: Sharpest polygon corner accepted (degrees), convex or reflex.
MIN_ANGLE = 15.0
#: Draws tried for one shape before giving up (none needs more than a few).
_ATTEMPTS = 200
#: Where the larger side of the bounding box goes.
_LOW, _HIGH = 0.1, 0.9


@dataclass(frozen=True)
class RandomShape:
    """A generated closed outline.

    Attributes
    ----------
    name : str
        ``kind`` and index, e.g. ``"corner_spike03"``.
    kind : str
        One of :data:`KINDS`, or ``"crown_rotation"``.
    points : numpy.ndarray
        ``(N, 2)`` read-only points, counter-clockwise, in ``[0.1, 0.9]^2``.
    width : float
        :func:`narrowest_width` of the points (fraction of the box's larger side).
    noise : float
        RMS of the offsets along the normals that made a ``noisy`` outline, in the
        box's units (0 for the other kinds).  Its square is the *noise floor* of
        the geometric error G: the mean squared distance from the points to the
        smooth outline they were drawn from, which no smooth fit can beat by much.
    """

    name: str
    kind: str
    points: np.ndarray
    width: float
    noise: float = 0.0


# ------------------------------------------------------------------ sampling
def _even_polygon(vertices: np.ndarray, count: int) -> np.ndarray:
    """``count`` points along a closed polygon, every vertex one of them, spaced evenly per edge."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    length = np.hypot(edges[:, 0], edges[:, 1])
    share = (count - len(vertices)) * length / length.sum()
    extra = np.floor(share).astype(int)
    left = count - len(vertices) - int(extra.sum())
    extra[np.argsort(extra - share)[:left]] += 1  # largest remainders first
    per_edge = extra + 1
    edge = np.repeat(np.arange(len(vertices)), per_edge)
    step = np.arange(count) - np.repeat(np.cumsum(per_edge) - per_edge, per_edge)
    t = step / per_edge[edge]
    return vertices[edge] + t[:, None] * edges[edge]


def _even_curve(dense: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a dense closed polyline."""
    ring = np.vstack([dense, dense[:1]])
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(ring, axis=0).T))]
    target = np.linspace(0.0, arc[-1], count, endpoint=False)
    return np.c_[np.interp(target, arc, ring[:, 0]), np.interp(target, arc, ring[:, 1])]


def _polar_curve(radius: Callable[[np.ndarray], np.ndarray], count: int, dense: int) -> np.ndarray:
    angle = np.linspace(0.0, 2 * np.pi, dense, endpoint=False)
    r = radius(angle)
    return _even_curve(np.c_[r * np.cos(angle), r * np.sin(angle)], count)


def _into_box(points: np.ndarray) -> np.ndarray:
    """``points`` scaled and moved so that the bounding box's larger side is ``[0.1, 0.9]``.

    The map is the same increasing affine map in x and y, so an extreme point
    stays the extreme one; the result runs counter-clockwise.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    out = 0.5 + (points - 0.5 * (lo + hi)) * ((_HIGH - _LOW) / float(np.max(hi - lo)))
    return out[::-1] if signed_area(out) < 0 else out


def _symmetry(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One of the 8 symmetries of the square, chosen by ``rng``: exact, so extremes stay extremes."""
    flip = np.where(rng.random(2) < 0.5, -1.0, 1.0)
    out = points * flip
    return out[:, ::-1] if rng.random() < 0.5 else out


def _rotation(points: np.ndarray, degrees: float) -> np.ndarray:
    """``points`` turned counter-clockwise about the origin; exact for multiples of 90 degrees."""
    quarter = degrees / 90.0
    if quarter == round(quarter):
        c, s = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(quarter)) % 4]
    else:
        c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.c_[c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]]


# ------------------------------------------------------------------ checks
def narrowest_width(points: np.ndarray) -> float:
    """Smallest distance between two points of a closed outline that are far apart along it.

    "Far apart" is at least a quarter of the larger side of the bounding box of
    arc length, both ways round; the result is a fraction of that side.  Across
    a neck or an arm this is its width; at a sharp spike, the spike's width a
    few spacings back from its tip.

    Parameters
    ----------
    points : numpy.ndarray
        ``(N, 2)`` ordered points of a closed outline.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    >>> narrowest_width(square)   # opposite corners, and neighbours one side apart
    1.0
    """
    pts = np.asarray(points, dtype=float)
    side = float(np.max(np.ptp(pts, axis=0)))
    step = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    arc = np.r_[0.0, np.cumsum(step)[:-1]]
    apart = np.abs(arc[:, None] - arc[None, :])
    apart = np.minimum(apart, step.sum() - apart)
    dist = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    far = apart >= 0.25 * side
    return float(np.min(dist[far]) / side) if far.any() else 1.0


def corner_tip(points) -> int | None:
    """Index of a point that is a corner of the bounding box (extreme in x and in y), or ``None``.

    Examples
    --------
    >>> import numpy as np
    >>> corner_tip(np.array([[0, 0.5], [2, 0], [3, 2], [0, 1]]))   # (3, 2): max x, max y
    2
    >>> corner_tip(np.array([[0, 1], [1, 0], [2, 1], [1, 2]], float)) is None   # a diamond
    True
    """
    pts = np.asarray(points, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    at_x = (x == x.max()) | (x == x.min())
    at_y = (y == y.max()) | (y == y.min())
    both = np.flatnonzero(at_x & at_y)
    return int(both[0]) if len(both) else None


def _corner_angles(vertices: np.ndarray) -> np.ndarray:
    """Interior angles (degrees) at the vertices of a counter-clockwise polygon."""
    incoming = vertices - np.roll(vertices, 1, axis=0)
    outgoing = np.roll(vertices, -1, axis=0) - vertices
    turn = np.arctan2(
        incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0],
        np.einsum("ij,ij->i", incoming, outgoing),
    )
    return 180.0 - np.degrees(turn)


def _ccw(vertices: np.ndarray) -> np.ndarray:
    return vertices[::-1] if signed_area(vertices) < 0 else vertices


def _sharp(vertices: np.ndarray) -> bool:
    angles = _corner_angles(_ccw(vertices))
    return bool(np.any((angles < MIN_ANGLE) | (angles > 360.0 - MIN_ANGLE)))


def _acceptable(points: np.ndarray) -> bool:
    """Simple (as ``fit`` checks it) and nowhere narrower than :data:`MIN_WIDTH`."""
    try:
        as_contours(points, check_outline=True)
    except InputError:
        return False
    return narrowest_width(points) >= MIN_WIDTH


# ------------------------------------------------------------------ kinds
def _smooth_star(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    terms = int(rng.integers(1, 4))
    freq = rng.integers(2, 8, terms)
    amp = rng.random(terms)
    amp *= rng.uniform(0.1, 0.45) / amp.sum()
    phase = rng.uniform(0.0, 2 * np.pi, terms)
    stretch = rng.uniform(0.6, 1.0)

    def radius(a):
        return 1.0 + np.sum(amp[:, None] * np.cos(freq[:, None] * a + phase[:, None]), axis=0)

    return _polar_curve(radius, count, 40 * count) * [1.0, stretch]


def _star_vertices(rng, spikes: int, tip_angle: float, outer: tuple, inner: tuple) -> np.ndarray:
    """A star polygon: one tip of radius 1 at ``tip_angle``, the others and the notches drawn."""
    pitch = 2 * np.pi / spikes
    out_angle = tip_angle + pitch * (np.arange(spikes) + rng.uniform(-0.15, 0.15, spikes))
    out_angle[0] = tip_angle
    in_angle = out_angle + pitch * rng.uniform(0.35, 0.65, spikes)
    out_r = np.r_[1.0, rng.uniform(*outer, spikes - 1)]
    in_r = rng.uniform(*inner, spikes)
    angle = np.ravel(np.c_[out_angle, in_angle])
    r = np.ravel(np.c_[out_r, in_r])
    return np.c_[r * np.cos(angle), r * np.sin(angle)]


def _spiky_star(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    # the tip (1, 0) is the only point with x = 1: every other vertex has radius < 0.9
    spikes = int(rng.integers(4, 9))
    v = _star_vertices(rng, spikes, 0.0, (0.55, 0.9), (0.3, 0.6))
    return None if _sharp(v) else _symmetry(_even_polygon(v, count), rng)


def _corner_star(rng: np.random.Generator) -> np.ndarray:
    # tip at radius 1 on the diagonal: x = y = 0.7071; every other vertex has
    # radius < 0.69, so both of its coordinates are smaller
    spikes = int(rng.integers(4, 9))
    return _star_vertices(rng, spikes, np.pi / 4, (0.45, 0.68), (0.25, 0.45))


def _crown(rng: np.random.Generator) -> np.ndarray:
    # base [0, 1] x {0}; the tallest spike (height h, right) leans out over the
    # base, so it is the largest x and the largest y; the others are lower and
    # the left one leans at most as far as the right one
    spikes = int(rng.integers(3, 6))
    h = rng.uniform(0.6, 1.1)
    lean = rng.uniform(0.05, 0.25)
    tip_x = np.linspace(1.0, 0.0, spikes) + np.r_[lean, rng.uniform(-0.08, 0.08, spikes - 2),
                                                  -rng.uniform(-0.1, lean)]  # fmt: skip
    tip_y = np.r_[h, h * rng.uniform(0.55, 0.9, spikes - 1)]
    mid = 0.5 * (tip_x[:-1] + tip_x[1:]) + rng.uniform(-0.2, 0.2, spikes - 1) / spikes
    low = h * rng.uniform(0.25, 0.5, spikes - 1)
    top = np.empty((2 * spikes - 1, 2))
    top[0::2] = np.c_[tip_x, tip_y]
    top[1::2] = np.c_[mid, low]
    return np.vstack([[[0.0, 0.0], [1.0, 0.0]], top])


def _corner_spike(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    v = _crown(rng) if index % 2 == 0 else _corner_star(rng)
    return None if _sharp(v) else _symmetry(_even_polygon(v, count), rng)


def _untangled(points: np.ndarray) -> np.ndarray:
    """The points in an order without crossing edges (2-opt: reverse a run while two edges cross)."""
    order = np.arange(len(points))
    n = len(points)
    i, j = np.triu_indices(n, 2)
    keep = ~((i == 0) & (j == n - 1))  # edges sharing a vertex
    i, j = i[keep], j[keep]
    for _ in range(10 * n * n):  # each reversal shortens the tour, so this ends
        p = points[order]
        a, b = p[i], p[(i + 1) % n]
        c, d = p[j], p[(j + 1) % n]

        def side(u, v, w):
            return np.sign((v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1])
                           - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0]))  # fmt: skip

        cross = (side(a, b, c) * side(a, b, d) < 0) & (side(c, d, a) * side(c, d, b) < 0)
        if not cross.any():
            return p
        k = int(np.argmax(cross))
        order[i[k] + 1 : j[k] + 1] = order[i[k] + 1 : j[k] + 1][::-1]
    return points[order]


def _polygon(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    corners = int(rng.integers(5, 13))
    if index % 2 == 0:
        angle = np.sort(rng.uniform(0.0, 2 * np.pi, corners))
        r = rng.uniform(0.35, 1.0, corners)
        v = np.c_[r * np.cos(angle), r * np.sin(angle)]
    else:
        v = _untangled(rng.random((corners, 2)))
    return None if _sharp(v) else _even_polygon(_ccw(v), count)


def _dumbbell(rng: np.random.Generator, count: int) -> Callable[[float], np.ndarray]:
    # an ellipse x = cos t, y = lobe sin t pinched to a neck around x0: the
    # half-height factor is neck / 2 along a bar, then rises to the lobe's by a
    # smooth step (u: the distance from x0 as a fraction of the way to the end)
    x0 = rng.uniform(-0.2, 0.2)
    lobes = rng.uniform(0.45, 0.8, 2)
    bar = rng.uniform(0.05, 0.3)
    rise = rng.uniform(0.15, 0.35)
    turn = rng.uniform(0.0, 360.0)
    t = np.linspace(0.0, 2 * np.pi, 40 * count, endpoint=False)
    x = np.cos(t)
    u = np.where(x > x0, (x - x0) / (1 - x0), (x0 - x) / (1 + x0))
    u = np.clip((u - bar) / rise, 0.0, 1.0)
    step = u * u * (3 - 2 * u)
    lobe = np.where(x > x0, lobes[0], lobes[1])

    def outline(neck: float) -> np.ndarray:
        g = 0.5 * neck + (lobe - 0.5 * neck) * step
        return _rotation(np.c_[x, np.sin(t) * g], turn)

    return outline


def _arms(rng: np.random.Generator, count: int) -> Callable[[float], np.ndarray]:
    # a unit disc with arms of half-width a along directions at least 60 degrees apart
    arms = int(rng.integers(2, 5))
    # evenly spread directions, each moved by at most a sixth of the pitch: >= 60 degrees apart
    pitch = 2 * np.pi / arms
    direction = rng.uniform(0, 2 * np.pi) + pitch * (np.arange(arms) + rng.uniform(-1, 1, arms) / 6)
    reach = rng.uniform(1.8, 3.0, arms)
    angle = np.linspace(0.0, 2 * np.pi, 200 * count, endpoint=False)
    delta = angle[None, :] - direction[:, None]
    sin, cos = np.abs(np.sin(delta)), np.cos(delta)

    def outline(neck: float) -> np.ndarray:
        half = 0.5 * neck
        with np.errstate(divide="ignore"):
            side = np.where((cos > 0) & (sin < half), half / sin, 0.0)
        r = np.maximum(1.0, np.max(np.minimum(side, reach[:, None]), axis=0))
        return np.c_[r * np.cos(angle), r * np.sin(angle)]

    return outline


def _thin(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    target = rng.uniform(0.05, 0.12)  # narrowest part / larger side of the box
    outline = (_dumbbell if index % 2 == 0 else _arms)(rng, count)
    side = 1.0
    for _ in range(2):  # the width hardly moves the box: two passes settle it
        side = float(np.max(np.ptp(outline(target * side), axis=0)))
    return _even_curve(outline(target * side), count)


def _noisy(rng: np.random.Generator, count: int, index: int) -> np.ndarray:
    smooth = _smooth_star(rng, count, index)
    side = float(np.max(np.ptp(smooth, axis=0)))
    tangent = np.roll(smooth, -1, axis=0) - np.roll(smooth, 1, axis=0)
    normal = np.c_[tangent[:, 1], -tangent[:, 0]] / np.hypot(*tangent.T)[:, None]
    sigma = rng.uniform(0.001, 0.005) * side
    offsets = rng.normal(0.0, sigma, count)
    return smooth + normal * offsets[:, None], float(np.sqrt(np.mean(offsets**2)))


_MAKERS = {
    "smooth_star": _smooth_star,
    "spiky_star": _spiky_star,
    "corner_spike": _corner_spike,
    "polygon": _polygon,
    "thin": _thin,
    "noisy": _noisy,
}


def _one_shape(seed: int, kind_number: int, index: int, count: int) -> tuple[np.ndarray, float]:
    """The points of one shape and the RMS of its noise (box units; 0 but for ``noisy``)."""
    kind = KINDS[kind_number]
    rng = np.random.default_rng((seed, kind_number, index))
    for _ in range(_ATTEMPTS):
        raw = _MAKERS[kind](rng, count, index)
        if raw is None:
            continue
        raw, noise = raw if isinstance(raw, tuple) else (raw, 0.0)
        points = _into_box(raw)
        if _acceptable(points):
            points.setflags(write=False)
            return points, noise * (_HIGH - _LOW) / float(np.max(np.ptp(raw, axis=0)))
    raise RuntimeError(f"no acceptable {kind} shape in {_ATTEMPTS} draws (seed {seed})")


# ------------------------------------------------------------------ public
def random_shapes(
    seed: int = 2027, per_kind: int = 12, points: int = 300, *, kinds: Sequence[str] = KINDS
) -> dict[str, RandomShape]:
    """``per_kind`` seeded random simple closed outlines of each kind.

    Parameters
    ----------
    seed : int
        Seed of every random choice (a non-negative integer).
    per_kind : int
        Shapes of each kind, at least 1.
    points : int
        Points per outline, at least 50.
    kinds : sequence of str
        Which of :data:`KINDS` (all by default), generated in the order of :data:`KINDS`.

    Returns
    -------
    dict of str to RandomShape
        Keyed by name (``"smooth_star00"`` ...), kind by kind.

    Raises
    ------
    InputError
        A seed, count or kind that is not valid.

    Examples
    --------
    >>> from abff_vtk.random_shapes import random_shapes
    >>> shapes = random_shapes(per_kind=1, points=120, kinds=("corner_spike", "thin"))
    >>> [(s.name, s.kind, s.points.shape) for s in shapes.values()]
    [('corner_spike00', 'corner_spike', (120, 2)), ('thin00', 'thin', (120, 2))]
    >>> corner_tip(shapes["corner_spike00"].points) is not None   # a point at a box corner
    True
    """
    seed = check_integer(seed, "seed", minimum=0)
    per_kind = check_integer(per_kind, "per_kind", minimum=1)
    points = check_integer(points, "points", minimum=50)
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or isinstance(kinds, str):
        raise InputError(f"kinds must be names from {', '.join(KINDS)}, got {kinds!r}")
    out = {}
    for number, kind in enumerate(KINDS):
        if kind not in kinds:
            continue
        for index in range(per_kind):
            pts, noise = _one_shape(seed, number, index, points)
            name = f"{kind}{index:02d}"
            out[name] = RandomShape(name, kind, pts, narrowest_width(pts), noise)
    return out


def rotated_shape(points, angle: float) -> np.ndarray:
    """An outline turned counter-clockwise by ``angle`` degrees and scaled back into the unit square.

    The larger side of the new bounding box spans ``[0.1, 0.9]`` and the other
    is centred; multiples of 90 degrees are exact (the extreme points of the
    turned outline are exactly the turned extreme points).

    Parameters
    ----------
    points : array_like
        ``(N, 2)`` ordered points of a closed outline.
    angle : float
        Degrees, counter-clockwise.

    Returns
    -------
    numpy.ndarray
        ``(N, 2)``, counter-clockwise.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float)
    >>> rotated_shape(square, 90).round(3).tolist()
    [[0.7, 0.1], [0.7, 0.9], [0.3, 0.9], [0.3, 0.1]]
    """
    pts = as_contours(points, check_outline=False)
    if len(pts) != 1:
        raise InputError("points must be one contour, an (N, 2) array")
    angle = check_real(angle, "angle")
    return _into_box(_rotation(pts[0], angle))


def crown_rotations(angles: Sequence[float] = CROWN_ANGLES) -> dict[str, RandomShape]:
    """The built-in ``crown1`` turned by each of ``angles`` (degrees).

    Returns
    -------
    dict of str to RandomShape
        Keyed ``"crown1_rot030"`` ..., of kind ``"crown_rotation"``.

    Examples
    --------
    >>> from abff_vtk.random_shapes import crown_rotations
    >>> list(crown_rotations((90, 135)))
    ['crown1_rot090', 'crown1_rot135']
    """
    from .shapes import load_shape

    crown = load_shape("crown1").points
    out = {}
    for angle in angles:
        pts = rotated_shape(crown, angle)
        pts.setflags(write=False)
        name = f"crown1_rot{float(angle):03.0f}"
        out[name] = RandomShape(name, "crown_rotation", pts, narrowest_width(pts))
    return out
