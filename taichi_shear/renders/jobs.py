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

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

__all__ = ["Job", "plan", "run_jobs", "collect", "default_workers"]

# Rough cost of each figure at the shipped scenarios' sizes, to start the longest first (the
# order in which jobs finish does not change what they write).
_COST = {"laws": 6, "animation": 5, "fig2": 4, "fig3": 3, "fig4": 3, "fig5b": 3,
         "linear_law": 2, "cases": 1}


class Job:
    """One figure, or a part of one: `draw(selection, out_dir)` -> [paths] (or, for a part
    that `merge` puts together, what the merge takes)."""

    def __init__(self, figure: str, draw, selection, merge=None):
        self.figure, self.draw, self.selection, self.merge = figure, draw, selection, merge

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
    from . import maps

    jobs = []
    for name, sel in selected:
        if name == "cases":
            jobs += [Job(name, draws[name], [case]) for case in sel]
        elif name == "animation" and draws[name] is maps.draw_animation and parts > 1:
            n = maps.frame_bands(sel).size
            cuts = [round(n * i / parts) for i in range(parts + 1)]
            jobs += [Job(name, _frames_of, (sel, range(lo, hi)), merge=maps.write_gif)
                     for lo, hi in zip(cuts, cuts[1:]) if hi > lo]
        else:
            jobs.append(Job(name, draws[name], sel))
    return jobs


def _frames_of(selection, out_dir):
    from .maps import gif_frames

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


def run_jobs(jobs, out_dir: Path, workers: int | None = None) -> list:
    """Draw every job; returns [(what it drew, None) or (None, exception)] in the order of
    `jobs`.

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
