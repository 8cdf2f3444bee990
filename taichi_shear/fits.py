"""Fits of the paper's three scaling laws to a run's ``summary.json``.

Laws (Shaebani, Toeroek et al., equations RHR, logistic, WHR, OmegaH):

1. position   1 - R_H/R = f(lam) (H/R)^(5/2),  f(lam) = a + b / (1 + exp(-(ln lam + c)))
2. width      W_H/R = k f(lam) (H/R)^beta        (f from fit 1, as the paper does)
3. axial      Omega_H(0)/Omega = exp(-(H~/sigma)^alpha),  H~ = f(lam) (H - H_c(lam))/R
              for H > H_c(lam), and 1 for H <= H_c(lam)

Choices that hold for every fit (each is also written into the result's ``method``):

* Weights. Every observable's stderr is raised to at least ``STDERR_FLOOR`` (1e-3, in the
  observable's own unit: R for R_H and W_H, Omega for Omega_H(0)) before it is used as the
  sigma of a weighted least-squares residual. Without a floor a case with stderr = 0 (an exact
  reference, or a band that never moved) would get infinite weight and pin the fit; 1e-3 R is
  far below any lattice spacing d/R a run uses, so it only matters where stderr is ~0.
* Intervals. From the covariance (J^T J)^-1 of the weighted residuals at the optimum, multiplied
  by max(1, reduced chi^2) (Birge ratio: if the law scatters more than the stderrs say, the
  intervals widen to match the scatter; they never shrink below what the stderrs give), times
  the two-sided Student-t quantile with dof = n - p. The default level is 95 %
  (``CONFIDENCE``), recorded in each result's ``confidence``. No bootstrap.
* Fits 2 and 3 use f(lam) from fit 1. The uncertainty of (a, b, c) is propagated by the delta
  method: the fit is repeated with each of a, b, c moved by +-0.1 of its standard error, and
  the resulting sensitivity S gives an extra covariance S Cov(a, b, c) S^T that is added
  (the observables of the two fits are independent noise, so the covariances add).
* Goodness of fit: ``reduced_chi2`` = chi^2/(n - p) of the floored-stderr residuals, and
  ``rms_residual`` = unweighted RMS of (data - model) in the observable's unit.
* Collapse quality ``collapse_rms``: the RMS spread of the rescaled data about the master curve
  (fit 1: (1 - R_H/R)/f(lam) about (H/R)^(5/2); fit 2: ln(W_H/(R f)) about ln(k (H/R)^beta);
  fit 3: Omega_H(0)/Omega about the exp curve over the decaying branch H > H_c).

Heights H/R and H_c are in units of R. lam is a float >= 0 or the string "inf"; both limits
of f are evaluated exactly (f(0) = a, f(inf) = a + b), never through huge or tiny floats.
Nothing here imports taichi or matplotlib.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
from scipy import optimize, special, stats

__all__ = [
    "CONFIDENCE",
    "STDERR_FLOOR",
    "MIN_OPEN_FRACTION",
    "FitError",
    "FitResult",
    "logistic_f",
    "fit_position",
    "fit_width",
    "fit_axial",
    "fit_laws",
    "fit_dir",
]

#: Smallest stderr used as a weight, in the observable's own unit (see module docstring).
STDERR_FLOOR = 1e-3
#: Two-sided confidence level of every interval.
CONFIDENCE = 0.95
#: A case counts as "open" for fits 1 and 2 when at least this fraction of its bands is open
#: (a missing/null fraction_open is taken as open: the R_H value then decides alone).
MIN_OPEN_FRACTION = 0.5

# Omega_H(0) counts as "still ~1" (plateau, below H_c) while Omega >= 1 - tol with
# tol = max(PLATEAU_TOL, PLATEAU_SIGMAS * stderr): 2 % or two stderrs, whichever is larger,
# so that noise on a plateau is not mistaken for the onset of the decay.
PLATEAU_TOL = 0.02
PLATEAU_SIGMAS = 2.0

# Bounds on the stretched exponent: it must stay positive; 50 is already a step function,
# a fit that runs into either bound is reported as a failure instead of a number.
_ALPHA_BOUNDS = (0.05, 50.0)
# Relative singular-value cut below which the Jacobian is called rank deficient.
_RCOND = 1e-10


class FitError(ValueError):
    """A fit that cannot be done honestly (too few points, degenerate data, bad input)."""


# --------------------------------------------------------------------------------------------
# lam handling and the logistic f(lam)
# --------------------------------------------------------------------------------------------

def _parse_lam(lam) -> float:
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


def _logistic_s(lam: np.ndarray, c: float) -> np.ndarray:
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
        a, b, c: the logistic parameters (paper: 2.7, -1.7, 1.5).
    Returns:
        float for a scalar lam, else a float64 array of lam's shape.
    Raises:
        FitError: a lam that is negative, NaN or not a number, or non-finite a, b, c.
    """
    for name, v in (("a", a), ("b", b), ("c", c)):
        if not math.isfinite(float(v)):
            raise FitError(f"logistic_f: {name} must be finite (got {v!r})")
    if isinstance(lam, str) or np.ndim(lam) == 0:
        return float(a + b * _logistic_s(np.array([_parse_lam(lam)]), c)[0])
    # dtype=object keeps a mixed list such as [0.01, "inf"] element-wise (a plain asarray
    # would turn every element into a string).
    arr = lam if isinstance(lam, np.ndarray) else np.asarray(lam, dtype=object)
    if arr.dtype.kind in "biuf":
        # Numeric fast path (used inside the optimisers): same checks, vectorised.
        vals = arr.astype(np.float64)
        if np.any(np.isnan(vals) | (vals < 0)):
            raise FitError("logistic_f: lam must be >= 0 (got NaN or a negative value)")
    else:
        vals = np.array([_parse_lam(v) for v in arr.astype(object).ravel()],
                        dtype=np.float64).reshape(arr.shape)
    return a + b * _logistic_s(vals.ravel(), c).reshape(arr.shape)


