"""The runner's messages and signal handling at their rarer branches, on real run directories
opened by RunDir (no case computed, no Taichi): what a failed write says is kept, what an
interruption and a resume say of the running case's checkpoint and of the transitions' row
cases, and the deferred stop (a first Ctrl-C asks, a second one stops at once; outside the
main thread nothing is installed)."""
import errno
import signal
import threading

import numpy as np
import pytest

from taichi_shear.runs import runner
from taichi_shear.runs.checkpoint import CaseCheckpoint
from taichi_shear.runs.rundir import RunDir
from taichi_shear.runs.scenario import load_scenario
from helpers import tiny


@pytest.fixture
def opened(tmp_path):
    """A lattice scenario's run directory, opened (its stage made, nothing computed)."""
    sc = load_scenario(tiny(tmp_path, renders="[]"))
    rundir = RunDir(tmp_path / "run", sc)
    assert rundir.open() == "new"
    yield sc, rundir
    rundir.close()


# --- what a failed write says ------------------------------------------------------------------
@pytest.mark.parametrize("code, strerror, what, fix", [
    (errno.ENOSPC, "No space left on device", "no space left", "free space"),
    (errno.EDQUOT, "Disk quota exceeded", "disk quota exceeded", "free space"),
    (errno.EACCES, "Permission denied", "permission denied", "fix that"),
    (errno.EIO, None, "failed", "fix that"),
])
def test_a_failed_write_names_what_failed_and_what_to_do(tmp_path, code, strerror, what, fix):
    sc = load_scenario(tiny(tmp_path, renders="[]"))
    rundir = RunDir(tmp_path / "run", sc)              # never opened: no stage yet
    err = OSError(code, strerror) if strerror else OSError(code)
    assert str(runner._write_failed(rundir, err)) == (
        f"{what}; nothing was computed yet; {fix} and run the same command again")
    err.filename = str(tmp_path / "run" / "x.json")
    assert str(runner._write_failed(rundir, err)).startswith(f"{what} writing {err.filename}; ")


def test_a_failed_write_says_how_many_cases_are_kept(opened):
    sc, rundir = opened
    err = OSError(errno.ENOSPC, "No space left on device", "f")
    assert str(runner._write_failed(rundir, err)) == (
        f"no space left writing f; 0 of 2 cases are kept in {rundir.stage}; free space and run "
        "the same command again")
    (rundir.stage / "COMPLETE").write_text("{}")
    assert str(runner._write_failed(rundir, err)) == (
        f"no space left writing f; all 2 cases and the results are kept in {rundir.stage}; "
        "free space and run the same command again")


# --- what an interruption and a resume say -------------------------------------------------
def _checkpoint(rundir, sc, k, steps):
    """A checkpoint of case k at `steps` bands per replica, as the engine would leave it."""
    case = sc.cases()[k]
    cp = CaseCheckpoint(rundir.stage, k, case, 0)
    cp.save({"engine": {"steps": np.int64(steps), "h": np.zeros(3)}, "sample": [],
             "seconds": 1.5})
    return case


def test_an_interruption_names_the_checkpoint_and_the_transitions_row_cases(opened):
    sc, rundir = opened
    text = runner._interrupted(rundir).message
    assert text == (f"interrupted; 0 of 2 cases are kept in {rundir.stage}; run the same "
                    "command again to resume")
    case = _checkpoint(rundir, sc, 1, 7)
    (rundir.stage / "transitions").mkdir()
    for name in ("a" * 24, "b" * 24):
        (rundir.stage / "transitions" / f"{name}.json").write_text("{}")
    assert runner._interrupted(rundir).message == (
        f"interrupted; 0 of 2 cases are kept in {rundir.stage}, case 1 from its checkpoint at "
        f"band 7 of {case.burn_in + case.bands}, and 2 row cases of the transitions; run the "
        "same command again to resume")


