"""geometry: linear from a scenario file: what it runs and writes, and what it
refuses in the house style (one line naming the key, exit status 2, nothing written)."""
import json

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.runs.scenario import load_scenario

from helpers import refused

SCEN = """\
name: tiny_linear
geometry: {geometry}
lattice: {{R_over_d: 20, stencil: 8}}
sampling: {{replicas: 2, bands: 30, burn_in: 5, seed: 3}}
cases:
  - {{H_over_R: 0.5, lam: inf}}
renders: {renders}
"""


def write(tmp_path, geometry="linear", renders="[cases]", extra=""):
    p = tmp_path / "s.yaml"
    p.write_text(SCEN.format(geometry=geometry, renders=renders) + extra)
    return p


@pytest.mark.parametrize("extra, renders, key, says", [
    ("", "[cases]", "geometry", "must be one of disk, linear (got 'square')"),
    ("", "[cases, fig2]", "renders", "draws only 'cases'"),
    ("transitions: {lam: [inf]}\n", "[cases]", "transitions", "no open -> closed"),
])
def test_bad_linear_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, extra, renders,
                                                            key, says):
    geometry = "square" if key == "geometry" else "linear"
    path = write(tmp_path, geometry, renders, extra)
    out = tmp_path / "out"
    err = refused(["run", str(path), "--out", str(out)], capsys)
    assert f"{path}:" in err and key in err and says in err, err
    assert not out.exists()


@pytest.mark.parametrize("command", ["validate", "run"])
def test_linear_law_with_fewer_than_3_heights_per_lam_is_refused(tmp_path, capsys, command):
    """lam = inf has H/d 10 and 20, lam = 0 only 20: the law cannot be fitted for either, so
    the run is refused before any compute (the figure's selection on the stand-ins)."""
    path = write(tmp_path, renders="[cases, linear_law]",
                 extra="grid: {H_over_R: [1.0], lam: [inf, 0]}\n")
    out = tmp_path / "out"
    argv = [command, str(path)] + (["--out", str(out)] if command == "run" else [])
    err = refused(argv, capsys)
    assert f"{path}:" in err and "renders[1]" in err, err
    assert "linear_law needs >= 3 heights H/d per lam" in err, err
    assert "lam 0 has H/d 20; lam ∞ has H/d 10, 20" in err, err
    assert not out.exists()


def test_linear_law_is_refused_for_a_disk_scenario(tmp_path, capsys):
    path = tmp_path / "d.yaml"
    path.write_text("name: d\ngrid: {H_over_R: [0.3, 0.4, 0.5], lam: [1]}\n"
                    "renders: [cases, linear_law]\n")
    out = tmp_path / "out"
    err = refused(["run", str(path), "--out", str(out)], capsys)
    assert f"{path}:" in err and "renders" in err, err
    assert "'linear_law' is the linear cell's W_H(H) law and needs geometry: linear" in err
    assert not out.exists()


@pytest.mark.usefixtures("taichi_cpu")
def test_a_linear_run_draws_its_width_law(tmp_path, capsys):
    path = write(tmp_path, renders="[cases, linear_law]",
                 extra="grid: {H_over_R: [0.25, 1.0], lam: [inf]}\n")
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert (out / "renders" / "linear_law.png").is_file()
    assert sorted(p.name for p in (out / "renders").glob("case_*.png")) == \
        ["case_000.png", "case_001.png", "case_002.png"]


def test_a_target_the_geometry_lacks_is_refused(tmp_path, capsys):
    path = write(tmp_path, extra="")
    err = refused(["validate", str(path), "--set", "sampling.target_stderr={R_H: 0.01}"],
                  capsys)
    assert "target_stderr" in err and "X_H" in err


@pytest.mark.usefixtures("taichi_cpu")
def test_a_linear_run_writes_x_and_no_axis_observables(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "linear H/d=10 lam=inf: X_H/d = " in printed
    entry = json.loads((out / "summary.json").read_text())["cases"][0]
    assert entry["geometry"] == "linear" and entry["bands_at_side_edge"] == 0
    assert entry["fraction_open"] == 1.0
    assert not {"R_H_over_R", "Omega_H0", "h_axis_over_R"} & set(entry)
    with np.load(out / "cases" / "000.npz") as z:
        assert "x_over_R" in z.files and "X_h" in z.files and "r_over_R" not in z.files
        assert json.loads(str(z["meta"]))["geometry"] == "linear"
    assert (out / "renders" / "case_000.png").is_file()
    import yaml

    assert yaml.safe_load((out / "scenario.yaml").read_text())["geometry"] == "linear"


def test_the_narrow_model_of_the_linear_cell_is_the_vertical_line(tmp_path):
    path = write(tmp_path, renders="[]", extra="model: narrow\n")
    out = tmp_path / "narrow"
    assert main(["run", str(path), "--out", str(out)]) == 0
    entry = json.loads((out / "summary.json").read_text())["cases"][0]
    assert entry["X_H_over_R"] == {"value": 0.0, "stderr": 0.0}
    assert entry["dissipation"] == pytest.approx(0.5 ** 2 / 2)      # int_0^H (H - h) dh


def test_the_narrow_linear_cell_draws_only_its_maps(tmp_path, capsys):
    """Its band is the vertical line (W_H = 0): no law to fit; the refusal says what the
    linear cell's narrow model allows, not the disk's list."""
    path = write(tmp_path, renders="[linear_law]", extra="model: narrow\n")
    err = refused(["run", str(path), "--out", str(tmp_path / "out")], capsys)
    assert "renders" in err and "allowed renders: cases" in err and "fig3, fig4" not in err
    assert not (tmp_path / "out").exists()


def test_a_disk_scenario_resolves_to_geometry_disk(tmp_path):
    path = tmp_path / "d.yaml"
    path.write_text("name: d\ncases: [{H_over_R: 0.5, lam: 1}]\n")
    sc = load_scenario(path)
    assert sc.geometry == "disk" and sc.cases()[0].geometry == "disk"