def _dlogistic(lam: np.ndarray, b: float, c: float) -> np.ndarray:
    """Jacobian columns d f / d(a, b, c); d/dc = b s (1 - s) is exactly 0 at both limits."""
    s = _logistic_s(lam, c)
    return np.column_stack([np.ones_like(s), s, b * s * (1.0 - s)])


# --------------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------------

def _json_key(key) -> str:
    return key if isinstance(key, str) else str(key)


def _jsonable(obj, where: str):
    """Plain-JSON copy of obj; raises FitError on any NaN/inf so none can reach a file."""
    if isinstance(obj, dict):
        return {_json_key(k): _jsonable(v, f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(list(obj))]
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
        reduced_chi2: chi^2 / (n_points - n_params) with floored stderrs.
        rms_residual: unweighted RMS of data - model, in the observable's unit.
        collapse_rms: RMS spread of the rescaled data about the master curve.
        n_points: data points that entered the fit.
        dof: n_points - number of fitted parameters.
        stderr: name -> 1-sigma standard error (after Birge scaling and propagation).
        param_names: order of the flat parameter vector behind ``covariance``.
        covariance: flat covariance matrix (None when the result was not fitted, e.g. a
            FitResult built by hand from the paper's values; then nothing is propagated).
        method: one-paragraph description of how the numbers were obtained.
        extra: law-specific by-products (per-lam f, per-lam beta, H_c lower bounds, ...).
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
            "law": self.law,
            "params": self.params,
            "intervals": self.intervals,
            "confidence": self.confidence,
            "stderr": self.stderr,
            "reduced_chi2": self.reduced_chi2,
            "rms_residual": self.rms_residual,
            "collapse_rms": self.collapse_rms,
            "n_points": self.n_points,
            "dof": self.dof,
            "param_names": list(self.param_names),
            "covariance": None if self.covariance is None else np.asarray(self.covariance).tolist(),
            "method": self.method,
            "extra": self.extra,
        }
        return _jsonable(out, self.law)


# --------------------------------------------------------------------------------------------
# Reading the cases
# --------------------------------------------------------------------------------------------

@dataclass
class _Points:
    H: np.ndarray        # H/R
    lam: np.ndarray      # lam as float (inf allowed)
    keys: List[Any]      # lam as given, one canonical key per distinct lam value
    y: np.ndarray        # observable value
    sig: np.ndarray      # floored stderr

    @property
    def n(self) -> int:
        return int(self.H.size)

    def groups(self):
        """(key, index array) per distinct lam, in increasing lam."""
        out = []
        for value in np.unique(self.lam):
            idx = np.flatnonzero(self.lam == value)
            out.append((self.keys[idx[0]], idx))
        return out


def _case_list(cases) -> list:
    if isinstance(cases, dict):
        if "cases" not in cases:
            raise FitError("expected a list of cases or a summary dict with a 'cases' list")
        cases = cases["cases"]
    if not isinstance(cases, (list, tuple)):
        raise FitError(f"cases must be a list of dicts (got {type(cases).__name__})")
    for i, case in enumerate(cases):
        if not isinstance(case, dict):
            raise FitError(f"case {i} is a {type(case).__name__}, not a dict")
    return list(cases)


def _finite_number(value, what: str) -> float:
    if value is None or isinstance(value, (bool, str)):
        raise FitError(f"{what} must be a finite number (got {value!r})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FitError(f"{what} must be a finite number (got {value!r})") from None
    if not math.isfinite(v):
        raise FitError(f"{what} must be a finite number (got {value!r})")
    return v


def _observable(case: dict, name: str, i: int):
    """(value, stderr) of an observable, or None where it does not exist for this case."""
    obs = case.get(name)
    if obs is None:
        return None
    if isinstance(obs, dict):
        if obs.get("value") is None:
            return None
        value = _finite_number(obs["value"], f"case {i}: {name}.value")
        # A missing stderr is treated as 0, i.e. as "unknown, use the floor".
        err = obs.get("stderr")
        err = 0.0 if err is None else _finite_number(err, f"case {i}: {name}.stderr")
        if err < 0:
            raise FitError(f"case {i}: {name}.stderr must be >= 0 (got {err!r})")
        return value, err
    return _finite_number(obs, f"case {i}: {name}"), 0.0


def _collect(cases, name: str, *, open_only: bool, min_open_fraction: float,
             floor: float) -> _Points:
    if not (floor > 0 and math.isfinite(floor)):
        raise FitError(f"stderr floor must be a finite number > 0 (got {floor!r})")
    H, lam, keys, y, sig = [], [], [], [], []
    canonical: Dict[float, Any] = {}
    for i, case in enumerate(_case_list(cases)):
        # H and lam are validated for every case, used or not: a bad summary is an error.
        h = _finite_number(case.get("H_over_R"), f"case {i}: H_over_R")
        if h <= 0:
            raise FitError(f"case {i}: H_over_R must be > 0 (got {h!r})")
        if "lam" not in case:
            raise FitError(f"case {i}: no 'lam'")
        lv = _parse_lam(case["lam"])
        obs = _observable(case, name, i)
        if obs is None:
            continue
        if open_only:
            fo = case.get("fraction_open")
            if fo is not None and _finite_number(fo, f"case {i}: fraction_open") < min_open_fraction:
                continue
        key = canonical.setdefault(lv, "inf" if math.isinf(lv) else case["lam"])
        H.append(h)
        lam.append(lv)
        keys.append(key)
        y.append(obs[0])
        sig.append(max(obs[1], floor))
    return _Points(np.array(H, float), np.array(lam, float), keys, np.array(y, float),
                   np.array(sig, float))


def _need(n: int, p: int, what: str):
    if n < p + 1:
        raise FitError(f"{what}: {n} usable point(s) for {p} parameter(s); need at least {p + 1}")


def _lam_list(points: _Points) -> str:
    return ", ".join(_json_key(k) for k, _ in points.groups())


# --------------------------------------------------------------------------------------------
# Least-squares machinery shared by the three fits
# --------------------------------------------------------------------------------------------

def _lsq(fun, x0, *, jac="3-point", bounds=(-np.inf, np.inf)):
    return optimize.least_squares(fun, np.asarray(x0, float), jac=jac, bounds=bounds,
                                  method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12,
                                  gtol=1e-12, max_nfev=5000)


def _raw_covariance(J: np.ndarray, names: Sequence[str], what: str) -> np.ndarray:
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


def _finish(law, names, x, cov_fit, resid_w, resid_raw, *, confidence, extra_cov=None):
    """Common bookkeeping: chi^2, Birge scaling, propagation, t-quantile intervals."""
    n, p = resid_w.size, len(names)
    dof = n - p
    chi2 = float(np.sum(resid_w**2))
    red = chi2 / dof
    cov = cov_fit * max(1.0, red)
    if extra_cov is not None:
        cov = cov + extra_cov
    if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(x))):
        raise FitError(f"{law}: non-finite parameters or covariance")
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    q = float(stats.t.ppf(0.5 + confidence / 2.0, dof))
    params = {nm: float(v) for nm, v in zip(names, x)}
    stderr = {nm: float(s) for nm, s in zip(names, se)}
    intervals = {nm: [float(v - q * s), float(v + q * s)] for nm, v, s in zip(names, x, se)}
    return dict(params=params, stderr=stderr, intervals=intervals, reduced_chi2=float(red),
                rms_residual=float(np.sqrt(np.mean(resid_raw**2))), n_points=int(n),
                dof=int(dof), cov=cov)


