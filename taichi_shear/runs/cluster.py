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
import os
import queue
import socket
import sys
import threading
import time
import uuid

from .. import __version__
from .clients import ClusterError

__all__ = ["compute_on_worker", "run_cases", "transition_on_worker", "transitions_on_cluster",
           "simulate_many", "case_work", "WORKER_POLL_S"]

#: Seconds between two looks of the client at its futures, events and Ctrl-C.
WORKER_POLL_S = 0.25
#: Seconds between two progress events of a running case (a bar, not a log).
PROGRESS_EVERY_S = 0.5

# Taichi is not thread-safe: whatever a worker's Dask thread count, its process runs one case
# at a time.
_TAICHI = threading.Lock()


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
    from ..model.engine.runtime import active_arch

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
    writing each into the run directory as it arrives (runner.py calls this; the rest of a run,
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
    todo = [k for k in range(len(scenario.cases())) if not rundir.done(k)]
    if not todo:
        return []
    run = _ClusterRun(client, scenario, rundir, bar,
                      threads if threads is not None else scenario.numerics.threads)
    stop = stop if stop is not None else {"requested": False}
    try:
        run.submit(todo)
        while run.pending:
            done = run.wait()
            run.show_events()
            run.keep(done)
            run.say_done(len(todo))
            if stop["requested"]:
                raise KeyboardInterrupt
    finally:
        run.close()
    return run.computed


class _ClusterRun:
    """One run_cases call: its futures, its progress events, what it kept."""

    def __init__(self, client, scenario, rundir, bar, threads):
        self.client, self.scenario, self.rundir, self.bar = client, scenario, rundir, bar
        self.threads = threads
        self.cases = scenario.cases()
        self.token = uuid.uuid4().hex[:10]
        self.topic = f"taichi-shear-progress-{self.token}"
        self.events = queue.SimpleQueue()
        client.subscribe_topic(self.topic, lambda event: self.events.put(event[1]))
        self.futures, self.pending, self.computed = {}, set(), []
        self.shown = {}                 # bands shown on the bar per case (all replicas)
        self.said = ""

    def submit(self, todo):
        """Every case not done, largest first (Dask priority = its estimated work)."""
        from .compute import keep_bands

        model = self.scenario.model
        for k in todo:
            case = self.cases[k]
            fut = self.client.submit(
                compute_on_worker, k, case, model, keep_bands(self.scenario.animation, k),
                self.threads, self.topic, __version__,
                key=f"taichi-shear-{self.scenario.name}-{k:03d}-{self.token}", pure=False,
                priority=int(min(case_work(case, model), 2 ** 62) // 1000))
            self.futures[fut] = k
            self.shown[k] = 0
        self.pending = set(self.futures)

    def wait(self) -> set:
        from distributed import wait

        try:
            done, self.pending = wait(self.pending, timeout=WORKER_POLL_S,
                                      return_when="FIRST_COMPLETED")
        except (TimeoutError, asyncio.TimeoutError):
            done = set()
        return done

    def _show(self, k, bands):
        if self.bar is not None and bands > self.shown[k]:
            self.bar.update(bands - self.shown[k])
            self.shown[k] = bands

    def show_events(self):
        """The workers' progress events, onto the bar."""
        while True:
            try:
                msg = self.events.get_nowait()
            except queue.Empty:
                return
            k = msg.get("case") if isinstance(msg, dict) else None
            if k in self.shown and not self.rundir.done(k):
                self._show(k, self.cases[k].replicas * int(msg.get("steps", 0)))

    def keep(self, done):
        """Write each finished case (once, and only its own); then raise the first failure,
        after the cases that finished with it are written."""
        from .compute import target_message, weight

        failed = None
        KilledWorker = _killed_worker()
        for fut in sorted(done, key=self.futures.get):
            k = self.futures.pop(fut)
            try:
                out = fut.result()
            except KilledWorker as err:
                failed = failed or ClusterError(
                    f"case {k} [{self.cases[k].label()}] was running on each of the workers "
                    f"that died ({err}); out of memory?")
                continue
            except Exception as err:         # the case's own error, raised on its worker
                failed = failed or err
                continue
            fut.release()
            if self.rundir.done(k) or out["case"] != k:   # never twice, never another's
                continue
            self.rundir.keep_case(k, out["arrays"], out["record"])
            self.computed.append(k)
            self._show(k, weight(self.cases[k], self.scenario.model))
            message = target_message(k, self.cases[k], out["record"]["entry"])
            if self.bar is not None and message:
                self.bar.write(message, file=sys.stderr)
        if failed is not None:
            raise failed

    def say_done(self, n_todo):
        n = len(self.cases)
        text = f"{n - n_todo + len(self.computed)}/{n} cases done on the cluster"
        if self.bar is not None and text != self.said:
            self.bar.set_postfix_str(text)
            self.said = text

    def close(self):
        if self.futures:
            with contextlib.suppress(Exception):
                self.client.cancel(list(self.futures))
        with contextlib.suppress(Exception):
            self.client.unsubscribe_topic(self.topic)


# --- the transitions: one task per lam --------------------------------------------------------
def transition_on_worker(base, lam, settings, kept: dict, threads, version) -> dict:
    """One lam's transition found where this is called (a worker): find_transition replaying
    the client's kept row cases `kept` ({key: counts}); returns {"result": its result,
    "rows": {key: (case json, counts)} of the row cases computed here}."""
    if version != __version__:
        raise RuntimeError(f"this worker runs taichi_shear {__version__}, the client {version}")
    from ..model.engine.runtime import active_arch
    from ..study.transition import MemoryRowCache, find_transition
    from .compute import row_counts

    cache = MemoryRowCache(kept)
    first = [threads if active_arch() is None else None]

    def runner(case):
        counts = row_counts(case, first[0])
        first[0] = None
        return counts

    with _TAICHI:
        result = find_transition(base, lam, settings, runner=runner, cache=cache)
    return {"result": result, "rows": cache.new}


def transitions_on_cluster(client, base, lams, settings, cache, threads=None, stop=None,
                           on_lam=None) -> dict:
    """find_transitions with each lam on its own task (they are independent, and each row
    case's seed is its own, so the numbers are the serial ones). The client keeps every row
    case a worker computed in `cache` (a RowCache) as each lam arrives: a killed run replays
    them.

    Args:
        on_lam: callable(lam, result) as each lam's transition arrives (progress).
        stop: {"requested": bool}: the running tasks are cancelled, KeyboardInterrupt raised.
    """
    from distributed import wait

    from ..study.transition import assemble_transitions

    stop = stop if stop is not None else {"requested": False}
    kept = cache.all()
    token = uuid.uuid4().hex[:10]
    futures = {client.submit(transition_on_worker, base, lam, settings, kept, threads,
                             __version__, key=f"taichi-shear-transition-{i:03d}-{token}",
                             pure=False): i for i, lam in enumerate(lams)}
    results, pending = {}, set(futures)
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=WORKER_POLL_S, return_when="FIRST_COMPLETED")
            except (TimeoutError, asyncio.TimeoutError):
                done = set()
            for fut in done:
                i = futures.pop(fut)
                out = fut.result()
                for key, (case_json, counts) in out["rows"].items():
                    cache.put_key(key, case_json, counts)
                results[i] = out["result"]
                if on_lam is not None:
                    on_lam(lams[i], out["result"])
            if stop["requested"]:
                raise KeyboardInterrupt
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
    return assemble_transitions(base, settings, [results[i] for i in range(len(lams))])


# --- studies that are not scenarios ----------------------------------------------------------
def simulate_many(cases, client=None, threads: int | None = None, show_progress: bool = False):
    """`simulate` each case, on the cluster of `client` if one is given, in parallel; returns
    the Results in the order of `cases` (the same numbers as one after another here).

    For sweeps that are not scenarios (a study choosing its next configurations from the
    last ones): nothing is written, so nothing is resumed.
    """
    cases = list(cases)
    if client is None:
        from ..model.simulate import simulate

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
    from ..model.engine.runtime import active_arch
    from ..model.simulate import simulate

    with _TAICHI:
        result = simulate(case, threads=threads if active_arch() is None else None)
    return result
