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
    """lam = 1e-6 and 0, 1e6 and inf draw the same random numbers (a hash of seed, replica,
    step and node) on pressures that differ by ~1e-6: the same bands, and costs within
    1e-5 relative (measured: 3.3e-6 at 1e-6 against 0, 6.6e-7 at 1e6 against inf)."""
    a, b = (simulate(Case(H_over_R=0.35, lam=lam, R_over_d=30, replicas=6, bands=200,
                          burn_in=50)) for lam in (near, limit))
    np.testing.assert_array_equal(a.records_end, b.records_end)
    np.testing.assert_array_equal(a.records_kind, b.records_kind)
    np.testing.assert_array_equal(a.occurrence, b.occurrence)
    np.testing.assert_allclose(a.records_cost, b.records_cost, rtol=1e-5)
    assert a.fractions["open"].value == b.fractions["open"].value
    assert a.R_H is not None and b.R_H is not None
    assert a.R_H.value == b.R_H.value and a.R_H.stderr == b.R_H.stderr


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
