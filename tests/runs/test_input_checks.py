"""Targets and errors, --set values, unreadable inputs, Case fields.

Each bad input is refused in one line naming where it came from (FILE:LINE or --set KEY), the
key and what is allowed, with exit status 2; an error that cannot be estimated is None/null
("no error estimate"), never 0.
"""
import json
import math

import pytest

from taichi_shear import Case, simulate
from taichi_shear.cli import main
from taichi_shear.runs.scenario import ScenarioError, load_scenario
from taichi_shear.model.simulate import CHUNK

from helpers import refused, write

SCEN = """\
name: tiny
lattice: {R_over_d: 20, stencil: 8}
fluctuations: {distribution: uniform, width: 0.3, radius: 1}
sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 3}
cases:
  - {H_over_R: 0.3, g: 1, P: 0}
renders: []
"""
# a free-surface case this shallow is open in every band: it has no h_axis
OPEN = dict(H_over_R=0.2, lam=math.inf, R_over_d=20, stencil=8, burn_in=5)


# --- 7. targets and errors ---------------------------------------------------------------
@pytest.mark.usefixtures("taichi_cpu")
def test_target_on_an_observable_the_case_lacks_does_not_end_the_sampling():
    r = simulate(Case(replicas=2, bands=3 * CHUNK, target_stderr={"h_axis": 0.01}, **OPEN))
    assert r.h_axis is None and r.fractions["open"].value == 1.0
    assert r.n_bands == 3 * CHUNK                      # all targets not applicable: the cap
    s = r.summary()
    assert s["targets_not_applicable"] == ["h_axis"] and s["target_met"] is False
    assert s["bands_used"] == 3 * CHUNK


@pytest.mark.usefixtures("taichi_cpu")
def test_a_not_applicable_target_neither_holds_back_nor_ends_the_others():
    r = simulate(Case(replicas=2, bands=4 * CHUNK,
                      target_stderr={"h_axis": 0.01, "fraction_open": 0.5}, **OPEN))
    assert r.n_bands < 4 * CHUNK and r.target_met() is True   # fraction_open alone decides
    s = r.summary()
    assert s["targets_not_applicable"] == ["h_axis"] and s["target_met"] is True
    assert simulate(Case(replicas=2, bands=CHUNK, **OPEN)).summary()["targets_not_applicable"] is None


def test_one_replica_with_a_target_is_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"replicas must be at least 2 with a target_stderr"):
        Case(replicas=1, bands=10, target_stderr={"R_H": 0.01}, **OPEN)
    Case(replicas=1, bands=10, **OPEN)                     # without a target: fine
    text = SCEN.replace("seed: 3}", "seed: 3, target_stderr: {R_H: 0.01}}")
    path = write(tmp_path, text.replace("replicas: 2", "replicas: 1"))
    err = refused(["validate", str(path)], capsys)
    assert err.startswith(f"{path}:4: sampling.replicas: ") and "replicas >= 2" in err, err
    path = write(tmp_path, text)
    err = refused(["validate", str(path), "--set", "sampling.replicas=1"], capsys)
    assert err.startswith("--set sampling.replicas: ") and "(got replicas 1)" in err, err
    path = write(tmp_path, SCEN.replace("replicas: 2", "replicas: 1"))
    err = refused(["validate", str(path), "--set", "sampling.target_stderr.W_H=0.01"], capsys)
    assert err.startswith("--set sampling.target_stderr.W_H: "), err


@pytest.mark.usefixtures("taichi_cpu")
def test_one_band_per_replica_gives_no_width_error_not_zero():
    r = simulate(Case(replicas=2, bands=1, **dict(OPEN, H_over_R=0.5)))
    assert r.R_H.stderr > 0                                 # the two bands differ
    assert r.W_H.stderr is None and "no error estimate" in str(r.W_H)
    assert r.summary()["W_H_over_R"]["stderr"] is None
    # identical replicas (no fluctuations, the deterministic model): the 0 is exact
    d = simulate(Case(replicas=2, bands=1, distribution="constant", **dict(OPEN, H_over_R=0.5)))
    assert d.W_H.stderr == 0.0 and d.R_H.stderr == 0.0


