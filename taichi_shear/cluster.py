"""The cases of a scenario on a Dask cluster: the client keeps the run directory, workers compute.

    taichi-shear run SCENARIO --workers N [--threads-per-worker T]   # LocalCluster, N processes
    taichi-shear run SCENARIO --scheduler tcp://HOST:PORT            # a running cluster
    run_scenario(scenario, out_dir, client=client)                   # a notebook's own Client

A case is plain data and its random numbers are a counter hash of (seed, replica, step, node),
so it gives the same numbers on any worker: the arrays and summary entries are those of the
serial run, number for number. The division of labour:

* a worker runs one case at a time (`compute_on_worker`, i.e. compute.compute_case: engine ->
  observables -> the arrays of cases/NNN.npz and the summary entry) and sends them back; it
  never touches the run directory, so workers need no shared filesystem. Taichi lives in the worker *process* (one
  `ti.init` each, spawned, never forked) and is not thread-safe, so a process runs its cases
  one after another whatever its Dask thread count;
* the client (the process that owns the run directory, rundir.RunDir) writes each case as
  it arrives, atomically, exactly as the serial runner does, so a killed client resumes with
  every finished case kept and only the others are submitted again. A case that was running
  when the client died starts over (workers keep no checkpoints: the same numbers, later);
* a worker that dies has its case rescheduled on another worker by Dask (up to
  `distributed.scheduler.allowed-failures` times, default 3; then the case fails in one
  line). The client takes the first result of each case and only that one, so a case is never
  lost nor written twice;
* one progress bar over all cases: workers report bands done as Dask events (a topic per
  run); provenance.json records per case the worker address, host, process and times.

Cases are submitted largest first (Dask priority = the case's estimated work), which shortens
the tail of a sweep on many workers; the order does not change any number.
"""
from __future__ import annotations

import asyncio
import contextlib
import datetime
import logging
import os
import queue
import socket
import sys
import threading
import time
import uuid

from . import __version__

__all__ = ["compute_on_worker", "run_cases", "client_for", "local_client", "open_client",
           "simulate_many", "case_work", "default_threads", "check_workers_memory",
           "ClusterError", "WORKER_POLL_S"]

#: Seconds between two looks of the client at its futures, events and Ctrl-C.
WORKER_POLL_S = 0.25
#: Seconds to wait for a LocalCluster's workers to start, and for a running scheduler (and
#: one of its workers) to answer.
START_S, CONNECT_S = 120.0, 60.0
#: Seconds between two progress events of a running case (a bar, not a log).
PROGRESS_EVERY_S = 0.5

# Taichi is not thread-safe: whatever a worker's Dask thread count, its process runs one case
# at a time.
_TAICHI = threading.Lock()


class ClusterError(RuntimeError):
    """No cluster to run on (no scheduler answers, no worker joined, Dask not installed), or a
    case that killed every worker it ran on: one line, exit status 1."""


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def _where() -> dict:
    """Which worker runs this (address, host, process), or this process outside Dask."""
    try:
        from distributed import get_worker

        worker = get_worker()
        address = worker.address
    except (ImportError, ValueError):
        worker, address = None, None
    return {"worker": address, "host": socket.gethostname(), "pid": os.getpid()}, worker


def case_work(case, model: str) -> float:
    """A case's estimated work (bands x lattice nodes x stencil), to run the large ones first."""
    if model == "narrow":
        return 1.0
    lat = case.lattice()
    return float(case.replicas * (case.bands + case.burn_in)) * lat.n_r * lat.n_h * case.stencil


def compute_on_worker(k: int, case, model: str, keep: int = 0, threads: int | None = None,
                      topic: str | None = None, version: str = __version__) -> dict:
    """`compute.compute_case` where this is called (a Dask worker), with progress events and
    where and when it ran.

    Args:
        k, case, model, keep: as compute_case.
        threads: Taichi CPU threads of this process, if Taichi is not started here yet.
        topic: Dask event topic for progress ({"case": k, "steps": bands per replica}).
        version: the client's taichi_shear version; another version here is refused (it
            could give other numbers).
    Returns:
        compute_case's {"arrays", "record"} plus "case": k, the timing with worker, host,
        pid, started, finished and wall_seconds added.
    """
    if version != __version__:
        raise RuntimeError(f"this worker runs taichi_shear {__version__}, the client "
                           f"{version}; install the same version on every worker")
    from .compute import compute_case
    from .runtime import active_arch

    where, worker = _where()
    started, t0 = _now(), time.perf_counter()
    last = [0.0]

    def progress(steps):
        now = time.monotonic()
        if worker is not None and topic and (now - last[0] >= PROGRESS_EVERY_S):
            last[0] = now
            worker.log_event(topic, {"case": k, "steps": int(steps)})

    with _TAICHI:
        waited = time.perf_counter() - t0
        out = compute_case(k, case, model, keep, progress,
                           threads if active_arch() is None else None)
    out["record"]["timing"].update(where, started=started, finished=_now(),
                                   wall_seconds=time.perf_counter() - t0 - waited)
    return dict(out, case=k)


def _killed_worker():
    try:
        from distributed import KilledWorker
    except ImportError:
        from distributed.scheduler import KilledWorker
    return KilledWorker


