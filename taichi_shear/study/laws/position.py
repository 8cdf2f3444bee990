"""Law 1, the shear band's position at the top: 1 - R_H/R = f(lam) (H/R)^(5/2).

f(lam) = a + b / (1 + exp(-(ln lam + c))) is the paper's logistic in ln lam (paper: a ~ 2.7,
b ~ -1.7, c ~ 1.5); at a free surface (lam = inf) f = a + b ~ 1 is the Fenistein-van Hecke law.
This f is also the scale of the axial law's H~ (``taichi_shear.laws.axial``), which is why the
position fit keeps its covariance: the axial fit propagates it.
"""
from __future__ import annotations

import math

import numpy as np

from .least_squares import (CONFIDENCE, check_confidence, finish_fit, lsq, need_points,
                            raw_covariance)
from .logistic import c_grid, dlogistic, logistic_f, logistic_s, positive_f
from .result import FitError, FitResult, json_key
from .summary import MIN_OPEN_FRACTION, STDERR_FLOOR, Points, collect_points, lam_list

__all__ = ["fit_position"]


def fit_position(cases, *, floor: float = STDERR_FLOOR,
                 min_open_fraction: float = MIN_OPEN_FRACTION,
                 confidence: float = CONFIDENCE) -> FitResult:
    """Fit 1 - R_H/R = f(lam) (H/R)^(5/2) with the logistic f: parameters a, b, c.

    Only open cases (fraction_open >= min_open_fraction, or fraction_open null) whose R_H is
    not null enter. The model is linear in (a, b) for fixed c, so c is first located on a grid
    (solving a, b exactly at every grid point) and then all three are refined together: this
    avoids the local minima a blind start in c can fall into.

    Args:
        cases: the list of cases of summary.json, or the summary dict itself.
        floor: smallest stderr used as weight (units of R).
        min_open_fraction: fraction of open bands above which a case counts as open.
        confidence: two-sided level of the intervals.
    Returns:
        FitResult with params a, b, c; extra["f_per_lambda"] (fitted f at each lam) and
        extra["f_free_per_lambda"] (f fitted independently at each lam, value and stderr).
    Raises:
        FitError: fewer than 4 points; all cases at one lam (b and c not identifiable); fewer
            than 3 distinct lam or no finite lam > 0 (c not identifiable); non-finite input;
            f(lam) <= 0 at a data lam.
    """
    what = "position fit"
    check_confidence(confidence)
    pts = collect_points(cases, "R_H_over_R", open_only=True,
                         min_open_fraction=min_open_fraction, floor=floor)
    groups = _identifiable_groups(pts, what)
    x = pts.H ** 2.5
    y = 1.0 - pts.y
    w = 1.0 / pts.sig
    names = ["a", "b", "c"]
    res, cov = _refine(pts, x, y, w, _grid_start(pts, x, y, w), names, what)
    f = positive_f(pts.lam, pts.keys, res.x, what, "f(lam)")
    out = finish_fit("position", names, res.x, cov, res.fun, f * x - y, confidence=confidence)
    f_per, f_free = _per_lambda_f(groups, f, x, y, w)
    return FitResult(
        law="position", params=out["params"], intervals=out["intervals"],
        confidence=confidence, reduced_chi2=out["reduced_chi2"],
        rms_residual=out["rms_residual"],
        collapse_rms=float(np.sqrt(np.mean((y / f - x) ** 2))),
        n_points=out["n_points"], dof=out["dof"], stderr=out["stderr"], param_names=names,
        covariance=out["cov"],
        method=(f"weighted least squares on 1 - R_H/R (sigma = max(stderr, {floor:g})), "
                f"c located on a grid then (a, b, c) refined; intervals: covariance x "
                f"max(1, reduced chi2), Student t with {out['dof']} dof"),
        extra={"f_per_lambda": f_per, "f_free_per_lambda": f_free})


def _identifiable_groups(pts: Points, what: str):
    """Before fitting: enough points at >= 3 distinct lam, one finite > 0 (else FitError)."""
    need_points(pts.n, 3, what)
    groups = pts.groups()
    if len(groups) == 1:
        raise FitError(f"{what}: all {pts.n} open cases are at one lam = "
                       f"{json_key(groups[0][0])}; b and c of f(lam) are not identifiable "
                       f"(need cases at >= 3 distinct lam)")
    finite_pos = np.unique(pts.lam[(pts.lam > 0) & np.isfinite(pts.lam)])
    if len(groups) < 3 or finite_pos.size == 0:
        raise FitError(f"{what}: open cases only at lam = {lam_list(pts)}; c of f(lam) is not "
                       f"identifiable (need >= 3 distinct lam, at least one finite and > 0)")
    return groups


def _grid_start(pts: Points, x, y, w):
    """The start: c on a grid with (a, b) solved exactly (linear) at each; the cheapest wins."""
    best = None
    for c in c_grid(pts.lam):
        A = np.column_stack([x, logistic_s(pts.lam, c) * x]) * w[:, None]
        ab, *_ = np.linalg.lstsq(A, y * w, rcond=None)
        cost = float(np.sum((A @ ab - y * w) ** 2))
        if best is None or cost < best[0]:
            best = (cost, np.array([ab[0], ab[1], c]))
    return best[1]


def _refine(pts: Points, x, y, w, start, names, what):
    """Then (a, b, c) refined together from the grid start: the optimum and its covariance."""
    def resid(p):
        return (logistic_f(pts.lam, *p) * x - y) * w

    def jac(p):
        return dlogistic(pts.lam, p[1], p[2]) * (x * w)[:, None]

    res = lsq(resid, start, jac=jac)
    if not res.success or not np.all(np.isfinite(res.x)):
        raise FitError(f"{what}: the optimiser did not converge ({res.message})")
    try:
        cov = raw_covariance(res.jac, names, what)
    except FitError as exc:
        # The usual cause: every data lam sits on one plateau of the logistic.
        raise FitError(f"{exc}; f(lam) is nearly flat over the data's lam = {lam_list(pts)} "
                       f"(c = {res.x[2]:.3g}), so a, b, c cannot be separated") from None
    return res, cov


def _per_lambda_f(groups, f, x, y, w):
    """The report per lam: the fitted f, and f fitted freely to that lam's points alone."""
    f_per, f_free = {}, {}
    for key, idx in groups:
        f_per[key] = float(f[idx[0]])
        # Free per-lam f: weighted LS slope of y on x through the origin (the paper's inset).
        sxx = float(np.sum((x[idx] * w[idx]) ** 2))
        fv = float(np.sum(x[idx] * y[idx] * w[idx] ** 2) / sxx)
        f_free[key] = {"value": fv, "stderr": float(1.0 / math.sqrt(sxx)),
                       "n_points": int(idx.size)}
    return f_per, f_free
