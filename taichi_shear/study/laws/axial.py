"""Law 3, the axial angular velocity at the top: Omega_H(0)/Omega = exp[-(H~/sigma)^alpha].

H~ = f(lam) (H - H_c(lam))/R for H > H_c(lam), and Omega_H(0)/Omega = 1 below; f is the
position law's logistic (its Cov(a, b, c) is propagated by the delta method), alpha and sigma
are shared, H_c is one per lam. The paper's data "extend over several orders of magnitude", so
the law lives on a log axis and its tail must count in the fit:

* In this model Omega_H(0)/Omega is exactly the fraction of open bands (a band passes the top
  of the axis on its rotating side iff it is open). The data are therefore counts: per lam,
  points (H, k open bands, N bands counted). They come from ``summary["transitions"]`` where it
  has the lam (its refined rows: n_open, n_bands) and otherwise from the grid cases
  (k = round(fraction_open N), N = bands_used x replicas, ``bands`` where bands_used is null).
* The fit maximises the binomial likelihood: it minimises the deviance
  2 sum [k ln(k/(N p)) + (N - k) ln((N - k)/(N (1 - p)))] as least squares on signed deviance
  residuals, with p clipped to [1e-300, 1 - 1e-15] (1 - p from expm1, accurate near 1) so no
  count gives -inf. A point at p = 1e-3 is then weighed by its counts, not by its tiny
  distance from 0 on a linear axis.
* Bands of one replica are correlated (an open band tends to stay open), so the binomial
  variance understates the scatter (quasi-binomial): phi = max(1, X^2/(n - p)), X^2 the Pearson
  chi^2 sum (k - N p)^2 / max(N p (1 - p), 1) (the variance is floored at one count: a row
  expecting less than one band would otherwise let a single band set phi), and the covariance
  is phi times the inverse expected Fisher information. Intervals: Student t, n - p dof.
* Rows that enter, per lam (sorted by H): from the last one with observed k/N >= 0.99 (the
  plateau edge, included) upward; lower plateau rows only say "1" and are left out. A lam
  with no row below 0.99 above that edge has no decay: it is left out and its largest H is a
  lower bound of H_c. A lam whose rows step from the plateau straight to no open band (no row
  in between: a grid too coarse for it) is left out too, with that bracket reported.
"""
from __future__ import annotations

import math
import numpy as np

from .counts import (ALPHA_BOUNDS, PLATEAU_EDGE, CountsModel, LamCounts, branch_start,
                     read_counts, shape_starts)
from .least_squares import (CONFIDENCE, check_confidence, finish_fit, lsq, need_points,
                            raw_covariance, t_quantile)
from .logistic import positive_f
from .result import FitError, FitResult, json_key
from .summary import as_case_list, read_transitions

__all__ = ["PLATEAU_EDGE", "MIN_DECAYING_ROWS", "MIN_DECADES", "fit_axial"]

# A row of the fitted branch counts as "decaying" while DECAY_LOW < k/N < PLATEAU_EDGE.
DECAY_LOW = 1e-4
#: A lam's decay is resolved (and fixes alpha and sigma) with at least this many decaying rows
#: spanning at least MIN_DECADES decades: a decay two rows wide says where it is (H_c), not
#: what shape it has.
MIN_DECAYING_ROWS = 6
MIN_DECADES = 2.0
ROW_RULE = (f"per lam, rows sorted by H enter from the last one with observed k/N >= "
            f"{PLATEAU_EDGE:g} (the plateau edge, included) upward; lower plateau rows are left "
            f"out; a lam with no row below {PLATEAU_EDGE:g} above that edge has no decay, is left "
            f"out, and its largest H is a lower bound of H_c; a lam stepping from the plateau "
            f"straight to k = 0 is left out with its bracket (H_c_unresolved_step)")


# --------------------------------------------------------------------------------------------
# f(lam) from the position fit, and the propagation of its uncertainty
# --------------------------------------------------------------------------------------------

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


