"""RunDir's refusals and recoveries on the narrow model (no Taichi, a run in a second): an
out that cannot be made, a resumed stage that lost its scenario.yaml, a stage whose
fingerprint is damaged but whose kept entries are this scenario's, results whose identity
cannot be told, and damaged results counted in the refusal. Each message is matched whole."""
import json

from taichi_shear.runs.rundir import RunDir
from taichi_shear.runs.scenario import load_scenario
from taichi_shear.results import read_json
from helpers import one_line, write
from test_rundir_branches import NARROW, run, stage_only, values


def _scenario(tmp_path, name="first", H=0.5):
    return write(tmp_path, NARROW.format(name=name, H=H), f"{name}.yaml")


def test_an_out_that_cannot_be_made_is_refused_naming_it(tmp_path, capsys):
    a = _scenario(tmp_path)
    (tmp_path / "file").write_text("a file, not a folder\n")
    out = tmp_path / "file" / "run"
    assert run(a, out) == 2
    assert one_line(capsys.readouterr().err) == \
        f"{out}: cannot create the run directory (Not a directory)"


def test_a_resumed_stage_that_lost_its_scenario_gets_it_written_again(tmp_path):
    a = _scenario(tmp_path)
    out = tmp_path / "run"
    stage = stage_only(a, out)
    written = (stage / "scenario.yaml").read_text()
    (stage / "scenario.yaml").unlink()
    rundir = RunDir(out, load_scenario(a))
    try:
        assert rundir.open() == "resume"
    finally:
        rundir.close()
    assert (stage / "scenario.yaml").read_text() == written


def test_a_damaged_stage_fingerprint_is_recovered_from_its_kept_entries(tmp_path, capsys,
                                                                        monkeypatch):
    a = _scenario(tmp_path)
    assert run(a, tmp_path / "ref") == 0
    out = tmp_path / "run"
    import taichi_shear.runs.runner as runner

    real, calls = runner.compute_case, []

    def compute_case(*args, **kw):               # Ctrl-C during the second case
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(runner, "compute_case", compute_case)
    assert run(a, out) != 0                                 # case 0 kept, case 1 interrupted
    monkeypatch.undo()
    assert (out / ".partial" / "entries" / "000.json").exists()
    stage = out / ".partial"
    fp = (stage / "fingerprint").read_text()
    (stage / "fingerprint").write_text("garbage\n")
    (stage / "scenario.yaml").unlink()          # so that only the entries can tell
    capsys.readouterr()
    assert run(a, out) == 0
    err = capsys.readouterr().err
    assert f"{stage / 'fingerprint'}: " in err and "recovered from the kept entries" in err
    assert values(out) == values(tmp_path / "ref")
    assert read_json(out / "provenance.json")["scenario_fingerprint"] == fp.strip()


def test_results_whose_scenario_is_lost_cannot_be_told_and_are_refused(tmp_path, capsys):
    a, b = _scenario(tmp_path), _scenario(tmp_path, "second", 0.7)
    out = tmp_path / "run"
    assert run(b, out) == 0
    (out / "scenario.yaml").unlink()
    capsys.readouterr()
    assert run(a, out) == 2
    assert one_line(capsys.readouterr().err) == (
        f"{out}: holds the results of a run whose scenario.yaml is missing or unreadable "
        "(summary.json, provenance.json), so it cannot be told whether they are this "
        "scenario's; pass --overwrite to replace them once this run has completed (they stay "
        "until then), or choose another --out")
    assert json.loads((out / "summary.json").read_text())["scenario"] == "second"


def test_this_scenarios_damaged_results_name_the_file_and_count_the_others(tmp_path, capsys):
    a = _scenario(tmp_path)
    out = tmp_path / "run"
    assert run(a, out) == 0
    for name in ("summary.json", "provenance.json"):
        (out / name).write_text("{}\n")
    capsys.readouterr()
    assert run(a, out) == 2
    line = one_line(capsys.readouterr().err)
    assert line.endswith(": missing or changed since the run wrote it (and 1 more); "
                         "--overwrite recomputes the run (files taichi-shear did not write "
                         "are kept)")
    assert line.startswith(f"{out / 'provenance.json'}") or \
        line.startswith(f"{out / 'summary.json'}")


def test_this_scenarios_results_without_their_summary_name_it(tmp_path, capsys):
    """The provenance says these are this scenario's results: the missing summary.json is
    named as damaged, not called another run's."""
    a = _scenario(tmp_path)
    out = tmp_path / "run"
    assert run(a, out) == 0
    (out / "summary.json").unlink()
    capsys.readouterr()
    assert run(a, out) == 2
    assert one_line(capsys.readouterr().err) == (
        f"{out / 'summary.json'}: missing or changed since the run wrote it; --overwrite "
        "recomputes the run (files taichi-shear did not write are kept)")
