"""A run directory's rarer states, each met by a rerun and checked on what it leaves: results
written before manifests and fingerprints are recognised as complete (and get a manifest), a
stage whose fingerprint is lost with nothing computed in it is started again, one that cannot
be told is refused in one line, an entry of another scenario is computed again, an interrupted
run of another scenario is discarded with --overwrite, a damaged manifest of replaced
results vouches for the tool's own names; on a lattice run: a kept case written without its
checksum (an older version) is verified by reading it, an unreadable case of results without
a manifest is named, and a figure that fails to be drawn again exits 3 and is recorded, then
drawn by `render`."""
import json
import shutil

import pytest
import yaml

from taichi_shear.cli import main
from taichi_shear.runs.manifest import read_missing
from taichi_shear.runs.rundir import RunDir
from taichi_shear.runs.scenario import load_scenario
from conftest import interrupt_case
from helpers import assert_same_results, one_line, write

NARROW = """\
name: {name}
model: narrow
cases:
  - {{H_over_R: 0.3, lam: inf}}
  - {{H_over_R: {H}, lam: 1}}
renders: []
"""


def run(path, out, *more):
    return main(["run", str(path), "--out", str(out), "--quiet", *more])


def values(run_dir):
    summary = json.loads((run_dir / "summary.json").read_text())
    for entry in summary["cases"]:
        entry.pop("seconds")
    return summary


@pytest.fixture
def narrow(tmp_path):
    """Two narrow scenarios and a clean run of each (the references)."""
    a = write(tmp_path, NARROW.format(name="first", H=0.5), "a.yaml")
    b = write(tmp_path, NARROW.format(name="second", H=0.7), "b.yaml")
    for path, ref in ((a, "ref_a"), (b, "ref_b")):
        assert run(path, tmp_path / ref) == 0
    return a, b


def stage_only(path, out):
    """A run directory holding only the stage of `path` (opened, nothing computed), as a run
    killed before its first case leaves it."""
    rundir = RunDir(out, load_scenario(path))
    assert rundir.open() == "new"
    rundir.close()
    return out / ".partial"


def test_results_written_before_manifests_and_fingerprints_are_complete(
        narrow, tmp_path, capsys):
    a, _ = narrow
    out = tmp_path / "old"
    shutil.copytree(tmp_path / "ref_a", out)
    # what an older version wrote: no manifest, no fingerprint, keys that did not exist yet
    (out / "manifest.json").unlink()
    prov = json.loads((out / "provenance.json").read_text())
    del prov["scenario_fingerprint"]
    (out / "provenance.json").write_text(json.dumps(prov))
    resolved = yaml.safe_load((out / "scenario.yaml").read_text())
    del resolved["geometry"], resolved["transitions"]
    (out / "scenario.yaml").write_text(yaml.safe_dump(resolved))
    capsys.readouterr()
    assert run(a, out) == 0
    assert capsys.readouterr().out.startswith(
        f"{out}: already holds the complete results of scenario 'first' (2 cases); nothing to "
        "run")
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert sorted(files) == ["provenance.json", "scenario.yaml", "summary.json"]
    assert values(out) == values(tmp_path / "ref_a")


def test_results_without_a_manifest_whose_summary_is_unreadable_are_refused(
        narrow, tmp_path, capsys):
    a, _ = narrow
    out = tmp_path / "old"
    shutil.copytree(tmp_path / "ref_a", out)
    (out / "manifest.json").unlink()
    (out / "summary.json").write_text('{"cases": []}')        # not this run's two cases
    capsys.readouterr()
    assert run(a, out) == 2
    assert one_line(capsys.readouterr().err) == (
        f"{out / 'summary.json'}: missing or changed since the run wrote it; --overwrite "
        "recomputes the run (files taichi-shear did not write are kept)")
    assert not (out / "manifest.json").exists()
    assert (out / "summary.json").read_text() == '{"cases": []}'


def test_a_stage_whose_fingerprint_is_lost_with_nothing_in_it_is_started_again(
        narrow, tmp_path, capsys):
    a, _ = narrow
    out = tmp_path / "run"
    stage = stage_only(a, out)
    (stage / "fingerprint").write_text("garbage\n")
    (stage / "scenario.yaml").unlink()
    assert run(a, out) == 0
    assert not stage.exists()
    assert values(out) == values(tmp_path / "ref_a")


@pytest.mark.parametrize("entry", ['{"fingerprint": "%s"}' % ("0" * 64), "not json"])
def test_a_stage_that_cannot_be_told_is_refused_and_kept(narrow, tmp_path, capsys, entry):
    a, _ = narrow
    out = tmp_path / "run"
    stage = stage_only(a, out)
    (stage / "fingerprint").write_text("garbage\n")
    (stage / "scenario.yaml").unlink()
    (stage / "entries" / "000.json").write_text(entry)
    capsys.readouterr()
    assert run(a, out) == 2
    assert one_line(capsys.readouterr().err) == (
        f"{out}: holds an interrupted run (1 of ? cases done); rerun that scenario to resume "
        "it, or pass --overwrite to discard it, or choose another --out")
    assert (stage / "entries" / "000.json").read_text() == entry
    assert not (out / "summary.json").exists()


def test_a_kept_entry_of_another_scenario_is_computed_again(narrow, tmp_path, capsys):
    a, _ = narrow
    out = tmp_path / "run"
    stage = stage_only(a, out)
    entry = json.loads((tmp_path / "ref_a" / "summary.json").read_text())["cases"][0]
    (stage / "entries" / "000.json").write_text(json.dumps(
        {"entry": dict(entry, fraction_open=0.5), "timing": {"case": 0, "seconds": 0.0},
         "arch": "none", "fingerprint": "0" * 64}))
    capsys.readouterr()
    assert run(a, out) == 0
    assert (f"taichi-shear: case 0: its entry {stage / 'entries' / '000.json'} belongs to "
            "another scenario; it is computed again") in capsys.readouterr().err.splitlines()
    assert values(out) == values(tmp_path / "ref_a")


