"""Scenario runner: scenario -> cases -> (engine | continuum) -> results on disk -> renders.

`run_scenario` checks everything first (preflight.py), then sequences the cases of a scenario
with a progress bar, computing each (compute.py, or cluster.py on Dask), keeping each finished
case and checkpointing the running one in the run directory's stage (rundir.py,
checkpoint.py), so that running it again after a kill resumes where it stopped. Renders come last; a failing
figure is reported, and the numbers are written all the same.
"""
from __future__ import annotations

import contextlib
import platform
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from .checkpoint import CHECKPOINT_SECONDS
from ..model.physics import format_lam
from . import compute
from .compute import compute_case, keep_bands, target_message, weight
from ..results import read_summary
from .rundir import RunDir
from .scenario import Scenario, figures_for
from ..texts import first_line, notice

__all__ = ["run_scenario", "RunReport", "RunInterrupted", "RunWriteFailed"]


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a run: what is done is kept; `message` says how to resume."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class RunWriteFailed(Exception):
    """A write of the run failed (a full disk, a quota, a folder made read-only): one line
    naming the file, what is kept, and what to do; the next run resumes from what is kept."""


def _write_failed(rundir: RunDir, err: OSError) -> RunWriteFailed:
    import errno

    what = {errno.ENOSPC: "no space left", errno.EDQUOT: "disk quota exceeded"}.get(
        err.errno, (err.strerror or "failed").lower())
    where = f" writing {err.filename}" if err.filename else ""
    if rundir.stage.is_dir() and (rundir.stage / "COMPLETE").is_file():
        kept = f"all {rundir.n_cases} cases and the results are kept in {rundir.stage}"
    elif rundir.stage.is_dir():
        kept = f"{rundir.n_done()} of {rundir.n_cases} cases are kept in {rundir.stage}"
    else:
        kept = "nothing was computed yet"
    fix = "free space" if err.errno in (errno.ENOSPC, errno.EDQUOT) else "fix that"
    return RunWriteFailed(f"{what}{where}; {kept}; {fix} and run the same command again")


@dataclass
class RunReport:
    """What `run_scenario` did.

    Attributes:
        status: "new" (ran from the start), "resumed" (continued an interrupted run) or
            "complete" (out_dir already held this scenario's complete results: nothing ran).
        out_dir: the run directory.
        summary: the summary dict (as in out_dir/summary.json).
        kept: indices of cases kept from an interrupted run; computed: cases computed now.
        figure_errors: {figure: one-line reason} of figures that failed to draw (the numbers
            are written all the same).
    """
    status: str
    out_dir: Path
    summary: dict
    kept: list = field(default_factory=list)
    computed: list = field(default_factory=list)
    figure_errors: dict = field(default_factory=dict)
    #: with "complete": the figures found missing, failed or changed, and drawn again
    redrawn: list = field(default_factory=list)


def _provenance(scenario: Scenario, timings, arch, fingerprint):
    import scipy

    prov = {"package": "taichi_shear", "version": __version__, "python": sys.version.split()[0],
            "platform": platform.platform(), "numpy": np.__version__, "scipy": scipy.__version__,
            "scenario_file": scenario.source, "scenario_fingerprint": fingerprint,
            "seed": scenario.sampling.seed,
            "model": scenario.model, "arch": arch, "timings": timings}
    if scenario.model != "narrow":
        import taichi

        prov["taichi"] = ".".join(map(str, taichi.__version__))
    return prov


