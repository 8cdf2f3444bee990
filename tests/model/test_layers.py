"""Layered material: the stack, its pressure and strength, the lattice through it
and the narrow band that refracts at its interfaces, against independent calculations."""
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from taichi_shear import Case, simulate
from taichi_shear.model.layers import Layer, LayersError, Stack, normalize_layers
from taichi_shear.model.narrow.band import narrow_band
from taichi_shear.model.physics import pressure

from helpers import engine_inputs

STRONG_BASE = [{"thickness": 0.3, "strength": 2.0}, {}]            # the band crosses
DENSE_BASE = [{"thickness": 0.3, "density": 2.0}, {}]              # q kinks, no jump
CRUST = [{"thickness": 0.3}, {"strength": 3.0}]                    # strong crust on top


# --- the stack ------------------------------------------------------------------------------
def test_adjacent_identical_layers_merge_and_one_plain_layer_is_no_stack():
    A = {"density": 2.0, "strength": 0.5}
    assert normalize_layers([dict(A, thickness=0.25), dict(A, thickness=0.125), {}]) == \
        (Layer(0.375, 2.0, 0.5), Layer(None, 1.0, 1.0))
    assert normalize_layers([{"thickness": 0.2}, dict(A, thickness=0.1), A]) == \
        (Layer(0.2), Layer(None, 2.0, 0.5))
    for plain in ([{}], [{"density": 1, "strength": 1}], [{"thickness": 0.2}, {}]):
        assert normalize_layers(plain) == ()
    assert normalize_layers([{"strength": 2}]) == (Layer(None, 1.0, 2.0),)


@pytest.mark.parametrize("bad, where", [
    ([], "layers: must be a non-empty list"),
    ([{"thickness": 0.2}, {"thickness": 0.3}], "layers[1].thickness: the top layer fills up"),
    ([{"density": 2}, {}], "layers[0].thickness: required"),
    ([{"thickness": 0.2, "density": 0}, {}], "layers[0].density: must be a finite number > 0"),
    ([{"thickness": 0.2}, {"strength": math.nan}], "layers[1].strength: must be"),
    ([{"thickness": 0.2}, {"colour": 1}], "layers[1].colour: unknown key"),
    ([{"thickness": True}, {}], "layers[0].thickness: must be"),
])
def test_bad_stacks_are_refused_in_one_line_naming_the_key(bad, where):
    with pytest.raises(LayersError) as err:
        normalize_layers(bad)
    assert err.value.one_line().startswith(where), err.value.one_line()
    with pytest.raises(ValueError) as err:
        Case(H_over_R=0.6, lam=1, layers=bad)
    msg = str(err.value)
    assert msg.startswith(where) and "\n" not in msg


def test_a_case_must_leave_room_for_the_top_layer():
    with pytest.raises(ValueError, match=r"^layers: .* 0.3 R thick .*H_over_R > 0.3 "
                                         r"\(got H_over_R = 0.3\)$"):
        Case(H_over_R=0.3, lam=1, layers=CRUST)
    with pytest.raises(ValueError, match=r"^layers: "):
        narrow_band(0.25, 1.0, CRUST)


@pytest.mark.parametrize("lam", [0.0, 0.5, 1.0, 4.0, math.inf])
def test_pressure_is_lithostatic_through_the_layers(lam):
    """p(h) = P_ext + int_h^H rho g dh', in physics.pressure's scaling: checked against a
    quadrature of the density and against the uniform pressure of the same column."""
    layers = normalize_layers([{"thickness": 0.2, "density": 3.0}, {"thickness": 0.15},
                               {"density": 0.5, "strength": 2.0}])
    H = 0.7
    st = Stack(layers, H, lam)
    h = np.linspace(0.0, H, 141)
    rho = np.where(h < 0.2, 3.0, np.where(h < 0.35, 1.0, 0.5))
    fine = np.linspace(0.0, H, 140001)                # the interfaces are nodes of it
    mid = 0.5 * (fine[1:] + fine[:-1])
    rho_f = np.where(mid < 0.2, 3.0, np.where(mid < 0.35, 1.0, 0.5))
    cum = np.concatenate([[0.0], np.cumsum(rho_f * np.diff(fine))])
    D = cum[-1] - np.interp(h, fine, cum)             # int_h^H rho dh'
    # pressure(h, H, lam) is a + b (H - h): the same with H - h -> D
    p_uniform = pressure(H - D, H, lam)
    np.testing.assert_allclose(st.pressure(h), p_uniform, rtol=1e-9, atol=1e-12)
    if math.isinf(lam):
        assert st.pressure(H) == 0.0                  # a free surface stays exactly free
    # p is continuous at the interfaces (q jumps only with the strength)
    for z in st.z:
        below, above = st.pressure(z - 1e-12), st.pressure(z + 1e-12)
        assert below == pytest.approx(above, abs=1e-9)
    np.testing.assert_array_equal(st.strength(h), np.where(h < 0.35 - 1e-9, 1.0, 2.0))
    assert rho[0] == 3.0


