"""The run directory deletes only what it wrote and verifies what it keeps.

One test per guarantee, then a property test of damage:
every kind of file of an interrupted and of a finished run, deleted, truncated or corrupted,
must give either complete results identical to an undamaged run or a one-line refusal with
nothing deleted; never exit 0 with a file missing, never a deleted file the tool did not write.
"""
import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from taichi_shear.cli import main
from taichi_shear.runs.manifest import read_manifest, vouched
from conftest import interrupt_case
from helpers import assert_same_results, one_line, snapshot, write

pytestmark = pytest.mark.usefixtures("taichi_cpu")

SCEN = """\
name: {name}
lattice: {{R_over_d: 16, stencil: 16}}
sampling: {{replicas: 2, bands: {bands}, burn_in: 5, seed: 3}}
cases:
  - {{H_over_R: 0.4, g: 1, P: 0}}
  - {{H_over_R: 0.9, lam: 1}}
  - {{H_over_R: 0.6, lam: 3}}
renders: {renders}
"""


def scen(tmp_path, name="rd", bands=300, renders="[cases]", file="s.yaml"):
    return write(tmp_path, SCEN.format(name=name, bands=bands, renders=renders), file)


def run(path, out, *more):
    return main(["run", str(path), "--out", str(out), "--quiet", *more])