def _check_confidence(confidence):
    if not (0.0 < confidence < 1.0):
        raise FitError(f"confidence must be in (0, 1) (got {confidence!r})")


def _position_abc(position: FitResult, what: str):
    if not isinstance(position, FitResult) or position.law != "position":
        raise FitError(f"{what}: needs the FitResult of fit_position")
    try:
        a, b, c = (float(position.params[k]) for k in ("a", "b", "c"))
    except KeyError as exc:
        raise FitError(f"{what}: position result lacks parameter {exc}") from None
    if not all(map(math.isfinite, (a, b, c))):
        raise FitError(f"{what}: position parameters are not finite")
    cov = None
    if position.covariance is not None and list(position.param_names) == ["a", "b", "c"]:
        cov = np.asarray(position.covariance, float)
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            cov = None
    return np.array([a, b, c]), cov


def _positive_f(points: _Points, abc, what: str) -> np.ndarray:
    f = logistic_f(points.lam, *abc)
    bad = [points.keys[i] for i in np.flatnonzero(~(f > 0))]
    if bad:
        raise FitError(f"{what}: f(lam) <= 0 at lam = {_json_key(bad[0])}; "
                       f"the position law gives no positive scale there")
    return f


def _propagate(refit, abc, cov_abc, x_best):
    """Delta-method covariance of the refit parameters from the covariance of (a, b, c).

    refit(abc) -> parameter vector, started from the best fit. Steps are 0.1 standard errors:
    small enough to stay linear, large enough to be above the optimiser's tolerance.
    """
    if cov_abc is None:
        return None
    sd = np.sqrt(np.clip(np.diag(cov_abc), 0.0, None))
    S = np.zeros((x_best.size, 3))
    for j in range(3):
        if not sd[j] > 0:
            continue
        h = 0.1 * sd[j]
        up, dn = abc.copy(), abc.copy()
        up[j] += h
        dn[j] -= h
        try:
            S[:, j] = (refit(up) - refit(dn)) / (2.0 * h)
        except FitError:
            # f(lam) turned non-positive within 0.1 sigma: the propagation is not linear there.
            raise FitError("the position law's f(lam) is too uncertain to propagate "
                           "(f <= 0 within 0.1 standard error)") from None
    extra = S @ cov_abc @ S.T
    if not np.all(np.isfinite(extra)):
        raise FitError("non-finite propagated covariance from the position fit")
    return extra


