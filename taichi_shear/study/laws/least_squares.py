"""Least-squares machinery shared by the fits: the optimiser, the covariance, the intervals.

``lsq`` (scipy's trf with tight tolerances), ``raw_covariance`` (SVD, names the parameters the
data do not fix) and ``finish_fit`` (chi^2, Birge factor max(1, reduced chi^2), Student-t
intervals at ``CONFIDENCE``). The delta-method propagation of the position fit's f lives in
``axial``, its only user.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import optimize, stats

from .result import FitError

__all__ = ["CONFIDENCE", "lsq", "raw_covariance", "t_quantile", "finish_fit",
           "check_confidence", "need_points"]

#: Two-sided confidence level of every interval.
CONFIDENCE = 0.95

# Relative singular-value cut below which the Jacobian is called rank deficient.
_RCOND = 1e-10


def need_points(n: int, p: int, what: str):
    """FitError unless n points leave at least one degree of freedom for p parameters."""
    if n < p + 1:
        raise FitError(f"{what}: {n} usable point(s) for {p} parameter(s); need at least {p + 1}")


def lsq(fun, x0, *, jac="3-point", bounds=(-np.inf, np.inf)):
    """scipy.optimize.least_squares (trf, x_scale "jac", tolerances 1e-12) from x0."""
    return optimize.least_squares(fun, np.asarray(x0, float), jac=jac, bounds=bounds,
                                  method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12,
                                  gtol=1e-12, max_nfev=5000)


def raw_covariance(J: np.ndarray, names: Sequence[str], what: str) -> np.ndarray:
    """(J^T J)^-1 via SVD; FitError naming the parameters that the data do not fix."""
    J = np.asarray(J, float)
    if not np.all(np.isfinite(J)):
        raise FitError(f"{what}: non-finite Jacobian at the optimum")
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    if sv.size < len(names) or sv[0] == 0 or sv[-1] <= _RCOND * sv[0]:
        weak = np.abs(vt[-1]) if sv.size == len(names) else np.ones(len(names))
        bad = [n for n, w in zip(names, weak) if w > 0.3] or list(names)
        raise FitError(f"{what}: the data do not constrain {', '.join(bad)} "
                       f"(rank-deficient Jacobian)")
    return (vt.T / sv**2) @ vt


def t_quantile(confidence: float, dof: int) -> float:
    """Two-sided Student-t quantile of level `confidence` with `dof` degrees of freedom."""
    return float(stats.t.ppf(0.5 + confidence / 2.0, dof))


def finish_fit(law, names, x, cov_fit, resid_w, resid_raw, *, confidence, extra_cov=None):
    """Common bookkeeping: chi^2, Birge scaling, propagation, t-quantile intervals."""
    n, p = resid_w.size, len(names)
    dof = n - p
    red = float(np.sum(resid_w**2)) / dof
    cov = cov_fit * max(1.0, red)
    if extra_cov is not None:
        cov = cov + extra_cov
    if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(x))):
        raise FitError(f"{law}: non-finite parameters or covariance")
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    q = t_quantile(confidence, dof)
    return dict(params={nm: float(v) for nm, v in zip(names, x)},
                stderr={nm: float(s) for nm, s in zip(names, se)},
                intervals={nm: [float(v - q * s), float(v + q * s)]
                           for nm, v, s in zip(names, x, se)},
                reduced_chi2=float(red), rms_residual=float(np.sqrt(np.mean(resid_raw**2))),
                n_points=int(n), dof=int(dof), cov=cov)


def check_confidence(confidence):
    """FitError unless the interval level is in (0, 1)."""
    if not (0.0 < confidence < 1.0):
        raise FitError(f"confidence must be in (0, 1) (got {confidence!r})")
