"""The result of :func:`abff_vtk.zeroset.zero_set`: the :class:`ZeroSet` frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..validation import check_real

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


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

    def mapped(self, scale: float, offset: ArrayLike) -> ZeroSet:
        """The same zero set in another frame: every vertex ``p`` becomes ``p * scale + offset``.

        Parameters
        ----------
        scale : float
            A finite number greater than 0 (the same in x and y).
        offset : pair of float
            ``(x, y)``, finite.

        Returns
        -------
        ZeroSet
            New component arrays (read-only where the originals are); ``closed``,
            ``certified``, ``level`` and ``unresolved`` unchanged.  Up to rounding
            (about ``1e-15`` of the coordinates) it is the zero set of the curve
            moved to that frame (knots ``t * scale + offset``, coefficients times
            ``scale``), without computing it again.

        Raises
        ------
        InputError
            When ``scale`` or ``offset`` is not as above, or the moved vertices
            leave the float range.

        Examples
        --------
        >>> import numpy as np
        >>> from abff_vtk import ImplicitBSpline, zero_set
        >>> curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3,
        ...                                       size=(9, 9), domain=(-1, 1, -1, 1))
        >>> moved = zero_set(curve).mapped(10.0, (100.0, -50.0))
        >>> moved.count, moved.closed, moved.certified
        (1, (True,), True)
        >>> radius = np.hypot(*(moved.components[0] - (100.0, -50.0)).T)
        >>> bool(np.allclose(radius, 5.0, rtol=0, atol=1e-12))
        True
        """
        scale = check_real(scale, "scale", minimum=0.0, exclusive_minimum=True)
        try:
            pair = not isinstance(offset, (str, bytes)) and np.shape(offset) == (2,)
        except ValueError:  # a ragged sequence
            pair = False
        if not pair:
            raise InputError(f"offset must be an (x, y) pair, got {offset!r}")
        shift = np.array([check_real(offset[0], "offset x"), check_real(offset[1], "offset y")])
        components = []
        with np.errstate(over="ignore", invalid="ignore"):
            for comp in self.components:
                moved = comp * scale + shift
                if not np.all(np.isfinite(moved)):
                    raise InputError(
                        f"scale {scale:g} and offset {tuple(shift)} move the zero set "
                        "out of the float range"
                    )
                moved.setflags(write=comp.flags.writeable)
                components.append(moved)
        return ZeroSet(
            components=tuple(components), closed=self.closed, certified=self.certified,
            level=self.level, unresolved=self.unresolved,
        )  # fmt: skip
