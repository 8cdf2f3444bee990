"""Every check before the compute: each figure's cases, memory and 32-bit indices, arch."""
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


# --- renders are checked first; a failing one keeps the numbers ----------------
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


# --- memory and index range are checked before the compute --------------------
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
    import taichi_shear.runs.preflight as preflight

    monkeypatch.setattr(preflight, "available_memory", lambda: 100_000)
    path = tiny(tmp_path)
    assert main(["validate", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "more than the 97.7 KiB available" in line and "needs about" in line


def test_memory_estimate_every_accepted_size_fits_32_bits():
    """What validation accepts has no array past 2**31 elements (the limit that overflowed)."""
    from taichi_shear.model.case import Case
    from taichi_shear.model.engine.band_engine import memory_estimate
    from taichi_shear.runs.preflight import INDEX_LIMIT

    case = Case(H_over_R=10, lam=1, R_over_d=2000, replicas=64)
    est = memory_estimate(case.lattice(), case.replicas, case.bands)
    assert est["max_elements"] >= INDEX_LIMIT     # refused above
    small = Case(H_over_R=1, lam=1, R_over_d=100)
    assert memory_estimate(small.lattice(), 8, 500)["max_elements"] < INDEX_LIMIT


# --- arch ------------------------------------------------------------------------------
def test_cuda_without_cuda_is_refused_before_anything_runs(tmp_path, capsys):
    from taichi_shear.model.engine.runtime import cuda_available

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


