"""The linear split-bottom cell: its exact references and what a valid run needs.

The continuum narrow band is the vertical line above the split for any p(h); the lattice's
fluctuation-free band is that column exactly; the engine is the scipy minimum band after
band; no band reaches a side edge at the default width, and one that does is counted.
"""
import math

import numpy as np
import pytest

from taichi_shear import Case, simulate
from taichi_shear.model.lattice import Lattice
from taichi_shear.model.linear import (default_half_width, farthest_excursion, narrow_line,
                                       side_edge_bands)
from taichi_shear.model.physics import pressure
from taichi_shear.model.reference import ReferenceGraph
from taichi_shear.model.strengths import Strengths

LAMS = (0.0, 1.0, math.inf)


def _dissipation(x, h, H, lam):
    """int p ds along the polyline (x, h), finely sampled (mu = 1)."""
    t = np.linspace(0.0, 1.0, 4001)
    xs, hs = np.interp(t, np.linspace(0, 1, len(x)), x), np.interp(t, np.linspace(0, 1, len(h)), h)
    ds = np.hypot(np.diff(xs), np.diff(hs))
    p = pressure(0.5 * (hs[1:] + hs[:-1]), H, lam)
    return float(np.sum(p * ds))


@pytest.mark.parametrize("lam", LAMS + (0.25, 30.0))
def test_continuum_narrow_band_is_the_vertical_line(lam):
    """Its dissipation is int_0^H p dh, and every other path from the split to the top, tilted
    or wiggling, costs more (ds >= dh, with p >= 0)."""
    H = 0.7
    band = narrow_line(H, lam)
    assert band["X_H_over_R"] == 0.0 and np.all(band["profile"][:, 0] == 0.0)
    depth_integral = {0.0: 0.1 * H, 1.0: H ** 2 / 2 + 0.1 * H, math.inf: H ** 2 / 2,
                      0.25: 0.25 * H ** 2 / 2 + 0.1 * H, 30.0: H ** 2 / 2 + 0.1 / 30 * H}[lam]
    assert band["dissipation"] == pytest.approx(depth_integral, rel=1e-12)
    h = np.linspace(0.0, H, 50)
    assert _dissipation(np.zeros_like(h), h, H, lam) == pytest.approx(depth_integral, rel=1e-6)
    rng = np.random.default_rng(2)
    for _ in range(20):
        tilt = rng.normal(0, 0.3) * h
        wiggle = rng.normal(0, 0.05) * np.sin(np.pi * rng.integers(1, 6) * h / H)
        assert _dissipation(tilt + wiggle, h, H, lam) > band["dissipation"]


@pytest.mark.usefixtures("taichi_cpu")
@pytest.mark.parametrize("stencil", [4, 16, 32])
@pytest.mark.parametrize("lam", LAMS)
def test_deterministic_lattice_band_is_the_vertical_column(stencil, lam):
    """mu == 1: every band is the column above the split, exactly; X_H = 0 and W_H is half a
    grain (a one-grain band's shear rate is split over its two sides)."""
    r = simulate(Case(H_over_R=0.8, lam=lam, R_over_d=30, stencil=stencil, geometry="linear",
                      distribution="constant", replicas=2, bands=3, burn_in=0))
    lat = r.lattice
    assert np.all(r.records_span == lat.i_split)
    assert np.all(r.records_kind == 0) and np.all(r.records_end == (lat.i_split, lat.j_top))
    column = np.array([(lat.i_split, j) for j in range(lat.n_h)])
    cost = lat.path_cost(lat.node_weight(np.ones((lat.n_r, lat.n_h))), column)
    np.testing.assert_allclose(r.records_cost, cost, rtol=1e-12)
    assert r.X_H.value == 0.0 and r.X_H.stderr == 0.0
    assert r.W_H.value * lat.R_over_d == pytest.approx(0.5, abs=1e-12)
    occ = r.occurrence_probability()
    assert np.all(occ[lat.i_split] == 1.0) and occ.sum() == lat.n_h
    # the moving side is x < 0: left of the band, at every height
    om = r.omega()
    assert np.all(om[:lat.i_split] == 1.0) and np.all(om[lat.i_split] == 0.5)
    assert np.all(om[lat.i_split + 1:] == 0.0)
    assert all(x.value == 0.0 for x in r.profiles["X_h"])