def test_overwrite_discards_an_interrupted_run_of_another_scenario(narrow, tmp_path, capsys):
    a, b = narrow
    out = tmp_path / "run"
    stage_only(a, out)
    capsys.readouterr()
    assert run(b, out) == 2
    assert "holds an interrupted run (0 of 2 cases done) of scenario 'first'" in \
        one_line(capsys.readouterr().err)
    assert run(b, out, "--overwrite") == 0
    assert values(out) == values(tmp_path / "ref_b")
    assert not (out / ".partial").exists()


def test_replaced_results_with_a_damaged_manifest_are_removed_by_the_tools_names(
        narrow, tmp_path, capsys):
    a, b = narrow
    out = tmp_path / "run"
    shutil.copytree(tmp_path / "ref_a", out)
    (out / "manifest.json").write_text("damaged")
    (out / "notes.txt").write_text("the user's")
    assert run(b, out, "--overwrite") == 0
    assert values(out) == values(tmp_path / "ref_b")
    assert (out / "notes.txt").read_text() == "the user's"
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert sorted(files) == ["provenance.json", "scenario.yaml", "summary.json"]
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "notes.txt", "provenance.json", "scenario.yaml", "summary.json"]


# --- on a lattice ----------------------------------------------------------------------------
LATTICE = """\
name: latticebranches
lattice: {R_over_d: 16, stencil: 16}
sampling: {replicas: 2, bands: 20, burn_in: 5, seed: 7}
cases:
  - {H_over_R: 0.4, lam: inf}
  - {H_over_R: 0.6, lam: 1}
renders: [cases]
"""


@pytest.fixture(scope="module")
def lattice_ref(tmp_path_factory, taichi_cpu):
    tmp = tmp_path_factory.mktemp("lattice")
    path = write(tmp, LATTICE)
    assert run(path, tmp / "ref") == 0
    return path, tmp / "ref"


def test_a_kept_case_written_without_its_checksum_is_read_whole_once(
        lattice_ref, tmp_path, monkeypatch, capsys):
    path, ref = lattice_ref
    out = tmp_path / "run"
    interrupt_case(monkeypatch, 2)
    assert run(path, out) == 130
    monkeypatch.undo()
    entry_file = out / ".partial" / "entries" / "000.json"
    record = json.loads(entry_file.read_text())
    del record["arrays"]
    entry_file.write_text(json.dumps(record))          # as a version without checksums kept it
    out2 = tmp_path / "run2"
    shutil.copytree(out, out2)
    calls = interrupt_case(monkeypatch, 99)
    assert run(path, out) == 0
    assert [c.H_over_R for c in calls] == [0.6]         # case 0 kept, not computed again
    assert_same_results(ref, out)
    # and a damaged one of those is computed again, in one line
    case_file = out2 / ".partial" / "cases" / "000.npz"
    case_file.write_bytes(case_file.read_bytes()[:100])
    capsys.readouterr()
    calls.clear()
    assert run(path, out2) == 0
    assert [c.H_over_R for c in calls] == [0.4, 0.6]
    assert (f"taichi-shear: case 0: its arrays {case_file} are damaged; it is computed again"
            in capsys.readouterr().err.splitlines())
    assert_same_results(ref, out2)


def test_results_without_a_manifest_name_an_unreadable_case(lattice_ref, tmp_path, capsys):
    path, ref = lattice_ref
    out = tmp_path / "old"
    shutil.copytree(ref, out)
    (out / "manifest.json").unlink()
    damaged = out / "cases" / "001.npz"
    damaged.write_bytes(damaged.read_bytes()[:-40])
    capsys.readouterr()
    assert run(path, out) == 2
    assert one_line(capsys.readouterr().err).startswith(
        f"{damaged}: missing or changed since the run wrote it; --overwrite recomputes")


def test_a_figure_that_fails_to_be_drawn_again_exits_3_and_render_draws_it(
        lattice_ref, tmp_path, capsys, monkeypatch):
    import matplotlib.figure

    path, ref = lattice_ref
    out = tmp_path / "run"
    shutil.copytree(ref, out)
    (out / "renders" / "case_000.png").unlink()
    real = matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kw):
        raise RuntimeError("the drawing broke")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    capsys.readouterr()
    assert run(path, out) == 3
    printed = capsys.readouterr()
    assert printed.out.startswith(f"{out}: already holds the complete results of scenario "
                                  "'latticebranches' (2 cases); drew the figures again, 1 of "
                                  "them were missing, failed or changed (renders/case_000.png)")
    notice, line = printed.err.strip().splitlines()
    assert notice == (f"taichi-shear: {out / 'renders' / 'case_000.png'}: missing or changed "
                      "since the run drew it; drawn again")
    assert line == (f"taichi-shear: 1 figure(s) of {out} could not be drawn again (cases: "
                    "RuntimeError: the drawing broke)")
    assert read_missing(out) == ["cases"]
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", real)
    assert main(["render", str(out), "--figures", "cases"]) == 0
    assert capsys.readouterr().out == f"wrote 2 images to {out / 'renders'}\n"
    assert read_missing(out) == []
    assert sorted(p.name for p in (out / "renders").iterdir()) == ["case_000.png", "case_001.png"]
