"""The options of :func:`abff_vtk.fit`: one frozen object per method, the automatic size, their checks.

``fit(points, method, *, order, size, options, margin, measure, check_outline,
metadata)`` takes the settings every method shares as keywords and the
settings of one method as one object:

:class:`ABFFOptions`
    ``method="abff"``: the calibration strategy, the seed of its random
    choices, whether to record the true error after every round.
:class:`AFOptions`
    ``method="af"``: the weights of the normal and thin-plate terms, and
    whether the point sums are divided by their number.
``None``
    ``method="dff"`` has no options; for the other two, ``None`` means their
    defaults.

``size`` is a grid ``(m, n)`` or :class:`AutoSize` (``size="auto"`` is
``AutoSize()``), which carries the settings of the search.

Each object checks its own values when it is made (one check per kind of
value, from :mod:`abff_vtk.validation`), raising an
:class:`~abff_vtk.errors.InputError` that names the option.  What depends on
several values (a grid side of at least ``2K - 1`` for the order ``K``, the
coefficient limit of AF, ``max_size`` of at least ``2K - 1``, options that
match the method) is checked in one place, :func:`check_fit_options`, which
:func:`abff_vtk.fit`, the command line, the batch runner and the VTK filter
all use.  :func:`fit_arguments` builds :func:`abff_vtk.fit`'s keywords from
the options as separate values (as a command line or a batch configuration
gives them).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..spline import MAX_GRID_SIDE, check_grid
from ..spline import check_order as _check_order_value
from ..validation import _json_safe, check_flag, check_integer, check_real
from .af import MAX_AF_COEFFICIENTS
from .strategy import STRATEGIES, Strategy, get_strategy

__all__ = [
    "METHODS",
    "DEFAULT_MARGIN",
    "DEFAULT_MAX_SIZE",
    "ABFFOptions",
    "AFOptions",
    "AutoSize",
    "check_fit_options",
    "fit_arguments",
    "parse_size",
]

#: The fitting methods: ABFF (DFF start + calibration), Jüttler's AF, the distance-field fit.
METHODS = ("abff", "af", "dff")
#: Default margin around the points' bounding box (fraction of its larger side).
DEFAULT_MARGIN = 0.1
#: Default largest grid side tried by :class:`AutoSize` (and by the hint of a too coarse grid).
DEFAULT_MAX_SIZE = 65
#: Smallest grid side of any order (``2K - 1`` for ``K = 3``).
_LEAST_SIDE = 5


# -------------------------------------------------------- one check per value
def _check_method(method) -> str:
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    return method.lower()


def _check_strategy(strategy) -> Strategy:
    return get_strategy(strategy)


def _check_start(start) -> str:
    from .starts import START_CHOICES

    if not isinstance(start, str) or start not in START_CHOICES:
        choices = ", ".join(repr(c) for c in START_CHOICES)
        raise InputError(f"start must be one of {choices}, got {start!r}")
    return start


def _check_seed(seed) -> int:
    return check_integer(seed, "seed", minimum=0, maximum=2**64 - 1)


def _check_omega1(omega1) -> float:
    # without the normal term AF's solution is f = 0
    return check_real(omega1, "omega1", minimum=0.0, exclusive_minimum=True,
                      hint="; it is the AF weight of the normal term (default 1e-4)")  # fmt: skip


def _check_omega2(omega2) -> float:
    return check_real(omega2, "omega2", minimum=0.0,
                      hint="; it is the AF thin-plate weight (default 1e-6)")  # fmt: skip


def _check_margin(margin) -> float:
    return check_real(margin, "margin", minimum=0.0, exclusive_minimum=True, maximum=1.0,
                      hint="; it is a fraction of the points' extent, in (0, 1]")  # fmt: skip


def _check_tolerance(tolerance) -> float | None:
    if tolerance is None:
        return None
    return check_real(tolerance, "tolerance", minimum=0.0, exclusive_minimum=True,
                      hint="; it is the target RMS distance of size='auto', in input units")  # fmt: skip


def _check_max_deviation(max_deviation) -> float | None:
    if max_deviation is None:
        return None
    return check_real(max_deviation, "max_deviation", minimum=0.0, exclusive_minimum=True,
                      hint="; it is the largest distance size='auto' accepts, in input units")  # fmt: skip


def _check_max_size(max_size, least: int = _LEAST_SIDE) -> int:
    return check_integer(
        max_size, "max_size", minimum=least, maximum=MAX_GRID_SIDE,
        hint=f"; it is the largest grid side size='auto' tries, {least} to {MAX_GRID_SIDE}",
    )  # fmt: skip


def _check_metadata(metadata) -> dict | None:
    if metadata is None:
        return None
    if not isinstance(metadata, Mapping):
        raise InputError(f"metadata must be a dict, got {type(metadata).__name__}")
    return _json_safe(metadata, "metadata", InputError)


# ------------------------------------------------------------- the objects
@dataclass(frozen=True)
class ABFFOptions:
    """Options of ``method="abff"``: the DFF start calibrated without adding branches.

    Parameters
    ----------
    strategy : Strategy or str
        The calibration strategy, or the name of a built-in one (see
        :data:`abff_vtk.fitting.STRATEGIES`): ``"geometric"`` (the default),
        ``"sweeps"``, ``"fast"``, ``"local"`` or ``"paper"`` (the paper's
        hybrid strategy); ``None`` is the default.  Kept as the
        :class:`~abff_vtk.fitting.Strategy` object.
    seed : int
        Seed of random choices (the ``1R`` selection), a non-negative integer
        (Python or NumPy, at most ``2**64 - 1``).
    track_error : bool
        Record the true geometric error after every calibration round in the
        report's ``rounds`` (slow).
    start : {"best", "distance", "algebraic"}
        What calibration starts from (:mod:`abff_vtk.fitting.starts`):
        ``"distance"``, the distance-field fit (the paper); ``"algebraic"``,
        the first algebraic fit with the expected certified topology (the
        distance field if there is none); ``"best"`` (the default), both, and
        the result closer to the points is kept.  The distance-field start can
        cut off a sharp tip that the sign rule then keeps out of the curve;
        the algebraic start reaches it.  ``"best"`` costs a second calibration.

    Raises
    ------
    InputError
        An unknown strategy or start, a seed that is not a non-negative
        integer, a flag that is not ``True`` or ``False``.

    Examples
    --------
    >>> from abff_vtk import ABFFOptions
    >>> options = ABFFOptions(strategy="paper", seed=3)
    >>> options
    ABFFOptions(strategy='paper', seed=3, track_error=False, start='best')
    >>> options.strategy.selection[:2]
    ('4IOLR', '4IIOO')
    >>> ABFFOptions() == ABFFOptions(strategy="geometric")
    True
    >>> ABFFOptions(seed=-1)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: seed must be at least 0, got -1
    >>> ABFFOptions(start="dff")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: start must be one of 'best', 'distance', 'algebraic', got 'dff'
    """

    strategy: Strategy | str = "geometric"
    seed: int = 0
    track_error: bool = False
    start: str = "best"

    def __post_init__(self) -> None:
        object.__setattr__(self, "strategy", _check_strategy(self.strategy))
        object.__setattr__(self, "seed", _check_seed(self.seed))
        object.__setattr__(self, "track_error", check_flag(self.track_error, "track_error"))
        object.__setattr__(self, "start", _check_start(self.start))

    def __repr__(self) -> str:
        strategy = self.strategy
        named = STRATEGIES.get(strategy.name)
        shown = repr(strategy.name) if named == strategy else repr(strategy)
        return (
            f"ABFFOptions(strategy={shown}, seed={self.seed}, track_error={self.track_error}, "
            f"start={self.start!r})"
        )


@dataclass(frozen=True)
class AFOptions:
    """Options of ``method="af"``: Jüttler's algebraic fit, eq. (5) of the paper.

    The weights refer to the normalised frame (the points' bounding box has
    size 1), see :mod:`abff_vtk.fitting.af`.

    Parameters
    ----------
    omega1 : float
        Weight of the normal term, finite and greater than 0 (without it the
        solution is ``f = 0``).
    omega2 : float
        Weight of the thin-plate term, finite and at least 0.
    normalize_sums : bool
        Divide the two point sums of eq. (5) by the number of points.

    Raises
    ------
    InputError
        A weight that is not a finite number in range, a flag that is not
        ``True`` or ``False``.

    Examples
    --------
    >>> from abff_vtk import AFOptions
    >>> AFOptions(omega2=1e-8)
    AFOptions(omega1=0.0001, omega2=1e-08, normalize_sums=False)
    >>> AFOptions(omega1=0.0)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: omega1 must be greater than 0, got 0; it is the AF weight of the normal term (default 1e-4)
    """

    omega1: float = 1e-4
    omega2: float = 1e-6
    normalize_sums: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega1", _check_omega1(self.omega1))
        object.__setattr__(self, "omega2", _check_omega2(self.omega2))
        object.__setattr__(
            self, "normalize_sums", check_flag(self.normalize_sums, "normalize_sums")
        )


@dataclass(frozen=True)
class AutoSize:
    """``fit(size=AutoSize(...))``: the grid size chosen from the shape, then the tolerance.

    ``size="auto"`` is ``AutoSize()``.  The search (see
    :func:`abff_vtk.fitting.autosize.fit_auto`) grows the grid from the
    shape's narrowest feature until the distance-field start has the expected
    branches, then until the RMS distance meets ``tolerance`` (and the largest
    distance ``max_deviation``, when given) or a side reaches ``max_size``.

    Parameters
    ----------
    tolerance : float, optional
        Target RMS distance, in input units: a finite number greater than 0,
        at least 1e-12 of the shape's size (checked by the fit).  Default:
        1e-3 of the larger side of the points' bounding box.
    max_size : int
        Largest ``m`` or ``n`` tried: an integer from ``2K - 1`` (for the
        order ``K`` of the fit, checked by the fit) to 1025.
    min_size : int, optional
        Smallest ``m`` or ``n`` tried, at most ``max_size``.  Default: none
        beyond what the shape's narrowest feature gives (which may be as small
        as ``2K - 1``).  The command line uses 17 for contours traced in
        pictures, so that the search is never coarser than the fixed default.
    max_deviation : float, optional
        Largest distance of a point from the curve the search accepts, in input
        units (a finite number greater than 0); by default only the RMS distance
        is asked for.  The command line asks for it on pictures (see
        :mod:`abff_vtk.fitting.pictures`).
    cell_aspect : float
        Shape of the knot cells the search tries: the y interval over the x
        interval (a finite number greater than 0; default 1, square cells).
        Pictures with non-square pixels use the pixel's height over its width,
        so that the cells are square in pixels and both axes get as many knots
        per pixel.

    Raises
    ------
    InputError
        A tolerance or ``cell_aspect`` that is not a positive finite number, a
        ``max_size`` or ``min_size`` that is not an integer from 5 to 1025, a
        ``min_size`` above ``max_size``.

    Examples
    --------
    >>> from abff_vtk import AutoSize
    >>> AutoSize(max_size=33)
    AutoSize(tolerance=None, max_size=33, min_size=None, max_deviation=None, cell_aspect=1.0)
    >>> AutoSize(max_size=3.5)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: max_size must be an integer, got 3.5 (float); it is the largest grid side size='auto' tries, 5 to 1025
    """

    tolerance: float | None = None
    max_size: int = DEFAULT_MAX_SIZE
    min_size: int | None = None
    max_deviation: float | None = None
    cell_aspect: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "tolerance", _check_tolerance(self.tolerance))
        aspect = check_real(
            self.cell_aspect, "cell_aspect", minimum=0.0, exclusive_minimum=True,
            hint="; it is the knot cells' height over their width (1: square)",
        )  # fmt: skip
        object.__setattr__(self, "cell_aspect", aspect)
        object.__setattr__(self, "max_deviation", _check_max_deviation(self.max_deviation))
        object.__setattr__(self, "max_size", _check_max_size(self.max_size))
        if self.min_size is not None:
            least = check_integer(
                self.min_size, "min_size", minimum=_LEAST_SIDE, maximum=MAX_GRID_SIDE,
                hint=f"; it is the smallest grid side size='auto' tries, {_LEAST_SIDE} to "
                f"{MAX_GRID_SIDE}",
            )  # fmt: skip
            if least > self.max_size:
                raise InputError(
                    f"min_size {least} is above max_size {self.max_size}: the size search "
                    "tries sides from min_size to max_size; lower min_size or raise max_size"
                )
            object.__setattr__(self, "min_size", least)


#: The option class of each method (``None``: the method has none).
_OPTIONS = {"abff": ABFFOptions, "af": AFOptions, "dff": None}


# ------------------------------------------------------------------- sizes
_SIZE_TEXT = re.compile(r"\s*(\d{1,9})\s*(?:x\s*(\d{1,9})\s*)?", re.ASCII)


def parse_size(size) -> tuple[int, int] | AutoSize:
    """``17`` -> ``(17, 17)``; ``"17x21"`` -> ``(17, 21)`` (m rows/y, n columns/x); ``"auto"`` -> ``AutoSize()``.

    The sides must be integers (Python or NumPy; not floats, bools or infinity);
    their range is checked by :func:`check_fit_options` (which knows the
    order).  An :class:`AutoSize` is returned as it is.

    Examples
    --------
    >>> from abff_vtk.fitting.options import parse_size
    >>> parse_size(" 9X13 "), parse_size(11), parse_size("auto")
    ((9, 13), (11, 11), AutoSize(tolerance=None, max_size=65, min_size=None, max_deviation=None, cell_aspect=1.0))
    """
    if isinstance(size, AutoSize):
        return size
    if isinstance(size, str):
        text = size.strip().lower()
        if text == "auto":
            return AutoSize()
        match = _SIZE_TEXT.fullmatch(text)
        if match is None:
            raise InputError(f"size must be N, MxN or 'auto', got {size!r}")
        m, n = match.group(1), match.group(2) or match.group(1)
        return (int(m), int(n))
    if isinstance(size, (int, np.integer)) and not isinstance(size, (bool, np.bool_)):
        side = check_integer(size, "size")
        return (side, side)
    if isinstance(size, (bool, np.bool_, float, np.floating)) or size is None:
        raise InputError(
            f"size must be an int, an (m, n) pair, 'MxN', 'auto' or AutoSize(...); got {size!r}"
        )
    try:
        m, n = size
    except (TypeError, ValueError):
        raise InputError(
            f"size must be an int, an (m, n) pair, 'MxN', 'auto' or AutoSize(...); got {size!r}"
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


def _check_size_for(method: str, order: int, size: tuple[int, int] | AutoSize) -> None:
    """The checks of a size that need the method and the order."""
    if isinstance(size, AutoSize):
        _check_max_size(size.max_size, least=2 * order - 1)
    else:
        _check_grid_for(method, order, size)


def _options_for(method: str, options):
    """``options`` checked against ``method``; ``None`` becomes the method's defaults."""
    kind = _OPTIONS[method]
    if options is None:
        return None if kind is None else kind()
    if isinstance(options, (ABFFOptions, AFOptions)):
        if kind is None:
            raise InputError(
                f"options {type(options).__name__} do not apply to method {method!r}, which has "
                "no options: pass options=None"
            )
        if not isinstance(options, kind):
            raise InputError(
                f"options {type(options).__name__} do not apply to method {method!r}: it takes "
                f"{kind.__name__} (or None for its defaults)"
            )
        return options
    wanted = "None" if kind is None else f"{kind.__name__} or None"
    raise InputError(
        f"options must be {wanted} for method {method!r}, got {type(options).__name__}"
    )