def test_a_resume_promises_only_a_checkpoint_it_can_continue_from(opened):
    sc, rundir = opened
    cases = sc.cases()

    def said():
        return runner._checkpoint_text(rundir, cases, sc.animation, 30.0)

    assert said() == ""                                   # no checkpoint
    case = _checkpoint(rundir, sc, 0, 9)
    assert said() == f"; case 0 continues from band 9 of {case.burn_in + case.bands}"
    for info in ('{"case": "0", "steps": 9}', '{"case": 5, "steps": 9}', '{"case": -1}',
                 "not json"):
        (rundir.stage / "checkpoint.json").write_text(info)
        assert said() == "", info                        # not a case of this run
    (rundir.stage / "checkpoint.json").write_text('{"case": 0, "steps": 9, "total_steps": 25}')
    (rundir.stage / "checkpoint.npz").write_bytes(b"PK\x03\x04 damaged")
    assert said() == "; case 0 starts over (its checkpoint is unreadable or not this case's)"
    _checkpoint(rundir, sc, 1, 4)             # the state is case 1's, the info says case 0
    (rundir.stage / "checkpoint.json").write_text('{"case": 0, "steps": 4, "total_steps": 25}')
    assert said() == "; case 0 starts over (its checkpoint is unreadable or not this case's)"


def test_a_resume_says_nothing_of_the_checkpoint_of_a_kept_case(opened):
    sc, rundir = opened
    _checkpoint(rundir, sc, 0, 9)
    rundir._kept.add(0)
    assert runner._checkpoint_text(rundir, sc.cases(), sc.animation, 30.0) == ""


# --- the deferred stop -------------------------------------------------------------------------
def test_a_first_signal_asks_for_a_stop_and_a_second_one_stops_at_once():
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    stop = {"requested": False}
    with runner._deferred_stop(stop):
        handler = signal.getsignal(signal.SIGTERM)
        assert handler is signal.getsignal(signal.SIGINT) and handler not in before
        handler(signal.SIGTERM, None)
        assert stop["requested"]
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGINT, None)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_outside_the_main_thread_no_handler_is_installed():
    before = signal.getsignal(signal.SIGINT)
    seen, errors = [], []

    def body():
        try:
            with runner._deferred_stop({"requested": False}):
                seen.append(signal.getsignal(signal.SIGINT))
        except Exception as err:          # signal.signal outside the main thread raises
            errors.append(err)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert errors == [] and seen == [before]


NARROW = """\
name: narrowstop
model: narrow
cases:
  - {H_over_R: 0.3, lam: inf}
  - {H_over_R: 0.5, lam: 1}
renders: []
"""


def test_a_stop_asked_during_a_narrow_case_ends_the_run_after_it(tmp_path, capsys,
                                                                 monkeypatch):
    """The narrow model has no checkpoint to stop in: a SIGTERM during a case lets it finish
    and be kept, and the run stops before the next one; the rerun computes only that one."""
    import json
    import os

    import taichi_shear.runs.compute as compute
    from taichi_shear.cli import main
    from helpers import one_line, write

    path = write(tmp_path, NARROW)
    assert main(["run", str(path), "--out", str(tmp_path / "clean"), "--quiet"]) == 0
    real = compute.narrow_summary
    calls = []

    def summary(case):
        calls.append(case.H_over_R)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)          # as `kill PID` during the first case
        return real(case)

    monkeypatch.setattr(compute, "narrow_summary", summary)
    out = tmp_path / "run"
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    assert one_line(capsys.readouterr().err) == (
        f"taichi-shear: interrupted; 1 of 2 cases are kept in {out / '.partial'}; run the same "
        "command again to resume")
    assert calls == [0.3]
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert calls == [0.3, 0.5]                             # only the case not kept
    a, b = (json.loads((d / "summary.json").read_text()) for d in (tmp_path / "clean", out))
    for entry in a["cases"] + b["cases"]:
        entry.pop("seconds")
    assert a == b
