"""Tests of taichi_shear.study.laws on synthetic summaries with known parameters (fast, no taichi).

Every generator here writes data from the exact laws with known parameters; noise, where
there is any, comes from a seeded numpy Generator, so each test is deterministic.
"""
import json
import math
import os
import re

import numpy as np
import pytest
from scipy import optimize, special

from taichi_shear.study.laws import (STDERR_FLOOR, WIDTH_EXCLUSION, FitError, FitResult, fit_axial,
                               fit_dir, fit_laws, fit_position, fit_width, logistic_f)

A, B, C = 2.7, -1.7, 1.5                     # the paper's position logistic
AW, BW, CW, BETA = 0.2, -0.08, 0.5, 2.0 / 3.0  # the width law's own logistic and exponent
ALPHA, SIGMA = 2.8, 0.3                      # axial stretched exponential
LAMS = [0.01, 0.1, 1.0, 10.0, 100.0, "inf"]
HS = np.linspace(0.1, 0.6, 6)
SE_R, SE_W = 0.003, 0.002                    # known Gaussian stderrs of the synthetic data
PAPER_F = FitResult(law="position", params={"a": A, "b": B, "c": C}, intervals={},
                    confidence=0.95, reduced_chi2=0.0, rms_residual=0.0, collapse_rms=0.0,
                    n_points=0)               # f fixed at the paper's values: nothing propagated


def hc_of(lam):
    """A lam-dependent cutoff height, so that the per-lam H_c fit is really tested."""
    if lam == "inf" or float(lam) == 0.0:
        return 0.2
    return 0.2 + 0.01 * math.log10(float(lam))


def p_axial(lam, H, alpha=ALPHA, sigma=SIGMA):
    ht = logistic_f(lam, A, B, C) * max(H - hc_of(lam), 0.0)
    return math.exp(-(ht / sigma) ** alpha)


def make_cases(rng=None, lams=LAMS, hs=HS, width=(AW, BW, CW, BETA), abc=(A, B, C)):
    """summary.json cases (all open) from the position and width laws, plus N(0, stderr) noise
    when rng is given."""
    cases = []
    for lam in lams:
        f = logistic_f(lam, *abc)
        fw = logistic_f(lam, *width[:3])
        for H in hs:
            eps = rng.normal(size=2) if rng is not None else np.zeros(2)
            cases.append({
                "H_over_R": float(H), "g": 1.0, "P": 1.0, "lam": lam, "R_over_d": 40,
                "stencil": "x", "bands": 1000, "bands_used": 1000, "replicas": 16,
                "R_H_over_R": {"value": 1.0 - f * H ** 2.5 + SE_R * eps[0], "stderr": SE_R},
                "W_H_over_R": {"value": fw * H ** width[3] + SE_W * eps[1], "stderr": SE_W},
                "Omega_H0": {"value": 1.0, "stderr": 0.0},
                "fraction_open": 1.0, "fraction_closed": 0.0, "fraction_bottom": 0.0,
                "seconds": 0.1,
            })
    return cases


def transitions(lams=LAMS, hs=np.arange(0.1, 0.8, 0.01), n=16000.0, counts=None, **law):
    """A summary "transitions" record: per lam, rows of open-band counts from the axial law.
    counts(p, n) -> k; default the exact expectation n p (not an integer)."""
    counts = counts or (lambda p, n: n * p)
    out = []
    for lam in lams:
        rows = []
        for j, H in enumerate(hs):
            k = float(counts(p_axial(lam, H, **law), n))
            rows.append({"row": j, "H_over_R": float(H), "n_open": k, "n_bands": n,
                         "fraction_open": k / n, "stderr": None})
        out.append({"lam": lam, "H_star": None, "rows": rows})
    return {"lams": out}


def stub_cases(lams=LAMS):
    """One grid case per lam without counts: the lams exist, the data are in transitions."""
    return [{"H_over_R": 0.3, "lam": lam, "fraction_open": None} for lam in lams]


def covered(res, name, truth):
    lo, hi = res.intervals[name]
    return lo <= truth <= hi


# ------------------------------------------------------------------ logistic_f

def test_logistic_limits_exact():
    assert logistic_f(0.0, A, B, C) == A
    assert logistic_f(0, A, B, C) == A
    assert logistic_f(math.inf, A, B, C) == A + B
    assert logistic_f("inf", A, B, C) == A + B
    # exact even where a float evaluation of exp(-(ln lam + c)) would over/underflow
    assert logistic_f(0.0, A, B, 800.0) == A
    assert logistic_f("inf", A, B, -800.0) == A + B
    arr = logistic_f(np.array([0.0, 1.0, np.inf]), A, B, C)
    assert arr.shape == (3,)
    assert arr[0] == A and arr[2] == A + B
    assert arr[1] == pytest.approx(A + B * special.expit(C), rel=1e-15)
    mixed = logistic_f([0.01, "inf", 0], A, B, C)
    assert mixed[1] == A + B and mixed[2] == A
    assert np.all(np.isfinite(logistic_f(np.array([1e-300, 1e300]), A, B, C)))
    with pytest.raises(FitError):
        logistic_f(-1.0, A, B, C)
    with pytest.raises(FitError):
        logistic_f(float("nan"), A, B, C)


# ------------------------------------------------------------------ position

def test_position_exact_data_recovers_parameters():
    res = fit_position(make_cases())
    for name, truth in (("a", A), ("b", B), ("c", C)):
        assert res.params[name] == pytest.approx(truth, abs=1e-6)
    assert res.reduced_chi2 < 1e-10 and res.collapse_rms < 1e-8
    assert res.confidence == 0.95
    assert res.n_points == len(LAMS) * len(HS) and res.dof == res.n_points - 3
    assert res.extra["f_per_lambda"]["inf"] == pytest.approx(A + B, abs=1e-6)


def test_position_lambda_zero_enters_exactly():
    # lam = 0 pins f = a exactly; with lam = 0 and inf the two plateaus are data points
    res = fit_position(make_cases(lams=[0.0, 0.1, 1.0, "inf"]))
    assert res.params["a"] == pytest.approx(A, abs=1e-6)
    assert res.params["a"] + res.params["b"] == pytest.approx(A + B, abs=1e-6)
    assert res.params["c"] == pytest.approx(C, abs=1e-6)


def test_position_interval_coverage_over_seeds():
    # 95 % intervals over 20 independent seeds. If the intervals are right, the number of
    # misses is Binomial(20, 0.05): P(more than 3 misses) = 1.6 %. Requiring >= 17 of 20 is
    # therefore a real check (a 68 % interval would pass it with probability ~8 %, at most
    # 1 in 12), and the fixed seeds make it deterministic.
    hits = {"a": 0, "b": 0, "c": 0}
    for seed in range(20):
        res = fit_position(make_cases(np.random.default_rng(seed)))
        for name, truth in (("a", A), ("b", B), ("c", C)):
            hits[name] += covered(res, name, truth)
        assert 0.2 < res.reduced_chi2 < 3.0          # stderrs are the true noise
    assert all(h >= 17 for h in hits.values()), hits


def test_position_single_lambda_not_identifiable():
    with pytest.raises(FitError, match="not identifiable"):
        fit_position(make_cases(lams=[1.0]))
    with pytest.raises(FitError, match="not identifiable"):
        fit_position(make_cases(lams=[0.0, "inf"]))


def test_position_too_few_points():
    with pytest.raises(FitError, match="need at least 4"):
        fit_position(make_cases(lams=[0.1, 1.0, 10.0], hs=[0.3]))


def test_position_only_open_cases_with_rh_enter():
    cases = make_cases()
    # a closed case with a wild R_H and a case without R_H must both be ignored
    cases.append(dict(cases[0], fraction_open=0.1, R_H_over_R={"value": 0.0, "stderr": 0.0}))
    cases.append(dict(cases[1], R_H_over_R=None))
    res = fit_position(cases)
    assert res.n_points == len(LAMS) * len(HS)
    assert res.params["a"] == pytest.approx(A, abs=1e-6)


def test_zero_stderr_uses_floor():
    cases = make_cases(np.random.default_rng(3))
    for case in cases:
        case["R_H_over_R"]["stderr"] = 0.0
    res = fit_position(cases)
    assert all(math.isfinite(v) for v in res.params.values())
    assert all(math.isfinite(x) for iv in res.intervals.values() for x in iv)
    # noise 0.003 against the floor 0.001: chi2/dof ~ 9, and the Birge factor widens intervals
    assert res.reduced_chi2 == pytest.approx((SE_R / STDERR_FLOOR) ** 2, rel=0.6)
    assert covered(res, "c", C)


