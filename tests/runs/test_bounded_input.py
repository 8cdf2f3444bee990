"""No input keeps the tool busy: YAML bombs, deep nesting and oversize files are refused in one
line before anything is built from them (scenario files, --set values, a handed-over run
directory's scenario.yaml, strength tables), a scenario's cases are counted before they are
built and refused past a limit the user can raise, and `validate` states the scenario's cost.

The commands that could hang run under an alarm of a generous HANG_GUARD_S: a hang fails the
test instead of stalling the suite (the alarm guards against a hang; it measures no speed).
"""
import json
import signal

import pytest

from taichi_shear.cli import main
from taichi_shear.runs import cost
from taichi_shear.runs.identity import case_count
from taichi_shear.runs.scenario import MAX_CASES, load_scenario
from taichi_shear.runs.yamlcheck import MAX_DEPTH, MAX_NODES, YamlTooBig, yaml_load
from helpers import one_line, write

HANG_GUARD_S = 120


def alias_bomb(levels=9, wide=10) -> str:
    """The 1 KB file of nested aliases that expands to wide^levels values."""
    lines = ["name: bomb", "a0: &a0 [" + ", ".join(["x"] * wide) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * wide) + "]")
    lines.append(f"description: *a{levels - 1}")
    return "\n".join(lines) + "\n"


def cli(*argv, capsys):
    """taichi-shear ARGV in this process under the hang guard: (exit status, stderr)."""
    def hang(signum, frame):
        raise TimeoutError(f"still busy after {HANG_GUARD_S} s")

    capsys.readouterr()
    previous = signal.signal(signal.SIGALRM, hang)
    signal.alarm(HANG_GUARD_S)
    try:
        code = main(list(argv))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, capsys.readouterr().err


def test_an_alias_bomb_is_refused_by_validate(tmp_path, capsys):
    path = write(tmp_path, alias_bomb(), "bomb.yaml")
    assert path.stat().st_size < 1200
    code, err = cli("validate", str(path), capsys=capsys)
    assert code == 2
    line = one_line(err)
    assert str(path) in line and f"more than {MAX_NODES} values" in line and "aliases" in line


@pytest.mark.parametrize("text, says", [
    ("name: deep\ndescription: " + "[" * 100_000 + "]" * 100_000 + "\n", f"nested more than {MAX_DEPTH}"),
    ("name: deep\ndescription:\n" + "".join("  " * i + "- \n" for i in range(1, 200)),
     f"nested more than {MAX_DEPTH}"),
    ("name: rec\ndescription: &a [*a]\n", "recursive"),
    ("name: big\ndescription: '" + "x" * (1 << 20) + "'\n", "characters of YAML"),
], ids=["brackets", "block", "recursive", "oversize"])
def test_deep_recursive_or_oversize_yaml_is_refused(tmp_path, capsys, text, says):
    path = write(tmp_path, text, "s.yaml")
    code, err = cli("validate", str(path), capsys=capsys)
    assert code == 2
    line = one_line(err)
    assert says in line, line
    assert "the limit is" in line or says == "recursive", line