def test_a_grain_belongs_to_the_layer_holding_its_centre_the_upper_one_on_an_interface():
    lat = Case(H_over_R=0.6, lam=1, R_over_d=20, layers=CRUST).lattice()
    q, p = lat.row_factor, lat.row_pressure
    ratio = q / p
    # a lower layer 0.3 R thick holds exactly 0.3 R/d = 6 rows; the row on the interface
    # (h = 0.3) and every one above it are the crust's
    np.testing.assert_allclose(ratio[:6], 1.0, rtol=1e-15)
    np.testing.assert_allclose(ratio[6:], 3.0, rtol=1e-15)


# --- one layer is today's model, identical layers are one layer -----------------------------
SMALL = dict(R_over_d=20, stencil=16, replicas=2, bands=12, burn_in=4, seed=5)


@pytest.mark.usefixtures("taichi_cpu")
def test_one_plain_layer_is_todays_model_byte_for_byte():
    base = Case(H_over_R=0.5, lam=1.0, **SMALL)
    for plain in ([{}], [{"thickness": 0.2}, {"density": 1.0, "strength": 1.0}]):
        case = Case(H_over_R=0.5, lam=1.0, layers=plain, **SMALL)
        assert case == base and case.to_json() == base.to_json()
        lat = case.lattice()
        assert lat.row_factor is lat.row_pressure        # the same array: the same code path
        assert lat.layers == () and engine_inputs(case) == engine_inputs(base)


@pytest.mark.usefixtures("taichi_cpu")
def test_identical_layers_are_one_layer_exactly_on_the_lattice_and_in_the_narrow_band():
    A = {"density": 2.0, "strength": 1.5}
    split = [dict(A, thickness=0.25), dict(A, thickness=0.125), {"strength": 0.5}]
    whole = [dict(A, thickness=0.375), {"strength": 0.5}]
    a = Case(H_over_R=0.6, lam=1.0, layers=split, **SMALL)
    b = Case(H_over_R=0.6, lam=1.0, layers=whole, **SMALL)
    assert a.layers == b.layers == normalize_layers(whole) and len(a.layers) == 2
    assert a.lattice().row_factor.tobytes() == b.lattice().row_factor.tobytes()
    assert engine_inputs(a) == engine_inputs(b)       # the engine is handed the same numbers
    na, nb = narrow_band(0.6, 1.0, split), narrow_band(0.6, 1.0, whole)
    assert na.dissipation == nb.dissipation and na.profile.tobytes() == nb.profile.tobytes()
    # and a layer indistinguishable from its neighbour is (to rounding) no interface at all
    near = narrow_band(0.6, 1.0, [{"thickness": 0.3}, {"density": 1.0 + 1e-9}])
    assert near.R_H_over_R == pytest.approx(narrow_band(0.6, 1.0).R_H_over_R, abs=1e-7)


# --- the narrow band against a direct minimisation -----------------------------------------
def _direct_open(H, lam, layers, n=200):
    """min over r(h) (r(0) = 1, r(H) free) of the discretised E = int r^2 q ds: straight
    segments, Simpson's rule on each, a node on every interface so that each segment is one
    material; Newton-CG with the exact gradient. Independent of the shooting (it only shares
    Stack's p and s)."""
    st = Stack(normalize_layers(layers), H, lam)
    edges = np.concatenate([[0.0], st.z, [H]])
    h = np.unique(np.concatenate([np.linspace(a, b, max(8, int(round(n * (b - a) / H))) + 1)
                                  for a, b in zip(edges[:-1], edges[1:])]))
    dh, hm = np.diff(h), 0.5 * (h[1:] + h[:-1])
    k = st.layer_of(hm)
    q0, qm, q1 = (st.pressure(x, k) * st.s[k] for x in (h[:-1], hm, h[1:]))

    def E_grad(x):
        r = np.concatenate([[1.0], x])
        r0, r1 = r[:-1], r[1:]
        rm, dr = 0.5 * (r0 + r1), np.diff(r)
        L = np.hypot(dr, dh)
        f = (r0 ** 2 * q0 + 4 * rm ** 2 * qm + r1 ** 2 * q1) / 6.0
        g = np.zeros_like(r)
        g[1:] += dr / L * f + L * (2 * r1 * q1 + 4 * rm * qm) / 6.0
        g[:-1] += -dr / L * f + L * (2 * r0 * q0 + 4 * rm * qm) / 6.0
        return float(np.sum(L * f)), g[1:]

    start = narrow_band(H, lam).profile                  # the uniform band
    x0 = np.interp(h[1:], start[:, 1], start[:, 0])
    res = minimize(E_grad, x0, jac=True, method="Newton-CG", options={"xtol": 1e-12})
    return res.x[-1], res.fun