# ------------------------------------------------- the one combined check
def check_fit_options(
    *,
    method="abff",
    order=3,
    size=(17, 17),
    options=None,
    margin=DEFAULT_MARGIN,
    measure=True,
    check_outline=True,
    metadata=None,
) -> dict:
    """Validate the arguments of :func:`abff_vtk.fit` but the points; return them normalised.

    The one check of how the options combine, used by :func:`abff_vtk.fit`,
    the command line, the batch runner and the VTK filter: a grid side of at
    least ``2K - 1`` for the order ``K`` (at most 1025, and 2**20
    coefficients), at most
    :data:`~abff_vtk.fitting.af.MAX_AF_COEFFICIENTS` for AF, an
    :class:`AutoSize` whose ``max_size`` is at least ``2K - 1``, and options
    of the method's class (:class:`ABFFOptions` for ``"abff"``,
    :class:`AFOptions` for ``"af"``, ``None`` for ``"dff"``; ``None`` gives
    the method's defaults).  The values are checked one kind at a time as
    :mod:`abff_vtk.validation` does: integers are Python or NumPy integers,
    never floats such as ``3.0``, bools or text; real numbers are finite;
    flags are ``True`` or ``False``.  Callers that queue fits (a batch) use it
    to refuse bad options before any work.

    Returns
    -------
    dict
        ``method`` (lower case), ``order`` (an int), ``size`` (an ``(m, n)``
        pair of ints or an :class:`AutoSize`), ``options`` (the method's
        option object, or ``None`` for DFF), ``margin``, ``measure``,
        ``check_outline`` and ``metadata`` (a JSON-safe copy, or ``None``).

    Raises
    ------
    InputError
        Naming the option, or both the method and the options that do not
        match it.

    Examples
    --------
    >>> from abff_vtk import AFOptions
    >>> from abff_vtk.fitting.options import check_fit_options
    >>> checked = check_fit_options(method="AF", size="12x9", options=AFOptions(omega2=0.0))
    >>> checked["method"], checked["size"], checked["options"].omega2
    ('af', (12, 9), 0.0)
    >>> check_fit_options(order=4, size=5)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: size 5x5: a 5 x 5 grid for order 4 is too small: use at least 7 x 7 coefficients
    >>> check_fit_options(method="dff", options=AFOptions())
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: options AFOptions do not apply to method 'dff', which has no options: pass options=None
    """
    method = _check_method(method)
    order = _check_order_value(order)
    size = parse_size(size)
    _check_size_for(method, order, size)
    options = _options_for(method, options)
    margin = _check_margin(margin)
    measure = check_flag(measure, "measure")
    check_outline = check_flag(check_outline, "check_outline")
    metadata = _check_metadata(metadata)
    return dict(
        method=method, order=order, size=size, options=options, margin=margin, measure=measure,
        check_outline=check_outline, metadata=metadata,
    )  # fmt: skip


