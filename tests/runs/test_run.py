"""End to end: a tiny scenario writes every output, and `render DIR` redraws it identically."""
import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.results import load_case
from conftest import interrupt_case
from helpers import assert_same_results

pytestmark = pytest.mark.usefixtures("taichi_cpu")

TINY = """\
name: tiny
model: {model}
lattice: {{R_over_d: 16, stencil: 16}}
sampling: {{replicas: 3, bands: 30, burn_in: 5, seed: 7}}
cases:
  - {{H_over_R: 0.4, g: 1, P: 0}}
  - {{H_over_R: 1.2, lam: 1}}
renders: {renders}
{extra}
"""

CASE_KEYS = {"H_over_R", "g", "P", "lam", "R_over_d", "stencil", "bands", "R_H_over_R",
             "W_H_over_R", "Omega_H0", "fraction_open", "fraction_closed", "fraction_bottom",
             "seconds"}


def _no_nan(text):
    def refuse(c):
        raise AssertionError(f"non-finite number {c} in JSON")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, taichi_cpu):
    tmp = tmp_path_factory.mktemp("run")
    path = tmp / "tiny.yaml"
    path.write_text(TINY.format(model="fluctuating", renders="[cases, animation]",
                                extra="animation: {case: 0, bands: 12}"))
    out = tmp / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    return out


def test_run_writes_every_output(tiny_run):
    out = tiny_run
    summary = _no_nan((out / "summary.json").read_text())
    assert summary["scenario"] == "tiny" and len(summary["cases"]) == 2
    free, deep = summary["cases"]
    for entry in summary["cases"]:
        assert CASE_KEYS <= set(entry)
    assert free["lam"] == "inf" and free["fraction_open"] == 1.0
    assert 0 < free["R_H_over_R"]["value"] < 1 and free["R_H_over_R"]["stderr"] >= 0
    assert deep["lam"] == 1.0 and deep["fraction_open"] == 0.0
    assert deep["R_H_over_R"] is None and deep["W_H_over_R"] is None      # no band at the top
    prov = _no_nan((out / "provenance.json").read_text())
    assert prov["seed"] == 7 and prov["arch"] == "cpu" and "taichi" in prov and "numpy" in prov
    assert "numerics" in (out / "scenario.yaml").read_text()           # resolved, defaults in
    case = load_case(out / "cases" / "000.npz")
    assert case["occurrence"].shape == case["omega"].shape
    assert case["records_kind"].shape == (3, 30)
    assert case["bands_sample"].shape[0] == 12
    assert case["meta"]["H_over_R"] == 0.4
    pngs = sorted((out / "renders").glob("*.png"))
    assert len(pngs) == 2 and (out / "renders" / "animation.gif").exists()
    for p in pngs:
        img = iio.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 300 and img.std() > 5
    assert not list(out.glob(".partial*"))


def test_render_redraws_the_same_images(tiny_run):
    before = {p.name: iio.imread(p) for p in (tiny_run / "renders").glob("*.png")}
    for p in (tiny_run / "renders").glob("*.png"):
        p.unlink()
    assert main(["render", str(tiny_run)]) == 0
    after = {p.name: iio.imread(p) for p in (tiny_run / "renders").glob("*.png")}
    assert before.keys() == after.keys()
    for name in before:
        np.testing.assert_array_equal(before[name], after[name])


def test_rerun_with_the_same_seed_is_identical(tiny_run, tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(model="fluctuating", renders="[cases, animation]",
                                extra="animation: {case: 0, bands: 12}"))
    assert main(["run", str(path), "--out", str(tmp_path / "again"), "--quiet"]) == 0
    assert_same_results(tiny_run, tmp_path / "again")        # summary.json and every case file


def test_narrow_and_deterministic_models(tmp_path):
    from taichi_shear import narrow_band

    for model in ("narrow", "deterministic"):
        path = tmp_path / f"{model}.yaml"
        path.write_text(TINY.format(model=model, renders="[cases]", extra="").replace("name: tiny", f"name: {model}"))
        out = tmp_path / model
        assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
        free, deep = _no_nan((out / "summary.json").read_text())["cases"]
        expected = narrow_band(0.4, math.inf).R_H_over_R
        tol = 1e-12 if model == "narrow" else 0.08        # R/d = 16 lattice vs continuum
        assert free["R_H_over_R"]["value"] == pytest.approx(expected, abs=tol)
        assert free["R_H_over_R"]["stderr"] == 0.0
        assert deep["fraction_open"] == 0.0


def test_render_refuses_a_directory_without_results(tmp_path, capsys):
    assert main(["render", str(tmp_path)]) == 2
    assert "no summary.json" in capsys.readouterr().err


