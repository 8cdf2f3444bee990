"""The least an exact search over a lower bound must expand after a refresh, against the
grain size: is the engine's exponent its own, or the landscape's?

An A* search over a consistent lower bound h of the cost-to-go must expand every node x with
g(x) + h(x) < C* (g the exact cost from the split, C* the new band's cost): none of them can
be ruled out before it is. So the better h, the fewer nodes, and with the exact cost-to-go
only the band itself. The engine's h is what the earlier bands left. The best bound that
knowledge can give is the previous landscape's *exact* cost-to-go h_old, lowered where the
refresh lowered a weight until it is consistent again (the engine's repair does this to its
own h): h_rep, the greatest function below h_old that is consistent for the new weights. A
raise of h where weights went up needs the new landscape, which is what is being searched
(an incremental exact method such as LPA* or D* Lite, focused by the exact cost from the
split, processes about the nodes whose stale value falls below C*: the same set).

Band by band, on the engine's own landscape (replica 0 of a BandEngine, the Case default at
H/R 0.7, lam 1, f64, after `burn_in` bands), with scipy's Dijkstra on the reference graph:

* `floor`: nodes with g + h_rep <= C* (the A* floor over the repaired exact field), and
  `floor_strict`, those with g + h_rep < C*: every exact method that certifies the band with
  a kept lower bound must raise its bound on them (benchmarks/engine.md);
* `engine_set`: nodes with g + h <= C* for the engine's own h, and `expanded`, what its search
  did expand (the two agree up to ties: a check that the set is the right one), and
  `lowered`, the nodes its repair lowered after the band;
* `exact`: nodes with g + h_new <= C* for the new exact cost-to-go (the band's move ends, and
  ties);
* `changed`: nodes whose exact cost-to-go the refresh changed (what keeping the exact field
  up to date touches, unfocused).

If `floor` grows with the band's length L as fast as `expanded`, no A* over a better kept
bound can change the engine's exponent: it is set by how many routes nearly as cheap as the
band the landscape holds.

    python benchmarks/search_floor.py                  # R/d 50 100 200 400, 100 bands, seeds 1 2
    python benchmarks/search_floor.py --sizes 50 100 --bands 20 --seeds 3 --json out.json

Prints a row per seed and R/d and writes benchmarks/search_floor.json (with the command and
commit).
"""
from __future__ import annotations

import sys

import numpy as np

from band_sweep import study_engine, sweep

#: Relative tolerance of "<= C*": far above f64 rounding of a sum of ~1e3 terms, far below
#: the cost differences between routes.
TOL = 1e-9


class Fields:
    """Exact fields of one lattice's reference graph: cost from the split, cost-to-go, and the
    repaired bound h_rep (module docstring)."""

    def __init__(self, lattice):
        from scipy.sparse import csr_matrix

        from taichi_shear.model.reference import ReferenceGraph

        self.ref = ReferenceGraph(lattice)
        g = self.ref.graph
        n = lattice.n_nodes
        # the reversed graph, its weights taken from the forward graph's by a fixed permutation
        ids = csr_matrix((np.arange(1, g.nnz + 1, dtype=np.float64), g.indices, g.indptr),
                         shape=g.shape)
        rev = ids.T.tocsr()
        rev.sort_indices()
        self.perm = rev.data.astype(np.int64) - 1
        self.rev = rev
        # each graph plus one source node n with an edge to every node: the distance from n is
        # min over v of (that edge + the path from v), i.e. the repaired bound once the edge to
        # v weighs K + the old bound at v (`repaired`)
        self.rep = {"to targets": self._with_source(rev), "from split": self._with_source(g)}
        self.n = n
        self.targets = self.ref.targets
        self.source = self.ref.source
        self.is_target = np.zeros(n, dtype=bool)
        self.is_target[self.targets] = True

    @staticmethod
    def _with_source(base):
        from scipy.sparse import csr_matrix

        n = base.shape[0]
        indptr = np.concatenate([base.indptr, [base.nnz + n]])
        indices = np.concatenate([base.indices, np.arange(n)])
        return csr_matrix((np.ones(base.nnz + n), indices, indptr), shape=(n + 1, n + 1))

    def set_weights(self, c: np.ndarray):
        self.ref.set_node_weight(c)
        self.rev.data[:] = self.ref.graph.data[self.perm]

    def forward(self) -> np.ndarray:
        from scipy.sparse.csgraph import dijkstra

        return dijkstra(self.ref.graph, directed=True, indices=self.source)

    def cost_to_go(self) -> np.ndarray:
        from scipy.sparse.csgraph import dijkstra

        return dijkstra(self.rev, directed=True, indices=self.targets, min_only=True)

    def repaired(self, old: np.ndarray, direction: str = "to targets") -> np.ndarray:
        """The greatest function <= old that is consistent for the current weights: a bound
        of the cost to the targets (h(u) <= cost(u, v) + h(v)) or, "from split", of the cost
        from the split (g(v) <= g(u) + cost(u, v))."""
        from scipy.sparse.csgraph import dijkstra

        K = 1.0                       # > 0: every edge from the source a stored positive weight
        base = self.rev if direction == "to targets" else self.ref.graph
        rep = self.rep[direction]
        rep.data[:base.nnz] = base.data
        rep.data[base.nnz:] = K + np.where(np.isfinite(old), old, 1e300)
        d = dijkstra(rep, directed=True, indices=self.n)
        return np.minimum(d[:self.n] - K, old)


