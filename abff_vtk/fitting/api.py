"""``fit``: points in, implicit B-spline curve and report out."""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np

from ..errors import InputError
from ..points import _contours_with_notes
from ..spline import MAX_GRID_SIDE, check_grid
from ..spline import check_order as _check_order_value
from ..validation import _json_safe, check_flag, check_integer, check_real
from .af import MAX_AF_COEFFICIENTS
from .fixed import fit_fixed_size
from .result import FitReport, FitResult
from .strategy import Strategy, get_strategy

__all__ = ["fit", "FitResult", "FitReport", "METHODS", "parse_size", "check_fit_options"]

METHODS = ("abff", "af", "dff")
#: Default margin around the points' bounding box (fraction of its larger side).
DEFAULT_MARGIN = 0.1


_SIZE_TEXT = re.compile(r"\s*(\d{1,9})\s*(?:x\s*(\d{1,9})\s*)?", re.ASCII)


def parse_size(size) -> tuple[int, int] | str:
    """``17`` -> ``(17, 17)``; ``"17x21"`` -> ``(17, 21)`` (m rows/y, n columns/x); ``"auto"``.

    The sides must be integers (Python or NumPy; not floats, bools or infinity);
    their range is checked by :func:`fit` (which knows the order).
    """
    if isinstance(size, str):
        text = size.strip().lower()
        if text == "auto":
            return "auto"
        match = _SIZE_TEXT.fullmatch(text)
        if match is None:
            raise InputError(f"size must be N, MxN or 'auto', got {size!r}")
        m, n = match.group(1), match.group(2) or match.group(1)
        return (int(m), int(n))
    if isinstance(size, (int, np.integer)) and not isinstance(size, (bool, np.bool_)):
        side = check_integer(size, "size")
        return (side, side)
    if isinstance(size, (bool, np.bool_, float, np.floating)) or size is None:
        raise InputError(f"size must be an int, an (m, n) pair, 'MxN' or 'auto'; got {size!r}")
    try:
        m, n = size
    except (TypeError, ValueError):
        raise InputError(
            f"size must be an int, an (m, n) pair, 'MxN' or 'auto'; got {size!r}"
        ) from None
    hint = "; give the grid as an (m, n) pair of integers"
    return (
        check_integer(m, "size (rows m)", hint=hint),
        check_integer(n, "size (columns n)", hint=hint),
    )


def _check_grid_for(method: str, order: int, size: tuple[int, int]) -> None:
    m, n = size
    try:
        check_grid(m, n, least=2 * order - 1, what=f"grid for order {order}")
    except InputError as exc:
        raise InputError(f"size {m}x{n}: {exc}") from None
    if method == "af" and m * n > MAX_AF_COEFFICIENTS:
        side = int(np.sqrt(MAX_AF_COEFFICIENTS))
        raise InputError(
            f"size {m}x{n}: a {m} x {n} grid is too large for method 'af': its sparse direct solve allows "
            f"at most {MAX_AF_COEFFICIENTS:,} coefficients (e.g. {side} x {side}); use a "
            "smaller size, or method 'abff' or 'dff'"
        )


def check_fit_options(
    *,
    method="abff",
    order=3,
    size=(17, 17),
    strategy=None,
    omega1=1e-4,
    omega2=1e-6,
    normalize_sums=False,
    margin=DEFAULT_MARGIN,
    seed=0,
    tolerance=None,
    max_size=65,
    track_error=False,
    measure=True,
    check_order=True,
    metadata=None,
) -> dict:
    """Validate the options of :func:`fit` (everything but the points); return them normalised.

    One check per kind of value, each raising an :class:`InputError` that names
    the option and says what it accepts: integers (``order``, ``seed``,
    ``max_size``, the sides of ``size``) are Python or NumPy integers, never
    floats such as ``3.0``, bools or text; real numbers (``omega1``,
    ``omega2``, ``margin``, ``tolerance``) are finite ints or floats, never
    text; flags are ``True`` or ``False``.  Callers that queue fits (a batch)
    can use it to refuse bad options before any work.

    Raises
    ------
    InputError
    """
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    method = method.lower()
    order = _check_order_value(order)
    size = parse_size(size)
    if size != "auto":
        _check_grid_for(method, order, size)
    if strategy is not None:
        strategy = get_strategy(strategy)
    # without the normal term AF's solution is f = 0
    omega1 = check_real(omega1, "omega1", minimum=0.0, exclusive_minimum=True,
                        hint="; it is the AF weight of the normal term (default 1e-4)")  # fmt: skip
    omega2 = check_real(omega2, "omega2", minimum=0.0,
                        hint="; it is the AF thin-plate weight (default 1e-6)")  # fmt: skip
    margin = check_real(margin, "margin", minimum=0.0, exclusive_minimum=True, maximum=1.0,
                        hint="; it is a fraction of the points' extent, in (0, 1]")  # fmt: skip
    seed = check_integer(seed, "seed", minimum=0, maximum=2**64 - 1)
    if tolerance is not None:
        tolerance = check_real(tolerance, "tolerance", minimum=0.0, exclusive_minimum=True,
                               hint="; it is the target RMS distance of size='auto', in input units")  # fmt: skip
    least = 2 * order - 1
    max_size = check_integer(
        max_size, "max_size", minimum=least, maximum=MAX_GRID_SIDE,
        hint=f"; it is the largest grid side size='auto' tries, {least} to {MAX_GRID_SIDE}",
    )  # fmt: skip
    flags = {
        name: check_flag(value, name)
        for name, value in (
            ("normalize_sums", normalize_sums), ("track_error", track_error),
            ("measure", measure), ("check_order", check_order),
        )
    }  # fmt: skip
    if metadata is not None:
        if not isinstance(metadata, Mapping):
            raise InputError(f"metadata must be a dict, got {type(metadata).__name__}")
        metadata = _json_safe(metadata, "metadata", InputError)
    return dict(
        method=method, order=order, size=size, strategy=strategy, omega1=omega1,
        omega2=omega2, margin=margin, seed=seed, tolerance=tolerance, max_size=max_size,
        metadata=metadata, **flags,
    )  # fmt: skip


