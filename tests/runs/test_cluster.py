"""The cases of a scenario on a Dask cluster: the numbers are the serial run's.

A LocalCluster of two spawned workers (`taichi-shear run --workers 2`), a scheduler and two
workers started here as separate processes on 127.0.0.1 (`--scheduler ADDRESS`, and
run_scenario(client=...)), a worker killed in the middle of a case, and a client killed in the
middle of a run: each run directory equals the serial one, summary values (less timings) and
every array of cases/NNN.npz. Every wait is bounded, every process is torn down.
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from taichi_shear.cli import main                       # noqa: E402
from taichi_shear.runs.runner import run_scenario               # noqa: E402
from taichi_shear.runs.scenario import load_scenario         # noqa: E402

pytestmark = pytest.mark.usefixtures("taichi_cpu")

# Case 0 is the largest (submitted first, a few seconds on one thread: long enough to kill its
# worker in the middle); case 1 keeps animation bands; the free surface, a lid, a closed zone.
SCENARIO = """\
name: clustered
lattice: {R_over_d: 20, stencil: 16}
sampling: {replicas: 2, bands: 10000, burn_in: 20, seed: 11}
cases:
  - {H_over_R: 1.6, lam: 1}
  - {H_over_R: 0.3, g: 1, P: 0}
  - {H_over_R: 0.5, lam: 3}
  - {H_over_R: 0.8, lam: 0.3}
renders: []
animation: {case: 1, bands: 8}
"""
N_CASES = 4
WAIT_S = 90          # the longest any single wait here may take
ENV = dict(os.environ, TI_SKIP_VERSION_CHECK="ON",
           DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD="spawn")


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "clustered.yaml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def serial(scenario_file, tmp_path_factory, taichi_cpu):
    out = tmp_path_factory.mktemp("serial") / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--quiet"]) == 0
    return out


def _values(run_dir):
    """summary.json without the timings (the only values that may differ)."""
    summary = json.loads((run_dir / "summary.json").read_text())
    for entry in summary["cases"]:
        entry.pop("seconds")
    return summary


def assert_same_results(run_dir, serial_dir):
    assert _values(run_dir) == _values(serial_dir)
    names = sorted(p.name for p in (serial_dir / "cases").glob("*.npz"))
    assert names == sorted(p.name for p in (run_dir / "cases").glob("*.npz"))
    assert len(names) == N_CASES
    for name in names:
        with np.load(serial_dir / "cases" / name) as a, np.load(run_dir / "cases" / name) as b:
            assert sorted(a.files) == sorted(b.files)
            for key in a.files:
                assert a[key].dtype == b[key].dtype, (name, key)
                assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), (name, key)
    assert not list(run_dir.glob(".partial*"))


def timings(run_dir):
    return json.loads((run_dir / "provenance.json").read_text())["timings"]


def _stop(proc):
    """End a process started here and its children (its own process group)."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 15)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _dask(*args, log):
    exe = Path(sys.executable).with_name("dask")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]
    return subprocess.Popen(cmd + list(args), env=ENV, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """`dask scheduler` and two `dask worker --nthreads 1` processes on 127.0.0.1."""
    tmp = tmp_path_factory.mktemp("dask")
    info = tmp / "scheduler.json"
    procs = []
    try:
        procs.append(_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                           "--scheduler-file", str(info), log=open(tmp / "scheduler.log", "w")))
        deadline = time.monotonic() + WAIT_S
        while not info.exists() or not info.read_text().strip():
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            procs.append(_dask("worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                               "--no-dashboard", "--memory-limit", "0", "--death-timeout", "60",
                               log=open(tmp / f"worker{i}.log", "w")))
        from distributed import Client

        with Client(address, timeout=WAIT_S) as client:
            client.wait_for_workers(2, timeout=WAIT_S)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_local_cluster_of_two_workers_gives_the_serial_results(scenario_file, serial, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--quiet", "--workers", "2",
                 "--threads-per-worker", "1"]) == 0
    assert_same_results(out, serial)
    ran = timings(out)
    assert [t["case"] for t in ran] == list(range(N_CASES))
    assert all(t["worker"].startswith("tcp://127.0.0.1:") and t["host"] and t["pid"] != os.getpid()
               and t["wall_seconds"] > 0 and t["started"] <= t["finished"] for t in ran)
    assert len({t["pid"] for t in ran}) == 2              # both workers took cases


def test_a_running_scheduler_and_two_worker_processes_give_the_serial_results(
        scenario_file, serial, scheduler, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--quiet", "--scheduler",
                 scheduler, "--threads-per-worker", "1"]) == 0
    assert_same_results(out, serial)
    assert all(t["worker"].startswith("tcp://127.0.0.1:") for t in timings(out))