@pytest.mark.usefixtures("taichi_cpu")
@pytest.mark.parametrize("stencil", [8, 32])
@pytest.mark.parametrize("lam, xi", [(0.0, 0.0), (1.0, 1.3), (math.inf, 1.5)])
def test_engine_equals_scipy_on_the_linear_lattice(stencil, lam, xi):
    """Every band, warm start after warm start, is the scipy-Dijkstra minimum on its field
    (weight 1 per column), and its recorded span is its leftmost and rightmost grain."""
    from taichi_shear.model.engine.band_engine import BandEngine

    lattice = Lattice(0.6, 24, stencil, lam, geometry="linear")
    assert lattice.n_r == 2 * lattice.i_split + 1 and np.all(lattice.radial_weight == 1.0)
    engine = BandEngine(lattice, Strengths("lognormal", 0.5), n_replicas=2, n_bands=25,
                        burn_in=0, xi=xi, seed=4)
    ref = ReferenceGraph(lattice)
    for _ in range(25):
        mu = engine.fields()["mu"]
        engine.advance(1)
        out = engine.export()
        for b in range(2):
            c = lattice.node_weight(mu[b])
            ref.set_node_weight(c)
            best, nodes = ref.band()
            assert out["records_cost"][b, -1] == pytest.approx(best, rel=1e-9)
            grains = engine.last_band(b)
            np.testing.assert_array_equal(grains, lattice.expand(nodes))
            assert tuple(out["records_span"][b, -1]) == (grains[:, 0].min(), grains[:, 0].max())


def test_side_edge_count_and_excursion():
    """A band touching column 0 or the last column counts once, whichever it touched."""
    span = np.array([[[5, 9], [0, 7], [3, 10]], [[4, 6], [0, 10], [5, 5]]])
    assert side_edge_bands(span, 11) == 3
    assert side_edge_bands(span, 12) == 2
    assert farthest_excursion(span, 5) == 5


@pytest.mark.usefixtures("taichi_cpu")
@pytest.mark.parametrize("lam", LAMS)
def test_no_band_reaches_a_side_edge_at_the_default_width_and_the_zone_is_centred(lam):
    """The default width holds every band with room to spare, and the zone is symmetric
    about the split in law: X_H is 0 within its error (the mean of the shear rate, whose
    jackknife error holds), and wider than the one-grain band of the narrow model."""
    r = simulate(Case(H_over_R=0.75, lam=lam, R_over_d=40, geometry="linear", replicas=8,
                      bands=300, burn_in=100, seed=5, accumulate=("omega",)))
    assert r.lattice.margin == default_half_width(30)
    s = r.summary()
    assert s["bands_at_side_edge"] == 0 and r.fractions["open"].value == 1.0
    # with room to spare: the farthest band stays within half the width
    assert 0 < s["farthest_excursion_over_d"] < r.lattice.margin / 2
    assert abs(r.X_H.value) <= 3 * r.X_H.stderr
    assert s["W_H_over_d"]["value"] > 0.5 + 5 * s["W_H_over_d"]["stderr"]


@pytest.mark.usefixtures("taichi_cpu")
def test_a_too_narrow_lattice_is_detected_and_reported():
    """Under a uniform pressure the side edge (a target of the kernels) 0.6 H away is cheaper
    than the top: the bands run there, and the summary counts them."""
    r = simulate(Case(H_over_R=1.0, lam=0.0, R_over_d=40, geometry="linear", margin=24,
                      replicas=2, bands=50, burn_in=10, accumulate=("omega",)))
    s = r.summary()
    assert s["bands_at_side_edge"] > 50 and s["half_width_over_d"] == 24
    assert s["farthest_excursion_over_d"] == 24


