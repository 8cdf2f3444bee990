"""Tests of the fluctuation-free band (taichi_shear.model.narrow) and its CLI subcommand."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_shear.model.narrow import geodesic as geo
from taichi_shear.cli import main
from taichi_shear.model.narrow.band import (NarrowBand, band_radius_at, narrow_band, open_threshold,
                                 uniform_height, uniform_open_height)
from taichi_shear.model.physics import pressure

LAMS = [0.0, 1e-6, 0.01, 1.0, 100.0, 1e6, math.inf]
JSON_KEYS = {"kind", "H_over_R", "lam", "R_H_over_R", "h_axis_over_R", "dissipation", "profile"}


# ----------------------------------------------------------------------------- closed form
def _quad_height(r, A):
    """int_r^1 dx / sqrt(x^4/A^2 - 1) by quadrature. With x = a + u^2 (a = sqrt(A)) and
    x^4/A^2 - 1 = u^2 (x + a)(x^2/A + 1)/A the 1/sqrt singularity at x = a cancels exactly."""
    a = math.sqrt(A)

    def f(u):
        x = a + u * u
        return 2.0 / math.sqrt((x + a) * (x * x / A + 1.0) / A)

    val, _ = quad(f, math.sqrt(r - a), math.sqrt(1.0 - a), epsabs=0.0, epsrel=1e-13, limit=200)
    return val


@pytest.mark.parametrize("A", [0.01, 0.2, 0.5, 0.9, 0.999])
def test_uniform_closed_form_matches_quadrature(A):
    a = math.sqrt(A)
    for r in [a, a + 1e-9, a + 0.3 * (1 - a), 0.5 * (a + 1), 1 - 1e-6 * (1 - a)]:
        exact = _quad_height(r, A)
        assert uniform_height(r, A) == pytest.approx(exact, rel=1e-8, abs=1e-15)
    assert uniform_height(1.0, A) == 0.0


def test_paper_hypergeometric_form_on_its_principal_branch():
    """The paper's r sqrt(z-1) 2F1(3/4,1;5/4;z), z = r^4/A^2 > 1, differs from ours by a constant."""
    mp = pytest.importorskip("mpmath")
    A = 0.4

    def paper(r):
        z = mp.mpf(r) ** 4 / A ** 2
        return complex(r * mp.sqrt(z - 1) * mp.hyp2f1(0.75, 1, 1.25, z))

    for r in [0.7, 0.8, 0.95]:
        # h(r) = Phi(r) - Phi(R): Phi decreases with r; the complex constant of the branch cancels
        diff = paper(r) - paper(1.0)
        assert abs(diff.imag) < 1e-12
        assert diff.real == pytest.approx(uniform_height(r, A), rel=1e-10)


def test_uniform_closed_form_rejects_out_of_range():
    with pytest.raises(ValueError):
        uniform_height(0.1, 0.25)      # below the turning point sqrt(A) = 0.5
    with pytest.raises(ValueError):
        uniform_height(0.8, 1.5)


@pytest.mark.parametrize("H", [0.1, 0.3])
def test_uniform_shooting_agrees_with_closed_form(H):
    band = narrow_band(H, 0.0)
    a = band.R_H_over_R
    assert band.kind == "open"
    assert uniform_open_height(a) == pytest.approx(H, rel=1e-8)
    # E = int r^2 ds along h(r); with z = r^4/a^4, ds = sqrt(z/(z-1)) dr. Same substitution.
    f = lambda u: 2 * u * (a + u * u) ** 2 * math.sqrt(
        (a + u * u) ** 4 / ((a + u * u) ** 4 - a ** 4)) if u > 0 else 2 * a ** 2 * math.sqrt(a / 4)
    E, _ = quad(f, 0.0, math.sqrt(1 - a), epsrel=1e-12, limit=200)
    assert band.dissipation == pytest.approx(E * float(pressure(0.0, H, 0.0)), rel=1e-7)


def test_internal_pressure_matches_physics():
    for lam in LAMS:
        for H in (0.3, 2.0):
            for h in (0.0, 0.5 * H, 0.99 * H):
                p, dlogp = geo.p_dlogp(h, H, lam)
                assert p == pytest.approx(float(pressure(h, H, lam)), rel=1e-14)
                eps = 1e-6 * H
                dp = (float(pressure(h + eps, H, lam)) - float(pressure(h - eps, H, lam))) / (2 * eps)
                assert dlogp * p == pytest.approx(dp, rel=1e-6, abs=1e-8)