# --------------------------------------------------------------------------------------------
# Fit 1: position
# --------------------------------------------------------------------------------------------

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
    _check_confidence(confidence)
    pts = _collect(cases, "R_H_over_R", open_only=True, min_open_fraction=min_open_fraction,
                   floor=floor)
    _need(pts.n, 3, what)
    groups = pts.groups()
    if len(groups) == 1:
        raise FitError(f"{what}: all {pts.n} open cases are at one lam = "
                       f"{_json_key(groups[0][0])}; b and c of f(lam) are not identifiable "
                       f"(need cases at >= 3 distinct lam)")
    finite_pos = np.unique(pts.lam[(pts.lam > 0) & np.isfinite(pts.lam)])
    if len(groups) < 3 or finite_pos.size == 0:
        raise FitError(f"{what}: open cases only at lam = {_lam_list(pts)}; c of f(lam) is not "
                       f"identifiable (need >= 3 distinct lam, at least one finite and > 0)")

    x = pts.H ** 2.5
    y = 1.0 - pts.y
    w = 1.0 / pts.sig

    def resid(p):
        return (logistic_f(pts.lam, *p) * x - y) * w

    def jac(p):
        return _dlogistic(pts.lam, p[1], p[2]) * (x * w)[:, None]

    # Grid in c over the data's ln lam range plus 4 e-folds each side (beyond that the
    # logistic is flat over the data and c only shifts by a constant that the fit can reach).
    logs = np.log(finite_pos)
    best = None
    for c in np.linspace(-logs.max() - 4.0, -logs.min() + 4.0, 241):
        A = np.column_stack([x, _logistic_s(pts.lam, c) * x]) * w[:, None]
        ab, *_ = np.linalg.lstsq(A, y * w, rcond=None)
        cost = float(np.sum((A @ ab - y * w) ** 2))
        if best is None or cost < best[0]:
            best = (cost, np.array([ab[0], ab[1], c]))
    res = _lsq(resid, best[1], jac=jac)
    if not res.success or not np.all(np.isfinite(res.x)):
        raise FitError(f"{what}: the optimiser did not converge ({res.message})")
    names = ["a", "b", "c"]
    try:
        cov = _raw_covariance(res.jac, names, what)
    except FitError as exc:
        # The usual cause: every data lam sits on one plateau of the logistic.
        raise FitError(f"{exc}; f(lam) is nearly flat over the data's lam = {_lam_list(pts)} "
                       f"(c = {res.x[2]:.3g}), so a, b, c cannot be separated") from None
    f = _positive_f(pts, res.x, what)
    out = _finish("position", names, res.x, cov, res.fun, f * x - y, confidence=confidence)

    f_per, f_free = {}, {}
    for key, idx in groups:
        f_per[key] = float(f[idx[0]])
        # Free per-lam f: weighted LS slope of y on x through the origin (the paper's inset).
        sxx = float(np.sum((x[idx] * w[idx]) ** 2))
        fv = float(np.sum(x[idx] * y[idx] * w[idx] ** 2) / sxx)
        f_free[key] = {"value": fv, "stderr": float(1.0 / math.sqrt(sxx)), "n_points": int(idx.size)}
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


