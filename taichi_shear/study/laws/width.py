"""Law 2, the width of the shear zone at the top: W_H/R = f_W(lam) (H/R)^beta.

As the paper writes it (eq. WHR and the text after it):

* f_W(lam) = a_W + b_W / (1 + exp(-(ln lam + c_W))) is a logistic of the same form as the
  position law's f, but its own: the paper's collapse uses "a free fit to the logistic
  function". a_W, b_W, c_W and beta are fitted together (f_W absorbs the proportionality
  constant of "W_H/R proportional to f (H/R)^beta"). So this fit does not need the position fit.
* The fit is in log space, ln W = ln f_W(lam) + beta ln H, with sigma_lnW = sigma_W / W
  (sigma_W = stderr floored at STDERR_FLOOR): the law is a power law whose points span a
  decade in W, and a relative error weighs them alike.
* The paper sees "growing deviations from the scaling behavior as the filling height
  approaches the transition threshold to the closed shear zones". A point therefore enters only
  when its case is open (fraction_open >= MIN_OPEN_FRACTION, or null) and H/R <= kappa H_star(lam),
  kappa = WIDTH_EXCLUSION = 0.8 by default. H_star(lam) is the height where the open fraction is
  1/2: from ``summary["transitions"]`` where it has that lam (field H_star.value), else
  interpolated linearly between the first pair of grid heights of that lam whose fraction_open
  goes from >= 1/2 to < 1/2; a lam that never drops below 1/2 gets no height cut. How much beta
  depends on kappa is reported (extra["kappa_sensitivity"], kappa = 0.7, 0.8, 0.9, 1.0).
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

import numpy as np

from .least_squares import (CONFIDENCE, check_confidence, finish_fit, lsq, need_points,
                            raw_covariance, t_quantile)
from .logistic import c_grid, dlogistic, logistic_f, logistic_s, positive_f
from .result import FitError, FitResult
from .summary import (MIN_OPEN_FRACTION, STDERR_FLOOR, Points, as_case_list, case_h_lam,
                      collect_points, fraction_open, lam_list, read_transitions)

__all__ = ["WIDTH_EXCLUSION", "SENSITIVITY_KAPPAS", "fit_width"]

#: kappa of the exclusion rule: a point enters only if H/R <= kappa H_star(lam).
WIDTH_EXCLUSION = 0.8
#: kappa values of the sensitivity table of beta.
SENSITIVITY_KAPPAS = (0.7, 0.8, 0.9, 1.0)
# Open fraction that defines H_star.
_HALF = 0.5
# Number of distinct local minima of the start grid in c that are refined.
_N_STARTS = 3


def _check_lams(points: Points, what: str, law: str):
    """The logistic's b and c need >= 3 distinct lam, at least one finite and > 0."""
    groups = points.groups()
    finite_pos = (points.lam > 0) & np.isfinite(points.lam)
    if len(groups) < 3 or not finite_pos.any():
        raise FitError(f"{what}: usable cases only at lam = {lam_list(points)}; b and c of "
                       f"{law} are not identifiable (need >= 3 distinct lam, at least one "
                       f"finite and > 0)")


def _grid_h_star(pairs) -> Optional[float]:
    """H where fraction_open crosses 1/2 downwards: linear in H between the first pair of
    consecutive heights (sorted) going from >= 1/2 to < 1/2; None if there is none."""
    pairs = sorted(pairs)
    for (h0, f0), (h1, f1) in zip(pairs, pairs[1:]):
        if f0 >= _HALF > f1:
            return h0 + (f0 - _HALF) / (f0 - f1) * (h1 - h0)
    return None


def _h_stars(case_list, tmap) -> Dict[float, Tuple[Optional[float], str]]:
    """lam -> (H_star or None, "transitions" | "grid") for every lam of the cases."""
    pairs: Dict[float, list] = {}
    for i, case in enumerate(case_list):
        h, lv = case_h_lam(case, i)
        fo = fraction_open(case, i)
        pairs.setdefault(lv, [])
        if math.isfinite(fo):
            pairs[lv].append((h, fo))
    out = {}
    for lv, pr in pairs.items():
        entry = tmap.get(lv)
        if entry is not None and entry["H_star"] is not None:
            out[lv] = (float(entry["H_star"]), "transitions")
        else:
            out[lv] = (_grid_h_star(pr), "grid")
    return out


