"""The Taichi engine against scipy, and the physics the fluctuating-band model must show."""
import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_shear import Case, narrow_band, simulate
from taichi_shear.model.lattice import Lattice
from taichi_shear.model.reference import ReferenceGraph
from taichi_shear.model.strengths import Strengths

pytestmark = pytest.mark.usefixtures("taichi_cpu")


@pytest.mark.parametrize("stencil", [4, 8, 16, 32, 48])
@pytest.mark.parametrize("lam, xi, H_over_R", [(1.0, 0.0, 0.6), (np.inf, 1.5, 0.4), (0.0, 0.0, 0.9)])
@pytest.mark.parametrize("move_cost", ["grains", "endpoints"])
def test_relaxation_matches_dijkstra(stencil, lam, xi, H_over_R, move_cost):
    """Every band, warm start after warm start, is the scipy-Dijkstra minimum on its field,
    with the same move costs; the engine's band is the chain of grains of scipy's path."""
    from taichi_shear.model.engine.band_engine import BandEngine

    lattice = Lattice(H_over_R, 24, stencil, lam, move_cost=move_cost)
    engine = BandEngine(lattice, Strengths("uniform", 0.6), n_replicas=2, n_bands=25, burn_in=0,
                        xi=xi, seed=11, precision="f64")
    ref = ReferenceGraph(lattice)
    target = lattice.target_mask()
    for step in range(25):
        mu = engine.fields()["mu"]
        engine.advance(1)
        cost = engine.export()["records_cost"][:, -1]
        for b in range(2):
            ref.set_node_weight(lattice.node_weight(mu[b]))
            best, nodes = ref.band()
            assert cost[b] == pytest.approx(best, rel=1e-9)
            assert lattice.path_cost(lattice.node_weight(mu[b]), nodes) == pytest.approx(best, rel=1e-9)
            grains = engine.last_band(b)
            # continuous random strengths: the minimum is unique, so the bands are equal. With
            # "endpoints" the last move into a zero-weight target (axis; free top) is a tie
            # between mirror moves, e.g. (-2, 1) and (-2, -1) from (2, j): it pays c_u only.
            expected = lattice.expand(nodes)
            if move_cost == "endpoints":
                grains, expected = grains[:-1], expected[:-1]
            np.testing.assert_array_equal(grains, expected)
            assert tuple(grains[0]) == (lattice.i_split, 0)
            assert target[tuple(engine.last_band(b)[-1])]
            if move_cost == "grains":     # a connected chain: 8-neighbour steps
                step_sizes = np.abs(np.diff(grains, axis=0))
                assert step_sizes.max() <= 1 and step_sizes.sum(axis=1).min() >= 1


def test_grains_of_a_move_are_its_exact_grid_traversal():
    """Each move crosses the grains a dense sampling of its segment finds, over its length."""
    from taichi_shear.model.lattice import move_cells, stencil_moves

    for a, b, L in stencil_moves(48):
        cells = move_cells(a, b)
        t = (np.arange(200000) + 0.5) / 200000
        x, y = np.floor(a * t + 0.5).astype(int), np.floor(b * t + 0.5).astype(int)
        change = np.r_[True, (np.diff(x) != 0) | (np.diff(y) != 0)]
        seen = list(zip(x[change], y[change]))
        assert [(i, j) for i, j, _ in cells] == seen
        for i, j, w in cells:
            assert w == pytest.approx(L * np.mean((x == i) & (y == j)), abs=1e-4)
    # the old convention: the two ends, half the length each
    assert move_cells(2, 1, "endpoints") == [(0, 0, 5 ** 0.5 / 2), (2, 1, 5 ** 0.5 / 2)]
    # a move through a corner steps diagonally there
    assert [(i, j) for i, j, _ in move_cells(3, 1)] == [(0, 0), (1, 0), (2, 1), (3, 1)]


def test_long_moves_pay_for_the_grains_they_cross():
    """A strong grain in the middle of a long move's segment now costs that move (it did not
    with endpoint costs), and the refresh renews it."""
    lattice = Lattice(0.5, 20, 32, 1.0)
    old = Lattice(0.5, 20, 32, 1.0, move_cost="endpoints")
    c = np.ones((lattice.n_r, lattice.n_h))
    nodes = np.array([(10, 0), (13, 1)])
    base = lattice.path_cost(c, nodes)
    c[11, 0] = 100.0                     # crossed by the move (3, 1) from (10, 0)
    assert lattice.path_cost(c, nodes) > base + 50
    assert old.path_cost(c, nodes) == pytest.approx(base)
    assert (11, 0) in map(tuple, lattice.expand(nodes))


