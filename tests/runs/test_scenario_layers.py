"""The `layers:` key of a scenario: read, checked at its line, run; one plain layer
is the scenario without layers, byte for byte."""
import json

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.runs.scenario import ScenarioError, load_scenario

from helpers import refused, write

SCEN = """\
name: layered
lattice: {R_over_d: 20, stencil: 8}
sampling: {replicas: 2, bands: 16, burn_in: 4, seed: 3}
layers:
  - {thickness: 0.25, density: 2.0}
  - {strength: 3}
grid: {H_over_R: [0.4, 0.5], lam: [1, inf]}
renders: []
"""


def test_layers_reach_every_case_of_the_grid(tmp_path):
    sc = load_scenario(write(tmp_path, SCEN))
    cases = sc.cases()
    assert len(cases) == 4
    for c in cases:
        assert [(l.thickness, l.density, l.strength) for l in c.layers] == \
            [(0.25, 2.0, 1.0), (None, 1.0, 3.0)]
    # --set replaces the whole stack; a plain one is no stack
    sc = load_scenario(write(tmp_path, SCEN), ["layers=[{density: 1}]"])
    assert all(c.layers == () for c in sc.cases())


@pytest.mark.parametrize("top, where", [
    ("  - {thickness: 0.2, strength: 3}", "layers[1].thickness: the top layer fills up"),
    ("  - {strength: -3}", "layers[1].strength: must be a finite number > 0"),
    ("  - {strength: 3, colour: red}", "layers[1].colour: unknown key"),
])
def test_a_bad_layer_is_refused_at_its_line_and_nothing_is_written(tmp_path, capsys, top,
                                                                  where):
    path, out = write(tmp_path, SCEN.replace("  - {strength: 3}", top)), tmp_path / "out"
    err = refused(["run", str(path), "--out", str(out), "--quiet"], capsys)
    assert err.startswith(f"{path}:6: {where}"), err
    assert not out.exists()


def test_a_case_below_the_lower_layers_is_refused_naming_layers_and_H(tmp_path, capsys):
    path, out = write(tmp_path, SCEN.replace("[0.4, 0.5]", "[0.2, 0.5]")), tmp_path / "out"
    err = refused(["run", str(path), "--out", str(out), "--quiet"], capsys)
    assert err.startswith(f"{path}:4: layers: ") and "H_over_R > 0.25" in err \
        and "(got H_over_R = 0.2)" in err, err
    assert not out.exists()
    err = refused(["validate", str(path)], capsys)
    assert err.startswith(f"{path}:4: layers: ")
    for bad in ("layers=[]", "layers=3", "layers=[{thickness: 0.1}, 7]"):
        err = refused(["validate", str(write(tmp_path, SCEN)), "--set", bad], capsys)
        assert err.startswith("--set layers: "), err
    with pytest.raises(ScenarioError, match="layers"):
        load_scenario(write(tmp_path, SCEN.replace("density: 2.0", "density: .nan")))


PLAIN = """\
name: plain
lattice: {R_over_d: 20, stencil: 8}
sampling: {replicas: 2, bands: 16, burn_in: 4, seed: 3}
cases: [{H_over_R: 0.5, g: 1, P: 1}]
renders: []
"""


@pytest.mark.usefixtures("taichi_cpu")
def test_one_plain_layer_runs_the_scenario_without_layers_byte_for_byte(tmp_path):
    runs = {}
    for name, text in (("none", PLAIN),
                       ("one", PLAIN + "layers: [{thickness: 0.2}, {density: 1, strength: 1}]\n")):
        out = tmp_path / name
        assert main(["run", str(write(tmp_path, text, f"{name}.yaml")), "--out", str(out),
                     "--quiet"]) == 0
        runs[name] = out
    a, b = (np.load(runs[k] / "cases" / "000.npz") for k in ("none", "one"))
    assert sorted(a.files) == sorted(b.files)
    for key in a.files:
        assert a[key].tobytes() == b[key].tobytes(), key
    sa, sb = (json.loads((runs[k] / "summary.json").read_text())["cases"][0]
              for k in ("none", "one"))
    sa.pop("seconds"), sb.pop("seconds")
    assert sa == sb


@pytest.mark.usefixtures("taichi_cpu")
def test_a_layered_scenario_runs_and_its_crust_moves_the_zone(tmp_path):
    out = tmp_path / "out"
    text = SCEN.replace("grid: {H_over_R: [0.4, 0.5], lam: [1, inf]}",
                        "cases: [{H_over_R: 0.5, lam: inf}]")
    assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--quiet"]) == 0
    meta = json.loads(str(np.load(out / "cases" / "000.npz")["meta"]))
    assert meta["layers"] == [{"thickness": 0.25, "density": 2.0, "strength": 1.0},
                              {"thickness": None, "density": 1.0, "strength": 3.0}]
    entry = json.loads((out / "summary.json").read_text())["cases"][0]
    # a crust three times as strong: most bands run under it to the axis (closed)
    assert entry["fraction_closed"] > 0.5