def _loglog(H, W, sig):
    """Weighted ln W = ln A + beta ln H; returns (coef, cov, red_chi2, dof)."""
    X = np.column_stack([np.ones_like(H), np.log(H)])
    wl = W / sig                       # 1 / sigma_lnW, sigma_lnW = sigma_W / W
    A = X * wl[:, None]
    coef, *_ = np.linalg.lstsq(A, np.log(W) * wl, rcond=None)
    r = A @ coef - np.log(W) * wl
    dof = H.size - 2
    red = float(np.sum(r**2) / dof) if dof > 0 else 0.0
    cov = np.linalg.inv(A.T @ A) * max(1.0, red)
    return coef, cov, red, dof


def _starts(pts: Points, lnH, lnW, w):
    """Start vectors (a_W, b_W, c_W, beta): per-lam prefactors A_g with one common beta (a
    linear weighted fit), then the logistic fitted to the A_g (relative residuals, linear in
    a_W, b_W on a grid of c_W); the lowest few local minima of that grid are the starts."""
    groups = pts.groups()
    X = np.zeros((pts.n, len(groups) + 1))
    lam_g = np.empty(len(groups))
    for g, (_, idx) in enumerate(groups):
        X[idx, g] = 1.0
        lam_g[g] = pts.lam[idx[0]]
    X[:, -1] = lnH
    coef, *_ = np.linalg.lstsq(X * w[:, None], lnW * w, rcond=None)
    A_g, beta0 = np.exp(coef[:-1]), float(coef[-1])
    grid = c_grid(pts.lam)
    costs, abs_ = [], []
    for c in grid:
        M = np.column_stack([np.ones_like(A_g), logistic_s(lam_g, c)]) / A_g[:, None]
        ab, *_ = np.linalg.lstsq(M, np.ones_like(A_g), rcond=None)
        costs.append(float(np.sum((M @ ab - 1.0) ** 2)))
        abs_.append(ab)
    costs = np.array(costs)
    local = [i for i in range(grid.size)
             if costs[i] <= costs[max(i - 1, 0)] and costs[i] <= costs[min(i + 1, grid.size - 1)]]
    local = sorted(local, key=lambda i: costs[i])[:_N_STARTS] or [int(np.argmin(costs))]
    return [np.array([abs_[i][0], abs_[i][1], grid[i], beta0]) for i in local]


def _fit_core(pts: Points, confidence: float, what: str):
    """Fit (a_W, b_W, c_W, beta) to the given points; returns (out, f_W, model)."""
    need_points(pts.n, 4, what)
    if np.any(pts.y <= 0):
        raise FitError(f"{what}: W_H/R must be > 0 (got {pts.y.min()!r})")
    if np.unique(pts.H).size < 2:
        raise FitError(f"{what}: all points at one H/R = {pts.H[0]!r}; beta is not identifiable")
    _check_lams(pts, what, "f_W(lam)")
    lnH, lnW, w = np.log(pts.H), np.log(pts.y), pts.y / pts.sig

    def f_of(p):
        # f_W <= 0 has no logarithm: a huge finite residual makes the optimiser reject the step.
        return np.maximum(logistic_f(pts.lam, p[0], p[1], p[2]), 1e-300)

    def resid(p):
        return (lnW - np.log(f_of(p)) - p[3] * lnH) * w

    def jac(p):
        D = dlogistic(pts.lam, p[1], p[2]) / f_of(p)[:, None]
        return -np.column_stack([D, lnH]) * w[:, None]

    best = None
    for x0 in _starts(pts, lnH, lnW, w):
        r = lsq(resid, x0, jac=jac)
        if r.success and np.all(np.isfinite(r.x)) and (best is None or r.cost < best.cost):
            best = r
    if best is None:
        raise FitError(f"{what}: the optimiser did not converge from any start")
    names = ["a_W", "b_W", "c_W", "beta"]
    f = positive_f(pts.lam, pts.keys, best.x[:3], what, "f_W(lam)")
    try:
        cov = raw_covariance(best.jac, names, what)
    except FitError as exc:
        raise FitError(f"{exc}; f_W(lam) is nearly flat over the data's lam = {lam_list(pts)} "
                       f"(c_W = {best.x[2]:.3g}), so a_W, b_W, c_W cannot be separated") from None
    model = f * pts.H ** best.x[3]
    out = finish_fit("width", names, best.x, cov, best.fun, model - pts.y, confidence=confidence)
    return out, f, model