def fit_arguments(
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
    max_size=DEFAULT_MAX_SIZE,
    min_size=None,
    max_deviation=None,
    cell_aspect=1.0,
    track_error=False,
    measure=True,
    check_outline=True,
    metadata=None,
    start="best",
) -> dict:
    """Keyword arguments of :func:`abff_vtk.fit` from the options given as separate values.

    For callers that receive the options one by one, whatever the method: the
    command line (``--strategy``, ``--omega1``, ``--max-size`` ...), a batch
    configuration, the VTK filter's setters.  Every value is checked, also
    those the method does not use (so ``--omega1 -1`` is refused with method
    ``abff`` too), in the order ``method``, ``order``, ``size``, ``strategy``,
    ``omega1``, ``omega2``, ``margin``, ``seed``, ``tolerance``,
    ``max_size``, ``min_size``, ``max_deviation``, the flags, ``metadata`` and
    ``start``; then the method's option object is built (:class:`ABFFOptions`
    from ``strategy``, ``seed``, ``track_error`` and ``start``; :class:`AFOptions` from ``omega1``, ``omega2`` and
    ``normalize_sums``), ``size="auto"`` becomes ``AutoSize(tolerance,
    max_size, min_size, max_deviation)`` (an :class:`AutoSize` given as ``size`` is kept as it is),
    and the whole is checked by :func:`check_fit_options`.

    Returns
    -------
    dict
        ``method``, ``order``, ``size``, ``options``, ``margin``, ``measure``,
        ``check_outline``, ``metadata``: ready for ``fit(points, **arguments)``.

    Raises
    ------
    InputError

    Examples
    --------
    >>> from abff_vtk.fitting.options import fit_arguments
    >>> arguments = fit_arguments(method="abff", size="auto", strategy="fast", max_size=33)
    >>> arguments["options"], arguments["size"]
    (ABFFOptions(strategy='fast', seed=0, track_error=False, start='best'), AutoSize(tolerance=None, max_size=33, min_size=None, max_deviation=None, cell_aspect=1.0))
    >>> fit_arguments(method="dff", omega1=-1.0)
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: omega1 must be greater than 0, got -1; it is the AF weight of the normal term (default 1e-4)
    """
    method = _check_method(method)
    order = _check_order_value(order)
    given, size = size, parse_size(size)
    if not isinstance(size, AutoSize):
        _check_grid_for(method, order, size)
    strategy = _check_strategy(strategy)
    omega1, omega2 = _check_omega1(omega1), _check_omega2(omega2)
    margin = _check_margin(margin)
    seed = _check_seed(seed)
    tolerance = _check_tolerance(tolerance)
    auto = AutoSize(
        tolerance=tolerance, max_size=_check_max_size(max_size, least=2 * order - 1),
        min_size=min_size, max_deviation=max_deviation, cell_aspect=cell_aspect,
    )  # fmt: skip
    if isinstance(size, AutoSize) and not isinstance(given, AutoSize):
        size = auto  # "auto": the search's settings are tolerance and max_size
    flags = {
        name: check_flag(value, name)
        for name, value in (
            ("normalize_sums", normalize_sums), ("track_error", track_error),
            ("measure", measure), ("check_outline", check_outline),
        )
    }  # fmt: skip
    start = _check_start(start)
    if method == "abff":
        options = ABFFOptions(
            strategy=strategy, seed=seed, track_error=flags["track_error"], start=start
        )
    elif method == "af":
        options = AFOptions(omega1=omega1, omega2=omega2, normalize_sums=flags["normalize_sums"])
    else:
        options = None
    return check_fit_options(
        method=method, order=order, size=size, options=options, margin=margin,
        measure=flags["measure"], check_outline=flags["check_outline"], metadata=metadata,
    )  # fmt: skip
