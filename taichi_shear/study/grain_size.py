"""How the laws depend on the grain size R/d: power laws in R/d with intervals.

R/d is physics (the grain size of another material), so every constant of the laws may move
with it. The study (``benchmarks/grain_size.py``) runs the laws' protocol at several R/d and
hands this module, per R/d, the run's ``summary.json`` and its ``fits.json``. Here:

* ``power_law``: W ~ A (R/d)^gamma by weighted least squares in logs (sigma_lnW = stderr / W),
  the covariance scaled by max(1, reduced chi^2) (Birge), Student-t intervals: the width
  exponent gamma of one series (fixed H/R and lam);
* ``pooled_power_law``: one exponent for every series at once, a prefactor per series (the
  test of a drift of gamma, over sliding windows and as a curvature, is ``grain_drift``);
* ``grain_factors``: every width series at once, ln W_{s, r} = p_s + q_r, the common factor
  exp(q_r) = W(R/d)/W(100) per R/d with its stderr (the series share it if the collapse holds,
  which its reduced chi^2 says);
* ``trend``: a constant q(R/d) against ln(R/d / 100): its slope with an interval and the
  chi^2 of "one value at every R/d" (does it move, within its intervals?);
* ``dependence``: the measured dependence as predict needs it, from the data written by
  ``dependence_table``: inside the measured R/d interpolated, beyond it extrapolated with the
  end window's exponent, its interval growing with that exponent's uncertainty, and flagged.

Nothing here imports taichi or matplotlib. No NaN is ever returned: too few points is a
``GrainSizeError``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
from scipy import stats

__all__ = ["GrainSizeError", "CONFIDENCE", "REFERENCE_R_OVER_D", "DIRECTED_POLYMER",
           "power_law", "grain_factors", "pooled_power_law", "trend", "dependence_table",
           "dependence", "load_dependence", "DATA_FILE"]

#: Two-sided level of every interval.
CONFIDENCE = 0.95
#: The grain size the shipped laws are fitted at (the paper's): factors are relative to it.
REFERENCE_R_OVER_D = 100.0
#: The directed polymer's width exponent in d/R: W ~ H^(2/3) d^(1/3), i.e. (R/d)^(-1/3).
DIRECTED_POLYMER = -1.0 / 3.0
#: The measured dependence, written by the study (dependence_table) and read by dependence():
#: shipped with predict, its user (taichi_shear/predict/grain.py).
DATA_FILE = Path(__file__).resolve().parents[1] / "predict" / "data" / "grain_size.json"


class GrainSizeError(ValueError):
    """A grain-size fit that cannot be done honestly (too few points, bad input)."""


def _t(confidence: float, dof: int) -> float:
    return float(stats.t.ppf(0.5 + confidence / 2.0, dof))


def _positive_series(x, y, sig, what: str):
    x, y, sig = (np.asarray(v, float) for v in (x, y, sig))
    if not (x.shape == y.shape == sig.shape and x.ndim == 1):
        raise GrainSizeError(f"{what}: R/d, values and stderrs must be 1-d of one length")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(sig))):
        raise GrainSizeError(f"{what}: non-finite input")
    if np.any(x <= 0) or np.any(y <= 0) or np.any(sig <= 0):
        raise GrainSizeError(f"{what}: R/d, values and stderrs must be > 0")
    return x, y, sig


def _wls(X, z, w):
    """Weighted least squares: (coef, Birge-scaled cov, reduced chi^2, dof)."""
    A = X * w[:, None]
    coef, *_ = np.linalg.lstsq(A, z * w, rcond=None)
    r = A @ coef - z * w
    dof = X.shape[0] - X.shape[1]
    red = float(np.sum(r ** 2) / dof) if dof > 0 else 1.0
    cov = np.linalg.inv(A.T @ A) * max(1.0, red)
    return coef, cov, red, dof


def power_law(R_over_d, W, stderr, *, confidence: float = CONFIDENCE,
              reference: float = REFERENCE_R_OVER_D) -> dict:
    """Fit W = W_ref (R/d / reference)^gamma by weighted least squares on ln W.

    Args:
        R_over_d, W, stderr: one series (> 0 each); sigma of ln W is stderr / W.
        confidence: two-sided level of the intervals.
        reference: the R/d at which the prefactor W_ref is given.
    Returns:
        {"gamma", "stderr", "interval", "W_ref", "W_ref_interval", "reduced_chi2",
        "n_points", "R_over_d": [min, max]}. With two points the line goes through both
        (no dof): its stderr is the propagated one (no Birge factor) and the interval uses
        the normal quantile.
    Raises:
        GrainSizeError: fewer than 2 distinct R/d, or bad input.
    """
    x, y, sig = _positive_series(R_over_d, W, stderr, "power law")
    if np.unique(x).size < 2:
        raise GrainSizeError("power law: needs at least 2 distinct R/d")
    u = np.log(x / reference)
    coef, cov, red, dof = _wls(np.column_stack([np.ones_like(u), u]), np.log(y), y / sig)
    q = _t(confidence, dof) if dof > 0 else float(stats.norm.ppf(0.5 + confidence / 2.0))
    se_g, se_0 = math.sqrt(cov[1, 1]), math.sqrt(cov[0, 0])
    return {"gamma": float(coef[1]), "stderr": se_g,
            "interval": [float(coef[1] - q * se_g), float(coef[1] + q * se_g)],
            "W_ref": float(math.exp(coef[0])),
            "W_ref_interval": [float(math.exp(coef[0] - q * se_0)),
                               float(math.exp(coef[0] + q * se_0))],
            "reduced_chi2": red, "n_points": int(x.size),
            "R_over_d": [float(x.min()), float(x.max())]}


def grain_factors(series: Sequence[dict], *, confidence: float = CONFIDENCE,
                  reference: float = REFERENCE_R_OVER_D) -> dict:
    """The common width factor per R/d: ln W_{s, r} = p_s + q_r, q_reference = 0.

    Args:
        series: dicts {"R_over_d": [...], "W": [...], "stderr": [...]} (one per H/R and lam);
            a series must hold the reference R/d, and every R/d must occur in at least one.
    Returns:
        {"R_over_d": [...], "factor": [exp q_r], "ln_factor", "ln_stderr", "interval"
        (of the factor), "reduced_chi2" (of the collapse: ~1 if every series scales alike),
        "n_points", "n_series"}.
    Raises:
        GrainSizeError: no series, a series without the reference R/d, or bad input.
    """
    if not series:
        raise GrainSizeError("grain factors: no series")
    rows, cols_r = [], set()
    for j, s in enumerate(series):
        x, y, sig = _positive_series(s["R_over_d"], s["W"], s["stderr"], f"series {j}")
        if not np.any(np.isclose(x, reference)):
            raise GrainSizeError(f"grain factors: series {j} has no point at R/d {reference:g}")
        for xi, yi, si in zip(x, y, sig):
            rows.append((j, float(xi), yi, si))
            cols_r.add(float(xi))
    rds = sorted(r for r in cols_r if not math.isclose(r, reference))
    n_s, n_r = len(series), len(rds)
    X = np.zeros((len(rows), n_s + n_r))
    z, w = np.empty(len(rows)), np.empty(len(rows))
    for i, (j, xi, yi, si) in enumerate(rows):
        X[i, j] = 1.0
        if not math.isclose(xi, reference):
            X[i, n_s + rds.index(xi)] = 1.0
        z[i], w[i] = math.log(yi), yi / si
    if X.shape[0] <= X.shape[1]:
        raise GrainSizeError("grain factors: no degree of freedom left")
    coef, cov, red, dof = _wls(X, z, w)
    q = _t(confidence, dof)
    all_rd = sorted(rds + [reference])
    ln_q, ln_se = [], []
    for r in all_rd:
        if math.isclose(r, reference):
            ln_q.append(0.0), ln_se.append(0.0)
        else:
            k = n_s + rds.index(r)
            ln_q.append(float(coef[k])), ln_se.append(float(math.sqrt(cov[k, k])))
    return {"R_over_d": all_rd, "factor": [math.exp(v) for v in ln_q], "ln_factor": ln_q,
            "ln_stderr": ln_se,
            "interval": [[math.exp(v - q * s), math.exp(v + q * s)] for v, s in zip(ln_q, ln_se)],
            "reduced_chi2": red, "n_points": len(rows), "n_series": n_s}


def pooled_power_law(series: Sequence[dict], *, window=None,
                     confidence: float = CONFIDENCE) -> dict:
    """One exponent for every series: ln W_{s, r} = p_s + gamma ln(R/d), p_s per series.

    Args:
        series: dicts {"R_over_d", "W", "stderr"} (one per H/R and lam).
        window: (low, high): only the points with low <= R/d <= high enter (None: all); a
            series left with fewer than 2 distinct R/d drops out (it says nothing of gamma).
        confidence: two-sided level of the interval.
    Returns:
        {"gamma", "stderr", "interval", "reduced_chi2", "n_points", "n_series",
        "R_over_d": [min, max]}.
    Raises:
        GrainSizeError: no series with 2 R/d in the window, no dof, or bad input.
    """
    pts = []
    for j, s in enumerate(series):
        x, y, sig = _positive_series(s["R_over_d"], s["W"], s["stderr"], f"series {j}")
        if window is not None:
            keep = (x >= window[0] * (1 - 1e-12)) & (x <= window[1] * (1 + 1e-12))
            x, y, sig = x[keep], y[keep], sig[keep]
        if np.unique(x).size >= 2:
            pts.append((x, y, sig))
    if not pts:
        raise GrainSizeError(f"pooled power law: no series has 2 R/d in {window}")
    n = sum(p[0].size for p in pts)
    X = np.zeros((n, len(pts) + 1))
    z, w, i0 = np.empty(n), np.empty(n), 0
    for j, (x, y, sig) in enumerate(pts):
        sl = slice(i0, i0 + x.size)
        X[sl, j] = 1.0
        X[sl, -1] = np.log(x / REFERENCE_R_OVER_D)
        z[sl], w[sl] = np.log(y), y / sig
        i0 += x.size
    if n <= X.shape[1]:
        raise GrainSizeError("pooled power law: no degree of freedom left")
    coef, cov, red, dof = _wls(X, z, w)
    q, se = _t(confidence, dof), math.sqrt(cov[-1, -1])
    allx = np.concatenate([p[0] for p in pts])
    return {"gamma": float(coef[-1]), "stderr": se,
            "interval": [float(coef[-1] - q * se), float(coef[-1] + q * se)],
            "reduced_chi2": red, "n_points": int(n), "n_series": len(pts),
            "R_over_d": [float(allx.min()), float(allx.max())]}


def trend(R_over_d, values, stderr, *, confidence: float = CONFIDENCE,
          reference: float = REFERENCE_R_OVER_D) -> dict:
    """Does a constant move with R/d, within its intervals?

    Two answers: the chi^2 of "one value at every R/d" (the weighted mean) against the
    stderrs, whose p-value decides ``moves`` (p < 1 - confidence: the values differ by more
    than their errors allow); and how fast it moves, the weighted line q = q_ref + s ln(R/d /
    reference) with the slope's interval (Birge-scaled, Student t with n - 2 dof).

    Returns:
        {"moves", "constant_chi2", "constant_p", "weighted_mean", "slope" (per e-fold of R/d;
        value, stderr, interval), "at_reference", "n_points"}.
    Raises:
        GrainSizeError: fewer than 3 distinct R/d or bad input (stderr must be > 0).
    """
    x = np.asarray(R_over_d, float)
    v = np.asarray(values, float)
    se = np.asarray(stderr, float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v)) and np.all(np.isfinite(se))):
        raise GrainSizeError("trend: non-finite input")
    if np.any(x <= 0) or np.any(se <= 0):
        raise GrainSizeError("trend: R/d and stderrs must be > 0")
    if np.unique(x).size < 3:
        raise GrainSizeError("trend: needs at least 3 distinct R/d")
    u = np.log(x / reference)
    coef, cov, red, dof = _wls(np.column_stack([np.ones_like(u), u]), v, 1.0 / se)
    q = _t(confidence, dof)
    s_se = math.sqrt(cov[1, 1])
    w = 1.0 / se ** 2
    mean = float(np.sum(w * v) / np.sum(w))
    chi2 = float(np.sum(((v - mean) / se) ** 2))
    p = float(stats.chi2.sf(chi2, x.size - 1))
    return {"moves": bool(p < 1.0 - confidence), "constant_chi2": chi2, "constant_p": p,
            "weighted_mean": mean,
            "slope": {"value": float(coef[1]), "stderr": s_se,
                      "interval": [float(coef[1] - q * s_se), float(coef[1] + q * s_se)]},
            "at_reference": float(coef[0]), "n_points": int(x.size)}


# --------------------------------------------------------------------------------------------
# The measured dependence, as predict uses it
# --------------------------------------------------------------------------------------------

def dependence_table(factors: dict, low_window: dict, high_window: dict, *,
                     position: Optional[tuple] = None, curvature: Optional[dict] = None,
                     extra=None) -> dict:
    """The data file's content: a factor per measured R/d and the end windows' exponents.

    Args:
        factors: ``grain_factors`` of the width: W(R/d)/W(reference) per R/d, ln stderr.
        low_window, high_window: ``pooled_power_law`` (or ``power_law``) fits over the
            lowest and highest R/d (their gamma and interval extrapolate below and above the
            measured range).
        position: optionally (factors, low_window, high_window) of 1 - R_H/R, the position
            law's scale f(lam) (H/R)^(5/2), in the same form.
        curvature: optionally the width's ``grain_drift.pooled_curvature``: an
            extrapolation's interval then also holds the quadratic's (a drift of the exponent
            as large as the data allow), not only the end window's straight line.
        extra: anything else to record (the transition's measured spread, provenance),
            copied as is.
    Returns:
        a JSON-ready dict read back by ``dependence``.
    """
    def record(fac, low, high):
        keys = ("gamma", "stderr", "interval", "R_over_d")
        return {"R_over_d": list(fac["R_over_d"]), "ln_factor": list(fac["ln_factor"]),
                "ln_stderr": list(fac["ln_stderr"]), "reduced_chi2": fac["reduced_chi2"],
                "below": {k: low[k] for k in keys}, "above": {k: high[k] for k in keys}}

    out = {"reference_R_over_d": REFERENCE_R_OVER_D, "confidence": CONFIDENCE,
           "width": record(factors, low_window, high_window)}
    if curvature is not None:
        out["width"]["curvature"] = {k: curvature[k] for k in ("covariance", "t_quantile")}
        out["width"]["curvature"].update(gamma=curvature["gamma"]["value"],
                                         delta=curvature["delta"]["value"])
    if position is not None:
        out["position"] = record(*position)
    if extra:
        out.update(extra)
    return out


def load_dependence(path=None) -> dict:
    """The measured dependence (``DATA_FILE`` unless ``path``)."""
    with open(path or DATA_FILE, "r", encoding="utf-8") as fh:
        return json.load(fh)


def _factor_at(rec: dict, R_over_d: float, z: float, what: str):
    """(ln factor, ln low, ln high of its interval, extrapolated, note) of one record."""
    u = np.log(np.asarray(rec["R_over_d"], float))
    lnf = np.asarray(rec["ln_factor"], float)
    lse = np.asarray(rec["ln_stderr"], float)
    ux = math.log(R_over_d)
    lo_rd, hi_rd = float(np.exp(u[0])), float(np.exp(u[-1]))
    if u[0] - 1e-12 <= ux <= u[-1] + 1e-12:
        val, half = float(np.interp(ux, u, lnf)), z * float(np.interp(ux, u, lse))
        return (val, val - half, val + half, False,
                f"{what}: R/d {R_over_d:g} is inside the measured range {lo_rd:g}-{hi_rd:g}, "
                f"interpolated between the measured grain sizes")
    end = "above" if ux > u[-1] else "below"
    k = -1 if end == "above" else 0
    win = rec[end]
    du = ux - u[k]
    g_half = 0.5 * (win["interval"][1] - win["interval"][0])
    val = float(lnf[k] + win["gamma"] * du)
    half = z * float(lse[k]) + g_half * abs(du)
    note = (f"{what}: R/d {R_over_d:g} is outside the measured range {lo_rd:g}-{hi_rd:g}, "
            f"extrapolated as (R/d)^{win['gamma']:.3f} [{win['interval'][0]:.3f}, "
            f"{win['interval'][1]:.3f}] (fitted over R/d {win['R_over_d'][0]:g}-"
            f"{win['R_over_d'][1]:g}); the interval grows with the exponent's uncertainty")
    lo, hi = val - half, val + half
    cur = rec.get("curvature")
    if cur is not None:
        # ln f = gamma u + delta u^2 about the reference; its interval joins the line's
        uq = ux - math.log(REFERENCE_R_OVER_D)
        g = np.array([uq, uq * uq])
        mid = float(cur["gamma"] * uq + cur["delta"] * uq * uq)
        hq = float(cur["t_quantile"]) * math.sqrt(float(g @ np.asarray(cur["covariance"]) @ g))
        lo, hi = min(lo, mid - hq), max(hi, mid + hq)
        note += ", and it holds a drift of the exponent as large as the measured R/d allow"
    return val, lo, hi, True, note


def dependence(R_over_d, table: Optional[dict] = None) -> dict:
    """How the zone at R/d differs from the zone at the reference R/d, as measured.

    Each measured dependence (the width W_H/R; the position's scale 1 - R_H/R where the table
    has it) is a factor on the reference R/d's value. Inside the measured range the ln of the
    factor, and its stderr, are interpolated linearly in ln(R/d) between the measured R/d;
    beyond it the end point is carried with the end window's exponent, ln f = ln f_end +
    gamma ln(R/d / R/d_end), and the interval's half-width grows by the exponent's half-width
    times |ln(R/d / R/d_end)|: an extrapolation is only as good as the exponent. Where the
    record holds the pooled curvature, the interval also holds the quadratic's, ln f = gamma u
    + delta u^2 with its own interval: a drift of the exponent as large as the data allow.

    Args:
        R_over_d: the grain size, a finite number > 0.
        table: the measured data (``load_dependence()`` by default).
    Returns:
        {"R_over_d", "reference_R_over_d", "confidence", "extrapolated" (bool),
        "measured_range" [min, max], "width_factor", "width_interval" [low, high],
        "position_factor", "position_interval" (None without a position record), "notes"
        (one line per factor: which rule gave it)} plus every extra record of the table
        under its own key.
    Raises:
        GrainSizeError: R_over_d not a finite number > 0.
    """
    if isinstance(R_over_d, bool) or not isinstance(R_over_d, (int, float)) or not (
            math.isfinite(R_over_d) and R_over_d > 0):
        raise GrainSizeError(f"R/d must be a finite number > 0 (got {R_over_d!r})")
    table = load_dependence() if table is None else table
    conf = float(table.get("confidence", CONFIDENCE))
    z = float(stats.norm.ppf(0.5 + conf / 2.0))
    out = {"R_over_d": float(R_over_d), "reference_R_over_d": table["reference_R_over_d"],
           "confidence": conf,
           "measured_range": [float(table["width"]["R_over_d"][0]),
                              float(table["width"]["R_over_d"][-1])],
           "extrapolated": False, "notes": []}
    for key, what in (("width", "the width W_H"), ("position", "the position's 1 - R_H/R")):
        if key not in table:
            out[f"{key}_factor"] = out[f"{key}_interval"] = None
            continue
        val, lo, hi, extra_, note = _factor_at(table[key], float(R_over_d), z, what)
        out[f"{key}_factor"] = math.exp(val)
        out[f"{key}_interval"] = [math.exp(lo), math.exp(hi)]
        out["extrapolated"] = out["extrapolated"] or extra_
        out["notes"].append(note)
    for key, value in table.items():
        if key not in ("width", "position", "reference_R_over_d", "confidence") \
                and key not in out:
            out[key] = value
    return out
