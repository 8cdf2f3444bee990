"""Scenario refusals not met elsewhere, each one line with exit status 2 from `validate`; the
resolved scenario a run directory holds is itself a scenario (it validates, reruns to the same
numbers, and gives back the transitions' lams); without a transitions section there is
nothing to refine; the built-in 'paper' preset. No Taichi."""
import json

import pytest

from taichi_shear.cli import main
from taichi_shear.runs.identity import read_yaml
from taichi_shear.runs.scenario import load_scenario
from taichi_shear.runs.yamlcheck import MAX_BYTES
from helpers import refused, write

LATTICE = """\
name: lt
lattice: {R_over_d: 16, stencil: 16}
sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 1}
cases:
  - {H_over_R: 0.4, lam: inf}
renders: []
"""


@pytest.mark.parametrize("sets, message", [
    (["sampling.bands"], "--set 'sampling.bands': expected key.path=value"),
    (["sampling.bands={a: 1, a: 2}"], "--set sampling.bands: duplicate key 'a' (first given at "
                                      "line 1)"),
    (["cases=[]"], "--set cases: no cases: give a list under 'cases' or a 'grid'"),
    (["sampling.bands=[1, 2"], "--set sampling.bands: value '[1, 2' is not valid YAML"),
])
def test_a_bad_set_is_refused_in_one_line(tmp_path, capsys, sets, message):
    path = write(tmp_path, LATTICE)
    assert refused(["validate", str(path), *[a for s in sets for a in ("--set", s)]],
                   capsys) == message


def test_a_table_distribution_needs_a_readable_table(tmp_path, capsys):
    path = write(tmp_path, LATTICE + "fluctuations: {distribution: table}\n")
    assert refused(["validate", str(path)], capsys) == (
        f"{path}:7: fluctuations.table: required when distribution is table (a file of values)")
    (tmp_path / "bad.txt").write_text("abc\n")
    path = write(tmp_path, LATTICE + "fluctuations: {distribution: table, table: bad.txt}\n")
    assert refused(["validate", str(path)], capsys) == (
        f"{path}:7: fluctuations.table: {tmp_path / 'bad.txt'}:1: not a number (got 'abc')")


def test_a_scenario_that_is_not_a_mapping_is_refused(tmp_path, capsys):
    path = write(tmp_path, "- a\n- b\n")
    assert refused(["validate", str(path)], capsys) == (
        f"{path}: must be a YAML mapping with at least 'name' and cases or grid")


def test_the_transitions_lams_read_back_from_the_resolved_scenario(tmp_path):
    path = write(tmp_path, LATTICE)
    sc = load_scenario(path, ["transitions={lam: [inf, 1, 1]}"])
    assert sc.transition_lams() == [1.0, float("inf")]       # each once, in order
    again = load_scenario(tmp_path / "resolved.yaml", text=sc.resolved_yaml())
    assert again.transition_lams() == [1.0, float("inf")]
    assert again.finder_settings() == sc.finder_settings()


def test_without_a_transitions_section_there_is_nothing_to_refine(tmp_path):
    sc = load_scenario(write(tmp_path, LATTICE))
    assert sc.transition_lams() == [] and sc.finder_settings() is None


def test_the_paper_preset_without_presets_is_the_file_itself(tmp_path):
    path = write(tmp_path, LATTICE)
    a, b = load_scenario(path, ["preset=paper"]), load_scenario(path)
    assert a.notes == [] and a.settings["preset"] == "paper"
    assert {k: v for k, v in a.settings.items() if k != "preset"} == \
        {k: v for k, v in b.settings.items() if k != "preset"}


def test_a_scenario_file_past_the_size_limit_is_not_read_from_a_run_directory(tmp_path):
    big = tmp_path / "scenario.yaml"
    big.write_text("name: big\n" + "#" * MAX_BYTES)
    assert read_yaml(big) is None
    small = write(tmp_path, LATTICE, "small.yaml")
    assert read_yaml(small)["name"] == "lt"


def test_a_run_directorys_scenario_yaml_is_a_scenario_that_reruns_the_same(tmp_path, capsys):
    """Its resolved scenario writes every key, `animation: null` and `transitions: null`
    included: it validates and reruns to the same numbers."""
    path = write(tmp_path, "name: again\nmodel: narrow\ncases:\n  - {H_over_R: 0.3, lam: inf}\n"
                           "renders: []\n")
    assert main(["run", str(path), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    resolved = tmp_path / "a" / "scenario.yaml"
    assert "animation: null" in resolved.read_text().splitlines()
    assert main(["validate", str(resolved)]) == 0
    assert main(["run", str(resolved), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("a", "b"))
    for entry in a["cases"] + b["cases"]:
        entry.pop("seconds")
    assert a == b
    assert load_scenario(resolved).settings == load_scenario(path).settings


def test_a_recursive_alias_is_refused_in_one_line(tmp_path, capsys):
    path = write(tmp_path, "name: loop\ncases: &a [*a]\nrenders: []\n")
    assert refused(["validate", str(path)], capsys).endswith(
        "an alias of a node inside itself (a recursive structure)")
