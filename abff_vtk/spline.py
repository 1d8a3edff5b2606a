"""The implicit algebraic B-spline curve ``f(x, y) = 0``.

Coordinate convention: points are ``(x, y)``; the coefficient grid is indexed
``c[s, t]`` with ``s`` the row (the y index) and ``t`` the column (the x index),
so that ``f(x, y) = sum_s sum_t c[s, t] N_s(y) N_t(x)``.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .basis import SUPPORTED_ORDERS, collocation_array, collocation_matrix, knot_spans, local_basis
from .errors import AbffError, CurveFormatError, InputError
from .validation import (
    _array_input,
    _json_safe,
    _NonFiniteToken,
    _numbers,
    _real_array,
    _refuse_constant,
    as_point_array,
    check_integer,
    check_real,
)

if TYPE_CHECKING:  # VTK and PyVista load on first use only
    import pyvista
    from numpy.typing import ArrayLike

    from ._types import PointsLike, ResolutionLike
    from .measures import BranchReport

__all__ = [
    "ImplicitBSpline",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAX_GRID_SIDE",
    "MAX_COEFFICIENTS",
    "MAX_CURVE_FILE_BYTES",
    "check_order",
    "check_grid",
]

FORMAT_NAME = "abff-vtk.implicit-bspline"
FORMAT_VERSION = 1
#: Points evaluated at once (bounds the memory of an evaluation).
_CHUNK = 1 << 15
#: Largest number of coefficient rows or columns of a curve.
MAX_GRID_SIDE = 1025
#: Largest number of coefficients of a curve (``m * n``).
MAX_COEFFICIENTS = 1 << 20
#: Largest curve file :meth:`ImplicitBSpline.load` reads (bytes); a curve at the
#: grid limits takes about 25 MB of JSON.
MAX_CURVE_FILE_BYTES = 64 << 20
_FIELDS = ("format", "version", "order", "knots_x", "knots_y", "coefficients", "domain")
_EPS = float(np.finfo(float).eps)


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float, copy=True)
    array.setflags(write=False)
    return array


def _readonly_view(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view


# ---------------------------------------------------- order and grid checks
def check_order(order, *, error: type[AbffError] = InputError, name: str = "order") -> int:
    """``order`` as an ``int``: the integer 3 or 4 (Python or NumPy; not a bool or a float).

    Examples
    --------
    >>> check_order(3.0)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: order must be the integer 3 (quadratic) or 4 (cubic), got 3.0 (float)
    """
    if isinstance(order, (bool, np.bool_)) or not isinstance(order, (numbers.Integral, np.integer)):
        raise error(
            f"{name} must be the integer 3 (quadratic) or 4 (cubic), got {order!r} "
            f"({type(order).__name__})"
        )
    if order not in SUPPORTED_ORDERS:
        raise error(f"{name} must be 3 (quadratic) or 4 (cubic), got {order!r}")
    return int(order)


def check_grid(
    m: int, n: int, *, least: int, error: type[AbffError] = InputError, what: str = "grid"
) -> None:
    """Refuse an ``m x n`` coefficient grid under ``least`` or over the limits.

    The limits (:data:`MAX_GRID_SIDE` per side, :data:`MAX_COEFFICIENTS` in all)
    bound the memory of everything that works on a grid.
    """
    if m < least or n < least:
        raise error(f"a {m} x {n} {what} is too small: use at least {least} x {least} coefficients")
    if m > MAX_GRID_SIDE or n > MAX_GRID_SIDE:
        raise error(
            f"a {m} x {n} {what} is too large: at most {MAX_GRID_SIDE} coefficients per side"
        )
    if m * n > MAX_COEFFICIENTS:
        raise error(
            f"a {m} x {n} {what} is too large: at most {MAX_COEFFICIENTS:,} coefficients "
            f"in all (e.g. {int(math.isqrt(MAX_COEFFICIENTS))} x {int(math.isqrt(MAX_COEFFICIENTS))})"
        )


def _uniform_spacing(knots: np.ndarray, name: str) -> float:
    steps = np.diff(knots)
    spacing = (knots[-1] - knots[0]) / (knots.size - 1)
    if not np.all(np.isfinite(knots)) or not spacing > 0 or np.any(steps <= 0):
        raise CurveFormatError(f"{name} must be finite and strictly increasing")
    # rounding of knots placed at an offset is a few ulps of their magnitude
    tolerance = 1e-9 * spacing + 16 * _EPS * float(np.max(np.abs(knots)))
    if np.max(np.abs(steps - spacing)) > tolerance:
        raise CurveFormatError(f"{name} must be uniform (equally spaced); got steps {steps}")
    return float(spacing)


def _divide_power(values: np.ndarray, h: float, power: int) -> np.ndarray:
    """``values / h**power``, also where ``h**power`` over- or underflows."""
    if power == 0:
        return values
    try:
        scale = h**power
    except OverflowError:
        scale = math.inf
    if math.isfinite(scale) and scale >= sys.float_info.min:
        return values / scale
    for _ in range(power):
        values = values / h
    return values


@dataclass(frozen=True, eq=False)
class ImplicitBSpline:
    """An algebraic tensor-product B-spline curve on uniform knots.

    Parameters
    ----------
    order : int
        B-spline order ``K`` (3: quadratic, 4: cubic).
    knots_x, knots_y : array_like
        Uniform knots, ``n + K`` in x and ``m + K`` in y.
    coefficients : array_like
        ``(m, n)`` grid; rows index y, columns index x.
    metadata : mapping, optional
        Free-form JSON-serialisable information (for example the coordinate
        system of the points it was fitted to).  Not used in evaluation.

    Notes
    -----
    The *domain* is ``[t_{K-1}, t_n]`` in each direction: the rectangle on which
    every point has full B-spline support.  Evaluation outside it extends the
    boundary polynomial pieces (far outside, they can overflow to infinity).
    Evaluation (:meth:`evaluate`, :meth:`gradient`, :meth:`hessian`,
    :meth:`jet`, :meth:`evaluate_grid`) returns NaN for a point with a NaN or
    infinite coordinate (or a masked one), like a NumPy function; the measures
    of :mod:`abff_vtk.measures` refuse such points.

    The grid is at most :data:`MAX_GRID_SIDE` coefficients per side and
    :data:`MAX_COEFFICIENTS` in all; coefficients and knots are finite real
    numbers (text is refused, never converted); ``metadata`` holds only JSON
    values (objects with string keys, lists, strings, finite numbers, booleans,
    None).  Anything else raises :class:`CurveFormatError` (an order other than
    the integer 3 or 4: :class:`InputError`).

    Examples
    --------
    A quadratic spline reproduces ``x**2 + y**2 - r**2`` exactly, so it can hold
    a circle:

    >>> import numpy as np
    >>> from abff_vtk import ImplicitBSpline
    >>> curve = ImplicitBSpline.from_function(
    ...     lambda x, y: x**2 + y**2 - 0.25, order=3, size=(9, 9),
    ...     domain=(-1.0, 1.0, -1.0, 1.0))
    >>> float(np.round(curve([[0.5, 0.0]])[0], 12))
    0.0
    >>> curve([[np.nan, 0.0]])
    array([nan])
    """

    order: int
    knots_x: np.ndarray
    knots_y: np.ndarray
    coefficients: np.ndarray
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        order = check_order(self.order)
        coef = _array_input(self.coefficients)
        if isinstance(coef, np.ndarray) and coef.ndim != 2:
            raise CurveFormatError(f"coefficients must be a 2-D grid, got shape {coef.shape}")
        coef = _readonly(
            _numbers(
                coef,
                "coefficients",
                2,
                longest=MAX_GRID_SIDE,
                most=MAX_COEFFICIENTS,
                error=CurveFormatError,
            )
        )
        limit = MAX_GRID_SIDE + order
        kx, ky = (
            _readonly(
                _numbers(
                    _array_input(knots, flat=True), name, 1,
                    longest=limit, most=MAX_COEFFICIENTS, error=CurveFormatError,
                )
            )
            for knots, name in ((self.knots_x, "knots_x"), (self.knots_y, "knots_y"))
        )  # fmt: skip
        m, n = coef.shape
        check_grid(
            m, n, least=order, error=CurveFormatError, what=f"coefficient grid of order {order}"
        )
        if kx.size != n + order or ky.size != m + order:
            raise CurveFormatError(
                f"expected {n + order} knots in x and {m + order} in y for a "
                f"{m} x {n} grid of order {order}, got {kx.size} and {ky.size}"
            )
        hx = _uniform_spacing(kx, "knots_x")
        hy = _uniform_spacing(ky, "knots_y")
        if not isinstance(self.metadata, Mapping):
            raise CurveFormatError(
                f"metadata must be a mapping (a JSON object), got {type(self.metadata).__name__}"
            )
        metadata = _json_safe(self.metadata, "metadata", CurveFormatError)
        object.__setattr__(self, "order", order)
        object.__setattr__(self, "knots_x", kx)
        object.__setattr__(self, "knots_y", ky)
        object.__setattr__(self, "coefficients", coef)
        object.__setattr__(self, "metadata", metadata)
        object.__setattr__(self, "_spacing", (hx, hy))

    @classmethod
    def _unchecked(cls, order: int, knots_x, knots_y, coefficients, spacing) -> ImplicitBSpline:
        """A curve from trusted parts, without validation or copies (internal, transient use).

        The arrays are given as read-only views, like those of a checked curve, so
        that compiled kernels see one array type (and compile once).
        """
        curve = object.__new__(cls)
        knots_x, knots_y, coefficients = (
            _readonly_view(np.asarray(a, dtype=float)) for a in (knots_x, knots_y, coefficients)
        )
        for name, value in (
            ("order", order), ("knots_x", knots_x), ("knots_y", knots_y),
            ("coefficients", coefficients), ("metadata", {}), ("_spacing", spacing),
        ):  # fmt: skip
            object.__setattr__(curve, name, value)
        return curve

    # ------------------------------------------------------------------ shape
    @property
    def shape(self) -> tuple[int, int]:
        """``(m, n)``: coefficient rows (y) and columns (x)."""
        return self.coefficients.shape  # type: ignore[return-value]

    @property
    def spacing(self) -> tuple[float, float]:
        """Knot spacing ``(hx, hy)``."""
        return self._spacing  # type: ignore[attr-defined]

    @property
    def domain(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` where every point has full support."""
        m, n = self.shape
        k = self.order
        return (
            float(self.knots_x[k - 1]),
            float(self.knots_x[n]),
            float(self.knots_y[k - 1]),
            float(self.knots_y[m]),
        )

    # ------------------------------------------------------------ evaluation
    def _local(self, points: np.ndarray, derivative: int):
        m, n = self.shape
        hx, hy = self.spacing
        k = self.order
        fx, tx = knot_spans(points[:, 0], self.knots_x[0], hx, n, k)
        fy, ty = knot_spans(points[:, 1], self.knots_y[0], hy, m, k)
        offs = np.arange(k)
        block = self.coefficients[
            fy[:, None, None] + offs[None, :, None], fx[:, None, None] + offs[None, None, :]
        ]
        bx = [_divide_power(local_basis(tx, k, d), hx, d) for d in range(derivative + 1)]
        by = [_divide_power(local_basis(ty, k, d), hy, d) for d in range(derivative + 1)]
        return block, bx, by

    def _apply(self, points, derivative: int, combine) -> np.ndarray:
        pts = as_point_array(points, finite=False)
        bad = ~np.all(np.isfinite(pts), axis=1)
        if bad.any():  # evaluated at the domain's corner, then NaN
            pts = np.where(bad[:, None], [self.knots_x[-1], self.knots_y[-1]], pts)
        out = []
        # an empty array still goes through once, so the result has the right shape
        with np.errstate(over="ignore", invalid="ignore"):  # far outside: +-inf, as IEEE says
            for start in range(0, max(len(pts), 1), _CHUNK):
                block, bx, by = self._local(pts[start : start + _CHUNK], derivative)
                out.append(combine(block, bx, by))
        result = np.concatenate(out, axis=0)
        if bad.any():
            result[bad] = np.nan
        return result

    def __call__(self, points: ArrayLike) -> np.ndarray:
        """Evaluate ``f`` at ``(N, 2)`` points; see :meth:`evaluate`."""
        return self.evaluate(points)

    @property
    def outside_value(self) -> float:
        """The value ``f`` starts from outside the domain: at least 0 and ``f`` on its boundary.

        On each edge of the domain ``f`` is a one-dimensional spline; the largest
        of its B-spline coefficients bounds it from above (the convex hull
        property), and the largest of those and 0 is this value.  See
        :meth:`evaluate`.
        """
        cached = self.__dict__.get("_outside_value")
        if cached is None:
            x0, x1, y0, y1 = self.domain
            rows = collocation_array(np.array([y0, y1]), self.knots_y, self.order)
            cols = collocation_array(np.array([x0, x1]), self.knots_x, self.order)
            edges = np.concatenate([(rows @ self.coefficients).ravel(),
                                    (self.coefficients @ cols.T).ravel()])  # fmt: skip
            cached = max(0.0, float(np.max(edges)))
            object.__setattr__(self, "_outside_value", cached)
        return cached

    def evaluate(self, points: ArrayLike) -> np.ndarray:
        """Values ``f(x, y)`` at ``(N, 2)`` points.

        Inside the domain (:attr:`domain`, edges included) the spline's value.
        Outside it the spline is not defined, and extrapolating its polynomials
        would make spurious zeros: there ``f(p) = c + |p - q|``, with ``q`` the
        nearest point of the domain and ``c`` the :attr:`outside_value` (at
        least 0 and ``f`` anywhere on the domain's boundary).  So ``f`` is positive
        (outside the curve) and grows with the distance from the domain, and it
        steps up, never down, as a point leaves the domain: no zero crossing
        and no iso-line of a level up to ``c`` is added outside.
        :func:`abff_vtk.interop.to_implicit_function` follows the same rule.  A
        NaN or infinite coordinate gives NaN.

        Examples
        --------
        >>> from abff_vtk import ImplicitBSpline
        >>> curve = ImplicitBSpline.from_function(lambda x, y: x - 0.5, order=3, size=(5, 5),
        ...                                       domain=(0.0, 1.0, 0.0, 1.0))
        >>> curve.evaluate([[0.75, 0.2]]).round(12)
        array([0.25])
        >>> round(curve.outside_value, 12)   # f <= 0.5 on the boundary; this bound: 2/3
        0.666666666667
        >>> curve.evaluate([[1.5, 0.2], [-1.0, 0.2]]).round(6)   # 2/3 + 0.5, 2/3 + 1
        array([1.166667, 1.666667])
        """
        pts = as_point_array(points, finite=False)
        x0, x1, y0, y1 = self.domain
        with np.errstate(invalid="ignore"):
            gap = np.hypot(
                np.maximum(np.maximum(x0 - pts[:, 0], pts[:, 0] - x1), 0.0),
                np.maximum(np.maximum(y0 - pts[:, 1], pts[:, 1] - y1), 0.0),
            )
        # within rounding of the domain's edge (a zero-set vertex computed on it) is inside
        slack = 64 * np.finfo(float).eps * max(abs(x0), abs(x1), abs(y0), abs(y1), x1 - x0)
        outside = gap > slack
        values = np.empty(len(pts))
        inner = ~outside
        values[inner] = self._apply(
            pts[inner], 0, lambda c, bx, by: np.einsum("na,nab,nb->n", by[0], c, bx[0])
        )
        if np.any(outside):
            values[outside] = self.outside_value + gap[outside]
        values[~np.all(np.isfinite(pts), axis=1)] = np.nan
        return values

    def gradient(self, points: ArrayLike) -> np.ndarray:
        """``(N, 2)`` array of ``(df/dx, df/dy)``."""

        def combine(c, bx, by):
            gx = np.einsum("na,nab,nb->n", by[0], c, bx[1])
            gy = np.einsum("na,nab,nb->n", by[1], c, bx[0])
            return np.stack([gx, gy], axis=-1)

        return self._apply(points, 1, combine)

    def hessian(self, points: ArrayLike) -> np.ndarray:
        """``(N, 2, 2)`` array of second derivatives ``[[fxx, fxy], [fxy, fyy]]``."""

        def combine(c, bx, by):
            fxx = np.einsum("na,nab,nb->n", by[0], c, bx[2])
            fxy = np.einsum("na,nab,nb->n", by[1], c, bx[1])
            fyy = np.einsum("na,nab,nb->n", by[2], c, bx[0])
            return np.stack([np.stack([fxx, fxy], -1), np.stack([fxy, fyy], -1)], -2)

        return self._apply(points, 2, combine)

    def jet(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, gradient and Hessian at once (one basis evaluation)."""

        def combine(c, bx, by):
            e = lambda a, b: np.einsum("na,nab,nb->n", by[a], c, bx[b])  # noqa: E731
            f, fx, fy = e(0, 0), e(0, 1), e(1, 0)
            fxx, fxy, fyy = e(0, 2), e(1, 1), e(2, 0)
            return np.stack([f, fx, fy, fxx, fxy, fyy], axis=-1)

        j = self._apply(points, 2, combine)
        hess = np.stack([np.stack([j[:, 3], j[:, 4]], -1), np.stack([j[:, 4], j[:, 5]], -1)], -2)
        return j[:, 0], j[:, 1:3], hess

    def evaluate_grid(self, xs: ArrayLike, ys: ArrayLike) -> np.ndarray:
        """Values on the tensor grid ``xs`` x ``ys``: array ``[len(ys), len(xs)]``.

        Uses the separable form ``A_y C A_x^T`` (no per-point loop); a NaN or
        infinite abscissa gives a column (ordinate: a row) of NaN.

        Examples
        --------
        >>> from abff_vtk import ImplicitBSpline
        >>> curve = ImplicitBSpline.from_function(lambda x, y: x + 2 * y, order=3, size=(5, 5),
        ...                                       domain=(0.0, 1.0, 0.0, 1.0))
        >>> curve.evaluate_grid([0.0, 1.0], [0.5]).round(12)
        array([[1., 2.]])
        """
        xs, bad_x = _abscissae(xs, "xs", self.knots_x[-1])
        ys, bad_y = _abscissae(ys, "ys", self.knots_y[-1])
        ay = collocation_matrix(ys, self.knots_y, self.order)
        values = np.empty((ys.size, xs.size))
        # in blocks of abscissae, so that the (block, m) product stays small
        step = max(1, _CHUNK * 16 // max(self.shape[0], 1))
        with np.errstate(over="ignore", invalid="ignore"):
            for lo in range(0, xs.size, step):
                ax = collocation_matrix(xs[lo : lo + step], self.knots_x, self.order)
                values[:, lo : lo + step] = ay @ (ax @ self.coefficients.T).T
        values[:, bad_x] = np.nan
        values[bad_y, :] = np.nan
        return values

    # --------------------------------------------------------- construction
    @classmethod
    def from_function(
        cls,
        func,
        *,
        order: int = 3,
        size: tuple[int, int] = (17, 17),
        domain: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0),
    ) -> ImplicitBSpline:
        """Approximate ``func(x, y)`` (vectorised over arrays) by a spline, by least squares.

        The coefficients are the least-squares fit of ``func`` sampled at four
        points per knot interval; polynomials of degree below ``order`` are
        reproduced exactly.

        Raises
        ------
        InputError
            A bad order, size or domain, or ``func`` giving other than finite
            real values of the shape of its arguments.
        """
        from .basis import tensor_least_squares, uniform_knots

        order = check_order(order)
        try:
            m, n = size
        except (TypeError, ValueError):
            raise InputError(f"size must be an (m, n) pair of integers, got {size!r}") from None
        m, n = check_integer(m, "size (rows)"), check_integer(n, "size (columns)")
        check_grid(m, n, least=order)
        try:
            x0, x1, y0, y1 = domain
        except (TypeError, ValueError):
            raise InputError(f"domain must be (xmin, xmax, ymin, ymax), got {domain!r}") from None
        x0, x1, y0, y1 = (check_real(v, "domain") for v in (x0, x1, y0, y1))
        if not (x0 < x1 and y0 < y1):
            raise InputError(f"domain must have xmin < xmax and ymin < ymax, got {domain!r}")
        kx = uniform_knots(x0, x1, n, order)
        ky = uniform_knots(y0, y1, m, order)
        xs = np.linspace(x0, x1, 4 * (n - order + 1) + 1)
        ys = np.linspace(y0, y1, 4 * (m - order + 1) + 1)
        X, Y = np.meshgrid(xs, ys)
        values, _ = _real_array(func(X, Y), "func(x, y)")
        if values.shape != X.shape or not np.all(np.isfinite(values)):
            raise InputError(
                f"func(x, y) must return finite numbers of the shape of its arguments {X.shape}"
            )
        ax = collocation_array(xs, kx, order)
        ay = collocation_array(ys, ky, order)
        coef = tensor_least_squares(ay, ax, values)
        return cls(order, kx, ky, coef)

    def with_coefficients(self, coefficients: np.ndarray) -> ImplicitBSpline:
        """The same knots and order with another coefficient grid."""
        return ImplicitBSpline(self.order, self.knots_x, self.knots_y, coefficients, self.metadata)

    # -------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form, exactly the ``abff-vtk.implicit-bspline`` JSON format."""
        out: dict[str, Any] = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "order": self.order,
            "knots_x": [float(v) for v in self.knots_x],
            "knots_y": [float(v) for v in self.knots_y],
            "coefficients": [[float(v) for v in row] for row in self.coefficients],
            "domain": list(self.domain),
        }
        if self.metadata:
            out["metadata"] = _json_safe(self.metadata, "metadata", CurveFormatError)  # a copy
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ImplicitBSpline:
        """Build a curve from :meth:`to_dict` output, validating every field.

        Strict: ``"version"`` must be the integer 1 and ``"order"`` the integer
        3 or 4 (not ``1.0``, ``true`` or ``"3"``); knots, coefficients and domain
        hold finite numbers only (not text such as ``"1.5"``, not booleans, not
        NaN); the grid is within the limits (checked before anything is
        allocated); no fields other than those of the format; not every coefficient 0
        (f would be 0 everywhere).

        Raises
        ------
        CurveFormatError
            Naming the field that is wrong.
        """
        if not isinstance(data, Mapping):
            raise CurveFormatError(f"a curve must be a JSON object, got {type(data).__name__}")
        unknown = [k for k in data if k not in _FIELDS and k != "metadata"]
        if unknown:
            raise CurveFormatError(
                f"unknown field(s) {', '.join(map(repr, unknown))}: a version-1 curve holds only "
                f"{', '.join(_FIELDS)} and metadata (put other information in metadata)"
            )
        if data.get("format") != FORMAT_NAME or not isinstance(data.get("format"), str):
            raise CurveFormatError(f'"format" must be "{FORMAT_NAME}", got {data.get("format")!r}')
        version = data.get("version")
        if type(version) is not int or version != FORMAT_VERSION:
            raise CurveFormatError(
                f'unsupported "version" {version!r}; expected the integer {FORMAT_VERSION}'
            )
        missing = [k for k in _FIELDS if k not in data]
        if missing:
            raise CurveFormatError(f"curve is missing the field(s) {', '.join(missing)}")
        order = data["order"]
        if type(order) is not int:  # not a bool, a float or a string, even 3.0 or "3"
            raise CurveFormatError(f'"order" must be the integer 3 or 4, got {order!r}')
        order = check_order(order, error=CurveFormatError, name='"order"')
        limit = MAX_GRID_SIDE + order
        most, error = MAX_COEFFICIENTS, CurveFormatError
        kx = _numbers(data["knots_x"], "knots_x", 1, longest=limit, most=most, error=error)
        ky = _numbers(data["knots_y"], "knots_y", 1, longest=limit, most=most, error=error)
        coef = _numbers(
            data["coefficients"], "coefficients", 2, longest=MAX_GRID_SIDE, most=most, error=error
        )
        domain = _numbers(data["domain"], "domain", 1, longest=4, most=most, error=error)
        metadata = data.get("metadata", {})
        if not isinstance(metadata, Mapping):
            raise CurveFormatError('"metadata" must be a JSON object when present')
        curve = cls(order, kx, ky, coef, metadata)
        if domain.size != 4:
            raise CurveFormatError(f'"domain" must have 4 numbers, got {domain.size}')
        expected = np.array(curve.domain)
        tolerance = 1e-9 * max(curve.spacing) + 16 * _EPS * float(np.max(np.abs(expected)))
        if np.max(np.abs(domain - expected)) > tolerance:
            raise CurveFormatError(
                f'"domain" {domain.tolist()} does not match the knots, which give {expected.tolist()}'
            )
        if not np.any(coef):
            raise CurveFormatError(
                '"coefficients" are all 0, so f is 0 everywhere and has no curve to draw or '
                "measure (no fit writes this): check the file"
            )
        return curve

    def save(self, path: str | os.PathLike) -> None:
        """Write the curve as JSON (atomically: temporary file, then rename).

        The file holds only finite numbers (the curve cannot hold others), so
        it is strict JSON.
        """
        from .files import atomic_path

        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(self.to_dict(), fh, indent=1, allow_nan=False)
                fh.write("\n")

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, max_bytes: int = MAX_CURVE_FILE_BYTES
    ) -> ImplicitBSpline:
        """Read a curve JSON file written by :meth:`save` (or any tool using the format).

        The file is checked before it is read (a regular file of at most
        ``max_bytes``: not a FIFO, a device or a folder), then parsed as strict
        JSON (no ``NaN`` or ``Infinity`` tokens) and validated by
        :meth:`from_dict`.

        Raises
        ------
        CurveFormatError
            Naming the file: it cannot be read, is not a curve, or is malformed.
        """
        from .files import check_input_file

        check_input_file(path, error=CurveFormatError, what="curve file", max_bytes=max_bytes)
        name = os.fsdecode(os.fspath(path))
        try:
            with open(name, encoding="utf-8") as fh:
                data = json.load(fh, parse_constant=_refuse_constant)
        except (OSError, UnicodeDecodeError) as exc:
            raise CurveFormatError(f"cannot read curve file {name!r}: {exc}") from exc
        except _NonFiniteToken as exc:
            raise CurveFormatError(
                f"{name!r} holds the token {exc.args[0]}: a curve holds only finite numbers "
                "(and strict JSON has no NaN or Infinity)"
            ) from None
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, the integer digit limit
            if "integer string conversion" in str(exc):
                raise CurveFormatError(
                    f"{name!r} holds an integer of more than {sys.get_int_max_str_digits()} "
                    "digits: not a number a curve can hold"
                ) from None
            raise CurveFormatError(f"{name!r} is not valid JSON: {exc}") from None
        try:
            return cls.from_dict(data)
        except CurveFormatError as exc:
            raise CurveFormatError(f"{name!r}: {exc}") from exc

    def __repr__(self) -> str:
        m, n = self.shape
        d = ", ".join(f"{v:.6g}" for v in self.domain)
        return f"ImplicitBSpline(order={self.order}, shape=({m}, {n}), domain=({d}))"

    # ------------------------------------------------------- VTK and PyVista
    def to_polydata(
        self,
        resolution: ResolutionLike | None = None,
        *,
        branches: BranchReport | None = None,
        points: PointsLike | None = None,
        expected: int = 1,
    ) -> pyvista.PolyData:
        """The zero set ``f = 0`` as PyVista polylines, one cell per branch.

        :func:`abff_vtk.interop.zero_set_lines` (the certified zero set; loads
        VTK and PyVista on first use): cell data ``"branch_id"``,
        ``"additional"`` and ``"closed"``, point data ``"f"``, the curve's JSON
        in the field data ``"abff_curve"``.  The polylines lie in the plane
        ``z`` of the curve's metadata (0 unless it was fitted to points of
        another plane).

        Parameters
        ----------
        resolution : int or (int, int), optional
            ``None``: the certified vertices as they are; otherwise samples
            ``(rows, columns)`` = ``(ny, nx)`` of a grid over the domain, and
            every branch is resampled one grid spacing apart onto the curve.
        branches, points, expected :
            Which branches are main ones, as
            :func:`~abff_vtk.interop.zero_set_lines` takes them (for a fit:
            ``branches=result.report.branches``).

        Returns
        -------
        pyvista.PolyData

        Examples
        --------
        >>> import numpy as np
        >>> from abff_vtk import ImplicitBSpline
        >>> circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
        ...                                        size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
        >>> lines = circle.to_polydata(resolution=256)
        >>> lines.n_cells, bool(np.allclose(np.hypot(*lines.points[:, :2].T), 0.5))
        (1, True)
        """
        from .interop.vtk_lines import _zero_set_polylines

        return _zero_set_polylines(
            self, branches=branches, points=points, expected=expected, resolution=resolution
        )

    def plot(self, points: PointsLike | None = None, **kwargs: Any) -> Any:
        """Show the curve with PyVista, as ``mesh.plot()`` does.

        A :class:`pyvista.Plotter` (``off_screen=None``: PyVista's own setting)
        with :func:`abff_vtk.interop.plot_fit` drawn into it, then shown:
        a window, a notebook view, or, off screen, only the ``screenshot``.

        Parameters
        ----------
        points : array_like, optional
            Data points to draw with the curve.
        **kwargs
            ``off_screen``, ``window_size``, ``screenshot`` (a ``.png`` path),
            ``return_img`` and ``jupyter_backend`` go to the plotter and its
            ``show``; the others (``show_field``, ``background``, ``title``,
            ``y_down``, ...) to :func:`~abff_vtk.interop.plot_fit`.

        Returns
        -------
        What :meth:`pyvista.Plotter.show` returns (the picture with
        ``return_img=True``).

        Examples
        --------
        >>> from abff_vtk import ImplicitBSpline
        >>> circle = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
        ...                                        size=(7, 7), domain=(-1.0, 1.0, -1.0, 1.0))
        >>> circle.plot(off_screen=True, window_size=(96, 64), return_img=True).shape
        (64, 96, 3)
        """
        from .interop.plots import _show_fit

        return _show_fit(self, points, **kwargs)

    def _repr_html_(self) -> str:
        """A table of the curve: order, grid, domain, knot spacing, metadata (shown by Jupyter)."""
        from ._display import table

        m, n = self.shape
        hx, hy = self.spacing
        rows = [
            ("order", f"{self.order} ({'quadratic' if self.order == 3 else 'cubic'})"),
            ("grid (m x n)", f"{m} x {n} coefficients"),
            ("domain (x0, x1, y0, y1)", ", ".join(f"{v:.6g}" for v in self.domain)),
            ("knot spacing (x, y)", f"{hx:.4g}, {hy:.4g}"),
            ("largest |c|", f"{float(np.max(np.abs(self.coefficients))):.3g}"),
        ]
        for key, value in self.metadata.items():
            text = json.dumps(value)
            rows.append((f"metadata {key}", text if len(text) <= 80 else text[:77] + "..."))
        return table("ImplicitBSpline", rows)


def _abscissae(values, name: str, fill: float) -> tuple[np.ndarray, np.ndarray]:
    """1-D real abscissae (a scalar is one); non-finite ones replaced by ``fill`` and flagged."""
    array, _ = _real_array(values, name)
    array = np.ravel(array)
    bad = ~np.isfinite(array)
    return np.where(bad, fill, array), bad


def _as_points(points) -> np.ndarray:
    """``(N, 2)`` finite points (see :func:`abff_vtk.validation.as_point_array`)."""
    return as_point_array(points)
