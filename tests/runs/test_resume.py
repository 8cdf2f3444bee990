"""A long run never loses work: resume after a kill or Ctrl-C to identical numbers, no silent
overwrite, the final move finished after a kill, an upgrade mid-run."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.results import load_case
from conftest import interrupt_case

from helpers import RESUME, TINY, assert_same_results, one_line, snapshot, tiny, write  # noqa: F401

pytestmark = pytest.mark.usefixtures("taichi_cpu")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The RESUME scenario run once without interruption."""
    tmp = tmp_path_factory.mktemp("reference")
    path = write(tmp, RESUME)
    assert main(["run", str(path), "--out", str(tmp / "out"), "--quiet"]) == 0
    assert (tmp / "out" / "cases" / "001.npz").exists()
    assert load_case(tmp / "out" / "cases" / "001.npz")["bands_sample"].shape[0] == 300
    return tmp / "out"


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """uninterrupted(**tiny_kwargs): the tiny scenario with these settings run once without
    interruption (cached per settings), the run every resumed run must equal."""
    done = {}

    def run(**kw):
        key = tuple(sorted(kw.items()))
        if key not in done:
            tmp = tmp_path_factory.mktemp("uninterrupted")
            assert main(["run", str(tiny(tmp, **kw)), "--out", str(tmp / "out"), "--quiet"]) == 0
            done[key] = tmp / "out"
        return done[key]
    return run


# --- an interrupted run keeps its work and resumes to the same numbers ----------------------
def test_sigkill_in_the_middle_of_a_case_resumes_to_identical_results(tmp_path, reference, capsys,
                                                                     monkeypatch):
    path = write(tmp_path, RESUME)
    out = tmp_path / "out"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    log = tmp_path / "stderr.txt"
    with open(log, "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "taichi_shear", "run", str(path), "--out",
                                 str(out), "--quiet", "--checkpoint-seconds", "0"],
                                env=env, stdout=subprocess.DEVNULL, stderr=stderr)
    info_path = out / ".partial" / "checkpoint.json"
    seen = None
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                seen = json.loads(info_path.read_text())
            except (OSError, ValueError):
                seen = None
            if seen and seen["case"] == 1 and seen["steps"] >= 100:   # inside the kept bands
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.005)
    finally:
        if proc.poll() is None and not (seen and seen["case"] == 1):
            proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, \
        f"the run ended (status {proc.returncode}) before it was killed: {log.read_text()[-2000:]}"
    stage = out / ".partial"
    assert (stage / "entries" / "000.json").exists()          # case 0 finished and kept
    assert not (stage / "entries" / "001.json").exists()      # killed inside case 1
    assert not (out / "summary.json").exists()
    killed_at = json.loads((stage / "checkpoint.json").read_text())
    assert killed_at["case"] == 1 and killed_at["steps"] < killed_at["total_steps"]

    import taichi_shear.runs.compute as run_module

    calls = []
    real = run_module.run_case

    def counting(case, **kw):
        calls.append(case.H_over_R)
        return real(case, **kw)

    monkeypatch.setattr(run_module, "run_case", counting)
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "resuming" in err and "1 of 3 cases done" in err and "case 1 continues" in err
    assert calls == [1.5, 0.8]                                  # case 0 was not recomputed
    assert not stage.exists()
    assert_same_results(reference, out)


def test_ctrl_c_keeps_the_work_says_how_to_resume_and_resumes_identically(
        tmp_path, reference, capsys, monkeypatch):
    import taichi_shear.runs.compute as run_module

    real = run_module.run_case

    def interrupt_inside_case_1(case, progress=None, **kw):
        def progress2(steps):
            progress(steps)
            if case.H_over_R == 1.5 and steps >= 150:
                os.kill(os.getpid(), signal.SIGINT)     # what Ctrl-C sends
        return real(case, progress=progress2, **kw)

    monkeypatch.setattr(run_module, "run_case", interrupt_inside_case_1)
    path = write(tmp_path, RESUME)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    line = one_line(capsys.readouterr().err)
    assert "1 of 3 cases are kept" in line and "case 1 from its checkpoint" in line
    assert "run the same command again to resume" in line
    info = json.loads((out / ".partial" / "checkpoint.json").read_text())
    assert info["case"] == 1 and 150 <= info["steps"] < info["total_steps"]
    monkeypatch.setattr(run_module, "run_case", real)
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(reference, out)