@pytest.mark.parametrize("H, lam, layers", [(0.6, 1.0, STRONG_BASE), (0.6, 1.0, DENSE_BASE),
                                            (0.5, math.inf, [{"thickness": 0.25,
                                                               "strength": 2.0}, {}])])
def test_two_layer_narrow_band_equals_a_direct_minimisation(H, lam, layers):
    band = narrow_band(H, lam, layers)
    R_H, E = _direct_open(H, lam, layers)
    assert band.kind == "open"
    assert band.R_H_over_R == pytest.approx(R_H, abs=2e-5)
    assert band.dissipation == pytest.approx(E, rel=1e-5)
    # the layers moved it: a strong or dense base pushes the band outward
    assert band.R_H_over_R > narrow_band(H, lam).R_H_over_R + 0.02


def test_the_band_refracts_by_snells_law_at_a_strength_interface():
    """q sin(phi) is continuous across the interface (phi from the vertical)."""
    band = narrow_band(0.6, 1.0, STRONG_BASE)
    r, h = band.profile[:, 0], band.profile[:, 1]
    st = Stack(normalize_layers(STRONG_BASE), 0.6, 1.0)
    z = float(st.z[0])

    def sin_phi(side):            # radial component of the unit tangent at z, one side
        near = (side * (h - z) > 1e-9) & (np.abs(h - z) < 0.08)
        slope = np.polyval(np.polyder(np.polyfit(h[near], r[near], 3)), z)     # dr/dh
        return abs(slope) / math.hypot(slope, 1.0)

    below = st.s[0] * st.pressure(z) * sin_phi(-1)
    above = st.s[1] * st.pressure(z) * sin_phi(+1)
    assert below == pytest.approx(above, rel=1e-3)
    # the jump is real: the tangent turns by about the strength ratio
    assert sin_phi(+1) > 1.5 * sin_phi(-1)


def _direct_creep(H, lam, layers, n=120):
    """min over h(r) on r in [0, 1] (h(1) = 0, h(0) free) of the discretised E with the
    band kept in the lower layer, h <= z (L-BFGS-B bounds): the family that meets the strong
    layer and runs under it."""
    st = Stack(normalize_layers(layers), H, lam)
    z = float(st.z[0])
    r = np.linspace(0.0, 1.0, n + 1)
    dr = np.diff(r)

    def E_grad(x):
        h = np.concatenate([x, [0.0]])
        q = st.pressure(h, 0) * st.s[0]
        dq = -st.a * st.rho[0] * st.s[0]
        w = r ** 2 * q
        dh = np.diff(h)
        L = np.hypot(dr, dh)
        E = np.sum(L * 0.5 * (w[1:] + w[:-1]))
        g = np.zeros_like(h)
        f = 0.5 * (w[1:] + w[:-1])
        g[1:] += dh / L * f + L * 0.5 * r[1:] ** 2 * dq
        g[:-1] += -dh / L * f + L * 0.5 * r[:-1] ** 2 * dq
        return float(E), g[:-1]

    start = z * np.minimum(1.0, (1.0 - r[:-1]) / 0.3)      # a ramp up to the interface
    res = minimize(E_grad, start, jac=True, method="L-BFGS-B",
                   bounds=[(0.0, z)] * n, options={"maxiter": 20000, "ftol": 1e-13,
                                                   "gtol": 1e-10})
    return res.fun, res.x


