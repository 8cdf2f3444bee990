"""One way to compute a case: `compute_case` gives the arrays of cases/NNN.npz and the record
of its summary entry, `row_counts` a transition row case's open-band counts, wherever they run
(the serial runner, a Dask worker); both go through `run_case`, the one call of the engine.
Writing them is the run directory's (`RunDir.keep_case`, the row cache); sequencing them is the
runner's.
"""
from __future__ import annotations

import time

from ..model.physics import format_lam
from ..results import case_arrays, case_file

__all__ = ["compute_case", "row_counts", "run_case", "narrow_summary", "keep_bands", "weight",
           "target_message"]


def run_case(case, keep_bands: int = 0, progress=None, threads=None, checkpoint=None):
    """Run one lattice case (fluctuating or deterministic); returns a simulate.Result. The one
    seam between the run machinery and the engine (tests replace it to interrupt a run)."""
    from ..model.simulate import simulate

    return simulate(case, progress=progress, threads=threads, keep_bands=keep_bands,
                    checkpoint=checkpoint)


def narrow_summary(case) -> dict:
    """summary.json entry of a case solved by the continuum narrow band (no statistics: the
    band is exact, so every stderr is 0)."""
    from ..model.narrow.band import narrow_band

    t0 = time.perf_counter()
    if case.geometry == "linear":
        from ..model.linear import narrow_summary as linear_narrow

        return {**linear_narrow(case), "seconds": time.perf_counter() - t0}
    band = narrow_band(case.H_over_R, case.lam, case.layers)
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


def compute_case(k: int, case, model: str, keep: int = 0, progress=None, threads=None,
                 checkpoint=None) -> dict:
    """Compute case k here.

    Args:
        k: the case's index in its scenario; case: the Case; model: the scenario's model.
        keep: animation bands to keep (`keep_bands`).
        progress: callable(bands done per replica) after every chunk.
        threads: Taichi CPU threads, if Taichi is not started in this process yet.
        checkpoint: a checkpoint.CaseCheckpoint to continue from and save to.
    Returns:
        {"arrays": what cases/NNN.npz holds (None for the narrow model),
         "record": {"entry", "arch", "timing"}: the case's summary entry and how it ran}.
    """
    if model == "narrow":
        entry = narrow_summary(case)
        return {"arrays": None, "record": {"entry": entry, "arch": "none",
                                           "timing": {"case": k, "seconds": entry["seconds"]}}}
    result = run_case(case, keep_bands=keep, progress=progress, threads=threads,
                      checkpoint=checkpoint)
    return {"arrays": case_file(case_arrays(result), case.to_json()),
            "record": {"entry": result.summary(), "arch": result.arch,
                       "timing": {"case": k, "seconds": result.seconds,
                                  "setup_seconds": result.compile_seconds,
                                  "bands_per_s": result.bands_per_s}}}


def row_counts(case, threads=None) -> dict:
    """A transition row case: its open bands per replica (study.transition.open_counts)."""
    from ..study.transition import open_counts

    return open_counts(run_case(case, threads=threads))


def keep_bands(animation, k: int) -> int:
    """Bands of case k kept for the animation (the scenario's AnimationSection; 0: none)."""
    return animation.bands if animation is not None and animation.case == k else 0


def weight(case, model: str) -> int:
    """A case's share of the progress bar: its bands over all replicas (1 for the narrow
    model)."""
    return case.replicas * (case.bands + case.burn_in) if model != "narrow" else 1


def target_message(k: int, case, entry: dict) -> str | None:
    """The line that says where a case sampled to a target stopped (None without a target)."""
    if not case.target_stderr or entry.get("bands_used") is None:
        return None
    met = "met" if entry.get("target_met") else "not met (cap reached)"
    return (f"taichi-shear: case {k}: {entry['bands_used']} of {case.bands} bands per replica, "
            f"target {met}")
