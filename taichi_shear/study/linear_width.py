"""The linear cell's width law W_H/d = A (H/d)^beta, fitted per lam.

    from taichi_shear.study.linear_width import fit_power_law, fit_summary
    fit_power_law(H_over_d, W_H_over_d, stderr)   # one lam's points
    fit_summary(summary)                          # every lam of a linear run's summary.json

The fit is weighted least squares on ln W against ln H. The weights are the jackknife errors
carried into logs, sigma(ln W) = stderr / W. beta's 95 % interval is Student t with n - 2
degrees of freedom, its error scaled up by sqrt(chi2/dof) when that exceeds 1: the scatter
about a single power law (the local slope drifts with H, benchmarks/linear_width.md) is then
counted in the interval, not hidden by small per-point errors. benchmarks/linear_width.py and
the `linear_law` render both fit with this function, so their numbers are the same.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["MIN_HEIGHTS", "DPRM", "fit_power_law", "law_points", "fit_summary"]

#: Distinct heights a lam needs: two parameters, and at least one degree of freedom for chi2.
MIN_HEIGHTS = 3
#: The directed polymer's wandering exponent, the reference slope of the figure.
DPRM = 2.0 / 3.0


def fit_power_law(H_over_d, W_H_over_d, stderr) -> dict:
    """W_H/d = A (H/d)^beta by weighted least squares in logs.

    Args:
        H_over_d, W_H_over_d, stderr: one value per point (same length, every value finite
            and > 0: a log needs a positive W, a weight a positive error).
    Returns:
        {"beta", "stderr" (of beta, scaled), "interval95": [lo, hi], "A", "chi2_per_dof",
        "points", "H_over_d_range": [min, max]}.
    Raises:
        ValueError: fewer than MIN_HEIGHTS points, fewer than 2 distinct heights (no slope),
            arrays of different lengths, or a value that is not finite and > 0 (named).
    """
    from scipy import stats

    H, W, s = (np.asarray(v, dtype=float).ravel() for v in (H_over_d, W_H_over_d, stderr))
    if not H.size == W.size == s.size:
        raise ValueError(f"H_over_d, W_H_over_d and stderr must have the same length "
                         f"(got {H.size}, {W.size}, {s.size})")
    for name, v in (("H_over_d", H), ("W_H_over_d", W), ("stderr", s)):
        bad = ~(np.isfinite(v) & (v > 0))
        if bad.any():
            raise ValueError(f"{name} must be finite and > 0 at every point "
                             f"(got {v[bad][0]!r} at point {int(np.flatnonzero(bad)[0])})")
    if H.size < MIN_HEIGHTS:
        raise ValueError(f"the power-law fit needs at least {MIN_HEIGHTS} points "
                         f"(got {H.size})")
    if np.unique(H).size < 2:
        raise ValueError("the power-law fit needs at least 2 distinct heights H_over_d "
                         f"(got only H/d = {H[0]:g})")
    x, y, sig = np.log(H), np.log(W), s / W
    X = np.stack([np.ones_like(x), x], axis=1)
    w = 1.0 / sig ** 2
    cov = np.linalg.inv(X.T @ (X * w[:, None]))
    coef = cov @ (X.T @ (w * y))
    chi2 = float(np.sum(w * (y - X @ coef) ** 2))
    dof = len(x) - 2
    scale = max(1.0, chi2 / dof)
    se = math.sqrt(cov[1, 1] * scale)
    q = float(stats.t.ppf(0.975, dof))
    beta = float(coef[1])
    return {"beta": beta, "stderr": se, "interval95": [beta - q * se, beta + q * se],
            "A": float(math.exp(coef[0])), "chi2_per_dof": chi2 / dof, "points": len(x),
            "H_over_d_range": [float(H.min()), float(H.max())]}


def _lam_key(lam) -> str:
    """A lam as summary.json writes it ("inf" or a number) -> the key of the fits' dict."""
    if isinstance(lam, str):
        return "inf" if lam.strip().lower() in ("inf", "+inf", "infinity") else str(float(lam))
    return "inf" if math.isinf(float(lam)) else str(float(lam))


def _height(entry) -> int:
    """A linear case's H/d: the summary's H_over_d, else H/R times R/d (what the lattice
    rounds to, so a scenario's stand-ins count heights as the run will)."""
    if entry.get("H_over_d") is not None:
        return int(entry["H_over_d"])
    return int(round(float(entry["H_over_R"]) * int(entry["R_over_d"])))


def law_points(summary: dict) -> dict:
    """{lam key: {"heights": sorted distinct H/d of its linear cases, "points": [(H/d, W_H/d,
    stderr)] of those with a positive W_H and stderr}}, lams in increasing order (inf last).

    Cases of another geometry are not the linear cell's law and are left out."""
    out = {}
    for e in summary.get("cases", []):
        if e.get("geometry") != "linear":
            continue
        d = out.setdefault(_lam_key(e["lam"]), {"heights": set(), "points": []})
        H = _height(e)
        d["heights"].add(H)
        W = e.get("W_H_over_d")
        if isinstance(W, dict) and W.get("value") and W.get("stderr") \
                and W["value"] > 0 and W["stderr"] > 0:
            d["points"].append((float(H), float(W["value"]), float(W["stderr"])))
    order = sorted(out, key=lambda k: math.inf if k == "inf" else float(k))
    return {k: {"heights": sorted(out[k]["heights"]), "points": sorted(out[k]["points"])}
            for k in order}


def fit_summary(summary: dict) -> dict:
    """{lam key: fit_power_law of that lam's points} for every lam of a linear run.

    Raises:
        ValueError: a lam whose usable points cannot be fitted (fit_power_law's reason, with
            the lam named).
    """
    fits = {}
    for lam, d in law_points(summary).items():
        try:
            cols = tuple(zip(*d["points"])) or ((), (), ())
            fits[lam] = fit_power_law(*cols)
        except ValueError as err:
            raise ValueError(f"lam {lam}: {err}") from None
    return fits
