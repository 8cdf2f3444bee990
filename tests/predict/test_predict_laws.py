"""The laws evaluated from a fits.json against the study.laws functions; the H_c interpolation;
the delta-method intervals against a Monte Carlo over the covariance; the shipped constants."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from taichi_shear.predict import constants as K
from taichi_shear.predict import laws
from taichi_shear.study.laws import logistic_f
from taichi_shear.study.laws.counts import CountsModel

RUNS = Path(__file__).resolve().parents[2] / "benchmarks" / "calibration"


@pytest.fixture(scope="module", params=["logn_s6", "logn_s7", "logn_s8"])
def run(request):
    fits = json.loads((RUNS / request.param / "fits.json").read_text())
    return fits, K.from_fits(RUNS / request.param / "fits.json")


H_LAM = [(0.12, 0.01), (0.3, 0.02), (0.45, 0.3), (0.6, 1.0), (0.2, 7.0), (0.7, 100.0),
         (0.5, 400.0), (0.66, math.inf)]


def test_laws_match_the_study_functions(run):
    fits, c = run
    pp, wp, ap = (fits[k]["params"] for k in ("position", "width", "axial"))
    for h, lam in H_LAM:
        ev = laws.evaluate(c, h, lam)
        f = logistic_f(lam, pp["a"], pp["b"], pp["c"])
        assert ev["R_H_over_R"]["value"] == pytest.approx(1 - f * h**2.5, rel=1e-12)
        fw = logistic_f(lam, wp["a_W"], wp["b_W"], wp["c_W"])
        assert ev["W_H_over_R"]["value"] == pytest.approx(fw * h ** wp["beta"], rel=1e-12)
        assert ev["f"] == pytest.approx(f, rel=1e-12)


def test_axial_matches_the_counts_model_at_the_fitted_lam(run):
    fits, c = run
    pp, ap = fits["position"]["params"], fits["axial"]["params"]
    keys = list(ap["H_c"])
    x = np.array([ap["alpha"], ap["sigma"]] + [ap["H_c"][k] for k in keys])
    for j, key in enumerate(keys):
        lam = math.inf if key == "inf" else float(key)
        H = ap["H_c"][key] + np.array([-0.02, 0.005, 0.02, 0.05, 0.1])
        f = logistic_f(lam, pp["a"], pp["b"], pp["c"])
        mod = CountsModel(H, np.zeros_like(H), np.ones_like(H), np.full_like(H, f),
                          np.full(H.size, j), len(keys))
        _, _, p, _, _ = mod.eval(x)
        got = [laws.evaluate(c, h, lam)["Omega_H0"]["value"] for h in H]
        np.testing.assert_allclose(got, np.maximum(p, 1e-300), rtol=1e-9, atol=1e-300)


def test_hc_interpolation():
    table = [[0.01, 0.35], [0.1, 0.41], [1.0, 0.58], [100.0, 0.64], [math.inf, 0.66]]
    # at the nodes: the table's values
    for lam, v in table:
        val, w, inside = laws.table_value(table, lam)
        assert val == pytest.approx(v, abs=1e-15) and inside and w.sum() == pytest.approx(1)
    # linear in ln lam: at the geometric mean of two nodes, their mean
    val, _, inside = laws.table_value(table, math.sqrt(0.1 * 1.0))
    assert val == pytest.approx((0.41 + 0.58) / 2) and inside
    val, _, _ = laws.table_value(table, 0.1 * 10 ** 0.25)       # a quarter of the way in ln
    assert val == pytest.approx(0.41 + 0.25 * (0.58 - 0.41))
    # above the largest finite lam: linear in 1/lam towards H_c(inf)
    val, _, inside = laws.table_value(table, 200.0)
    assert val == pytest.approx(0.64 + 0.5 * (0.66 - 0.64)) and inside
    assert laws.table_value(table, 1e12)[0] == pytest.approx(0.66, abs=1e-11)
    # below the smallest: held, and flagged outside
    val, _, inside = laws.table_value(table, 0.001)
    assert val == 0.35 and not inside
    assert laws.table_value(table, 0.0)[2] is False
    # a table without inf holds its largest finite lam above it
    val, _, inside = laws.table_value(table[:-1], 1e4)
    assert val == 0.64 and not inside
    # continuous and monotone across the nodes for a monotone table
    lams = np.exp(np.linspace(math.log(0.01), math.log(1e5), 400))
    vals = [laws.table_value(table, l)[0] for l in lams]
    assert np.all(np.diff(vals) >= -1e-15)


def test_t_quantile_against_scipy():
    from scipy import stats

    for conf in (0.68, 0.9, 0.95, 0.99):
        for dof in (10, 30, 68, 89, 150, 10000):
            assert laws.t_quantile(conf, dof) == pytest.approx(
                stats.t.ppf(0.5 + conf / 2, dof), abs=2e-3 if dof == 10 else 1e-4)


def _transformed(c, theta, h, lam):
    r, _ = laws.position(theta, h, lam)
    lw, _ = laws.ln_width(theta, h, lam)
    u = laws.axial_u(c, h, lam, theta)
    return r, lw, u


@pytest.mark.parametrize("h, lam", [(0.3, 0.05), (0.62, 1.0), (0.7, math.inf), (0.45, 0.3)])
def test_delta_method_against_monte_carlo(h, lam):
    c = K.shipped()
    theta, cov, _ = laws.param_vector(c)
    ev = laws.evaluate(c, h, lam, confidence=0.95)
    rng = np.random.default_rng(1)
    draws = rng.multivariate_normal(theta, cov, size=8000)
    mc = np.array([_transformed(c, t, h, lam) for t in draws], dtype=float)
    # R_H/R: se of the value itself; W: se of ln W; Omega: se of u = ln(-ln Omega)
    r_se = ev["R_H_over_R"]["se"]
    assert np.std(mc[:, 0]) == pytest.approx(r_se, rel=0.05)
    lw_se = ev["W_H_over_R"]["se"] / ev["W_H_over_R"]["value"]
    assert np.std(mc[:, 1]) == pytest.approx(lw_se, rel=0.05)
    om = ev["Omega_H0"]
    if om["transform"] == "ln(-ln)":
        u_se = om["se"] / (om["value"] * -math.log(om["value"]))
        assert np.std(mc[:, 2]) == pytest.approx(u_se, rel=0.1)
        # the fit interval holds ~95 % of the Monte Carlo draws of Omega
        omegas = np.exp(-np.exp(mc[:, 2]))
        lo, hi = om["interval"]
        assert 0.93 < np.mean((omegas >= lo) & (omegas <= hi)) < 0.97
    lo, hi = ev["R_H_over_R"]["interval"]
    assert 0.93 < np.mean((mc[:, 0] >= lo) & (mc[:, 0] <= hi)) < 0.97


def test_prediction_interval_adds_the_scatter_in_quadrature():
    c = K.shipped()
    ev = laws.evaluate(c, 0.3, 0.5)
    q = laws.t_quantile(0.95, c.position["dof"])
    r = ev["R_H_over_R"]
    half = (r["prediction_interval"][1] - r["prediction_interval"][0]) / 2
    assert half == pytest.approx(q * math.hypot(r["se"], c.position["scatter"]), rel=1e-12)
    w = ev["W_H_over_R"]
    lo, hi = w["prediction_interval"]
    assert math.log(hi / lo) / 2 == pytest.approx(
        laws.t_quantile(0.95, c.width["dof"]) * math.hypot(w["se"] / w["value"],
                                                           c.width["scatter"]), rel=1e-12)


def test_plateau_is_one_with_a_lower_end_near_h_c():
    c = K.shipped()
    hc = laws.table_value(c.axial["H_c"], 1.0)[0]
    far = laws.evaluate(c, hc - 0.2, 1.0)["Omega_H0"]
    assert far["value"] == 1.0 and far["interval"] == [1.0, 1.0]
    # the fit's plateau is every row at >= 0.99: the prediction claims no more
    from taichi_shear.study.laws.counts import PLATEAU_EDGE

    assert laws.PLATEAU_EDGE == PLATEAU_EDGE
    assert far["prediction_interval"] == [PLATEAU_EDGE, 1.0]
    near = laws.evaluate(c, hc - 0.002, 1.0)["Omega_H0"]
    assert near["value"] == 1.0 and near["interval"][0] < 1.0


def test_shipped_constants_are_the_laws_run():
    shipped = json.loads(Path(K.SHIPPED_PATH).read_text())
    rebuilt = K.constants_from_run(RUNS / "logn_s6", "378facc").to_json()
    rebuilt["source"]["built_by"] = K.BUILD_COMMAND
    rebuilt["source"]["run"] = "benchmarks/calibration/logn_s6"
    assert json.loads(json.dumps(rebuilt)) == shipped
    assert shipped["source"]["commit"] == "378facc"
    assert shipped["range"]["R_over_d"] == 100
    assert shipped["range"]["lam"] == [0.01, "inf"]


def test_paper_constants():
    c = K.paper()
    assert c.position["params"] == {"a": 2.7, "b": -1.7, "c": 1.5}
    assert c.width["params"]["beta"] == pytest.approx(2 / 3)
    assert c.axial["params"]["alpha"] == 2.8
    assert any("not in the paper" in n for n in c.notes)
    # what the paper does not give is the shipped fit's
    s = K.shipped()
    assert c.axial["params"]["sigma"] == s.axial["params"]["sigma"]
    assert c.axial["H_c"] == s.axial["H_c"]


def test_unusable_fits(tmp_path):
    bad = tmp_path / "fits.json"
    bad.write_text("{not json")
    with pytest.raises(K.ConstantsError):
        K.from_fits(bad)
    bad.write_text(json.dumps({"position": {"error": "too few points"}}))
    with pytest.raises(K.ConstantsError, match="position"):
        K.from_fits(tmp_path)
    with pytest.raises(K.ConstantsError, match="no such file"):
        K.from_fits(tmp_path / "missing.json")
