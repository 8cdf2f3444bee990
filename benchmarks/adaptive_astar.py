"""A lead for the engine, measured in Python: a forward A* search per band with an adaptive
lower-bound field, against the engine's bands.

The engine keeps the exact cost-to-go T below the split and, after each refresh, resets and
settles again every node whose route ran through a strength that went up (~870 nodes per
band at R/d 100, ~7000 at 400, `reset_region.py`). Generalized Adaptive A* (Sun, Koenig and
Yeoh 2008) keeps instead a *consistent lower bound* h of the cost-to-go, and finds each band
by an A* search from the split:

1. search: A* from the split with heuristic h, until the first target is popped (the band);
2. adaptive update: every expanded node x gets h(x) = C* - g(x) (C* the band's cost, g the
   search's cost from the split), which stays a consistent lower bound;
3. refresh; a strength that went up leaves h consistent; one that went down can break it on
   the moves that pay for that grain, and the consistency repair lowers h there and
   propagates the lowering to predecessors (a Dijkstra over the lowered nodes only).

This script runs that scheme in pure Python beside a BandEngine with the same seed (the
engine provides the weights band after band), checks that every band it finds is the
engine's, and counts its work: nodes expanded by the search, nodes lowered by the repair,
and moves checked (each an edge cost here; the kernels would prune most of them with the
cost bounds of stencil.py). Case default (32 neighbours, grain costs, lognormal CV 0.25,
xi 1.3), H/R 0.7, lam 1, one replica, f64. The search and the repair are plain heapq code,
minutes per run: it measures work, not speed.

    python benchmarks/adaptive_astar.py --R 100 --bands 60
    python benchmarks/adaptive_astar.py --R 200 --bands 40 --json out.json

It measures the *former* engine (kept the exact cost-to-go and reset it after each refresh),
so it runs against a checkout of that engine, e.g.

    git worktree add /tmp/former c9a9ed6
    PYTHONPATH=/tmp/former python benchmarks/adaptive_astar.py ...

(results and the commit in repair_leads.json; benchmarks/engine.md, "Changes kept").
"""
from __future__ import annotations

import argparse
import heapq
import json
import sys

import numpy as np

from former_engine import inside as on_lattice, is_former_engine, move_cost, warmed_engine


def measure(R_over_d: int, bands: int, warm_up: int = 30, seed: int = 3) -> dict:
    from scipy.sparse.csgraph import dijkstra

    from taichi_shear.model.reference import ReferenceGraph

    lat, eng = warmed_engine(R_over_d, bands, warm_up, seed)
    n_r, n_h, j_top = lat.n_r, lat.n_h, lat.j_top
    moves = [(a, b) for a, b, _ in lat.moves]
    cells = lat.cells
    cost, inside = move_cost(lat), on_lattice(lat)

    def is_target(i, j):
        return i == 0 or j == j_top

    # h starts exact: the cost-to-go under the current weights, from every target
    ref = ReferenceGraph(lat)
    ref.set_node_weight(eng.c.to_numpy()[0])
    h = dijkstra(ref.graph.T.tocsr(), directed=True, indices=ref.targets,
                 min_only=True).reshape(n_r, n_h)
    # the moves that pay for a grain: (start relative to the grain, move)
    payers = [(-di, -dj, m) for m, cl in enumerate(cells) for di, dj, _ in cl]
    split = (lat.i_split, 0)
    rows = []
    for _ in range(bands):
        c = eng.c.to_numpy()[0]
        # 1. A* from the split
        g, pred, closed = {split: 0.0}, {}, []
        done = set()
        heap = [(h[split], 0.0, split)]
        checked = 0
        while True:
            _, gx, x = heapq.heappop(heap)
            if x in done or gx > g[x]:
                continue
            if is_target(*x):
                goal = x
                break
            done.add(x)
            closed.append(x)
            for m, (a, b) in enumerate(moves):
                v = (x[0] + a, x[1] + b)
                if inside(*v) and v not in done:
                    checked += 1
                    gv = gx + cost(c, x[0], x[1], m)
                    if gv < g.get(v, np.inf):
                        g[v], pred[v] = gv, x
                        heapq.heappush(heap, (gv + h[v], gv, v))
        chain = [goal]
        while chain[-1] != split:
            chain.append(pred[chain[-1]])
        chain = np.array(chain[::-1])
        eng.advance_phase("relax")
        eng.advance_phase("trace")
        same = bool(np.array_equal(lat.expand(chain), eng.last_band(0)))
        # 2. adaptive update
        c_star = g[goal]
        for x in closed:
            h[x] = max(h[x], c_star - g[x])
        # 3. refresh, then the consistency repair where weights went down
        eng.advance_phase("record")
        eng.advance_phase("refresh")
        c = eng.c.to_numpy()[0]
        lowered = []
        decreased = np.argwhere((eng.flag.to_numpy()[0] & 3) == 2)
        pairs = {(q[0] + oi, q[1] + oj, m) for q in decreased for oi, oj, m in payers}
        for ui, uj, m in pairs:
            a, b = moves[m]
            if inside(ui, uj) and inside(ui + a, uj + b) and not is_target(ui, uj):
                checked += 1
                w = cost(c, ui, uj, m) + h[ui + a, uj + b]
                if h[ui, uj] > w:
                    h[ui, uj] = w
                    heapq.heappush(lowered, (w, (ui, uj)))
        n_lowered = 0
        while lowered:
            hu, u = heapq.heappop(lowered)
            if hu > h[u]:
                continue
            n_lowered += 1
            for m, (a, b) in enumerate(moves):
                p = (u[0] - a, u[1] - b)
                if inside(*p) and not is_target(*p):
                    checked += 1
                    w = cost(c, p[0], p[1], m) + hu
                    if h[p] > w:
                        h[p] = w
                        heapq.heappush(lowered, (w, p))
        w0 = eng.work.to_numpy()[0].copy()
        for phase in ("invalidate", "requeue", "reseed"):
            eng.advance_phase(phase)
        rows.append({"same_band": same, "expanded": len(closed), "lowered": n_lowered,
                     "moves_checked": checked,
                     "engine_reset": int(eng.work.to_numpy()[0, 1] - w0[1])})
    last = rows[len(rows) // 2:]          # after the lower bound has settled in
    mean = {k: float(np.mean([r[k] for r in last])) for k in ("expanded", "lowered",
                                                               "moves_checked",
                                                               "engine_reset")}
    return {"R_over_d": R_over_d, "n_nodes": lat.n_nodes, "bands": bands,
            "same_bands": sum(r["same_band"] for r in rows), "per_band": rows,
            "mean_second_half": mean}


def main(argv=None) -> int:
    if not is_former_engine(__file__):
        return 2
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--R", type=int, default=100, help="R/d (default 100)")
    p.add_argument("--bands", type=int, default=60)
    p.add_argument("--json", help="also write the result here")
    args = p.parse_args(argv)
    out = measure(args.R, args.bands)
    m = out["mean_second_half"]
    print(f"R/d {out['R_over_d']} ({out['n_nodes']} nodes): {out['same_bands']} of "
          f"{out['bands']} bands equal the engine's; per band (second half): "
          f"{m['expanded']:.0f} expanded, {m['lowered']:.0f} lowered, "
          f"{m['moves_checked']:.0f} moves checked; the engine resets {m['engine_reset']:.0f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0 if out["same_bands"] == out["bands"] else 1


if __name__ == "__main__":
    sys.exit(main())
