"""lam from SI and from g~, P~, both ways; the bodies table; the inputs' checks."""
import math

import pytest

from taichi_shear.predict import InputError, units
from taichi_shear.predict.inputs import read_point


@pytest.mark.parametrize("rho, g, R, P", [(1500.0, 1.62, 0.1, 50.0), (2500.0, 9.80665, 0.045, 3.0),
                                          (1190.0, 8.1e-5, 0.02, 1e-3), (1800.0, 3.71, 2.0, 1e4)])
def test_lam_si_equals_the_papers_g_over_P(rho, g, R, P):
    # the paper's definition: g~ = g / g_earth, P~ = P / P0, P0 = rho g_earth (0.1 R)
    P0 = rho * 9.80665 * 0.1 * R
    assert units.reference_pressure(rho, R) == pytest.approx(P0, rel=1e-14)
    lam = units.lam_si(rho, g, R, P)
    assert lam == pytest.approx((g / 9.80665) / (P / P0), rel=1e-12)
    assert lam == pytest.approx(units.lam_dimensionless(g / units.G_EARTH, P / P0), rel=1e-12)
    # and back: the lid pressure that gives this lam is P
    assert units.lid_pressure_for(lam, rho, g, R) == pytest.approx(P, rel=1e-12)


def test_lam_is_the_models_overburden():
    # the model's lid is an overburden of 0.1 R / lam: P_ext / (rho g) = 0.1 R / lam
    from taichi_shear.model.physics import LID_OVERBURDEN

    assert units.LID_OVERBURDEN == LID_OVERBURDEN
    rho, g, R, P = 1600.0, 1.62, 0.3, 40.0
    lam = units.lam_si(rho, g, R, P)
    assert P / (rho * g) == pytest.approx(LID_OVERBURDEN * R / lam, rel=1e-12)


def test_limits():
    assert units.lam_si(1500.0, 1.62, 0.1, 0.0) == math.inf          # free surface
    assert units.lam_si(1500.0, 0.0, 0.1, 10.0) == 0.0              # weightless under a lid
    assert units.lam_dimensionless(2.0, 0.0) == math.inf
    assert units.lid_pressure_for(math.inf, 1500.0, 1.62, 0.1) == 0.0
    with pytest.raises(ValueError):
        units.lam_si(1500.0, 0.0, 0.1, 0.0)


def test_bodies():
    assert units.gravity("earth") == units.G_EARTH == 9.80665
    assert units.gravity("Moon") == 1.62
    assert units.gravity(" bennu ") == pytest.approx(4.892 / 245.0**2, rel=0.01)
    assert units.gravity("ryugu") == pytest.approx(30.0 / 448.0**2, rel=0.01)
    assert units.gravity("3.5") == 3.5
    for bad in ("pluto", "-1", "nan", "inf"):
        with pytest.raises(ValueError):
            units.gravity(bad)
    assert set(units.body_names()) >= {"earth", "moon", "mars", "ceres", "bennu"}


def test_point_si_and_dimensionless_agree():
    si = read_point(H=0.04, R=0.1, g="moon", P=50.0, density=1500.0, d=2e-4)
    assert si.units == "SI"
    assert si.H_over_R == pytest.approx(0.4)
    assert si.R_over_d == pytest.approx(500.0)
    dl = read_point(H_over_R=0.4, g=si.g_tilde, P=si.P_tilde)
    assert dl.lam == pytest.approx(si.lam, rel=1e-12)
    assert read_point(H_over_R=0.4, lam="inf").lam == math.inf
    assert read_point(H=0.04, R=0.1, g="moon", P=0, density=1500.0).lam == math.inf
    # a body name as g~ is that body's g / g_earth
    assert read_point(H_over_R=0.4, g="moon", P=1.0).g_tilde == pytest.approx(1.62 / 9.80665)


@pytest.mark.parametrize("kwargs, flag", [
    (dict(H=0, R=0.1, g=1.62, P=1, density=1500), "--H"),
    (dict(H=-1, R=0.1, g=1.62, P=1, density=1500), "--H"),
    (dict(H=0.1, R=0, g=1.62, P=1, density=1500), "--R"),
    (dict(H=0.1, R=0.1, g=1.62, P=1, density=0), "--density"),
    (dict(H=0.1, R=0.1, g=1.62, P=-1, density=1500), "--P"),
    (dict(H=0.1, R=0.1, g="pluto", P=1, density=1500), "--g"),
    (dict(H=0.1, R=0.1, g=1.62, P=1), "--density"),
    (dict(H_over_R=0.4, lam=1, g=1, P=1), "--lam"),
    (dict(H_over_R=0.4, H=0.1), "--H-over-R"),
    (dict(lam=1, R=0.1), "--lam"),
    (dict(H_over_R=0.4), "--lam"),
    (dict(H_over_R=0.4, lam=-1), "--lam"),
    (dict(H_over_R=0, lam=1), "--H-over-R"),
    (dict(H_over_R=0.4, lam=1, R_over_d=0), "--R-over-d"),
    (dict(H=0.1, R=0.1, g=1.62, P=1, density=1500, d=1e-3, R_over_d=100), "--d"),
    (dict(H=0.1, R=0.1, g=0, P=0, density=1500), "--g"),
])
def test_bad_input_names_the_option(kwargs, flag):
    with pytest.raises(InputError) as err:
        read_point(**kwargs)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(flag + " ")
