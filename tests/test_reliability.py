"""A long run never loses work (issue 9): resume after a kill, no silent overwrite, every check
before the compute, one line for every refusal and failure.

Each test names the finding of issue 9 it covers; each failed before the fix.
"""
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

pytestmark = pytest.mark.usefixtures("taichi_cpu")

TINY = """\
name: {name}
lattice: {{R_over_d: 16, stencil: 16}}
sampling: {{replicas: 2, bands: {bands}, burn_in: 5, seed: 7}}
cases:
  - {{H_over_R: 0.4, g: 1, P: 0}}
  - {{H_over_R: 1.2, lam: 1}}
renders: {renders}
"""

# Three cases; the middle one keeps 300 animation bands (one kernel launch each), so a
# checkpoint taken in it holds part of the kept bands as well as the engine state.
RESUME = """\
name: resume
lattice: {R_over_d: 20, stencil: 16}
sampling: {replicas: 2, bands: 4000, burn_in: 20, seed: 11}
cases:
  - {H_over_R: 0.4, g: 1, P: 0}
  - {H_over_R: 1.5, lam: 1}
  - {H_over_R: 0.8, lam: 2}
renders: []
animation: {case: 1, bands: 300}
"""


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def tiny(tmp_path, name="tiny", bands=20, renders="[cases]", file="s.yaml"):
    return write(tmp_path, TINY.format(name=name, bands=bands, renders=renders), file)


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def snapshot(run_dir: Path) -> dict:
    """Every file of a run directory (hidden ones excluded) -> its bytes."""
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*"))
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(run_dir).parts)}


def assert_same_results(a: Path, b: Path):
    """Summary values (timings excepted) and every array of every case, exactly."""
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for entry in sa["cases"] + sb["cases"]:
        entry.pop("seconds")
    assert sa == sb
    names = sorted(p.name for p in (a / "cases").glob("*.npz"))
    assert names == sorted(p.name for p in (b / "cases").glob("*.npz")) and names
    for name in names:
        ca, cb = load_case(a / "cases" / name), load_case(b / "cases" / name)
        assert ca.keys() == cb.keys()
        for key in ca:
            if key == "meta":
                assert ca[key] == cb[key]
            else:
                np.testing.assert_array_equal(ca[key], cb[key], err_msg=f"{name}:{key}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The RESUME scenario run once without interruption."""
    tmp = tmp_path_factory.mktemp("reference")
    path = write(tmp, RESUME)
    assert main(["run", str(path), "--out", str(tmp / "out"), "--quiet"]) == 0
    assert (tmp / "out" / "cases" / "001.npz").exists()
    assert load_case(tmp / "out" / "cases" / "001.npz")["bands_sample"].shape[0] == 300
    return tmp / "out"


# --- finding 8: an interrupted run keeps its work and resumes to the same numbers ----------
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

    import taichi_shear.compute as run_module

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
    import taichi_shear.compute as run_module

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
        tmp_path, monkeypatch, capsys):
    import taichi_shear.compute as run_module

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


def test_finished_run_is_not_recomputed(tmp_path, capsys, monkeypatch):
    path = tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    before = snapshot(out)
    import taichi_shear.compute as run_module

    monkeypatch.setattr(run_module, "run_case", lambda *a, **k: pytest.fail("recomputed"))
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", "numerics.threads=1"]) == 0
    assert "already holds the complete results" in capsys.readouterr().out
    assert snapshot(out) == before


# --- finding 1: no silent overwrite -------------------------------------------------------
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
                                                                        monkeypatch):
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


def test_a_run_directory_being_written_is_refused(tmp_path):
    from taichi_shear.rundir import RunDir, RunDirError
    from taichi_shear.scenario import load_scenario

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


def test_a_kill_during_the_final_move_is_finished_by_the_next_run(tmp_path, monkeypatch):
    import taichi_shear.rundir as cp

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


# --- finding 2: renders are checked first; a failing one keeps the numbers ----------------
def test_figure_requirements_are_checked_at_validation(tmp_path, capsys):
    text = TINY.format(name="f3", bands=20, renders="[fig3]")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    for argv in (["validate", str(path)], ["run", str(path), "--out", str(out), "--quiet"]):
        assert main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith(f"{path}:7: renders[0]: fig3 needs cases at >= 2 values of g~")
    assert not out.exists()
    good = write(tmp_path, text.replace("cases:\n  - {H_over_R: 0.4, g: 1, P: 0}\n  - {H_over_R: 1.2, lam: 1}\n",
                                        "grid: {H_over_R: [0.3, 0.5], g: [1, 10], P: [1]}\n"), "g.yaml")
    assert main(["validate", str(good)]) == 0