@pytest.mark.parametrize("mutate, msg", [
    (lambda c: c["R_H_over_R"].update(value=float("nan")), "finite"),
    (lambda c: c["R_H_over_R"].update(stderr=float("inf")), "finite"),
    (lambda c: c["R_H_over_R"].update(stderr=-0.1), ">= 0"),
    (lambda c: c.update(H_over_R=float("inf")), "finite"),
    (lambda c: c.update(lam="nan"), "lam"),
    (lambda c: c.update(lam=-1.0), "lam"),
])
def test_non_finite_input_raises(mutate, msg):
    cases = make_cases()
    mutate(cases[4])
    with pytest.raises(FitError, match=msg):
        fit_position(cases)


# ------------------------------------------------------------------ width

def test_width_exact_recovers_own_logistic_and_beta():
    # (a) the brief's values, exact data over lam in {0.01 .. 100, inf}, H/R in 0.1 .. 0.6.
    # A stderr below the floor is fine: exact data have zero residuals whatever the weights.
    truth = {"a_W": 0.02, "b_W": -0.008, "c_W": 0.5, "beta": BETA}
    cases = make_cases(hs=np.linspace(0.1, 0.6, 11), width=tuple(truth.values()))
    res = fit_width(cases)
    for name, value in truth.items():
        assert res.params[name] == pytest.approx(value, rel=1e-6), name
    assert res.collapse_rms < 1e-8 and res.n_points == len(cases)
    assert res.param_names == ["a_W", "b_W", "c_W", "beta"] and res.dof == len(cases) - 4
    for per in res.extra["beta_per_lambda"].values():
        assert per["beta"] == pytest.approx(BETA, rel=1e-6)
    # its own logistic, not the position law's: f_W(inf) = a_W + b_W
    assert res.extra["f_W_per_lambda"]["inf"] == pytest.approx(0.012, rel=1e-6)


def test_width_noisy_intervals_cover_truth():
    # (a) with Gaussian noise of the stated stderr: each 95 % interval covers the truth in
    # >= 17 of 20 seeds (the binomial argument of the position coverage test).
    hits = dict.fromkeys(("a_W", "b_W", "c_W", "beta"), 0)
    truth = dict(zip(hits, (AW, BW, CW, BETA)))
    for seed in range(20):
        res = fit_width(make_cases(np.random.default_rng(100 + seed),
                                   hs=np.linspace(0.1, 0.6, 11)))
        for name in hits:
            hits[name] += covered(res, name, truth[name])
        assert 0.3 < res.reduced_chi2 < 2.5
    assert all(h >= 17 for h in hits.values()), hits


def _transition_width_cases(corrupt=1.3):
    """Width cases whose open fraction crosses 1/2 at a known H_star(lam), with W corrupted
    (x corrupt) above kappa H_star: what the exclusion rule must leave out. lam = 1 takes its
    H_star from a transitions record (0.40, below the grid's 0.497) and "inf" never closes."""
    hs = np.round(np.arange(0.1, 0.6001, 0.025), 10)
    grid_star = {0.01: 0.457, 0.1: 0.477, 1.0: 0.497, 10.0: 0.517, 100.0: 0.537, "inf": None}
    used_star = {**grid_star, 1.0: 0.40}
    cases, expect_kept, left_out = [], 0, {}
    for lam in LAMS:
        fw = logistic_f(lam, AW, BW, CW)
        hstar, cut = grid_star[lam], used_star[lam]
        left_out[lam] = {"not_open": [], "above_cutoff": []}
        for H in hs:
            fo = 1.0 if hstar is None else min(1.0, max(0.0, 0.5 + (hstar - H) / 0.2))
            bad = cut is not None and H > WIDTH_EXCLUSION * cut
            expect_kept += not bad
            if bad:
                left_out[lam]["not_open" if fo < 0.5 else "above_cutoff"].append(float(H))
            w = fw * H ** BETA * (corrupt if bad else 1.0)
            cases.append({"H_over_R": float(H), "lam": lam, "fraction_open": fo,
                          "W_H_over_R": {"value": w, "stderr": SE_W}})
    tr = {"lams": [{"lam": 1.0, "H_star": {"value": 0.40, "interval": [0.39, 0.41]},
                    "rows": []}]}
    return {"scenario": "width-transition", "cases": cases, "transitions": tr}, left_out, \
        expect_kept


def test_width_exclusion_drops_exactly_the_points_near_the_transition():
    # (b) with the rule the fit sees only clean points and recovers the truth exactly
    summary, left_out, expect_kept = _transition_width_cases()
    res = fit_width(summary)
    assert res.n_points == expect_kept
    for name, value in (("a_W", AW), ("b_W", BW), ("c_W", CW), ("beta", BETA)):
        assert res.params[name] == pytest.approx(value, rel=1e-6), name
    hs = res.extra["H_star"]
    assert hs[1.0] == {"value": 0.40, "source": "transitions"}
    assert hs[0.01]["source"] == "grid" and hs[0.01]["value"] == pytest.approx(0.457, abs=1e-12)
    assert hs["inf"]["value"] is None and "no height cut" in hs["inf"]["note"]
    assert res.extra["kappa"] == WIDTH_EXCLUSION
    assert res.extra["left_out"] == left_out
    assert all(lo["above_cutoff"] for lam, lo in left_out.items() if lam != "inf")
    # the sensitivity table: kappa = 0.7 keeps a subset of the clean points (exact), 0.9 and
    # 1.0 let corrupted open points in (beta moves)
    sens = {row["kappa"]: row for row in res.extra["kappa_sensitivity"]}
    assert sens[0.7]["beta"] == pytest.approx(BETA, rel=1e-6)
    assert sens[0.8]["beta"] == pytest.approx(BETA, rel=1e-6)
    assert abs(sens[1.0]["beta"] - BETA) > 0.01
    assert sens[0.7]["n_points"] < sens[0.8]["n_points"] < sens[0.9]["n_points"]


@pytest.mark.parametrize("exclusion", [None, 10.0])
def test_width_without_exclusion_is_biased(exclusion):
    # (b) the same data with no height cut (only the open requirement): beta is off
    summary, _, expect_kept = _transition_width_cases()
    res = fit_width(summary, exclusion=exclusion)
    assert res.n_points > expect_kept
    assert abs(res.params["beta"] - BETA) > 0.01


def test_width_does_not_need_position():
    cases = make_cases(np.random.default_rng(5), hs=np.linspace(0.1, 0.6, 11))
    for case in cases:
        case["R_H_over_R"] = None
    out = fit_laws(cases)
    assert "need at least" in out["position"]["error"]
    assert "error" not in out["width"] and covered_json(out["width"], "beta", BETA)
    assert "position fit" in out["axial"]["error"]


def covered_json(entry, name, truth):
    lo, hi = entry["intervals"][name]
    return lo <= truth <= hi


def test_width_too_few_points_and_one_height():
    cases = make_cases()
    with pytest.raises(FitError, match="need at least 5"):
        fit_width(cases[:4])
    one_h = [c for c in cases if c["H_over_R"] == HS[2]]
    with pytest.raises(FitError, match="beta is not identifiable"):
        fit_width(one_h)
    with pytest.raises(FitError, match="not identifiable"):
        fit_width(make_cases(lams=[0.1, 1.0]))
    with pytest.raises(FitError, match="exclusion"):
        fit_width(cases, exclusion=-1.0)


# ------------------------------------------------------------------ axial

def binomial(rng):
    return lambda p, n: rng.binomial(int(n), p)


