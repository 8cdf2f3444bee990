"""The Dask clients a run uses: a LocalCluster on this machine, or a running scheduler; and
the checks made before one starts (a refused scenario starts no cluster)."""
from __future__ import annotations

import asyncio
import contextlib
import logging
import os

__all__ = ["ClusterError", "local_client", "open_client", "client_for", "default_threads",
           "check_workers_memory", "START_S", "CONNECT_S"]

#: Seconds to wait for a LocalCluster's workers to start, and for a running scheduler (and
#: one of its workers) to answer.
START_S, CONNECT_S = 120.0, 60.0


class ClusterError(RuntimeError):
    """No cluster to run on (no scheduler answers, no worker joined, Dask not installed), or a
    case that killed every worker it ran on: one line, exit status 1."""


def _require_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ClusterError("the cluster runner needs Dask's distributed scheduler: "
                           "pip install 'taichi_shear[cluster]' (or dask[distributed])") from None


@contextlib.contextmanager
def local_client(n_workers: int):
    """A LocalCluster of `n_workers` spawned worker processes on 127.0.0.1 (one Dask thread
    each: a process runs one case at a time) and its Client; both closed on exit.

    Args:
        n_workers: worker processes.
    """
    _require_distributed()
    import dask
    from distributed import Client, LocalCluster

    # spawn, not fork: a forked Taichi runtime hangs (and one ti.init per process)
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                          "distributed.scheduler.allowed-failures": 3}):
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, memory_limit=0,
                               silence_logs=logging.ERROR, timeout=START_S)
        try:
            client = Client(cluster, timeout=START_S)
            try:
                client.wait_for_workers(n_workers, timeout=START_S)
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None):
    """The Client the command line runs on: a LocalCluster of `workers` processes, or the
    running cluster at `scheduler` (it must have at least one worker within CONNECT_S)."""
    _require_distributed()
    if workers is not None:
        with local_client(workers) as client:
            yield client
        return
    from distributed import Client

    try:
        client = Client(scheduler, timeout=CONNECT_S)
    except (OSError, TimeoutError, asyncio.TimeoutError) as err:
        raise ClusterError(f"no Dask scheduler answers at {scheduler} within {CONNECT_S:g} s "
                           f"({type(err).__name__}); start one with `dask scheduler` and "
                           "workers with `dask worker ADDRESS --nthreads 1`") from None
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_S)
        except (OSError, TimeoutError, asyncio.TimeoutError):
            raise ClusterError(f"the Dask scheduler at {scheduler} has no worker after "
                               f"{CONNECT_S:g} s; start some with `dask worker {scheduler} "
                               "--nthreads 1`") from None
        yield client
    finally:
        client.close()


@contextlib.contextmanager
def client_for(scenario, workers: int | None = None, scheduler: str | None = None,
               threads_per_worker: int | None = None):
    """What `taichi-shear run` runs on: yields (client, worker_threads), or (None, None) for
    the in-process runner (neither `workers` nor `scheduler`). The scenario is checked first
    (preflight, and with `workers` its largest case times `workers` against the memory), so a
    refused scenario starts no cluster.

    Args:
        scenario: the Scenario to run.
        workers: worker processes of a LocalCluster on this machine.
        scheduler: address of a running Dask scheduler (instead of `workers`).
        threads_per_worker: Taichi CPU threads per worker process (default: numerics.threads,
            else for `workers` this machine's cores divided among them, for `scheduler` all
            the cores of each worker's machine).
    """
    if workers is None and scheduler is None:
        yield None, None
        return
    from .preflight import check_scenario

    check_scenario(scenario)
    threads = threads_per_worker or scenario.numerics.threads
    if workers is not None:
        check_workers_memory(scenario, workers)
        threads = threads or default_threads(workers)
    with open_client(workers, scheduler) as client:
        yield client, threads


def default_threads(n_workers: int) -> int:
    """Taichi threads per worker process when N share this machine: its cores divided evenly."""
    return max(1, (os.cpu_count() or 1) // n_workers)


def check_workers_memory(scenario, n_workers: int):
    """Refuse (ScenarioError, one line) a scenario whose largest case does not fit n_workers
    times into this machine's memory (a LocalCluster runs n_workers cases at once)."""
    from .preflight import available_memory, check_memory

    if n_workers <= 1 or scenario.model == "narrow":
        return
    available = available_memory()
    if available is None:
        return
    from .scenario import ScenarioError

    try:
        check_memory(scenario, available // n_workers)
    except ScenarioError as err:
        raise ScenarioError(f"{err} (with --workers {n_workers} each worker has 1/"
                            f"{n_workers} of it; use fewer workers)") from None
