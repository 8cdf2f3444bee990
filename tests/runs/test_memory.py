"""Memory: the preflight rule (a case must fit twice, N times with --workers N) at 1.9x and
2.1x of its estimate, the estimate against what the engine allocates, and running out of
memory in the engine or while writing (exit 1, one line, the rerun identical)."""
import numpy as np
import pytest

from taichi_shear.cli import main

from helpers import assert_same_results, one_line, tiny

pytestmark = pytest.mark.usefixtures("taichi_cpu")

OUT_OF_MEMORY = "taichi-shear: out of memory (lower lattice.R_over_d or sampling.replicas"


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("uninterrupted")
    assert main(["run", str(tiny(tmp)), "--out", str(tmp / "out"), "--quiet"]) == 0
    return tmp / "out"


def _largest_bytes(path):
    from taichi_shear.runs.preflight import check_scenario
    from taichi_shear.runs.scenario import load_scenario

    return check_scenario(load_scenario(path), available=None)["largest_case"]["bytes"]


@pytest.mark.parametrize("factor, fits", [(1.9, False), (2.1, True)])
def test_a_case_must_fit_twice(tmp_path, capsys, monkeypatch, factor, fits):
    """The engine's arrays plus one host copy (a checkpoint's get_state, or the export)."""
    import taichi_shear.runs.preflight as preflight

    path = tiny(tmp_path)
    need = _largest_bytes(path)
    monkeypatch.setattr(preflight, "available_memory", lambda: int(factor * need))
    if fits:
        assert main(["validate", str(path)]) == 0
        return
    assert main(["validate", str(path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"{path}:") and "needs about" in line and "2 x" in line, line
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    assert "needs about" in one_line(capsys.readouterr().err) and not out.exists()


@pytest.mark.parametrize("factor, fits", [(1.9, False), (2.1, True)])
def test_with_n_workers_a_case_must_fit_n_times(tmp_path, capsys, monkeypatch, factor, fits):
    """A LocalCluster of N workers runs N cases at once: each has 1/N of the memory."""
    import taichi_shear.runs.preflight as preflight
    from taichi_shear.runs.clients import check_workers_memory
    from taichi_shear.runs.scenario import ScenarioError, load_scenario

    path = tiny(tmp_path)
    need = _largest_bytes(path)
    monkeypatch.setattr(preflight, "available_memory", lambda: int(factor * 3 * need))
    sc = load_scenario(path)
    check_workers_memory(sc, 1)                     # one worker: the serial rule, which fits
    if fits:
        check_workers_memory(sc, 3)
        return
    with pytest.raises(ScenarioError, match=r"with --workers 3 each worker has 1/3 of it"):
        check_workers_memory(sc, 3)
    # through the command line: refused before any cluster starts, nothing written
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--workers", "3"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "needs about" in line and "use fewer workers" in line and not out.exists()


@pytest.mark.parametrize("kw", [
    dict(H_over_R=0.5, lam=1.0, R_over_d=40, replicas=8, bands=500),
    dict(H_over_R=0.3, lam=1.0, R_over_d=100, replicas=4, bands=100, accumulate=("omega",)),
    dict(H_over_R=1.0, lam=1.0, R_over_d=20, replicas=2, bands=20, precision="f32")])
def test_memory_estimate_is_what_the_engine_allocates(kw):
    """The estimate counts every per-replica array the engine allocates; what it leaves out
    is the fixed tables (strength quantiles, move cells: under 64 KiB). Measured: the arrays
    are 1.034x and 1.025x the estimate for the first two cases, 1.18x for the last (126 kB)."""
    import taichi as ti

    from taichi_shear import Case
    from taichi_shear.model.engine.band_engine import BandEngine, memory_estimate

    c = Case(**kw)
    want = dict(want_occurrence="occurrence" in c.accumulate, want_omega="omega" in c.accumulate)
    est = memory_estimate(c.lattice(), c.replicas, c.bands, c.precision, **want)
    eng = BandEngine(c.lattice(), c.strengths(), c.replicas, c.bands, c.burn_in, c.radius,
                     c.seed, c.precision, **want)
    arrays = {k: v for k, v in vars(eng).items() if isinstance(v, ti.lang._ndarray.Ndarray)}
    allocated = sum(v.to_numpy().nbytes for v in arrays.values())
    assert 0 <= allocated - est["bytes"] < 64 * 1024, (allocated, est)
    if est["bytes"] > 1_000_000:
        assert allocated <= 1.10 * est["bytes"], (allocated, est)
    assert est["max_elements"] == max(int(np.prod(v.shape)) for v in arrays.values())


def test_out_of_memory_in_the_engine_is_one_line_and_the_rerun_is_identical(
        tmp_path, capsys, monkeypatch, uninterrupted):
    from taichi_shear.model.engine import band_engine

    real = band_engine.BandEngine.__init__

    def init(self, lattice, *a, **kw):
        if lattice.H_over_R == 1.2:                      # the second case
            raise MemoryError
        real(self, lattice, *a, **kw)
    monkeypatch.setattr(band_engine.BandEngine, "__init__", init)
    path = tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    assert one_line(capsys.readouterr().err).startswith(OUT_OF_MEMORY)
    assert not (out / "summary.json").exists() and (out / ".partial" / "cases" / "000.npz").exists()
    monkeypatch.undo()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(uninterrupted, out)


def test_out_of_memory_while_writing_is_one_line_and_the_rerun_is_identical(
        tmp_path, capsys, monkeypatch, uninterrupted):
    import taichi_shear.results as results

    real = results.atomic_write

    def atomic_write(path, write):
        if path.name == "001.npz":
            raise MemoryError                             # np.savez_compressed's buffers
        return real(path, write)
    monkeypatch.setattr(results, "atomic_write", atomic_write)
    path = tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    assert one_line(capsys.readouterr().err).startswith(OUT_OF_MEMORY)
    stage = out / ".partial"
    assert not (out / "summary.json").exists() and not (stage / "cases" / "001.npz").exists()
    monkeypatch.undo()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert_same_results(uninterrupted, out)