def beta_binomial(rng, replicas=40, concentration=20.0):
    """Counts of `replicas` replicas whose bands share a replica-level open probability
    (Beta around p): correlated bands, as one replica's bands are."""
    def counts(p, n):
        if p <= 0.0 or p >= 1.0:
            return n * p
        pr = rng.beta(p * concentration, (1.0 - p) * concentration, size=replicas)
        return rng.binomial(int(n) // replicas, pr).sum()
    return counts


def linear_ls_alpha(tr):
    """The pure least-squares answer on the linear scale (q_obs - p, every row alike), with
    the paper's f and started at the truth: the baseline the likelihood fit must beat."""
    H, q, g, f = [], [], [], []
    for gi, entry in enumerate(tr["lams"]):
        for row in entry["rows"]:
            H.append(row["H_over_R"])
            q.append(row["n_open"] / row["n_bands"])
            g.append(gi)
            f.append(logistic_f(entry["lam"], A, B, C))
    H, q, g, f = map(np.array, (H, q, g, f))

    def resid(x):
        return np.exp(-(f * np.maximum(H - x[2:][g], 0.0) / x[1]) ** x[0]) - q

    x0 = np.array([ALPHA, SIGMA] + [hc_of(lam) for lam in LAMS])
    return optimize.least_squares(resid, x0, x_scale="jac", xtol=1e-12, ftol=1e-12).x[0]


def test_axial_exact_counts_recover_parameters():
    # (c) k = N p exactly (not integers), rows at the lattice step 0.01 R over 3-4 decades
    res = fit_axial(stub_cases(), PAPER_F, transitions=transitions())
    assert res.params["alpha"] == pytest.approx(ALPHA, rel=1e-6)
    assert res.params["sigma"] == pytest.approx(SIGMA, rel=1e-6)
    for lam in LAMS:
        assert res.params["H_c"][lam] == pytest.approx(hc_of(lam), abs=1e-6)
    assert set(res.intervals["H_c"]) == set(LAMS)
    assert res.extra["phi"] == 1.0 and res.collapse_rms < 1e-6
    for lam, per in res.extra["per_lambda"].items():
        assert per["source"] == "transitions"
        assert per["decades"] > 2.5 and per["n_decaying"] >= 20
        # the plateau edge is the last row with k/N >= 0.99, and the fit starts there
        assert per["n_fitted"] == per["n_rows"] - round((per["plateau_edge_H"] - 0.1) / 0.01)


def test_axial_grid_cases_with_huge_counts():
    # (c) the same law from grid cases: k = round(fraction_open N), N = bands_used x replicas
    hs = np.arange(0.1, 0.8, 0.01)
    cases = [{"H_over_R": float(H), "lam": lam, "fraction_open": p_axial(lam, H),
              "bands": 10**9, "bands_used": None if lam == "inf" else 10**5, "replicas": 10**4}
             for lam in LAMS for H in hs]
    res = fit_axial(cases, PAPER_F)
    assert res.params["alpha"] == pytest.approx(ALPHA, rel=1e-4)
    assert res.params["sigma"] == pytest.approx(SIGMA, rel=1e-4)
    for lam in LAMS:
        assert res.params["H_c"][lam] == pytest.approx(hc_of(lam), abs=1e-4)
        assert res.extra["per_lambda"][lam]["source"] == "grid"


def test_axial_binomial_counts_within_intervals():
    # (c) binomially sampled counts: the 95 % intervals cover the truth in >= 17 of 20 seeds
    # (alpha, sigma) and in >= 90 % of all 120 (seed, lam) H_c intervals; no overdispersion
    hits = {"alpha": 0, "sigma": 0}
    hits_hc = 0
    for seed in range(20):
        rng = np.random.default_rng(300 + seed)
        res = fit_axial(stub_cases(), PAPER_F, transitions=transitions(
            hs=np.arange(0.1, 0.8, 0.02), n=4000.0, counts=binomial(rng)))
        for name, truth in (("alpha", ALPHA), ("sigma", SIGMA)):
            hits[name] += covered(res, name, truth)
        lo_hi = res.intervals["H_c"]
        hits_hc += sum(lo_hi[lam][0] <= hc_of(lam) <= lo_hi[lam][1] for lam in LAMS)
        assert res.extra["phi"] < 1.3
    assert all(h >= 17 for h in hits.values()) and hits_hc >= 108, (hits, hits_hc)


def test_axial_propagates_position_uncertainty():
    pos = fit_position(make_cases(np.random.default_rng(11)))
    tr = transitions(n=4000.0, counts=binomial(np.random.default_rng(12)))
    fixed = fit_axial(stub_cases(), PAPER_F, transitions=tr)
    prop = fit_axial(stub_cases(), pos, transitions=tr)
    assert prop.extra["propagated_position_uncertainty"]
    assert not fixed.extra["propagated_position_uncertainty"]
    assert prop.stderr["sigma"] > 1.2 * fixed.stderr["sigma"]


def test_axial_tail_carries_weight():
    # (d) rows with precise counts in the tail (p < 0.03: 10^6 bands) and noisy ones in the
    # bulk (400 bands): the tail determines alpha. The likelihood fit weighs each row by its
    # counts and recovers alpha within its interval; linear least squares weighs every row
    # alike, is driven by the noisy bulk and misses by several times more.
    err_lik, err_ls, hits = [], [], 0
    for seed in range(8):
        rng = np.random.default_rng(600 + seed)
        tr = transitions()
        for entry in tr["lams"]:
            for row in entry["rows"]:
                p = p_axial(entry["lam"], row["H_over_R"])
                row["n_bands"] = 1e6 if p < 0.03 else 400.0
                row["n_open"] = float(rng.binomial(int(row["n_bands"]), p))
        res = fit_axial(stub_cases(), PAPER_F, transitions=tr)
        hits += covered(res, "alpha", ALPHA)
        err_lik.append(abs(res.params["alpha"] - ALPHA))
        err_ls.append(abs(linear_ls_alpha(tr) - ALPHA))
    assert hits >= 7
    assert np.mean(err_lik) < 0.5 * np.mean(err_ls), (err_lik, err_ls)
    # A tail that disagrees with the bulk (rows with p < 0.03 from alpha = 3.4, exact counts):
    # the likelihood answer follows the tail, the linear one hardly sees it.
    tr = transitions()
    for entry in tr["lams"]:
        for row in entry["rows"]:
            if p_axial(entry["lam"], row["H_over_R"]) < 0.03:
                row["n_open"] = row["n_bands"] * p_axial(entry["lam"], row["H_over_R"], alpha=3.4)
    assert fit_axial(stub_cases(), PAPER_F, transitions=tr).params["alpha"] > 3.1
    assert linear_ls_alpha(tr) < 3.0


def test_axial_overdispersion_widens_intervals():
    # (e) replica-correlated (beta-binomial) counts: phi > 1 and the intervals widen by
    # sqrt(phi) against binomial counts of the same size
    for seed in range(3):
        rng = np.random.default_rng(400 + seed)
        kw = dict(hs=np.arange(0.1, 0.8, 0.02), n=4000.0)
        over = fit_axial(stub_cases(), PAPER_F, transitions=transitions(
            counts=beta_binomial(rng), **kw))
        plain = fit_axial(stub_cases(), PAPER_F, transitions=transitions(
            counts=binomial(rng), **kw))
        assert over.extra["phi"] > 2.0 and plain.extra["phi"] < 1.3
        assert over.stderr["alpha"] > 1.4 * plain.stderr["alpha"]
        assert over.stderr["alpha"] == pytest.approx(
            math.sqrt(over.extra["phi"] / plain.extra["phi"]) * plain.stderr["alpha"], rel=0.3)


def test_axial_row_rule_leaves_out_lower_plateau():
    # lower plateau rows (below the plateau edge) do not enter: corrupting them changes nothing
    tr = transitions()
    base = fit_axial(stub_cases(), PAPER_F, transitions=tr)
    for entry in tr["lams"]:
        edge = base.extra["per_lambda"][entry["lam"]]["plateau_edge_H"]
        for row in entry["rows"]:
            if row["H_over_R"] < edge - 1e-9:
                row["n_open"] = 0.993 * row["n_bands"]
    again = fit_axial(stub_cases(), PAPER_F, transitions=tr)
    assert again.params == base.params and again.n_points == base.n_points


def test_axial_transitions_and_grid_mix():
    # lam with transitions rows use them; the others use the grid; an unmatched one is reported
    hs = np.arange(0.1, 0.8, 0.01)
    cases = [{"H_over_R": float(H), "lam": lam, "fraction_open": p_axial(lam, H),
              "bands_used": 10**5, "replicas": 10**4} for lam in LAMS[:4] for H in hs]
    cases += stub_cases(LAMS[4:])
    tr = transitions(lams=LAMS[3:])
    tr["lams"].append({"lam": 7.0, "H_star": None, "rows": []})
    res = fit_axial({"cases": cases, "transitions": tr}, PAPER_F)
    sources = {lam: v["source"] for lam, v in res.extra["per_lambda"].items()}
    assert sources == {0.01: "grid", 0.1: "grid", 1.0: "grid", 10.0: "transitions",
                       100.0: "transitions", "inf": "transitions"}
    assert res.extra["unmatched_transitions"] == ["7.0"]
    assert res.params["alpha"] == pytest.approx(ALPHA, rel=1e-4)


def test_axial_no_decay_is_a_lower_bound():
    tr = transitions()
    tr["lams"].append({"lam": 1000.0, "H_star": None, "rows": [
        {"row": j, "H_over_R": 0.1 + 0.01 * j, "n_open": 16000, "n_bands": 16000,
         "fraction_open": 1.0, "stderr": None} for j in range(5)]})
    res = fit_axial(stub_cases(LAMS + [1000.0]), PAPER_F, transitions=tr)
    assert res.extra["H_c_lower_bound"] == {1000.0: pytest.approx(0.14)}
    assert 1000.0 not in res.params["H_c"]
    with pytest.raises(FitError, match="no decay"):
        fit_axial(stub_cases([1000.0]), PAPER_F, transitions=tr)


def test_axial_failures():
    # too few rows for 2 + m parameters
    short = transitions(lams=[1.0], hs=np.array([0.25, 0.3]))
    with pytest.raises(FitError, match="need at least"):
        fit_axial(stub_cases([1.0]), PAPER_F, transitions=short)
    # a step at one height: alpha runs to its upper bound
    step = {"lams": [{"lam": 1.0, "H_star": None, "rows": [
        {"H_over_R": 0.1 * j, "n_open": 1000.0 if j <= 3 else 0.0, "n_bands": 1000.0}
        for j in range(1, 8)]}]}
    with pytest.raises(FitError, match="bound|constrain|no decay to fit"):
        fit_axial(stub_cases([1.0]), PAPER_F, transitions=step)
    with pytest.raises(FitError, match="fit_position"):
        fit_axial(stub_cases(), {"a": A}, transitions=transitions())


# ------------------------------------------------------------------ fit_laws / fit_dir

def _no_nan(text):
    def bad(name):
        raise AssertionError(f"non-finite constant {name} in fits.json")
    return json.loads(text, parse_constant=bad)


def _summary(rng):
    """A whole run: R_H, W_H and open-band counts from the three laws, with noise; lam = 10
    and 100 refined in a transitions record."""
    hs = np.round(np.arange(0.1, 0.8, 0.025), 10)
    cases = []
    for lam in LAMS:
        f, fw = logistic_f(lam, A, B, C), logistic_f(lam, AW, BW, CW)
        for H in hs:
            p = p_axial(lam, H)
            cases.append({
                "H_over_R": float(H), "lam": lam, "bands": 2000, "bands_used": 2000,
                "replicas": 8, "fraction_open": rng.binomial(16000, p) / 16000,
                "R_H_over_R": {"value": 1.0 - f * H ** 2.5 + SE_R * rng.normal(),
                               "stderr": SE_R},
                "W_H_over_R": {"value": fw * H ** BETA + SE_W * rng.normal(), "stderr": SE_W},
                "Omega_H0": {"value": p, "stderr": 0.0}})
    tr = transitions(lams=[10.0, 100.0], counts=binomial(rng))
    tr["lams"][0]["H_star"] = {"value": 0.31, "interval": [0.30, 0.32]}
    return {"scenario": "synthetic", "cases": cases, "transitions": tr}


def test_fit_dir_round_trip(tmp_path):
    # (f) every law fitted, the file is plain finite JSON and reads back equal
    summary = _summary(np.random.default_rng(7))
    for case in summary["cases"][:3]:        # a few nulls, as real runs have
        case["W_H_over_R"] = None
        case["fraction_open"] = None
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    out = fit_dir(tmp_path)
    loaded = _no_nan((tmp_path / "fits.json").read_text())
    assert loaded == out
    assert loaded["scenario"] == "synthetic" and loaded["n_cases"] == len(summary["cases"])
    for law in ("position", "width", "axial"):
        assert "error" not in loaded[law], loaded[law]
        assert loaded[law]["confidence"] == 0.95
    assert set(loaded["axial"]["params"]["H_c"]) == {"0.01", "0.1", "1.0", "10.0", "100.0", "inf"}
    assert loaded["axial"]["extra"]["per_lambda"]["10.0"]["source"] == "transitions"
    assert loaded["width"]["extra"]["H_star"]["10.0"]["source"] == "transitions"
    assert loaded["width"]["extra"]["H_star"]["1.0"]["source"] == "grid"
    assert loaded["width"]["extra"]["kappa"] == WIDTH_EXCLUSION
    assert sorted(os.listdir(tmp_path)) == ["fits.json", "summary.json"]   # no temp left


def test_fit_laws_records_errors_without_nan(tmp_path):
    cases = make_cases(lams=[1.0])
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "one-lam", "cases": cases}))
    out = fit_dir(tmp_path)
    _no_nan((tmp_path / "fits.json").read_text())
    assert "not identifiable" in out["position"]["error"]
    assert "not identifiable" in out["width"]["error"]
    assert "position fit" in out["axial"]["error"]
    with pytest.raises(FitError):
        fit_laws(cases, strict=True)
    with pytest.raises(FitError, match="no summary.json"):
        fit_dir(tmp_path / "nowhere")