def fit_width(cases, *, transitions=None, exclusion: Optional[float] = WIDTH_EXCLUSION,
              floor: float = STDERR_FLOOR, min_open_fraction: float = MIN_OPEN_FRACTION,
              confidence: float = CONFIDENCE) -> FitResult:
    """Fit W_H/R = f_W(lam) (H/R)^beta, f_W a free logistic: parameters a_W, b_W, c_W, beta.

    Weighted least squares on ln W_H/R (see the module docstring), started from per-lam
    prefactors with a common beta and the logistic fitted to them (several starts, the lowest
    cost wins). Only open points with H/R <= exclusion * H_star(lam) enter.

    Args:
        cases: the list of cases of summary.json, or the summary dict itself (its
            "transitions", if any, then give H_star).
        transitions: the "transitions" record of summary.json (overrides the summary's).
        exclusion: kappa of the rule H/R <= kappa H_star(lam); None: no height cut.
        floor: smallest stderr of W_H/R used as weight (units of R).
        min_open_fraction: fraction of open bands above which a case counts as open.
        confidence: two-sided level of the intervals.
    Returns:
        FitResult with params a_W, b_W, c_W, beta; extra holds the exclusion rule, kappa,
        H_star per lam and its source, the points left out per lam, the kappa-sensitivity of
        beta, beta_per_lambda (free log-log line per lam over the kept points) and f_W per lam.
    Raises:
        FitError: fewer than 5 kept points; all at one H/R; fewer than 3 distinct lam or none
            finite and > 0; a W_H <= 0; f_W(lam) <= 0 at a data lam; non-finite or malformed
            input; exclusion not None and not a finite number > 0.
    """
    what = "width fit"
    check_confidence(confidence)
    _check_exclusion(exclusion, what)
    tmap = read_transitions(transitions if transitions is not None else
                            (cases if isinstance(cases, dict) else None))
    case_list = as_case_list(cases)
    allpts = collect_points(case_list, "W_H_over_R", open_only=False, min_open_fraction=0.0,
                            floor=floor)
    hstar = _h_stars(case_list, tmap)
    is_open = ~(allpts.fo < min_open_fraction)      # null fraction_open (NaN): open
    keep = _kept(allpts, hstar, is_open, exclusion)
    pts = allpts.subset(keep)
    out, f, model = _fit_core(pts, confidence, what)
    beta = out["params"]["beta"]
    sensitivity = _kappa_sensitivity(allpts, hstar, is_open, confidence, what)
    h_star, left_out = _h_star_report(allpts, hstar, is_open, keep)
    f_per, per = _per_lambda(pts, f, confidence)
    collapse = np.log(pts.y / f) - beta * np.log(pts.H)
    rule = _exclusion_rule(min_open_fraction, exclusion)
    return FitResult(
        law="width", params=out["params"], intervals=out["intervals"], confidence=confidence,
        reduced_chi2=out["reduced_chi2"], rms_residual=out["rms_residual"],
        collapse_rms=float(np.sqrt(np.mean(collapse**2))), n_points=out["n_points"],
        dof=out["dof"], stderr=out["stderr"], param_names=["a_W", "b_W", "c_W", "beta"],
        covariance=out["cov"], method=_method(floor, rule, out["dof"]),
        extra={"exclusion_rule": rule, "kappa": exclusion, "H_star": h_star,
               "left_out": left_out, "kappa_sensitivity": sensitivity,
               "beta_per_lambda": per, "f_W_per_lambda": f_per})


def _check_exclusion(exclusion, what: str):
    """The exclusion kappa must be None or a finite number > 0 (FitError otherwise)."""
    if exclusion is not None and (isinstance(exclusion, bool) or not (
            isinstance(exclusion, (int, float)) and math.isfinite(exclusion) and exclusion > 0)):
        raise FitError(f"{what}: exclusion must be None or a finite number > 0 "
                       f"(got {exclusion!r})")


