"""Named accuracy levels: the measured ones, ordered in cost and error, usable everywhere."""
import json
from pathlib import Path

import pytest

from taichi_shear import Case, simulate
from taichi_shear.model.accuracy import ACCURACY_LEVELS, KNOBS, LEVELS, STATED_ERRORS
from taichi_shear.runs.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]
TRADEOFF = json.loads((ROOT / "benchmarks" / "tradeoff.json").read_text())


def test_levels_are_the_measured_front_choice():
    """accuracy.py holds exactly what benchmarks/tradeoff.py chose, and each level's measured
    error meets its stated error."""
    measured = TRADEOFF["levels"]
    assert set(measured) == set(ACCURACY_LEVELS)
    for name in ACCURACY_LEVELS:
        assert LEVELS[name] == measured[name]["setting"]
        r_err, w_err = STATED_ERRORS[name]
        assert measured[name]["stated"] == {"R_H": r_err, "W_H": w_err}
        assert measured[name]["measured"]["R_H"] <= r_err
        assert measured[name]["measured"]["W_H"] <= w_err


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