def _bad_row(s):
    s["transitions"]["lams"][0]["rows"][3]["n_open"] = 1e9


def _bad_star(s):
    s["transitions"]["lams"][0]["H_star"] = {"value": "high"}


def _no_replicas(s):
    del s["cases"][5]["replicas"]


def _bad_fraction(s):
    s["cases"][5]["fraction_open"] = 1.5


def _bad_transitions(s):
    s["transitions"] = [1, 2]


@pytest.mark.parametrize("mutate, msg", [
    (_bad_row, "n_open"), (_bad_star, "H_star"), (_no_replicas, "replicas"),
    (_bad_fraction, "fraction_open"), (_bad_transitions, "transitions"),
])
def test_bad_input_is_a_one_line_fit_error(mutate, msg):
    # (f) malformed input: strict raises a one-line FitError; otherwise it is recorded
    summary = _summary(np.random.default_rng(8))
    mutate(summary)
    with pytest.raises(FitError, match=msg) as info:
        fit_laws(summary, strict=True)
    assert "\n" not in str(info.value)
    out = fit_laws(summary)
    json.dumps(out, allow_nan=False)
    assert any("error" in out[law] for law in ("width", "axial"))


def test_axial_leaves_out_a_lam_whose_grid_steps_over_the_decay():
    """One lam resolved row by row, another whose grid jumps from 1 straight to 0: the fit
    goes on with the first and reports the second's bracket instead of failing."""
    from taichi_shear.study.laws import fit_axial, fit_position

    alpha, sigma, hc = 2.8, 0.05, 0.6
    cases, rows = [], []
    for lam, f in ((0.01, 2.6), (1.0, 1.7), ("inf", 1.0)):
        for H in (0.1, 0.2, 0.3, 0.4):
            cases.append({"H_over_R": H, "lam": lam, "R_H_over_R": {
                "value": 1 - f * H ** 2.5, "stderr": 1e-4}, "fraction_open": 1.0,
                "bands_used": 1000, "replicas": 4})
    cases += [{"H_over_R": 0.5, "lam": 0.01, "fraction_open": 1.0, "bands_used": 1000,
               "replicas": 4}, {"H_over_R": 0.6, "lam": 0.01, "fraction_open": 0.0,
                                "bands_used": 1000, "replicas": 4}]
    pos = fit_position(cases)
    from taichi_shear.study.laws import logistic_f

    fi = logistic_f("inf", pos.params["a"], pos.params["b"], pos.params["c"])
    fl = logistic_f(1.0, pos.params["a"], pos.params["b"], pos.params["c"])
    trans = {"lams": []}
    for lam, f, h0 in (("inf", fi, hc), (1.0, fl, hc - 0.05)):
        rs = []
        for n in range(int(h0 * 100) - 1, int(h0 * 100) + 12):
            p = math.exp(-((f * max(n / 100 - h0, 0)) / sigma) ** alpha)
            rs.append({"row": n, "H_over_R": n / 100, "n_open": p * 1e8, "n_bands": 1e8})
        trans["lams"].append({"lam": lam, "rows": rs})
    res = fit_axial(cases, pos, transitions=trans)
    assert res.params["alpha"] == pytest.approx(alpha, rel=1e-3)
    assert set(res.params["H_c"]) == {1.0, "inf"} or set(map(str, res.params["H_c"])) == {"1.0", "inf"}
    assert list(res.extra["H_c_unresolved_step"].values()) == [[0.5, 0.6]]