# ----------------------------------------------------------------------------- robustness
def _check_band(band: NarrowBand, H, lam):
    assert band.kind in ("open", "closed", "bottom")
    prof = band.profile
    assert prof.ndim == 2 and prof.shape[1] == 2 and prof.shape[0] >= 2
    assert np.all(np.isfinite(prof))
    assert math.isfinite(band.dissipation) and band.dissipation > 0
    assert tuple(prof[0]) == (1.0, 0.0)
    assert np.all(prof[:, 0] >= -1e-12) and np.all(prof[:, 1] >= -1e-12)
    assert np.all(prof[:, 1] <= H * (1 + 1e-12))
    if band.kind == "open":
        assert 0 < band.R_H_over_R < 1 and band.h_axis_over_R is None
        assert prof[-1] == pytest.approx([band.R_H_over_R, H], abs=1e-12)
    elif band.kind == "closed":
        assert band.R_H_over_R is None and 0 < band.h_axis_over_R < H
        assert prof[-1] == pytest.approx([0.0, band.h_axis_over_R], abs=1e-12)
    else:
        assert band.R_H_over_R is None and band.h_axis_over_R is None
        assert prof[-1] == pytest.approx([0.0, 0.0])
        assert band.dissipation == pytest.approx(float(pressure(0.0, H, lam)) / 3, rel=1e-14)
    out = band.to_json()
    assert set(out) == JSON_KEYS
    json.dumps(out, allow_nan=False)
    assert out["lam"] == ("inf" if math.isinf(lam) else lam)
    assert len(band.describe().splitlines()) >= 3


@pytest.mark.parametrize("lam", LAMS)
def test_grid_has_no_nan_and_kinds_are_ordered(lam):
    kinds = []
    for H in (0.01, 0.05, 0.2, 0.5, 0.8, 1.5, 3.0):
        band = narrow_band(H, lam)
        _check_band(band, H, lam)
        kinds.append(band.kind)
    # open for shallow layers, never open again once it stopped being open
    assert kinds[:3] == ["open"] * 3
    first = kinds.index(next(k for k in kinds if k != "open"))
    assert all(k != "open" for k in kinds[first:])
    assert kinds[-1] == ("bottom" if lam == 0 else "closed")


@pytest.mark.parametrize("H", [0.2, 0.3, 0.6])
def test_continuous_at_both_lam_limits_open(H):
    b0, b_small = narrow_band(H, 0.0), narrow_band(H, 1e-6)
    b_inf, b_big = narrow_band(H, math.inf), narrow_band(H, 1e6)
    assert b_inf.kind == b_big.kind == "open"
    assert b_big.R_H_over_R == pytest.approx(b_inf.R_H_over_R, abs=1e-5)
    assert b_big.dissipation == pytest.approx(b_inf.dissipation, rel=1e-4)
    if H < 0.35:   # uniform pressure is open only below H* ~ 0.37
        assert b0.kind == b_small.kind == "open"
        assert b_small.R_H_over_R == pytest.approx(b0.R_H_over_R, abs=1e-5)
        assert b_small.dissipation == pytest.approx(b0.dissipation, rel=1e-4)


def test_continuous_at_both_lam_limits_buried():
    H = 1.0
    b0, b_small = narrow_band(H, 0.0), narrow_band(H, 1e-6)
    # Any pressure gradient lifts the bottom band into a dome (bowing it up by delta lowers p
    # at first order but lengthens it only at second order), so lam = 1e-6 gives a dome of
    # height ~ (|p'|/p)/6 ~ 1.7e-6 R: the lam -> 0 limit is the bottom band, continuously.
    assert b0.kind == "bottom" and b_small.kind == "closed"
    assert 0 < b_small.h_axis_over_R < 1e-5
    assert b_small.dissipation == pytest.approx(b0.dissipation, rel=1e-4)
    b_inf, b_big = narrow_band(H, math.inf), narrow_band(H, 1e6)
    assert b_inf.kind == b_big.kind == "closed"
    assert b_big.h_axis_over_R == pytest.approx(b_inf.h_axis_over_R, abs=1e-5)
    assert b_big.dissipation == pytest.approx(b_inf.dissipation, rel=1e-4)


def test_shallow_layers_open_deep_layers_not():
    for lam in LAMS:
        assert narrow_band(0.2, lam).kind == "open"
        assert narrow_band(3.0, lam).kind != "open"


# ----------------------------------------------------------------------------- physics checks
def test_shallow_layer_asymptotics():
    """For H << R the band is r = 1 - delta(h), delta small: the linearised Euler-Lagrange
    equation (p delta')' = -2 p with delta(0) = 0 and a regular top gives 1 - R_H = H^2 for
    uniform p and H^2/2 for p = H - h. Corrections are O(H)."""
    H = 0.01
    assert 1 - narrow_band(H, 0.0).R_H_over_R == pytest.approx(H ** 2, rel=0.02)
    assert 1 - narrow_band(H, math.inf).R_H_over_R == pytest.approx(H ** 2 / 2, rel=0.02)


