"""Helpers shared by the tests: tiny scenarios, one-line checks, comparing run directories."""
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


def benchmark_module(name: str):
    """benchmarks/<name>.py imported as a module (the folder is not a package), with the
    folder on sys.path as when the script runs, so that it can import its siblings."""
    import importlib.util

    folder = Path(__file__).resolve().parents[1] / "benchmarks"
    if str(folder) not in sys.path:
        sys.path.append(str(folder))
    path = folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def engine_inputs(case) -> dict:
    """Everything simulate() hands the engine for a case (model/simulate.py): the lattice's
    parameters and arrays (as bytes), the strengths and the sampling knobs. Two cases with
    equal inputs run the same kernels on the same numbers."""
    lat = case.lattice()
    out = {f"lattice.{k}": v for k, v in vars(lat).items()}
    for name in ("row_factor", "row_pressure", "radial_weight", "column_position"):
        out[f"lattice.{name}"] = np.asarray(getattr(lat, name)).tobytes()
    out["lattice.moves"] = repr(lat.moves)
    out["lattice.cells"] = repr(lat.cells)
    out["strengths"] = np.asarray(case.strengths().quantile_table()).tobytes()
    for knob in ("replicas", "bands", "burn_in", "radius", "seed", "precision", "accumulate"):
        out[knob] = getattr(case, knob)
    return out


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def tiny(tmp_path, name="tiny", bands=20, renders="[cases]", file="s.yaml"):
    return write(tmp_path, TINY.format(name=name, bands=bands, renders=renders), file)


def refused(argv, capsys):
    """main(argv) exits 2 with one line on stderr: that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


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