def run_cases(client, scenario, rundir, bar=None, stop=None, threads: int | None = None) -> list:
    """Compute the cases of `scenario` not yet done in `rundir` on the cluster of `client`,
    writing each into the run directory as it arrives (run.py calls this; the rest of a run,
    the summary, provenance, renders and the final move, is the serial runner's).

    Args:
        client: a distributed.Client.
        scenario: the Scenario; rundir: its open rundir.RunDir.
        bar: a tqdm bar in bands (the serial runner's), or None.
        stop: {"requested": bool}, set by Ctrl-C / SIGTERM: the running cases are cancelled
            and KeyboardInterrupt is raised (the finished ones are kept).
        threads: Taichi CPU threads of each worker process (None: numerics.threads, else all
            the cores of the worker's machine).
    Returns:
        the indices of the cases computed, in the order they finished.
    Raises:
        KeyboardInterrupt: a stop was requested.
        ClusterError: a case killed every worker it ran on (allowed-failures + 1 of them).
        Exception: a case raised it on its worker (re-raised here).
    """
    from distributed import wait

    from .compute import keep_bands, target_message, weight

    model = scenario.model
    cases = scenario.cases()
    anim = scenario.animation
    threads = threads if threads is not None else scenario.numerics.threads
    stop = stop if stop is not None else {"requested": False}
    todo = [k for k in range(len(cases)) if not rundir.done(k)]
    if not todo:
        return []
    token = uuid.uuid4().hex[:10]
    topic = f"taichi-shear-progress-{token}"
    events = queue.SimpleQueue()
    client.subscribe_topic(topic, lambda event: events.put(event[1]))

    shown = {k: 0 for k in todo}        # bands shown on the bar per case (all replicas)

    def show(k, bands):
        if bar is not None and bands > shown[k]:
            bar.update(bands - shown[k])
            shown[k] = bands

    futures = {}
    for k in todo:
        case = cases[k]
        fut = client.submit(compute_on_worker, k, case, model, keep_bands(anim, k), threads,
                            topic, __version__,
                            key=f"taichi-shear-{scenario.name}-{k:03d}-{token}", pure=False,
                            priority=int(min(case_work(case, model), 2 ** 62) // 1000))
        futures[fut] = k
    computed, said = [], [""]
    pending = set(futures)
    KilledWorker = _killed_worker()
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=WORKER_POLL_S, return_when="FIRST_COMPLETED")
            except (TimeoutError, asyncio.TimeoutError):
                done = set()
            while True:
                try:
                    msg = events.get_nowait()
                except queue.Empty:
                    break
                k = msg.get("case") if isinstance(msg, dict) else None
                if k in shown and not rundir.done(k):
                    show(k, cases[k].replicas * int(msg.get("steps", 0)))
            failed = None
            for fut in sorted(done, key=futures.get):
                k = futures.pop(fut)
                try:
                    out = fut.result()
                except KilledWorker as err:
                    failed = failed or ClusterError(
                        f"case {k} [{cases[k].label()}] was running on each of the workers "
                        f"that died ({err}); out of memory?")
                    continue
                except Exception as err:         # the case's own error, raised on its worker
                    failed = failed or err
                    continue
                fut.release()
                if rundir.done(k) or out["case"] != k:   # never twice, never another's
                    continue
                rundir.keep_case(k, out["arrays"], out["record"])
                computed.append(k)
                show(k, weight(cases[k], model))
                message = target_message(k, cases[k], out["record"]["entry"])
                if bar is not None and message:
                    bar.write(message, file=sys.stderr)
            if failed is not None:      # the cases that finished with it are written first
                raise failed
            text = f"{len(cases) - len(todo) + len(computed)}/{len(cases)} cases done on the cluster"
            if bar is not None and text != said[0]:
                bar.set_postfix_str(text)
                said[0] = text
            if stop["requested"]:
                raise KeyboardInterrupt
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        with contextlib.suppress(Exception):
            client.unsubscribe_topic(topic)
    return computed


# --- clients ---------------------------------------------------------------------------------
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


# --- studies that are not scenarios ----------------------------------------------------------
def simulate_many(cases, client=None, threads: int | None = None, show_progress: bool = False):
    """`simulate` each case, on the cluster of `client` if one is given, in parallel; returns
    the Results in the order of `cases` (the same numbers as one after another here).

    For sweeps that are not scenarios (a study choosing its next configurations from the
    last ones): nothing is written, so nothing is resumed.
    """
    cases = list(cases)
    if client is None:
        from .simulate import simulate

        return [simulate(c, threads=threads) for c in cases]
    futures = [client.submit(_simulate_on_worker, c, threads, __version__, pure=False,
                             priority=int(min(case_work(c, "fluctuating"), 2 ** 62) // 1000))
               for c in cases]
    try:
        if show_progress:
            from distributed import progress

            progress(futures)
        return client.gather(futures)
    finally:
        client.cancel(futures)


def _simulate_on_worker(case, threads, version):
    if version != __version__:
        raise RuntimeError(f"this worker runs taichi_shear {__version__}, the client {version}")
    from .runtime import active_arch
    from .simulate import simulate

    with _TAICHI:
        result = simulate(case, threads=threads if active_arch() is None else None)
    return result
