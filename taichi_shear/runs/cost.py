"""What a scenario will cost, told before it runs: its work in band-nodes, and a time at the
rate this machine last measured.

A band's search touches a growing share of the lattice: its time grows as N^0.78 in the
lattice's nodes N (benchmarks/engine.md measures N^0.75-0.81 from R/d 100 to 400), so a case's
work is counted as

    work = replicas x (bands + burn_in) x N^0.78          ("band-nodes")

and a time as work / rate, with the rate (band-nodes per second of compute) measured by the
cases this machine ran last: every finished lattice case adds its work and its seconds to
RATE_FILE (the last 50 cases are kept). Without a record the estimate gives the work only.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["WORK_EXPONENT", "case_work", "rate_file", "record_rate", "measured_rate",
           "scenario_cost", "cost_text"]

WORK_EXPONENT = 0.78
_KEEP = 50


def case_work(case) -> float:
    """A lattice case's work in band-nodes (see the module's docstring)."""
    return case.replicas * (case.bands + case.burn_in) * case.lattice().n_nodes ** WORK_EXPONENT


def rate_file() -> Path:
    """$TAICHI_SHEAR_CACHE/rate.json, else $XDG_CACHE_HOME/taichi_shear/rate.json, else
    ~/.cache/taichi_shear/rate.json."""
    base = os.environ.get("TAICHI_SHEAR_CACHE")
    if base:
        return Path(base) / "rate.json"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "taichi_shear" / "rate.json"


def _read() -> list:
    try:
        rows = json.loads(rate_file().read_text())["cases"]
        return [(float(w), float(s)) for w, s in rows if float(w) > 0 and float(s) > 0]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def record_rate(work: float, seconds: float):
    """Add one finished case's work and compute seconds to the record. Never fails a run: the
    record is a convenience (an unwritable cache is skipped)."""
    if not (work > 0 and seconds > 0):
        return
    rows = (_read() + [(work, seconds)])[-_KEEP:]
    path = rate_file()
    try:
        from ..results import atomic_write

        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"unit": f"band-nodes (N^{WORK_EXPONENT}) per second",
                           "cases": rows}) + "\n"
        atomic_write(path, lambda f: f.write(text.encode()))
    except OSError:
        pass


def measured_rate() -> float | None:
    """Band-nodes per second over the recorded cases (None without a record)."""
    rows = _read()
    if not rows:
        return None
    return sum(w for w, _ in rows) / sum(s for _, s in rows)


def scenario_cost(scenario) -> dict:
    """{"work": band-nodes of the lattice cases, "cases": their number, "rate": band-nodes per
    second or None, "seconds": the estimate or None}; the narrow model costs no band."""
    if scenario.model == "narrow":
        return {"work": 0.0, "cases": 0, "rate": None, "seconds": None}
    cases = scenario.cases()
    work = sum(case_work(c) for c in cases)
    rate = measured_rate()
    return {"work": work, "cases": len(cases), "rate": rate,
            "seconds": None if rate is None else work / rate}


def cost_text(cost: dict) -> str:
    """'estimated cost 3.1e+07 band-nodes, about 2.4 min at this machine's last measured rate'."""
    if not cost["cases"]:
        return "no lattice case (no bands to run)"
    text = f"estimated cost {cost['work']:.3g} band-nodes"
    if cost["seconds"] is None:
        return text + " (no rate measured on this machine yet: a run records one)"
    s = cost["seconds"]
    when = (f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min" if s < 7200
            else f"{s / 3600:.1f} h")
    return text + f", about {when} of compute at this machine's measured rate"
