"""Scenario files: good ones validate and run, bad ones are refused with one precise line."""
import math
from pathlib import Path

import pytest
import yaml

from taichi_shear.cli import main
from taichi_shear.runs.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]

GOOD = """\
name: tiny
model: fluctuating
lattice: {R_over_d: 16, stencil: 8}
fluctuations: {distribution: uniform, width: 0.5, radius: 0}
sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 3}
cases:
  - {H_over_R: 0.5, g: 1, P: 0}
grid: {H_over_R: [0.4, 0.6], lam: [1, inf]}
renders: [cases, animation]
animation: {case: 0, bands: 12}
"""


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_scenario_expands_cases_and_grid(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD))
    cases = sc.cases()
    assert len(cases) == 1 + 4
    assert math.isinf(cases[0].lam) and cases[0].g == 1 and cases[0].P == 0
    assert [c.H_over_R for c in cases[1:]] == [0.4, 0.4, 0.6, 0.6]
    assert math.isinf(cases[2].lam) and cases[1].lam == 1
    assert all(c.R_over_d == 16 and c.stencil == 8 and c.replicas == 2 for c in cases)
    # the resolved scenario is valid YAML with every default filled in
    resolved = yaml.safe_load(sc.resolved_yaml())
    assert resolved["numerics"] == {"precision": "f64", "arch": "cpu", "threads": None}
    assert resolved["grid"]["lam"] == [1.0, "inf"]


@pytest.mark.parametrize("edit, key, allowed", [
    (lambda s: s.replace("stencil: 8", "stencil: 12"), "lattice.stencil", "one of 4, 8, 16, 32"),
    (lambda s: s.replace("bands: 20", "bands: many"), "sampling.bands", "an integer"),
    (lambda s: s.replace("bands: 20", "bands: -3"), "sampling.bands", "in [1,"),
    (lambda s: s.replace("radius: 0", "radius: 0, colour: red"), "fluctuations.colour", "unknown key"),
    (lambda s: s.replace("model: fluctuating", "model: quantum"), "model", "narrow, deterministic, fluctuating"),
    (lambda s: s.replace("{H_over_R: 0.5, g: 1, P: 0}", "{H_over_R: -0.5, g: 1, P: 0}"), "cases[0].H_over_R", "in (0, 10]"),
    (lambda s: s.replace("{H_over_R: 0.5, g: 1, P: 0}", "{H_over_R: 0.5, g: 1}"), "cases[0]", "needs both g and P"),
    (lambda s: s.replace("{H_over_R: 0.5, g: 1, P: 0}", "{H_over_R: 0.5, g: 0, P: 0}"), "cases[0]", "cannot both be 0"),
    (lambda s: s.replace("lam: [1, inf]", "lam: [1, -2]"), "grid.lam[1]", ">= 0"),
    (lambda s: s.replace("lam: [1, inf]", "lam: [1], g: [1]"), "grid", "either g and P, or lam"),
    (lambda s: s.replace("renders: [cases, animation]", "renders: [cases, fig9]"), "renders[1]", "one of cases"),
    (lambda s: s.replace("width: 0.5", "width: 1.5"), "fluctuations.width", "uniform distribution must be in (0, 1)"),
    (lambda s: s.replace("name: tiny", "name: 'a b'"), "name", "letters, digits"),
    (lambda s: s.replace("case: 0, bands: 12", "case: 9, bands: 12"), "animation.case", "case index"),
    (lambda s: s + "speed: fast\n", "speed", "unknown key"),
    (lambda s: s.replace("bands: 20", "bands: 20, peak: max"), "sampling.peak", "one of smoothed, raw"),
    (lambda s: s.replace("name: tiny\n", ""), "name", "missing"),
])
def test_bad_scenarios_get_one_line_naming_the_key(tmp_path, capsys, edit, key, allowed):
    path = write(tmp_path, edit(GOOD))
    out_dir = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out_dir), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith(str(path)) and key in err and allowed in err, err
    assert not out_dir.exists()                      # nothing written


def test_error_names_the_line(tmp_path):
    path = write(tmp_path, GOOD.replace("bands: 20", "bands: 2.5"))
    with pytest.raises(ScenarioError, match=r"s\.yaml:5: sampling\.bands"):
        load_scenario(path)


def test_missing_file_and_broken_yaml(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "scenario file not found" in capsys.readouterr().err
    path = write(tmp_path, "name: x\ncases: [{H_over_R: 0.5\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "not valid YAML" in err and len(err.strip().splitlines()) == 1


def test_set_overrides_and_presets(tmp_path, capsys):
    text = GOOD + "presets:\n  fast: {sampling: {bands: 7}, lattice: {R_over_d: 12}}\n"
    path = write(tmp_path, text)
    sc = load_scenario(path, ["preset=fast", "sampling.seed=99"])
    c = sc.cases()[0]
    assert (c.bands, c.R_over_d, c.seed) == (7, 12, 99)
    sc = load_scenario(path, ["preset=fast", "sampling.bands=9"])     # --set beats the preset
    assert sc.cases()[0].bands == 9
    assert main(["validate", str(path), "--set", "sampling.colour=1"]) == 2
    assert "unknown key 'colour'" in capsys.readouterr().err
    assert main(["validate", str(path), "--set", "preset=slow"]) == 2
    assert "preset: must be one of paper, fast" in capsys.readouterr().err


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_validate(path, capsys):
    """Every shipped scenario validates, and so does each of its presets."""
    import yaml

    assert main(["validate", str(path)]) == 0
    for preset in (yaml.safe_load(path.read_text()).get("presets") or {}):
        assert main(["validate", str(path), "--set", f"preset={preset}"]) == 0, preset


def test_absent_optional_sections_and_the_edges_of_ranges(tmp_path):
    """An absent animation or transitions section is none (not its defaults); a margin of 0
    (the automatic one) and precision: null (the accuracy level's) are accepted."""
    minimal = "name: m\ncases: [{H_over_R: 0.5, lam: 1}]\n"
    sc = load_scenario(write(tmp_path, minimal))
    assert sc.animation is None and sc.transitions is None
    assert sc.settings["animation"] is None and sc.settings["transitions"] is None
    sc = load_scenario(write(tmp_path, minimal + "lattice: {margin: 0}\n"
                             "numerics: {precision: null}\n", "edge.yaml"))
    assert sc.lattice.margin == 0 and sc.numerics.precision == "f64"
    with pytest.raises(ScenarioError, match=r"lattice\.margin: must be in \[0, 10000\] \(got -1\)"):
        load_scenario(write(tmp_path, minimal + "lattice: {margin: -1}\n", "neg.yaml"))


def test_a_preset_may_not_set_the_name(tmp_path):
    text = GOOD + "presets: {quick: {name: other}}\n"
    with pytest.raises(ScenarioError, match=r":\d+: presets\.quick\.name: unknown or not "
                                            r"overridable key; allowed: description, model, "):
        load_scenario(write(tmp_path, text))