def _propagate(refit, abc, cov_abc, x_best):
    """Delta-method covariance of the refit parameters from the covariance of (a, b, c)
    (None without one).

    refit(abc) -> parameter vector of x_best's size, started from the best fit.
    """
    if cov_abc is None:
        return None
    try:
        S = _sensitivity(refit, abc, cov_abc, x_best.size)
    except FitError:
        # f(lam) turned non-positive within 0.1 sigma: the propagation is not linear there.
        raise FitError("the position law's f(lam) is too uncertain to propagate "
                       "(f <= 0 within 0.1 standard error)") from None
    extra = S @ cov_abc @ S.T
    if not np.all(np.isfinite(extra)):
        raise FitError("non-finite propagated covariance from the position fit")
    return extra


def _sensitivity(refit, base, cov, size):
    """S = d refit / d base (a (size, base.size) matrix) by central differences of 0.1
    standard errors of base, whose covariance is cov: small enough to stay linear, large
    enough to be above the optimiser's tolerance; S cov S^T is the propagated covariance. A
    column whose standard error is 0 is 0."""
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    S = np.zeros((size, base.size))
    for j in range(base.size):
        if not sd[j] > 0:
            continue
        h = 0.1 * sd[j]
        up, dn = base.copy(), base.copy()
        up[j] += h
        dn[j] -= h
        S[:, j] = (refit(up) - refit(dn)) / (2.0 * h)
    return S


# --------------------------------------------------------------------------------------------
# The fit
# --------------------------------------------------------------------------------------------

def _observed_decay(d: LamCounts, start: int):
    """(rows, decades) of a lam's branch by the observed fractions: rows with
    DECAY_LOW < k/N < PLATEAU_EDGE, and log10 of their max/min (None without such rows)."""
    q = d.k[start:] / d.N[start:]
    dec = (q > DECAY_LOW) & (q < PLATEAU_EDGE)
    return int(dec.sum()), (float(math.log10(q[dec].max() / q[dec].min())) if dec.any()
                            else None)


class _Group:
    """The rows of some fitted lam, stacked; x = (alpha, sigma, H_c per lam of the group)."""

    def __init__(self, fitted, hc0, steps, what):
        self.fitted, self.hc0, self.steps, self.what = fitted, np.array(hc0), np.array(steps), what
        self.m = len(fitted)
        self.H = np.concatenate([d.H[s:] for d, s in fitted])
        self.k = np.concatenate([d.k[s:] for d, s in fitted])
        self.N = np.concatenate([d.N[s:] for d, s in fitted])
        self.lam = np.concatenate([np.full(d.H.size - s, d.lv) for d, s in fitted])
        self.gidx = np.concatenate([np.full(d.H.size - s, g) for g, (d, s) in enumerate(fitted)])
        self.keys = [fitted[g][0].key for g in self.gidx]
        self.names = [f"H_c[{json_key(d.key)}]" for d, _ in fitted]

    def model(self, abc):
        f = positive_f(self.lam, self.keys, abc, self.what, "f(lam)")
        return CountsModel(self.H, self.k, self.N, f, self.gidx, self.m)

    def fit(self, abc, x0=None, shape=None):
        """Best x; with shape = (alpha, sigma) only the H_c are free."""
        mod = self.model(abc)
        if shape is None:
            lo = np.array([ALPHA_BOUNDS[0], 1e-12] + [-np.inf] * self.m)
            hi = np.array([ALPHA_BOUNDS[1], np.inf] + [np.inf] * self.m)
            starts = [x0] if x0 is not None else shape_starts(mod, self.hc0, self.steps)
            fun, jac = mod.resid, mod.jac
        else:
            full = lambda h: np.concatenate([shape, h])  # noqa: E731
            lo, hi = -np.inf, np.inf
            starts = ([x0[2:]] if x0 is not None else
                      [self.hc0 - sh * self.steps for sh in (0.0, 0.5)])
            fun = lambda h: mod.resid(full(h))  # noqa: E731
            jac = lambda h: mod.jac(full(h))[:, 2:]  # noqa: E731
        best = None
        for st in starts:
            r = lsq(fun, np.asarray(st, float), jac=jac, bounds=(lo, hi))
            if np.all(np.isfinite(r.x)) and (best is None or r.cost < best.cost):
                best = r
        if best is None:
            raise FitError(f"{self.what}: the optimiser did not converge")
        x = best.x if shape is None else np.concatenate([shape, best.x])
        return x, best, mod


