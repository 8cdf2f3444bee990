"""Tests of taichi_shear.fits on synthetic summaries with known parameters (fast, no taichi)."""
import json
import math
import os

import numpy as np
import pytest
from scipy import special

from taichi_shear.fits import (FitError, FitResult, STDERR_FLOOR, fit_axial, fit_dir, fit_laws,
                               fit_position, fit_width, logistic_f)

A, B, C = 2.7, -1.7, 1.5                    # the paper's logistic parameters
K, BETA = 0.3, 2.0 / 3.0                     # width prefactor and exponent
ALPHA, SIGMA = 2.8, 0.3                      # axial stretched exponential
LAMS = [0.01, 0.1, 1.0, 10.0, 100.0, "inf"]
HS = np.linspace(0.1, 0.6, 6)
SE_R, SE_W, SE_OM = 0.003, 0.004, 0.01       # known Gaussian stderrs of the synthetic data


def hc_of(lam):
    """A lam-dependent cutoff height, so that the per-lam H_c fit is really tested."""
    if lam == "inf" or float(lam) == 0.0:
        return 0.2
    return 0.2 + 0.01 * math.log10(float(lam))


def make_cases(rng=None, lams=LAMS, hs=HS, noise=True, abc=(A, B, C)):
    """summary.json cases from the exact laws, plus N(0, stderr) noise when rng is given."""
    cases = []
    for lam in lams:
        f = logistic_f(lam, *abc)
        for H in hs:
            eps = rng.normal(size=3) if (noise and rng is not None) else np.zeros(3)
            ht = f * max(H - hc_of(lam), 0.0)
            om = math.exp(-(ht / SIGMA) ** ALPHA)
            cases.append({
                "H_over_R": float(H), "g": 1.0, "P": 1.0, "lam": lam, "R_over_d": 40,
                "stencil": "x", "bands": 1000,
                "R_H_over_R": {"value": 1.0 - f * H ** 2.5 + SE_R * eps[0], "stderr": SE_R},
                "W_H_over_R": {"value": K * f * H ** BETA + SE_W * eps[1], "stderr": SE_W},
                "Omega_H0": {"value": om + SE_OM * eps[2], "stderr": SE_OM},
                "fraction_open": 1.0, "fraction_closed": 0.0, "fraction_bottom": 0.0,
                "seconds": 0.1,
            })
    return cases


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
    res = fit_position(make_cases(noise=False))
    for name, truth in (("a", A), ("b", B), ("c", C)):
        assert res.params[name] == pytest.approx(truth, abs=1e-6)
    assert res.reduced_chi2 < 1e-10 and res.collapse_rms < 1e-8
    assert res.confidence == 0.95
    assert res.n_points == len(LAMS) * len(HS) and res.dof == res.n_points - 3
    assert res.extra["f_per_lambda"]["inf"] == pytest.approx(A + B, abs=1e-6)


def test_position_lambda_zero_enters_exactly():
    # lam = 0 pins f = a exactly; with lam = 0 and inf the two plateaus are data points
    res = fit_position(make_cases(noise=False, lams=[0.0, 0.1, 1.0, "inf"]))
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
        fit_position(make_cases(noise=False, lams=[1.0]))
    with pytest.raises(FitError, match="not identifiable"):
        fit_position(make_cases(noise=False, lams=[0.0, "inf"]))


def test_position_too_few_points():
    cases = make_cases(noise=False, lams=[0.1, 1.0, 10.0], hs=[0.3])
    with pytest.raises(FitError, match="need at least 4"):
        fit_position(cases)


def test_position_only_open_cases_with_rh_enter():
    cases = make_cases(noise=False)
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
    cases = make_cases(noise=False)
    mutate(cases[4])
    with pytest.raises(FitError, match=msg):
        fit_position(cases)


# ------------------------------------------------------------------ width

def test_width_exact_power_law_beta():
    cases = make_cases(noise=False)
    pos = fit_position(cases)
    res = fit_width(cases, pos)
    assert res.params["beta"] == pytest.approx(BETA, abs=1e-6)
    assert res.params["k"] == pytest.approx(K, abs=1e-6)
    assert res.collapse_rms < 1e-6
    for per in res.extra["beta_per_lambda"].values():
        assert per["beta"] == pytest.approx(BETA, abs=1e-6)


def test_width_with_given_f_and_coverage():
    # f fixed at the paper's values (hand-built FitResult, nothing to propagate): beta's 95 %
    # interval must cover 2/3 in >= 17 of 20 seeds (same binomial argument as for position).
    given = FitResult(law="position", params={"a": A, "b": B, "c": C}, intervals={},
                      confidence=0.95, reduced_chi2=0.0, rms_residual=0.0, collapse_rms=0.0,
                      n_points=0)
    hits = hits_prop = 0
    for seed in range(20):
        cases = make_cases(np.random.default_rng(100 + seed))
        hits += covered(fit_width(cases, given), "beta", BETA)
        prop = fit_width(cases, fit_position(cases))
        assert prop.extra["propagated_position_uncertainty"]
        hits_prop += covered(prop, "beta", BETA) and covered(prop, "k", K)
    assert hits >= 17 and hits_prop >= 17, (hits, hits_prop)


