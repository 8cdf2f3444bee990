"""The stencil's moves as Taichi functions: a move's cost, and a node's best move.

A move m from node u pays sum_k w[m, k] * c(u + cell[m, k]) (`mcell`, `mcw`, `mnc`: the
grains it pays for, padded). Two tables make the loops over moves cheaper without changing
any result:

* two lower bounds of every move's cost, tried in turn before its grains are summed:
  - `mlb[m, 0] * G[u]`: `mlb[m, 0]` is the move's total weight (its length) and G[u] the
    smallest c any grain of any move from or to u can have (the smallest strength times the
    smallest (r/R)^2 p(h) s(h) within the stencil's reach);
  - `mlb[m, 1] * c(start) + mlb[m, 2] * c(end) + mlb[m, 3] * G[u]`: the move's two end grains
    exactly, its interior grains at the bound (`end_bound`). The ends are the whole move for
    the eight nearest moves and for the "endpoints" convention, and both of their c are at
    hand where the bound is used, so it costs two loads where the sum costs ~4 grains of 3.
  Every weight is shrunk by a safety margin far above rounding. A candidate T[v] + cost can
  only win if T[v] + bound does, so the grains of a move whose bound already loses are
  never summed: the same comparisons come out the same way, only fewer of them are made
  (`host_tables`); in the relaxation 4 of 5 summed moves used to lose;
* the interior crossers, flat: every (move, cell strictly between its ends) pair in the
  order (move, then cell along it) of the nested loop it replaces (`xm`, `xcell`).
"""
import math

import numpy as np
import taichi as ti

__all__ = ["stencil_funcs", "host_tables"]

#: Relative margin of the cost lower bound: rounding in f32 is ~1e-7, in f64 ~1e-16.
LOWER_BOUND_MARGIN = 1e-4


def host_tables(lattice, qmin: float):
    """The NumPy tables of the module docstring: (mlb (n_moves, 4): the weights of the
    bounds [length, first grain, last grain, interior grains], G (n_r, n_h), xm (n_x + 1,)
    with a -1 sentinel at the end, xcell (n_x + 1, 2)), float64 / int32."""
    mlb = np.array([(sum(w for _, _, w in cells), cells[0][2], cells[-1][2],
                     sum(w for _, _, w in cells[1:-1])) for cells in lattice.cells])
    mlb *= 1.0 - LOWER_BOUND_MARGIN
    reach = max(max(abs(di), abs(dj)) for cells in lattice.cells for di, dj, _ in cells)

    def window_min(values):
        v = np.maximum(np.asarray(values, dtype=np.float64), 0.0)
        n = len(v)
        return np.array([v[max(0, k - reach):min(n, k + reach + 1)].min() for k in range(n)])

    G = np.outer(window_min(lattice.radial_weight), window_min(lattice.row_factor))
    G *= max(float(qmin), 0.0) * (1.0 - LOWER_BOUND_MARGIN)
    cross = [(m, di, dj) for m, cells in enumerate(lattice.cells)
             for di, dj, _ in cells[1:-1]]
    xm = np.array([m for m, _, _ in cross] + [-1], dtype=np.int32)
    xcell = np.array([(di, dj) for _, di, dj in cross] + [(0, 0)], dtype=np.int32)
    assert math.isfinite(G.sum())
    return mlb, G, xm, xcell.reshape(-1, 2)


def stencil_funcs(fp):
    """(is_target, edge_cost, end_bound, best_out, set_succ) as ti.funcs for precision fp."""
    INF = float("inf")

    @ti.func
    def set_succ(b, i, j, m, succ: ti.template(), child: ti.template(), mstep: ti.template()):
        """succ[b, i, j] = m (-1: none), keeping the children masks exact: bit m of
        child[b, v] is set iff the node v - mstep[m] has successor move m. The invalidation
        walk then reads a node's children (one on average) from its mask instead of testing
        the successor of each of its stencil's predecessors."""
        old = succ[b, i, j]
        if old >= 0:
            child[b, i + mstep[old, 0], j + mstep[old, 1]] &= ~(ti.i64(1) << ti.cast(old, ti.i64))
        if m >= 0:
            child[b, i + mstep[m, 0], j + mstep[m, 1]] |= ti.i64(1) << ti.cast(m, ti.i64)
        succ[b, i, j] = m

    @ti.func
    def is_target(i, j, j_top):
        return i == 0 or j == j_top

    @ti.func
    def edge_cost(b, i, j, m, c: ti.template(), mcell: ti.template(), mcw: ti.template(),
                  mnc: ti.template()):
        """Cost of move m from node (i, j): sum over the grains it pays for of weight * c.
        Every such grain lies in the box spanned by the move's ends, so it is in the lattice
        whenever both ends are."""
        cost = ti.cast(0.0, fp)
        for kc in range(mnc[m]):
            cost += mcw[m, kc] * c[b, i + mcell[m, kc, 0], j + mcell[m, kc, 1]]
        return cost

    @ti.func
    def end_bound(m, c_start, c_end, g, mlb: ti.template()):
        """The second lower bound of move m's cost (module docstring)."""
        return mlb[m, 1] * c_start + mlb[m, 2] * c_end + mlb[m, 3] * g

    @ti.func
    def best_out(b, i, j, best0, skip_reset: ti.template(), c: ti.template(), T: ti.template(),
                 flag: ti.template(), mstep: ti.template(), mcell: ti.template(),
                 mcw: ti.template(), mnc: ti.template(), mlb: ti.template(), G: ti.template(),
                 n_r, n_h):
        """min over stencil moves of edge cost + T(neighbour) if below best0, and the first
        move (in stencil order) reaching it; -1 if none is below best0. With skip_reset, the
        neighbours flagged reset (bit 8 of flag) are left out: queued, they relax this node
        when they settle."""
        best = ti.cast(best0, fp)
        arg = -1
        g = G[i, j]
        cu = c[b, i, j]
        for m in range(mstep.shape[0]):
            vi = i + mstep[m, 0]
            vj = j + mstep[m, 1]
            # costs are >= their bounds: a neighbour whose T plus a bound already loses
            # cannot win, and its move's grains need not be summed (the same result)
            if 0 <= vi < n_r and 0 <= vj < n_h and T[b, vi, vj] + mlb[m, 0] * g < best:
                if ti.static(not skip_reset) or (flag[b, vi, vj] & 8) == 0:
                    if T[b, vi, vj] + end_bound(m, cu, c[b, vi, vj], g, mlb) < best:
                        cand = T[b, vi, vj] + edge_cost(b, i, j, m, c, mcell, mcw, mnc)
                        if cand < best:
                            best = cand
                            arg = m
        return best, arg

    return is_target, edge_cost, end_bound, best_out, set_succ