def fit_axial(cases, position: FitResult, *, transitions=None,
              min_decaying_rows: int = MIN_DECAYING_ROWS, min_decades: float = MIN_DECADES,
              confidence: float = CONFIDENCE) -> FitResult:
    """Fit Omega_H(0)/Omega = exp(-(H~/sigma)^alpha), H~ = f(lam)(H - H_c(lam))/R, to counts.

    Maximum binomial likelihood with quasi-binomial intervals (see the module docstring for
    the data, the row rule and the dispersion). Several starts; the lowest deviance wins.
    The shape (alpha, sigma) is fitted, with their H_c, on the lam whose decay is resolved:
    at least `min_decaying_rows` rows between 1e-4 and 0.99 spanning `min_decades` decades
    (with none such, on every decaying lam). The H_c of the other decaying lam are then
    fitted with alpha and sigma held at those values; their intervals include the
    propagated uncertainty of alpha and sigma. extra["all_lam"] is the joint fit of every
    decaying lam, for comparison.

    Args:
        cases: the list of cases of summary.json, or the summary dict itself (its
            "transitions", if any, then supply the refined rows).
        position: FitResult of fit_position (f(lam) and its uncertainty).
        transitions: the "transitions" record of summary.json (overrides the summary's).
        min_decaying_rows, min_decades: what makes a lam's decay resolved (6 and 2).
        confidence: two-sided level of the intervals.
    Returns:
        FitResult with params alpha, sigma and H_c (dict lam-as-given -> H_c/R); intervals
        and stderr nest the same way. extra: phi, deviance, the row rule, shape_from, per lam
        (source, rows, fitted rows, n_decaying, decades, shape: whether it fixed alpha and
        sigma), H_c_lower_bound, H_c_unresolved_step, all_lam, n_decaying.
    Raises:
        FitError: too few rows (fewer than 2 + number of lam + 1); no decay anywhere; alpha or
            sigma running to a bound; an H_c at or above every H of its lam; a case with a
            fraction_open but no band count; malformed or non-finite input.
    """
    what = "axial fit"
    check_confidence(confidence)
    abc, cov_abc = _position_abc(position, what)
    tmap = read_transitions(transitions if transitions is not None else
                            (cases if isinstance(cases, dict) else None))
    lams, unmatched = read_counts(as_case_list(cases), tmap)
    if not lams:
        raise FitError(f"{what}: no case has a fraction_open to count")
    fitted, lower, hc0, steps, unresolved = _branches(lams, what)
    decay = {d.key: _observed_decay(d, s) for d, s in fitted}
    is_shape, shape_from = _shape_lams(decay, len(fitted), min_decaying_rows, min_decades)
    pick = lambda want: [i for i, b in enumerate(is_shape) if b == want]  # noqa: E731
    sub = lambda idx: _Group([fitted[i] for i in idx], [hc0[i] for i in idx],  # noqa: E731
                             [steps[i] for i in idx], what)
    # 1. the shape, with the H_c of its lam
    shape_group = sub(pick(True))
    x1, deviance, mod1, names1, out1, prop1 = _fit_shape(shape_group, abc, cov_abc,
                                                         confidence, what)
    # 2. the H_c of the other lam, alpha and sigma held at the shape's values
    rest = pick(False)
    groups = [(shape_group, x1, mod1)]
    names, x, cov = names1, x1, out1["cov"]
    if rest:
        names, x, cov, held = _fit_held(sub(rest), abc, cov_abc, x1, names1, out1["cov"], what)
        groups.append(held)
    se = _checked_stderr(cov, x, [fitted[i] for i in pick(True) + rest], what)
    per, collapse = _per_lambda(groups, shape_group, decay, lams, lower, unresolved)
    phi = max(1.0, out1["reduced_chi2"])
    # the one-collapse alternative: every decaying lam jointly
    all_lam = _all_lam(sub, len(fitted), abc, confidence, what) if rest else None
    params, intervals, stderr = _nested(names, x, se, t_quantile(confidence, out1["dof"]),
                                        [fitted[i][0].key for i in sorted(pick(True) + rest)])
    return FitResult(
        law="axial", params=params, intervals=intervals,
        confidence=confidence, reduced_chi2=out1["reduced_chi2"],
        rms_residual=out1["rms_residual"], collapse_rms=collapse, n_points=out1["n_points"],
        dof=out1["dof"], stderr=stderr, param_names=names, covariance=cov,
        method=_method(shape_from, phi, out1["dof"]),
        extra=_extra(phi=phi, deviance=deviance, shape_from=shape_from,
                     min_decaying_rows=min_decaying_rows, min_decades=min_decades,
                     all_lam=all_lam, per=per, lower=lower, unresolved=unresolved,
                     unmatched=unmatched, propagated=prop1 is not None))


