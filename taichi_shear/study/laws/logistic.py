"""lam and the paper's logistic f(lam) = a + b / (1 + exp(-(ln lam + c))).

``logistic_f`` has exact limits f(0) = a, f(inf) = a + b (lam is a float >= 0 or "inf"), never
reached through huge or tiny floats. The position and width fits use it with their Jacobian
(``dlogistic``), the start grid in c (``c_grid``) and the check that a scale is positive
(``positive_f``).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from scipy import special

from .result import FitError, json_key

__all__ = ["parse_lam", "logistic_s", "logistic_f", "dlogistic", "c_grid", "positive_f"]


def parse_lam(lam) -> float:
    """Float value of a lam as given (float >= 0 or "inf"); FitError otherwise."""
    if isinstance(lam, str):
        if lam.strip().lower() in ("inf", "+inf", "infinity", "+infinity"):
            return math.inf
        raise FitError(f"lam must be a number >= 0 or 'inf' (got {lam!r})")
    if lam is None or isinstance(lam, bool):
        raise FitError(f"lam must be a number >= 0 or 'inf' (got {lam!r})")
    try:
        value = float(lam)
    except (TypeError, ValueError):
        raise FitError(f"lam must be a number >= 0 or 'inf' (got {lam!r})") from None
    if math.isnan(value) or value < 0:
        raise FitError(f"lam must be a number >= 0 or 'inf' (got {lam!r})")
    return value


def logistic_s(lam: np.ndarray, c: float) -> np.ndarray:
    """s = 1/(1 + exp(-(ln lam + c))), exactly 0 at lam = 0 and exactly 1 at lam = inf."""
    lam = np.atleast_1d(np.asarray(lam, dtype=np.float64))
    s = np.empty_like(lam)
    zero = lam == 0.0
    inf = np.isposinf(lam)
    mid = ~(zero | inf)
    s[zero] = 0.0
    s[inf] = 1.0
    # expit is the overflow-safe logistic; ln lam is finite here because 0 < lam < inf.
    s[mid] = special.expit(np.log(lam[mid]) + c)
    return s


def logistic_f(lam, a: float, b: float, c: float):
    """The paper's f(lam) = a + b / (1 + exp(-(ln lam + c))), vectorised.

    The limits are exact, not approximated by huge or tiny floats: f(0) = a, f(inf) = a + b.

    Args:
        lam: scalar or array-like of lam >= 0; float('inf') or the string "inf" for a free
            surface (strings are accepted element-wise, as in summary.json).
        a, b, c: the logistic parameters (paper, position law: 2.7, -1.7, 1.5).
    Returns:
        float for a scalar lam, else a float64 array of lam's shape.
    Raises:
        FitError: a lam that is negative, NaN or not a number, or non-finite a, b, c.
    """
    for name, v in (("a", a), ("b", b), ("c", c)):
        if not math.isfinite(float(v)):
            raise FitError(f"logistic_f: {name} must be finite (got {v!r})")
    if isinstance(lam, str) or np.ndim(lam) == 0:
        return float(a + b * logistic_s(np.array([parse_lam(lam)]), c)[0])
    # dtype=object keeps a mixed list such as [0.01, "inf"] element-wise (a plain asarray
    # would turn every element into a string).
    arr = lam if isinstance(lam, np.ndarray) else np.asarray(lam, dtype=object)
    if arr.dtype.kind in "biuf":
        # Numeric fast path (used inside the optimisers): same checks, vectorised.
        vals = arr.astype(np.float64)
        if np.any(np.isnan(vals) | (vals < 0)):
            raise FitError("logistic_f: lam must be >= 0 (got NaN or a negative value)")
    else:
        vals = np.array([parse_lam(v) for v in arr.astype(object).ravel()],
                        dtype=np.float64).reshape(arr.shape)
    return a + b * logistic_s(vals.ravel(), c).reshape(arr.shape)


def dlogistic(lam: np.ndarray, b: float, c: float) -> np.ndarray:
    """Jacobian columns d f / d(a, b, c); d/dc = b s (1 - s) is exactly 0 at both limits."""
    s = logistic_s(lam, c)
    return np.column_stack([np.ones_like(s), s, b * s * (1.0 - s)])


def c_grid(lam: np.ndarray) -> np.ndarray:
    """Grid of c over the data's ln lam range plus 4 e-folds each side (beyond that the
    logistic is flat over the data and c only shifts by a constant the fit can reach)."""
    logs = np.log(np.unique(lam[(lam > 0) & np.isfinite(lam)]))
    return np.linspace(-logs.max() - 4.0, -logs.min() + 4.0, 241)


def positive_f(lam: np.ndarray, keys: Sequence[Any], abc, what: str, law: str) -> np.ndarray:
    """f(lam) at the data's lam; FitError naming the first lam where it is not > 0."""
    f = logistic_f(np.asarray(lam, float), *abc)
    bad = [keys[i] for i in np.flatnonzero(~(f > 0))]
    if bad:
        raise FitError(f"{what}: {law} <= 0 at lam = {json_key(bad[0])}; "
                       f"the logistic gives no positive scale there")
    return f