@contextlib.contextmanager
def _deferred_stop(stop: dict):
    """During the compute, Ctrl-C and SIGTERM ask for a stop instead of raising at once: the
    running case finishes its chunk and saves a checkpoint first. A second one stops at once."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _interrupted(rundir: RunDir) -> RunInterrupted:
    done = rundir.n_done()
    text = f"interrupted; {done} of {rundir.n_cases} cases are kept in {rundir.stage}"
    info = rundir.checkpoint_info()
    if info is not None and not rundir.done(info["case"]):
        text += (f", case {info['case']} from its checkpoint at band {info['steps']} of "
                 f"{info['total_steps']}")
    rows = rundir.stage / "transitions"
    if rows.is_dir():
        text += f", and {len(list(rows.glob('*.json')))} row cases of the transitions"
    return RunInterrupted(text + "; run the same command again to resume")


def run_scenario(scenario: Scenario, out_dir, show_progress: bool = True,
                 overwrite: bool = False, checkpoint_seconds: float = CHECKPOINT_SECONDS,
                 client=None, worker_threads: int | None = None) -> RunReport:
    """Run every case of a validated scenario into `out_dir`, resuming an interrupted run.

    Args:
        scenario: from load_scenario.
        out_dir: the run directory.
        show_progress: a progress bar on stderr.
        overwrite: replace the results of another scenario in out_dir once this run has
            completed (without it they are refused), and recompute this scenario's.
        checkpoint_seconds: seconds of compute between two checkpoints of the running case.
        client: a distributed.Client: the cases run on its cluster (cluster.py), this process
            writes the run directory (same files, same numbers; resumable case by case).
        worker_threads: with a client, Taichi CPU threads of each worker process (default:
            numerics.threads, else all the cores of the worker's machine).
    Returns:
        RunReport.
    Raises:
        ScenarioError: a preflight check failed (nothing was written).
        RunDirError: out_dir holds another scenario's results or interrupted run.
        RunInterrupted: Ctrl-C / SIGTERM; the finished cases and a checkpoint are kept.
    """
    from .preflight import check_scenario

    check_scenario(scenario)            # once per scenario: a no-op if the caller ran it
    rundir = RunDir(out_dir, scenario, overwrite=overwrite)
    try:
        status = rundir.open()
        if status == "complete":
            report = RunReport("complete", Path(out_dir), read_summary(out_dir))
            again = sorted(set(rundir.missing_figures)
                           | {f"renders/{Path(r).name}" for r in rundir.stale_renders})
            if again:
                report.figure_errors = _redraw(scenario, Path(out_dir))
                report.redrawn = again
            return report
        return _run(scenario, rundir, status, show_progress, checkpoint_seconds,
                    client, worker_threads)
    except OSError as err:
        raise _write_failed(rundir, err) from err
    finally:
        rundir.close()


def _run(scenario, rundir, status, show_progress, checkpoint_seconds, client=None,
         worker_threads=None) -> RunReport:
    cases = scenario.cases()
    kept = [k for k in range(len(cases)) if rundir.done(k)]
    if status == "resume":
        notice(f"resuming {rundir.out}: {len(kept)} of {len(cases)} cases done"
               + _checkpoint_text(rundir, cases, scenario.animation, checkpoint_seconds))

    drawing = _Drawing(scenario, rundir, client, cases)   # before the bar's thread, Taichi's
    try:
        return _compute(scenario, rundir, status, cases, kept, drawing, show_progress,
                        checkpoint_seconds, client, worker_threads)
    finally:                       # the workers stopped, whatever ended the run
        drawing.close(kill=True)


def _compute(scenario, rundir, status, cases, kept, drawing, show_progress, checkpoint_seconds,
             client, worker_threads) -> RunReport:
    """_run's cases, each given to `drawing` as it is kept, then the results (_finish)."""
    from tqdm import tqdm

    model = scenario.model
    threads = scenario.numerics.threads
    anim = scenario.animation
    bar = tqdm(total=sum(weight(c, model) for c in cases), unit="band", disable=not show_progress,
               file=sys.stderr, dynamic_ncols=True, desc=scenario.name)
    bar.update(sum(weight(cases[k], model) for k in kept))
    stop = {"requested": False}
    computed = []
    try:
        for k in kept:
            drawing.kept(k)
        with _deferred_stop(stop):
            while True:
                if client is not None:       # on a Dask cluster; this process writes each case
                    from .cluster import run_cases

                    computed += run_cases(client, scenario, rundir, bar, stop, worker_threads)
                for k, case in enumerate(cases):
                    if rundir.done(k):
                        continue
                    if stop["requested"]:
                        raise KeyboardInterrupt
                    _run_one(k, case, rundir, bar, stop, model, anim, threads,
                             checkpoint_seconds)
                    computed.append(k)
                    drawing.kept(k)
                # verified again before the results move in: a damaged case is computed again
                again = rundir.reverify()
                if not again:
                    break
                drawing.forget(again)
                bar.total += sum(weight(cases[k], model) for k in again)
            bar.close()
            transitions = None
            if scenario.transitions is not None:
                transitions = _refine_transitions(scenario, rundir, stop, threads, show_progress,
                                                  client, worker_threads)
    except KeyboardInterrupt:
        raise _interrupted(rundir) from None
    finally:
        bar.close()        # before any message: the bar's line is not left half drawn
    try:
        return _finish(scenario, rundir, status, kept, computed, transitions, drawing)
    except KeyboardInterrupt:      # every case is kept: the next run only draws and moves in
        raise _interrupted(rundir) from None


class _Drawing:
    """The figures of a run drawn while it computes (renders.start_pool): the per-case
    figures of each case as it is kept, the rest at the end; nothing without figures, on a
    cluster (the cases arrive from it) or with one core."""

    def __init__(self, scenario, rundir, client, cases):
        self.figures = figures_for(scenario.settings)
        self.rundir = rundir
        self.pool = None
        self._banded = set()
        if self.figures and client is None and scenario.model != "narrow":
            from ..renders import start_pool

            self.pool = start_pool(self.figures, [c.to_json() for c in cases])

    def kept(self, k: int):
        if self.pool is None:
            return
        from ..renders import submit_case
        from ..results import NPZ_DAMAGE, load_case

        try:
            arrays = load_case(self.rundir.case_path(k))
        except NPZ_DAMAGE:           # verified before the end: computed again, drawn then
            return
        submit_case(self.pool, self.figures, f"{k:03d}", arrays, self._banded,
                    self.rundir.stage / "renders")

    def forget(self, ks):
        if self.pool is not None:
            self.pool.forget(f"{k:03d}" for k in ks)

    def close(self, kill=False):
        if self.pool is not None:
            self.pool.close(kill=kill)
            self.pool = None


def _redraw(scenario, out_dir) -> dict:
    """Draw a complete run's figures again (some were missing or changed); returns the
    {figure: reason} of those that failed."""
    from ..renders import draw_figures
    from .folders import write_into_run

    from .manifest import read_manifest, write_manifest

    _, errors = write_into_run(out_dir, lambda tmp: draw_figures(
        out_dir, out_dir=tmp / "renders", figures=figures_for(scenario.settings)))
    write_manifest(out_dir, read_manifest(out_dir), missing=sorted(errors))
    return errors


def _checkpoint_text(rundir, cases, anim, checkpoint_seconds) -> str:
    """What a resume says of the running case: only a checkpoint it can continue from."""
    info = rundir.checkpoint_info()
    if info is None or not isinstance(info.get("case"), int) or rundir.done(info["case"]) \
            or not 0 <= info["case"] < len(cases):
        return ""
    k = info["case"]
    steps = rundir.checkpoint(k, cases[k], keep_bands(anim, k), checkpoint_seconds,
                              {}).saved_steps()
    if steps is None:
        return f"; case {k} starts over (its checkpoint is unreadable or not this case's)"
    return f"; case {k} continues from band {steps} of {cases[k].burn_in + cases[k].bands}"


def _run_one(k, case, rundir, bar, stop, model, anim, threads, checkpoint_seconds):
    """Compute case k here and keep it in the run directory."""
    bar.set_postfix_str(f"case {k}: {case.label()}")
    done = [0]

    def progress(steps):
        bar.update(case.replicas * (steps - done[0]))
        done[0] = steps

    keep = keep_bands(anim, k)
    cp = rundir.checkpoint(k, case, keep, checkpoint_seconds, stop) if model != "narrow" else None
    out = compute_case(k, case, model, keep, progress, threads, cp)
    # a case stopped by its target: count its unused bands as done (the bar's total stays
    # right), and say so
    bar.update(weight(case, model) - case.replicas * done[0])
    if model != "narrow":        # this machine's rate, for `validate`'s cost estimate
        from .cost import case_work, record_rate

        entry = out["record"]["entry"]
        used = entry.get("bands_used") or case.bands
        record_rate(case_work(case) * (used + case.burn_in) / (case.bands + case.burn_in),
                    out["record"]["timing"]["seconds"])
    message = target_message(k, case, out["record"]["entry"])
    if message:
        bar.write(message, file=sys.stderr)
    rundir.keep_case(k, out["arrays"], out["record"])


def _refine_transitions(scenario, rundir, stop, threads, show_progress, client=None,
                        worker_threads=None) -> dict:
    """The scenario's `transitions` section: each lam's crossover resolved to one row
    (study/transition.py). Each row case is kept in the stage as it finishes, so a rerun after a
    kill replays them and continues where it stopped."""
    from tqdm import tqdm

    from ..study.transition import RowCache, find_transitions

    lams = scenario.transition_lams()
    bar = tqdm(total=None, unit="case", disable=not show_progress, file=sys.stderr,
               dynamic_ncols=True, desc=f"{scenario.name}: transitions")

    def on_case(case, counts):
        bar.set_postfix_str(f"lam={format_lam(case.lam)}, H/R={case.H_over_R:.3g}: "
                            f"{sum(counts['k'])}/{sum(counts['n'])} open")
        bar.update(1)

    cache = RowCache(rundir.stage / "transitions")
    try:
        if client is not None:          # one task per lam on the cluster
            from .cluster import transitions_on_cluster

            def on_lam(lam, result):
                bar.set_postfix_str(f"lam={format_lam(lam)} done on the cluster")
                bar.update(result["cost"]["cases"])

            return transitions_on_cluster(client, scenario.cases()[0], lams,
                                          scenario.finder_settings(), cache,
                                          threads=worker_threads, stop=stop, on_lam=on_lam)
        return find_transitions(scenario.cases()[0], lams, scenario.finder_settings(),
                                runner=lambda case: compute.row_counts(case, threads),
                                cache=cache, on_case=on_case, stop=lambda: stop["requested"])
    finally:
        bar.close()


def _finish(scenario, rundir, status, kept, computed, transitions=None,
            drawing=None) -> RunReport:
    model = scenario.model
    records = [rundir.record(k) for k in range(rundir.n_cases)]
    summary = {"scenario": scenario.name, "model": model, "cases": [r["entry"] for r in records]}
    if transitions is not None:
        summary["transitions"] = transitions
    archs = [r["arch"] for r in records if r["arch"] != "none"]
    rundir.write("summary.json", summary)
    rundir.write("provenance.json", _provenance(scenario, [r["timing"] for r in records],
                                                archs[-1] if archs else "none",
                                                rundir.fingerprint))
    figure_errors = {}
    figures = figures_for(scenario.settings)
    if figures:
        from ..renders import draw_figures

        if "laws" in figures:
            # the fits are results, not only a figure: fits.json is written with the run
            from ..study.laws import fit_dir

            try:
                fit_dir(rundir.stage)
            except Exception as err:       # noqa: BLE001 - the numbers are kept regardless
                figure_errors["laws"] = f"{type(err).__name__}: {first_line(err)}"
                figures = [f for f in figures if f != "laws"]
        # one at a time: a failing figure does not stop the others (the cases are read once)
        _, failed = draw_figures(rundir.stage, out_dir=rundir.stage / "renders", figures=figures,
                                 pool=drawing.pool if drawing is not None else None)
        figure_errors.update(failed)
    rundir.commit(missing=sorted(figure_errors))
    return RunReport("resumed" if status == "resume" else "new", rundir.out, summary,
                     kept=kept, computed=computed, figure_errors=figure_errors)
