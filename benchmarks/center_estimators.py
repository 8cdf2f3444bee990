"""Which estimator of the zone's centre R_H has honest error bars on a broad zone?

    python benchmarks/center_estimators.py [--seeds 24] [--json benchmarks/center_estimators.json]

R_H is where the sampled shear-rate profile s(r) = -d omega/dr at the top peaks. Located by the
raw argmax (with a parabolic refinement), on the broad zone of the calibrated P(mu_eff) it
jumps between neighbouring maxima, and the jackknife over replicas, known to fail for
non-smooth statistics, does not see it (benchmarks/tradeoff.md). This script runs one case
(free surface, H/R = 0.6, R/d = 100, accuracy 'standard': 8 x 500 bands) with seeds 1 ... N and
computes, from the same tallies, the raw argmax and smooth alternatives:

* argmax: the former R_H (`sampling.peak: raw`);
* smoothed argmax: today's R_H (`sampling.peak: smoothed`), the argmax of s convolved with a
  Gaussian of standard deviation W/2 (W the zone's width, at least one grain), refined by a
  parabola;
* half-maximum fit: a least-squares parabola through every point with s >= s_max / 2, its vertex;
* median: where omega(r) crosses 1/2 (the centre of an error-function fit to omega, as
  Fenistein and van Hecke located the zone), by linear interpolation.

Per estimator: the mean over seeds, the sd over seeds, the rms jackknife stderr and their
ratio (1 for honest error bars). The seeds are independent runs, so the sd is the truth.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

CASE = dict(H_over_R=0.6, lam=math.inf, R_over_d=100, replicas=8, bands=500, burn_in=200)


def _profile(total, n_bands):
    omega = total / (2.0 * n_bands)           # omega on the top row, from counts in halves
    return omega, omega[:-1] - omega[1:]      # s at x = i + 1/2


def argmax(omega, s):
    """The former R_H: the model's raw peak finder (argmax refined by a parabola)."""
    from taichi_shear.model.observables import _peak_and_width

    return _peak_and_width(s, "raw")[0]


def smoothed_argmax(omega, s):
    """Today's R_H: the model's smoothed peak (observables.smoothed_profile, then the parabola)."""
    from taichi_shear.model.observables import _peak_and_width

    return _peak_and_width(s, "smoothed")[0]


def half_max_fit(omega, s):
    xs = np.arange(len(s)) + 0.5
    keep = s >= 0.5 * s.max()
    if keep.sum() < 3:
        return argmax(omega, s)
    a, b, _ = np.polyfit(xs[keep], s[keep], 2)
    return -b / (2 * a) if a < 0 else argmax(omega, s)


def median(omega, s):
    # omega falls from ~1 (rotating side, small r) to 0: the first i with omega_i < 1/2
    i = int(np.argmax(omega < 0.5))
    if i == 0:
        return 0.0
    return (i - 1) + (omega[i - 1] - 0.5) / (omega[i - 1] - omega[i])


ESTIMATORS = {"argmax": argmax, "smoothed argmax": smoothed_argmax,
              "half-maximum fit": half_max_fit, "median (omega = 1/2)": median}


def run(seeds: int) -> dict:
    from taichi_shear import Case, simulate
    from taichi_shear.model.observables import jackknife

    per_seed = {name: [] for name in ESTIMATORS}
    for seed in range(1, seeds + 1):
        r = simulate(Case(**CASE, seed=seed, accumulate=("omega",)))
        j = r.omega_halves.shape[2] - 1
        B = r.omega_halves.shape[0]
        per = np.concatenate([r.omega_halves[:, :, j].astype(np.float64),
                              np.full((B, 1), r.n_bands)], axis=1)
        for name, f in ESTIMATORS.items():
            def stat(total, f=f):
                return f(*_profile(total[:-1], total[-1])) / CASE["R_over_d"]
            est = jackknife(stat, per)
            per_seed[name].append((est.value, est.stderr))
        print(f"seed {seed}: " + ", ".join(f"{n} {v[-1][0]:.4f} ± {v[-1][1]:.4f}"
                                           for n, v in per_seed.items()), flush=True)
    out = {}
    for name, vals in per_seed.items():
        v = np.array([a for a, _ in vals])
        e = np.array([b for _, b in vals])
        out[name] = {"mean": float(v.mean()), "sd_over_seeds": float(v.std(ddof=1)),
                     "rms_stderr": float(np.sqrt(np.mean(e ** 2))),
                     "ratio": float(v.std(ddof=1) / np.sqrt(np.mean(e ** 2)))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--json", default="benchmarks/center_estimators.json")
    args = ap.parse_args(argv)
    result = run(args.seeds)
    doc = {"command": "python benchmarks/center_estimators.py " + " ".join(argv or sys.argv[1:]),
           "case": {k: ("inf" if isinstance(v, float) and math.isinf(v) else v)
                    for k, v in CASE.items()}, "seeds": args.seeds, "estimators": result}
    Path(args.json).write_text(json.dumps(doc, indent=1))
    print("| estimator | mean R_H/R | sd over seeds | rms jackknife stderr | sd / stderr |")
    print("|---|---|---|---|---|")
    for name, r in result.items():
        print(f"| {name} | {r['mean']:.4f} | {r['sd_over_seeds']:.4f} | {r['rms_stderr']:.4f} | "
              f"**{r['ratio']:.2f}** |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
