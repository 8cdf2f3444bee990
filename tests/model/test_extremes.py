"""Numerical stability at the extremes: both lam limits, very thin and very deep layers, f32."""
import math

import numpy as np
import pytest

from taichi_shear import Case, simulate

pytestmark = pytest.mark.usefixtures("taichi_cpu")


def finite_result(r):
    assert np.all(np.isfinite(r.records_cost)) and np.all(r.records_cost > 0)
    assert np.all(np.isfinite(r.omega())) and np.all(np.isfinite(r.occurrence_probability()))
    for est in (r.R_H, r.W_H, r.Omega_H0, r.h_axis, *r.fractions.values()):
        if est is not None:
            assert math.isfinite(est.value) and (est.stderr is None or math.isfinite(est.stderr))


@pytest.mark.parametrize("precision", ["f64", "f32"])
@pytest.mark.parametrize("lam", [0.0, 1e-6, 1e-3, 1e3, 1e6, math.inf])
def test_no_nan_across_lam(lam, precision):
    finite_result(simulate(Case(H_over_R=0.35, lam=lam, R_over_d=20, replicas=3, bands=40,
                                burn_in=10, precision=precision)))


@pytest.mark.parametrize("near, limit", [(1e-6, 0.0), (1e6, math.inf)])
def test_results_are_continuous_at_both_lam_limits(near, limit):
    a, b = (simulate(Case(H_over_R=0.35, lam=lam, R_over_d=30, replicas=6, bands=200,
                          burn_in=50)) for lam in (near, limit))
    assert a.fractions["open"].value == pytest.approx(b.fractions["open"].value, abs=0.05)
    if a.R_H is not None and b.R_H is not None:
        assert abs(a.R_H.value - b.R_H.value) <= 3 * math.hypot(a.R_H.stderr, b.R_H.stderr) + 1e-9


def test_a_layer_one_grain_thick_is_open():
    r = simulate(Case(H_over_R=0.05, lam=1.0, R_over_d=20, replicas=2, bands=20, burn_in=0))
    finite_result(r)
    assert r.lattice.n_h == 2 and r.fractions["open"].value == 1.0


def test_a_very_deep_layer_buries_the_band():
    r = simulate(Case(H_over_R=3.0, lam=math.inf, R_over_d=12, replicas=2, bands=20, burn_in=5))
    finite_result(r)
    assert r.fractions["open"].value == 0.0 and r.R_H is None and r.Omega_H0.value == 0.0


def test_coarsest_lattice_and_widest_refresh():
    r = simulate(Case(H_over_R=0.5, lam=1.0, R_over_d=4, replicas=2, bands=20, burn_in=0,
                      radius=10, width=0.9))
    finite_result(r)
