"""The benchmark command runs and reports what it promises (speed itself is never asserted)."""
import json

import pytest

from taichi_shear.cli import main

pytestmark = pytest.mark.usefixtures("taichi_cpu")


def test_bench_engine_json_has_the_contract_keys(capsys):
    assert main(["bench", "engine", "--json", "--seconds", "0.2", "--replicas", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"bands_per_s", "scipy_bands_per_s", "ratio"} <= set(out)
    assert out["bands_per_s"] > 0 and out["scipy_bands_per_s"] > 0
    assert out["ratio"] == pytest.approx(out["bands_per_s"] / out["scipy_bands_per_s"])
    assert out["lattice"]["R_over_d"] == 100 and out["lattice"]["stencil"] == 32
    assert out["lattice"]["move_cost"] == "grains"
    assert [o["move_cost"] for o in out["others"]] == ["grains", "endpoints"]
    for o in out["others"]:
        assert o["ratio"] == pytest.approx(o["bands_per_s"] / o["scipy_bands_per_s"])
    # scipy and the engine took turns: a ratio per slice, each of a real measurement
    for row in [out, *out["others"], *out["scaling"]["sizes"]]:
        assert len(row["slice_ratios"]) == out["slices"] >= 2
        assert all(r > 0 for r in row["slice_ratios"])


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "engine", "--seconds", "-1"]) == 2
    assert main(["bench", "gpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--seconds" in err[0] and "engine" in err[1]


def test_breakdown_steps_add_up_and_report_the_work():
    """The breakdown times every step of a band and reports the engine's work per band; the
    steps run one by one are the fused band exactly (the same records and field)."""
    from taichi_shear.study.bench import bench_breakdown, format_breakdown
    from taichi_shear.model.engine.band_engine import BandEngine

    out = bench_breakdown(R_over_d=24, replicas=2, bands=4, warm_up=2)
    assert list(out["phases"]) == list(BandEngine.PHASES)
    assert all(t >= 0 for t in out["phases"].values())
    assert out["phase_sum"] == pytest.approx(sum(out["phases"].values()))
    assert out["fused"] > 0 and out["same_as_fused"] is True
    assert out["nodes_settled"] > 0 and out["nodes_lowered"] > 0
    text = format_breakdown(out)
    assert "search" in text and "expanded" in text


def test_a_pair_is_measured_in_alternating_slices(monkeypatch):
    """_pair gives each side `seconds` in `slices` turns, scipy first, and each rate is the
    side's bands over its time (the turns are recorded by stand-ins for both loops)."""
    from taichi_shear.study import bench

    turns = []

    class Side:
        def __init__(self, name, bands_per_turn, seconds_per_turn):
            self.name, self.n, self.t = name, bands_per_turn, seconds_per_turn

        def __call__(self, *args, **kwargs):
            return self

        def run(self, seconds):
            turns.append((self.name, seconds))
            return self.n, self.t

    monkeypatch.setattr(bench, "_ScipyBands", Side("scipy", 3, 1.5))
    monkeypatch.setattr(bench, "_EngineBands", Side("engine", 40, 0.5))
    rate, scipy_rate, ratios = bench._pair(None, None, 1.0, 8, 6.0, slices=3)
    assert turns == [("scipy", 2.0), ("engine", 2.0)] * 3
    assert rate == pytest.approx(80.0) and scipy_rate == pytest.approx(2.0)
    assert ratios == pytest.approx([40.0] * 3)


def test_bench_engine_reports_the_scaling_table():
    """Every size gets its own scipy measurement and ratio; the exponent is the slope of time
    per band against nodes (speed itself is not asserted)."""
    from taichi_shear.study.bench import bench_engine

    out = bench_engine(seconds=0.05, replicas=2, sizes=(20, 40))
    rows = out["scaling"]["sizes"]
    assert [r["R_over_d"] for r in rows] == [20, 40]
    for r in rows:
        assert r["bands_per_s"] > 0 and r["scipy_bands_per_s"] > 0
        assert r["ratio"] == pytest.approx(r["bands_per_s"] / r["scipy_bands_per_s"])
    assert rows[1]["n_nodes"] > rows[0]["n_nodes"]
    assert "exponent_fit" in out["scaling"] and "exponent_100_400" not in out["scaling"]


def test_breakdown_text_when_every_step_is_below_the_launch_cost():
    """On a loaded machine every step can read 0 once the launch is subtracted: the text says
    so instead of dividing by zero (a CI run failed on it)."""
    from taichi_shear.study.bench import format_breakdown

    out = {"R_over_d": 100, "n_nodes": 7881, "replicas": 8, "threads": 2, "bands": 30,
           "phases": {"search": 0.0, "trace": 0.0}, "phase_sum": 0.0, "fused": 1e-3,
           "launch": 1e-3, "nodes_settled": 350, "nodes_lowered": 360, "ns_per_settled": 0.0}
    text = format_breakdown(out)
    assert "search" in text and "- %" in text


def test_search_fan_measures_the_expanded_nodes_around_the_band():
    """benchmarks/search_fan.py reads the search's expanded list and the band it found: the
    band's own move ends are among the expanded nodes, so the nearest expanded nodes lie on
    the band, most within a grain or two of it; the work counts are the engine's."""
    from helpers import benchmark_module

    r = benchmark_module("search_fan").measure(R_over_d=20, bands=8, burn_in=20)
    assert r["expanded"] >= 1 and r["lowered"] >= 0 and r["band_grains"] >= 20
    assert 0.0 <= r["distance_median"] <= r["distance_p90"] <= r["distance_max"]
    # a layout mistake (a node read with the wrong row or pad) would put them grains away
    assert r["distance_median"] < 1.5 and r["distance_max"] < 20


def test_search_floor_counts_what_an_astar_over_each_bound_must_expand():
    """benchmarks/search_floor.py, on the engine's own landscape band by band: with the new
    exact cost-to-go only the band's move ends have g + h <= C*; with the engine's own h the
    set is the one its search expanded; and the repaired exact field of the landscape before
    the refresh is a lower bound at least as sharp as the engine's (the engine's h is one of
    the functions below h_old that are consistent for the new weights, and h_rep is the
    greatest), so its set is no larger. A wrong reversed graph, a stale landscape or a
    repaired bound that is not the greatest would break one of these."""
    from helpers import benchmark_module

    r = benchmark_module("search_floor").measure(R_over_d=20, bands=8, burn_in=20)
    assert r["band_cost_mismatch_max"] < 1e-12        # scipy's band cost is the engine's
    assert r["exact"] == r["band_move_ends"] > 0
    assert r["engine_set"] == r["expanded"]
    assert r["floor_strict"] <= r["floor"] and r["exact"] <= r["floor"] <= r["engine_set"]
    # the forward nodes below C* cover every pair a bidirectional search must split
    assert 0 < r["floor_bidirectional"] <= r["floor_strict"]
    assert 0 <= r["split_gap_rep"] < 0.5


def test_bidirectional_floor_is_the_largest_matching_of_the_pairs():
    """search_floor.bidirectional_floor's greedy matching equals scipy's largest bipartite
    matching of the same must-split pairs (the least vertex cover, by Koenig's theorem)."""
    import numpy as np
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    from helpers import benchmark_module

    floor = benchmark_module("search_floor").bidirectional_floor
    rng = np.random.default_rng(3)
    for _ in range(5):
        n = 300
        g, h_new = rng.random(n), rng.random(n)
        h_rep, g_rep = h_new * rng.random(n), g * rng.random(n)
        is_target = rng.random(n) < 0.1
        c_star = 1.0
        level = c_star * (1 - 1e-9)
        fwd = np.flatnonzero((g + h_rep < level) & ~is_target)
        bwd = np.flatnonzero(h_new + g_rep < level)
        pairs = g[fwd][:, None] + h_new[bwd][None, :] < level
        matching = maximum_bipartite_matching(csr_matrix(pairs.astype(np.int8)),
                                              perm_type="column")
        assert floor(g, h_new, h_rep, g_rep, c_star, is_target) == int((matching >= 0).sum())
