"""The laws of a run made with the raw peak, refitted with R_H by the smoothed one.

    python benchmarks/refit_peak.py --errors SMOOTHED_RUN RAW_RUN ...

A run directory keeps the pooled omega of every case (cases/NNN.npz), so the smoothed R_H and
W_H of each case can be computed exactly from it (observables._peak_and_width). Their
jackknife stderrs cannot: the per-replica tallies are not kept. They are borrowed from the same
(H/R, lam) case of SMOOTHED_RUN, a run with the smoothed peak of a similar material, so the
fits' weights (and intervals) are approximate and only the parameters are printed. Check: with
RAW_RUN the raw-peak run of SMOOTHED_RUN's own scenario, the parameters are SMOOTHED_RUN's.
Needs the run directories' cases/ arrays, which benchmarks/calibration/ does not keep.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def refit(run: str, errors_from: str) -> dict:
    from taichi_shear.model.observables import _peak_and_width
    from taichi_shear.study.laws import fit_laws

    summary = json.load(open(f"{run}/summary.json"))
    ref = {(c["H_over_R"], str(c["lam"])): c
           for c in json.load(open(f"{errors_from}/summary.json"))["cases"]}
    for k, case in enumerate(summary["cases"]):
        omega_top = np.load(f"{run}/cases/{k:03d}.npz")["omega"][:, -1]
        pw = _peak_and_width(omega_top[:-1] - omega_top[1:], "smoothed")
        other = ref[(case["H_over_R"], str(case["lam"]))]
        if pw is None or other["R_H_over_R"] is None:
            case["R_H_over_R"] = case["W_H_over_R"] = None
            continue
        for key, value in (("R_H_over_R", pw[0]), ("W_H_over_R", pw[1])):
            case[key] = {"value": value / case["R_over_d"], "stderr": other[key]["stderr"]}
    fits = fit_laws(summary)
    p, w, a = fits["position"]["params"], fits["width"]["params"], fits["axial"]["params"]
    return {"a": p["a"], "b": p["b"], "c": p["c"], "beta": w["beta"], "alpha": a["alpha"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--errors", required=True, metavar="SMOOTHED_RUN",
                    help="run directory made with the smoothed peak, whose stderrs are borrowed")
    ap.add_argument("runs", nargs="+", metavar="RAW_RUN")
    args = ap.parse_args(argv)
    print("| run | a | b | c | beta | alpha |\n|---|---|---|---|---|---|")
    for run in args.runs:
        r = refit(run, args.errors)
        print(f"| {run} | " + " | ".join(f"{r[k]:.3f}" for k in ("a", "b", "c", "beta", "alpha"))
              + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
