"""Every check that needs more than the schema, made before any compute.

`check_scenario` is what `taichi-shear validate` runs after the schema, and what a run runs
before it touches its directory:

* figures: each figure in `renders` picks its cases from the run (renders.check_figures); here
  it picks them from stand-ins of the cases the scenario will produce, so a figure that would
  fail after the compute is refused now;
* arch: `arch: cuda` needs a CUDA build of Taichi and a CUDA driver on this machine;
* memory and index range: each lattice case's engine arrays (engine.memory_estimate) must fit
  in the memory available, twice (the arrays, plus the host copy a checkpoint or the export
  makes), and no array may reach 2**31 elements (Taichi and the kernels index with 32 bits).

Every refusal is a one-line ScenarioError naming the file, the line and the key.
"""
from __future__ import annotations

from ..machine import available_memory, size_text
from ..model.physics import format_lam
from .scenario import Scenario, case_path, fail_at, figures_for
from ..texts import first_line

__all__ = ["check_scenario", "check_figures", "check_arch", "check_memory", "available_memory",
           "INDEX_LIMIT", "MEMORY_FACTOR"]

#: Largest element count of one array: 32-bit signed indices.
INDEX_LIMIT = 2 ** 31
#: A case needs this many times its engine arrays: the arrays and one host copy of them
#: (a checkpoint's get_state, or the export at the end).
MEMORY_FACTOR = 2


def check_scenario(scenario: Scenario, available: int | None = None) -> dict:
    """All checks below, in order; returns what they found.

    Args:
        scenario: a scenario from load_scenario.
        available: bytes of memory to compare with (default: available_memory()).
    Returns:
        {"figures": [...], "arch": str, "largest_case": {"case", "bytes", "max_elements",
        "largest"} or None for the narrow model, "available_bytes": int or None}.
    Raises:
        ScenarioError: one line, the first check that fails.

    A scenario passes once: the result is kept on it, so the command line, the cluster client
    and the runner may all ask, and the checks run once (with the default `available`).
    """
    if available is None and "_preflight" in scenario.__dict__:
        return scenario.__dict__["_preflight"]
    figures = check_figures(scenario)
    arch = check_arch(scenario)
    memory = check_memory(scenario, available)
    found = {"figures": figures, "arch": arch, **memory}
    if available is None:
        object.__setattr__(scenario, "_preflight", found)
    return found


def _standins(scenario: Scenario):
    """(cases, summary) as a finished run of this scenario would give them to the renders:
    each case's meta and the names of the arrays it will have; values are not needed."""
    cases = scenario.cases()
    model = scenario.model
    anim = scenario.animation
    # geometry and R/d: linear_law counts each lam's heights H/d of the linear cell
    entries = [{"H_over_R": c.H_over_R, "g": c.g, "P": c.P, "lam": format_lam(c.lam),
                "geometry": c.geometry, "R_over_d": c.R_over_d} for c in cases]
    staged = []
    if model != "narrow":           # the narrow model saves no per-case arrays
        for k, c in enumerate(cases):
            arrays = {"meta": c.to_json()}
            if "omega" in c.accumulate:
                arrays.update(omega=None, R_h=None, W_h=None)
            if "occurrence" in c.accumulate:
                arrays["occurrence"] = None
            if anim is not None and anim.case == k:
                arrays["bands_sample"] = None
            staged.append((f"{k:03d}", arrays))
    return staged, {"scenario": scenario.name, "model": model, "cases": entries}


def check_figures(scenario: Scenario) -> list:
    """Each figure's case selection, run on stand-ins of the cases (no drawing).

    Returns:
        the figures the run will draw.
    Raises:
        ScenarioError: "FILE:LINE: renders[i]: <what the figure needs>".
    """
    figures = figures_for(scenario.settings)
    if not figures:
        return figures
    from ..renders import check_figures as select

    cases, summary = _standins(scenario)
    for name in figures:
        try:
            select([name], cases, summary)
        except ValueError as err:
            i = scenario.renders.index(name)
            fail_at(scenario, ["renders", i], first_line(err))
    return figures


def check_arch(scenario: Scenario) -> str:
    """`arch: cuda` on a machine without CUDA is refused; cpu and auto always pass.

    Returns:
        the arch asked for ("none" for the narrow model, which runs no kernels).
    """
    if scenario.model == "narrow":
        return "none"
    arch = scenario.numerics.arch
    if arch == "cuda":
        from ..model.engine.runtime import cuda_available

        if not cuda_available():
            fail_at(scenario, ["numerics", "arch"],
                    "cuda requested, but Taichi finds no CUDA device or driver on this machine; "
                    "use arch: cpu (or auto: CUDA where present, else the CPU)")
    return arch


def check_memory(scenario: Scenario, available: int | None = None) -> dict:
    """Each lattice case's memory estimate against the index range and the memory available.

    Returns:
        {"largest_case": the estimate of the largest case (with its index "case") or None,
        "available_bytes": the memory compared with, or None}.
    Raises:
        ScenarioError: naming the case, its estimate and the limit it passes.
    """
    if scenario.model == "narrow":
        return {"largest_case": None, "available_bytes": None}
    from ..model.engine.sizes import memory_estimate      # no taichi: validate stays quick

    if available is None:
        available = available_memory()
    worst = None
    for k, case in enumerate(scenario.cases()):
        est = memory_estimate(case.lattice(), case.replicas, case.bands, case.precision,
                              want_occurrence="occurrence" in case.accumulate,
                              want_omega="omega" in case.accumulate)
        est = dict(est, case=k)
        where = case_path(scenario, k)
        what = (f"case {k} [{case.label()}; R_over_d {case.R_over_d}, {case.replicas} replicas x "
                f"{case.bands} bands]")
        if est["max_elements"] >= INDEX_LIMIT:
            fail_at(scenario, where,
                    f"{what} would allocate an array of {est['max_elements']:.3g} elements "
                    f"('{est['largest']}'; {size_text(est['bytes'])} in all), past the 2**31 that "
                    "32-bit indices reach; lower lattice.R_over_d, H_over_R or sampling.replicas")
        need = MEMORY_FACTOR * est["bytes"]
        if available is not None and need > available:
            fail_at(scenario, where,
                    f"{what} needs about {size_text(need)} of memory ({MEMORY_FACTOR} x "
                    f"{size_text(est['bytes'])} of engine arrays, largest '{est['largest']}'), more "
                    f"than the {size_text(available)} available; lower lattice.R_over_d, H_over_R "
                    "or sampling.replicas")
        if worst is None or est["bytes"] > worst["bytes"]:
            worst = est
    return {"largest_case": worst, "available_bytes": available}
