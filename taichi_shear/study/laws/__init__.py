"""Fits of the paper's three scaling laws to a run's ``summary.json``.

Laws (Shaebani, Toeroek et al., equations RHR, logistic, WHR, OmegaH), one module each:

1. ``position``  1 - R_H/R = f(lam) (H/R)^(5/2),  f(lam) = a + b / (1 + exp(-(ln lam + c)))
2. ``width``     W_H/R = f_W(lam) (H/R)^beta, f_W a logistic of the same form with its own
                 a_W, b_W, c_W (the paper's "free fit to the logistic function"); only open
                 points below kappa H_star(lam), away from the open/closed transition
3. ``axial``     Omega_H(0)/Omega = exp(-(H~/sigma)^alpha),  H~ = f(lam) (H - H_c(lam))/R
                 for H > H_c(lam), and 1 below; f from fit 1; fitted to the open-band counts
                 by binomial likelihood, so that the tail over several decades counts;
                 alpha and sigma from the lam whose decay is resolved (>= 6 rows over >= 2
                 decades), the other H_c with them held (``counts`` holds its data and model)

What they share, one concept a module: ``logistic`` (lam and the logistic f(lam)), ``result``
(FitResult, FitError, JSON without NaN), ``summary`` (reading the cases and transitions of
summary.json) and ``least_squares`` (optimiser, covariance, intervals). Choices that hold for every fit (each is also written into the
result's ``method``):

* Weights. For the position and width fits every observable's stderr is raised to at least
  ``STDERR_FLOOR`` (1e-3, in the observable's own unit: R for R_H and W_H) before it is used as
  the sigma of a weighted least-squares residual (the width fit divides it by W: the sigma of
  ln W). Without a floor a case with stderr = 0 (an exact reference, or a band that never
  moved) would get infinite weight and pin the fit; 1e-3 R is far below any lattice spacing d/R
  a run uses, so it only matters where stderr is ~0. The axial fit needs no floor: its points
  are counts, whose binomial variance is known.
* Intervals. From the covariance (J^T J)^-1 of the weighted residuals at the optimum (axial:
  the inverse Fisher information of the counts), multiplied by max(1, reduced chi^2) (Birge
  ratio; for the axial counts the quasi-binomial dispersion phi from the Pearson chi^2: if the
  law scatters more than the stderrs or the binomial say, the intervals widen to match the
  scatter; they never shrink below that), times the two-sided Student-t quantile with
  dof = n - p. The default level is 95 % (``CONFIDENCE``), recorded in each result's
  ``confidence``. No bootstrap.
* Fit 3 uses f(lam) from fit 1. The uncertainty of (a, b, c) is propagated by the delta
  method: the fit is repeated with each of a, b, c moved by +-0.1 of its standard error, and
  the resulting sensitivity S gives an extra covariance S Cov(a, b, c) S^T that is added
  (the observables of the two fits are independent noise, so the covariances add). Fit 2 has
  its own logistic and needs nothing from fit 1.
* Goodness of fit: ``reduced_chi2`` = chi^2/(n - p) (floored-stderr residuals; axial: Pearson
  chi^2 of the counts), and ``rms_residual`` = unweighted RMS of (data - model) in the
  observable's unit.
* Collapse quality ``collapse_rms``: the RMS spread of the rescaled data about the master curve
  (fit 1: (1 - R_H/R)/f(lam) about (H/R)^(5/2); fit 2: ln(W_H/(R f_W)) - beta ln(H/R) about 0;
  fit 3: log10(k/N) about log10 of the exp curve, rows with k > 0 on the branch H > H_c).

Heights H/R and H_c are in units of R. lam is a float >= 0 or the string "inf"; both limits
of a logistic are evaluated exactly (f(0) = a, f(inf) = a + b), never through huge or tiny
floats. Nothing here imports taichi or matplotlib. No NaN or inf is ever written: a number that
is not finite is a FitError.
"""
from __future__ import annotations

import json
import os
import tempfile

