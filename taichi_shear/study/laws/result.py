"""The result of a law fit: ``FitResult``, the ``FitError`` every fit raises, and JSON output.

``jsonable`` refuses NaN/inf, so none can reach a file (the rules are listed in the package
docstring, ``taichi_shear.laws``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

__all__ = ["FitError", "FitResult", "json_key", "jsonable"]


class FitError(ValueError):
    """A fit that cannot be done honestly (too few points, degenerate data, bad input)."""


def json_key(key) -> str:
    """A dict key as JSON writes it (a lam as given becomes its string)."""
    return key if isinstance(key, str) else str(key)


def jsonable(obj, where: str):
    """Plain-JSON copy of obj; raises FitError on any NaN/inf so none can reach a file."""
    if isinstance(obj, dict):
        return {json_key(k): jsonable(v, f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [jsonable(v, f"{where}[{i}]") for i, v in enumerate(list(obj))]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise FitError(f"non-finite number at {where}: refusing to write it")
        return value
    if obj is None or isinstance(obj, str):
        return obj
    raise FitError(f"cannot serialise {type(obj).__name__} at {where}")


@dataclass
class FitResult:
    """One fitted law.

    Attributes:
        law: "position", "width" or "axial".
        params: name -> best value. For the axial law ``params["H_c"]`` is itself a dict
            lam (as given in summary.json) -> H_c/R.
        intervals: name -> [low, high] at level ``confidence`` (same nesting as params).
        confidence: two-sided level of the intervals (0.95 by default).
        reduced_chi2: chi^2 / (n_points - n_params) (axial: Pearson chi^2 of the counts).
        rms_residual: unweighted RMS of data - model, in the observable's unit.
        collapse_rms: RMS spread of the rescaled data about the master curve.
        n_points: data points that entered the fit.
        dof: n_points - number of fitted parameters.
        stderr: name -> 1-sigma standard error (after Birge scaling and propagation).
        param_names: order of the flat parameter vector behind ``covariance``.
        covariance: flat covariance matrix (None when the result was not fitted, e.g. a
            FitResult built by hand from the paper's values; then nothing is propagated).
        method: one-paragraph description of how the numbers were obtained.
        extra: law-specific by-products (per-lam f, per-lam beta, exclusions, H_c bounds...).
    """

    law: str
    params: Dict[str, Any]
    intervals: Dict[str, Any]
    confidence: float
    reduced_chi2: float
    rms_residual: float
    collapse_rms: float
    n_points: int
    dof: int = 0
    stderr: Dict[str, Any] = field(default_factory=dict)
    param_names: List[str] = field(default_factory=list)
    covariance: Optional[np.ndarray] = field(default=None, repr=False)
    method: str = ""
    extra: Dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict:
        """JSON-ready dict (lam keys become strings, "inf" stays "inf").

        Returns:
            dict of plain floats, ints, strings, lists and dicts.
        Raises:
            FitError: if any number is NaN or infinite (never written silently).
        """
        out = {
            "law": self.law, "params": self.params, "intervals": self.intervals,
            "confidence": self.confidence, "stderr": self.stderr,
            "reduced_chi2": self.reduced_chi2, "rms_residual": self.rms_residual,
            "collapse_rms": self.collapse_rms, "n_points": self.n_points, "dof": self.dof,
            "param_names": list(self.param_names),
            "covariance": None if self.covariance is None else np.asarray(self.covariance).tolist(),
            "method": self.method, "extra": self.extra,
        }
        return jsonable(out, self.law)