def below(g, h, c_star, is_target, strict=False) -> int:
    """Non-target nodes with g + h <= C* (the ones an A* over h expands, up to ties), or,
    strict, g + h < C* (the ones whose bound must rise before the band is certified)."""
    level = c_star * (1 - TOL) if strict else c_star * (1 + TOL)
    f = g + h
    return int(np.count_nonzero(((f < level) if strict else (f <= level)) & ~is_target))


def bidirectional_floor(g, h_new, h_rep, g_rep, c_star, is_target) -> int:
    """The least number of nodes a bidirectional search must expand (Eckerle, Chen,
    Sturtevant, Zilles and Holte 2017): with g and h_new the exact costs from the split and to
    the targets, and h_rep and g_rep the repaired bounds of each, a forward node u and a
    backward node v form a pair that must be split (one of them expanded) if g(u) + h_rep(u),
    h_new(v) + g_rep(v) and g(u) + h_new(v) are all below C*. Any front-to-end bidirectional
    search over these bounds expands a vertex cover of those pairs; the least cover of a
    bipartite graph is its largest matching (Koenig). Here a forward node's partners are the
    backward nodes with h_new below C* - g(u), nested sets, so a greedy matching in order of
    that threshold is a largest one."""
    level = c_star * (1 - TOL)
    fwd = (g + h_rep < level) & ~is_target
    bwd = h_new + g_rep < level
    thresholds = np.sort(level - g[fwd])       # u's partners: h_new(v) < threshold
    partners = np.sort(h_new[bwd])
    matched = 0
    for t in thresholds:
        if matched < len(partners) and partners[matched] < t:
            matched += 1
    return matched


def measure(R_over_d: int, bands: int, burn_in: int, seed: int = 1) -> dict:
    lat, eng = study_engine(R_over_d, bands, burn_in, seed)
    fields = Fields(lat)
    eng.advance(burn_in - 1)
    # the landscape before the last burn-in band's refresh: its exact cost-to-go is h_old
    c_prev = eng.fields()["c"][0]
    eng.advance(1)
    rows = []
    for _ in range(bands):
        f = eng.fields()
        c, h_engine = f["c"][0], f["h"][0].ravel()
        fields.set_weights(c_prev)
        h_old = fields.cost_to_go()
        g_old = fields.forward()
        fields.set_weights(c)
        g = fields.forward()
        c_star = float(g[fields.targets].min())
        h_new = fields.cost_to_go()
        h_rep = fields.repaired(h_old)
        g_rep = fields.repaired(g_old, "from split")
        eng.advance_phase("search")
        expanded = int(eng.n_expanded.to_numpy()[0])
        lowered_before = int(eng.work.to_numpy()[0, 1])
        for phase in ("trace", "record", "update", "refresh", "repair"):
            eng.advance_phase(phase)
        lowered = int(eng.work.to_numpy()[0, 1]) - lowered_before   # by this band's repair
        band_cost = float(eng.bcost.to_numpy()[0])           # what the band records
        t = fields.is_target
        rows.append({
            "floor": below(g, h_rep, c_star, t),
            "floor_strict": below(g, h_rep, c_star, t, strict=True),
            "floor_bidirectional": bidirectional_floor(g, h_new, h_rep, g_rep, c_star, t),
            "engine_set": below(g, h_engine, c_star, t), "expanded": expanded,
            "lowered": lowered, "exact": below(g, h_new, c_star, t),
            "band_move_ends": len(eng.last_move_ends(0)),
            "changed": int(np.count_nonzero(np.abs(h_new - h_old) > TOL * c_star)),
            "band_grains": len(eng.last_band(0)),
            # the engine's band cost against scipy's on the same weights (relative): 0 if
            # the landscape read back is the one the engine searched
            "band_cost_mismatch": abs(band_cost - c_star) / c_star,
            # how far below the band's cost the repaired exact bound at the split still is
            "split_gap_rep": (c_star - h_rep[fields.source]) / c_star})
        c_prev = c
    col = {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}
    out = {"R_over_d": R_over_d, "n_nodes": lat.n_nodes, "bands": bands, "burn_in": burn_in}
    out.update({k: float(v.mean()) for k, v in col.items() if k != "band_cost_mismatch"})
    out["band_cost_mismatch_max"] = float(col["band_cost_mismatch"].max())
    out["floor_over_expanded"] = float((col["floor"] / col["expanded"]).mean())
    out["engine_set_minus_expanded_max"] = float(np.abs(col["engine_set"] -
                                                        col["expanded"]).max())
    return out


KEYS = ("floor", "floor_strict", "floor_bidirectional", "engine_set", "expanded", "lowered",
        "exact", "changed")


def describe(r) -> str:
    return (f"band {r['band_grains']:4.0f} grains; floor {r['floor']:6.0f} (bidirectional "
            f"{r['floor_bidirectional']:5.0f}), engine's h {r['engine_set']:6.0f}, expanded "
            f"{r['expanded']:6.0f} (+ {r['lowered']:5.0f} lowered), exact {r['exact']:4.0f} "
            f"({r['band_move_ends']:4.0f} move ends), changed {r['changed']:7.0f}; "
            f"floor/expanded {r['floor_over_expanded']:.2f}, split gap "
            f"{r['split_gap_rep']:.4f}")


if __name__ == "__main__":
    sys.exit(sweep(sys.argv[1:], script=__file__, description=__doc__.split("\n")[0],
                   measure=measure, describe=describe, keys=KEYS, bands=100))