def test_free_surface_position_is_plausible():
    """The Fenistein-van Hecke law 1 - R_H/R = (H/R)^2.5 is an empirical fit over roughly
    0.1 < H/R < 0.6 of the *wide* zone; the narrow band is known to follow it roughly
    (Unger et al. 2004), so ask for agreement within a factor 2 at H/R = 0.3, where neither the
    shallow asymptote (H^2/2) nor the open-closed transition (H ~ 0.73) is close."""
    H = 0.3
    dev = 1 - narrow_band(H, math.inf).R_H_over_R
    assert 0.5 < dev / H ** 2.5 < 2.0


def test_gravity_pushes_open_band_outward():
    # README "The model": R_H grows with g at fixed P_ext, i.e. with lam.
    rh = [narrow_band(0.3, lam).R_H_over_R for lam in (0.0, 0.01, 1.0, 100.0, math.inf)]
    assert all(b > a for a, b in zip(rh, rh[1:]))


def test_band_meets_loaded_top_at_right_angle():
    band = narrow_band(0.6, 1.0)
    r, h = band.profile[-3:, 0], band.profile[-3:, 1]
    slope = (r[-1] - r[-2]) / (h[-1] - h[-2])
    assert abs(slope) < 0.05


def test_dome_meets_axis_horizontally():
    # a smooth surface of revolution: every other solution turns like 1/r^2 near the axis
    band = narrow_band(1.0, math.inf)
    r, h = band.profile[-2:, 0], band.profile[-2:, 1]
    assert band.kind == "closed" and abs((h[1] - h[0]) / (r[1] - r[0])) < 0.05


def test_vanishing_gradient_gives_bottom_band():
    # domes lower than 1e-12 R are reported as the bottom band (documented cut-off)
    assert narrow_band(2.0, 1e-13).kind == "bottom"
    assert narrow_band(2.0, 1e-9).h_axis_over_R == pytest.approx(1e-8 / 6, rel=1e-3)