def test_narrow_band_without_fluctuations():
    """mu == 1: every band is the same narrow band; open when shallow, not open when deep."""
    shallow = simulate(Case(H_over_R=0.3, lam=1.0, R_over_d=40, distribution="constant",
                            replicas=2, bands=3, burn_in=0))
    assert shallow.fractions["open"].value == 1.0
    assert len(set(shallow.records_end[:, :, 0].ravel())) == 1
    # the lattice band is a discretisation of the continuum one
    assert shallow.R_H.value == pytest.approx(narrow_band(0.3, 1.0).R_H_over_R, abs=0.03)
    omega_top = shallow.omega()[:, -1]
    i_end = shallow.records_end[0, 0, 0]
    assert np.all(omega_top[:i_end] == 1.0) and np.all(omega_top[i_end + 1:] == 0.0)
    deep = simulate(Case(H_over_R=1.2, lam=1.0, R_over_d=40, distribution="constant",
                         replicas=2, bands=3, burn_in=0))
    assert deep.fractions["open"].value == 0.0
    assert deep.R_H is None and deep.Omega_H0.value == 0.0


def test_free_surface_does_not_depend_on_gravity():
    """With no lid (P = 0) every g is lam = inf: the engine is handed the same lattice, the
    same pressure rows and the same knobs, so it computes the same bands. What it is handed
    is compared directly (the engine's determinism is tested above)."""
    from helpers import engine_inputs

    cases = [Case(H_over_R=0.5, g=g, P=0, R_over_d=24, replicas=2, bands=60, burn_in=10)
             for g in (0.01, 1, 100)]
    assert all(c.lam == np.inf for c in cases)
    ref = engine_inputs(cases[0])
    for c in cases[1:]:
        assert engine_inputs(c) == ref
    h = np.arange(cases[0].lattice().n_h) / 24
    np.testing.assert_array_equal(cases[0].lattice().row_pressure, 0.5 - h)     # p = H - h
    # and a lid makes g matter: the same g's give other rows
    lidded = [Case(H_over_R=0.5, g=g, P=1, R_over_d=24).lattice().row_pressure for g in (0.01, 100)]
    assert not np.array_equal(*lidded)


def _open_threshold(g, heights):
    """First H/R of the grid where fewer than half the bands are open."""
    for H in heights:
        r = simulate(Case(H_over_R=H, g=g, P=1, R_over_d=30, replicas=4, bands=150, burn_in=50))
        if r.fractions["open"].value < 0.5:
            return H
    return np.inf


def test_gravity_under_a_lid_pushes_the_band_out_and_opens_it():
    """Fixed P~ > 0: R_H grows with g~, and the open->closed transition moves to larger H/R."""
    R_H = [simulate(Case(H_over_R=0.3, g=g, P=1, R_over_d=30, replicas=6, bands=200,
                         burn_in=50)).R_H for g in (0.01, 1, 100)]
    low, mid, high = R_H
    assert high.value - low.value > 3 * np.hypot(low.stderr, high.stderr)
    assert low.value - 2 * low.stderr <= mid.value <= high.value + 2 * high.stderr
    heights = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    thresholds = [_open_threshold(g, heights) for g in (0.01, 1, 100)]
    assert thresholds[0] <= thresholds[1] <= thresholds[2]
    assert thresholds[0] < thresholds[2]


def test_scaling_every_strength_changes_no_band():
    rng = np.random.default_rng(5)
    values = rng.uniform(0.3, 1.7, 200)
    base = Case(H_over_R=0.6, lam=1.0, R_over_d=24, distribution="table", table=tuple(values),
                replicas=2, bands=80, burn_in=10)
    ref = simulate(base)
    for factor in (4.0, 3.0):
        other = simulate(base.with_(table=tuple(values * factor)))
        np.testing.assert_array_equal(other.records_end, ref.records_end)
        np.testing.assert_array_equal(other.occurrence, ref.occurrence)
        np.testing.assert_allclose(other.records_cost, factor * ref.records_cost, rtol=1e-9)


