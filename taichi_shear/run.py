"""Scenario runner: scenario -> cases -> (engine | continuum) -> results on disk -> renders.

`run_case` runs one case anywhere (it needs only the Case); `run_scenario` sequences the cases
of a scenario, shows a progress bar, and writes the run directory atomically (results.py).
"""
from __future__ import annotations

import platform
import sys
import time

import numpy as np

from . import __version__
from .case import Case
from .physics import format_lam
from .results import RunWriter, save_case, write_json
from .scenario import Scenario, figures_for

__all__ = ["run_case", "run_scenario", "narrow_summary"]


def narrow_summary(case: Case) -> dict:
    """summary.json entry of a case solved by the continuum narrow band (no statistics: the
    band is exact, so every stderr is 0)."""
    from .narrow import narrow_band

    t0 = time.perf_counter()
    band = narrow_band(case.H_over_R, case.lam)
    exact = lambda v: {"value": float(v), "stderr": 0.0}  # noqa: E731
    is_open = band.kind == "open"
    return {
        "H_over_R": case.H_over_R, "g": case.g, "P": case.P, "lam": format_lam(case.lam),
        "R_over_d": None, "stencil": None, "bands": 1, "replicas": 1,
        "R_H_over_R": exact(band.R_H_over_R) if is_open else None,
        "W_H_over_R": exact(0.0) if is_open else None,
        "Omega_H0": exact(1.0 if is_open and band.R_H_over_R > 0 else 0.0),
        "fraction_open": float(is_open), "fraction_closed": float(band.kind == "closed"),
        "fraction_bottom": float(band.kind == "bottom"),
        "h_axis_over_R": exact(band.h_axis_over_R) if band.kind == "closed" else None,
        "dissipation": band.dissipation,
        "seconds": time.perf_counter() - t0,
    }


def run_case(case: Case, keep_bands: int = 0, progress=None, threads=None):
    """Run one lattice case (fluctuating or deterministic); returns a simulate.Result."""
    from .simulate import simulate

    return simulate(case, progress=progress, threads=threads, keep_bands=keep_bands)


def _provenance(scenario: Scenario, timings, arch):
    import scipy

    prov = {"package": "taichi_shear", "version": __version__, "python": sys.version.split()[0],
            "platform": platform.platform(), "numpy": np.__version__, "scipy": scipy.__version__,
            "scenario_file": scenario.source, "seed": scenario.settings["sampling"]["seed"],
            "model": scenario.settings["model"], "arch": arch, "timings": timings}
    if scenario.settings["model"] != "narrow":
        import taichi

        prov["taichi"] = ".".join(map(str, taichi.__version__))
    return prov


def run_scenario(scenario: Scenario, out_dir, show_progress: bool = True, render: bool = True) -> dict:
    """Run every case of a validated scenario and write the run directory.

    Returns:
        the summary dict (also written to out_dir/summary.json).
    """
    from tqdm import tqdm

    settings = scenario.settings
    cases = scenario.cases()
    writer = RunWriter(out_dir)
    timings, entries, arch = [], [], "none"
    model = settings["model"]
    threads = settings["numerics"]["threads"]
    anim = settings["animation"]
    total = sum(c.replicas * (c.bands + c.burn_in) for c in cases) if model != "narrow" else len(cases)
    bar = tqdm(total=total, unit="band", disable=not show_progress, file=sys.stderr,
               dynamic_ncols=True, desc=scenario.name)
    try:
        for k, case in enumerate(cases):
            bar.set_postfix_str(f"case {k + 1}/{len(cases)}: {case.label()}")
            if model == "narrow":
                entry = narrow_summary(case)
                bar.update(1)
                timings.append({"case": k, "seconds": entry["seconds"]})
            else:
                done = [0]

                def progress(steps, case=case, done=done):
                    bar.update(case.replicas * (steps - done[0]))
                    done[0] = steps

                keep = anim["bands"] if anim is not None and anim["case"] == k else 0
                result = run_case(case, keep_bands=keep, progress=progress, threads=threads)
                arch = result.arch
                entry = result.summary()
                save_case(writer.path(f"cases/{k:03d}.npz"), result, meta=case.to_json())
                timings.append({"case": k, "seconds": result.seconds,
                                "setup_seconds": result.compile_seconds,
                                "bands_per_s": result.bands_per_s})
            entries.append(entry)
        bar.close()
        summary = {"scenario": scenario.name, "model": model, "cases": entries}
        write_json(writer.path("summary.json"), summary)
        writer.path("scenario.yaml").write_text(scenario.resolved_yaml())
        write_json(writer.path("provenance.json"), _provenance(scenario, timings, arch))
        figures = figures_for(settings)
        if render and figures:
            from .renders import render_run

            render_run(writer.stage, out_dir=writer.stage / "renders", figures=figures)
        writer.commit()
    except BaseException:
        bar.close()
        writer.abort()
        raise
    return summary
