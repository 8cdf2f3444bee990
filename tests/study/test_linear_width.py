"""The linear cell's width law W_H/d = A (H/d)^beta (study/linear_width.py): it recovers a known
exponent, its interval holds the truth, bad points are refused by name, and it is the fit that
benchmarks/linear_width.json was made with."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from helpers import benchmark_module
from taichi_shear.study.linear_width import fit_power_law, fit_summary, law_points

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def test_exact_power_law_is_recovered_exactly():
    H = np.array([10.0, 20.0, 40.0, 80.0])
    fit = fit_power_law(H, 0.45 * H ** 0.6, 0.02 * 0.45 * H ** 0.6)
    assert fit["beta"] == pytest.approx(0.6, abs=1e-12)
    assert fit["A"] == pytest.approx(0.45, rel=1e-12)
    assert fit["chi2_per_dof"] == pytest.approx(0.0, abs=1e-18)
    assert fit["points"] == 4 and fit["H_over_d_range"] == [10.0, 80.0]


def test_noisy_data_recover_the_exponent_within_the_interval():
    """Synthetic widths with 3 % Gaussian errors about A H^(2/3): over 200 draws beta's 95 %
    interval holds the truth about 95 % of the time (Student t with the Birge factor can only
    widen it), and each estimate is within a few of its stderr."""
    rng = np.random.default_rng(7)
    H = np.geomspace(10, 400, 8)
    truth, covered, pulls = 2.0 / 3.0, 0, []
    for _ in range(200):
        W0 = 0.35 * H ** truth
        s = 0.03 * W0
        fit = fit_power_law(H, W0 + rng.normal(0.0, s), s)
        lo, hi = fit["interval95"]
        covered += lo <= truth <= hi
        pulls.append((fit["beta"] - truth) / fit["stderr"])
        assert lo < fit["beta"] < hi and math.isfinite(fit["chi2_per_dof"])
    assert 0.91 <= covered / 200 <= 1.0
    assert abs(np.mean(pulls)) < 0.3 and np.max(np.abs(pulls)) < 5


@pytest.mark.parametrize("H, W, s, says", [
    ([10, 20], [1, 2], [0.1, 0.1], "at least 3 points"),
    ([10, 10, 10], [1, 1.1, 0.9], [0.1, 0.1, 0.1], "2 distinct heights"),
    ([10, 20, 40], [1, float("nan"), 2], [0.1, 0.1, 0.1], "W_H_over_d must be finite and > 0"),
    ([10, 20, 40], [1, 1.5, 2], [0.1, 0.0, 0.1], "stderr must be finite and > 0"),
    ([10, 20, 40], [1, 1.5], [0.1, 0.1, 0.1], "same length"),
])
def test_bad_points_are_refused_by_name(H, W, s, says):
    with pytest.raises(ValueError, match=says):
        fit_power_law(H, W, s)


def test_summary_points_group_by_lam_and_leave_other_geometries_out():
    def entry(H, lam, W, geometry="linear"):
        return {"geometry": geometry, "H_over_R": H / 40, "H_over_d": H, "R_over_d": 40,
                "lam": lam, "W_H_over_d": {"value": W, "stderr": 0.02 * W}}

    summary = {"cases": [entry(H, lam, 0.4 * H ** b) for lam, b in (("inf", 0.55), (0.0, 0.6))
                         for H in (10, 20, 40)] + [entry(80, 0.0, 1.0, geometry=None)]}
    groups = law_points(summary)
    assert list(groups) == ["0.0", "inf"] and groups["0.0"]["heights"] == [10, 20, 40]
    fits = fit_summary(summary)
    assert fits["inf"]["beta"] == pytest.approx(0.55) and fits["0.0"]["beta"] == pytest.approx(0.6)


def test_the_benchmark_fits_with_this_function_and_its_stored_numbers_hold():
    """benchmarks/linear_width.py imports the fit; refitted from its JSON rows, every stored
    fit is what the file holds, to the last bit."""
    bench = benchmark_module("linear_width")
    doc = json.loads((BENCH / "linear_width.json").read_text())
    for lam, stored in doc["fits"].items():
        rows = [r for r in doc["rows"] if str(r["lam"]) == lam]
        assert bench.fit_exponent(rows) == stored
        upper = [r for r in rows if r["H_over_d"] >= bench.UPPER_FROM]
        assert bench.fit_exponent(upper) == doc["fits_upper_decade"][lam]
        assert bench.fit_exponent(rows, "W_H_over_d_second_half") == doc["fits_second_half"][lam]