def _branches(lams, what: str):
    """The rows to fit per lam: (fitted [(lam, first row)], H_c lower bounds, H_c starts, row
    steps, unresolved steps); a lam without decay or stepping straight to 0 is left out."""
    fitted, lower, hc0, steps, unresolved = [], {}, [], [], {}
    for d in lams:
        start = branch_start(d)
        if start is None:
            lower[d.key] = float(d.H.max())
            continue
        q = d.k[start:] / d.N[start:]
        if not np.any((q > 0) & (q < PLATEAU_EDGE)):
            # a step from the plateau to no open band at all between two neighbouring heights:
            # the data say H_c lies in between and nothing about the decay's shape (a grid too
            # coarse for this lam; refine its transition). Left out, its bracket reported.
            unresolved[d.key] = [float(d.H[start]), float(d.H[start + int(np.argmax(q == 0))])]
            continue
        H = d.H[start:]
        step = float(np.median(np.diff(H))) if H.size > 1 else 0.1 * float(H[0])
        # H_c starts at the plateau edge; without a plateau row a step below the first row.
        hc0.append(float(H[0]) if d.k[start] / d.N[start] >= PLATEAU_EDGE else float(H[0]) - step)
        steps.append(step)
        fitted.append((d, start))
    if not fitted:
        raise FitError(f"{what}: the open fraction never drops below {PLATEAU_EDGE:g} without "
                       f"dropping straight to 0 (at any lam); there is no decay to fit")
    return fitted, lower, hc0, steps, unresolved


def _shape_lams(decay, n_fitted: int, min_decaying_rows: int, min_decades: float):
    """Which fitted lam fix alpha and sigma (their decay is resolved; else all), and why."""
    is_shape = [n >= min_decaying_rows and dec is not None and dec >= min_decades
                for n, dec in decay.values()]
    if not any(is_shape):
        is_shape = [True] * n_fitted
        shape_from = (f"every decaying lam (none has >= {min_decaying_rows} decaying rows over "
                      f">= {min_decades:g} decades)")
    else:
        shape_from = (f"the lam with >= {min_decaying_rows} decaying rows over >= "
                      f"{min_decades:g} decades; H_c of the others with alpha, sigma held")
    return is_shape, shape_from


