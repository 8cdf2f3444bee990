"""Named accuracy levels: the measured ones, ordered in cost and error, usable everywhere."""
import json
from pathlib import Path

import pytest

from taichi_shear import Case, simulate
from taichi_shear.model.accuracy import ACCURACY_LEVELS, KNOBS, LEVELS, STATED_ERRORS
from taichi_shear.runs.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]
#: The measurement the levels were chosen on: the calibrated default P(mu_eff), R_H by the
#: smoothed peak (benchmarks/tradeoff.md).
TRADEOFF = json.loads((ROOT / "benchmarks" / "tradeoff.json").read_text())


def _tradeoff_script():
    """benchmarks/tradeoff.py as a module (its summary and its choice of the levels)."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import tradeoff
    finally:
        sys.path.pop(0)
    return tradeoff


def test_levels_are_the_measured_front_choice():
    """accuracy.py holds exactly what benchmarks/tradeoff.py chose on the measurement the levels
    rest on, and each level's measured error there meets its stated error; and the stored
    choice is what the chooser makes of the stored rows with today's stated errors."""
    tradeoff = _tradeoff_script()
    measured = TRADEOFF["levels"]
    assert tradeoff.choose_levels(tradeoff.summarise(TRADEOFF)) == measured
    assert set(measured) == set(ACCURACY_LEVELS)
    for name in ACCURACY_LEVELS:
        assert LEVELS[name] == measured[name]["setting"]
        r_err, w_err = STATED_ERRORS[name]
        assert measured[name]["stated"] == {"R_H": r_err, "W_H": w_err}
        assert measured[name]["measured"]["R_H"] <= r_err
        assert measured[name]["measured"]["W_H"] <= w_err


def _row(table, stencil, replicas, bands, burn_in=200, precision="f64"):
    return next(t for t in table if (t["stencil"], t["replicas"], t["bands"], t["burn_in"],
                                     t["precision"], t.get("R_over_d", 100))
                == (stencil, replicas, bands, burn_in, precision, 100))


def test_32_neighbours_beat_8_and_16_at_every_sampling():
    """Why the levels keep 32 neighbours: at each sampling of the measured table,
    8 and 16 neighbours have the larger R_H error and the larger crossover open-fraction
    error (their bias, which bands do not buy back), and f32 does f64's work."""
    tradeoff = _tradeoff_script()
    table = tradeoff.summarise(TRADEOFF)
    for r, b in tradeoff.SAMPLING:
        best = _row(table, 32, r, b)
        for stencil in (8, 16):
            other = _row(table, stencil, r, b)
            assert other["R_H"]["err"] > best["R_H"]["err"], (stencil, r, b)
            assert other["fraction_open_crossover"]["err"] > \
                best["fraction_open_crossover"]["err"], (stencil, r, b)
    f32, f64 = _row(table, 32, 8, 2000, precision="f32"), _row(table, 32, 8, 2000)
    # the same work and the same numbers, to single precision's rounding of a few ties
    assert abs(f32["R_H"]["err"] - f64["R_H"]["err"]) < 1e-4
    assert abs(f32["nodes_settled"] / f64["nodes_settled"] - 1) < 1e-3


def test_levels_are_ordered_in_cost_and_error():
    m = TRADEOFF["levels"]
    draft, standard, paper = (m[n] for n in ACCURACY_LEVELS)
    assert draft["nodes_settled"] < standard["nodes_settled"] < paper["nodes_settled"]
    assert draft["measured"]["R_H"] > paper["measured"]["R_H"]
    assert draft["measured"]["W_H"] > paper["measured"]["W_H"]


@pytest.mark.usefixtures("taichi_cpu")
def test_draft_does_less_work_than_paper_on_the_same_case():
    """Counted, not timed: the nodes the relaxation settles (R/d 20 keeps it fast)."""
    base = dict(H_over_R=0.5, lam=1.0, R_over_d=20)
    draft = simulate(Case(accuracy="draft", **base))
    paper = simulate(Case(accuracy="paper", **base))
    assert draft.case.bands * draft.case.replicas < paper.case.bands * paper.case.replicas
    assert draft.extra["nodes_settled"] < paper.extra["nodes_settled"]


def test_case_takes_the_level_and_explicit_knobs_win():
    c = Case(H_over_R=0.5, lam=1.0, accuracy="draft")
    assert {k: getattr(c, k) for k in KNOBS} == LEVELS["draft"]
    d = Case(H_over_R=0.5, lam=1.0, accuracy="paper", bands=123)
    assert d.bands == 123 and d.stencil == LEVELS["paper"]["stencil"]
    # moving a case to another level moves the knobs that followed the old one
    e = d.with_(accuracy="draft")
    assert e.bands == 123 and e.replicas == LEVELS["draft"]["replicas"]
    assert Case(H_over_R=0.5, lam=1.0).accuracy == "standard"
    with pytest.raises(ValueError, match="accuracy"):
        Case(H_over_R=0.5, lam=1.0, accuracy="best")


def test_scenario_accuracy_key_and_set(tmp_path):
    scen = tmp_path / "a.yaml"
    scen.write_text("name: a\nsampling: {bands: 77}\ncases: [{H_over_R: 0.4, lam: 1}]\n")
    standard = load_scenario(scen).cases()[0]
    draft = load_scenario(scen, ["accuracy=draft"]).cases()[0]
    assert standard.stencil == LEVELS["standard"]["stencil"]
    assert draft.stencil == LEVELS["draft"]["stencil"] and draft.bands == 77
    assert "accuracy: draft" in load_scenario(scen, ["accuracy=draft"]).resolved_yaml()
    with pytest.raises(ScenarioError, match="accuracy: must be one of draft, standard, paper"):
        load_scenario(scen, ["accuracy=best"])


def test_a_preset_that_changes_the_grain_size_says_so(capsys):
    from taichi_shear.cli import main

    fig2 = str(Path(__file__).resolve().parents[2] / "scenarios" / "fig2.yaml")
    sc = load_scenario(fig2, ["preset=fast"])
    assert len(sc.notes) == 1 and "R_over_d = 40 (the file: 100)" in sc.notes[0]
    assert "another granular layer" in sc.notes[0] and "accuracy=draft" in sc.notes[0]
    assert load_scenario(fig2).notes == []
    assert main(["validate", fig2, "--set", "preset=fast"]) == 0
    assert "another granular layer" in capsys.readouterr().err
