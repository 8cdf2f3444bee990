"""The grain-size study's machinery (taichi_shear.study.grain_size) on synthetic data.

The study itself is a benchmark (benchmarks/grain_size.py); here its fits must recover known
exponents and factors, their intervals must cover at about their level, and the dependence
predict uses must interpolate inside and flag (and widen) an extrapolation.
"""
import math

import numpy as np
import pytest

from taichi_shear.study import grain_drift as gd
from taichi_shear.study import grain_size as gs

RD = np.array([25.0, 50.0, 100.0, 200.0, 400.0])


def _series(gamma, rel, rng, W100=0.03, rd=RD):
    W = W100 * (rd / 100.0) ** gamma
    return W * np.exp(rng.normal(0.0, rel, rd.size)), W * rel


def test_power_law_recovers_a_known_exponent_and_its_interval_covers():
    rng = np.random.default_rng(1)
    gamma, rel, n, covered, halves = -0.41, 0.02, 400, 0, []
    for _ in range(n):
        W, se = _series(gamma, rel, rng)
        fit = gs.power_law(RD, W, se)
        covered += fit["interval"][0] <= gamma <= fit["interval"][1]
        halves.append(0.5 * (fit["interval"][1] - fit["interval"][0]))
    # 95 % intervals, Birge-scaled and Student t with 3 dof as the laws' fits are: they cover
    # at least their level, and are not wider than ~2.5x the exact 95 % half-width
    u = np.log(RD / 100.0)
    exact = 1.96 * rel / math.sqrt(np.sum((u - u.mean()) ** 2))
    assert covered / n >= 0.95
    assert exact < np.median(halves) < 2.5 * exact
    W, se = _series(gamma, 1e-4, rng)
    fit = gs.power_law(RD, W, se)
    assert fit["gamma"] == pytest.approx(gamma, abs=1e-3)
    assert fit["W_ref"] == pytest.approx(0.03, rel=1e-3)
    assert fit["R_over_d"] == [25.0, 400.0]


def test_power_law_two_points_is_the_line_through_them():
    fit = gs.power_law([100, 400], [0.03, 0.03 * 4 ** -0.5], [1e-4, 1e-4])
    assert fit["gamma"] == pytest.approx(-0.5, abs=1e-12)
    assert fit["interval"][0] < -0.5 < fit["interval"][1]


def test_sliding_windows_agree_on_a_pure_power_law_and_follow_a_drift():
    rng = np.random.default_rng(2)
    W, se = _series(-0.4, 0.005, rng)
    windows = gd.sliding_exponents(RD, W, se, span=3)
    assert [w["R_over_d"] for w in windows] == [[25, 100], [50, 200], [100, 400]]
    for w in windows:
        assert w["interval"][0] <= -0.4 <= w["interval"][1]
    # a local exponent rising from -0.5 to -1/3: ln W = g u + d u^2 with the slope at 400
    u = np.log(RD / 100.0)
    d = (-1 / 3 + 0.45) / (2 * u[-1])
    W = 0.03 * np.exp(-0.45 * u + d * u ** 2)
    windows = gd.sliding_exponents(RD, W, W * 1e-3, span=3)
    slopes = [w["gamma"] for w in windows]
    assert slopes == sorted(slopes) and slopes[-1] - slopes[0] > 0.05


def test_curvature_finds_a_built_in_drift_and_none_in_a_power_law():
    rng = np.random.default_rng(3)
    u = np.log(RD / 100.0)
    d = (-1 / 3 + 0.45) / (2 * u[-1])
    W = 0.03 * np.exp(-0.45 * u + d * u ** 2)
    cur = gd.curvature(RD, W, W * 1e-3)
    assert cur["drift_significant"]
    assert cur["delta"]["value"] == pytest.approx(d, rel=1e-3)
    assert cur["local_exponent_at_max"]["value"] == pytest.approx(-1 / 3, abs=1e-3)
    assert cur["target_in_local_interval"]
    W, se = _series(-0.41, 1e-3, rng)
    cur = gd.curvature(RD, W, se)
    assert not cur["drift_significant"]
    assert not cur["target_in_local_interval"]   # -0.41 +- ~0.01 excludes -1/3


def test_grain_factors_recover_a_shared_factor_and_pooled_gamma():
    rng = np.random.default_rng(4)
    gamma, series = -0.41, []
    for W100 in (0.02, 0.03, 0.05):
        W, se = _series(gamma, 0.01, rng, W100=W100)
        series.append({"R_over_d": RD, "W": W, "stderr": se})
    fac = gs.grain_factors(series)
    assert fac["R_over_d"] == list(RD)
    assert fac["factor"][2] == 1.0 and fac["ln_stderr"][2] == 0.0
    for r, f, (lo, hi) in zip(RD, fac["factor"], fac["interval"]):
        truth = (r / 100.0) ** gamma
        assert f == pytest.approx(truth, rel=0.05)
        assert lo <= truth * 1.0000001 and truth <= hi * 1.0000001
    pooled = gs.pooled_power_law(series)
    assert pooled["interval"][0] <= gamma <= pooled["interval"][1]
    assert pooled["n_series"] == 3 and pooled["n_points"] == 15
    upper = gs.pooled_power_law(series, window=(100, 400))
    assert upper["R_over_d"] == [100.0, 400.0] and upper["n_points"] == 9