@pytest.mark.usefixtures("taichi_cpu")
def test_run_text_says_no_error_estimate(tmp_path, capsys):
    path = write(tmp_path, SCEN.replace("replicas: 2", "replicas: 1"))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "R_H/R = " in out and "(no error estimate)" in out and "±" not in out, out
    entry = json.loads((tmp_path / "out" / "summary.json").read_text())["cases"][0]
    assert entry["R_H_over_R"]["stderr"] is None


# --- 8. --set values --------------------------------------------------------------------
def test_an_empty_set_value_is_refused(tmp_path, capsys):
    path = write(tmp_path, SCEN)
    err = refused(["validate", str(path), "--set", "sampling.bands="], capsys)
    assert err.startswith("--set sampling.bands: empty value"), err
    refused(["validate", str(path), "--set", "sampling.bands=  "], capsys)


def test_a_bad_set_value_is_blamed_on_the_set_not_the_file(tmp_path, capsys):
    path = write(tmp_path, SCEN)
    err = refused(["validate", str(path), "--set", "sampling.bands=0"], capsys)
    assert err == "--set sampling.bands: must be in [1, 100000000] (got 0)", err
    err = refused(["validate", str(path), "--set", "sampling={replicas: 2, bands: x}"], capsys)
    assert err.startswith("--set sampling: sampling.bands: must be an integer"), err
    err = refused(["validate", str(path), "--set", "fluctuations.width=1.5"], capsys)
    assert err.startswith("--set fluctuations.width: width of a uniform distribution"), err
    # a bad value in the file is still blamed on its line
    err = refused(["validate", str(write(tmp_path, SCEN.replace("bands: 20", "bands: 0")))], capsys)
    assert err.startswith(f"{tmp_path / 's.yaml'}:4: sampling.bands: must be"), err


# --- 9. unreadable inputs ---------------------------------------------------------------
def test_numbers_written_with_an_exponent_are_the_numbers_they_say(tmp_path):
    """g: 1e-2 in the file and --set sampling.bands=1e3 give the scenario that 0.01 and 1000
    give: the same cases and the same resolved scenario (so the same run directory)."""
    plain = load_scenario(write(tmp_path, SCEN.replace("g: 1, P: 0", "g: 0.01, P: 1"),
                                "plain.yaml"), ["sampling.bands=1000"])
    exp = load_scenario(write(tmp_path, SCEN.replace("g: 1, P: 0", "g: 1e-2, P: 1"),
                              "exp.yaml"), ["sampling.bands=1e3"])
    assert [c.to_json() for c in exp.cases()] == [c.to_json() for c in plain.cases()]
    assert exp.cases()[0].bands == 1000 and type(exp.cases()[0].bands) is int
    assert exp.resolved_yaml() == plain.resolved_yaml()


def test_a_binary_scenario_file_is_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "b.yaml"
    path.write_bytes(b"name: x\n\x89PNG\r\n\x1a\n\xff\xfe")
    err = refused(["validate", str(path)], capsys)
    assert err.startswith(f"{path}: not a text (UTF-8) scenario file"), err
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(path)


def test_a_directory_as_scenario_says_so(tmp_path, capsys):
    err = refused(["validate", str(tmp_path)], capsys)
    assert err == f"{tmp_path}: is a directory, not a scenario file", err


@pytest.mark.parametrize("table, problem", [
    ("", "mu.txt: needs at least 2 values > 0 (got 0)"),
    ("# only a comment\n", "mu.txt: needs at least 2 values > 0 (got 0)"),
    ("1.0\n", "mu.txt: needs at least 2 values > 0 (got 1)"),
    ("1.0\n0.9\nabc\n", "mu.txt:3: not a number (got 'abc')"),
    ("1.0 0.9\n-2\n", "mu.txt:2: must be a finite number > 0 (got '-2')"),
    ("1.0\nnan\n", "mu.txt:2: must be a finite number > 0 (got 'nan')"),
])
def test_strength_table_errors_name_the_key_the_file_and_its_line(tmp_path, capsys, table,
                                                                    problem):
    (tmp_path / "mu.txt").write_text(table)
    text = SCEN.replace("distribution: uniform, width: 0.3", "distribution: table, table: mu.txt")
    path = write(tmp_path, text)
    err = refused(["validate", str(path)], capsys)
    assert err == f"{path}:3: fluctuations.table: {tmp_path / problem}", err
    assert "Warning" not in err


