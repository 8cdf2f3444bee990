"""The three laws evaluated at one (H/R, lam), with intervals by the delta method.

Laws (Shaebani, Toeroek et al.; ``taichi_shear.study.laws`` fits them):

1. R_H/R = 1 - f(lam) (H/R)^(5/2),          f(lam) = a + b / (1 + exp(-(ln lam + c)))
2. W_H/R = f_W(lam) (H/R)^beta,             f_W the same logistic with a_W, b_W, c_W
3. Omega_H(0)/Omega = exp(-(H~/sigma)^alpha), H~ = f(lam) (H - H_c(lam))/R (1 for H <= H_c)

H_c(lam) (and H_star(lam)) between the fitted lam: linear in ln lam between neighbouring finite
lam; above the largest finite lam_n, linear in 1/lam between (1/lam_n, H_c(lam_n)) and
(0, H_c(inf)) (the model depends on lam only through the lid's overburden 0.1 R/lam, smooth in
1/lam at a free surface); below the smallest fitted lam (and at lam = 0) held at its value,
with a range warning. The interpolation is linear in the table's values, so its weights carry
the covariance exactly.

Intervals. Each observable is propagated in a variable where it is unbounded: R_H/R itself,
ln W_H/R, and u = ln(-ln(Omega_H(0)/Omega)) = alpha ln(H~/sigma). With the gradient G of that
variable in the parameters theta and their covariance C (block-diagonal: the three fits are
independent data, except that law 3 uses law 1's f, whose uncertainty the axial fit already
propagated into its own covariance), var = G C G^T (delta method), and the interval is
value +- t se with the Student t quantile of the law's dof at the confidence. The prediction
interval adds the fit's residual scatter s (constants.py) in the same variable:
se_pred^2 = G C G^T + s^2, the scatter of a single model run about the law, which the delta
method alone (the uncertainty of the law's mean) does not contain. Endpoints are mapped back
(exp for W, exp(-e^u) for Omega). On the plateau H <= H_c the law gives exactly 1; the lower end
is then exp(-(H~_hi/sigma)^alpha) with H~_hi = H~ + t se(H~) where that is > 0, and the
prediction interval's lower end at most PLATEAU_EDGE (0.99): the fit counts every row at or above
it as the plateau, so on the plateau the law claims no more than Omega_H(0)/Omega >= 0.99.
"""
from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

#: Open fraction from which the axial fit counts a row as the plateau (the same value as
#: taichi_shear.study.laws.counts.PLATEAU_EDGE, not imported: that module loads scipy).
PLATEAU_EDGE = 0.99

__all__ = ["PLATEAU_EDGE", "logistic", "interp_weights", "t_quantile", "evaluate", "axial_u",
           "table_value", "param_vector"]


def _expit(x: float) -> float:
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


def _s(lam: float, c: float) -> float:
    """1/(1 + exp(-(ln lam + c))), exactly 0 at lam = 0 and 1 at lam = inf."""
    if lam == 0:
        return 0.0
    if math.isinf(lam):
        return 1.0
    return _expit(math.log(lam) + c)


def logistic(lam: float, a: float, b: float, c: float):
    """(f, df/d(a, b, c)) of f(lam) = a + b / (1 + exp(-(ln lam + c)))."""
    s = _s(lam, c)
    return a + b * s, np.array([1.0, s, b * s * (1.0 - s)])


def t_quantile(confidence: float, dof: int) -> float:
    """Two-sided Student t quantile, Cornish-Fisher expansion in 1/dof about the normal one.

    Four terms: within 1e-4 of the exact quantile for dof >= 10 at the usual levels (tested
    against scipy.stats.t), without importing scipy.stats on predict's fast path.
    """
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    v = float(dof)
    return (z + (z**3 + z) / (4 * v) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
            + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * v**4))


