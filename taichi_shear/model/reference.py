"""scipy baseline: the same band search with scipy.sparse.csgraph.dijkstra.

It is the exact reference the Taichi relaxation is tested against, and the baseline every
speed claim is a ratio to. The graph is built once per lattice (CSR), with the same move costs
(the grains each move pays for, `Lattice.cells`); a step only rewrites the edge weights from
the node weights (one sparse product), as a fair baseline would.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .lattice import Lattice

__all__ = ["ReferenceGraph"]


class ReferenceGraph:
    """CSR graph of a lattice; edges leave every non-target node along the stencil.

    Targets (top row, axis column) have no out-edges: a band ends on the first one.
    """

    def __init__(self, lattice: Lattice):
        self.lattice = lattice
        n_r, n_h = lattice.n_r, lattice.n_h
        ii, jj = np.meshgrid(np.arange(n_r), np.arange(n_h), indexing="ij")
        is_target = lattice.target_mask()
        src, dst, move = [], [], []
        for m, (a, b, _) in enumerate(lattice.moves):
            vi, vj = ii + a, jj + b
            ok = (vi >= 0) & (vi < n_r) & (vj >= 0) & (vj < n_h) & ~is_target
            src.append((ii * n_h + jj)[ok])
            dst.append((vi * n_h + vj)[ok])
            move.append(np.full(ok.sum(), m))
        src, dst, move = map(np.concatenate, (src, dst, move))
        order = np.lexsort((dst, src))
        self.src, self.dst, self.move = src[order], dst[order], move[order]
        self.graph = csr_matrix((np.ones(len(self.src)), (self.src, self.dst)),
                                shape=(lattice.n_nodes, lattice.n_nodes))
        self.graph.sort_indices()
        # csr_matrix sums duplicates and sorts; our (src, dst) pairs are unique and lexsorted,
        # so self.graph.data lines up with self.src.
        assert self.graph.nnz == len(self.src)
        # Edge weights are linear in the node weights: w = A c, A[e, grain] = the length of
        # edge e inside that grain (its two ends with half its length each, for "endpoints").
        rows, cols, vals = [], [], []
        si, sj = self.src // n_h, self.src % n_h
        for m, cells in enumerate(lattice.cells):
            edges = np.flatnonzero(self.move == m)
            for di, dj, w in cells:
                rows.append(edges)
                cols.append((si[edges] + di) * n_h + (sj[edges] + dj))
                vals.append(np.full(len(edges), w))
        self.edge_from_node = csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(len(self.src), lattice.n_nodes))
        self.targets = np.flatnonzero(is_target.ravel())
        self.source = lattice.i_split * n_h + 0

    def set_node_weight(self, c: np.ndarray):
        """Rewrite every edge weight from node weights c of shape (n_r, n_h)."""
        self.graph.data[:] = self.edge_from_node @ c.ravel()

    def band(self):
        """Minimal band for the current weights.

        Returns:
            (cost, nodes) with nodes an (n, 2) int array of the move endpoints (i, j) from the
            split to the target; `lattice.expand(nodes)` gives the band's grains.
        """
        dist, pred = dijkstra(self.graph, directed=True, indices=self.source,
                              return_predecessors=True)
        end = self.targets[np.argmin(dist[self.targets])]
        chain = [end]
        while chain[-1] != self.source:
            chain.append(pred[chain[-1]])
        chain = np.array(chain[::-1])
        n_h = self.lattice.n_h
        return float(dist[end]), np.stack([chain // n_h, chain % n_h], axis=1)