def test_a_bomb_in_a_set_value_is_refused(tmp_path, capsys):
    path = write(tmp_path, "name: ok\ncases: [{H_over_R: 0.4, lam: inf}]\nrenders: []\n")
    bomb = "[" + ", ".join(["&a [" + ", ".join(["x"] * 10) + "]"] + ["*a"] * 9) + "]"
    assert main(["validate", str(path), "--set", "description=" + "[" * 70 + "1" + "]" * 70]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("--set description:") and f"nested more than {MAX_DEPTH}" in line
    # a small alias in a --set value is fine (ten values), and its refusal names the key
    assert main(["validate", str(path), "--set", f"description={bomb}"]) == 2
    assert "--set description" in one_line(capsys.readouterr().err)


def test_merge_keys_and_small_aliases_still_work(tmp_path, capsys):
    """The limits refuse what no real scenario holds; anchors and '<<' merges stay usable."""
    path = write(tmp_path, "name: merged\nlattice: &lat {R_over_d: 20}\n"
                 "cases:\n  - &c {H_over_R: 0.4, lam: inf}\n  - {<<: *c, lam: 1}\nrenders: []\n")
    sc = load_scenario(path)
    assert [c.lam for c in sc.cases()] == [float("inf"), 1.0]
    assert yaml_load("a: &x [1, 2]\nb: *x") == {"a": [1, 2], "b": [1, 2]}
    with pytest.raises(YamlTooBig):
        yaml_load(alias_bomb(levels=6))            # 10^6 values: past the limit


def test_a_run_directory_whose_scenario_is_a_bomb_does_not_hang(tmp_path, capsys):
    """A handed-over directory's scenario.yaml is not trusted to be small: it reads as
    unreadable, and the run is refused in one line instead of expanding it."""
    scenario = write(tmp_path, "name: rd\nmodel: narrow\ncases: [{H_over_R: 0.4, lam: inf}]\n"
                     "renders: []\n")
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0
    (out / "scenario.yaml").write_text(alias_bomb())
    (out / "provenance.json").write_text("{}")
    code, err = cli("run", str(scenario), "--out", str(out), "--quiet", capsys=capsys)
    assert code == 2
    assert "scenario.yaml is missing or unreadable" in one_line(err)
    code, err = cli("render", str(out), capsys=capsys)
    assert code == 2 and "scenario.yaml" in one_line(err)


def test_an_oversize_strength_table_is_refused(tmp_path, capsys, monkeypatch):
    import taichi_shear.model.strengths as strengths

    monkeypatch.setattr(strengths, "MAX_TABLE_BYTES", 100)
    write(tmp_path, " ".join(["1.5"] * 50) + "\n", "table.txt")
    path = write(tmp_path, "name: t\nfluctuations: {distribution: table, table: table.txt}\n"
                 "cases: [{H_over_R: 0.4, lam: inf}]\nrenders: []\n")
    assert main(["validate", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "table.txt" in line and "the limit is 100 bytes" in line


# --- the case limit -----------------------------------------------------------------------
def grid_file(tmp_path, n_h, n_lam):
    hs = ", ".join(f"{0.1 + 1.1 * i / max(n_h - 1, 1):.6f}" for i in range(n_h))
    lams = ", ".join(f"{10 ** (-2 + 4 * i / max(n_lam - 1, 1)):.6g}" for i in range(n_lam))
    return write(tmp_path, f"name: grid\ngrid: {{H_over_R: [{hs}], lam: [{lams}]}}\nrenders: []\n")


def test_a_million_cases_are_counted_and_refused_before_they_are_built(tmp_path, capsys):
    path = grid_file(tmp_path, 1000, 1000)
    code, err = cli("validate", str(path), capsys=capsys)
    assert code == 2
    line = one_line(err)
    assert f"{path}:" in line and "grid: 1000000 cases (grid: 1000 H_over_R x 1000 lam)" in line
    assert f"the limit of {MAX_CASES}" in line and "--max-cases 1000000" in line


def test_the_case_limit_is_the_users_to_raise(tmp_path, capsys):
    path = grid_file(tmp_path, 5, 5)
    assert main(["validate", str(path), "--max-cases", "24"]) == 2
    assert "25 cases" in one_line(capsys.readouterr().err)
    assert main(["validate", str(path), "--max-cases", "25"]) == 0
    assert "25 cases" in capsys.readouterr().out
    assert case_count(load_scenario(path, max_cases=25).settings) == 25


def test_validate_states_the_cost_and_a_time_at_the_recorded_rate(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TAICHI_SHEAR_CACHE", str(tmp_path / "cache"))
    path = grid_file(tmp_path, 2, 3)
    sc = load_scenario(path)
    work = sum(c.replicas * (c.bands + c.burn_in) * c.lattice().n_nodes ** cost.WORK_EXPONENT
               for c in sc.cases())
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"estimated cost {work:.3g} band-nodes (no rate measured" in out
    cost.record_rate(100.0, 2.0)
    cost.record_rate(300.0, 2.0)                  # 400 band-nodes in 4 s: 100 per second
    assert cost.measured_rate() == pytest.approx(100.0)
    assert cost.scenario_cost(sc)["seconds"] == pytest.approx(work / 100.0)
    assert main(["validate", str(path)]) == 0
    assert "of compute at this machine's measured rate" in capsys.readouterr().out
    rows = json.loads(cost.rate_file().read_text())["cases"]
    assert rows == [[100.0, 2.0], [300.0, 2.0]]


def test_a_run_records_its_rate(tmp_path, monkeypatch, taichi_cpu):
    monkeypatch.setenv("TAICHI_SHEAR_CACHE", str(tmp_path / "cache"))
    path = write(tmp_path, "name: rate\nlattice: {R_over_d: 16, stencil: 16}\n"
                 "sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 1}\n"
                 "cases: [{H_over_R: 0.4, lam: inf}]\nrenders: []\n")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    (work, seconds), = json.loads(cost.rate_file().read_text())["cases"]
    case = load_scenario(path).cases()[0]
    assert work == pytest.approx(cost.case_work(case))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert seconds == pytest.approx(summary["cases"][0]["seconds"], rel=1e-6)