def test_width_too_few_points_and_one_height():
    cases = make_cases(noise=False)
    pos = fit_position(cases)
    with pytest.raises(FitError, match="need at least 3"):
        fit_width(cases[:2], pos)
    one_h = [c for c in cases if c["H_over_R"] == HS[2]]
    with pytest.raises(FitError, match="beta is not identifiable"):
        fit_width(one_h, pos)


# ------------------------------------------------------------------ axial

def test_axial_exact_recovers_parameters():
    hs = np.linspace(0.05, 0.8, 16)
    cases = make_cases(noise=False, hs=hs)
    res = fit_axial(cases, fit_position(cases))
    assert res.params["alpha"] == pytest.approx(ALPHA, rel=1e-4)
    assert res.params["sigma"] == pytest.approx(SIGMA, rel=1e-4)
    for lam in LAMS:
        assert res.params["H_c"][lam] == pytest.approx(hc_of(lam), abs=1e-4)
    assert set(res.intervals["H_c"]) == set(LAMS)


def test_axial_noisy_within_intervals():
    # The axial model is non-linear with a kink at H_c, so its linearised 95 % intervals
    # cover a little less than nominal: 0.92 for alpha and sigma over 60 other seeds. With
    # p = 0.92, P(<= 14 hits of 20) = 0.4 %, so >= 15 of 20 per parameter is a check that the
    # intervals are close to 95 % without being flaky (fixed seeds: deterministic anyway).
    hs = np.linspace(0.05, 0.8, 16)
    hits = {"alpha": 0, "sigma": 0}
    for seed in range(20):
        cases = make_cases(np.random.default_rng(200 + seed), hs=hs)
        res = fit_axial(cases, fit_position(cases))
        for name, truth in (("alpha", ALPHA), ("sigma", SIGMA)):
            hits[name] += covered(res, name, truth)
        assert 0.2 < res.reduced_chi2 < 3.0
        assert res.collapse_rms < 3 * SE_OM
    assert all(h >= 15 for h in hits.values()), hits


def test_axial_no_decay_is_a_lower_bound():
    hs = np.linspace(0.05, 0.8, 16)
    cases = make_cases(noise=False, hs=hs)
    plateau = [dict(c, lam=1000.0, Omega_H0={"value": 1.0, "stderr": 0.0}) for c in cases[:5]]
    res = fit_axial(cases + plateau, fit_position(cases))
    assert res.extra["H_c_lower_bound"] == {1000.0: pytest.approx(hs[4])}
    assert 1000.0 not in res.params["H_c"]
    only_plateau = [dict(c, Omega_H0={"value": 1.0, "stderr": 0.0}) for c in cases]
    with pytest.raises(FitError, match="no decay"):
        fit_axial(only_plateau, fit_position(cases))


# ------------------------------------------------------------------ fit_laws / fit_dir

def _no_nan(text):
    def bad(name):
        raise AssertionError(f"non-finite constant {name} in fits.json")
    return json.loads(text, parse_constant=bad)


def test_fit_dir_round_trip(tmp_path):
    cases = make_cases(np.random.default_rng(7), hs=np.linspace(0.1, 0.8, 8))
    for case in cases[:3]:                 # a few nulls and exact zeros, as real runs have
        case["W_H_over_R"] = None
        case["Omega_H0"]["stderr"] = 0
    cases[-1]["lam"] = "inf"
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "synthetic", "cases": cases}))
    out = fit_dir(tmp_path)
    text = (tmp_path / "fits.json").read_text()
    loaded = _no_nan(text)
    assert loaded == out
    assert loaded["scenario"] == "synthetic"
    for law in ("position", "width", "axial"):
        assert "error" not in loaded[law], loaded[law]
        assert loaded[law]["confidence"] == 0.95
    assert set(loaded["axial"]["params"]["H_c"]) == {"0.01", "0.1", "1.0", "10.0", "100.0", "inf"}
    assert sorted(os.listdir(tmp_path)) == ["fits.json", "summary.json"]   # no temp left


def test_fit_laws_records_errors_without_nan(tmp_path):
    cases = make_cases(noise=False, lams=[1.0])
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "one-lam", "cases": cases}))
    out = fit_dir(tmp_path)
    _no_nan((tmp_path / "fits.json").read_text())
    assert "not identifiable" in out["position"]["error"]
    assert "position fit" in out["width"]["error"] and "error" in out["axial"]
    with pytest.raises(FitError):
        fit_laws(cases, strict=True)
    with pytest.raises(FitError, match="no summary.json"):
        fit_dir(tmp_path / "nowhere")