@pytest.mark.usefixtures("taichi_cpu")
def test_the_linear_cell_has_no_axis_observables():
    """X_H, not R_H; no Omega_H0, no h_axis: in the Result, the summary and the arrays."""
    from taichi_shear.results import case_arrays

    r = simulate(Case(H_over_R=0.5, lam=math.inf, R_over_d=20, stencil=8, geometry="linear",
                      replicas=2, bands=30, burn_in=5))
    for name in ("R_H", "Omega_H0", "h_axis"):
        with pytest.raises(AttributeError, match="linear cell has no"):
            getattr(r, name)
    s = r.summary()
    assert s["geometry"] == "linear" and s["H_over_d"] == 10
    assert not {"R_H_over_R", "Omega_H0", "h_axis_over_R", "fraction_closed"} & set(s)
    assert s["W_H_over_d"]["value"] == pytest.approx(s["W_H_over_R"]["value"] * 20)
    arrays = case_arrays(r)
    assert "r_over_R" not in arrays and "R_h" not in arrays
    assert arrays["x_over_R"][r.lattice.i_split] == 0.0 and "X_h" in arrays
    assert arrays["records_span"].shape == (2, 30, 2)


@pytest.mark.usefixtures("taichi_cpu")
def test_the_disk_is_what_it_was():
    """geometry: disk is the default and changes nothing: no span record, no new key in the
    case's JSON (so its .npz meta is the same bytes), the same lattice."""
    from taichi_shear.model.engine.band_engine import BandEngine

    case = Case(H_over_R=0.5, lam=1.0, R_over_d=20, stencil=8, replicas=2, bands=10, burn_in=2)
    assert case.geometry == "disk" and "geometry" not in case.to_json()
    assert "geometry" in case.with_(geometry="linear").to_json()
    lat = case.lattice()
    np.testing.assert_array_equal(lat.radial_weight, (np.arange(lat.n_r) / 20.0) ** 2)
    assert lat.i_split == 20 and lat.n_r == 25
    r = simulate(case)
    assert r.records_span is None and r.R_H is not None
    eng = BandEngine(lat, Strengths(), 2, 10, 0, 0, 1)
    assert eng.state_arrays == BandEngine.STATE_ARRAYS and "records_span" not in eng.export()
    with pytest.raises(AttributeError, match="disk cell has no X_H"):
        r.X_H


def test_bad_geometry_and_targets_are_refused():
    with pytest.raises(ValueError, match="geometry must be one of"):
        Case(H_over_R=0.5, lam=1.0, geometry="square")
    with pytest.raises(ValueError, match="target_stderr must be keyed by"):
        Case(H_over_R=0.5, lam=1.0, geometry="linear", target_stderr={"R_H": 0.01})
    with pytest.raises(ValueError, match="target_stderr must be keyed by"):
        Case(H_over_R=0.5, lam=1.0, target_stderr={"X_H": 0.01})


@pytest.mark.usefixtures("taichi_cpu")
def test_a_target_on_X_H_stops_the_sampling():
    r = simulate(Case(H_over_R=0.5, lam=1.0, R_over_d=20, stencil=8, geometry="linear",
                      replicas=4, bands=2000, burn_in=10, target_stderr={"X_H": 0.02}))
    assert r.target_met() is True and r.n_bands < 2000 and r.X_H.stderr <= 0.02


@pytest.mark.slow
@pytest.mark.usefixtures("taichi_cpu")
@pytest.mark.parametrize("lam", (0.0, math.inf))
def test_no_band_reaches_a_side_edge_of_a_deep_layer(lam):
    """H/d = 200 at the default width (the width study goes to 400: linear_width.md)."""
    r = simulate(Case(H_over_R=5.0, lam=lam, R_over_d=40, geometry="linear", replicas=4,
                      bands=400, burn_in=200, accumulate=("omega",)))
    assert r.side_edge_bands == 0
    assert farthest_excursion(r.records_span, r.lattice.i_split) < r.lattice.margin / 2