def test_axial_shape_comes_from_the_resolved_lams():
    """Two lam decay over many rows, one over two rows: alpha and sigma come from the first
    two (exactly, from exact counts); the narrow lam's H_c is fitted with them held, and its
    interval carries their uncertainty."""
    from taichi_shear.study.laws import fit_axial, fit_position, logistic_f

    alpha, sigma = 2.8, 0.05
    cases = []
    for lam, f in ((0.01, 2.6), (1.0, 1.7), ("inf", 1.0)):
        for H in (0.1, 0.2, 0.3, 0.4):
            cases.append({"H_over_R": H, "lam": lam, "R_H_over_R": {
                "value": 1 - f * H ** 2.5, "stderr": 1e-4}, "fraction_open": 1.0,
                "bands_used": 1000, "replicas": 4})
    pos = fit_position(cases)
    a, b, c = (pos.params[k] for k in "abc")
    rng = np.random.default_rng(5)
    trans = {"lams": []}
    truth = {"inf": 0.6, 1.0: 0.55, 0.01: 0.4}
    for lam, rows_ in (("inf", 14), (1.0, 14), (0.01, 3)):
        f = logistic_f(lam, a, b, c)
        h0, rs = truth[lam], []
        step = 0.01 if rows_ > 3 else 0.03         # the narrow lam: two decaying rows
        for j in range(-1, rows_):
            H = round(h0 + step * j + 0.003, 6)
            p = math.exp(-((f * max(H - h0, 0)) / sigma) ** alpha)
            N = 1e6 * (1 + rng.random())
            rs.append({"row": j, "H_over_R": H, "n_open": p * N, "n_bands": N})
        trans["lams"].append({"lam": lam, "rows": rs})
    res = fit_axial(cases, pos, transitions=trans)
    per = res.extra["per_lambda"]
    assert per["inf"]["shape"] and per[1.0]["shape"] and not per[0.01]["shape"]
    assert res.params["alpha"] == pytest.approx(alpha, rel=1e-4)
    assert res.params["sigma"] == pytest.approx(sigma, rel=1e-4)
    for lam, h0 in truth.items():
        assert res.params["H_c"][lam] == pytest.approx(h0, abs=1e-5)
    assert "held" in res.extra["shape_from"] and res.extra["all_lam"]["alpha"]["value"] > 0
    lo, hi = res.intervals["H_c"][0.01]
    assert lo < truth[0.01] < hi
    # without the rule (every lam fixes the shape) the result is the joint fit
    joint = fit_axial(cases, pos, transitions=trans, min_decaying_rows=1, min_decades=0.0)
    assert all(v["shape"] for v in joint.extra["per_lambda"].values())


# --- the position fit against an independent least squares, and its small contracts ------------
def _noisy_unequal(seed=11):
    """Position data with noise and unequal stderrs (weights that matter)."""
    rng = np.random.default_rng(seed)
    cases = make_cases()
    for case in cases:
        se = float(rng.uniform(0.001, 0.01))
        case["R_H_over_R"] = {"value": case["R_H_over_R"]["value"] + se * rng.normal(),
                              "stderr": se}
    return cases


def test_position_fit_equals_scipys_curve_fit_with_the_same_weights():
    """a, b, c, their stderrs and intervals are scipy.optimize.curve_fit's on 1 - R_H/R =
    f(lam) (H/R)^(5/2) with sigma = the stderrs (covariance scaled by max(1, reduced chi2)),
    with Student-t intervals; f fitted freely per lam is the weighted slope through 0."""
    from scipy import stats

    from taichi_shear.study.laws.logistic import parse_lam

    cases = _noisy_unequal()
    res = fit_position(cases)
    lam = np.array([parse_lam(c["lam"]) for c in cases])
    H = np.array([c["H_over_R"] for c in cases])
    y = np.array([1.0 - c["R_H_over_R"]["value"] for c in cases])
    se = np.array([c["R_H_over_R"]["stderr"] for c in cases])
    popt, pcov = optimize.curve_fit(lambda X, a, b, c: logistic_f(X[0], a, b, c) * X[1] ** 2.5,
                                    np.vstack([lam, H]), y, p0=[2.5, -1.5, 1.0], sigma=se,
                                    absolute_sigma=True, check_finite=False)
    dof = len(y) - 3
    red = float(np.sum(((logistic_f(lam, *popt) * H ** 2.5 - y) / se) ** 2) / dof)
    assert res.reduced_chi2 == pytest.approx(red, rel=1e-6)
    err = np.sqrt(np.diag(pcov) * max(1.0, red))
    q = stats.t.ppf(0.975, dof)
    for k, name in enumerate("abc"):
        assert res.params[name] == pytest.approx(popt[k], rel=1e-6)
        assert res.stderr[name] == pytest.approx(err[k], rel=1e-4)
        lo, hi = res.intervals[name]
        assert (lo, hi) == pytest.approx((popt[k] - q * err[k], popt[k] + q * err[k]), rel=1e-4)
    for key, free in res.extra["f_free_per_lambda"].items():
        idx = [i for i, c in enumerate(cases) if str(c["lam"]) == key or
               (key != "inf" and c["lam"] != "inf" and float(key) == float(c["lam"]))]
        x, w = H[idx] ** 2.5, 1.0 / se[idx]
        assert free["value"] == pytest.approx(np.sum(x * y[idx] * w ** 2) / np.sum((x * w) ** 2),
                                              rel=1e-12)
        assert free["stderr"] == pytest.approx(1.0 / np.sqrt(np.sum((x * w) ** 2)), rel=1e-12)
        assert free["n_points"] == len(idx) == len(HS)


def test_position_refusals_name_what_is_missing():
    with pytest.raises(FitError, match=r"all 6 open cases are at one lam = 1\.0; b and c of "
                                       r"f\(lam\) are not identifiable"):
        fit_position(make_cases(lams=[1.0]))
    # every lam on the upper plateau of the logistic: c is not fixed by the data
    with pytest.raises(FitError, match=r"the data do not constrain c \(rank-deficient Jacobian\); "
                                       r"f\(lam\) is nearly flat over the data's lam = 10000000\.0, "
                                       r".*, inf \(c = [-+.e0-9]+\), so a, b, c cannot be "
                                       r"separated$"):
        fit_position(make_cases(lams=[1e7, 1e8, 1e9, "inf"]))


def test_least_squares_contracts():
    from taichi_shear.study.laws.least_squares import (check_confidence, finish_fit, need_points,
                                                       raw_covariance)

    need_points(4, 3, "w")                                # one degree of freedom is enough
    with pytest.raises(FitError, match=r"^w: 3 usable point\(s\) for 3 parameter\(s\); need at least 4$"):
        need_points(3, 3, "w")
    for bad in (0.0, 1.0, -0.5, 1.5):
        with pytest.raises(FitError, match=r"^confidence must be in \(0, 1\) \(got "):
            check_confidence(bad)
    check_confidence(0.5)
    J = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 1.0], [3.0, 3.0, 0.0], [1.0, 1.0, 2.0]])
    with pytest.raises(FitError, match=r"w: the data do not constrain a, b \(rank-deficient"):
        raw_covariance(J, ["a", "b", "c"], "w")
    J = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]])
    np.testing.assert_allclose(raw_covariance(J, ["a", "b"], "w"), np.linalg.inv(J.T @ J))
    resid = np.array([1.0, -1.0, 2.0])
    with pytest.raises(FitError, match="non-finite parameters or covariance"):
        finish_fit("w", ["a"], np.array([1.0]), np.array([[np.nan]]), resid, resid,
                   confidence=0.95)
    with pytest.raises(FitError, match="non-finite parameters or covariance"):
        finish_fit("w", ["a"], np.array([np.inf]), np.array([[1.0]]), resid, resid,
                   confidence=0.95)