# --------------------------------------------------------------------------------------------
# Fit 2: width
# --------------------------------------------------------------------------------------------

def _loglog(H, W, sig, confidence):
    """Weighted ln W = ln A + beta ln H; returns (lnA, beta, cov, red_chi2, dof)."""
    X = np.column_stack([np.ones_like(H), np.log(H)])
    wl = W / sig                       # 1 / sigma_lnW, sigma_lnW = sigma_W / W
    A = X * wl[:, None]
    coef, *_ = np.linalg.lstsq(A, np.log(W) * wl, rcond=None)
    r = A @ coef - np.log(W) * wl
    dof = H.size - 2
    red = float(np.sum(r**2) / dof) if dof > 0 else 0.0
    cov = np.linalg.inv(A.T @ A) * max(1.0, red)
    return coef, cov, red, dof


def fit_width(cases, position: FitResult, *, floor: float = STDERR_FLOOR,
              min_open_fraction: float = MIN_OPEN_FRACTION,
              confidence: float = CONFIDENCE) -> FitResult:
    """Fit W_H/R = k f(lam) (H/R)^beta with f(lam) from the position fit: parameters k, beta.

    The fit is weighted least squares on W_H/R itself (its noise is the stated stderr), started
    from a weighted log-log line. The uncertainty of f (a, b, c) is propagated (delta method).
    Also reported, in extra["beta_per_lambda"], is beta from a plain weighted log-log fit at
    each lam separately (lam with >= 3 points at >= 2 distinct heights).

    Args:
        cases: the list of cases of summary.json, or the summary dict itself.
        position: FitResult of fit_position (or a hand-built one with params a, b, c and
            law "position"; then nothing is propagated).
        floor, min_open_fraction, confidence: as in fit_position.
    Returns:
        FitResult with params k, beta.
    Raises:
        FitError: fewer than 3 points; all points at one H/R; a W_H <= 0; non-finite input;
            f(lam) <= 0 at a data lam.
    """
    what = "width fit"
    _check_confidence(confidence)
    abc, cov_abc = _position_abc(position, what)
    pts = _collect(cases, "W_H_over_R", open_only=True, min_open_fraction=min_open_fraction,
                   floor=floor)
    _need(pts.n, 2, what)
    if np.any(pts.y <= 0):
        raise FitError(f"{what}: W_H/R must be > 0 (got {pts.y.min()!r})")
    if np.unique(pts.H).size < 2:
        raise FitError(f"{what}: all points at one H/R = {pts.H[0]!r}; beta is not identifiable")

    def fit(abc_now, x0=None):
        f = _positive_f(pts, abc_now, what)
        if x0 is None:
            coef, *_ = _loglog(pts.H, pts.y / f, pts.sig / f, confidence)
            x0 = np.array([math.exp(coef[0]), coef[1]])

        def resid(p):
            return (p[0] * f * pts.H ** p[1] - pts.y) / pts.sig

        res = _lsq(resid, x0)
        if not res.success or not np.all(np.isfinite(res.x)):
            raise FitError(f"{what}: the optimiser did not converge ({res.message})")
        return res, f

    res, f = fit(abc)
    names = ["k", "beta"]
    cov = _raw_covariance(res.jac, names, what)
    extra_cov = _propagate(lambda p: fit(p, res.x)[0].x, abc, cov_abc, res.x)
    k, beta = res.x
    model = k * f * pts.H ** beta
    out = _finish("width", names, res.x, cov, res.fun, model - pts.y, confidence=confidence,
                  extra_cov=extra_cov)
    if not k > 0:
        raise FitError(f"{what}: fitted prefactor k = {k!r} is not positive")

    per = {}
    q_cache = {}
    for key, idx in pts.groups():
        if idx.size < 3 or np.unique(pts.H[idx]).size < 2:
            continue
        coef, c2, red, dof = _loglog(pts.H[idx], pts.y[idx], pts.sig[idx], confidence)
        q = q_cache.setdefault(dof, float(stats.t.ppf(0.5 + confidence / 2.0, dof)))
        se = math.sqrt(c2[1, 1])
        per[key] = {"beta": float(coef[1]), "interval": [float(coef[1] - q * se),
                                                         float(coef[1] + q * se)],
                    "stderr": float(se), "reduced_chi2": float(red), "n_points": int(idx.size)}
    collapse = np.log(pts.y / f) - np.log(k * pts.H ** beta)
    return FitResult(
        law="width", params=out["params"], intervals=out["intervals"], confidence=confidence,
        reduced_chi2=out["reduced_chi2"], rms_residual=out["rms_residual"],
        collapse_rms=float(np.sqrt(np.mean(collapse**2))), n_points=out["n_points"],
        dof=out["dof"], stderr=out["stderr"], param_names=names, covariance=out["cov"],
        method=(f"weighted least squares on W_H/R (sigma = max(stderr, {floor:g})) with f(lam) "
                f"from the position fit; intervals: covariance x max(1, reduced chi2) plus the "
                f"delta-method propagation of Cov(a, b, c), Student t with {out['dof']} dof; "
                f"beta_per_lambda: weighted log-log line per lam"),
        extra={"beta_per_lambda": per,
               "propagated_position_uncertainty": extra_cov is not None})