@pytest.mark.parametrize("renders, needs", [("[fig2]", "fig2 needs"), ("[fig5b]", "fig5b needs"),
                                            ("[animation]", "animation")])
def test_every_figure_is_checked_at_validation(tmp_path, capsys, renders, needs):
    assert main(["validate", str(tiny(tmp_path, renders=renders))]) == 2
    assert needs in one_line(capsys.readouterr().err)


def test_numbers_only_run(tmp_path, capsys):
    path = tiny(tmp_path, renders="[]")
    assert main(["validate", str(path)]) == 0
    assert "renders none (numbers only)" in capsys.readouterr().out
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "summary.json").exists() and (out / "cases" / "001.npz").exists()
    assert not (out / "renders").exists()
    assert "occurrence" not in load_case(out / "cases" / "000.npz")       # nothing drawn needs it


def test_a_failing_render_keeps_the_numbers_and_exits_3(tmp_path, capsys, monkeypatch):
    import taichi_shear.renders as renders

    def broken(sel, out_dir):
        raise RuntimeError("the figure broke\nsecond line")
    monkeypatch.setitem(renders._FIGS, "fig4", (renders._FIGS["fig4"][0], broken))
    path = tiny(tmp_path, renders="[fig4, cases]")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 3
    line = one_line(capsys.readouterr().err)
    assert "results are written" in line and "fig4: RuntimeError: the figure broke" in line
    assert len(json.loads((out / "summary.json").read_text())["cases"]) == 2
    assert (out / "cases" / "001.npz").exists()
    assert (out / "renders" / "case_000.png").exists()        # the other figure was drawn
    assert not (out / ".partial").exists()


# --- finding 3: memory and index range are checked before the compute --------------------
BIG = """\
name: big
lattice: {R_over_d: 2000}
sampling: {replicas: 64}
cases: [{H_over_R: 10, g: 1, P: 1}]
"""


def test_a_case_past_32_bit_indices_is_refused_with_its_estimate(tmp_path, capsys):
    path = write(tmp_path, BIG)
    out = tmp_path / "out"
    for argv in (["validate", str(path)], ["run", str(path), "--out", str(out)]):
        assert main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith(f"{path}:4: cases[0]: case 0") and "2**31" in line
        assert "elements" in line and "GiB" in line
    assert not out.exists()