def test_logistic_contracts():
    from taichi_shear.study.laws.logistic import c_grid, parse_lam

    for text in ("inf", "+inf", "Infinity", " +infinity "):
        assert parse_lam(text) == math.inf
    for bad in (True, False, None, "x", -1.0, float("nan"), [1]):
        with pytest.raises(FitError, match=r"^lam must be a number >= 0 or 'inf' \(got .*\)$"):
            parse_lam(bad)
    with pytest.raises(FitError, match=r"logistic_f: c must be finite \(got nan\)"):
        logistic_f(1.0, 1.0, 1.0, float("nan"))
    with pytest.raises(FitError, match=r"^logistic_f: lam must be >= 0 \(got NaN or a negative"):
        logistic_f(np.array([1.0, -1.0]), 1.0, 1.0, 1.0)
    # the grid of c: the data's ln lam range plus 4 e-folds each side, 241 points
    grid = c_grid(np.array([0.0, 0.01, 1.0, 100.0, math.inf]))
    assert len(grid) == 241
    assert grid[0] == pytest.approx(-math.log(100.0) - 4.0) and \
        grid[-1] == pytest.approx(-math.log(0.01) + 4.0)


# ------------------------------------------------------------------ width: the parts

def _width_cases(values, hs=(0.1, 0.2, 0.4), beta=BETA, se=SE_W):
    """Exact width cases W = A(lam) H^beta from {lam: A} (every case open)."""
    return [{"H_over_R": float(h), "lam": lam, "fraction_open": 1.0,
             "W_H_over_R": {"value": a * h ** beta, "stderr": se}}
            for lam, a in values.items() for h in hs]


def test_width_starts_from_every_local_minimum_of_the_c_grid():
    """Prefactors that rise (lam 0.1 -> 1) and fall (lam 10 -> 100): a logistic fits either
    step, so the grid of c has two local minima and the fit starts from both (a rise, b_W > 0,
    and a fall, b_W < 0), each with the common beta of the exact data."""
    from taichi_shear.study.laws.summary import collect_points
    from taichi_shear.study.laws.width import _starts

    cases = _width_cases(dict(zip([0.01, 0.1, 1.0, 10.0, 100.0, 1000.0], [1, 1, 2, 2, 1, 1])))
    pts = collect_points(cases, "W_H_over_R", open_only=False, min_open_fraction=0.0,
                         floor=STDERR_FLOOR)
    starts = _starts(pts, np.log(pts.H), np.log(pts.y), pts.y / pts.sig)
    assert len(starts) == 2
    rise = next(s for s in starts if s[1] > 0)
    fall = next(s for s in starts if s[1] < 0)
    assert math.log(0.01) < -rise[2] < math.log(1.0)        # the step at lam = 1/e^c
    assert math.log(10.0) < -fall[2] < math.log(1000.0)
    for s in starts:
        assert s[3] == pytest.approx(BETA, rel=1e-9)


def test_width_residuals_and_per_lam_lines_are_those_of_the_fitted_law():
    """rms_residual is the RMS of W - f_W(lam) H^beta at the fitted parameters (0 for exact
    data); each lam's free log-log line is the weighted least-squares line of ln W on ln H
    (weights W / sigma), its interval beta +- t(dof) se with se scaled by max(1, reduced chi2)."""
    from scipy import stats

    exact = fit_width(make_cases(hs=np.linspace(0.1, 0.6, 11)))
    assert exact.rms_residual < 1e-10
    cases = make_cases(np.random.default_rng(7), hs=np.linspace(0.1, 0.6, 11))
    res = fit_width(cases)
    p = res.params
    W = np.array([c["W_H_over_R"]["value"] for c in cases])
    H = np.array([c["H_over_R"] for c in cases])
    f = np.array([logistic_f(c["lam"], p["a_W"], p["b_W"], p["c_W"]) for c in cases])
    assert res.rms_residual == pytest.approx(float(np.sqrt(np.mean((W - f * H ** p["beta"]) ** 2))),
                                             rel=1e-9)
    assert res.rms_residual > 0.5 * SE_W
    for lam in LAMS:
        mine = [c for c in cases if c["lam"] == lam]
        h = np.log([c["H_over_R"] for c in mine])
        w = np.array([c["W_H_over_R"]["value"] for c in mine])
        coef, cov = np.polyfit(h, np.log(w), 1, w=w / SE_W, cov="unscaled")
        dof = len(mine) - 2
        red = float(np.sum(((np.polyval(coef, h) - np.log(w)) * w / SE_W) ** 2) / dof)
        se = math.sqrt(cov[0, 0] * max(1.0, red))
        q = stats.t.ppf(0.975, dof)
        per = res.extra["beta_per_lambda"][lam]
        assert per["beta"] == pytest.approx(coef[0], rel=1e-9)
        assert per["stderr"] == pytest.approx(se, rel=1e-9)
        assert per["reduced_chi2"] == pytest.approx(red, rel=1e-9)
        assert per["interval"] == [pytest.approx(coef[0] - q * se, rel=1e-9),
                                   pytest.approx(coef[0] + q * se, rel=1e-9)]
        assert per["n_points"] == len(mine)
        assert res.extra["f_W_per_lambda"][lam] == pytest.approx(
            logistic_f(lam, p["a_W"], p["b_W"], p["c_W"]), rel=1e-12)


def test_width_a_lam_with_one_point_has_f_w_but_no_line_of_its_own():
    truth = (AW, BW, CW)
    values = {lam: logistic_f(lam, *truth) for lam in (0.01, 1.0, 100.0, "inf")}
    cases = _width_cases(values, hs=(0.1, 0.2, 0.3, 0.4))
    cases += _width_cases({10.0: logistic_f(10.0, *truth)}, hs=(0.25,))
    res = fit_width(cases)
    assert res.extra["f_W_per_lambda"][10.0] == pytest.approx(logistic_f(10.0, *truth), rel=1e-6)
    assert 10.0 not in res.extra["beta_per_lambda"]
    assert set(res.extra["beta_per_lambda"]) == {0.01, 1.0, 100.0, "inf"}
    assert res.params["beta"] == pytest.approx(BETA, rel=1e-6)


def test_width_refusals_name_what_is_missing():
    cases = make_cases()
    one_h = [c for c in cases if c["H_over_R"] == HS[2]]
    with pytest.raises(FitError, match=rf"^width fit: all points at one H/R = "
                                       rf"{re.escape(repr(HS[2]))}; beta is not identifiable$"):
        fit_width(one_h)
    with pytest.raises(FitError, match=r"^width fit: usable cases only at lam = 0\.1, 1\.0; b and c "
                                       r"of f_W\(lam\) are not identifiable \(need >= 3 distinct "
                                       r"lam, at least one finite and > 0\)$"):
        fit_width(make_cases(lams=[0.1, 1.0]))
    # no lam dependence at all (b_W = 0): c_W is free, and the refusal says why
    flat = make_cases(hs=np.linspace(0.1, 0.6, 11), width=(0.2, 0.0, 0.5, BETA))
    with pytest.raises(FitError, match=r"^width fit: the data do not constrain .*c_W.* "
                                       r"\(rank-deficient Jacobian\); f_W\(lam\) is nearly flat "
                                       r"over the data's lam = 0\.01, 0\.1, 1\.0, 10\.0, 100\.0, "
                                       r"inf \(c_W = [^)]+\), so a_W, b_W, c_W cannot be "
                                       r"separated$"):
        fit_width(flat)


# ------------------------------------------------------------------ counts: the parts

