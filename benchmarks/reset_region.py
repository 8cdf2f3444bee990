"""Can a band's repair touch fewer nodes? What the reset region is made of, measured.

After a refresh, the engine resets every node whose route ran through a strength that went
up (the invalid subtree) and settles it again. Two cheaper repairs would keep part of it:

* **keep**: a reset node keeps its old successor, with its value along it under the new
  weights, if no other move can beat that even at the neighbours' old (lower) values
  (processed from the targets outwards, so a successor's new value is known first);
* **provisional chain**: every reset node takes its value along its old successor chain (a
  real path, hence an upper bound), and only what the relaxation improves is settled again.

This script measures, band by band, how many reset nodes each idea would spare: the
fraction the keep test certifies, the fraction whose final value is below its provisional
chain value (those must be settled again anyway), and the fraction whose successor is the
same after the repair. Case default (32 neighbours, grain costs, lognormal CV 0.25, xi 1.3),
H/R 0.7, lam 1, one replica, f64, the engine's own phases (`BandEngine.advance_phase`).

    python benchmarks/reset_region.py            # R/d 100, 8 bands (~1 min)
    python benchmarks/reset_region.py --R 400 --bands 3

It measures the *former* engine (kept the exact cost-to-go and reset it after each refresh),
so it runs against a checkout of that engine, e.g.

    git worktree add /tmp/former c9a9ed6
    PYTHONPATH=/tmp/former python benchmarks/reset_region.py ...

(results and the commit in repair_leads.json; benchmarks/engine.md, "Tried, measured, not kept").
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from former_engine import inside as on_lattice, is_former_engine, move_cost, warmed_engine


def measure(R_over_d: int, bands: int, warm_up: int = 30, seed: int = 3) -> dict:
    lat, eng = warmed_engine(R_over_d, bands, warm_up, seed)
    j_top, moves = lat.j_top, lat.moves
    cost, inside = move_cost(lat), on_lattice(lat)

    rows = []
    eng.advance_phase("relax")
    for _ in range(bands):
        for phase in ("trace", "record", "refresh"):
            eng.advance_phase(phase)
        T_old = eng.T.to_numpy()[0].copy()
        succ_old = eng.succ.to_numpy()[0].copy()
        c = eng.c.to_numpy()[0]                         # the refreshed weights
        flag = eng.flag.to_numpy()[0]
        eng.advance_phase("invalidate")
        top = int(eng.ntop.to_numpy()[0])
        listed = eng.stack.to_numpy()[0, :top]
        reset = [(int(i), int(j)) for i, j in listed if not (i == 0 or j == j_top)]
        in_reset = set(reset)
        w0 = int(eng.work.to_numpy()[0, 0])
        for phase in ("requeue", "reseed", "relax"):
            eng.advance_phase(phase)
        settled = int(eng.work.to_numpy()[0, 0]) - w0
        T_new = eng.T.to_numpy()[0]
        succ_new = eng.succ.to_numpy()[0]
        T_split = T_new[lat.i_split, 0]
        # values along the old successors under the new weights, targets outwards (a node's
        # old value is above its successor's, so that order has every successor first)
        chain = T_old.copy()
        kept, failed = {}, set()
        for i, j in sorted(reset, key=lambda n: T_old[n]):
            m = int(succ_old[i, j])
            a, b, _ = moves[m]
            s = (i + a, j + b)
            chain[i, j] = cost(c, i, j, m) + chain[s]
            # keep: only if the successor was kept (or valid) and no other move beats it
            # even at the neighbours' old values, a lower bound for the reset ones
            if s in failed:
                failed.add((i, j))
                continue
            mine = cost(c, i, j, m) + kept.get(s, T_old[s])
            beaten = any(k != m and inside(i + a2, j + b2)
                         and cost(c, i, j, k) + T_old[i + a2, j + b2] < mine
                         for k, (a2, b2, _) in enumerate(moves))
            if beaten:
                failed.add((i, j))
            else:
                kept[(i, j)] = mine
        below_chain = sum(1 for n in reset if T_new[n] < chain[n] and T_new[n] < T_split)
        same_succ = sum(1 for n in reset if succ_new[n] == succ_old[n])
        rows.append({"band_grains": int(eng.path_len.to_numpy()[0]),
                     "increased": int(((flag & 3) == 1).sum()),
                     "decreased": int(((flag & 3) == 2).sum()),
                     "reset": len(reset), "settled": settled, "kept": len(kept),
                     "below_chain": below_chain, "same_successor": same_succ})
    total = {k: sum(r[k] for r in rows) for k in rows[0]}
    return {"R_over_d": R_over_d, "n_nodes": lat.n_nodes, "bands": bands, "per_band": rows,
            "mean": {k: v / bands for k, v in total.items()},
            "fraction_of_reset": {k: total[k] / total["reset"]
                                  for k in ("kept", "below_chain", "same_successor")}}


def main(argv=None) -> int:
    if not is_former_engine(__file__):
        return 2
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--R", type=int, default=100, help="R/d (default 100)")
    p.add_argument("--bands", type=int, default=8)
    p.add_argument("--json", help="also write the result here")
    args = p.parse_args(argv)
    out = measure(args.R, args.bands)
    mean, frac = out["mean"], out["fraction_of_reset"]
    print(f"R/d {out['R_over_d']} ({out['n_nodes']} nodes), {out['bands']} bands; per band: "
          f"{mean['band_grains']:.0f} band grains, {mean['increased']:.0f} increased and "
          f"{mean['decreased']:.0f} decreased weights, {mean['reset']:.0f} reset, "
          f"{mean['settled']:.0f} settled")
    print(f"of the reset nodes: keep test certifies {frac['kept']:.1%}, final value below the "
          f"provisional chain {frac['below_chain']:.1%}, same successor after the repair "
          f"{frac['same_successor']:.1%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
