"""Old home of the law fits' shared names, split by concept (issue 17) into ``result``
(FitError, FitResult), ``logistic`` (f(lam)), ``summary`` (reading summary.json) and
``least_squares`` (optimiser, covariance, intervals).

Kept only so that the old public imports, ``from taichi_shear.laws.common import FitError,
FitResult`` (benchmarks/pmu_search.py), keep working; new code imports from
``taichi_shear.laws``.
"""
from __future__ import annotations

from .least_squares import CONFIDENCE
from .logistic import logistic_f
from .result import FitError, FitResult
from .summary import MIN_OPEN_FRACTION, STDERR_FLOOR

__all__ = ["CONFIDENCE", "STDERR_FLOOR", "MIN_OPEN_FRACTION", "FitError", "FitResult",
           "logistic_f"]