def fit(
    points,
    *,
    method: str = "abff",
    order: int = 3,
    size=(17, 17),
    strategy: Strategy | str | None = None,
    omega1: float = 1e-4,
    omega2: float = 1e-6,
    normalize_sums: bool = False,
    margin: float = DEFAULT_MARGIN,
    seed: int = 0,
    tolerance: float | None = None,
    max_size: int = 65,
    track_error: bool = False,
    measure: bool = True,
    check_order: bool = True,
    metadata: dict | None = None,
) -> FitResult:
    """Fit an algebraic B-spline curve ``f(x, y) = 0`` to closed contour points.

    Parameters
    ----------
    points : array_like or list of array_like
        ``(N, 2)`` points ordered along a closed outline, or a list of such
        contours to be fitted by one curve (an outline with holes); any units.
        Real numbers only (see :func:`abff_vtk.points.as_contours`: complex,
        text or object arrays are refused; the masked points of a masked array
        are dropped, with a note).  Each contour must be a simple closed
        outline and the contours disjoint (nested ones are holes).
    method : {"abff", "af", "dff"}
        ABFF (DFF start + topology-preserving calibration), Jüttler's AF, or
        the distance-field fit alone.
    order : {3, 4}
        B-spline order ``K``: the integer 3 or 4 (a NumPy integer will do; a
        float such as ``3.0`` is refused).
    size : int, (m, n), "MxN" or "auto"
        Coefficient grid: ``m`` rows (y) by ``n`` columns (x), integers from
        ``2K - 1`` to 1025 each and at most 2**20 coefficients in all (AF:
        :data:`MAX_AF_COEFFICIENTS`).  ``"auto"`` picks the size from the shape
        (see :func:`abff_vtk.fitting.autosize.fit_auto`).
    strategy : Strategy or str, optional
        ABFF calibration strategy (default ``"geometric"``; ``"paper"``
        reproduces the paper).
    omega1, omega2 : float
        AF weights of the normal and thin-plate terms (normalised frame):
        finite, ``omega1 > 0``, ``omega2 >= 0``.
    normalize_sums : bool
        AF: divide the point sums of eq. (5) by ``N``.
    margin : float
        Domain margin around the bounding box, as a fraction of its larger
        side, in ``(0, 1]``.
    seed : int
        Seed of random choices (the ``1R`` selection), a non-negative integer.
    tolerance : float, optional
        With ``size="auto"``: target RMS distance in input units, at least
        1e-12 of the shape's size.
    max_size : int
        With ``size="auto"``: largest ``m`` or ``n`` tried, ``2K - 1`` to 1025.
    track_error : bool
        Record the true geometric error after every calibration round (slow).
    measure : bool
        Compute the geometric error and branch report of the result.
    check_order : bool
        Refuse point lists that do not look ordered along an outline, and
        contours that cross or touch themselves or each other.
    metadata : dict, optional
        Stored in the curve (for example the coordinate system): JSON values
        only, finite numbers (no NaN).

    Raises
    ------
    InputError
        A bad option or bad points, naming what is wrong and what to change.
    FitError
        The fit could not produce a valid curve.

    Returns
    -------
    FitResult
        ``result.curve`` (in the input's coordinates; ``f`` approximates the
        signed distance, negative inside) and ``result.report``.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk import fit
    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> result = fit(np.c_[3 + 2 * np.cos(t), 1 + np.sin(t)], size=(13, 13))
    >>> result.report.branches.count, result.report.error.rms < 1e-3
    (1, True)
    """
    options = check_fit_options(
        method=method, order=order, size=size, strategy=strategy, omega1=omega1,
        omega2=omega2, normalize_sums=normalize_sums, margin=margin, seed=seed,
        tolerance=tolerance, max_size=max_size, track_error=track_error, measure=measure,
        check_order=check_order, metadata=metadata,
    )  # fmt: skip
    contours, notes = _contours_with_notes(points, check_order=options.pop("check_order"))
    size = options.pop("size")
    if size == "auto":
        from .autosize import fit_auto

        return fit_auto(contours, extra_notes=tuple(notes), **options)
    options.pop("tolerance")
    options.pop("max_size")
    return fit_fixed_size(contours, size=size, extra_notes=tuple(notes), **options)


