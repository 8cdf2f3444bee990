"""Does the width exponent drift with the grain size? Sliding windows and a curvature in ln(R/d).

The grain-size study (``taichi_shear.study.grain_size``) fits W_H/R ~ (R/d)^gamma; here, whether
gamma itself changes as the grains get finer (towards -1/3, the directed polymer's, or not):

* ``sliding_exponents``: the power law over consecutive windows of R/d (as the linear cell's
  beta was fitted over sliding ranges of H/d), and ``local_slopes`` between neighbours;
* ``curvature``: ln W quadratic in ln(R/d), whose local exponent gamma + 2 delta ln(R/d / 100)
  says whether gamma drifts; ``pooled_curvature``: the same for every series at once (one
  gamma, one delta, a prefactor per series), the sharpest test of a drift they share.

Same conventions as grain_size (Birge-scaled covariance, Student-t intervals, no NaN: too few
points is a GrainSizeError).
"""
from __future__ import annotations

import math
from typing import List, Sequence

import numpy as np

from .grain_size import (CONFIDENCE, DIRECTED_POLYMER, REFERENCE_R_OVER_D, GrainSizeError,
                         _positive_series, _t, _wls, power_law)

__all__ = ["sliding_exponents", "local_slopes", "curvature", "pooled_curvature"]


def sliding_exponents(R_over_d, W, stderr, *, span: int = 3,
                      confidence: float = CONFIDENCE) -> List[dict]:
    """``power_law`` over every window of ``span`` consecutive R/d (sorted), low to high.

    A constant exponent gives windows that agree within their intervals; a drift shows as
    windows that move one way.
    """
    x, y, sig = _positive_series(R_over_d, W, stderr, "sliding exponents")
    if span < 2:
        raise GrainSizeError("sliding exponents: span must be >= 2")
    order = np.argsort(x)
    x, y, sig = x[order], y[order], sig[order]
    return [power_law(x[i:i + span], y[i:i + span], sig[i:i + span], confidence=confidence)
            for i in range(0, x.size - span + 1)]


def local_slopes(R_over_d, W, stderr) -> List[dict]:
    """d ln W / d ln(R/d) between neighbouring R/d, with the stderr of each slope."""
    x, y, sig = _positive_series(R_over_d, W, stderr, "local slopes")
    order = np.argsort(x)
    x, y, rel = x[order], y[order], (sig / y)[order]
    out = []
    for i in range(x.size - 1):
        du = math.log(x[i + 1] / x[i])
        out.append({"R_over_d": [float(x[i]), float(x[i + 1])],
                    "slope": float(math.log(y[i + 1] / y[i]) / du),
                    "stderr": float(math.hypot(rel[i], rel[i + 1]) / du)})
    return out


def curvature(R_over_d, W, stderr, *, confidence: float = CONFIDENCE,
              reference: float = REFERENCE_R_OVER_D, target: float = DIRECTED_POLYMER) -> dict:
    """ln W = c0 + gamma u + delta u^2, u = ln(R/d / reference): does the exponent drift?

    The local exponent is gamma + 2 delta u: with gamma below the target (-1/3) a delta > 0
    moves it towards the target as R/d grows, a delta < 0 away from it.

    Returns:
        {"gamma", "delta" (each value, stderr, interval), "local_exponent_at_max" (at the
        largest R/d, value and interval), "target", "target_in_local_interval",
        "drift_significant" (the delta interval excludes 0), "reduced_chi2", "n_points"}.
    Raises:
        GrainSizeError: fewer than 4 distinct R/d (a quadratic needs a dof), or bad input.
    """
    x, y, sig = _positive_series(R_over_d, W, stderr, "curvature")
    if np.unique(x).size < 4:
        raise GrainSizeError("curvature: needs at least 4 distinct R/d")
    u = np.log(x / reference)
    coef, cov, red, dof = _wls(np.column_stack([np.ones_like(u), u, u ** 2]), np.log(y),
                               y / sig)
    q = _t(confidence, dof)

    def est(v, var):
        se = math.sqrt(var)
        return {"value": float(v), "stderr": se, "interval": [float(v - q * se),
                                                               float(v + q * se)]}

    um = float(u.max())
    g = np.array([0.0, 1.0, 2.0 * um])
    local = est(coef @ g, g @ cov @ g)
    delta = est(coef[2], cov[2, 2])
    return {"gamma": est(coef[1], cov[1, 1]), "delta": delta,
            "local_exponent_at_max": dict(local, R_over_d=float(x.max())),
            "target": target,
            "target_in_local_interval": bool(local["interval"][0] <= target
                                             <= local["interval"][1]),
            "drift_significant": bool(not (delta["interval"][0] <= 0.0
                                           <= delta["interval"][1])),
            "reduced_chi2": red, "n_points": int(x.size)}


def pooled_curvature(series: Sequence[dict], *, confidence: float = CONFIDENCE,
                     target: float = DIRECTED_POLYMER) -> dict:
    """``curvature`` for every series at once: ln W_{s, r} = p_s + gamma u + delta u^2.

    One gamma and one delta (u = ln(R/d / 100)) with a prefactor per series: the sharpest
    test of a drift of the exponent that the series share.

    Returns:
        as ``curvature``, plus "n_series".
    Raises:
        GrainSizeError: fewer than 4 distinct R/d over all series, no dof, or bad input.
    """
    pts = [(_positive_series(s["R_over_d"], s["W"], s["stderr"], f"series {j}"))
           for j, s in enumerate(series)]
    pts = [p for p in pts if np.unique(p[0]).size >= 2]
    allx = np.concatenate([p[0] for p in pts]) if pts else np.array([])
    if np.unique(allx).size < 4:
        raise GrainSizeError("pooled curvature: needs at least 4 distinct R/d")
    n = allx.size
    X = np.zeros((n, len(pts) + 2))
    z, w, i0 = np.empty(n), np.empty(n), 0
    for j, (x, y, sig) in enumerate(pts):
        sl = slice(i0, i0 + x.size)
        u = np.log(x / REFERENCE_R_OVER_D)
        X[sl, j], X[sl, -2], X[sl, -1] = 1.0, u, u ** 2
        z[sl], w[sl] = np.log(y), y / sig
        i0 += x.size
    if n <= X.shape[1]:
        raise GrainSizeError("pooled curvature: no degree of freedom left")
    coef, cov, red, dof = _wls(X, z, w)
    q = _t(confidence, dof)

    def est(v, var):
        se = math.sqrt(var)
        return {"value": float(v), "stderr": se, "interval": [float(v - q * se),
                                                               float(v + q * se)]}

    um = float(np.log(allx.max() / REFERENCE_R_OVER_D))
    g = np.zeros(X.shape[1])
    g[-2], g[-1] = 1.0, 2.0 * um
    local = est(coef @ g, g @ cov @ g)
    delta = est(coef[-1], cov[-1, -1])
    return {"gamma": est(coef[-2], cov[-2, -2]), "delta": delta,
            "local_exponent_at_max": dict(local, R_over_d=float(allx.max())),
            "target": target,
            "target_in_local_interval": bool(local["interval"][0] <= target
                                             <= local["interval"][1]),
            "drift_significant": bool(not (delta["interval"][0] <= 0.0
                                           <= delta["interval"][1])),
            "covariance": [[float(cov[-2, -2]), float(cov[-2, -1])],
                           [float(cov[-1, -2]), float(cov[-1, -1])]],
            "t_quantile": q, "reduced_chi2": red, "n_points": int(n), "n_series": len(pts)}