from .axial import PLATEAU_EDGE, fit_axial
from .least_squares import CONFIDENCE
from .logistic import logistic_f
from .position import fit_position
from .result import FitError, FitResult, jsonable
from .summary import MIN_OPEN_FRACTION, STDERR_FLOOR, as_case_list
from .width import SENSITIVITY_KAPPAS, WIDTH_EXCLUSION, fit_width

__all__ = [
    "CONFIDENCE",
    "STDERR_FLOOR",
    "MIN_OPEN_FRACTION",
    "WIDTH_EXCLUSION",
    "SENSITIVITY_KAPPAS",
    "PLATEAU_EDGE",
    "FitError",
    "FitResult",
    "logistic_f",
    "fit_position",
    "fit_width",
    "fit_axial",
    "fit_laws",
    "fit_dir",
]


def fit_laws(cases, *, strict: bool = False, floor: float = STDERR_FLOOR,
             min_open_fraction: float = MIN_OPEN_FRACTION,
             confidence: float = CONFIDENCE, exclusion=WIDTH_EXCLUSION) -> dict:
    """All three fits, JSON-ready.

    A fit that cannot be done is recorded as {"error": "<one line>"} rather than omitted or
    filled with NaN. The axial fit needs the position fit and carries its error when it fails;
    the width fit does not depend on it.

    Args:
        cases: the list of cases, or the summary dict (its "scenario" is copied over, its
            "transitions", if any, are used by the width and axial fits).
        strict: re-raise the first FitError instead of recording it.
        floor, min_open_fraction, confidence: passed to each fit that uses them.
        exclusion: kappa of the width fit's rule H/R <= kappa H_star(lam) (None: no cut).
    Returns:
        {"scenario", "n_cases", "confidence", "stderr_floor", "position", "width", "axial"}.
    Raises:
        FitError: cases not a list of dicts / summary dict (always), or any fit failure
            (including non-finite values and a malformed "transitions") when strict.
    """
    case_list = as_case_list(cases)
    transitions = cases.get("transitions") if isinstance(cases, dict) else None
    out = {"scenario": cases.get("scenario") if isinstance(cases, dict) else None,
           "n_cases": len(case_list), "confidence": confidence, "stderr_floor": floor}

    def attempt(name, call):
        try:
            result = call()
            out[name] = result.to_json()
            return result
        except FitError as exc:
            if strict:
                raise
            out[name] = {"error": str(exc).splitlines()[0] if str(exc) else repr(exc)}
            return None

    pos = attempt("position", lambda: fit_position(case_list, floor=floor,
                                                   min_open_fraction=min_open_fraction,
                                                   confidence=confidence))
    attempt("width", lambda: fit_width(case_list, transitions=transitions, exclusion=exclusion,
                                       floor=floor, min_open_fraction=min_open_fraction,
                                       confidence=confidence))
    if pos is None:
        out["axial"] = {"error": f"needs the position fit, which failed: "
                                 f"{out['position']['error']}"}
    else:
        attempt("axial", lambda: fit_axial(case_list, pos, transitions=transitions,
                                           confidence=confidence))
    return jsonable(out, "fits")


def fit_dir(path, out_dir=None, **kwargs) -> dict:
    """Read ``path/summary.json``, fit all laws, write ``path/fits.json`` atomically.

    The file is written to a temporary file in the same directory and moved into place with
    os.replace, so a reader never sees a half-written fits.json.

    Args:
        path: run directory holding summary.json.
        out_dir: where fits.json goes (default: path).
        **kwargs: passed to fit_laws (strict, floor, min_open_fraction, confidence,
            exclusion).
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
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FitError(f"{src} is not valid JSON: {exc}") from None
    result = fit_laws(summary, **kwargs)
    out_dir = path if out_dir is None else os.fspath(out_dir)
    fd, tmp = tempfile.mkstemp(prefix=".fits.", suffix=".json.tmp", dir=out_dir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, os.path.join(out_dir, "fits.json"))
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return result