# --------------------------------------------------------------------------------------------
# Fit 3: axial angular velocity
# --------------------------------------------------------------------------------------------

def _omega_model(p, H, f, gidx, m):
    alpha, sigma = p[0], p[1]
    hc = p[2:2 + m][gidx]
    ht = f * np.maximum(H - hc, 0.0)
    return np.exp(-(ht / sigma) ** alpha), ht


def fit_axial(cases, position: FitResult, *, floor: float = STDERR_FLOOR,
              confidence: float = CONFIDENCE) -> FitResult:
    """Fit Omega_H(0)/Omega = exp(-(H~/sigma)^alpha), H~ = f(lam)(H - H_c(lam))/R.

    All cases with a non-null Omega_H0 enter (open and closed). H_c is fitted per distinct lam
    together with the shared alpha and sigma. Start values, chosen for robustness: per lam,
    sorted by H, H_c starts at the last H before Omega first drops below 1 - tol
    (tol = max(0.02, 2 stderr)); alpha and sigma start from a line ln(-ln Omega) vs ln H~ and
    from alpha in {that, 1.5, 2.8, 5}; the lowest-cost of these starts wins. A lam at which
    Omega never drops below 1 - tol has no decay to fit: it is left out and its largest H is
    reported as a lower bound in extra["H_c_lower_bound"].

    Args:
        cases: the list of cases of summary.json, or the summary dict itself.
        position: FitResult of fit_position (f(lam) and its uncertainty).
        floor, confidence: as in fit_position.
    Returns:
        FitResult with params alpha, sigma and H_c (dict lam-as-given -> H_c/R); intervals
        and stderr nest the same way.
    Raises:
        FitError: too few points (fewer than 2 + number of lam + 1); no decay anywhere;
            alpha or sigma running to a bound; an H_c at or above every H of its lam;
            non-finite input.
    """
    what = "axial fit"
    _check_confidence(confidence)
    abc, cov_abc = _position_abc(position, what)
    allpts = _collect(cases, "Omega_H0", open_only=False, min_open_fraction=0.0, floor=floor)
    if allpts.n == 0:
        raise FitError(f"{what}: no case has Omega_H0")
    tol = np.maximum(PLATEAU_TOL, PLATEAU_SIGMAS * allpts.sig)
    keep, hc0, lower, fit_keys = [], [], {}, []
    for key, idx in allpts.groups():
        idx = idx[np.argsort(allpts.H[idx], kind="stable")]
        drop = allpts.y[idx] < 1.0 - tol[idx]
        if not drop.any():
            lower[key] = float(allpts.H[idx].max())
            continue
        first = int(np.argmax(drop))
        # H_c starts at the last plateau height before the first drop; with no plateau point
        # it starts a bit below the lowest height (the decay began before the data do).
        hc0.append(float(allpts.H[idx[first - 1]]) if first > 0
                   else float(0.9 * allpts.H[idx[0]]))
        keep.append(idx)
        fit_keys.append(key)
    if not keep:
        raise FitError(f"{what}: Omega_H(0)/Omega never drops below 1 - {PLATEAU_TOL:g} "
                       f"(at any lam); there is no decay to fit")
    m = len(keep)
    sel = np.concatenate(keep)
    gidx = np.concatenate([np.full(ix.size, g) for g, ix in enumerate(keep)])
    H, lam, Om, sig = allpts.H[sel], allpts.lam[sel], allpts.y[sel], allpts.sig[sel]
    sub = _Points(H, lam, [allpts.keys[i] for i in sel], Om, sig)
    names = ["alpha", "sigma"] + [f"H_c[{_json_key(k)}]" for k in fit_keys]
    _need(H.size, len(names), what)
    lo = np.array([_ALPHA_BOUNDS[0], 1e-12] + [-np.inf] * m)
    hi = np.array([_ALPHA_BOUNDS[1], np.inf] + [np.inf] * m)

    def fit(abc_now, x0=None):
        f = _positive_f(sub, abc_now, what)

        def resid(p):
            return (_omega_model(p, H, f, gidx, m)[0] - Om) / sig

        if x0 is not None:
            starts = [x0]
        else:
            ht0 = f * np.maximum(H - np.asarray(hc0)[gidx], 0.0)
            dec = (ht0 > 0) & (Om > 1e-6) & (Om < 1.0 - tol[sel])
            alphas = [1.5, 2.8, 5.0]
            if np.count_nonzero(dec) >= 2 and np.unique(ht0[dec]).size >= 2:
                slope = np.polyfit(np.log(ht0[dec]), np.log(-np.log(Om[dec])), 1)[0]
                if _ALPHA_BOUNDS[0] < slope < _ALPHA_BOUNDS[1]:
                    alphas.insert(0, float(slope))
            starts = []
            for a0 in alphas:
                # sigma from each decaying point: H~ / (-ln Omega)^(1/alpha); the median is
                # robust to a few points near 1 or near 0.
                if np.any(dec):
                    s0 = float(np.median(ht0[dec] / (-np.log(Om[dec])) ** (1.0 / a0)))
                else:
                    s0 = float(np.median(ht0[ht0 > 0])) if np.any(ht0 > 0) else 0.1
                starts.append(np.array([a0, max(s0, 1e-6)] + list(hc0)))
        best = None
        for s in starts:
            s = np.array(s, float)
            # Starts strictly inside the bounds (trf requires it); H_c is unbounded.
            s[0] = min(max(s[0], 1.001 * _ALPHA_BOUNDS[0]), 0.999 * _ALPHA_BOUNDS[1])
            s[1] = max(s[1], 1e-9)
            r = _lsq(resid, s, bounds=(lo, hi))
            if np.all(np.isfinite(r.x)) and (best is None or r.cost < best.cost):
                best = r
        if best is None:
            raise FitError(f"{what}: the optimiser did not converge")
        return best, f

    res, f = fit(abc)
    if np.any(res.active_mask[:2] != 0):
        raise FitError(f"{what}: alpha or sigma ran to its bound (alpha = {res.x[0]:.4g}, "
                       f"sigma = {res.x[1]:.4g}); the data do not fix the law")
    for g, key in enumerate(fit_keys):
        if not res.x[2 + g] < H[gidx == g].max():
            raise FitError(f"{what}: H_c at lam = {_json_key(key)} is at or above every H of "
                           f"that lam; it is not constrained")
    cov = _raw_covariance(res.jac, names, what)
    extra_cov = _propagate(lambda p: fit(p, res.x)[0].x, abc, cov_abc, res.x)
    model, ht = _omega_model(res.x, H, f, gidx, m)
    out = _finish("axial", names, res.x, cov, res.fun, model - Om, confidence=confidence,
                  extra_cov=extra_cov)
    branch = ht > 0
    collapse = float(np.sqrt(np.mean((Om[branch] - model[branch]) ** 2))) if branch.any() else 0.0

    def nest(d):
        flat = {k: d[k] for k in ("alpha", "sigma")}
        flat["H_c"] = {key: d[nm] for key, nm in zip(fit_keys, names[2:])}
        return flat

    return FitResult(
        law="axial", params=nest(out["params"]), intervals=nest(out["intervals"]),
        confidence=confidence, reduced_chi2=out["reduced_chi2"],
        rms_residual=out["rms_residual"], collapse_rms=collapse, n_points=out["n_points"],
        dof=out["dof"], stderr=nest(out["stderr"]), param_names=names,
        covariance=out["cov"],
        method=(f"weighted least squares on Omega_H(0)/Omega (sigma = max(stderr, {floor:g})), "
                f"alpha, sigma shared, H_c per lam (units of R), f(lam) from the position fit; "
                f"H_c started at the last H with Omega >= 1 - max({PLATEAU_TOL:g}, "
                f"{PLATEAU_SIGMAS:g} stderr); intervals: covariance x max(1, reduced chi2) "
                f"plus delta-method propagation of Cov(a, b, c), Student t with {out['dof']} "
                f"dof; collapse_rms over the decaying branch H > H_c"),
        extra={"H_c_lower_bound": lower, "n_decaying": int(np.count_nonzero(branch)),
               "propagated_position_uncertainty": extra_cov is not None})


