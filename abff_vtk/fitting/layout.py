"""Where the knots go: the fitting domain around the points and its uniform knots."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..basis import uniform_knots

__all__ = ["GridLayout"]


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class GridLayout:
    """Knots of an ``m x n`` grid of order ``K`` over a padded bounding box.

    The domain is the points' bounding box grown by ``margin`` times its larger
    side on every edge; a margin keeps the zero set away from the domain's edge,
    where an additional branch could otherwise hide.
    """

    order: int
    size: tuple[int, int]
    domain: tuple[float, float, float, float]

    @classmethod
    def around(
        cls, contours: Sequence[np.ndarray], *, order: int, size: tuple[int, int], margin: float
    ) -> GridLayout:
        allpts = np.concatenate(contours)
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        pad = margin * float(np.max(hi - lo))
        return cls(order, size, (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad))

    @cached_property
    def knots_x(self) -> np.ndarray:
        return _frozen(uniform_knots(self.domain[0], self.domain[1], self.size[1], self.order))

    @cached_property
    def knots_y(self) -> np.ndarray:
        return _frozen(uniform_knots(self.domain[2], self.domain[3], self.size[0], self.order))

    @property
    def spacing(self) -> tuple[float, float]:
        m, n = self.size
        k = self.order
        return (
            (self.domain[1] - self.domain[0]) / (n - k + 1),
            (self.domain[3] - self.domain[2]) / (m - k + 1),
        )
