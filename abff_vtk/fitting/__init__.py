"""Fitting methods: ABFF (DFF + calibration), AF and DFF."""

from .api import METHODS, fit
from .calibration import RoundReport
from .options import ABFFOptions, AFOptions, AutoSize
from .result import FitReport, FitResult
from .strategy import GEOMETRIC_STRATEGY, PAPER_STRATEGY, STRATEGIES, Strategy

__all__ = [
    "fit",
    "ABFFOptions",
    "AFOptions",
    "AutoSize",
    "FitResult",
    "FitReport",
    "RoundReport",
    "METHODS",
    "Strategy",
    "PAPER_STRATEGY",
    "GEOMETRIC_STRATEGY",
    "STRATEGIES",
]