def test_fit_command_writes_fits_and_collapse_plots(tmp_path, capsys):
    """`taichi-shear fit DIR` on a summary that follows the paper's laws exactly."""
    from taichi_shear.study.laws import logistic_f
    from taichi_shear.results import write_json

    a, b, c, beta = 2.7, -1.7, 1.5, 2 / 3
    cases = []
    for lam in (0.01, 0.1, 1.0, 10.0, math.inf):
        f = float(logistic_f(lam, a, b, c))
        H_c = 0.4 + 0.05 * math.log10(lam) if math.isfinite(lam) else 0.6
        for H in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8):
            omega = 1.0 if H <= H_c else math.exp(-((f * (H - H_c)) / 0.1) ** 2.8)
            is_open = omega > 0.5
            cases.append({
                "H_over_R": H, "g": None, "P": None, "lam": "inf" if math.isinf(lam) else lam,
                "R_over_d": 100, "stencil": 16, "bands": 100, "replicas": 8,
                "R_H_over_R": {"value": 1 - f * H ** 2.5, "stderr": 1e-3} if is_open else None,
                "W_H_over_R": {"value": 0.05 * f * H ** beta, "stderr": 1e-3} if is_open else None,
                "Omega_H0": {"value": omega, "stderr": 1e-3},
                "fraction_open": float(is_open), "fraction_closed": float(not is_open),
                "fraction_bottom": 0.0, "seconds": 0.0})
    write_json(tmp_path / "summary.json", {"scenario": "synthetic", "cases": cases})
    # the coarse grid does not resolve the axial decay: fits.json is written and the exit
    # status says that not every law could be fitted (3, not 0)
    assert main(["fit", str(tmp_path), "--json"]) == 3
    fits = _no_nan((tmp_path / "fits.json").read_text())
    captured = capsys.readouterr()
    assert json.loads(captured.out) == fits
    assert "1 of 3 laws could not be fitted (axial" in captured.err
    assert "error" in fits["axial"]
    pos = fits["position"]["params"]
    assert pos["a"] == pytest.approx(a, abs=1e-3) and pos["c"] == pytest.approx(c, abs=1e-3)
    assert fits["width"]["params"]["beta"] == pytest.approx(beta, abs=1e-3)
    assert (tmp_path / "renders" / "fig4c_collapse.png").exists()


def test_fit_command_refuses_a_directory_without_results(tmp_path, capsys):
    assert main(["fit", str(tmp_path)]) == 2
    assert "no summary.json" in capsys.readouterr().err


def test_interrupted_run_keeps_finished_cases_and_writes_no_results(tmp_path, monkeypatch, capsys):
    """Nothing half-written in DIR; the finished case is kept in DIR/.partial for a resume
    (tests/runs/test_resume.py checks the resume itself)."""
    interrupt_case(monkeypatch, 2)
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(model="fluctuating", renders="[cases]", extra=""))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "resume" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == [".partial"]
    assert (out / ".partial" / "entries" / "000.json").exists()


def test_figures_drawn_while_the_run_computes_are_those_render_draws(tmp_path, monkeypatch):
    """A run draws each case's panel and the animation in its DrawingPool as soon as the case
    is kept, the rest at the end: the files are those `render` draws from the finished run
    in this process, one after the other, byte for byte (the GIF too)."""
    from taichi_shear.renders import jobs, render_run

    submitted = []
    real_submit = jobs.DrawingPool.submit

    def submit(self, job, out_dir):
        submitted.append(job.key)
        return real_submit(self, job, out_dir)

    monkeypatch.setattr(jobs.DrawingPool, "submit", submit)
    monkeypatch.setattr(jobs, "default_workers", lambda: 2)      # a pool on any machine
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(model="fluctuating", renders="[cases, animation]",
                                extra="animation: {case: 0, bands: 12}"))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    # drawn early: both panels and the animation's two parts, each once
    assert sorted(k[:2] for k in submitted) == [("animation", "000"), ("animation", "000"),
                                                ("cases", "000"), ("cases", "001")]
    redrawn = render_run(out, out_dir=tmp_path / "redrawn", workers=1)
    assert sorted(p.name for p in redrawn) == ["animation.gif", "case_000.png", "case_001.png"]
    for p in redrawn:
        assert (out / "renders" / p.name).read_bytes() == p.read_bytes(), p.name


def _descendants(pid: int) -> list:
    """Every live process below pid (children, theirs, ...)."""
    from pathlib import Path

    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    below, grew = {pid}, True
    while grew:
        more = {p for p, pp in parent.items() if pp in below} - below
        below |= more
        grew = bool(more)
    return sorted(below - {pid})


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux")
                    or len(__import__("os").sched_getaffinity(0)) < 2,
                    reason="drawing workers: Linux with two cores or more")
def test_a_killed_run_leaves_no_drawing_process(tmp_path):
    """SIGKILL of a run whose figures are being drawn: its drawing workers end with it (each
    watches a pipe only the run writes to), the fork server they come from with them, and
    no process of it is left running."""
    import os
    import signal
    import subprocess
    import sys
    import time

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(model="fluctuating", renders="[cases, animation]",
                                extra="animation: {case: 0, bands: 12}")
                    .replace("bands: 30", "bands: 3000"))
    proc = subprocess.Popen([sys.executable, "-m", "taichi_shear", "run", str(path), "--out",
                             str(tmp_path / "out"), "--quiet"], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        # the fork server and its two workers (and multiprocessing's resource tracker)
        while len(_descendants(proc.pid)) < 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = _descendants(proc.pid)
        assert len(workers) >= 4, f"the run started no drawing workers ({workers})"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 10
    alive = workers
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [w for w in alive if os.path.exists(f"/proc/{w}")
                 and open(f"/proc/{w}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"]
    assert alive == [], f"drawing workers {alive} outlived the run"