def test_pooled_curvature_sees_a_shared_drift():
    u = np.log(RD / 100.0)
    d = (-1 / 3 + 0.45) / (2 * u[-1])
    series = [{"R_over_d": RD, "W": A * np.exp(-0.45 * u + d * u ** 2),
               "stderr": A * np.exp(-0.45 * u + d * u ** 2) * 1e-3} for A in (0.02, 0.05)]
    cur = gd.pooled_curvature(series)
    assert cur["drift_significant"] and cur["n_series"] == 2
    assert cur["local_exponent_at_max"]["value"] == pytest.approx(-1 / 3, abs=1e-3)
    rng = np.random.default_rng(7)
    flat = []
    for A in (0.02, 0.05):
        W, se = _series(-0.41, 0.01, rng, W100=A)
        flat.append({"R_over_d": RD, "W": W, "stderr": se})
    cur = gd.pooled_curvature(flat)
    assert not cur["drift_significant"]
    assert cur["gamma"]["interval"][0] <= -0.41 <= cur["gamma"]["interval"][1]


def test_grain_factors_need_the_reference_in_every_series():
    with pytest.raises(gs.GrainSizeError, match="R/d 100"):
        gs.grain_factors([{"R_over_d": [25, 50], "W": [0.05, 0.04], "stderr": [1e-3, 1e-3]}])


def test_trend_tells_a_constant_from_a_moving_one():
    rng = np.random.default_rng(5)
    se = np.full(RD.size, 0.004)
    flat = 0.645 + rng.normal(0.0, 0.004, RD.size)
    t = gs.trend(RD, flat, se)
    assert not t["moves"] and t["constant_p"] > 0.01
    moving = 0.645 + 0.02 * np.log(RD / 100.0)
    t = gs.trend(RD, moving, se)
    assert t["moves"] and t["slope"]["value"] == pytest.approx(0.02, rel=1e-6)
    assert t["at_reference"] == pytest.approx(0.645)


def _table():
    rng = np.random.default_rng(6)
    series = []
    for W100 in (0.02, 0.03):
        W, se = _series(-0.4, 0.01, rng, W100=W100)
        series.append({"R_over_d": RD, "W": W, "stderr": se})
    fac = gs.grain_factors(series)
    low = gs.pooled_power_law(series, window=(25, 100))
    high = gs.pooled_power_law(series, window=(100, 400))
    pos = [{"R_over_d": RD, "W": np.full(RD.size, v), "stderr": np.full(RD.size, 1e-3)}
           for v in (0.06, 0.2)]
    pfac = gs.grain_factors(pos)
    position = (pfac, gs.pooled_power_law(pos, window=(25, 100)),
                gs.pooled_power_law(pos, window=(100, 400)))
    return gs.dependence_table(fac, low, high, position=position,
                               extra={"H_star": {"H_star[inf]": {
                                   "R_over_d": list(RD), "value": [0.74, 0.735, 0.731, 0.73, 0.729],
                                   "interval": [[v - 0.005, v + 0.005] for v in
                                                (0.74, 0.735, 0.731, 0.73, 0.729)]}}}), fac


def test_dependence_interpolates_inside_and_flags_extrapolation():
    table, fac = _table()
    at = gs.dependence(100.0, table)
    assert at["width_factor"] == pytest.approx(1.0) and not at["extrapolated"]
    for r, f in zip(fac["R_over_d"], fac["factor"]):
        assert gs.dependence(r, table)["width_factor"] == pytest.approx(f, rel=1e-9)
    mid = gs.dependence(math.sqrt(100 * 200), table)
    assert mid["width_factor"] == pytest.approx(math.sqrt(fac["factor"][2] * fac["factor"][3]))
    assert mid["H_star"]["H_star[inf]"]["value"][0] == 0.74
    # a position that does not move: factor 1 everywhere, its interval wider the farther out
    assert gs.dependence(1e4, table)["position_factor"] == pytest.approx(1.0, abs=1e-9)
    assert gs.dependence(1e4, table)["position_interval"][1] > \
        gs.dependence(1e3, table)["position_interval"][1] > 1.0
    near, far = gs.dependence(1000.0, table), gs.dependence(1e4, table)
    assert near["extrapolated"] and far["extrapolated"]
    assert all("extrapolated" in n for n in far["notes"])
    g = table["width"]["above"]["gamma"]
    assert far["width_factor"] / near["width_factor"] == pytest.approx(10 ** g, rel=1e-9)

    def rel_width(d):
        return math.log(d["width_interval"][1] / d["width_interval"][0])
    assert rel_width(far) > rel_width(near) > rel_width(gs.dependence(400.0, table))
    low = gs.dependence(10.0, table)
    assert low["extrapolated"] and low["width_factor"] > fac["factor"][0]