def interp_weights(lams, lam: float):
    """Weights w over a table's lam (sorted, inf possibly last) with value = w . values.

    Returns:
        (w, inside): inside is False where lam lies below the smallest tabulated lam, or
        above the largest one of a table without inf (the value is then held there).
    """
    lams = list(lams)
    w = np.zeros(len(lams))
    finite = [i for i, l in enumerate(lams) if math.isfinite(l)]
    has_inf = len(finite) < len(lams)
    if math.isinf(lam):
        if has_inf:
            w[-1] = 1.0
            return w, True
        w[finite[-1]] = 1.0
        return w, False
    lo, hi = finite[0], finite[-1]
    if lam <= lams[lo]:
        w[lo] = 1.0
        return w, lam == lams[lo]
    if lam > lams[hi]:
        if not has_inf:
            w[hi] = 1.0
            return w, False
        t = lams[hi] / lam              # 1/lam scaled: 1 at lam_n, 0 at inf
        w[hi], w[-1] = t, 1.0 - t
        return w, True
    for i, j in zip(finite[:-1], finite[1:]):
        if lams[i] <= lam <= lams[j]:
            t = (math.log(lam) - math.log(lams[i])) / (math.log(lams[j]) - math.log(lams[i]))
            w[i], w[j] = 1.0 - t, t
            return w, True
    raise AssertionError("unreachable: lam within the table")


def table_value(table, lam: float):
    """(value, weights, inside) of a [[lam, value], ...] table at lam (interp_weights)."""
    w, inside = interp_weights([l for l, _ in table], lam)
    return float(w @ np.array([v for _, v in table])), w, inside


def param_vector(c):
    """theta and its block-diagonal covariance, ordered position, width, axial.

    Returns:
        (theta, cov, slices) with slices {"position", "width", "axial"} into theta.
    """
    pos = [c.position["params"][k] for k in ("a", "b", "c")]
    wid = [c.width["params"][k] for k in ("a_W", "b_W", "c_W", "beta")]
    ax = [c.axial["params"]["alpha"], c.axial["params"]["sigma"]] + [v for _, v in c.axial["H_c"]]
    theta = np.array(pos + wid + ax, float)
    n = theta.size
    cov = np.zeros((n, n))
    sl = {"position": slice(0, 3), "width": slice(3, 7), "axial": slice(7, n)}
    cov[sl["position"], sl["position"]] = c.position["covariance"]
    cov[sl["width"], sl["width"]] = c.width["covariance"]
    cov[sl["axial"], sl["axial"]] = c.axial["covariance"]
    return theta, cov, sl


def _unpack(theta, c):
    hc = [l for l, _ in c.axial["H_c"]]
    return (theta[0:3], theta[3:7], theta[7], theta[8],
            [[l, v] for l, v in zip(hc, theta[9:])])


def position(theta, h, lam):
    """(R_H/R, gradient over theta) of law 1."""
    f, df = logistic(lam, *theta[0:3])
    g = np.zeros(theta.size)
    g[0:3] = -h**2.5 * df
    return 1.0 - f * h**2.5, g


def ln_width(theta, h, lam):
    """(ln W_H/R, gradient) of law 2."""
    aw, bw, cw, beta = theta[3:7]
    fw, dfw = logistic(lam, aw, bw, cw)
    if not fw > 0:
        return None, None
    g = np.zeros(theta.size)
    g[3:6] = dfw / fw
    g[6] = math.log(h)
    return math.log(fw) + beta * math.log(h), g


def excess_height(theta, c, h, lam):
    """(H~, gradient, inside): H~ = f(lam) (H - H_c(lam))/R, inside: lam within the H_c table."""
    f, df = logistic(lam, *theta[0:3])
    table = [[l, v] for (l, _), v in zip(c.axial["H_c"], theta[9:])]
    hc, w, inside = table_value(table, lam)
    g = np.zeros(theta.size)
    g[0:3] = df * (h - hc)
    g[9:] = -f * w
    return f * (h - hc), g, inside


def axial_u(c, h, lam, theta=None):
    """u = alpha ln(H~/sigma) of law 3 at (h, lam), None on the plateau (H~ <= 0)."""
    if theta is None:
        theta = param_vector(c)[0]
    ht, _, _ = excess_height(theta, c, h, lam)
    if not ht > 0:
        return None
    return theta[7] * (math.log(ht) - math.log(theta[8]))


def _u_and_grad(theta, c, h, lam):
    ht, ght, _ = excess_height(theta, c, h, lam)
    if not ht > 0:
        return None, None, ht, ght
    alpha, sigma = theta[7], theta[8]
    g = alpha * ght / ht
    g[7] = math.log(ht / sigma)
    g[8] = -alpha / sigma
    return alpha * math.log(ht / sigma), g, ht, ght


