"""The stencil's moves as Taichi functions: a move's cost, and the table of its crossers.

A move m from node u pays sum_k w[m, k] * c(u + cell[m, k]) (`mcoff`, `mcw`, `mnc`: the
grains it pays for as flat offsets (layout.py), their weights, and how many). Its first grain
is its start and its last its end (`Lattice.cells`; the engine checks it), and the callers
have the c of both at hand, so `move_cost` takes them and loads only the grains in between.

The repair also needs, for a grain, every move that crosses it between its ends: the flat
table of interior crossers (`crossers`), every (move, cell strictly between its ends) pair in
the order (move, then cell along it) of the nested loop it replaces (`xm`, `xcell`).

No lower bound of a move's cost is tested before its grains are summed (benchmarks/engine.md):
with the end grains at hand the sum itself is about as cheap as the bounds, and the bounds
cost more than they saved.
"""
import numpy as np
import taichi as ti

from .layout import MAX_CELLS

__all__ = ["stencil_funcs", "crossers", "MAX_CELLS"]


def crossers(lattice):
    """The interior crossers table of the module docstring: (xm (n_x + 1,) int32 with a -1
    sentinel at the end, xcell (n_x + 1, 2) int32)."""
    cross = [(m, di, dj) for m, cells in enumerate(lattice.cells)
             for di, dj, _ in cells[1:-1]]
    xm = np.array([m for m, _, _ in cross] + [-1], dtype=np.int32)
    xcell = np.array([(di, dj) for _, di, dj in cross] + [(0, 0)], dtype=np.int32)
    return xm, xcell.reshape(-1, 2)


def stencil_funcs(fp):
    """(is_target, move_cost) as ti.funcs for precision fp."""

    @ti.func
    def is_target(i, j, j_top):
        return i == 0 or j == j_top

    @ti.func
    def move_cost(o, u, m, c_start, c_end, c: ti.template(), mcoff: ti.template(),
                  mcw: ti.template(), mnc: ti.template()):
        """Cost of move m from node u of the replica at offset o (layout.py), given the c of
        its start and its end: sum over the grains it pays for of weight * c, added in the
        table's order. Its interior grains are loaded each under its own compile-time test
        (a fixed pattern per move, where a loop of varying length mispredicts its exit).
        Every grain lies in the box spanned by the move's ends, so it is in the lattice
        whenever both ends are."""
        n = mnc[m]
        r = MAX_CELLS * m
        cost = mcw[r] * c_start
        for k in ti.static(range(1, MAX_CELLS - 1)):
            if k < n - 1:
                cost += mcw[r + k] * c[o + u + mcoff[r + k]]
        return cost + mcw[r + n - 1] * c_end

    return is_target, move_cost
