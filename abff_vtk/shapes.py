"""Built-in test shapes: the paper's 16 outlines (our own parametrisations) and extras.

All shapes live in the unit square ``[0, 1]^2``, run counter-clockwise and are
sampled deterministically (the noisy one with a fixed seed).  The names follow
the paper's Table 3; the parametrisations are ours, so the numbers are not the
paper's numbers, only comparable in kind.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = [
    "Shape",
    "PAPER_SHAPES",
    "EXTRA_SHAPES",
    "SHAPE_NAMES",
    "load_shape",
    "shape_points",
    "shape_suite",
]


@dataclass(frozen=True)
class Shape:
    """A named closed outline: ordered ``(N, 2)`` points and a one-line description."""

    name: str
    points: np.ndarray
    description: str


def _closed_param(fn: Callable[[np.ndarray], np.ndarray], count: int) -> np.ndarray:
    """Sample a closed parametric curve ``fn(t)``, ``t`` in [0, 1), uniformly in arc length."""
    fine = np.linspace(0.0, 1.0, 20 * count + 1)
    pts = fn(fine)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    target = np.linspace(0.0, s[-1], count, endpoint=False)
    t = np.interp(target, s, fine)
    return fn(t)


def _polar(radius: Callable[[np.ndarray], np.ndarray], count: int, centre=(0.5, 0.5)):
    def fn(t):
        a = 2 * np.pi * t
        r = radius(a)
        return np.c_[centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)]

    return _closed_param(fn, count)


def _polygon(vertices, count: int) -> np.ndarray:
    """Points evenly spaced along a closed polygon, every vertex included."""
    v = np.asarray(vertices, dtype=float)
    edges = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(edges, axis=1)
    per_edge = np.maximum(1, np.round(count * length / length.sum()).astype(int))
    pts = [v[i] + np.outer(np.arange(k) / k, edges[i]) for i, k in enumerate(per_edge)]
    return np.concatenate(pts)


def _thick_path(path: Callable[[np.ndarray], np.ndarray], width: float, count: int) -> np.ndarray:
    """Outline of a path thickened to ``width`` with round caps."""
    s = np.linspace(0.0, 1.0, 400)
    c = path(s)
    d = np.gradient(c, axis=0)
    nrm = np.c_[-d[:, 1], d[:, 0]]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    h = 0.5 * width
    left = c + h * nrm
    right = (c - h * nrm)[::-1]
    a0 = np.arctan2(nrm[-1, 1], nrm[-1, 0])
    cap_end = (
        c[-1]
        + h * np.c_[np.cos(a0 - np.linspace(0, np.pi, 40)), np.sin(a0 - np.linspace(0, np.pi, 40))]
    )
    a1 = np.arctan2(-nrm[0, 1], -nrm[0, 0])
    cap_start = (
        c[0]
        + h * np.c_[np.cos(a1 - np.linspace(0, np.pi, 40)), np.sin(a1 - np.linspace(0, np.pi, 40))]
    )
    ring = np.concatenate([left, cap_end[1:-1], right, cap_start[1:-1]])
    ring = np.concatenate([ring, ring[:1]])
    seg = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(seg)]
    target = np.linspace(0.0, arc[-1], count, endpoint=False)
    pts = np.c_[np.interp(target, arc, ring[:, 0]), np.interp(target, arc, ring[:, 1])]
    if _area(pts) < 0:
        pts = pts[::-1]
    return pts


def _area(p: np.ndarray) -> float:
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def _heart(t: np.ndarray) -> np.ndarray:
    a = 2 * np.pi * t
    x = 16 * np.sin(a) ** 3
    y = 13 * np.cos(a) - 5 * np.cos(2 * a) - 2 * np.cos(3 * a) - np.cos(4 * a)
    return np.c_[0.5 - x / 38.0, 0.53 + y / 38.0]


def _vase(t: np.ndarray) -> np.ndarray:
    # profile half-width w(v) for height v in [0, 1]; the outline runs up the right side
    def width(v):
        return 0.1 + 0.14 * np.sin(np.pi * 1.25 * v) ** 2 * (1 - 0.55 * v) + 0.05 * v**4

    u = np.asarray(t, dtype=float) % 1.0
    out = np.empty((u.size, 2))
    parts = [(0.0, 0.2), (0.2, 0.5), (0.5, 0.7), (0.7, 1.0)]
    for k, (a, b) in enumerate(parts):
        sel = (u >= a) & (u < b) if k < 3 else (u >= a)
        s = (u[sel] - a) / (b - a)
        if k == 0:  # bottom, left to right
            w0 = width(0.0)
            out[sel] = np.c_[0.5 - w0 + 2 * w0 * s, np.full(s.size, 0.1)]
        elif k == 1:  # right side, bottom to top
            v = s
            out[sel] = np.c_[0.5 + width(v), 0.1 + 0.8 * v]
        elif k == 2:  # top, right to left
            w1 = width(1.0)
            out[sel] = np.c_[0.5 + w1 - 2 * w1 * s, np.full(s.size, 0.9)]
        else:  # left side, top to bottom
            v = 1 - s
            out[sel] = np.c_[0.5 - width(v), 0.1 + 0.8 * v]
    return out


def _build() -> dict[str, Shape]:
    rng = np.random.default_rng(20260214)
    shapes: list[Shape] = []

    def add(name, pts, text):
        pts = np.asarray(pts, dtype=float)
        if _area(pts) < 0:
            pts = pts[::-1]
        pts.setflags(write=False)
        shapes.append(Shape(name, pts, text))

    add("bigcycle", _polar(lambda a: 0.42 + 0 * a, 200), "circle of radius 0.42")
    add("circle", _polar(lambda a: 0.3 + 0 * a, 200), "circle of radius 0.3")
    add(
        "cncv1",
        _polar(lambda a: 0.3 * (1 + 0.3 * np.cos(3 * a)), 300),
        "three-lobed concave outline, 300 points",
    )
    add(
        "cncv2",
        _polar(lambda a: 0.28 * (1 + 0.45 * np.cos(2 * a)), 250),
        "peanut with a narrow waist",
    )
    add(
        "concave",
        _closed_param(
            lambda t: np.c_[
                0.5 + 0.36 * np.cos(2 * np.pi * t),
                0.5 + 0.24 * np.sin(2 * np.pi * t) - 0.14 * np.cos(2 * np.pi * t) ** 2,
            ],
            240,
        ),
        "kidney: an ellipse bent in at the top",
    )
    add(
        "crown1",
        _polygon(
            [
                (0.1, 0.15),
                (0.9, 0.15),
                (0.9, 0.85),
                (0.7, 0.5),
                (0.5, 0.85),
                (0.3, 0.5),
                (0.1, 0.85),
            ],
            260,
        ),
        "crown with three sharp points",
    )
    add(
        "crown2",
        _polygon(
            [
                (0.1, 0.25),
                (0.9, 0.25),
                (0.9, 0.75),
                (0.8, 0.55),
                (0.7, 0.75),
                (0.6, 0.55),
                (0.5, 0.75),
                (0.4, 0.55),
                (0.3, 0.75),
                (0.2, 0.55),
                (0.1, 0.75),
            ],
            300,
        ),
        "crown with five sharp points",
    )
    add(
        "fork",
        _polygon(
            [
                (0.42, 0.1),
                (0.58, 0.1),
                (0.58, 0.4),
                (0.8, 0.5),
                (0.8, 0.9),
                (0.68, 0.9),
                (0.68, 0.58),
                (0.5, 0.5),
                (0.32, 0.58),
                (0.32, 0.9),
                (0.2, 0.9),
                (0.2, 0.5),
                (0.42, 0.4),
            ],
            300,
        ),
        "tuning fork: two prongs on a handle",
    )
    add(
        "leftcycle",
        _polar(lambda a: 0.25 + 0 * a, 54, centre=(0.35, 0.5)),
        "circle of radius 0.25 left of centre, 54 points",
    )
    add("littlecycle", _polar(lambda a: 0.15 + 0 * a, 120), "circle of radius 0.15")
    add(
        "rectangle",
        _polygon([(0.15, 0.25), (0.85, 0.25), (0.85, 0.75), (0.15, 0.75)], 240),
        "axis-aligned rectangle 0.7 x 0.5",
    )
    add(
        "revs",
        _thick_path(lambda s: np.c_[0.15 + 0.7 * s, 0.5 + 0.12 * np.sin(2 * np.pi * s)], 0.14, 300),
        "one period of a sine wave thickened to 0.14",
    )
    add(
        "triangle",
        _polygon([(0.1, 0.15), (0.9, 0.15), (0.5, 0.85)], 240),
        "triangle with sharp corners",
    )
    add("vase", _closed_param(_vase, 300), "vase: bulging body, narrow neck, flat top and bottom")
    add(
        "vers1",
        _thick_path(
            lambda s: np.c_[
                0.5 + 0.15 * np.sin(2 * np.pi * (s - 0.5)) * (1 - 0.2 * s), 0.15 + 0.7 * s
            ],
            0.12,
            300,
        ),
        "an S thickened to 0.12",
    )
    add("xinzang", _closed_param(_heart, 300), "heart (xinzang) with a cusp at the top")
    # extras (not in the paper)
    w = 0.02  # leg width: thinner than a knot interval of a 17 x 17 grid
    legs = [(0.18, 0.1), (0.18 + w, 0.1), (0.18 + w, 0.5)]
    for x in (0.39, 0.61):
        legs += [(x - w / 2, 0.5), (x - w / 2, 0.1), (x + w / 2, 0.1), (x + w / 2, 0.5)]
    legs += [(0.82 - w, 0.5), (0.82 - w, 0.1), (0.82, 0.1), (0.82, 0.75), (0.18, 0.75)]
    add(
        "table",
        _polygon(legs, 400),
        "table with four legs 0.02 wide (thinner than a 17 x 17 knot interval)",
    )
    add(
        "star",
        _polygon(
            [
                (
                    0.5 + (0.42 if k % 2 == 0 else 0.17) * np.cos(np.pi * k / 8 + np.pi / 2),
                    0.5 + (0.42 if k % 2 == 0 else 0.17) * np.sin(np.pi * k / 8 + np.pi / 2),
                )
                for k in range(16)
            ],
            320,
        ),
        "eight-pointed star with sharp spikes",
    )
    blob = _polar(lambda a: 0.3 * (1 + 0.15 * np.cos(2 * a) + 0.08 * np.sin(3 * a)), 300)
    add(
        "noisy",
        blob + rng.normal(0.0, 0.002 * float(np.ptp(blob, axis=0).max()), blob.shape),
        "smooth blob with Gaussian noise of 0.2% of its size (seeded)",
    )
    return {s.name: s for s in shapes}


_SHAPES = _build()
PAPER_SHAPES = tuple(list(_SHAPES)[:16])
EXTRA_SHAPES = tuple(list(_SHAPES)[16:])
SHAPE_NAMES = PAPER_SHAPES + EXTRA_SHAPES


def load_shape(name: str) -> Shape:
    """One built-in shape by name.

    Examples
    --------
    >>> load_shape("cncv1").points.shape
    (300, 2)
    """
    try:
        return _SHAPES[name]
    except KeyError:
        raise InputError(
            f"unknown shape {name!r}; choose one of {', '.join(SHAPE_NAMES)}"
        ) from None


def shape_points(*, name: str) -> np.ndarray:
    """Points of a built-in shape: the ``abff_vtk.point_sources`` entry point ``shape``.

    Examples
    --------
    >>> shape_points(name="leftcycle").shape
    (54, 2)
    """
    return load_shape(name).points


def shape_suite(names: Iterable[str] | None = None) -> list[Shape]:
    """The paper's 16 shapes (default), or the named ones."""
    return [load_shape(n) for n in (names or PAPER_SHAPES)]