def _fit_shape(shape_group: "_Group", abc, cov_abc, confidence: float, what: str):
    """Step 1: alpha, sigma and the H_c of the shape lam, with propagated f(lam) uncertainty."""
    x1, res1, mod1 = shape_group.fit(abc)
    names1 = ["alpha", "sigma"] + shape_group.names
    need_points(shape_group.H.size, len(names1), what)
    if np.any(res1.active_mask[:2] != 0):
        raise FitError(f"{what}: alpha or sigma ran to its bound (alpha = {x1[0]:.4g}, "
                       f"sigma = {x1[1]:.4g}); the data do not fix the law")
    cov1 = raw_covariance(mod1.fisher_rows(x1), names1, what)
    prop1 = _propagate(lambda p: shape_group.fit(p, x1)[0], abc, cov_abc, x1)
    out1 = finish_fit("axial", names1, x1, cov1, mod1.pearson(x1), shape_group.k / shape_group.N
                      - mod1.eval(x1)[2], confidence=confidence, extra_cov=prop1)
    return x1, float(np.sum(res1.fun**2)), mod1, names1, out1, prop1


def _fit_held(rg: "_Group", abc, cov_abc, x1, names1, cov_shape, what: str):
    """Step 2: the other lam's H_c with alpha, sigma held; the joint names, x and covariance."""
    x2, _, mod2 = rg.fit(abc, shape=x1[:2])
    h_names = rg.names
    c2 = raw_covariance(mod2.fisher_rows(x2)[:, 2:], h_names, what)
    phi2 = max(1.0, float(np.sum(mod2.pearson(x2) ** 2)) / max(1, rg.H.size - rg.m))
    # alpha, sigma and f(lam) enter these H_c: propagate both (delta method)
    S_shape = _sensitivity(lambda sh: rg.fit(abc, x2, shape=sh)[0][2:], x1[:2],
                           cov_shape[:2, :2], rg.m)
    c2 = c2 * phi2 + S_shape @ cov_shape[:2, :2] @ S_shape.T
    prop2 = _propagate(lambda p: rg.fit(p, x2, shape=x1[:2])[0][2:], abc, cov_abc, x2[2:])
    if prop2 is not None:
        c2 = c2 + prop2
    cross = S_shape @ cov_shape[:2, :]
    names = names1 + h_names
    x = np.concatenate([x1, x2[2:]])
    n1 = len(names1)
    cov = np.zeros((len(names), len(names)))
    cov[:n1, :n1] = cov_shape
    cov[n1:, n1:] = c2
    cov[n1:, :n1] = cross
    cov[:n1, n1:] = cross.T
    return names, x, cov, (rg, x2, mod2)


def _checked_stderr(cov, x, ordered, what: str):
    """Standard errors, after checking that all is finite and each H_c lies below some H."""
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    if not (np.all(np.isfinite(se)) and np.all(np.isfinite(x))):
        raise FitError(f"{what}: non-finite parameters or covariance")
    for g, (d, _) in enumerate(ordered):
        if not x[2 + g] < d.H.max():
            raise FitError(f"{what}: H_c at lam = {json_key(d.key)} is at or above every H of "
                           f"that lam; it is not constrained")
    return se


def _per_lambda(groups, shape_group, decay, lams, lower, unresolved):
    """The report per lam (rows, fitted rows, decay, shape or not) and the collapse RMS."""
    per, dev_all = {}, []
    for grp, xg, mod in groups:
        z, za, p, _, _ = mod.eval(xg)
        q_obs = grp.k / grp.N
        branch = (z > 0) & (grp.k > 0)
        # log10 of the model from -z^alpha directly: exact also where p underflows
        dev_all.append(np.log10(q_obs[branch]) + za[branch] / math.log(10.0))
        for g, (d, s) in enumerate(grp.fitted):
            sel = grp.gidx == g
            n_dec, dec = decay[d.key]
            per[d.key] = {"source": d.source, "n_rows": int(d.H.size), "n_fitted": int(sel.sum()),
                          "plateau_edge_H": float(d.H[s]) if d.k[s] / d.N[s] >= PLATEAU_EDGE
                          else None, "n_decaying": n_dec, "decades": dec,
                          "shape": grp is shape_group}
    for d in lams:
        if d.key in lower or d.key in unresolved:
            per[d.key] = {"source": d.source, "n_rows": int(d.H.size), "n_fitted": 0,
                          "n_decaying": 0, "decades": None, "shape": False}
    dev_log = np.concatenate(dev_all)
    collapse = float(np.sqrt(np.mean(dev_log**2))) if dev_log.size else 0.0
    return per, collapse