def test_grid_counts_and_where_a_branch_starts():
    """A grid case's count is k = round(fraction_open N) of N = bands_used x replicas (bands
    where bands_used is null; one band and one replica are a count too); the branch of a lam
    starts at its last plateau row (k/N >= 0.99), at its first row when it has none, and a
    lam that never leaves the plateau has no branch."""
    from taichi_shear.study.laws.counts import LamCounts, _grid_counts, branch_start

    assert _grid_counts({"fraction_open": 0.7, "bands_used": 1, "replicas": 1}, 0) == (1.0, 1)
    assert _grid_counts({"fraction_open": 0.5, "bands_used": None, "bands": 3, "replicas": 2},
                        0) == (3.0, 6)
    assert _grid_counts({"fraction_open": None, "replicas": 2}, 0) is None
    for case, msg in (({"fraction_open": 0.5, "bands_used": 0, "replicas": 2},
                       "case 4: bands_used and replicas must be > 0 to count bands"),
                      ({"fraction_open": 0.5, "bands_used": 10},
                       "case 4: replicas must be a finite number (got None)"),
                      ({"fraction_open": 1.5, "bands_used": 10, "replicas": 1},
                       "case 4: fraction_open must be in [0, 1] (got 1.5)")):
        with pytest.raises(FitError, match="^" + re.escape(msg) + "$"):
            _grid_counts(case, 4)

    def lam(q):
        q = np.array(q, float)
        return LamCounts(1.0, 1.0, "grid", np.arange(q.size) * 0.1 + 0.1, q * 100, np.full(q.size, 100.0))

    assert branch_start(lam([0.9, 0.5, 0.1])) == 0
    assert branch_start(lam([1.0, 0.995, 0.99, 0.5, 0.1])) == 2
    assert branch_start(lam([0.5, 1.0, 0.2])) == 1          # the last plateau row
    assert branch_start(lam([1.0, 1.0, 0.99])) is None


def test_shape_starts_read_alpha_and_sigma_off_exact_counts():
    """From exact counts and H_c at its true value, the first start is the law itself: alpha
    the slope of ln(-ln(k/N)) against ln H~, sigma the median of H~ / (-ln(k/N))^(1/alpha);
    a row at the plateau edge (k/N = 0.99) or with no open band says nothing of the decay and
    does not enter; the second set of starts has H_c half a row step lower."""
    from taichi_shear.study.laws.counts import CountsModel, shape_starts

    f, alpha, sigma, hc = 1.3, 2.8, 0.3, 0.2
    H = np.round(np.arange(0.22, 0.8, 0.02), 10)
    p = np.exp(-(f * (H - hc) / sigma) ** alpha)
    N = np.full(H.size, 1e6)
    k = N * p
    H = np.concatenate([[0.205], H, [0.9]])       # an edge row off the law, and one at k = 0
    k = np.concatenate([[0.99e6], k, [0.0]])
    N = np.concatenate([[1e6], N, [1e6]])
    mod = CountsModel(H, k, N, np.full(H.size, f), np.zeros(H.size, int), 1)
    starts = shape_starts(mod, np.array([hc]), np.array([0.02]))
    assert starts[0][0] == pytest.approx(alpha, rel=1e-9)
    assert starts[0][1] == pytest.approx(sigma, rel=1e-9)
    assert starts[0][2] == hc
    # then the fixed alphas, each with its own sigma from the same rows
    fixed = [s for s in starts[:4]]
    assert [s[0] for s in fixed[1:]] == [1.5, 2.8, 5.0]
    for s in fixed[1:]:
        dec = (H > hc) & (k > 0) & (k / N < 0.99)
        want = np.median(f * (H[dec] - hc) / (-np.log(k[dec] / N[dec])) ** (1 / s[0]))
        assert s[1] == pytest.approx(want, rel=1e-12)
    assert len(starts) == 8 and all(s[2] == pytest.approx(hc - 0.01) for s in starts[4:])


# ------------------------------------------------------------------ result: JSON out

def test_jsonable_writes_plain_json_and_names_what_it_refuses():
    from taichi_shear.study.laws.result import json_key, jsonable

    assert json_key(1.0) == "1.0" and json_key("inf") == "inf" and json_key(0) == "0"
    value = {1.0: [np.float64(0.5), np.int64(3), np.bool_(True), None, "x", (1, 2.5)],
             "inf": np.array([1.0, 2.0]), "flag": False}
    out = jsonable(value, "fit")
    assert out == {"1.0": [0.5, 3, True, None, "x", [1, 2.5]], "inf": [1.0, 2.0],
                   "flag": False}
    assert [type(v) for v in out["1.0"][:3]] == [float, int, bool]
    assert json.loads(json.dumps(out, allow_nan=False)) == out
    for bad, where in (({"params": {"a": math.nan}}, "fit.params.a"),
                       ({"v": [1.0, np.float64(math.inf)]}, "fit.v[1]")):
        with pytest.raises(FitError, match="^" + re.escape(f"non-finite number at {where}: "
                                                            "refusing to write it") + "$"):
            jsonable(bad, "fit")
    with pytest.raises(FitError, match=r"^cannot serialise object at fit\.extra$"):
        jsonable({"extra": object()}, "fit")


def test_fit_result_json_holds_every_field_and_repr_leaves_out_the_matrix():
    res = FitResult(law="width", params={"beta": 0.5}, intervals={"beta": [0.4, 0.6]},
                    confidence=0.9, reduced_chi2=1.5, rms_residual=0.01, collapse_rms=0.02,
                    n_points=7, dof=3, stderr={"beta": 0.05}, param_names=("beta",),
                    covariance=np.array([[0.0025]]), method="by hand",
                    extra={1.0: {"n": np.int64(2)}})
    assert res.to_json() == {
        "law": "width", "params": {"beta": 0.5}, "intervals": {"beta": [0.4, 0.6]},
        "confidence": 0.9, "stderr": {"beta": 0.05}, "reduced_chi2": 1.5,
        "rms_residual": 0.01, "collapse_rms": 0.02, "n_points": 7, "dof": 3,
        "param_names": ["beta"], "covariance": [[0.0025]], "method": "by hand",
        "extra": {"1.0": {"n": 2}}}
    assert "covariance" not in repr(res) and "by hand" in repr(res)
    # a result built by hand (the paper's values): no dof, no covariance, nothing else
    assert PAPER_F.dof == 0 and PAPER_F.covariance is None and PAPER_F.method == ""
    assert PAPER_F.to_json()["covariance"] is None and PAPER_F.to_json()["dof"] == 0
    with pytest.raises(FitError, match=r"^non-finite number at width\.rms_residual: "):
        FitResult(law="width", params={}, intervals={}, confidence=0.95, reduced_chi2=1.0,
                  rms_residual=math.nan, collapse_rms=0.0, n_points=0).to_json()


# ------------------------------------------------------------------ summary: reading the input

def test_collect_points_floors_the_stderr_and_keys_each_lam_as_given():
    from taichi_shear.study.laws.summary import STDERR_FLOOR as floor
    from taichi_shear.study.laws.summary import as_case_list, collect_points

    assert floor == 1e-3          # the documented floor: 1e-3 R, far below any d/R of a run
    cases = [{"H_over_R": 0.2, "lam": 1, "fraction_open": 1.0, "W": {"value": 0.1, "stderr": 0.02}},
             {"H_over_R": 0.3, "lam": 1.0, "fraction_open": None, "W": {"value": 0.2}},
             {"H_over_R": 0.4, "lam": math.inf, "fraction_open": 0.2, "W": 0.3},
             {"H_over_R": 0.5, "lam": "Infinity", "W": {"value": 0.4, "stderr": 0.0}},
             {"H_over_R": 0.6, "lam": 0.5, "W": None},
             {"H_over_R": 0.7, "lam": 0.5, "W": {"value": None, "stderr": 1.0}}]
    pts = collect_points(cases, "W", open_only=False, min_open_fraction=0.5, floor=0.005)
    assert pts.H.tolist() == [0.2, 0.3, 0.4, 0.5]
    assert pts.sig.tolist() == [0.02, 0.005, 0.005, 0.005]     # a missing stderr is 0: floored
    assert pts.keys == [1, 1, "inf", "inf"]                   # the first spelling of a lam
    assert [k for k, _ in pts.groups()] == [1, "inf"]
    np.testing.assert_array_equal(pts.fo, [1.0, np.nan, 0.2, np.nan])
    opened = collect_points(cases, "W", open_only=True, min_open_fraction=0.5, floor=0.5)
    assert opened.H.tolist() == [0.2, 0.3, 0.5] and opened.sig.tolist() == [0.5, 0.5, 0.5]
    # the fits' default floor is that one
    noisy = make_cases(np.random.default_rng(3), hs=np.linspace(0.1, 0.6, 11))
    for case in noisy:
        case["W_H_over_R"]["stderr"] = 0.0
    assert fit_width(noisy).params == fit_width(noisy, floor=1e-3).params
    assert as_case_list({"cases": cases}) == cases and as_case_list(tuple(cases)) == cases


