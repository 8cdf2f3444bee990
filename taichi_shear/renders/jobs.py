"""A run's figures as jobs, drawn side by side in worker processes when there are several.

Each figure is one job, except "cases", which is one job per case; the jobs go to as many
worker processes as this process may use cores (forked, so they start with what this process
has imported and read, and nothing is pickled but the paths coming back), longest first.
Each process keeps one figure per size for the case panels (common.figure_slot), so the
cases it draws share matplotlib's text and glyph caches. A job draws what it would draw
alone: the files are the same whichever process draws them, and in whatever order.
"""
from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

__all__ = ["Job", "plan", "run_jobs", "default_workers"]

# Rough cost of each figure at the shipped scenarios' sizes, to start the longest first (the
# order in which jobs finish does not change what they write).
_COST = {"laws": 6, "animation": 5, "fig2": 4, "fig3": 3, "fig4": 3, "fig5b": 3,
         "linear_law": 2, "cases": 1}


class Job:
    """One figure (or one case of "cases"): `draw(selection, out_dir)` -> [paths]."""

    def __init__(self, figure: str, draw, selection, part: int = 0):
        self.figure, self.draw, self.selection, self.part = figure, draw, selection, part

    def run(self, out_dir: Path):
        """(paths, None) or ([], the exception) when the drawing raised."""
        try:
            return list(self.draw(self.selection, out_dir)), None
        except Exception as err:       # noqa: BLE001 - one line per figure, the rest go on
            return [], err


def plan(selected, draws) -> list:
    """[Job] of the selected figures, in the order their files are listed.

    Args:
        selected: [(figure name, its selection)] as the figures' select functions gave them.
        draws: {figure name: draw function}.
    """
    jobs = []
    for name, sel in selected:
        if name == "cases":
            jobs += [Job(name, draws[name], [case], k) for k, case in enumerate(sel)]
        else:
            jobs.append(Job(name, draws[name], sel))
    return jobs


def default_workers() -> int:
    """The cores this process may run on (where forking is the way to start a process: on
    other systems a worker would import everything again, and the figures are drawn here)."""
    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# The jobs of the pool being run: forked workers find them here by index.
_JOBS: list = []
_OUT: list = []


def _run_index(i: int):
    return _JOBS[i].run(_OUT[0])


def run_jobs(jobs, out_dir: Path, workers: int | None = None) -> list:
    """Draw every job; returns [(paths, None) or ([], exception)] in the order of `jobs`.

    Args:
        workers: processes to draw in (default: default_workers()); 1 draws here, in order.
    """
    from .common import close_figure_slots

    workers = default_workers() if workers is None else max(1, int(workers))
    workers = min(workers, len(jobs))
    if workers <= 1:
        try:
            return [job.run(out_dir) for job in jobs]
        finally:
            close_figure_slots()
    _prepare(jobs)
    order = sorted(range(len(jobs)), key=lambda i: -_COST.get(jobs[i].figure, 1))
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
                    results[i] = ([], RuntimeError("the process drawing it ended without a "
                                                   "result (killed, or out of memory)"))
    finally:
        _JOBS.clear()
        _OUT.clear()
    return results


def _prepare(jobs):
    """Import here, once, what every worker would otherwise import for itself."""
    from .common import pyplot

    pyplot()
    if any(job.figure in ("cases", "fig5b") for job in jobs):
        import taichi_shear.model.narrow.band  # noqa: F401 - scipy, for the narrow bands