def test_margin_beyond_R_changes_no_observable():
    """The random numbers are a hash of (seed, replica, step, node), so columns added past R
    that no band reaches change nothing: the same bands and costs, the same maps with zeros
    in the added columns, the same observables."""
    base = Case(H_over_R=0.45, lam=1.0, R_over_d=30, replicas=6, bands=300, burn_in=50)
    narrow, wide = simulate(base), simulate(base.with_(margin=15))
    n_r = narrow.lattice.n_r
    assert wide.lattice.n_r > n_r
    np.testing.assert_array_equal(wide.records_end, narrow.records_end)
    np.testing.assert_array_equal(wide.records_cost, narrow.records_cost)
    np.testing.assert_array_equal(wide.records_kind, narrow.records_kind)
    for name in ("occurrence", "omega_halves"):
        a, b = getattr(narrow, name), getattr(wide, name)
        np.testing.assert_array_equal(b[:, :n_r], a)
        assert not b[:, n_r:].any()
    for a, b in ((narrow.R_H, wide.R_H), (narrow.W_H, wide.W_H), (narrow.Omega_H0, wide.Omega_H0)):
        assert a is not None and b is not None
        assert (a.value, a.stderr) == pytest.approx((b.value, b.stderr), rel=1e-12, abs=1e-15)


def test_same_seed_same_accumulators_and_replicas_are_independent():
    case = Case(H_over_R=0.5, lam=1.0, R_over_d=24, replicas=3, bands=50, burn_in=5, seed=9)
    a, b = simulate(case), simulate(case)
    np.testing.assert_array_equal(a.occurrence, b.occurrence)
    np.testing.assert_array_equal(a.omega_halves, b.omega_halves)
    np.testing.assert_array_equal(a.records_cost, b.records_cost)
    more = simulate(case.with_(replicas=5))          # replica b's stream does not see the others
    np.testing.assert_array_equal(more.records_end[:3], a.records_end)
    other = simulate(case.with_(seed=10))
    assert not np.array_equal(other.records_end, a.records_end)


_THREAD_SCRIPT = """
import hashlib, sys
from taichi_shear import Case, simulate
from taichi_shear.model.engine.runtime import init_taichi
init_taichi("cpu", threads=int(sys.argv[1]))
r = simulate(Case(H_over_R=0.5, lam=1.0, R_over_d=24, replicas=4, bands=40, burn_in=5, seed=3))
h = hashlib.sha256()
for a in (r.occurrence, r.omega_halves, r.records_end, r.records_cost):
    h.update(a.tobytes())
print(h.hexdigest())
"""


def test_one_and_two_threads_give_identical_accumulators():
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    digests = [subprocess.run([sys.executable, "-c", _THREAD_SCRIPT, str(n)], env=env,
                              capture_output=True, text=True, check=True).stdout.split()[-1]
               for n in (1, 2)]
    assert digests[0] == digests[1]


def test_only_requested_accumulators_are_allocated():
    r = simulate(Case(H_over_R=0.5, lam=1.0, R_over_d=20, replicas=2, bands=10, burn_in=0,
                      accumulate=()))
    assert r.occurrence is None and r.omega_halves is None and r.R_H is None
    assert r.fractions["open"].value + r.fractions["closed"].value + r.fractions["bottom"].value == 1
    from taichi_shear.model.engine.band_engine import BandEngine

    eng = BandEngine(Lattice(0.5, 20, 16, 1.0), Strengths(), 2, 10, 0, 0, 1,
                     want_occurrence=False, want_omega=False)
    assert eng.occurrence.shape == (1, 1, 1) and eng.omega.shape == (1, 1, 1)


def test_single_precision_agrees_with_double():
    """The same random numbers in f32 and f64: the bands are the same but where two paths'
    costs tie to within f32's rounding. Measured here: every band identical, costs within
    1.9e-7 relative (f32's epsilon is 1.2e-7); the bounds allow one band in a hundred and
    1e-6."""
    case = Case(H_over_R=0.4, lam=1.0, R_over_d=30, replicas=6, bands=300, burn_in=50)
    d, s = simulate(case), simulate(case.with_(precision="f32"))
    assert np.all(np.isfinite(s.records_cost))
    same = np.all(d.records_end == s.records_end, axis=-1)
    assert same.mean() >= 0.99, same.mean()
    np.testing.assert_allclose(s.records_cost[same], d.records_cost[same], rtol=1e-6)
    assert d.R_H is not None and s.R_H is not None
    if same.all():
        np.testing.assert_array_equal(s.occurrence, d.occurrence)
        assert s.R_H.value == d.R_H.value and s.W_H.value == d.W_H.value