def test_a_worker_killed_in_the_middle_of_a_case_neither_loses_nor_duplicates_it(
        scenario_file, serial, scheduler, tmp_path):
    from distributed import Client

    out = tmp_path / "run"
    sc = load_scenario(scenario_file)
    with Client(scheduler, timeout=WAIT_S) as client:
        client.wait_for_workers(2, timeout=WAIT_S)
        pids = client.run(os.getpid)                      # worker address -> process id
        outcome = {}

        def run():
            try:
                outcome["report"] = run_scenario(sc, out, show_progress=False, client=client,
                                                 worker_threads=1)
            except BaseException as err:                  # re-raised below
                outcome["error"] = err

        runner = threading.Thread(target=run, daemon=True)
        runner.start()
        deadline = time.monotonic() + WAIT_S
        victim = None
        while victim is None:                             # the worker running case 0
            assert time.monotonic() < deadline and runner.is_alive(), outcome
            for address, keys in client.processing().items():
                if any("-000-" in str(key) for key in keys):
                    victim = address
            time.sleep(0.05)
        time.sleep(0.3)                                   # well inside the case (1-2 s long)
        assert not (out / ".partial" / "entries" / "000.json").exists()
        os.kill(pids[victim], signal.SIGKILL)             # its nanny starts a new process
        runner.join(WAIT_S)
        assert not runner.is_alive(), "the run did not finish after the kill"
    if "error" in outcome:
        raise outcome["error"]
    report = outcome["report"]
    assert report.status == "new" and sorted(report.computed) == list(range(N_CASES))
    assert_same_results(out, serial)
    ran = timings(out)
    assert [t["case"] for t in ran] == list(range(N_CASES))   # each case once
    assert ran[0]["pid"] != pids[victim]                      # case 0 was run again elsewhere


def test_a_client_killed_in_the_middle_resumes_with_the_finished_cases_kept(
        scenario_file, serial, scheduler, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "taichi_shear", "run", str(scenario_file), "--out", str(out),
           "--quiet", "--scheduler", scheduler, "--threads-per-worker", "1"]
    client = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              start_new_session=True)
    entries = out / ".partial" / "entries"
    try:
        deadline = time.monotonic() + WAIT_S
        while not (entries.exists() and list(entries.glob("*.json"))):
            assert client.poll() is None, client.communicate()
            assert time.monotonic() < deadline, "no case finished"
            time.sleep(0.02)
        os.killpg(client.pid, signal.SIGKILL)
        client.wait(timeout=WAIT_S)
    finally:
        _stop(client)
    kept = sorted(int(p.stem) for p in entries.glob("*.json"))
    assert 1 <= len(kept) < N_CASES
    sc = load_scenario(scenario_file)
    from distributed import Client

    with Client(scheduler, timeout=WAIT_S) as dask_client:
        report = run_scenario(sc, out, show_progress=False, client=dask_client,
                              worker_threads=1)
    assert report.status == "resumed" and report.kept == kept
    assert sorted(report.computed) == sorted(set(range(N_CASES)) - set(kept))
    assert_same_results(out, serial)


def test_cluster_options_are_checked_before_any_work(scenario_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--threads-per-worker", "2"]) == 2
    assert "--threads-per-worker needs --workers or --scheduler" in capsys.readouterr().err
    assert main(["run", str(scenario_file), "--out", str(out), "--workers", "2",
                 "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert main(["run", str(scenario_file), "--out", str(out), "--workers", "0"]) == 2
    assert "--workers must be an integer >= 1" in capsys.readouterr().err
    assert not out.exists()


def test_simulate_many_on_a_cluster_equals_simulate_here(scheduler):
    from distributed import Client

    from taichi_shear import Case, simulate
    from taichi_shear.runs.cluster import simulate_many

    cases = [Case(H_over_R=h, lam=lam, R_over_d=16, stencil=16, replicas=2, bands=40, burn_in=5,
                  seed=3) for h, lam in ((0.4, 1.0), (0.7, float("inf")))]
    with Client(scheduler, timeout=WAIT_S) as client:
        remote = simulate_many(cases, client=client, threads=1)
    for here, there in zip((simulate(c) for c in cases), remote):
        assert there.case == here.case
        for key in ("records_kind", "records_end", "records_cost", "omega_halves", "occurrence"):
            assert np.array_equal(getattr(here, key), getattr(there, key)), key
        assert there.summary() | {"seconds": 0} == here.summary() | {"seconds": 0}


# --- the transitions: one task per lam -------------------------------------------------------
TRANSITIONS = """\
name: trans
lattice: {R_over_d: 16, stencil: 16}
sampling: {replicas: 2, bands: 60, burn_in: 10, seed: 5}
grid: {H_over_R: [0.5], lam: [1, inf]}
renders: []
transitions: {lam: [1, inf], min_open_bands: 5, floor: 0.02, max_bands: 400}
"""


def _no_seconds(obj):
    """A result without its timings (the only values that may differ between machines)."""
    if isinstance(obj, dict):
        return {k: _no_seconds(v) for k, v in obj.items() if k != "seconds"}
    if isinstance(obj, list):
        return [_no_seconds(v) for v in obj]
    return obj


def test_transitions_run_one_task_per_lam_on_the_workers_and_equal_the_serial_ones(
        scheduler, tmp_path, monkeypatch):
    path = tmp_path / "trans.yaml"
    path.write_text(TRANSITIONS)
    assert main(["run", str(path), "--out", str(tmp_path / "serial"), "--quiet"]) == 0
    import taichi_shear.study.transition as transition

    def not_here(*a, **k):
        raise AssertionError("a transition was refined in the client process")

    monkeypatch.setattr(transition, "find_transition", not_here)   # workers are other processes
    out = tmp_path / "cluster"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--scheduler", scheduler,
                 "--threads-per-worker", "1"]) == 0
    ours, theirs = (json.loads((d / "summary.json").read_text())["transitions"]
                    for d in (tmp_path / "serial", out))
    assert [t["lam"] for t in theirs["lams"]] == [t["lam"] for t in ours["lams"]]
    assert _no_seconds(theirs) == _no_seconds(ours)
    assert theirs["cost"]["cases"] > 2
