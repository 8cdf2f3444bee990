"""What the three law fits share: the logistic f(lam), the result record, reading summary.json.

Kept in one place so that the three fits read cases, weigh points, build intervals and refuse
NaN the same way (the rules are listed in the package docstring, ``taichi_shear.laws``):

* ``logistic_f`` with exact limits f(0) = a, f(inf) = a + b (lam is a float >= 0 or "inf").
* ``FitError`` and ``FitResult``; ``_jsonable`` refuses NaN/inf, so none can reach a file.
* Reading cases (``_collect``) and the open-transition records of ``summary["transitions"]``
  (``_transitions``), both validated: a malformed summary is a FitError, not a silent skip.
* The least-squares bookkeeping: ``_lsq``, ``_raw_covariance`` (SVD, names the parameters the
  data do not fix) and ``_finish`` (chi^2, Birge factor max(1, reduced chi^2), Student-t
  intervals). The delta-method propagation of the position fit's f lives in ``axial``, its
  only user.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
from scipy import optimize, special, stats

__all__ = ["CONFIDENCE", "STDERR_FLOOR", "MIN_OPEN_FRACTION", "FitError", "FitResult",
           "logistic_f"]

#: Smallest stderr used as a weight, in the observable's own unit (see the package docstring).
STDERR_FLOOR = 1e-3
#: Two-sided confidence level of every interval.
CONFIDENCE = 0.95
#: A case counts as "open" for the position and width fits when at least this fraction of its
#: bands is open (a missing/null fraction_open is taken as open: the value then decides alone).
MIN_OPEN_FRACTION = 0.5

# Relative singular-value cut below which the Jacobian is called rank deficient.
_RCOND = 1e-10


class FitError(ValueError):
    """A fit that cannot be done honestly (too few points, degenerate data, bad input)."""


# --------------------------------------------------------------------------------------------
# lam and the logistic f(lam)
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


def _c_grid(lam: np.ndarray) -> np.ndarray:
    """Grid of c over the data's ln lam range plus 4 e-folds each side (beyond that the
    logistic is flat over the data and c only shifts by a constant the fit can reach)."""
    logs = np.log(np.unique(lam[(lam > 0) & np.isfinite(lam)]))
    return np.linspace(-logs.max() - 4.0, -logs.min() + 4.0, 241)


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
        return _jsonable(out, self.law)


# --------------------------------------------------------------------------------------------
# Reading the cases and the transitions
# --------------------------------------------------------------------------------------------

@dataclass
class _Points:
    H: np.ndarray        # H/R
    lam: np.ndarray      # lam as float (inf allowed)
    keys: List[Any]      # lam as given, one canonical key per distinct lam value
    y: np.ndarray        # observable value
    sig: np.ndarray      # floored stderr
    fo: np.ndarray       # fraction_open of the case (NaN where null)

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

    def subset(self, mask) -> "_Points":
        idx = np.flatnonzero(mask)
        return _Points(self.H[idx], self.lam[idx], [self.keys[i] for i in idx], self.y[idx],
                       self.sig[idx], self.fo[idx])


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


def _case_h_lam(case: dict, i: int):
    """(H/R, lam as float) of case i, validated (every case is, used or not)."""
    h = _finite_number(case.get("H_over_R"), f"case {i}: H_over_R")
    if h <= 0:
        raise FitError(f"case {i}: H_over_R must be > 0 (got {h!r})")
    if "lam" not in case:
        raise FitError(f"case {i}: no 'lam'")
    return h, _parse_lam(case["lam"])


def _fraction_open(case: dict, i: int) -> float:
    """fraction_open of case i, NaN where it is null or missing."""
    fo = case.get("fraction_open")
    return math.nan if fo is None else _finite_number(fo, f"case {i}: fraction_open")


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


def _lam_key(lv: float, given):
    """Canonical key of a lam: "inf" for a free surface, else the value as given."""
    return "inf" if math.isinf(lv) else given


def _collect(cases, name: str, *, open_only: bool, min_open_fraction: float,
             floor: float) -> _Points:
    if not (floor > 0 and math.isfinite(floor)):
        raise FitError(f"stderr floor must be a finite number > 0 (got {floor!r})")
    H, lam, keys, y, sig, fos = [], [], [], [], [], []
    canonical: Dict[float, Any] = {}
    for i, case in enumerate(_case_list(cases)):
        h, lv = _case_h_lam(case, i)
        fo = _fraction_open(case, i)
        obs = _observable(case, name, i)
        if obs is None:
            continue
        if open_only and fo < min_open_fraction:        # NaN (null) compares False: open
            continue
        H.append(h)
        lam.append(lv)
        keys.append(canonical.setdefault(lv, _lam_key(lv, case["lam"])))
        y.append(obs[0])
        sig.append(max(obs[1], floor))
        fos.append(fo)
    return _Points(np.array(H, float), np.array(lam, float), keys, np.array(y, float),
                   np.array(sig, float), np.array(fos, float))


def _transitions(source) -> Dict[float, dict]:
    """lam (float) -> {"lam", "H_star" (float or None), "rows" [(H, k, N), ...]} from the
    ``transitions`` record of summary.json (``source`` is that record, None, or a summary
    dict holding it). Absent: {}. Malformed: FitError."""
    if isinstance(source, dict) and "cases" in source:
        source = source.get("transitions")
    if source is None:
        return {}
    if not isinstance(source, dict) or not isinstance(source.get("lams"), list):
        raise FitError("transitions must be a dict with a 'lams' list")
    out: Dict[float, dict] = {}
    for j, entry in enumerate(source["lams"]):
        where = f"transitions.lams[{j}]"
        if not isinstance(entry, dict) or "lam" not in entry:
            raise FitError(f"{where}: must be a dict with a 'lam'")
        lv = _parse_lam(entry["lam"])
        hs = entry.get("H_star")
        if hs is not None:
            if not isinstance(hs, dict):
                raise FitError(f"{where}.H_star must be null or a dict with a 'value'")
            hs = None if hs.get("value") is None else _finite_number(hs["value"],
                                                                     f"{where}.H_star.value")
        rows = []
        for r, row in enumerate(entry.get("rows") or []):
            w = f"{where}.rows[{r}]"
            if not isinstance(row, dict):
                raise FitError(f"{w}: not a dict")
            h = _finite_number(row.get("H_over_R"), f"{w}.H_over_R")
            k = _finite_number(row.get("n_open"), f"{w}.n_open")
            n = _finite_number(row.get("n_bands"), f"{w}.n_bands")
            if not (h > 0 and n > 0 and 0 <= k <= n):
                raise FitError(f"{w}: needs H_over_R > 0 and 0 <= n_open <= n_bands, n_bands > 0")
            rows.append((h, k, n))
        if lv in out:
            raise FitError(f"{where}: lam = {entry['lam']!r} appears twice")
        out[lv] = {"lam": entry["lam"], "H_star": hs, "rows": rows}
    return out


def _need(n: int, p: int, what: str):
    if n < p + 1:
        raise FitError(f"{what}: {n} usable point(s) for {p} parameter(s); need at least {p + 1}")


def _lam_list(points: _Points) -> str:
    return ", ".join(_json_key(k) for k, _ in points.groups())


# --------------------------------------------------------------------------------------------
# Least-squares machinery shared by the fits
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


def _t_quantile(confidence: float, dof: int) -> float:
    return float(stats.t.ppf(0.5 + confidence / 2.0, dof))


def _finish(law, names, x, cov_fit, resid_w, resid_raw, *, confidence, extra_cov=None):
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
    q = _t_quantile(confidence, dof)
    return dict(params={nm: float(v) for nm, v in zip(names, x)},
                stderr={nm: float(s) for nm, s in zip(names, se)},
                intervals={nm: [float(v - q * s), float(v + q * s)]
                           for nm, v, s in zip(names, x, se)},
                reduced_chi2=float(red), rms_residual=float(np.sqrt(np.mean(resid_raw**2))),
                n_points=int(n), dof=int(dof), cov=cov)


def _check_confidence(confidence):
    if not (0.0 < confidence < 1.0):
        raise FitError(f"confidence must be in (0, 1) (got {confidence!r})")


def _positive_f(lam: np.ndarray, keys: Sequence[Any], abc, what: str, law: str) -> np.ndarray:
    f = logistic_f(np.asarray(lam, float), *abc)
    bad = [keys[i] for i in np.flatnonzero(~(f > 0))]
    if bad:
        raise FitError(f"{what}: {law} <= 0 at lam = {_json_key(bad[0])}; "
                       f"the logistic gives no positive scale there")
    return f
