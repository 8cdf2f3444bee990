"""The stencil's moves as Taichi functions: a move's cost and its lower bounds.

A move m from node u pays sum_k w[m, k] * c(u + cell[m, k]) (`mcoff`, `mcw`, `mnc`: the
grains it pays for as flat offsets (layout.py), their weights, and how many). Two tables make the loops over moves cheaper without changing
any result:

* two lower bounds of every move's cost, tried in turn before its grains are summed:
  - `mlb[m, 0] * G[u]`: `mlb[m, 0]` is the move's total weight (its length) and G[u] the
    smallest c any grain of any move from or to u can have (the smallest strength times the
    smallest (r/R)^2 p(h) s(h) within the stencil's reach; on the device G is infinite on the
    targets and the pad, layout.py);
  - `mlb[m, 1] * c(start) + mlb[m, 2] * c(end) + mlb[m, 3] * G[u]`: the move's two end grains
    exactly, its interior grains at the bound (`end_bound`). The ends are the whole move for
    the eight nearest moves and for the "endpoints" convention, and both of their c are at
    hand where the bound is used, so it costs two loads where the sum costs ~4 grains of 3.
  Every weight is shrunk by a safety margin far above rounding. A candidate g + cost (the
  search) or h(v) + cost (the repair) can only win if it does with the bound in place of the
  cost, so the grains of a move whose bound already loses are never summed: the same
  comparisons come out the same way, only fewer of them are made (`host_tables`);
* the interior crossers, flat: every (move, cell strictly between its ends) pair in the
  order (move, then cell along it) of the nested loop it replaces (`xm`, `xcell`).
"""
import math

import numpy as np
import taichi as ti

__all__ = ["stencil_funcs", "host_tables", "MAX_CELLS"]

#: Relative margin of the cost lower bound: rounding in f32 is ~1e-7, in f64 ~1e-16.
LOWER_BOUND_MARGIN = 1e-4

#: The most grains one move of any stencil pays for (48 neighbours: 8). The device's move
#: tables are flat, a row of MAX_CELLS per move (`mcoff`, `mcw`) and of 4 bound weights
#: (`mlb`), so a row starts at a compile-time multiple of m: no stride is loaded per move.
MAX_CELLS = 8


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
    """(is_target, edge_cost, end_bound) as ti.funcs for precision fp."""

    @ti.func
    def is_target(i, j, j_top):
        return i == 0 or j == j_top

    @ti.func
    def edge_cost(o, u, m, c: ti.template(), mcoff: ti.template(), mcw: ti.template(),
                  mnc: ti.template()):
        """Cost of move m from node u of the replica at offset o (layout.py): sum over the
        grains it pays for of weight * c. Every such grain lies in the box spanned by the
        move's ends, so it is in the lattice whenever both ends are."""
        cost = ti.cast(0.0, fp)
        for kc in range(mnc[m]):
            cost += mcw[MAX_CELLS * m + kc] * c[o + u + mcoff[MAX_CELLS * m + kc]]
        return cost

    @ti.func
    def move_cost(o, u, m, c_start, c_end, c: ti.template(), mcoff: ti.template(),
                  mcw: ti.template(), mnc: ti.template()):
        """`edge_cost` with the c of the move's two ends given (the callers have them at
        hand): a move's first grain is its start, its last its end (`Lattice.cells`), so only
        its interior grains are loaded, each under its own test (a fixed pattern per move,
        where a loop of varying length mispredicts its exit). The terms are added in the
        table's order, as `edge_cost` adds them: the same cost, bit for bit."""
        n = mnc[m]
        r = MAX_CELLS * m
        cost = mcw[r] * c_start
        for k in ti.static(range(1, MAX_CELLS - 1)):
            if k < n - 1:
                cost += mcw[r + k] * c[o + u + mcoff[r + k]]
        return cost + mcw[r + n - 1] * c_end

    return is_target, edge_cost, move_cost