def _kept(allpts: Points, hstar, is_open, kappa):
    """The points that enter at this kappa: open and H/R <= kappa H_star(lam)."""
    cut = np.array([math.inf if kappa is None or hstar[lv][0] is None
                    else kappa * hstar[lv][0] for lv in allpts.lam])
    # relative 1e-12: a point exactly at kappa H_star is kept despite rounding
    return is_open & (allpts.H <= cut * (1.0 + 1e-12))


def _kappa_sensitivity(allpts: Points, hstar, is_open, confidence: float, what: str):
    """How much beta depends on kappa: the fit repeated at each of SENSITIVITY_KAPPAS."""
    sensitivity = []
    for kappa in SENSITIVITY_KAPPAS:
        try:
            o = _fit_core(allpts.subset(_kept(allpts, hstar, is_open, kappa)), confidence,
                          what)[0]
            sensitivity.append({"kappa": kappa, "beta": o["params"]["beta"],
                                "interval": o["intervals"]["beta"], "n_points": o["n_points"]})
        except FitError as exc:
            sensitivity.append({"kappa": kappa, "error": str(exc)})
    return sensitivity


def _h_star_report(allpts: Points, hstar, is_open, keep):
    """Per lam: H_star with its source, and the points left out (not open, above the cut)."""
    h_star, left_out = {}, {}
    for key, idx in allpts.groups():
        lv = allpts.lam[idx[0]]
        value, source = hstar[lv]
        h_star[key] = {"value": value, "source": source}
        if value is None:
            h_star[key]["note"] = "open fraction never drops below 1/2: no height cut"
        left_out[key] = {"not_open": sorted(float(h) for h in allpts.H[idx][~is_open[idx]]),
                         "above_cutoff": sorted(float(h) for h in
                                                allpts.H[idx][is_open[idx] & ~keep[idx]])}
    return h_star, left_out


def _per_lambda(pts: Points, f, confidence: float):
    """Per lam of the kept points: f_W, and a free log-log line (beta_per_lambda)."""
    f_per, per = {}, {}
    for key, idx in pts.groups():
        f_per[key] = float(f[idx[0]])
        if idx.size < 3 or np.unique(pts.H[idx]).size < 2:
            continue
        coef, c2, red, dof = _loglog(pts.H[idx], pts.y[idx], pts.sig[idx])
        q, se = t_quantile(confidence, dof), math.sqrt(c2[1, 1])
        per[key] = {"beta": float(coef[1]), "interval": [float(coef[1] - q * se),
                                                         float(coef[1] + q * se)],
                    "stderr": float(se), "reduced_chi2": float(red), "n_points": int(idx.size)}
    return f_per, per


def _exclusion_rule(min_open_fraction: float, exclusion) -> str:
    """The point rule in words, as written into the result (extra and method)."""
    return (f"a point enters if its case is open (fraction_open >= {min_open_fraction:g} or "
            f"null) and H/R <= kappa H_star(lam), kappa = "
            f"{'none (no height cut)' if exclusion is None else f'{exclusion:g}'}; H_star is "
            f"where the open fraction is 1/2: from summary['transitions'] (H_star.value) "
            f"where it has the lam, else linear in H between the first pair of grid heights "
            f"whose fraction_open goes from >= 1/2 to < 1/2; a lam that never drops below 1/2 "
            f"has no height cut")


def _method(floor: float, rule: str, dof: int) -> str:
    """The result's method paragraph."""
    return (f"weighted least squares on ln W_H/R (sigma_lnW = max(stderr, {floor:g}) / W), "
            f"f_W(lam) = a_W + b_W/(1 + exp(-(ln lam + c_W))) fitted with beta (not the "
            f"position law's f); starts: per-lam prefactors with a common beta, then the "
            f"logistic fitted to them ({_N_STARTS} best local minima of a c_W grid), "
            f"lowest cost wins; points: {rule}; intervals: covariance x max(1, reduced "
            f"chi2), Student t with {dof} dof; beta_per_lambda: weighted log-log "
            f"line per lam over the kept points")
