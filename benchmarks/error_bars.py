"""Are the error bars honest? The jackknife stderr of one run against the scatter over seeds.

    python benchmarks/error_bars.py [--seeds 48] [--json benchmarks/error_bars.json]

For each case below, the same Case is run with seeds 1 ... N (independent runs: a seed keys
every random draw) and, per observable, the standard deviation of the N values is divided by
the root-mean-square of their N jackknife stderrs. An honest error bar gives 1; with N = 48 the
sd itself is known to about +-10 %, and a jackknife over 6-8 replicas has heavier tails than a
normal error. The default P(mu_eff) (Case defaults) throughout. Rows are appended to the JSON
as they finish; a rerun skips them. tests/model/test_observables.py checks the first case on
every CI run.
"""
from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

#: (label, Case keywords): shallow and lidded at coarse grains (the CI test's case), a deeper
#: layer at a strong gravity, the paper's grain size, and a broad zone there.
CASES = (
    ("R/d 40, H/R 0.3, lam 1", dict(H_over_R=0.3, lam=1.0, R_over_d=40, replicas=6, bands=200,
                                    burn_in=50)),
    ("R/d 40, H/R 0.5, lam 100", dict(H_over_R=0.5, lam=100.0, R_over_d=40, replicas=6,
                                      bands=200, burn_in=50)),
    ("R/d 100, H/R 0.3, lam 1", dict(H_over_R=0.3, lam=1.0, R_over_d=100, replicas=6,
                                     bands=200, burn_in=50)),
    # a broad zone at the paper's grain size, sampled as accuracy 'standard' samples it
    ("R/d 100, H/R 0.6, lam inf, standard", dict(H_over_R=0.6, lam=float("inf"), R_over_d=100,
                                                 replicas=8, bands=500, burn_in=200)),
)
OBSERVABLES = ("R_H", "W_H")


def measure(kwargs: dict, seeds: int) -> dict:
    from taichi_shear import Case, simulate

    t0 = time.perf_counter()
    runs = [simulate(Case(**kwargs, seed=s, accumulate=("omega",))) for s in range(1, seeds + 1)]
    out = {"seconds": time.perf_counter() - t0}
    for name in OBSERVABLES:
        est = [getattr(r, name) for r in runs]
        values = np.array([e.value for e in est])
        errors = np.array([e.stderr for e in est])
        out[name] = {"mean": float(values.mean()), "sd_over_seeds": float(values.std(ddof=1)),
                     "rms_stderr": float(np.sqrt(np.mean(errors ** 2))),
                     "ratio": float(values.std(ddof=1) / np.sqrt(np.mean(errors ** 2)))}
    return out


def markdown(rows) -> str:
    lines = ["| case | R_H: sd over seeds / rms stderr | W_H: sd / rms stderr | seconds |",
             "|---|---|---|---|"]
    for r in rows:
        cells = [f"{r[n]['sd_over_seeds']:.4f} / {r[n]['rms_stderr']:.4f} = "
                 f"**{r[n]['ratio']:.2f}**" for n in OBSERVABLES]
        lines.append(f"| {r['case']} | {cells[0]} | {cells[1]} | {r['seconds']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=48)
    ap.add_argument("--json", default="benchmarks/error_bars.json")
    args = ap.parse_args(argv)
    path = Path(args.json)
    doc = json.loads(path.read_text()) if path.exists() else {
        "command": "python benchmarks/error_bars.py " + " ".join(argv or sys.argv[1:]),
        "date": datetime.date.today().isoformat(), "machine": platform.platform(),
        "seeds": args.seeds, "rows": []}
    done = {r["case"] for r in doc["rows"]}
    for label, kwargs in CASES:
        if label in done:
            continue
        row = {"case": label, **kwargs, **measure(kwargs, args.seeds)}
        doc["rows"].append(row)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(path)
        print(f"{label}: R_H {row['R_H']['ratio']:.2f}, W_H {row['W_H']['ratio']:.2f} "
              f"({row['seconds']:.0f} s)", flush=True)
    print(markdown(doc["rows"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