@pytest.mark.parametrize("cases, msg", [
    ({"runs": []}, "expected a list of cases or a summary dict with a 'cases' list"),
    ("x", "cases must be a list of dicts (got str)"),
    ([{"H_over_R": 0.2, "lam": 1.0}, 3], "case 1 is a int, not a dict"),
    ([{"H_over_R": 0.2}], "case 0: no 'lam'"),
    ([{"H_over_R": 0.0, "lam": 1.0}], "case 0: H_over_R must be > 0 (got 0.0)"),
    ([{"H_over_R": "0.2", "lam": 1.0}], "case 0: H_over_R must be a finite number (got '0.2')"),
    ([{"H_over_R": 0.2, "lam": 1.0, "W": {"value": 0.1, "stderr": "x"}}],
     "case 0: W.stderr must be a finite number (got 'x')"),
    ([{"H_over_R": 0.2, "lam": 1.0, "W": {"value": 0.1, "stderr": -0.1}}],
     "case 0: W.stderr must be >= 0 (got -0.1)"),
    ([{"H_over_R": 0.2, "lam": 1.0, "W": {"value": math.inf}}],
     "case 0: W.value must be a finite number (got inf)"),
    ([{"H_over_R": 0.2, "lam": 1.0, "W": True}], "case 0: W must be a finite number (got True)"),
])
def test_collect_points_refusals_name_the_case_and_the_field(cases, msg):
    from taichi_shear.study.laws.summary import collect_points

    with pytest.raises(FitError, match="^" + re.escape(msg) + "$"):
        collect_points(cases, "W", open_only=False, min_open_fraction=0.5, floor=1e-3)


def test_collect_points_refuses_a_floor_that_is_not_a_positive_number():
    from taichi_shear.study.laws.summary import collect_points

    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(FitError, match="^" + re.escape(
                f"stderr floor must be a finite number > 0 (got {bad!r})") + "$"):
            collect_points([], "W", open_only=False, min_open_fraction=0.5, floor=bad)


def test_read_transitions_reads_rows_and_h_star_and_names_what_is_wrong():
    from taichi_shear.study.laws.summary import read_transitions

    tr = {"lams": [{"lam": "inf", "H_star": {"value": 0.4, "interval": [0.3, 0.5]},
                    "rows": [{"H_over_R": 0.4, "n_open": 3, "n_bands": 10}]},
                   {"lam": 1.0, "H_star": {"value": None}, "rows": None},
                   {"lam": 2.0}]}
    want = {math.inf: {"lam": "inf", "H_star": 0.4, "rows": [(0.4, 3.0, 10.0)]},
            1.0: {"lam": 1.0, "H_star": None, "rows": []},
            2.0: {"lam": 2.0, "H_star": None, "rows": []}}
    assert read_transitions(tr) == want
    assert read_transitions({"cases": [], "transitions": tr}) == want    # from the summary
    assert read_transitions({"cases": []}) == {} and read_transitions(None) == {}
    where = "transitions.lams[0]"
    for entry, msg in (
            ([1], f"{where}: must be a dict with a 'lam'"),
            ([{"lam": 1.0, "H_star": 0.4}], f"{where}.H_star must be null or a dict with a 'value'"),
            ([{"lam": 1.0, "H_star": {"value": "x"}}],
             f"{where}.H_star.value must be a finite number (got 'x')"),
            ([{"lam": 1.0, "rows": [3]}], f"{where}.rows[0]: not a dict"),
            ([{"lam": 1.0, "rows": [{"n_open": 1, "n_bands": 2}]}],
             f"{where}.rows[0].H_over_R must be a finite number (got None)"),
            ([{"lam": 1.0, "rows": [{"H_over_R": 0.1, "n_bands": 2}]}],
             f"{where}.rows[0].n_open must be a finite number (got None)"),
            ([{"lam": 1.0, "rows": [{"H_over_R": 0.1, "n_open": 1}]}],
             f"{where}.rows[0].n_bands must be a finite number (got None)"),
            ([{"lam": 1.0, "rows": [{"H_over_R": 0.1, "n_open": 3, "n_bands": 2}]}],
             f"{where}.rows[0]: needs H_over_R > 0 and 0 <= n_open <= n_bands, n_bands > 0"),
            ([{"lam": 1.0}, {"lam": 1}], "transitions.lams[1]: lam = 1 appears twice")):
        with pytest.raises(FitError, match="^" + re.escape(msg) + "$"):
            read_transitions({"lams": entry})
    with pytest.raises(FitError, match=r"^transitions must be a dict with a 'lams' list$"):
        read_transitions({"lams": {}})


# ------------------------------------------------------------------ axial: what it reports

def test_axial_reports_the_lams_it_leaves_out_and_where_the_shape_comes_from():
    tr = transitions()
    tr["lams"].append({"lam": 1000.0, "H_star": None, "rows": [
        {"H_over_R": 0.1 + 0.01 * j, "n_open": 16000, "n_bands": 16000} for j in range(5)]})
    res = fit_axial(stub_cases(LAMS + [1000.0]), PAPER_F, transitions=tr)
    per = res.extra["per_lambda"]
    assert per[1000.0] == {"source": "transitions", "n_rows": 5, "n_fitted": 0, "n_decaying": 0,
                           "decades": None, "shape": False}
    assert res.extra["n_decaying"] == sum(per[lam]["n_decaying"] for lam in LAMS)
    assert res.extra["shape_from"] == ("the lam with >= 6 decaying rows over >= 2 decades; H_c "
                                       "of the others with alpha, sigma held")
    assert res.extra["all_lam"] is None            # every decaying lam fixed the shape
    loose = fit_axial(stub_cases(), PAPER_F, transitions=transitions(), min_decaying_rows=1000)
    assert loose.extra["shape_from"] == ("every decaying lam (none has >= 1000 decaying rows "
                                         "over >= 2 decades)")
    assert loose.params["alpha"] == pytest.approx(ALPHA, rel=1e-6)
    # one lam cut short (the first few decaying rows only): its H_c is fitted with alpha and
    # sigma held; the joint fit of every lam, for comparison, fits the exact counts exactly,
    # so its dispersion is the floor, 1
    tr = transitions()
    tr["lams"][0]["rows"] = [r for r in tr["lams"][0]["rows"] if r["fraction_open"] > 0.7]
    held = fit_axial(stub_cases(), PAPER_F, transitions=tr)
    assert not held.extra["per_lambda"][0.01]["shape"]
    assert held.extra["per_lambda"][0.01]["n_decaying"] < 6
    assert held.params["H_c"][0.01] == pytest.approx(hc_of(0.01), abs=1e-6)
    assert held.extra["all_lam"]["phi"] == 1.0
    assert held.extra["all_lam"]["alpha"]["value"] == pytest.approx(ALPHA, rel=1e-6)


def test_the_unit_deviance_function_is_exact_near_zero_and_at_minus_one():
    """_h(t) = (1 + t) ln(1 + t) - t: its series below |t| = 1e-3 agrees with the closed form
    (which is still accurate to ~1e-9 there), it is continuous across the switch, and
    h(-1) = 1 exactly (no open band: no 0 * -inf)."""
    from taichi_shear.study.laws.counts import _h

    t = np.array([-9.99e-4, -5e-4, -1e-4, 1e-4, 5e-4, 9.99e-4, 1e-3, 0.3, 5.0])
    np.testing.assert_allclose(_h(t), (1 + t) * np.log1p(t) - t, rtol=1e-8)
    assert _h(np.array([0.0, -1.0])).tolist() == [0.0, 1.0]
    lo, hi = _h(np.array([np.nextafter(1e-3, 0.0), 1e-3]))
    assert lo == pytest.approx(hi, rel=1e-9)


def test_axial_a_decay_steeper_than_the_bound_on_alpha_is_refused_with_the_bound():
    """Exact counts from alpha = 80: beyond the stretched exponent's upper bound, 50 (a step
    function already), where the fit stops and refuses instead of giving a number."""
    rows = [{"H_over_R": H, "n_open": 1e6 * p_axial(1.0, H, alpha=80.0, sigma=0.05),
             "n_bands": 1e6} for H in 0.228 + 0.0003 * np.arange(60)]
    with pytest.raises(FitError, match=r"^axial fit: alpha or sigma ran to its bound \(alpha = "
                                       r"50, sigma = [0-9.]+\); the data do not fix the law$"):
        fit_axial(stub_cases([1.0]), PAPER_F, transitions={"lams": [{"lam": 1.0, "rows": rows}]})