def all_files(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*") if p.is_file()}


def assert_manifest_holds(out: Path):
    """Every file the manifest lists is there with its recorded bytes, and it lists every
    result file (so no result is silently missing)."""
    files = read_manifest(out)
    assert files, "no manifest"
    for rel in files:
        assert vouched(out, rel, files), rel
    summary = json.loads((out / "summary.json").read_text())
    for k in range(len(summary["cases"])):
        assert f"cases/{k:03d}.npz" in files


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rd_reference")
    assert run(scen(tmp), tmp / "out") == 0
    return tmp / "out"


# --- '.' and '..' are not names; no run into the working directory or a parent -----------
@pytest.mark.parametrize("name", [".", ".."])
def test_a_name_of_dots_is_refused_and_nothing_is_deleted(tmp_path, capsys, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    assert run(scen(tmp_path, name="other"), Path("renders") / "other") == 0
    path = scen(tmp_path, name=name, file="dots.yaml")
    before = snapshot(tmp_path)
    capsys.readouterr()
    for extra in ([], ["--overwrite"]):
        assert main(["run", str(path), "--quiet", *extra]) == 2
        line = one_line(capsys.readouterr().err)
        assert "name" in line or "renders/ root" in line or "working directory" in line
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("where, says", [
    (".", "working directory"), ("..", "working directory"), ("renders", "renders/ root"),
    ("renders/first/cases", "inside the run directory"), ("renders/.", "renders/ root")])
def test_an_out_that_is_not_a_runs_own_folder_is_refused(tmp_path, capsys, monkeypatch, where,
                                                        says):
    monkeypatch.chdir(tmp_path)
    assert run(scen(tmp_path, name="first"), Path("renders") / "first") == 0
    second = scen(tmp_path, name="second", file="b.yaml")
    before = snapshot(tmp_path)
    capsys.readouterr()
    assert run(second, where, "--overwrite") == 2
    assert says in one_line(capsys.readouterr().err)
    assert snapshot(tmp_path) == before


def test_an_out_holding_another_run_is_refused(tmp_path, capsys):
    assert run(scen(tmp_path, name="first"), tmp_path / "all" / "first") == 0
    capsys.readouterr()
    assert run(scen(tmp_path, name="second", file="b.yaml"), tmp_path / "all", "--overwrite") == 2
    assert "holds the run directory first/" in one_line(capsys.readouterr().err)


# --- --overwrite removes only the files the tool wrote -------------------------------------
def test_overwrite_removes_only_what_the_tool_wrote_and_says_so(tmp_path, capsys):
    out = tmp_path / "out"
    assert run(scen(tmp_path), out) == 0
    (out / "renders" / "thesis_fig.png").write_bytes(b"mine")
    (out / "cases" / "labnotes.txt").write_text("mine")
    (out / "notes.md").write_text("mine")
    (out / "renders" / "case_001.png").write_bytes(b"edited by hand")   # the tool's, changed
    capsys.readouterr()
    other = scen(tmp_path, name="other", renders="[]", file="o.yaml")
    assert run(other, out, "--overwrite") == 0
    err = capsys.readouterr().err
    assert "removed" in err and "renders/case_000.png" in err
    assert (out / "renders" / "thesis_fig.png").read_bytes() == b"mine"
    assert (out / "cases" / "labnotes.txt").read_text() == "mine"
    assert (out / "notes.md").read_text() == "mine"
    assert (out / "renders" / "case_001.png").read_bytes() == b"edited by hand"
    assert "case_001.png: changed since the previous run wrote it" in err
    assert not (out / "renders" / "case_000.png").exists()       # the old run's figure
    assert_manifest_holds(out)
    assert "renders/thesis_fig.png" not in read_manifest(out)


def test_a_users_file_under_a_name_the_run_writes_is_moved_aside(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "renders").mkdir(parents=True)
    (out / "renders" / "case_000.png").write_bytes(b"mine")
    assert run(scen(tmp_path), out) == 0
    assert (out / "renders" / "case_000.png.user-1").read_bytes() == b"mine"
    assert "kept as case_000.png.user-1" in capsys.readouterr().err
    assert_manifest_holds(out)


# --- a kept case is verified; damage is recovered, never promoted -------------------------
def interrupted(tmp_path, monkeypatch):
    """A run of SCEN stopped before its third case: cases 0 and 1 kept."""
    out = tmp_path / "out"
    interrupt_case(monkeypatch, 3)
    assert run(scen(tmp_path), out) == 130
    monkeypatch.undo()
    assert sorted(os.listdir(out / ".partial" / "entries")) == ["000.json", "001.json"]
    return out


def ctrl_c_in_case_1(real):
    """run_case that sends itself SIGINT (what Ctrl-C sends) 120 bands into case 1."""
    def interrupt_in_case_1(case, progress=None, **kw):
        def progress2(steps):
            progress(steps)
            if case.H_over_R == 0.9 and steps >= 120:
                os.kill(os.getpid(), signal.SIGINT)
        return real(case, progress=progress2, **kw)
    return interrupt_in_case_1


def counting_runs(monkeypatch):
    import taichi_shear.runs.compute as run_module

    calls, real = [], run_module.run_case

    def counting(case, **kw):
        calls.append(case.H_over_R)
        return real(case, **kw)

    monkeypatch.setattr(run_module, "run_case", counting)
    return calls


@pytest.mark.parametrize("damage, says", [
    (lambda p: p.unlink(), "are missing"),
    (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "are damaged"),   # 4
])
def test_a_kept_case_with_missing_or_damaged_arrays_is_computed_again(
        tmp_path, capsys, monkeypatch, reference, damage, says):
    out = interrupted(tmp_path, monkeypatch)
    damage(out / ".partial" / "cases" / "000.npz")
    calls = counting_runs(monkeypatch)
    capsys.readouterr()
    assert run(scen(tmp_path), out) == 0
    err = capsys.readouterr().err
    assert f"case 0: its arrays {out / '.partial' / 'cases' / '000.npz'} {says}" in err
    assert calls == [0.4, 0.6]                     # case 0 again, case 1 kept, case 2 new
    assert_same_results(reference, out)
    assert_manifest_holds(out)


def test_damage_after_the_last_case_is_caught_before_the_results_move_in(
        tmp_path, monkeypatch, reference, capsys):
    import taichi_shear.runs.compute as run_module

    out = tmp_path / "out"
    real = run_module.run_case
    hit = []

    def damage_case_0_when_case_2_runs(case, **kw):
        if case.H_over_R == 0.6 and not hit:
            hit.append(1)
            p = out / ".partial" / "cases" / "000.npz"
            p.write_bytes(p.read_bytes()[:100])
        return real(case, **kw)

    monkeypatch.setattr(run_module, "run_case", damage_case_0_when_case_2_runs)
    assert run(scen(tmp_path), out) == 0
    assert "case 0: its arrays" in capsys.readouterr().err
    assert_same_results(reference, out)


def test_a_corrupt_entry_is_computed_again_and_the_run_finishes(tmp_path, capsys, monkeypatch,
                                                                reference):
    out = interrupted(tmp_path, monkeypatch)
    (out / ".partial" / "entries" / "001.json").write_text('{"entry": {"H_over')
    calls = counting_runs(monkeypatch)
    assert run(scen(tmp_path), out) == 0
    assert f"case 1: its entry {out / '.partial' / 'entries' / '001.json'} is damaged" in \
        capsys.readouterr().err
    assert calls == [0.9, 0.6]
    assert_same_results(reference, out)


@pytest.mark.parametrize("also_scenario", [False, True])
def test_a_missing_fingerprint_is_recovered_and_nothing_is_recomputed(
        tmp_path, capsys, monkeypatch, reference, also_scenario):
    out = interrupted(tmp_path, monkeypatch)
    (out / ".partial" / "fingerprint").unlink()
    if also_scenario:              # then the entries still say whose they are
        (out / ".partial" / "scenario.yaml").unlink()
    calls = counting_runs(monkeypatch)
    assert run(scen(tmp_path), out) == 0
    assert "fingerprint: missing; recovered" in capsys.readouterr().err
    assert calls == [0.6]
    assert_same_results(reference, out)


def test_a_damaged_checkpoint_is_announced_as_a_restart(tmp_path, capsys, monkeypatch, reference):
    """An unreadable checkpoint is announced as a restart, never as 'continues from band N'."""
    import taichi_shear.runs.compute as run_module

    monkeypatch.setattr(run_module, "run_case", ctrl_c_in_case_1(run_module.run_case))
    out = tmp_path / "out"
    assert run(scen(tmp_path), out, "--checkpoint-seconds", "0") == 130
    monkeypatch.undo()
    cp = out / ".partial" / "checkpoint.npz"
    cp.write_bytes(cp.read_bytes()[: cp.stat().st_size // 3])
    capsys.readouterr()
    assert run(scen(tmp_path), out) == 0
    err = capsys.readouterr().err
    assert "case 1 starts over" in err and "continues from band" not in err
    assert_same_results(reference, out)


# --- render names what it cannot read and draws the rest ----------------------------------
def test_render_names_a_damaged_case_draws_the_others_and_exits_3(tmp_path, capsys):
    out = tmp_path / "out"
    assert run(scen(tmp_path, renders="[cases, fig4]"), out) == 0
    p = out / "cases" / "001.npz"
    p.write_bytes(p.read_bytes()[:200])
    (out / "renders" / "fig4.png").unlink()
    capsys.readouterr()
    assert main(["render", str(out)]) == 3
    line = one_line(capsys.readouterr().err)
    assert str(p) in line and "cases" in line
    assert (out / "renders" / "fig4.png").exists()       # drawn all the same
    assert "renders/fig4.png" in read_manifest(out)


def test_render_names_an_unreadable_summary(tmp_path, capsys):
    out = tmp_path / "out"
    assert run(scen(tmp_path), out) == 0
    (out / "summary.json").write_text("{not json")
    capsys.readouterr()
    assert main(["render", str(out)]) == 2
    assert str(out / "summary.json") in one_line(capsys.readouterr().err)


def test_target_messages_count_cases_like_the_files(tmp_path, capsys):
    """Messages count cases as the files do (from 0), as the progress bar's postfix does."""
    path = write(tmp_path, SCEN.format(name="t", bands=400, renders="[]").replace(
        "seed: 3}", "seed: 3, target_stderr: {R_H: 0.5}}"))
    assert run(path, tmp_path / "out") == 0
    err = capsys.readouterr().err
    assert "case 0: " in err and "case 3" not in err


# --- the property: damage anywhere ends in identical results or a one-line refusal ----------
@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    """An interrupted run with kept cases and a checkpoint of the running case, and a finished
    run; each with a file the tool did not write."""
    import taichi_shear.runs.compute as run_module

    tmp = tmp_path_factory.mktemp("rd_staged")
    mp = pytest.MonkeyPatch()
    mp.setattr(run_module, "run_case", ctrl_c_in_case_1(run_module.run_case))
    try:
        assert run(scen(tmp), tmp / "partial", "--checkpoint-seconds", "0") == 130
    finally:
        mp.undo()
    assert (tmp / "partial" / ".partial" / "checkpoint.npz").exists()
    assert run(scen(tmp), tmp / "finished") == 0
    for d in ("partial", "finished"):
        (tmp / d / "mine.txt").write_text("the user's")
    return tmp


PARTIAL_FILES = [".partial/entries/000.json", ".partial/cases/000.npz",
                 ".partial/checkpoint.npz", ".partial/checkpoint.json",
                 ".partial/fingerprint", ".partial/scenario.yaml"]
FINISHED_FILES = ["summary.json", "cases/001.npz", "manifest.json", "scenario.yaml",
                  "provenance.json", "renders/case_002.png"]


def _damage(path: Path, how: str):
    data = path.read_bytes()
    if how == "delete":
        path.unlink()
    elif how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    else:                                  # corrupt: flip bytes in the middle
        mid = len(data) // 2
        path.write_bytes(data[:mid] + bytes(b ^ 0x5A for b in data[mid:mid + 8]) + data[mid + 8:])


@pytest.mark.parametrize("how", ["delete", "truncate", "corrupt"])
@pytest.mark.parametrize("kind, rel", [("partial", r) for r in PARTIAL_FILES]
                         + [("finished", r) for r in FINISHED_FILES])
def test_damage_gives_identical_results_or_a_one_line_refusal(
        tmp_path, capsys, staged, reference, kind, rel, how):
    out = tmp_path / kind
    shutil.copytree(staged / kind, out)
    _damage(out / rel, how)
    before = all_files(out)
    capsys.readouterr()
    code = run(scen(tmp_path), out)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert (out / "mine.txt").read_text() == "the user's"
    if code == 0:
        assert_same_results(reference, out)
        assert_manifest_holds(out)
        assert not (out / ".partial").exists()
    else:
        assert code == 2, err
        line = one_line(err)
        # the user's own damaged run: the damaged file is named, not "another run"
        assert f"{out / rel}: missing or changed since the run wrote it" in line, line
        assert "another run" not in line, line
        assert before <= all_files(out), "a refusal deleted a file"
    # what must recover: everything staged, a lost manifest, a lost or changed figure
    if kind == "partial" or rel in ("manifest.json", "renders/case_002.png"):
        assert code == 0, err