_F32_SCRIPT = """
from taichi_shear import Case, simulate
r = simulate(Case(H_over_R=0.5, lam=1.0, R_over_d=20, replicas=2, bands=10, burn_in=2,
                  precision="f32"))
print(r.R_H.value)
"""


def test_single_precision_compiles_without_warnings():
    """f32 kernels are cast throughout: compiling them (no offline cache) prints no Taichi
    'Assign may lose precision' warning (one per cast would flood stderr)."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TI_OFFLINE_CACHE="0")
    proc = subprocess.run([sys.executable, "-c", _F32_SCRIPT], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "lose precision" not in proc.stderr and "Warning" not in proc.stderr
    assert 0 < float(proc.stdout.split()[-1]) < 1.2


@pytest.mark.parametrize("move_cost", ["grains", "endpoints"])
def test_steps_one_at_a_time_are_the_fused_band(move_cost):
    """advance_phase over every step of a band is advance(1): the same state, bit for bit."""
    from taichi_shear.model.engine.band_engine import BandEngine

    lattice = Lattice(0.6, 24, 32, 1.0, move_cost=move_cost)
    a, b = (BandEngine(lattice, Strengths("uniform", 0.3), 2, 12, 3, 1.0, 5) for _ in range(2))
    for _ in range(15):
        a.advance(1)
        for phase in BandEngine.PHASES:
            b.advance_phase(phase)
    assert a.steps == b.steps == 15
    sa, sb = a.get_state(), b.get_state()
    for name in BandEngine.STATE_ARRAYS:
        np.testing.assert_array_equal(sa[name], sb[name], err_msg=name)
    with pytest.raises(RuntimeError):
        b.advance_phase("search")


def test_importing_the_engine_prints_nothing_on_stdout():
    """stdout belongs to --json output: whichever module imports Taichi first, its banner
    stays off it (it would lead the JSON of `bench engine --breakdown --json`)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("ENABLE_TAICHI_HEADER_PRINT", "TI_SKIP_VERSION_CHECK")}
    out = subprocess.run([sys.executable, "-c", "import taichi_shear.model.engine"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""


@pytest.mark.parametrize("stencil, move_cost", [(8, "grains"), (32, "grains"),
                                                (48, "endpoints")])
def test_h_stays_a_consistent_lower_bound_that_is_exact_along_the_band(stencil, move_cost):
    """What the search relies on (search.py), checked against scipy band after band: h is
    below the exact cost-to-go everywhere, 0 on the targets, consistent on every move
    (h(u) <= cost + h(v), up to rounding), and exact on the band's own move ends after the
    update; and a resumed engine continues with the same h."""
    from scipy.sparse.csgraph import dijkstra

    from taichi_shear.model.engine.band_engine import BandEngine

    lattice = Lattice(0.6, 20, stencil, 1.0, move_cost=move_cost)
    ref = ReferenceGraph(lattice)
    eng = BandEngine(lattice, Strengths("lognormal", 0.25), 2, 40, 0, 1.3, 9)

    def exact_and_h(b):
        fields = eng.fields()
        ref.set_node_weight(fields["c"][b])
        exact = dijkstra(ref.graph.T.tocsr(), directed=True, indices=ref.targets,
                         min_only=True).reshape(lattice.n_r, lattice.n_h)
        return exact, fields["h"][b]

    for _ in range(4):
        for phase in ("search", "trace", "record", "update"):
            eng.advance_phase(phase)
        for b in range(2):
            exact, h = exact_and_h(b)
            assert (h <= exact * (1 + 1e-12)).all()
            ends = eng.last_move_ends(b)                  # the band's move ends, target first
            np.testing.assert_allclose(h[ends[:, 0], ends[:, 1]], exact[ends[:, 0], ends[:, 1]],
                                       rtol=1e-12)
        for phase in ("refresh", "repair"):
            eng.advance_phase(phase)
        for b in range(2):
            exact, h = exact_and_h(b)
            assert (h <= exact * (1 + 1e-12)).all()
            assert (h[lattice.target_mask()] == 0).all()
            hu, hv = h.ravel()[ref.src], h.ravel()[ref.dst]
            assert (hu <= ref.graph.data + hv + 1e-12 * np.abs(hu)).all()
        eng.advance(8)
    other = BandEngine(lattice, Strengths("lognormal", 0.25), 2, 40, 0, 1.3, 9)
    other.set_state(eng.get_state())
    eng.advance(5)
    other.advance(5)
    np.testing.assert_array_equal(eng.fields()["h"], other.fields()["h"])
    np.testing.assert_array_equal(eng.export()["records_cost"], other.export()["records_cost"])


@pytest.mark.parametrize("stencil", [4, 16, 32, 48])
@pytest.mark.parametrize("move_cost", ["grains", "endpoints"])
def test_crossers_table(stencil, move_cost):
    """The flat crossers table is the (move, interior grain) pairs in the order of the nested
    loop it replaces, with a -1 sentinel; the endpoints convention has none."""
    from taichi_shear.model.engine.stencil import crossers

    lattice = Lattice(0.6, 20, stencil, 1.0, move_cost=move_cost)
    xm, xcell = crossers(lattice)
    pairs = [(m, di, dj) for m, cells in enumerate(lattice.cells) for di, dj, _ in cells[1:-1]]
    assert list(zip(xm[:-1], xcell[:-1, 0], xcell[:-1, 1])) == pairs and xm[-1] == -1
    if move_cost == "endpoints":
        assert len(pairs) == 0


@pytest.mark.parametrize("stencil", [4, 32, 48])
def test_padded_layout_keeps_the_node_order_and_checkpoints_hold_the_plain_grids(stencil):
    """The kernels' flat padded layout (model/engine/layout.py): padded indices run in the order of
    (i, j), which the search's tie rule relies on; the pad is as wide as the longest move and
    holds what makes every test fail (h infinite, c zero, stop set, as on the targets); and
    the checkpoint holds (B, n_r, n_h) grids, which load back into an engine unchanged."""
    from taichi_shear.model.engine.band_engine import BandEngine
    from taichi_shear.model.engine.layout import Layout

    lattice = Lattice(0.5, 16, stencil, 1.0)
    lay = Layout(lattice)
    assert lay.pad == max(max(abs(a), abs(b)) for a, b, _ in lattice.moves)
    order = [lay.node(i, j) for i in range(lattice.n_r) for j in range(lattice.n_h)]
    assert order == sorted(order) and len(set(order)) == lattice.n_nodes
    grid = np.arange(2 * lattice.n_nodes, dtype=float).reshape(2, lattice.n_r, lattice.n_h)
    flat = lay.embed(grid, -1.0)
    np.testing.assert_array_equal(lay.interior(flat), grid)
    assert (flat == -1.0).sum() == 2 * (lay.size - lattice.n_nodes)

    eng = BandEngine(lattice, Strengths("uniform", 0.3), 2, 10, 0, 1.0, 5)
    eng.advance(4)
    inside = lay.embed(np.ones((2, lattice.n_r, lattice.n_h), dtype=bool), False)
    h, c = eng.h.to_numpy().reshape(2, -1), eng.c.to_numpy().reshape(2, -1)
    assert np.isinf(h[~inside]).all() and (c[~inside] == 0).all()
    assert np.isfinite(h[inside]).all() and (c[inside] > 0).any()
    stop = eng.stop.to_numpy()
    assert (stop[~inside[0]] == 1).all()
    assert ((lay.interior(stop) == 1) == lattice.target_mask()).all()
    # between bands every search's g is back to infinity (search.py), as a new engine has it
    assert np.isinf(eng.g.to_numpy()).all()
    state = eng.get_state()
    for name in ("h", "c", "mu"):
        assert state[name].shape == (2, lattice.n_r, lattice.n_h)
        np.testing.assert_array_equal(state[name], eng.fields()[name])
    other = BandEngine(lattice, Strengths("uniform", 0.3), 2, 10, 0, 1.0, 5)
    other.set_state(state)
    np.testing.assert_array_equal(other.h.to_numpy(), eng.h.to_numpy())
    np.testing.assert_array_equal(other.c.to_numpy(), eng.c.to_numpy())
    eng.advance(6)
    other.advance(6)
    np.testing.assert_array_equal(eng.export()["records_cost"], other.export()["records_cost"])
