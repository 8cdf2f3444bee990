"""The coverage machinery of benchmarks/predict_coverage.py, on stand-in simulation records."""
import math

import pytest

from helpers import benchmark_module
from taichi_shear.predict import constants as K
from taichi_shear.predict import predict


@pytest.fixture(scope="module")
def cov():
    return benchmark_module("predict_coverage")


def test_design_holds_out_and_follows_the_lattice(cov):
    c = K.shipped()
    for rd in (50, 100, 200):
        pts = cov.design(c, rd)
        assert pts and all(abs(h * rd - round(h * rd)) < 1e-9 for h, _, _ in pts)
        assert not {lam for _, lam, _ in pts} & {l for l, _ in c.axial["H_c"]}
        # the transition heights bracket law 3's 1/2 crossing at each lam
        for lam in cov.LAMS:
            hs = [h for h, l, role in pts if l == lam and role.startswith("Omega")]
            h_half = cov.height_for_omega(c, lam, 0.5)
            assert min(hs) < h_half < max(hs)
    with pytest.raises(ValueError, match="not held out"):
        cov.design(c, 100, lams=(1.0,))


def test_height_for_omega_inverts_law_3(cov):
    c = K.shipped()
    for lam, target in ((0.2, 0.5), (6.0, 0.01), (math.inf, 0.9)):
        h = cov.height_for_omega(c, lam, target)
        assert predict(H_over_R=h, lam=lam).observables["Omega_H0"]["value"] == pytest.approx(
            target, rel=1e-9)


def test_score_counts_what_the_intervals_hold(cov):
    c = K.shipped()
    p = predict(H_over_R=0.28, lam=0.5).observables
    est = lambda v: {"value": v, "stderr": 0.001}  # noqa: E731
    inside = {"H_over_R": 0.28, "lam": 0.5, "seed": 1, "fraction_open": 1.0, "seconds": 1.0,
              "R_H_over_R": est(p["R_H_over_R"]["value"]),
              "W_H_over_R": est(p["W_H_over_R"]["value"]), "Omega_H0": est(1.0)}
    outside = dict(inside, seed=2, R_H_over_R=est(p["R_H_over_R"]["value"] + 0.2),
                   W_H_over_R=est(p["W_H_over_R"]["value"] * 3), Omega_H0=est(0.5))
    closed = dict(inside, seed=3, fraction_open=0.2, R_H_over_R=None, W_H_over_R=None)
    s = cov.score(c, [inside, outside, closed], 0.95, 100)
    t = s["table"]
    assert t["R_H_over_R"]["n"] == 2 and t["R_H_over_R"]["prediction"] == 0.5
    assert t["W_H_over_R"]["prediction"] == 0.5
    assert t["Omega_H0"]["n"] == 3 and t["Omega_H0"]["prediction"] == pytest.approx(2 / 3)
    assert t["R_H_over_R"]["max_abs_error"] == pytest.approx(0.2)
    assert s["by_lam"]["0.5"]["Omega_H0"]["n"] == 3
    assert "R_H/R" in cov.markdown({**s, "R_over_d": 100, "date": "d", "commit": "c",
                                    "command": "x", "n_cases": 3, "level": "standard",
                                    "seeds": [1], "compute_seconds": 3.0, "constants": "k",
                                    "lams": [0.5], "confidence": 0.95})