@pytest.mark.parametrize("bad", [0, -5, float("nan"), float("inf"), "100", True])
def test_dependence_refuses_a_bad_grain_size(bad):
    table, _ = _table()
    with pytest.raises(gs.GrainSizeError, match="finite number > 0"):
        gs.dependence(bad, table)


def test_bad_series_are_refused():
    with pytest.raises(gs.GrainSizeError, match="> 0"):
        gs.power_law([25, 50], [0.05, -0.04], [1e-3, 1e-3])
    with pytest.raises(gs.GrainSizeError, match="non-finite"):
        gs.power_law([25, 50], [0.05, float("nan")], [1e-3, 1e-3])
    with pytest.raises(gs.GrainSizeError, match="2 distinct"):
        gs.power_law([50, 50], [0.05, 0.04], [1e-3, 1e-3])
    with pytest.raises(gs.GrainSizeError, match="4 distinct"):
        gd.curvature([25, 50, 100], [0.05, 0.04, 0.03], [1e-3] * 3)


def test_predict_applies_the_measured_factors(tmp_path, monkeypatch):
    import json

    from taichi_shear.predict import grain

    table, fac = _table()
    path = tmp_path / "grain_size.json"
    path.write_text(json.dumps(table))
    monkeypatch.setattr(grain, "DATA_FILE", path)
    obs = {"W_H_over_R": {"value": 0.03, "interval": [0.028, 0.032],
                          "prediction_interval": [0.027, 0.033]},
           "R_H_over_R": {"value": 0.94, "interval": [0.93, 0.95]},
           "Omega_H0": {"value": 1.0, "interval": [1.0, 1.0]}, "other": 7}
    same, said = grain.grain_size_adjustment(100, obs, 100)
    assert same == obs and said == []
    adj, said = grain.grain_size_adjustment(400, obs, 100)
    assert adj is not obs and obs["W_H_over_R"]["value"] == 0.03      # input untouched
    assert adj["W_H_over_R"]["value"] == pytest.approx(0.03 * fac["factor"][-1])
    lo, hi = adj["W_H_over_R"]["interval"]
    assert lo < adj["W_H_over_R"]["value"] < hi
    assert lo < 0.028 * fac["factor"][-1] and hi > 0.032 * fac["factor"][-1]   # widened
    assert adj["Omega_H0"] == obs["Omega_H0"] and adj["other"] == 7
    assert any(w.startswith("R/d = 400 is the grain size") for w in said)
    assert not any("outside the measured" in w for w in said)
    far, said = grain.grain_size_adjustment(1e4, obs, 100)
    assert any("outside the measured R/d 25-400" in w for w in said)
    assert any("move by up to 0.011 R" in w for w in said)
    w400, w1e4 = adj["W_H_over_R"]["prediction_interval"], far["W_H_over_R"]["prediction_interval"]
    assert w1e4[1] / w1e4[0] > w400[1] / w400[0]
    # from laws fitted at 200 to the user's 400: the ratio of the two factors
    rel, _ = grain.grain_size_adjustment(400, obs, 200)
    assert rel["W_H_over_R"]["value"] == pytest.approx(0.03 * fac["factor"][-1]
                                                       / fac["factor"][-2])
    unknown, said = grain.grain_size_adjustment(400, obs, None)
    assert unknown == obs and "unknown" in said[0]


def test_an_extrapolation_holds_the_drift_the_data_allow():
    rng = np.random.default_rng(8)
    series = []
    for A in (0.02, 0.03, 0.05):
        W, se = _series(-0.42, 0.02, rng, W100=A)
        series.append({"R_over_d": RD, "W": W, "stderr": se})
    fac = gs.grain_factors(series)
    low = gs.pooled_power_law(series, window=(25, 100))
    high = gs.pooled_power_law(series, window=(100, 400))
    cur = gd.pooled_curvature(series)
    line = gs.dependence_table(fac, low, high)
    both = gs.dependence_table(fac, low, high, curvature=cur)
    for rd in (1e3, 1e4):
        a, b = gs.dependence(rd, line), gs.dependence(rd, both)
        assert b["width_factor"] == pytest.approx(a["width_factor"])
        assert b["width_interval"][0] <= a["width_interval"][0]
        assert b["width_interval"][1] >= a["width_interval"][1]
        # the quadratic's interval is in it: a drift as large as delta's bound
        u = math.log(rd / 100.0)
        g = np.array([u, u * u])
        half = cur["t_quantile"] * math.sqrt(g @ np.asarray(cur["covariance"]) @ g)
        mid = cur["gamma"]["value"] * u + cur["delta"]["value"] * u * u
        assert b["width_interval"][0] <= math.exp(mid - half) * (1 + 1e-12)
        assert b["width_interval"][1] >= math.exp(mid + half) * (1 - 1e-12)
    inside = gs.dependence(200.0, both)
    assert inside["width_interval"] == gs.dependence(200.0, line)["width_interval"]