def test_a_case_larger_than_the_memory_available_is_refused(tmp_path, capsys, monkeypatch):
    import taichi_shear.preflight as preflight

    monkeypatch.setattr(preflight, "available_memory", lambda: 100_000)
    path = tiny(tmp_path)
    assert main(["validate", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "more than the 97.7 KiB available" in line and "needs about" in line


def test_memory_estimate_every_accepted_size_fits_32_bits():
    """What validation accepts has no array past 2**31 elements (the limit that overflowed)."""
    from taichi_shear.case import Case
    from taichi_shear.engine import memory_estimate
    from taichi_shear.preflight import INDEX_LIMIT

    case = Case(H_over_R=10, lam=1, R_over_d=2000, replicas=64)
    est = memory_estimate(case.lattice(), case.replicas, case.bands)
    assert est["max_elements"] >= INDEX_LIMIT     # refused above
    small = Case(H_over_R=1, lam=1, R_over_d=100)
    assert memory_estimate(small.lattice(), 8, 500)["max_elements"] < INDEX_LIMIT


# --- finding 5: arch ---------------------------------------------------------------------
def test_cuda_without_cuda_is_refused_before_anything_runs(tmp_path, capsys):
    from taichi_shear.runtime import cuda_available

    if cuda_available():
        pytest.skip("this machine has CUDA")
    path = write(tmp_path, TINY.format(name="gpu", bands=20, renders="[cases]")
                 + "numerics: {arch: cuda}\n")
    out = tmp_path / "out"
    for argv in (["validate", str(path)], ["run", str(path), "--out", str(out)]):
        assert main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith(f"{path}:8: numerics.arch: cuda requested")
    assert not out.exists()
    auto = write(tmp_path, TINY.format(name="gpu", bands=20, renders="[cases]")
                 + "numerics: {arch: auto}\n", "auto.yaml")
    assert main(["validate", str(auto)]) == 0


# --- finding 6: duplicate keys -----------------------------------------------------------
@pytest.mark.parametrize("text, line, key", [
    ("name: a\nname: b\ncases: [{H_over_R: 0.5, g: 1, P: 1}]\n", 2, "name"),
    ("name: a\nsampling:\n  bands: 5\n  seed: 2\n  bands: 6\ncases: [{H_over_R: 0.5, g: 1, P: 1}]\n",
     5, "bands"),
    ("name: a\ncases: [{H_over_R: 0.5, g: 1, P: 1, g: 2}]\n", 2, "g"),
])
def test_duplicate_keys_are_refused_with_file_and_line(tmp_path, capsys, text, line, key):
    path = write(tmp_path, text)
    assert main(["validate", str(path)]) == 2
    err = one_line(capsys.readouterr().err)
    assert err.startswith(f"{path}:{line}: duplicate key {key!r}"), err


def test_duplicate_keys_in_a_set_value_are_refused(tmp_path, capsys):
    path = tiny(tmp_path)
    assert main(["validate", str(path), "--set", "sampling={bands: 5, bands: 6}"]) == 2
    assert "duplicate key 'bands'" in one_line(capsys.readouterr().err)


# --- finding 4: the narrow solver at extreme inputs --------------------------------------
@pytest.mark.parametrize("H, lam", [(1e-9, 1e300), (1e-300, 0.0), (1e-6, 1e3), (1e-12, math.inf),
                                    (3e-6, 1e-300), (9.9e-6, 1.0)])
def test_narrow_band_of_a_thin_layer_is_finite(H, lam):
    from taichi_shear import narrow_band

    band = narrow_band(H, lam)
    assert band.kind == "open" and 0.0 < band.R_H_over_R <= 1.0
    assert math.isfinite(band.dissipation) and np.isfinite(band.profile).all()
    assert tuple(band.profile[0]) == (1.0, 0.0) and band.profile[-1][1] == H


def test_thin_layer_limit_joins_the_shooting_solution():
    """Just above the switch (H/R = 1e-5) the shooting solver's band and the thin-layer limit
    agree far below every digit reported."""
    from taichi_shear import narrow

    for lam in (0.0, 1.0, 1e3, math.inf):
        H = 2e-5
        shot = narrow._solve(H, lam)[0]
        thin = narrow._thin_open(H, lam)
        assert shot.kind == "open"
        assert abs(shot.R_H_over_R - thin.R_H_over_R) < 1e-13     # the shots resolve ~1e-14
        assert thin.dissipation == pytest.approx(shot.dissipation, rel=1e-9)


def test_cli_narrow_at_extreme_inputs(capsys):
    assert main(["narrow", "--H-over-R", "1e-9", "--lam", "1e300", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "open" and math.isfinite(out["dissipation"])
    assert main(["narrow", "--H-over-R", "11", "--lam", "1"]) == 2
    assert "(0, 10]" in one_line(capsys.readouterr().err)


# --- one line, never a traceback (--debug shows it) ---------------------------------------
def test_an_unexpected_failure_is_one_line_and_debug_shows_the_traceback(tmp_path, capsys,
                                                                         monkeypatch):
    import taichi_shear.compute as run_module

    def boom(*a, **k):
        raise RuntimeError("Virtual memory allocation failed\nmore detail")
    monkeypatch.setattr(run_module, "run_case", boom)
    path = tiny(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "a"), "--quiet"]) == 1
    line = one_line(capsys.readouterr().err)
    assert "RuntimeError: Virtual memory allocation failed" in line and "--debug" in line
    assert main(["--debug", "run", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_an_unwritable_run_directory_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", str(tiny(tmp_path)), "--out", str(blocker), "--quiet"]) == 2
    assert "is not a directory" in one_line(capsys.readouterr().err)
    assert main(["run", str(tiny(tmp_path)), "--out", str(blocker / "sub"), "--quiet"]) == 2
    assert "cannot create the run directory" in one_line(capsys.readouterr().err)


def test_a_run_interrupted_before_an_upgrade_resumes_after_it(tmp_path, capsys, monkeypatch):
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
    # a real difference is still refused
    other = tiny(tmp_path, renders="[]", bands=9, file="other.yaml")
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2