def test_strength_table_of_good_values_is_read(tmp_path):
    (tmp_path / "mu.txt").write_text("# mu samples\n0.9 1.0, 1.1\n1.2  # strong\n")
    text = SCEN.replace("distribution: uniform, width: 0.3", "distribution: table, table: mu.txt")
    case = load_scenario(write(tmp_path, text)).cases()[0]
    assert case.table == (0.9, 1.0, 1.1, 1.2) and case.distribution == "table"


@pytest.mark.parametrize("family, width, allowed", [
    ("uniform", 0, "(0, 1)"), ("uniform", -0.5, "(0, 1)"), ("core_tail", 0, "(0, 1)"),
    ("normal", 0, "(0, 1]"), ("gamma", 0, "(0, 2]"), ("lognormal", 3, "(0, 2]")])
def test_width_out_of_range_quotes_the_familys_own_range(tmp_path, capsys, family, width,
                                                          allowed):
    text = SCEN.replace("distribution: uniform, width: 0.3",
                        f"distribution: {family}, width: {width}")
    err = refused(["validate", str(write(tmp_path, text))], capsys)
    assert err.startswith(f"{tmp_path / 's.yaml'}:3: fluctuations.width: width of a {family} "
                          f"distribution must be in {allowed} (got"), err


# --- 10. lam list and Case fields -------------------------------------------------------
def test_a_lam_given_twice_is_refined_once(tmp_path, capsys):
    sc = load_scenario("built in", ["transitions.lam=[1, inf, 1, 0.5, 1.0]"],
                       text=SCEN.replace("renders: []", "renders: []\ntransitions: {}"))
    assert sc.transition_lams() == [0.5, 1.0, math.inf]
    path = write(tmp_path, SCEN + "transitions: {lam: [1, 1]}\n")
    assert main(["validate", str(path)]) == 0
    assert "transitions refined at 1 lam" in capsys.readouterr().out


@pytest.mark.parametrize("field", ["H_over_R", "lam", "g", "P", "R_over_d", "replicas", "bands",
                                   "burn_in", "seed", "radius", "margin"])
def test_case_refuses_a_bool_for_a_number(field):
    controls = dict(H_over_R=0.5, g=1, P=1) if field in ("g", "P") else dict(H_over_R=0.5, lam=1.0)
    with pytest.raises(ValueError, match=rf"^{field} must be a number, not a bool \(got True\)"):
        Case(**{**controls, field: True})


def test_case_reads_a_table_file(tmp_path):
    p = tmp_path / "mu.txt"
    p.write_text("0.8\n1.0\n1.2\n")
    for given in (str(p), p):
        c = Case(H_over_R=0.5, lam=1.0, distribution="table", table=given)
        assert c.table == (0.8, 1.0, 1.2)
        hash(c)
        assert c.to_json()["table"] == [0.8, 1.0, 1.2]
        assert c == Case(H_over_R=0.5, lam=1.0, distribution="table", table=(0.8, 1.0, 1.2))
    # tuple input is kept as given
    assert Case(H_over_R=0.5, lam=1.0, distribution="table", table=(1, 2)).to_json()["table"] == [1, 2]
    p.write_text("0.8\nx\n")
    with pytest.raises(ValueError, match=rf"^table: {p}:2: not a number \(got 'x'\)$"):
        Case(H_over_R=0.5, lam=1.0, distribution="table", table=str(p))
    with pytest.raises(ValueError, match="table file not found"):
        Case(H_over_R=0.5, lam=1.0, distribution="table", table=str(tmp_path / "none.txt"))
    with pytest.raises(ValueError, match=r"^table must be a sequence of numbers"):
        Case(H_over_R=0.5, lam=1.0, distribution="table", table=5)
