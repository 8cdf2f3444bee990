"""Stencil convergence of the *fluctuating* zone: R_H, W_H and the open fraction.

    python benchmarks/zone_convergence.py [--bands N] [--replicas B] [--json OUT]

The narrow band (mu = 1) converges in the stencil (benchmarks/convergence.py); that does not
prove it for the fluctuating zone, whose bands are shaped by the disorder. This script runs
the fluctuating model at the paper's R/d = 100 with the default P(mu_eff) (lognormal, CV 0.25,
refreshed within xi = 1.3 grains) on a fixed set of physical cases, for 16, 32 and 48
neighbours, with the chain-of-grains move costs (the default) and the older endpoint costs,
and prints one Markdown table (the one in benchmarks/convergence.md). Every value carries its
jackknife stderr over replicas. Each finished row is appended to the JSON at once, and a rerun
with the same --json skips the rows already there (a killed run loses at most one row).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
import time
from pathlib import Path

#: (label, H/R, lam): free surface shallow and deep, a lid at lam = 1, the free-surface
#: crossover (open fraction near 1/2 with 32 neighbours, measured by a scan).
CASES = (
    ("free surface, H/R = 0.3", 0.3, math.inf),
    ("free surface, H/R = 0.6", 0.6, math.inf),
    ("lam = 1, H/R = 0.5", 0.5, 1.0),
    ("crossover: free surface, H/R = 0.73", 0.73, math.inf),
)
SETTINGS = (("grains", 16), ("grains", 32), ("grains", 48),
            ("endpoints", 16), ("endpoints", 32), ("endpoints", 48))


def measure(H_over_R, lam, move_cost, stencil, replicas, bands, burn_in, seed=1) -> dict:
    from taichi_shear import Case, simulate

    case = Case(H_over_R=H_over_R, lam=lam, R_over_d=100, stencil=stencil, move_cost=move_cost,
                replicas=replicas, bands=bands, burn_in=burn_in, seed=seed,
                accumulate=("omega",))
    r = simulate(case)
    est = lambda e: None if e is None else {"value": e.value, "stderr": e.stderr}  # noqa: E731
    return {"H_over_R": H_over_R, "lam": "inf" if math.isinf(lam) else lam,
            "move_cost": move_cost, "stencil": stencil, "replicas": replicas, "bands": bands,
            "burn_in": burn_in, "seed": seed, "R_H": est(r.R_H), "W_H": est(r.W_H),
            "fraction_open": est(r.fractions["open"]), "Omega_H0": est(r.Omega_H0),
            "seconds": r.seconds}


def _fmt(e, digits=4):
    if e is None:
        return "—"
    return f"{e['value']:.{digits}f} ± {e['stderr']:.{digits}f}"


def markdown(rows) -> str:
    lines = []
    for label, H, lam in CASES:
        lam_s = "inf" if math.isinf(lam) else lam
        lines += [f"#### {label}", "",
                  "| move cost | stencil | seed | R_H/R | W_H/R | open fraction | s |",
                  "|---|---|---|---|---|---|---|"]
        for mc, st in SETTINGS:
            # every seed measured for this setting (a second seed decides a close call)
            for r in (x for x in rows if (x["H_over_R"], x["lam"], x["move_cost"], x["stencil"])
                      == (H, lam_s, mc, st)):
                lines.append(f"| {mc} | {st} | {r.get('seed', 1)} | {_fmt(r['R_H'])} | "
                             f"{_fmt(r['W_H'])} | {_fmt(r['fraction_open'])} | "
                             f"{r['seconds']:.0f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bands", type=int, default=4000, help="bands per replica (default 4000)")
    ap.add_argument("--replicas", type=int, default=16, help="replicas (default 16)")
    ap.add_argument("--burn-in", type=int, default=200, help="bands discarded first (200)")
    ap.add_argument("--json", metavar="OUT", default="benchmarks/zone_convergence.json")
    ap.add_argument("--only", choices=("grains", "endpoints"), help="one move cost only")
    ap.add_argument("--stencils", type=int, nargs="+", help="these stencils only")
    ap.add_argument("--heights", type=float, nargs="+", help="the cases of these H/R only")
    ap.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    args = ap.parse_args(argv)

    from taichi_shear.model.engine.runtime import init_taichi

    init_taichi("cpu")
    out = Path(args.json)
    doc = json.loads(out.read_text()) if out.exists() else {"rows": []}
    command = " ".join(["python", "benchmarks/zone_convergence.py"]
                       + list(argv if argv is not None else sys.argv[1:]))
    # every command that added rows, in order (a second seed is a second command)
    doc["commands"] = doc.get("commands", [doc["command"]] if "command" in doc else []) + [command]
    doc.pop("command", None)
    doc.update(date=datetime.date.today().isoformat(), python=sys.version.split()[0],
               machine=platform.machine())
    t0 = time.perf_counter()
    for _, H, lam in CASES:
        for mc, st in SETTINGS:
            if (args.only and mc != args.only) or (args.stencils and st not in args.stencils) \
                    or (args.heights and H not in args.heights):
                continue
            key = (H, "inf" if math.isinf(lam) else lam, mc, st, args.replicas, args.bands,
                   args.seed)
            if any((r["H_over_R"], r["lam"], r["move_cost"], r["stencil"], r["replicas"],
                    r["bands"], r.get("seed", 1)) == key for r in doc["rows"]):
                continue
            doc["rows"].append(measure(H, lam, mc, st, args.replicas, args.bands, args.burn_in,
                                       seed=args.seed))
            tmp = out.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=1))
            tmp.replace(out)
            print(f"done {key} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(markdown(doc["rows"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
