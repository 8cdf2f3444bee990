"""What the band-by-band studies of the engine's work share (search_fan.py, search_floor.py):
their setting, and the sweep over seeds and R/d that prints a row per size, fits how each
count grows, and writes the json.

The setting: the Case default (32 neighbours, grain costs, lognormal CV 0.25, xi 1.3) at
H/R 0.7, lam 1, f64; one engine of 2 replicas without maps, of which replica 0 is measured.
The growth of a count is the slope of its log against the log of the band's length L (from
the first size to the last) and, when R/d 100 and 400 are both run, against the lattice's
node count N between them: the span over which time per band was asked to grow no faster
than N^0.6.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

HERE = Path(__file__).resolve().parent


def study_engine(R_over_d: int, bands: int, burn_in: int, seed: int):
    """(lattice, BandEngine) of the studies' setting (module docstring)."""
    from taichi_shear.model.case import Case
    from taichi_shear.model.engine.band_engine import BandEngine

    case = Case(H_over_R=0.7, lam=1.0, R_over_d=R_over_d)
    lat = case.lattice()
    eng = BandEngine(lat, case.strengths(), 2, bands, burn_in, case.radius, seed, "f64",
                     want_occurrence=False, want_omega=False)
    return lat, eng


def slope(rows, key, against="band_grains"):
    """Slope of log key against log of `against` (the band's length in grains, or the node
    count), first row to last."""
    a, b = rows[0], rows[-1]
    return float(np.log(b[key] / a[key]) / np.log(b[against] / a[against]))


def sweep(argv, *, script: str, description: str, measure, describe, keys,
          bands: int) -> int:
    """The command line of a study: `measure(R_over_d, bands, burn_in, seed)` -> a row (with
    "R_over_d", "n_nodes" and "band_grains") for every seed and size, each printed as
    `describe(row)`; the growth of every count in `keys`; everything in benchmarks/<script
    name>.json unless --json says where, with the command and the commit."""
    name = Path(script).stem
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 200, 400])
    ap.add_argument("--bands", type=int, default=bands)
    ap.add_argument("--burn-in", type=int, default=200)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", default=str(HERE / f"{name}.json"))
    args = ap.parse_args(argv)

    from taichi_shear.model.engine.runtime import init_taichi

    init_taichi("cpu", 1)
    out = {"command": " ".join([f"python benchmarks/{name}.py", *(argv or sys.argv[1:])]),
           "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE,
                                    capture_output=True, text=True).stdout.strip(),
           "seeds": {}}
    for seed in args.seeds:
        rows = []
        for R in args.sizes:
            r = measure(R, args.bands, args.burn_in, seed)
            rows.append(r)
            print(f"seed {seed}, R/d {R:4d}: {describe(r)}", flush=True)
        entry = {"rows": rows}
        if len(rows) >= 2:
            entry["exponents_vs_band_length"] = {k: slope(rows, k) for k in keys}
            print(f"seed {seed}, against the band's length L:",
                  {k: round(v, 2) for k, v in entry["exponents_vs_band_length"].items()})
        by = {r["R_over_d"]: r for r in rows}
        if 100 in by and 400 in by:
            pair = [by[100], by[400]]
            entry["exponents_vs_nodes_100_400"] = {k: slope(pair, k, "n_nodes") for k in keys}
            print(f"seed {seed}, against the node count N from R/d 100 to 400:",
                  {k: round(v, 2) for k, v in entry["exponents_vs_nodes_100_400"].items()})
        out["seeds"][str(seed)] = entry
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0