def test_a_case_interrupted_before_its_first_checkpoint_restarts_and_the_rest_is_kept(
        tmp_path, monkeypatch, capsys, uninterrupted):
    import taichi_shear.runs.compute as run_module

    real = run_module.run_case
    calls = []

    def interrupt_second(case, **kw):
        calls.append(case.H_over_R)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(case, **kw)

    monkeypatch.setattr(run_module, "run_case", interrupt_second)
    path = tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    assert "1 of 2 cases are kept" in one_line(capsys.readouterr().err)
    assert not (out / "summary.json").exists() and (out / ".partial" / "cases" / "000.npz").exists()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert calls == [0.4, 1.2, 1.2]
    assert len(json.loads((out / "summary.json").read_text())["cases"]) == 2
    assert_same_results(uninterrupted(), out)


def test_finished_run_is_not_recomputed(tmp_path, capsys, monkeypatch):
    path = tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    before = snapshot(out)
    import taichi_shear.runs.compute as run_module

    monkeypatch.setattr(run_module, "run_case", lambda *a, **k: pytest.fail("recomputed"))
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", "numerics.threads=1"]) == 0
    assert "already holds the complete results" in capsys.readouterr().out
    assert snapshot(out) == before


# --- no silent overwrite ----------------------------------------------------------------------
def test_another_scenario_into_a_run_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(tiny(tmp_path)), "--out", str(out), "--quiet"]) == 0
    before = snapshot(out)
    capsys.readouterr()
    other = tiny(tmp_path, name="other", file="other.yaml")
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "scenario 'tiny'" in line and "--overwrite" in line
    same_name = tiny(tmp_path, bands=21, file="more.yaml")
    assert main(["run", str(same_name), "--out", str(out), "--quiet"]) == 2
    assert "sampling.bands" in one_line(capsys.readouterr().err)
    assert snapshot(out) == before


