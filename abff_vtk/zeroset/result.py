"""The result of :func:`abff_vtk.zeroset.zero_set`: the :class:`ZeroSet` frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ZeroSet:
    """Connected components of ``f = 0`` inside the curve's domain.

    Attributes
    ----------
    components : tuple of numpy.ndarray
        One ordered ``(M, 2)`` polyline per component, through exact zeros of
        ``f`` on sub-cell edges (closed components are not repeated at the end).
    closed : tuple of bool
        Whether each component is a closed loop (else it ends on the domain's edge).
    certified : bool
        True when every sub-cell was resolved (see :mod:`abff_vtk.zeroset`).
    level : int
        Sub-cells per knot interval are ``2**level``.
    unresolved : int
        Sub-cells left unresolved at the final level.
    """

    components: tuple[np.ndarray, ...]
    closed: tuple[bool, ...]
    certified: bool
    level: int
    unresolved: int

    @property
    def count(self) -> int:
        """Number of connected components."""
        return len(self.components)

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points of all polyline segments (chords between zeros)."""
        starts, ends = [], []
        for comp, closed in zip(self.components, self.closed, strict=True):
            if len(comp) < 2:
                starts.append(comp)
                ends.append(comp)
                continue
            nxt = np.roll(comp, -1, axis=0) if closed else comp[1:]
            starts.append(comp if closed else comp[:-1])
            ends.append(nxt)
        if not starts:
            return np.zeros((0, 2)), np.zeros((0, 2))
        return np.concatenate(starts), np.concatenate(ends)
