"""P(mu_eff) families: their quantile tables, their refusals, and a short engine run each."""
import math

import numpy as np
import pytest

from taichi_shear import Case, simulate
from taichi_shear.runs.scenario import SCHEMA
from taichi_shear.model.strengths import (DISTRIBUTIONS, QUANTILE_POINTS, TRUNCATION, Strengths,
                                    _weibull_shape)

pytestmark = pytest.mark.usefixtures("taichi_cpu")

SKEWED = ("lognormal", "gamma", "weibull")


def moments(q):
    """Mean and CV of the piecewise-linear Q(u) the kernels interpolate (exact)."""
    a, b = q[:-1], q[1:]
    du = 1.0 / (q.size - 1)
    m1 = np.sum(a + b) / 2 * du
    m2 = np.sum(a * a + a * b + b * b) / 3 * du
    return m1, math.sqrt(m2 - m1 * m1) / m1


def check_table(q):
    assert q.shape == (QUANTILE_POINTS,)
    assert np.all(np.isfinite(q)) and np.all(q > 0)
    assert np.all(np.diff(q) >= 0)


@pytest.mark.parametrize("family", SKEWED)
@pytest.mark.parametrize("width", [0.01, 0.1, 0.3, 0.5, 1.0, 2.0])
def test_skewed_family_table_has_mean_one_and_cv_width(family, width):
    q = Strengths(family, width).quantile_table()
    check_table(q)
    mean, cv = moments(q)
    assert mean == pytest.approx(1.0, abs=1e-12)
    # truncation at TRUNCATION only trims the tails: the CV can only drop, and little
    tol = 0.005 if width <= 0.5 else (0.02 if width <= 1 else 0.07)
    assert width * (1 - tol) <= cv <= width * (1 + 1e-3)


@pytest.mark.parametrize("family", SKEWED)
def test_skewed_family_table_is_the_truncated_quantile_function(family):
    from scipy import stats

    w = 0.3
    q = Strengths(family, w).quantile_table()
    ref = {"lognormal": lambda: stats.lognorm(math.sqrt(math.log1p(w * w))),
           "gamma": lambda: stats.gamma(1 / w ** 2),
           "weibull": lambda: stats.weibull_min(_weibull_shape(w))}[family]()
    assert ref.std() / ref.mean() == pytest.approx(w, rel=1e-9)
    # the same shape, up to the scale the table is normalised by
    ratio = q / ref.ppf(TRUNCATION + (1 - 2 * TRUNCATION) * np.linspace(0, 1, q.size))
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)
    if family != "weibull":     # right-skewed: median below the mean, a longer upper tail
        assert q[q.size // 2] < 1.0 and q[-1] - 1.0 > 1.0 - q[0]


@pytest.mark.parametrize("width, tail", [(0.05, 0.0), (0.05, 0.1), (0.3, 0.2), (0.9, 0.5)])
def test_core_tail_table(width, tail):
    q = Strengths("core_tail", width, tail=tail).quantile_table()
    check_table(q)
    mean, _ = moments(q)
    assert mean == pytest.approx(1.0, abs=1e-12)
    scale = q[0] / (1 - width)          # the table is the definition divided by its mean
    u = np.linspace(0, 1, q.size)
    core, tail_part = q[u < 1 - tail - 1e-3], q[u > 1 - tail + 1e-3]
    assert np.all(core / scale <= 1 + width + 1e-9)
    assert np.all(tail_part / scale >= 1 + width - 1e-9)
    assert tail_part.size == 0 or tail_part[-1] / scale == pytest.approx(2 + width, rel=1e-3)
    # the fraction of tail grains is `tail`
    assert np.mean(q / scale > 1 + width + 1e-9) == pytest.approx(tail, abs=2e-3)


def test_core_tail_without_tail_is_uniform():
    np.testing.assert_allclose(Strengths("core_tail", 0.2).quantile_table(),
                               Strengths("uniform", 0.2).quantile_table(), rtol=1e-12)


@pytest.mark.parametrize("kwargs, words", [
    (dict(distribution="gamma", width=2.5), "width of a gamma distribution must be in (0, 2]"),
    (dict(distribution="lognormal", width=0.0), "width of a lognormal distribution"),
    (dict(distribution="weibull", width=-0.1), "width of a weibull distribution"),
    (dict(distribution="weibull", width=float("nan")), "width of a weibull distribution"),
    (dict(distribution="core_tail", width=1.0), "width of a core_tail distribution must be in (0, 1)"),
    (dict(distribution="core_tail", width=0.1, tail=1.0), "tail must be a number in [0, 1)"),
    (dict(distribution="core_tail", width=0.1, tail=-0.1), "tail must be a number in [0, 1)"),
    (dict(distribution="gamma", width=0.1, tail=0.2), "tail must be 0 unless"),
    (dict(distribution="pareto", width=0.1), "distribution must be one of"),
])
def test_bad_parameters_give_one_line_errors_naming_the_key(kwargs, words):
    with pytest.raises(ValueError) as info:
        Strengths(**kwargs)
    msg = str(info.value)
    assert words in msg and "\n" not in msg and "got" in msg
    with pytest.raises(ValueError, match="tail|width|distribution"):
        Case(H_over_R=0.3, lam=math.inf, R_over_d=12, **kwargs)


def test_tail_reaches_case_and_scenario():
    case = Case(H_over_R=0.3, lam=math.inf, R_over_d=12, distribution="core_tail", width=0.1,
                tail=0.2)
    assert case.strengths() == Strengths("core_tail", 0.1, tail=0.2)
    assert case.to_json()["tail"] == 0.2
    spec = SCHEMA["fluctuations"]["keys"]["tail"]
    assert spec["default"] == 0.0 and spec["lo"] == 0 and spec["hi"] == 1
    assert set(SKEWED + ("core_tail",)) <= set(DISTRIBUTIONS)


@pytest.mark.parametrize("family, width, tail", [("lognormal", 0.3, 0.0), ("gamma", 0.3, 0.0),
                                                 ("weibull", 0.3, 0.0), ("core_tail", 0.1, 0.2)])
def test_short_engine_run_with_each_new_family(family, width, tail):
    case = Case(H_over_R=0.4, lam=math.inf, R_over_d=12, distribution=family, width=width,
                tail=tail, radius=1.0, replicas=2, bands=20, burn_in=5, seed=3)
    res = simulate(case)
    assert res.n_bands == 20
    assert 0.0 <= res.fractions["open"].value <= 1.0
    assert res.R_H is not None and 0.0 < res.R_H.value < 1.5
    again = simulate(case)
    np.testing.assert_array_equal(again.records_end, res.records_end)
    # the fluctuations differ from the uniform default's
    other = simulate(case.with_(distribution="uniform", width=0.1, tail=0.0))
    assert not np.array_equal(other.records_end, res.records_end)
