"""Calibration strategies: the paper's five-tuple <N, R[N], C[N], O[N], D[N]> and ours."""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import InputError
from ._kernels.bundles import SWEEP
from .selection import SELECTION_METHODS, is_known_method

__all__ = [
    "Strategy",
    "PAPER_STRATEGY",
    "GEOMETRIC_STRATEGY",
    "SWEEPS_STRATEGY",
    "FAST_STRATEGY",
    "LOCAL_STRATEGY",
    "STRATEGIES",
    "get_strategy",
]

_ORDERS = ("dynamic", "static")
_OBJECTIVES = ("influenced", "point")
_DECISIONS = ("discard", "modify")
_DISTANCES = ("algebraic", "geometric")
_SKIPS = ("attempted", "accepted")


def _tuple(value, length: int, name: str) -> tuple:
    if isinstance(value, str):
        return (value,) * length
    value = tuple(value)
    if len(value) != length:
        raise InputError(
            f"{name} must have one entry per round of the cycle ({length}), got {len(value)}"
        )
    return value


@dataclass(frozen=True)
class Strategy:
    """A calibration strategy: a cycle of rounds, repeated until it stops paying.

    The first five fields are the paper's five-tuple (``N`` is the length of
    ``selection``); a single string for ``order``, ``objective`` or
    ``decision`` applies to every round.

    Parameters
    ----------
    selection : tuple of str
        ``C[N]``: coefficient-selection method of each round (see
        :mod:`abff_vtk.fitting.selection`), or ``"SWEEP"`` for a sweep round
        (not in the paper, see :mod:`abff_vtk.fitting._kernels.sweep_round`): one
        Gauss–Newton model of all points, solved one coefficient at a time.
        ``order`` and ``objective`` do not apply to a sweep round.
    decision : tuple of str
        ``D[N]``: ``"discard"`` or ``"modify"`` a calibration that would flip a
        coefficient's sign.
    order : tuple of str
        ``R[N]``: ``"dynamic"`` (always the point of largest current error next)
        or ``"static"`` (sorted once at the start of the round).
    objective : tuple of str
        ``O[N]``: ``"influenced"`` (all raw points influenced by the selected
        coefficients) or ``"point"`` (the current raw point only).
    distance : str
        ``"algebraic"``: the paper's residual ``f(P)``; ``"geometric"``: the
        first-order geometric distance ``f(P) / |grad f(P)|``, minimised by
        Gauss–Newton.
    cycles : int
        Largest number of repetitions of the cycle.
    stop_ratio : float or None
        Stop after a cycle that improved neither the first-order geometric
        error nor the projected distance error by a factor of this (``None``:
        run all cycles); a cycle of exact steps stops below ``exact_stop_ratio``.
    damping : float
        Tikhonov damping added to the diagonal of every local normal equation
        (in the normalised frame, where the points' bounding box has size 1).
    guard : bool
        Check every step for a local change of topology before applying it
        (see :func:`abff_vtk.fitting.calibration.calibrate`); not in the paper.
    exact_steps : bool
        Sweep rounds first try the exact minimiser of their damped model
        (Levenberg–Marquardt, see :mod:`abff_vtk.fitting._kernels.sweep_round`); not in the paper.
    exact_stop_ratio : float
        The ``stop_ratio`` of a cycle in which every round took its exact step
        (such a cycle is at an optimum of its models, not in a slow descent):
        lower it towards 1 for the last digits, at the price of more rounds.
    skip : str
        The paper's skip rule "all selected coefficients were calibrated in the
        current round": ``"attempted"`` or ``"accepted"``.
    name : str
        Label used in reports.

    Examples
    --------
    >>> from abff_vtk.fitting.strategy import PAPER_STRATEGY
    >>> PAPER_STRATEGY.selection
    ('4IOLR', '4IIOO', '1R', '4IOLR', '4IIOO', '2IO')
    >>> PAPER_STRATEGY.rounds
    6
    >>> from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY
    >>> GEOMETRIC_STRATEGY.selection, GEOMETRIC_STRATEGY.cycles
    (('SWEEP', 'SWEEP', 'SWEEP'), 20)
    """

    selection: tuple[str, ...]
    decision: tuple[str, ...] | str = "discard"
    order: tuple[str, ...] | str = "dynamic"
    objective: tuple[str, ...] | str = "influenced"
    distance: str = "algebraic"
    cycles: int = 1
    stop_ratio: float | None = None
    damping: float = 0.0
    skip: str = "attempted"
    guard: bool = False
    exact_steps: bool = False
    exact_stop_ratio: float = 1.05
    name: str = "custom"

    def __post_init__(self) -> None:
        raw = (self.selection,) if isinstance(self.selection, str) else tuple(self.selection)
        if not raw:
            raise InputError("a strategy needs at least one round")
        sel = tuple(
            s.upper() if s.upper() in SELECTION_METHODS or s.upper() == SWEEP else s
            for s in map(str, raw)
        )
        for s in sel:
            if s != SWEEP and not is_known_method(s):
                raise InputError(
                    f"unknown selection method {s!r}; choose from {', '.join(SELECTION_METHODS)} "
                    "or a method registered in the abff_vtk.selection_methods entry-point group"
                )
        object.__setattr__(self, "selection", sel)
        for field, allowed in (
            ("decision", _DECISIONS),
            ("order", _ORDERS),
            ("objective", _OBJECTIVES),
        ):
            values = _tuple(getattr(self, field), len(sel), field)
            for v in values:
                if v not in allowed:
                    raise InputError(f"{field} must be one of {allowed}, got {v!r}")
            object.__setattr__(self, field, values)
        if self.distance not in _DISTANCES:
            raise InputError(f"distance must be one of {_DISTANCES}, got {self.distance!r}")
        if self.skip not in _SKIPS:
            raise InputError(f"skip must be one of {_SKIPS}, got {self.skip!r}")
        if int(self.cycles) < 1:
            raise InputError(f"cycles must be at least 1, got {self.cycles!r}")
        if not self.damping >= 0:
            raise InputError(f"damping must be >= 0, got {self.damping!r}")
        if not self.exact_stop_ratio >= 1.0:
            raise InputError(
                "exact_stop_ratio must be >= 1 (an improvement factor), "
                f"got {self.exact_stop_ratio!r}"
            )
        if self.stop_ratio is not None and not self.stop_ratio >= 1.0:
            raise InputError(
                f"stop_ratio must be >= 1 (an improvement factor), got {self.stop_ratio!r}"
            )

    @property
    def rounds(self) -> int:
        """``N``: rounds in one cycle."""
        return len(self.selection)

    def with_(self, **changes) -> Strategy:
        """A copy with some fields changed.

        With a new ``selection`` of another length, a per-round field that is
        the same in every round and not changed too keeps that one value.

        Examples
        --------
        >>> from abff_vtk.fitting.strategy import GEOMETRIC_STRATEGY
        >>> GEOMETRIC_STRATEGY.with_(selection=("SWEEP",) * 5).decision
        ('modify', 'modify', 'modify', 'modify', 'modify')
        """
        if "selection" in changes:
            for field in ("decision", "order", "objective"):
                values = getattr(self, field)
                if field not in changes and len(set(values)) == 1:
                    changes[field] = values[0]
        return replace(self, **changes)