def _interval(value, grad, cov, q, scatter):
    var = float(grad @ cov @ grad)
    se = math.sqrt(max(var, 0.0))
    se_pred = math.sqrt(var + (scatter or 0.0) ** 2)
    return se, se_pred, (value - q * se, value + q * se), (value - q * se_pred, value + q * se_pred)


def evaluate(c, h: float, lam: float, confidence: float = 0.95) -> dict:
    """All three laws at (H/R = h, lam) with their intervals.

    Args:
        c: a constants.Constants.
        h: H/R > 0.
        lam: lam >= 0 (math.inf for a free surface).
        confidence: level of the intervals, in (0, 1).
    Returns:
        {"R_H_over_R", "W_H_over_R", "Omega_H0"}: each {"value", "se", "interval" (the fit's
        uncertainty alone), "prediction_interval" (plus the residual scatter), "transform"},
        plus "H_c_over_R", "H_star_over_R" (the fit's measured H_star(lam) interpolated, or
        where law 3 gives 1/2 when the fit has no table: "H_star_law_over_R"), "f", "f_W" and
        "inside" flags of the tables.
    """
    theta, cov, _ = param_vector(c)
    out = {}
    f, _ = logistic(lam, *theta[0:3])
    fw, _ = logistic(lam, *theta[3:6])
    out["f"], out["f_W"] = f, fw

    q1 = t_quantile(confidence, c.position["dof"])
    r, gr = position(theta, h, lam)
    se, sep, iv, piv = _interval(r, gr, cov, q1, c.position["scatter"])
    out["R_H_over_R"] = {"value": r, "se": se, "interval": list(iv),
                         "prediction_interval": list(piv), "transform": "identity"}

    q2 = t_quantile(confidence, c.width["dof"])
    lw, gw = ln_width(theta, h, lam)
    if lw is None:
        out["W_H_over_R"] = None
    else:
        se, sep, iv, piv = _interval(lw, gw, cov, q2, c.width["scatter"])
        out["W_H_over_R"] = {"value": math.exp(lw), "se": math.exp(lw) * se,
                             "interval": [math.exp(v) for v in iv],
                             "prediction_interval": [math.exp(v) for v in piv],
                             "transform": "ln"}

    q3 = t_quantile(confidence, c.axial["dof"])
    u, gu, ht, ght = _u_and_grad(theta, c, h, lam)
    om = lambda x: math.exp(-math.exp(x))  # noqa: E731
    if u is not None:
        se, sep, iv, piv = _interval(u, gu, cov, q3, c.axial["scatter"])
        out["Omega_H0"] = {"value": om(u), "se": om(u) * math.exp(u) * se,
                           "interval": [om(iv[1]), om(iv[0])],
                           "prediction_interval": [om(piv[1]), om(piv[0])],
                           "transform": "ln(-ln)"}
    else:
        # on the plateau: exactly 1; the lower end where H_c may lie below H
        se_ht = math.sqrt(max(float(ght @ cov @ ght), 0.0))
        alpha, sigma = theta[7], theta[8]
        hi = ht + q3 * se_ht
        lo = math.exp(-(hi / sigma) ** alpha) if hi > 0 else 1.0
        # the fit counts rows at >= PLATEAU_EDGE as the plateau: that is all the law claims
        out["Omega_H0"] = {"value": 1.0, "se": 0.0, "interval": [lo, 1.0],
                           "prediction_interval": [min(lo, PLATEAU_EDGE), 1.0],
                           "transform": "plateau"}

    hc, _, hc_inside = table_value(c.axial["H_c"], lam)
    out["H_c_over_R"] = hc
    # where the law's open fraction is 1/2: H~ = sigma (ln 2)^(1/alpha)
    out["H_star_law_over_R"] = hc + theta[8] * math.log(2.0) ** (1.0 / theta[7]) / f
    if c.H_star:
        hs, _, hs_inside = table_value(c.H_star, lam)
        out["H_star_over_R"] = hs
    else:
        out["H_star_over_R"], hs_inside = out["H_star_law_over_R"], True
    out["inside"] = {"H_c": hc_inside, "H_star": hs_inside}
    return out
