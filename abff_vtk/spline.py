"""The implicit algebraic B-spline curve ``f(x, y) = 0``.

Coordinate convention: points are ``(x, y)``; the coefficient grid is indexed
``c[s, t]`` with ``s`` the row (the y index) and ``t`` the column (the x index),
so that ``f(x, y) = sum_s sum_t c[s, t] N_s(y) N_t(x)``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .basis import SUPPORTED_ORDERS, collocation_array, collocation_matrix, knot_spans, local_basis
from .errors import CurveFormatError, InputError

__all__ = ["ImplicitBSpline", "FORMAT_NAME", "FORMAT_VERSION"]

FORMAT_NAME = "abff-vtk.implicit-bspline"
FORMAT_VERSION = 1
_CHUNK = 1 << 15


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float, copy=True)
    array.setflags(write=False)
    return array


def _readonly_view(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view


def _uniform_spacing(knots: np.ndarray, name: str) -> float:
    steps = np.diff(knots)
    spacing = (knots[-1] - knots[0]) / (knots.size - 1)
    if not np.all(np.isfinite(knots)) or spacing <= 0 or np.any(steps <= 0):
        raise CurveFormatError(f"{name} must be finite and strictly increasing")
    if np.max(np.abs(steps - spacing)) > 1e-9 * max(spacing, np.max(np.abs(knots))):
        raise CurveFormatError(f"{name} must be uniform (equally spaced); got steps {steps}")
    return float(spacing)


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
    boundary polynomial pieces.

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
    """

    order: int
    knots_x: np.ndarray
    knots_y: np.ndarray
    coefficients: np.ndarray
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.order not in SUPPORTED_ORDERS:
            raise InputError(f"order must be 3 or 4, got {self.order!r}")
        kx = _readonly(np.ravel(self.knots_x))
        ky = _readonly(np.ravel(self.knots_y))
        coef = _readonly(self.coefficients)
        if coef.ndim != 2:
            raise CurveFormatError(f"coefficients must be a 2-D grid, got shape {coef.shape}")
        m, n = coef.shape
        if m < self.order or n < self.order:
            raise CurveFormatError(
                f"a grid of order {self.order} needs at least {self.order} x {self.order} "
                f"coefficients, got {m} x {n}"
            )
        if kx.size != n + self.order or ky.size != m + self.order:
            raise CurveFormatError(
                f"expected {n + self.order} knots in x and {m + self.order} in y for a "
                f"{m} x {n} grid of order {self.order}, got {kx.size} and {ky.size}"
            )
        if not np.all(np.isfinite(coef)):
            raise CurveFormatError("coefficients must be finite")
        hx = _uniform_spacing(kx, "knots_x")
        hy = _uniform_spacing(ky, "knots_y")
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "knots_x", kx)
        object.__setattr__(self, "knots_y", ky)
        object.__setattr__(self, "coefficients", coef)
        object.__setattr__(self, "metadata", dict(self.metadata))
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
        bx = [local_basis(tx, k, d) / hx**d for d in range(derivative + 1)]
        by = [local_basis(ty, k, d) / hy**d for d in range(derivative + 1)]
        return block, bx, by

    def _apply(self, points, derivative: int, combine) -> np.ndarray:
        pts = _as_points(points)
        out = []
        # an empty array still goes through once, so the result has the right shape
        for start in range(0, max(len(pts), 1), _CHUNK):
            block, bx, by = self._local(pts[start : start + _CHUNK], derivative)
            out.append(combine(block, bx, by))
        return np.concatenate(out, axis=0)

    def __call__(self, points) -> np.ndarray:
        """Evaluate ``f`` at ``(N, 2)`` points; see :meth:`evaluate`."""
        return self.evaluate(points)

    def evaluate(self, points) -> np.ndarray:
        """Values ``f(x, y)`` at ``(N, 2)`` points.

        Examples
        --------
        >>> from abff_vtk import ImplicitBSpline
        >>> curve = ImplicitBSpline.from_function(lambda x, y: x - 0.5, order=3, size=(5, 5),
        ...                                       domain=(0.0, 1.0, 0.0, 1.0))
        >>> curve.evaluate([[0.75, 0.2]]).round(12)
        array([0.25])
        """
        return self._apply(points, 0, lambda c, bx, by: np.einsum("na,nab,nb->n", by[0], c, bx[0]))

    def gradient(self, points) -> np.ndarray:
        """``(N, 2)`` array of ``(df/dx, df/dy)``."""

        def combine(c, bx, by):
            gx = np.einsum("na,nab,nb->n", by[0], c, bx[1])
            gy = np.einsum("na,nab,nb->n", by[1], c, bx[0])
            return np.stack([gx, gy], axis=-1)

        return self._apply(points, 1, combine)

    def hessian(self, points) -> np.ndarray:
        """``(N, 2, 2)`` array of second derivatives ``[[fxx, fxy], [fxy, fyy]]``."""

        def combine(c, bx, by):
            fxx = np.einsum("na,nab,nb->n", by[0], c, bx[2])
            fxy = np.einsum("na,nab,nb->n", by[1], c, bx[1])
            fyy = np.einsum("na,nab,nb->n", by[2], c, bx[0])
            return np.stack([np.stack([fxx, fxy], -1), np.stack([fxy, fyy], -1)], -2)

        return self._apply(points, 2, combine)

    def jet(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, gradient and Hessian at once (one basis evaluation)."""

        def combine(c, bx, by):
            e = lambda a, b: np.einsum("na,nab,nb->n", by[a], c, bx[b])  # noqa: E731
            f, fx, fy = e(0, 0), e(0, 1), e(1, 0)
            fxx, fxy, fyy = e(0, 2), e(1, 1), e(2, 0)
            return np.stack([f, fx, fy, fxx, fxy, fyy], axis=-1)

        j = self._apply(points, 2, combine)
        hess = np.stack([np.stack([j[:, 3], j[:, 4]], -1), np.stack([j[:, 4], j[:, 5]], -1)], -2)
        return j[:, 0], j[:, 1:3], hess

    def evaluate_grid(self, xs, ys) -> np.ndarray:
        """Values on the tensor grid ``xs`` x ``ys``: array ``[len(ys), len(xs)]``.

        Uses the separable form ``A_y C A_x^T`` (no per-point loop).

        Examples
        --------
        >>> from abff_vtk import ImplicitBSpline
        >>> curve = ImplicitBSpline.from_function(lambda x, y: x + 2 * y, order=3, size=(5, 5),
        ...                                       domain=(0.0, 1.0, 0.0, 1.0))
        >>> curve.evaluate_grid([0.0, 1.0], [0.5]).round(12)
        array([[1., 2.]])
        """
        ax = collocation_matrix(np.ravel(xs), self.knots_x, self.order)
        ay = collocation_matrix(np.ravel(ys), self.knots_y, self.order)
        return np.asarray(ay @ (ax @ self.coefficients.T).T)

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
        """
        from .basis import tensor_least_squares, uniform_knots

        m, n = size
        kx = uniform_knots(domain[0], domain[1], n, order)
        ky = uniform_knots(domain[2], domain[3], m, order)
        xs = np.linspace(domain[0], domain[1], 4 * (n - order + 1) + 1)
        ys = np.linspace(domain[2], domain[3], 4 * (m - order + 1) + 1)
        X, Y = np.meshgrid(xs, ys)
        values = np.asarray(func(X, Y), dtype=float)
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
            out["metadata"] = dict(self.metadata)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ImplicitBSpline:
        """Build a curve from :meth:`to_dict` output, validating every field."""
        if not isinstance(data, Mapping):
            raise CurveFormatError(f"a curve must be a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT_NAME:
            raise CurveFormatError(f'"format" must be "{FORMAT_NAME}", got {data.get("format")!r}')
        if data.get("version") != FORMAT_VERSION:
            raise CurveFormatError(f'unsupported "version" {data.get("version")!r}; expected 1')
        missing = [
            k for k in ("order", "knots_x", "knots_y", "coefficients", "domain") if k not in data
        ]
        if missing:
            raise CurveFormatError(f"curve is missing the field(s) {', '.join(missing)}")
        order = data["order"]
        if isinstance(order, bool) or not isinstance(order, int):
            raise CurveFormatError(f'"order" must be the integer 3 or 4, got {order!r}')
        if order not in SUPPORTED_ORDERS:
            raise CurveFormatError(f'"order" must be 3 or 4, got {order!r}')
        kx = _float_array(data["knots_x"], "knots_x", 1)
        ky = _float_array(data["knots_y"], "knots_y", 1)
        coef = _float_array(data["coefficients"], "coefficients", 2)
        domain = _float_array(data["domain"], "domain", 1)
        metadata = data.get("metadata", {})
        if not isinstance(metadata, Mapping):
            raise CurveFormatError('"metadata" must be a JSON object when present')
        curve = cls(order, kx, ky, coef, metadata)
        if domain.size != 4:
            raise CurveFormatError(f'"domain" must have 4 numbers, got {domain.size}')
        expected = np.array(curve.domain)
        scale = max(1.0, float(np.max(np.abs(expected))))
        if np.max(np.abs(domain - expected)) > 1e-9 * scale:
            raise CurveFormatError(
                f'"domain" {domain.tolist()} does not match the knots, which give {expected.tolist()}'
            )
        return curve

    def save(self, path: str | os.PathLike) -> None:
        """Write the curve as JSON (atomically: temporary file, then rename)."""
        from .atomic import atomic_path

        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(self.to_dict(), fh, indent=1)
                fh.write("\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> ImplicitBSpline:
        """Read a curve JSON file written by :meth:`save` (or any tool using the format)."""
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError) as exc:
            raise CurveFormatError(f"cannot read curve file {os.fspath(path)!r}: {exc}") from exc
        except (json.JSONDecodeError, RecursionError) as exc:
            raise CurveFormatError(f"{os.fspath(path)!r} is not valid JSON: {exc}") from exc
        try:
            return cls.from_dict(data)
        except CurveFormatError as exc:
            raise CurveFormatError(f"{os.fspath(path)!r}: {exc}") from exc

    def __repr__(self) -> str:
        m, n = self.shape
        d = ", ".join(f"{v:.6g}" for v in self.domain)
        return f"ImplicitBSpline(order={self.order}, shape=({m}, {n}), domain=({d}))"


def _float_array(value: Any, name: str, ndim: int) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise CurveFormatError(f'"{name}" must hold only numbers: {exc}') from exc
    if array.ndim != ndim:
        raise CurveFormatError(
            f'"{name}" must be a {ndim}-D list of numbers, got shape {array.shape}'
        )
    if not np.all(np.isfinite(array)):
        raise CurveFormatError(f'"{name}" must hold only finite numbers')
    return array


def _as_points(points) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"points must be numeric (N, 2): {exc}") from exc
    if pts.ndim == 1 and pts.size == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"points must have shape (N, 2), got {pts.shape}")
    return pts