#: Exactly the paper's hybrid strategy (section 4): 6 rounds, algebraic residuals.
PAPER_STRATEGY = Strategy(
    selection=("4IOLR", "4IIOO", "1R", "4IOLR", "4IIOO", "2IO"),
    decision=("discard", "discard", "modify", "discard", "discard", "discard"),
    order="dynamic",
    objective="influenced",
    distance="algebraic",
    cycles=1,
    damping=0.0,
    name="paper",
)

#: The paper's hybrid cycle of point rounds on geometric residuals (damped
#: Gauss–Newton), each step checked for a local topology change, repeated for
#: up to 40 cycles (240 rounds) until a cycle improves the first-order
#: geometric error by less than 0.2 %.  Our default before sweep rounds: about
#: as precise as the default, and far slower on many points.
LOCAL_STRATEGY = PAPER_STRATEGY.with_(
    distance="geometric", cycles=40, stop_ratio=1.002, damping=1e-4, guard=True, name="local"
)

#: Our default: cycles of three sweep rounds on geometric residuals (see
#: :mod:`abff_vtk.fitting._kernels.sweep_round`), each trying the exact step of its model
#: first (Levenberg–Marquardt) and Gauss–Seidel sweeps when that fails, a
#: coefficient that would change sign set to zero, every change guarded
#: against a topology change, for up to 20 cycles (60 rounds) until a cycle
#: stops paying.
GEOMETRIC_STRATEGY = Strategy(
    selection=(SWEEP,) * 3,
    decision="modify",
    distance="geometric",
    cycles=20,
    stop_ratio=1.002,
    damping=1e-4,
    guard=True,
    exact_steps=True,
    name="geometric",
)

#: The default with Gauss–Seidel sweeps only (the default of the second
#: session): kept for comparison; less precise, and slower on smooth shapes.
SWEEPS_STRATEGY = GEOMETRIC_STRATEGY.with_(exact_steps=False, name="sweeps")

#: The default cut to two cycles: faster, less precise.
FAST_STRATEGY = GEOMETRIC_STRATEGY.with_(cycles=2, name="fast")

STRATEGIES = {
    s.name: s
    for s in (PAPER_STRATEGY, GEOMETRIC_STRATEGY, SWEEPS_STRATEGY, FAST_STRATEGY, LOCAL_STRATEGY)
}


def get_strategy(strategy: Strategy | str | None) -> Strategy:
    """A strategy by value or by name (``None``: the default, ``"geometric"``)."""
    if strategy is None:
        return GEOMETRIC_STRATEGY
    if isinstance(strategy, Strategy):
        return strategy
    try:
        return STRATEGIES[str(strategy)]
    except KeyError:
        raise InputError(
            f"unknown strategy {strategy!r}; choose from {', '.join(STRATEGIES)}"
        ) from None