def _resample(profile, n=4001):
    """Dense cubic resampling of a profile in arc length (a smooth base curve for perturbing)."""
    from scipy.interpolate import CubicSpline
    seg = np.hypot(*np.diff(profile, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-14])
    pts = profile[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    spl = CubicSpline(s, pts)
    t = np.linspace(0.0, s[-1], n)
    return spl(t), spl(t, 1), t / s[-1]


def _cost(pts, H, lam):
    mid = 0.5 * (pts[1:] + pts[:-1])
    ds = np.hypot(*np.diff(pts, axis=0).T)
    return float(np.sum(mid[:, 0] ** 2 * pressure(mid[:, 1], H, lam) * ds))


@pytest.mark.parametrize("H,lam", [(0.3, 0.0), (0.6, 1.0), (0.5, math.inf), (1.0, math.inf),
                                   (1.0, 1.0)])
def test_band_beats_perturbed_curves(H, lam):
    """Variational check: moving the band along its normal by eps * bump(s) (bumps vanish at
    the split; at the free end the normal is along the top / the axis, so the end slides along
    it) never lowers E. All costs use the same quadrature, so its error cancels."""
    band = narrow_band(H, lam)
    pts, tan, u = _resample(band.profile)
    normal = np.column_stack([-tan[:, 1], tan[:, 0]]) / np.hypot(*tan.T)[:, None]
    E0 = _cost(pts, H, lam)
    assert E0 == pytest.approx(band.dissipation, rel=1e-4)
    for bump in (np.sin(0.5 * np.pi * u), np.sin(np.pi * u), np.sin(2 * np.pi * u),
                 u * (1 - u) ** 2):
        for eps in (0.02, -0.02):
            new = pts + eps * bump[:, None] * normal
            if band.kind == "open":
                new[-1, 1] = H                       # keep the end on the top
                new = new[new[:, 1] <= H]
                new = np.vstack([new, [new[-1, 0], H]])
            else:
                new[-1, 0] = 0.0                     # keep the end on the axis
            new[:, 1] = np.clip(new[:, 1], 0.0, H)
            new[:, 0] = np.maximum(new[:, 0], 0.0)
            assert _cost(new, H, lam) > E0


# ----------------------------------------------------------------------------- threshold
@pytest.fixture(scope="module")
def thresholds():
    return {lam: open_threshold(lam) for lam in (0.0, 0.01, 1.0, 100.0, math.inf)}


def test_open_threshold_grows_and_saturates(thresholds):
    t = thresholds
    assert t[0.01] < t[1.0] < t[100.0]
    assert t[0.0] <= t[0.01] < 1.05 * t[0.0]            # saturates as lam -> 0
    assert t[100.0] <= t[math.inf] < 1.01 * t[100.0]     # and as lam -> inf
    # lam = 0: the open band stops winning before its family folds away at H = 0.4224
    assert t[0.0] < 0.4224


def test_open_threshold_is_solved_once_per_lam(thresholds):
    """A second call for a lam (the finder's start row, then a check of it) is the first
    call's value, not a second solve; the same lam written as an int is the same key."""
    from taichi_shear.model.narrow import band as narrow

    before = narrow._open_threshold.cache_info()
    assert open_threshold(1) == thresholds[1.0] and open_threshold(math.inf) == thresholds[math.inf]
    after = narrow._open_threshold.cache_info()
    assert after.hits == before.hits + 2 and after.misses == before.misses


def test_open_threshold_separates_kinds(thresholds):
    for lam in (0.01, math.inf):
        H = thresholds[lam]
        assert narrow_band(0.995 * H, lam).kind == "open"
        assert narrow_band(1.005 * H, lam).kind == "closed"


# ----------------------------------------------------------------------------- helpers / errors
def test_band_radius_at():
    band = narrow_band(0.55, 0.5)
    assert band.kind == "open"
    assert band_radius_at(band, 0.0) == pytest.approx(1.0, abs=1e-12)
    assert band_radius_at(band, 0.55) == pytest.approx(band.R_H_over_R, abs=1e-12)
    hs = np.linspace(0.0, 0.55, 23)
    rs = band_radius_at(band, hs)
    assert rs.shape == hs.shape and np.all(np.isfinite(rs)) and np.all(np.diff(rs) < 0)
    with pytest.raises(ValueError):
        band_radius_at(band, 0.6)
    with pytest.raises(ValueError):
        band_radius_at(narrow_band(1.0, 0.0), 0.0)   # a bottom band


@pytest.mark.parametrize("H,lam,name", [(-1.0, 1.0, "H_over_R"), (0.0, 1.0, "H_over_R"),
                                        (math.nan, 1.0, "H_over_R"), (math.inf, 1.0, "H_over_R"),
                                        ("x", 1.0, "H_over_R"), (0.5, -1.0, "lam"),
                                        (0.5, math.nan, "lam"), (0.5, "big", "lam")])
def test_invalid_input_raises_one_line(H, lam, name):
    with pytest.raises(ValueError) as err:
        narrow_band(H, lam)
    assert name in str(err.value) and "\n" not in str(err.value)
    if name == "lam":
        with pytest.raises(ValueError):
            open_threshold(lam)


def test_cli_json(capsys):
    assert main(["narrow", "--H-over-R", "0.6", "--lam", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == JSON_KEYS
    assert out["kind"] == "open" and out["lam"] == 1.0 and out["profile"][0] == [1.0, 0.0]
    assert main(["narrow", "--H-over-R", "0.6", "--lam", "inf", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lam"] == "inf" and out["h_axis_over_R"] is None
    assert main(["narrow", "--H-over-R", "1", "--lam", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "bottom" and out["R_H_over_R"] is None


def test_cli_text(capsys):
    assert main(["narrow", "--H-over-R", "0.6", "--lam", "0"]) == 0
    text = capsys.readouterr().out
    assert "kind" in text and "dissipation" in text


@pytest.mark.parametrize("argv,word", [
    (["narrow", "--H-over-R", "-0.5", "--lam", "1"], "--H-over-R"),
    (["narrow", "--H-over-R", "0", "--lam", "1"], "--H-over-R"),
    (["narrow", "--H-over-R", "0.5", "--lam", "-1"], "--lam"),
    (["narrow", "--H-over-R", "0.5", "--lam", "many"], "--lam"),
    (["narrow", "--H-over-R", "0.5", "--lam", "nan"], "--lam"),
])
def test_cli_bad_arguments(argv, word, capsys):
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0]


@pytest.mark.parametrize("lam", [0.0, 0.25, 1.0, 4.0, 100.0, math.inf])
def test_the_written_out_ode_is_the_general_one_with_one_layer(lam):
    """geodesic._rhs (the one-layer ODE, written out for speed) gives the same floats as
    geodesic_rhs with w = p from p_dlogp, above and below the top surface and on it."""
    from taichi_shear.model.narrow.geodesic import _rhs, geodesic_rhs, p_dlogp

    H = 0.7
    general = geodesic_rhs(lambda h: p_dlogp(h, H, lam))
    rng = np.random.default_rng(5)
    for h in [0.0, 0.3, H, H + 1e-9, *rng.uniform(0.0, H, 20)]:
        y = np.array([rng.uniform(0.05, 1.2), h, rng.uniform(-3.2, 3.2), rng.uniform(0, 1)])
        assert _rhs(H, lam)(0.0, y) == general(0.0, y)
