"""What the run-directory helpers do at their rarer branches, each asserted on the files left
behind: a stage holding files of the user's is moved aside whole (and a second one beside
it), a stage that is a link is refused with its target untouched, a damaged COMPLETE list
neither passes a path through nor stops the run, an entry that is a symlink loop is refused
in one line; the rate record's cache folder and its unwritable case; the identity of a
resolved scenario whose numerics are not a mapping. No Taichi: the narrow model only."""
import json
import os

import pytest

from taichi_shear.cli import main
from taichi_shear.runs import cost
from taichi_shear.runs.confine import OutsideRunDir
from taichi_shear.runs.folders import check_confined, remove_stage, write_into_run
from taichi_shear.runs.identity import case_count, identity
from helpers import assert_same_results, one_line, write

NARROW = """\
name: narrowbranches
model: narrow
cases:
  - {H_over_R: 0.3, lam: inf}
  - {H_over_R: 0.5, lam: 1}
renders: []
"""


def run(path, out, *more):
    return main(["run", str(path), "--out", str(out), "--quiet", *more])


def files_under(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


# --- remove_stage -----------------------------------------------------------------------
def test_a_stage_with_files_of_the_users_is_moved_aside_and_the_tools_files_removed(
        tmp_path, capsys):
    stage = tmp_path / ".partial"
    (stage / "cases").mkdir(parents=True)
    (stage / "entries").mkdir()
    (stage / "fingerprint").write_text("f" * 64 + "\n")
    (stage / "cases" / "000.npz").write_bytes(b"tool")
    (stage / "entries" / "000.json").write_text("{}")
    (stage / "cases" / "notes.txt").write_text("mine")       # keeps cases/ from being removed
    (stage / "mine.txt").write_text("also mine")
    remove_stage(stage)
    assert not stage.exists()
    aside = tmp_path / ".partial.user-1"
    # only the user's files are left, where they were; the tool's files and empty folders gone
    assert files_under(aside) == ["cases/notes.txt", "mine.txt"]
    assert (aside / "cases" / "notes.txt").read_text() == "mine"
    line = one_line(capsys.readouterr().err)
    assert line == (f"taichi-shear: {stage}: held 2 file(s) taichi-shear did not write "
                    "(cases/notes.txt, mine.txt); kept in .partial.user-1")

    # a second such stage goes beside the first, which is left as it is
    stage.mkdir()
    (stage / "summary.json").write_text("{}")
    (stage / "other.txt").write_text("x")
    remove_stage(stage)
    assert files_under(tmp_path / ".partial.user-2") == ["other.txt"]
    assert files_under(aside) == ["cases/notes.txt", "mine.txt"]
    assert "kept in .partial.user-2" in one_line(capsys.readouterr().err)


def test_a_stage_that_is_a_link_is_refused_and_its_target_kept(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "fingerprint").write_text("f" * 64)
    (target / "summary.json").write_text("{}")
    run_dir = tmp_path / "dir"
    run_dir.mkdir()
    (run_dir / ".partial").symlink_to(target)
    with pytest.raises(OutsideRunDir, match=r"\.partial: is a symlink; taichi-shear never "
                                            "removes what a link in a run directory points to"):
        remove_stage(run_dir / ".partial")
    assert files_under(target) == ["fingerprint", "summary.json"]


def test_a_missing_stage_is_nothing_to_remove(tmp_path):
    remove_stage(tmp_path / ".partial")
    assert list(tmp_path.iterdir()) == []


# --- check_confined and a damaged COMPLETE ---------------------------------------------------
@pytest.mark.parametrize("text", ["not json", '{"files": ["../victim.txt"]}', '{"no": 1}'])
def test_a_damaged_complete_list_is_not_read_as_paths(tmp_path, text):
    (tmp_path / "victim.txt").write_text("outside")
    run_dir = tmp_path / "dir"
    (run_dir / ".partial").mkdir(parents=True)
    (run_dir / ".partial" / "COMPLETE").write_text(text)
    assert check_confined(run_dir) is None          # passes: the run finishes it again
    assert (tmp_path / "victim.txt").read_text() == "outside"


@pytest.mark.parametrize("complete", ['{"files": ["summary.json"]}', "not json"])
def test_a_damaged_complete_list_is_finished_again_from_the_kept_cases(tmp_path, capsys,
                                                                       complete):
    """A run killed while it moved its results in, whose COMPLETE list was damaged since: the
    rerun says so in one line, finishes from the kept cases and gives the results of a clean
    run."""
    from taichi_shear.runs.rundir import RunDir
    from taichi_shear.runs.scenario import load_scenario

    path = write(tmp_path, NARROW)
    assert run(path, tmp_path / "clean") == 0
    out = tmp_path / "dir"
    rundir = RunDir(out, load_scenario(path))
    assert rundir.open() == "new"
    rundir.close()
    (out / ".partial" / "COMPLETE").write_text(complete)
    capsys.readouterr()
    assert run(path, out) == 0
    err = capsys.readouterr().err
    assert (f"taichi-shear: {out / '.partial' / 'COMPLETE'}: damaged; the run is finished "
            "again from its kept cases") in err.splitlines()
    assert not (out / ".partial").exists()
    assert_same_results_narrow(tmp_path / "clean", out)


def assert_same_results_narrow(a, b):
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for entry in sa["cases"] + sb["cases"]:
        entry.pop("seconds")
    assert sa == sb


def test_a_manifest_entry_that_is_a_symlink_loop_is_refused_in_one_line(tmp_path, capsys):
    run_dir = tmp_path / "dir"
    run_dir.mkdir()
    (run_dir / "a.png").symlink_to(run_dir / "b.png")
    (run_dir / "b.png").symlink_to(run_dir / "a.png")
    manifest = {"files": {"a.png": {"size": 0, "sha256": "0" * 64}}}
    (run_dir / "manifest.json").write_text(json.dumps(manifest))
    before = sorted(os.listdir(run_dir))
    assert main(["render", str(run_dir)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"render: {run_dir / 'manifest.json'}: entry 'a.png' cannot be "
                           "resolved; taichi-shear does not trust this run directory")
    assert sorted(os.listdir(run_dir)) == before


# --- write_into_run ---------------------------------------------------------------------------
def test_write_into_run_moves_a_users_file_aside_and_says_so(tmp_path, capsys):
    path = write(tmp_path, NARROW)
    out = tmp_path / "run"
    assert run(path, out) == 0
    (out / "fits.json").write_text("the user's own")        # not in the manifest
    capsys.readouterr()

    def writes(tmp):
        (tmp / "fits.json").write_text('{"new": 1}')        # no renders/ folder
        return "result"

    assert write_into_run(out, writes) == "result"
    assert json.loads((out / "fits.json").read_text()) == {"new": 1}
    assert (out / "fits.json.user-1").read_text() == "the user's own"
    assert one_line(capsys.readouterr().err) == (
        f"taichi-shear: {out / 'fits.json'}: not written by taichi-shear (or changed since); "
        "kept as fits.json.user-1")
    assert "fits.json" in json.loads((out / "manifest.json").read_text())["files"]
    assert not [p for p in out.iterdir() if p.name.startswith(".tmp-")]


# --- cost: the rate record ------------------------------------------------------------------
def test_the_rate_file_follows_xdg_cache_home_then_home(tmp_path, monkeypatch):
    monkeypatch.delenv("TAICHI_SHEAR_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cost.rate_file() == tmp_path / "xdg" / "taichi_shear" / "rate.json"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cost.rate_file() == tmp_path / "home" / ".cache" / "taichi_shear" / "rate.json"


def test_a_rate_is_recorded_only_for_positive_work_and_time(tmp_path, monkeypatch):
    monkeypatch.setenv("TAICHI_SHEAR_CACHE", str(tmp_path / "cache"))
    for work, seconds in ((0.0, 1.0), (1.0, 0.0), (-1.0, 2.0), (float("nan"), 1.0)):
        cost.record_rate(work, seconds)
    assert not cost.rate_file().exists() and cost.measured_rate() is None
    cost.record_rate(300.0, 2.0)
    cost.record_rate(100.0, 2.0)
    assert cost.measured_rate() == pytest.approx(100.0)   # (300 + 100) / (2 + 2)


def test_an_unwritable_cache_never_fails_a_run(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("TAICHI_SHEAR_CACHE", str(blocker / "cache"))   # a file on the way
    cost.record_rate(10.0, 1.0)                                         # no exception
    assert blocker.read_text() == "x" and cost.measured_rate() is None


# --- identity ---------------------------------------------------------------------------------
def test_identity_drops_description_and_threads_only_where_they_are():
    assert identity({"name": "a", "description": "text", "numerics": {"threads": 4, "arch": "cpu"}}) \
        == {"name": "a", "numerics": {"arch": "cpu"}}
    assert identity({"name": "a", "numerics": "damaged"}) == {"name": "a", "numerics": "damaged"}


def test_case_count_of_a_resolved_scenario_read_from_disk():
    assert case_count(None) == 0 and case_count(["not", "a", "mapping"]) == 0
    assert case_count({"cases": [{}, {}], "grid": {"H_over_R": [0.1, 0.2, 0.3], "lam": [1, 2]}}) == 8
    assert case_count({"grid": {"H_over_R": 0.3, "lam": [1, 2]}}) == 2   # a scalar counts once
    assert case_count({"cases": "damaged", "grid": {}}) == 0