def _all_lam(sub, n_fitted: int, abc, confidence: float, what: str):
    """For comparison: alpha, sigma (and phi) of one joint fit of every decaying lam."""
    try:
        everyone = sub(list(range(n_fitted)))
        xa, ra, ma = everyone.fit(abc)
        na = ["alpha", "sigma"] + everyone.names
        oa = finish_fit("axial", na, xa, raw_covariance(ma.fisher_rows(xa), na, what),
                        ma.pearson(xa), everyone.k / everyone.N - ma.eval(xa)[2],
                        confidence=confidence)
        all_lam = {nm: {"value": oa["params"][nm], "interval": oa["intervals"][nm]}
                   for nm in ("alpha", "sigma")}
        all_lam["phi"] = max(1.0, oa["reduced_chi2"])
    except FitError as exc:
        all_lam = {"error": str(exc).splitlines()[0]}
    return all_lam


def _nested(names, x, se, q_t, hc_keys):
    """(params, intervals, stderr) with the H_c nested as a dict lam-as-given -> value."""
    def nest(v):
        flat = {nm: v[nm] for nm in ("alpha", "sigma")}
        flat["H_c"] = {key: v[f"H_c[{json_key(key)}]"] for key in hc_keys}
        return flat

    params = {nm: float(v) for nm, v in zip(names, x)}
    stderr = {nm: float(e) for nm, e in zip(names, se)}
    intervals = {nm: [float(v - q_t * e), float(v + q_t * e)] for nm, v, e in zip(names, x, se)}
    return nest(params), nest(intervals), nest(stderr)


def _method(shape_from: str, phi: float, dof: int) -> str:
    """The result's method paragraph."""
    return (f"maximum binomial likelihood on the open-band counts (k of N; summary "
            f"transitions rows where present, else grid cases), f(lam) from the position "
            f"fit; alpha and sigma from {shape_from}; rows: {ROW_RULE}; intervals: "
            f"quasi-binomial, phi = max(1, Pearson chi2/dof) = {phi:.3g} times the inverse "
            f"expected Fisher information, plus delta-method propagation of Cov(a, b, c) "
            f"(and, for the held H_c, of Cov(alpha, sigma)), Student t with {dof} "
            f"dof; collapse_rms: RMS of log10(k/N) - log10(model) over rows with k > 0 and "
            f"H > H_c")


def _extra(*, phi, deviance, shape_from, min_decaying_rows, min_decades, all_lam, per, lower,
           unresolved, unmatched, propagated) -> dict:
    """The result's extra record (the by-products of the fit, in a fixed order)."""
    return {"phi": phi, "deviance": deviance, "row_rule": ROW_RULE,
            "shape_from": shape_from, "min_decaying_rows": min_decaying_rows,
            "min_decades": min_decades, "all_lam": all_lam,
            "per_lambda": per, "H_c_lower_bound": lower,
            # lam whose open fraction steps from the plateau to 0 between two heights:
            # [last plateau H, first H without an open band]
            "H_c_unresolved_step": unresolved,
            "n_decaying": int(sum(v["n_decaying"] for v in per.values())),
            "unmatched_transitions": unmatched,
            "propagated_position_uncertainty": propagated}
