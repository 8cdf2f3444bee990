"""The cluster runner's checks that need no running cluster: a worker of another version
refuses every task in one line, a case computed through the worker's function outside Dask
gives the serial entry and says where it ran, the memory check for --workers, the default
thread count, and a scheduler that does not answer (one line, exit 1, nothing written). The
narrow model only: no Taichi kernel runs."""
import os

import pytest

from taichi_shear import __version__
from taichi_shear.cli import main
from taichi_shear.runs import clients, cluster
from taichi_shear.runs.compute import compute_case
from taichi_shear.runs.scenario import load_scenario
from helpers import one_line, tiny, write

NARROW = """\
name: narrowcluster
model: narrow
cases:
  - {H_over_R: 0.4, lam: inf}
  - {H_over_R: 0.6, lam: 1}
renders: []
"""


@pytest.mark.parametrize("call", [
    lambda: cluster.compute_on_worker(0, None, "narrow", version="0.0.0"),
    lambda: cluster.transition_on_worker(None, 1.0, None, {}, None, "0.0.0"),
    lambda: cluster._simulate_on_worker(None, None, "0.0.0"),
])
def test_a_worker_of_another_version_refuses_the_task(call):
    with pytest.raises(RuntimeError, match=rf"^this worker runs taichi_shear {__version__}, "
                                           r"the client 0\.0\.0"):
        call()


def test_the_workers_function_outside_dask_gives_the_serial_entry_and_where_it_ran(tmp_path):
    sc = load_scenario(write(tmp_path, NARROW))
    case = sc.cases()[1]
    out = cluster.compute_on_worker(1, case, "narrow")
    serial = compute_case(1, case, "narrow")
    assert out["case"] == 1 and out["arrays"] is None
    entry, expected = dict(out["record"]["entry"]), dict(serial["record"]["entry"])
    entry.pop("seconds"), expected.pop("seconds")
    assert entry == expected
    timing = out["record"]["timing"]
    assert timing["worker"] is None and timing["pid"] == os.getpid()
    assert timing["started"] <= timing["finished"] and timing["wall_seconds"] >= 0


def test_case_work_orders_the_largest_lattice_first(tmp_path):
    sc = load_scenario(tiny(tmp_path))
    small, big = sc.cases()                     # H/R 0.4 and 1.2 on the same lattice
    assert cluster.case_work(small, "narrow") == cluster.case_work(big, "narrow") == 1.0
    lat = big.lattice()
    assert cluster.case_work(big, "fluctuating") == (
        big.replicas * (big.bands + big.burn_in) * lat.n_r * lat.n_h * big.stencil)
    assert cluster.case_work(big, "fluctuating") > cluster.case_work(small, "fluctuating")


def test_default_threads_share_the_cores_and_never_go_below_one(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert [clients.default_threads(n) for n in (1, 3, 8, 20)] == [8, 2, 1, 1]
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert clients.default_threads(2) == 1


def test_the_workers_memory_check_is_skipped_where_it_cannot_apply(tmp_path, monkeypatch):
    import taichi_shear.runs.preflight as preflight

    lattice = load_scenario(tiny(tmp_path))
    calls = []
    monkeypatch.setattr(preflight, "available_memory", lambda: calls.append(1) or None)
    clients.check_workers_memory(lattice, 1)                  # one worker: the preflight's
    clients.check_workers_memory(load_scenario(write(tmp_path, NARROW, "n.yaml")), 4)
    assert calls == []                                        # neither asks for the memory
    clients.check_workers_memory(lattice, 4)                  # memory unknown: no refusal
    assert calls == [1]


def test_a_scheduler_that_does_not_answer_is_one_line_and_nothing_is_written(
        tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(clients, "CONNECT_S", 1.0)
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path, NARROW)), "--out", str(out), "--quiet",
                 "--scheduler", "tcp://127.0.0.1:1"]) == 1
    line = one_line(capsys.readouterr().err)
    assert line.startswith("taichi-shear: no Dask scheduler answers at tcp://127.0.0.1:1 "
                           "within 1 s (")
    assert line.endswith("); start one with `dask scheduler` and workers with "
                         "`dask worker ADDRESS --nthreads 1`")
    assert not out.exists()


def test_a_scheduler_without_workers_is_one_line(monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(clients, "CONNECT_S", 1.0)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as lc:
        address = lc.scheduler_address
        with pytest.raises(clients.ClusterError) as err:
            with clients.open_client(scheduler=address):
                pass
    assert str(err.value) == (f"the Dask scheduler at {address} has no worker after 1 s; start "
                              f"some with `dask worker {address} --nthreads 1`")