def test_overwrite_keeps_the_old_results_until_the_new_run_has_completed(tmp_path, capsys,
                                                                        monkeypatch, uninterrupted):
    out = tmp_path / "out"
    assert main(["run", str(tiny(tmp_path)), "--out", str(out), "--quiet"]) == 0
    (out / "fits.json").write_text("{}")                  # not the tool's: it must survive
    before = snapshot(out)
    interrupt_case(monkeypatch, 2)
    other = tiny(tmp_path, name="other", renders="[]", file="other.yaml")
    assert main(["run", str(other), "--out", str(out), "--quiet", "--overwrite"]) == 130
    assert snapshot(out) == before                        # the old run is untouched
    capsys.readouterr()
    # a third scenario may not discard the interrupted one without --overwrite
    third = tiny(tmp_path, name="third", file="third.yaml")
    assert main(["run", str(third), "--out", str(out), "--quiet"]) == 2
    assert "interrupted run (1 of 2 cases done) of scenario 'other'" in one_line(capsys.readouterr().err)
    monkeypatch.undo()                                    # the runner runs every case again
    assert main(["run", str(other), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert json.loads((out / "summary.json").read_text())["scenario"] == "other"
    # the old run's figures are gone with their folder; the file the tool did not write stays
    assert (out / "fits.json").read_text() == "{}" and not (out / "renders").exists()
    assert not (out / ".partial").exists()
    assert_same_results(uninterrupted(name="other", renders="[]"), out)


def test_a_run_directory_being_written_is_refused(tmp_path):
    from taichi_shear.runs.folders import RunDirError
    from taichi_shear.runs.rundir import RunDir
    from taichi_shear.runs.scenario import load_scenario

    sc = load_scenario(tiny(tmp_path))
    first = RunDir(tmp_path / "out", sc)
    assert first.open() == "new"
    try:
        with pytest.raises(RunDirError, match="another taichi-shear run is writing"):
            RunDir(tmp_path / "out", sc).open()
    finally:
        first.close()
    second = RunDir(tmp_path / "out", sc)
    assert second.open() == "resume"
    second.close()


def test_a_kill_during_the_final_move_is_finished_by_the_next_run(tmp_path, monkeypatch,
                                                                 uninterrupted):
    import taichi_shear.runs.rundir as cp

    path = tiny(tmp_path)
    out = tmp_path / "out"
    real = cp.os.replace
    moved = []

    def die_after_first_move(src, dst):
        real(src, dst)
        if Path(dst).parent == out and Path(src).parent == out / ".partial":
            moved.append(dst)
            raise KeyboardInterrupt            # as if killed after moving one output
    monkeypatch.setattr(cp.os, "replace", die_after_first_move)
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    monkeypatch.setattr(cp.os, "replace", real)
    assert len(moved) == 1 and (out / ".partial" / "COMPLETE").exists()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    for name in ("summary.json", "scenario.yaml", "provenance.json", "cases", "renders"):
        assert (out / name).exists(), name
    assert not (out / ".partial").exists()
    ref = uninterrupted()
    assert_same_results(ref, out)
    assert sorted(p.name for p in (out / "renders").iterdir()) == \
        sorted(p.name for p in (ref / "renders").iterdir())


def test_a_run_interrupted_before_an_upgrade_resumes_after_it(tmp_path, capsys, monkeypatch,
                                                              uninterrupted):
    """A stage written by a version without some of today's scenario keys (here: the strength
    family's `tail` and the `transitions` section, at their defaults) is the same run: it
    resumes, it is not refused as "other settings"."""
    import yaml

    path = tiny(tmp_path, renders="[]")
    out = tmp_path / "out"
    interrupt_case(monkeypatch, 2)
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    monkeypatch.undo()
    staged = out / ".partial" / "scenario.yaml"
    old = yaml.safe_load(staged.read_text())
    del old["fluctuations"]["tail"], old["transitions"]
    staged.write_text(yaml.safe_dump(old, sort_keys=False))
    (out / ".partial" / "fingerprint").write_text("0" * 64 + "\n")     # an older hash
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert "1 of 2 cases done" in capsys.readouterr().err
    assert_same_results(uninterrupted(renders="[]"), out)
    # a real difference is still refused
    other = tiny(tmp_path, renders="[]", bands=9, file="other.yaml")
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2


def test_results_written_before_the_smoothed_peak_are_another_run(tmp_path, capsys):
    """A run directory written before `sampling.peak` existed located R_H by the raw argmax:
    a rerun must not call it complete (its R_H is not today's). It is refused naming the key,
    and replaced with --overwrite."""
    import json

    import yaml

    path = tiny(tmp_path, renders="[]")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    old = yaml.safe_load((out / "scenario.yaml").read_text())
    del old["sampling"]["peak"]
    (out / "scenario.yaml").write_text(yaml.safe_dump(old, sort_keys=False))
    prov = json.loads((out / "provenance.json").read_text())
    prov.pop("scenario_fingerprint")                  # an older directory, without one
    (out / "provenance.json").write_text(json.dumps(prov))
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "other settings (sampling.peak)" in err and "--overwrite" in err, err
    assert main(["run", str(path), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert yaml.safe_load((out / "scenario.yaml").read_text())["sampling"]["peak"] == "smoothed"


# --- SIGTERM, a second Ctrl-C, a kill inside an atomic write ----------------------------------
def test_sigterm_stops_like_ctrl_c_and_the_run_resumes_identically(tmp_path, reference):
    """SIGTERM (what a batch scheduler or `kill` sends) from another process: the running
    case saves a checkpoint, the run exits 130 with the one-line resume message, and the
    next run finishes it to the uninterrupted run's numbers."""
    path = write(tmp_path, RESUME)
    out = tmp_path / "out"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear", "run", str(path), "--out",
                             str(out), "--quiet", "--checkpoint-seconds", "0"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    info_path = out / ".partial" / "checkpoint.json"
    deadline = time.monotonic() + 180
    sent = False
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            seen = json.loads(info_path.read_text())
        except (OSError, ValueError):
            seen = None
        if seen and seen["case"] == 1 and seen["steps"] >= 100:
            proc.send_signal(signal.SIGTERM)
            sent = True
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=300)
    assert sent, f"the run ended (status {proc.returncode}) before SIGTERM: {err[-2000:]}"
    assert proc.returncode == 130, err
    line = one_line(err)
    assert "1 of 3 cases are kept" in line and "run the same command again to resume" in line
    info = json.loads(info_path.read_text())
    assert info["case"] == 1 and 100 <= info["steps"] < info["total_steps"]
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(reference, out)


def test_a_second_ctrl_c_stops_at_once(tmp_path, reference, capsys, monkeypatch):
    """The first Ctrl-C asks the running case to finish its chunk and save a checkpoint; a
    second one stops at once: no chunk after it is computed and no checkpoint is saved at
    it. What was saved before is kept, and the rerun is identical."""
    import taichi_shear.runs.compute as run_module
    from taichi_shear.runs.checkpoint import CaseCheckpoint

    real = run_module.run_case
    at, after = [], []

    def two_ctrl_c_inside_case_1(case, progress=None, **kw):
        def progress2(steps):
            if at:
                after.append(steps)              # a chunk computed after the second Ctrl-C
            progress(steps)
            if case.H_over_R == 1.5 and steps >= 150 and not at:
                at.append(steps)
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)
        return real(case, progress=progress2, **kw)

    saves = []
    real_save = CaseCheckpoint.save
    monkeypatch.setattr(CaseCheckpoint, "save",
                        lambda self, state: (saves.append(int(state["engine"]["steps"])),
                                             real_save(self, state))[1])
    monkeypatch.setattr(run_module, "run_case", two_ctrl_c_inside_case_1)
    path = write(tmp_path, RESUME)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    line = one_line(capsys.readouterr().err)
    assert "1 of 3 cases are kept" in line and "run the same command again to resume" in line
    assert at and not after                          # stopped inside the chunk's callback
    assert at[0] not in saves                        # no checkpoint saved at the stop
    monkeypatch.setattr(run_module, "run_case", real)
    monkeypatch.setattr(CaseCheckpoint, "save", real_save)
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(reference, out)


_DIE_WRITING = """
import os, signal, sys
import taichi_shear.results as results
real = results.atomic_write

def atomic_write(path, write):
    if path.name == "001.npz":                 # killed with the case file half written
        def half(f):
            f.write(b"PK\\x03\\x04 half a zip")
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        return real(path, half)
    return real(path, write)

results.atomic_write = atomic_write
from taichi_shear.cli import main
sys.exit(main(["run", sys.argv[1], "--out", sys.argv[2], "--quiet"]))
"""


def test_a_kill_inside_an_atomic_write_leaves_no_half_file(tmp_path, uninterrupted):
    """SIGKILL while a case file is being written: only its temporary twin exists, never a
    half-written cases/001.npz; the rerun computes the case again and is identical to an
    uninterrupted run, with no temporary file left behind."""
    path = tiny(tmp_path)
    out = tmp_path / "out"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, "-c", _DIE_WRITING, str(path), str(out)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    stage = out / ".partial"
    assert (stage / "cases" / "000.npz").exists() and not (stage / "cases" / "001.npz").exists()
    assert [p.name for p in (stage / "cases").glob(".001.npz.tmp-*")]     # the half file
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(uninterrupted(), out)
    assert not list(out.rglob("*.tmp-*")), list(out.rglob("*.tmp-*"))