# --------------------------------------------------------------------------------------------
# All three, and the run-directory entry point
# --------------------------------------------------------------------------------------------

def fit_laws(cases, *, strict: bool = False, floor: float = STDERR_FLOOR,
             min_open_fraction: float = MIN_OPEN_FRACTION,
             confidence: float = CONFIDENCE) -> dict:
    """All three fits, JSON-ready.

    A fit that cannot be done is recorded as {"error": "<one line>"} rather than omitted or
    filled with NaN (fits 2 and 3 need fit 1, so they carry its error when it fails).

    Args:
        cases: the list of cases, or the summary dict (its "scenario" is copied over).
        strict: re-raise the first FitError instead of recording it.
        floor, min_open_fraction, confidence: passed to each fit.
    Returns:
        {"scenario", "n_cases", "confidence", "stderr_floor", "position", "width", "axial"}.
    Raises:
        FitError: cases not a list of dicts / summary dict (always), or any fit failure
            (including non-finite values) when strict.
    """
    case_list = _case_list(cases)
    out = {"scenario": cases.get("scenario") if isinstance(cases, dict) else None,
           "n_cases": len(case_list), "confidence": confidence, "stderr_floor": floor}
    try:
        pos = fit_position(case_list, floor=floor, min_open_fraction=min_open_fraction,
                           confidence=confidence)
        out["position"] = pos.to_json()
    except FitError as exc:
        if strict:
            raise
        out["position"] = {"error": str(exc)}
        msg = f"needs the position fit, which failed: {exc}"
        out["width"] = {"error": msg}
        out["axial"] = {"error": msg}
        return _jsonable(out, "fits")
    for name, call in (("width", lambda: fit_width(case_list, pos, floor=floor,
                                                   min_open_fraction=min_open_fraction,
                                                   confidence=confidence)),
                       ("axial", lambda: fit_axial(case_list, pos, floor=floor,
                                                   confidence=confidence))):
        try:
            out[name] = call().to_json()
        except FitError as exc:
            if strict:
                raise
            out[name] = {"error": str(exc)}
    return _jsonable(out, "fits")


def fit_dir(path, **kwargs) -> dict:
    """Read ``path/summary.json``, fit all laws, write ``path/fits.json`` atomically.

    The file is written to a temporary file in the same directory and moved into place with
    os.replace, so a reader never sees a half-written fits.json.

    Args:
        path: run directory holding summary.json.
        **kwargs: passed to fit_laws (strict, floor, min_open_fraction, confidence).
    Returns:
        The dict written to fits.json.
    Raises:
        FitError: summary.json missing or not valid JSON, malformed cases, or (strict) a fit
            failure.
    """
    path = os.fspath(path)
    src = os.path.join(path, "summary.json")
    try:
        with open(src, "r", encoding="utf-8") as fh:
            summary = json.load(fh)
    except FileNotFoundError:
        raise FitError(f"no summary.json in {path}") from None
    except json.JSONDecodeError as exc:
        raise FitError(f"{src} is not valid JSON: {exc}") from None
    result = fit_laws(summary, **kwargs)
    fd, tmp = tempfile.mkstemp(prefix=".fits.", suffix=".json.tmp", dir=path)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, os.path.join(path, "fits.json"))
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return result
