"""A run's figures as jobs, drawn side by side in worker processes when there are several.

Each figure is one job, except "cases", one job per case, and "animation", one job per worker
for a range of its frames (each reduced to the GIF's palette where it is drawn; the GIF is
written here from them); the jobs go to as many worker processes as this process may use
cores (forked, so they start with what this process has imported and read, and nothing is
pickled but what comes back), longest first.
Each process keeps one figure per size for the case panels (common.figure_slot), so the
cases it draws share matplotlib's text and glyph caches. A job draws what it would draw
alone: the files are the same whichever process draws them, and in whatever order.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

__all__ = ["Job", "plan", "run_jobs", "collect", "default_workers", "DrawingPool"]

# Rough cost of each figure at the shipped scenarios' sizes, to start the longest first (the
# order in which jobs finish does not change what they write).
_COST = {"laws": 6, "animation": 5, "fig2": 4, "fig3": 3, "fig4": 3, "fig5b": 3,
         "linear_law": 2, "cases": 1}


class Job:
    """One figure, or a part of one: `draw(selection, out_dir)` -> [paths] (or, for a part
    that `merge` puts together, what the merge takes).

    `key` names what it draws, the same for the same figure of the same cases: (figure,
    case stem) for a case panel, (figure, stem, first frame, end) for a part of the
    animation, (figure,) otherwise; a DrawingPool finds a job it was given early by it.
    """

    def __init__(self, figure: str, draw, selection, merge=None, key=None):
        self.figure, self.draw, self.selection, self.merge = figure, draw, selection, merge
        self.key = (figure,) if key is None else key

    def run(self, out_dir: Path):
        """(what draw gave, None) or (None, the exception) when the drawing raised."""
        try:
            return list(self.draw(self.selection, out_dir)), None
        except Exception as err:       # noqa: BLE001 - one line per figure, the rest go on
            return None, err


def plan(selected, draws, parts: int = 1) -> list:
    """[Job] of the selected figures, in the order their files are listed.

    Args:
        selected: [(figure name, its selection)] as the figures' select functions gave them.
        draws: {figure name: draw function}.
        parts: how many parts the animation's frames are drawn in (the workers).
    """
    from . import animation

    jobs = []
    for name, sel in selected:
        if name == "cases":
            jobs += [Job(name, draws[name], [case], key=(name, case[0])) for case in sel]
        elif name == "animation" and draws[name] is animation.draw_animation and parts > 1:
            n = animation.frame_bands(sel).size
            cuts = [round(n * i / parts) for i in range(parts + 1)]
            jobs += [Job(name, _frames_of, (sel, range(lo, hi)), merge=animation.write_gif,
                         key=(name, sel[0], lo, hi))
                     for lo, hi in zip(cuts, cuts[1:]) if hi > lo]
        else:
            jobs.append(Job(name, draws[name], sel))
    return jobs


def _frames_of(selection, out_dir):
    from .animation import gif_frames

    hit, frames = selection
    return gif_frames(hit, frames)


def collect(jobs, results, out_dir: Path) -> dict:
    """{figure: (paths, None) or ([], the first exception)} from run_jobs' results, the
    parts of a figure put together (its merge: the GIF written from the animation's frames)."""
    got, failed, merge = {}, {}, {}
    for job, (value, err) in zip(jobs, results):
        got.setdefault(job.figure, [])
        if err is not None:
            failed.setdefault(job.figure, err)
        else:
            got[job.figure] += value
        if job.merge is not None:
            merge[job.figure] = job.merge
    out = {}
    for name, values in got.items():
        if name in failed:
            out[name] = ([], failed[name])
            continue
        try:
            out[name] = (list(merge[name](values, out_dir)) if name in merge else values, None)
        except Exception as err:          # noqa: BLE001 - as if the drawing had raised
            out[name] = ([], err)
    return out


def default_workers() -> int:
    """The cores this process may run on (where forking is the way to start a process: on
    other systems a worker would import everything again, and the figures are drawn here)."""
    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# The jobs of the pool being run: workers forked for them find them here by index.
_JOBS: list = []
_OUT: list = []


def _run_index(i: int):
    return _JOBS[i].run(_OUT[0])


def run_jobs(jobs, out_dir: Path, workers: int | None = None, pool=None) -> list:
    """Draw every job; returns [(what it drew, None) or (None, exception)] in the order of
    `jobs`.

    Args:
        workers: processes to draw in (default: default_workers()); 1 draws here, in order.
        pool: a DrawingPool: the jobs are drawn by its workers (those it was given early,
            by key, are not drawn again), and `workers` is not used.
    """
    from .common import close_figure_slots

    if pool is not None:
        return pool.run(jobs, out_dir)
    workers = default_workers() if workers is None else max(1, int(workers))
    workers = min(workers, len(jobs))
    if workers <= 1:
        try:
            return [job.run(out_dir) for job in jobs]
        finally:
            close_figure_slots()
    _prepare(jobs)
    order = _longest_first(jobs)
    results = [None] * len(jobs)
    _JOBS[:] = jobs
    _OUT[:] = [out_dir]
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            futures = {i: pool.submit(_run_index, i) for i in order}
            for i, future in futures.items():
                try:
                    results[i] = future.result()
                except BrokenProcessPool:
                    results[i] = (None, RuntimeError("the process drawing it ended without a "
                                                     "result (killed, or out of memory)"))
    finally:
        _JOBS.clear()
        _OUT.clear()
    return results


def _longest_first(jobs) -> list:
    return sorted(range(len(jobs)), key=lambda i: -_COST.get(jobs[i].figure, 1))


def _prepare(jobs):
    """Import here, once, what every worker would otherwise import for itself."""
    from .common import pyplot

    pyplot()
    if any(job.figure in ("cases", "fig5b") for job in jobs):
        import taichi_shear.model.narrow.band  # noqa: F401 - scipy, for the narrow bands


class DrawingPool:
    """Worker processes that draw a run's figures while its cases are computed.

    The workers are forked from multiprocessing's fork server, a fresh interpreter that the
    pool starts (in a thread of its own, so the run goes on meanwhile) and that imports, once,
    what every worker needs (`preload`: matplotlib, scipy's solvers, the figures' modules):
    two workers cost one import, not two, and none of them is forked from the run, so none
    holds the run directory's lock or a copy of Taichi. The pool then solves the narrow band
    of every case that will be drawn with one, on the cores the start-up and the engine leave
    idle; a figure of one case (its panel, the animation) is given to the pool as soon as its
    case is kept (`submit`), and the rest at the end (`run`, which reuses, by key, what was
    submitted). The jobs are pickled to the workers; what they write is what `run_jobs`
    writes.

    The narrow bands are solved at the run's priority, the figures at nice 19 (_run_given).
    The workers ignore Ctrl-C (the run stops them, `close(kill=True)`) and end when the run
    does, however it ends: each watches a pipe whose only writing end is the run's, which
    the system closes when the run dies (the fork server, whose children they are, lives
    as long as they do). So a kill leaves no worker behind; a figure they left half written
    is drawn again by the next run, which draws all of its figures.
    """

    def __init__(self, workers: int, narrow_keys=()):
        import threading

        self.workers = workers
        self._pool = None
        self._pipe = ()
        self._narrow: dict = {}
        self._early: dict = {}
        # Starting the fork server waits for its imports (about a second): not on the run's
        # thread, which starts Taichi meanwhile.
        self._started = threading.Thread(target=self._start, args=(tuple(narrow_keys),),
                                         name="drawing-pool", daemon=True)
        self._started.start()

    def _start(self, narrow_keys):
        try:
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload([f"{__package__}.preload"])
            # the workers read (each a copy of the reading end, given as it starts), the run
            # holds the writing end
            self._pipe = ctx.Pipe(duplex=False)
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                             initializer=_worker_start,
                                             initargs=(self._pipe[0],))
            # first in the queue: the narrow bands the figures will draw
            self._narrow = {key: self._pool.submit(_narrow_of, key)
                            for key in dict.fromkeys(narrow_keys)}
        except Exception:           # noqa: BLE001 - no workers: the figures are drawn here
            self._pool = None

    def submit(self, job: Job, out_dir: Path):
        """Draw `job` now; `run` takes its result by its key. (Without workers, when the fork
        server could not be started, it is drawn by `run`, in this process.)"""
        self._started.join()
        future = None if self._pool is None else \
            self._pool.submit(_run_given, job, out_dir, self._narrow_known())
        self._early[job.key] = (job, out_dir, future)

    def has_room(self) -> bool:
        """Whether more early jobs may wait: a few per worker (each holds its case's arrays
        until it is drawn; the others are drawn at the end, as `run` finds them missing)."""
        return sum(f is not None and not f.done()
                   for _, _, f in self._early.values()) < 4 * self.workers

    def forget(self, stems):
        """The early figures of these cases are stale (the case was computed again): waited
        for, so that no two workers write one file, and drawn again by `run`."""
        stems = set(stems)
        for key in [k for k in self._early if len(k) > 1 and k[1] in stems]:
            job, out_dir, future = self._early.pop(key)
            if future is not None:
                _wait(job, out_dir, future)

    def run(self, jobs, out_dir: Path) -> list:
        """run_jobs' result for `jobs`, drawn in the pool."""
        futures = []
        for i in _longest_first(jobs):
            if jobs[i].key not in self._early:
                self.submit(jobs[i], out_dir)
        for job in jobs:
            futures.append(self._early.pop(job.key))
        return [_wait(*f) for f in futures]

    def _narrow_known(self) -> dict:
        return {key: f.result() for key, f in self._narrow.items()
                if f.done() and not f.cancelled() and f.exception() is None}

    def close(self, kill: bool = False):
        """Wait for the workers to finish (kill: stop them now, leaving what they drew)."""
        self._started.join()
        if self._pool is not None and kill:
            procs = list(getattr(self._pool, "_processes", {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(5)
            self._pool.shutdown(wait=False, cancel_futures=True)
        elif self._pool is not None:
            self._pool.shutdown(wait=True)
        for end in self._pipe:
            end.close()


def _wait(job: Job, out_dir: Path, future):
    """What the job drew, (paths, None) or (None, its exception); a job that could not be
    sent to a worker (its draw function cannot be pickled: one defined in a function, as a
    test's stand-in is), or that has no worker to go to (future None), is drawn here."""
    if future is None:
        return job.run(out_dir)
    try:
        return future.result()
    except BrokenProcessPool:
        return None, RuntimeError("the process drawing it ended without a result (killed, or "
                                  "out of memory)")
    except Exception:               # noqa: BLE001 - not the job's error: Job.run returns those
        return job.run(out_dir)


def _worker_start(run_alive):
    """A drawing worker: Ctrl-C is the run's to handle; it ends as soon as the run has ended
    (`run_alive` reaches its end: the run's end of the pipe is closed)."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        with contextlib.suppress(EOFError, OSError):
            run_alive.recv()          # the run sends nothing: this returns at its end
        os._exit(0)

    threading.Thread(target=watch, name="run-alive", daemon=True).start()


def _narrow_of(key):
    from .common import narrow_profile

    return narrow_profile(key)


def _run_given(job: Job, out_dir: Path, narrow: dict):
    from .common import NARROW

    # Drawing takes only what the engine leaves (nice 19 from the first figure on): the
    # engine's threads meet at the end of every kernel, so a drawing process preempting one
    # of them stalls them all. The narrow bands before it are solved at the run's own
    # priority, mostly while Taichi starts: the figures wait for them at the end otherwise
    # (fig2 fast, under load: 15.6-16.0 s wall against 17.4-18.2 s with them at nice 19 too).
    with contextlib.suppress(OSError):
        os.nice(19 - os.nice(0))

    NARROW.update(narrow)
    return job.run(out_dir)
