"""Law 3's data and likelihood: open-band counts per lam, and the binomial model of them.

Omega_H(0)/Omega is the fraction of open bands, so each row (a refined transition row, or a
grid case) is a count k of N. `CountsModel` is the stretched exponential
p(H) = exp[-(H~/sigma)^alpha] for those counts: signed deviance residuals (what the likelihood
fit minimises), their Jacobian, the rows of the expected Fisher information and the Pearson
residuals (what the dispersion is estimated from). axial.py fits it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .result import FitError, json_key
from .summary import case_h_lam, finite_number, fraction_open, lam_key

#: Observed open fraction at or above which a row is on the plateau (see the row rule).
PLATEAU_EDGE = 0.99
# Bounds on the stretched exponent: it must stay positive; 50 is already a step function,
# a fit that runs into either bound is reported as a failure instead of a number.
ALPHA_BOUNDS = (0.05, 50.0)
# p and 1 - p are clipped here so that no count gives -inf (1 - p from expm1, exact near 1)
_P_MIN, _Q_MIN = 1e-300, 1e-15


@dataclass
class LamCounts:
    """The count rows of one lam: k open bands of N at each H."""
    key: object          # lam as given (canonical)
    lv: float            # lam as float
    source: str          # "transitions" or "grid"
    H: np.ndarray        # H/R, sorted
    k: np.ndarray        # open bands
    N: np.ndarray        # bands counted


def _grid_counts(case: dict, i: int):
    """(k, N) of a grid case, or None where its fraction_open is null."""
    fo = fraction_open(case, i)
    if math.isnan(fo):
        return None
    if not 0.0 <= fo <= 1.0:
        raise FitError(f"case {i}: fraction_open must be in [0, 1] (got {fo!r})")
    nb = case.get("bands_used")
    nb = case.get("bands") if nb is None else nb
    nb = finite_number(nb, f"case {i}: bands_used (or bands)")
    reps = finite_number(case.get("replicas"), f"case {i}: replicas")
    if not (nb > 0 and reps > 0):
        raise FitError(f"case {i}: bands_used and replicas must be > 0 to count bands")
    n = nb * reps
    return float(round(fo * n)), n


def read_counts(case_list, tmap):
    """One LamCounts per lam of the cases (transitions rows where there are some), and the
    transitions lams that match no case."""
    grid, keys = {}, {}
    for i, case in enumerate(case_list):
        h, lv = case_h_lam(case, i)
        keys.setdefault(lv, lam_key(lv, case["lam"]))
        kn = _grid_counts(case, i)
        grid.setdefault(lv, [])
        if kn is not None:
            grid[lv].append((h,) + kn)
    out = []
    for lv in sorted(grid):
        rows, source = grid[lv], "grid"
        if lv in tmap and tmap[lv]["rows"]:
            rows, source = tmap[lv]["rows"], "transitions"
        if not rows:
            continue
        arr = np.array(sorted(rows, key=lambda r: r[0]), float)
        out.append(LamCounts(keys[lv], lv, source, arr[:, 0], arr[:, 1], arr[:, 2]))
    unmatched = [json_key(tmap[lv]["lam"]) for lv in tmap if lv not in grid]
    return out, unmatched


def branch_start(d: LamCounts):
    """Index of the first fitted row (the plateau edge), or None when there is no decay."""
    q = d.k / d.N
    edge = np.flatnonzero(q >= PLATEAU_EDGE)
    start = int(edge[-1]) if edge.size else 0
    return start if np.any(q[start:] < PLATEAU_EDGE) else None


def _h(t):
    """(1 + t) ln(1 + t) - t >= 0, accurate for small |t| (series) and exact at t = -1."""
    t = np.asarray(t, float)
    out = np.empty_like(t)
    small = np.abs(t) < 1e-3
    ts = t[small]
    out[small] = ts**2 * (0.5 - ts / 6.0 + ts**2 / 12.0 - ts**3 / 20.0)
    tl = t[~small]
    onep = 1.0 + tl
    # (1 + t) ln(1 + t) -> 0 at t = -1 (no open band, or none closed): no 0 * -inf
    out[~small] = onep * np.log1p(np.where(onep > 0, tl, 0.0)) - tl
    return np.maximum(out, 0.0)


class CountsModel:
    """Counts and the law for one f(lam); x = (alpha, sigma, H_c per fitted lam)."""

    def __init__(self, H, k, N, f, gidx, m):
        self.H, self.k, self.N, self.f, self.gidx, self.m = H, k, N, f, gidx, m

    def eval(self, x):
        alpha, sigma = x[0], x[1]
        z = self.f * np.maximum(self.H - x[2:][self.gidx], 0.0) / sigma
        za = z**alpha
        p, q = np.exp(-za), -np.expm1(-za)
        clipped = (p < _P_MIN) | (q < _Q_MIN)
        return z, za, np.clip(p, _P_MIN, 1.0), np.clip(q, _Q_MIN, 1.0), clipped

    def dlnp(self, x, z, za):
        """Columns d ln p / d(alpha, sigma, H_c...) (0 on the plateau z = 0)."""
        alpha, sigma = x[0], x[1]
        pos = z > 0
        lz = np.log(np.where(pos, z, 1.0))
        G = np.zeros((z.size, 2 + self.m))
        G[:, 0] = -za * lz
        G[:, 1] = alpha * za / sigma
        zam1 = np.where(pos, za / np.where(pos, z, 1.0), 0.0)
        G[np.arange(z.size), 2 + self.gidx] = alpha * zam1 * self.f / sigma
        return G

    def resid(self, x):
        _, _, p, q, _ = self.eval(x)
        Np, Nq = self.N * p, self.N * q
        u = self.k - Np
        d = Np * _h(u / Np) + Nq * _h(-u / Nq)          # unit deviance, exact near k = N p
        return np.sign(u) * np.sqrt(2.0 * d)

    def jac(self, x):
        z, za, p, q, clipped = self.eval(x)
        r = self.resid(x)
        u = self.k - self.N * p
        # dr/dp = -|u| / (p q |r|), -> -sqrt(N / (p q)) as r -> 0; dp = p d ln p
        ratio = np.where(np.abs(r) > 0, np.abs(u) / np.where(r != 0, np.abs(r), 1.0),
                         np.sqrt(self.N * p * q))
        scale = np.where(clipped, 0.0, -ratio / q)
        return scale[:, None] * self.dlnp(x, z, za)

    def fisher_rows(self, x):
        """Rows J with J^T J = expected Fisher information sum N/(p q) dp dp^T."""
        z, za, p, q, _ = self.eval(x)
        w = np.where(z > 0, np.sqrt(self.N * p / q), 0.0)
        return w[:, None] * self.dlnp(x, z, za)

    def pearson(self, x):
        _, _, p, q, _ = self.eval(x)
        return (self.k - self.N * p) / np.sqrt(np.maximum(self.N * p * q, 1.0))


def shape_starts(mod: CountsModel, hc0, steps):
    """alpha from ln(-ln(k/N)) vs ln H~ and from {1.5, 2.8, 5}; sigma the median of
    H~ / (-ln(k/N))^(1/alpha) (robust to a few points near 1 or 0); H_c at the plateau edge
    and half a row step below it."""
    q_obs = mod.k / mod.N
    out = []
    for shift in (0.0, 0.5):
        hc = hc0 - shift * steps
        ht = mod.f * np.maximum(mod.H - hc[mod.gidx], 0.0)
        dec = (ht > 0) & (q_obs > 0) & (q_obs < PLATEAU_EDGE)
        alphas = [1.5, 2.8, 5.0]
        if np.count_nonzero(dec) >= 2 and np.unique(ht[dec]).size >= 2:
            slope = np.polyfit(np.log(ht[dec]), np.log(-np.log(q_obs[dec])), 1)[0]
            if ALPHA_BOUNDS[0] < slope < ALPHA_BOUNDS[1]:
                alphas.insert(0, float(slope))
        for a0 in alphas:
            if np.any(dec):
                s0 = float(np.median(ht[dec] / (-np.log(q_obs[dec])) ** (1.0 / a0)))
            else:
                s0 = float(np.median(ht[ht > 0])) if np.any(ht > 0) else 0.1
            a0 = min(max(a0, 1.001 * ALPHA_BOUNDS[0]), 0.999 * ALPHA_BOUNDS[1])
            out.append(np.concatenate([[a0, max(s0, 1e-9)], hc]))
    return out