@pytest.mark.parametrize("lam", [1.0, math.inf])
def test_a_strong_crust_makes_the_band_run_under_it(lam):
    """The band cannot cross a crust three times as strong: it meets the interface
    tangentially and runs under it to the axis (closed at h = z), at the cost of a direct
    minimisation in the lower layer with h <= z, and below every open band's."""
    band = narrow_band(0.6, lam, CRUST)
    assert band.kind == "closed" and band.h_axis_over_R == pytest.approx(0.3, abs=1e-12)
    E, h = _direct_creep(0.6, lam, CRUST)
    assert band.dissipation == pytest.approx(E, rel=2e-4)
    assert np.sum(h > 0.3 - 1e-9) > 10              # the direct band rests on the interface
    R_H, E_open = _direct_open(0.6, lam, CRUST)      # best band through the crust
    assert E_open > band.dissipation


def test_two_interfaces_where_the_strength_steps_up_are_refused_by_the_narrow_band():
    with pytest.raises(ValueError, match=r"^narrow band: at most one interface") as err:
        narrow_band(0.8, 1.0, [{"thickness": 0.2}, {"thickness": 0.2, "strength": 2.0},
                               {"strength": 4.0}])
    assert "\n" not in str(err.value)


# --- the lattice's deterministic band approaches the layered narrow band --------------------
def _deterministic(H, lam, layers, R_over_d):
    return simulate(Case(H_over_R=H, lam=lam, R_over_d=R_over_d, distribution="constant",
                         replicas=2, bands=1, burn_in=0, layers=layers))


@pytest.mark.usefixtures("taichi_cpu")
def test_lattice_band_follows_the_layered_narrow_band():
    layered = _deterministic(0.6, 1.0, STRONG_BASE, 40)
    uniform = _deterministic(0.6, 1.0, None, 40)
    nb, nu = narrow_band(0.6, 1.0, STRONG_BASE), narrow_band(0.6, 1.0)
    assert layered.fractions["open"].value == 1.0
    assert layered.R_H.value == pytest.approx(nb.R_H_over_R, abs=0.02)
    # the shift the strong base causes (+0.10 R) is the continuum's to a grain
    shift, shift_narrow = layered.R_H.value - uniform.R_H.value, nb.R_H_over_R - nu.R_H_over_R
    assert shift == pytest.approx(shift_narrow, abs=1.0 / 40 + 0.005)


@pytest.mark.usefixtures("taichi_cpu")
@pytest.mark.parametrize("lam", [1.0, math.inf])
def test_lattice_band_runs_under_a_strong_crust_on_the_last_row_of_the_weak_layer(lam):
    """The narrow band runs along the underside of the crust (h = 0.3 R); on the lattice the
    grains of the interface row are the crust's, so the band runs one row lower: h = z - d,
    which tends to z as the grains shrink."""
    for R_over_d in (20, 40):
        r = _deterministic(0.6, lam, CRUST, R_over_d)
        assert r.fractions["closed"].value == 1.0
        assert r.h_axis.value == pytest.approx(0.3 - 1.0 / R_over_d, abs=1e-12)


@pytest.mark.slow
@pytest.mark.usefixtures("taichi_cpu")
def test_paper_size_lattice_band_follows_the_layered_narrow_band():
    for layers in (STRONG_BASE, DENSE_BASE):
        nb = narrow_band(0.6, 1.0, layers)
        for R_over_d in (100, 200):
            r = _deterministic(0.6, 1.0, layers, R_over_d)
            assert r.R_H.value == pytest.approx(nb.R_H_over_R, abs=0.01)
    r = _deterministic(0.6, 1.0, CRUST, 100)
    assert r.h_axis.value == pytest.approx(0.29, abs=1e-12)


@pytest.mark.usefixtures("taichi_cpu")
def test_the_summary_entry_names_the_stack_a_case_ran_with():
    """summary.json says which layers a case had; a uniform case's entry has no layers key."""
    stack = [{"thickness": 0.2, "strength": 2}, {"density": 1.5}]
    entry = simulate(Case(H_over_R=0.4, lam=1.0, R_over_d=20, replicas=2, bands=5, burn_in=1,
                          layers=stack)).summary()
    assert entry["layers"] == [{"thickness": 0.2, "density": 1.0, "strength": 2.0},
                               {"thickness": None, "density": 1.5, "strength": 1.0}]
    plain = simulate(Case(H_over_R=0.4, lam=1.0, R_over_d=20, replicas=2, bands=5,
                          burn_in=1)).summary()
    assert "layers" not in plain
