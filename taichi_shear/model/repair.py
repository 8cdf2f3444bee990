"""Step 6 of a band (kernels.py): keep h a consistent lower bound after a refresh.

A weight that went up leaves every h(u) <= cost(u, m) + h(u + m) true. A weight that went
down can break it, but only on the moves that pay for that grain: the moves that start on
it, end on it, or cross it between their ends (the crossers table). `repair` tests those,
lowers h(u) to cost + h(v) where it is broken, and propagates: a node whose h was lowered
can break the moves into it, so its predecessors are tested in turn, in increasing order of
h (label-setting with the heap, as a Dijkstra over the lowered nodes only). It ends when
nothing is broken: h is consistent again. `lower_from` is also how the engine starts: from
h = infinity with every target at 0 it is a Dijkstra from the targets, and h is then the
exact cost-to-go.

Built per precision by `repair_funcs`, from the heap's and the stencil's functions.
"""
import taichi as ti

__all__ = ["repair_funcs"]


def repair_funcs(fp, heap_set, heap_pop, is_target, edge_cost, end_bound):
    """(lower_from, repair) as ti.funcs for precision fp."""

    @ti.func
    def lower(b, ui, uj, m, vi, vj, c: ti.template(), h: ti.template(),
              mcell: ti.template(), mcw: ti.template(), mnc: ti.template(),
              mlb: ti.template(), G: ti.template(), hkey: ti.template(), hnode: ti.template(),
              hpos: ti.template(), hsize: ti.template(), n_h, j_top):
        """h(u) = min(h(u), cost(u, m) + h(v)) for the move m from u to v (both inside the
        lattice), queueing u if it fell; the cost's grains are summed only if its bounds
        do not already show the move cannot lower h(u)."""
        hv = h[b, vi, vj]
        hu = h[b, ui, uj]
        gb = G[ui, uj]
        if not is_target(ui, uj, j_top) and hv + mlb[m, 0] * gb < hu \
                and hv + end_bound(m, c[b, ui, uj], c[b, vi, vj], gb, mlb) < hu:
            w = hv + edge_cost(b, ui, uj, m, c, mcell, mcw, mnc)
            if w < hu:
                h[b, ui, uj] = w
                heap_set(b, ui * n_h + uj, w, hkey, hnode, hpos, hsize)

    @ti.func
    def lower_from(b, c: ti.template(), h: ti.template(), mstep: ti.template(),
                   mcell: ti.template(), mcw: ti.template(), mnc: ti.template(),
                   mlb: ti.template(), G: ti.template(), hkey: ti.template(),
                   hnode: ti.template(), hpos: ti.template(), hsize: ti.template(),
                   n_r, n_h, j_top):
        """Pop the queued nodes in increasing h and test the moves into each (module
        docstring) until the queue is empty. Returns the number of nodes popped."""
        n_popped = 0
        while hsize[b] > 0:
            x = heap_pop(b, hkey, hnode, hpos, hsize)
            n_popped += 1
            xi = x // n_h
            xj = x % n_h
            for m in range(mstep.shape[0]):
                yi = xi - mstep[m, 0]
                yj = xj - mstep[m, 1]
                if 0 <= yi < n_r and 0 <= yj < n_h:
                    lower(b, yi, yj, m, xi, xj, c, h, mcell, mcw, mnc, mlb, G, hkey, hnode,
                          hpos, hsize, n_h, j_top)
        return n_popped

    @ti.func
    def repair(b, path: ti.template(), path_len: ti.template(), offsets: ti.template(),
               flag: ti.template(), c: ti.template(), h: ti.template(), mstep: ti.template(),
               mcell: ti.template(), mcw: ti.template(), mnc: ti.template(),
               mlb: ti.template(), G: ti.template(), xm: ti.template(), xcell: ti.template(),
               hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
               hsize: ti.template(), n_r, n_h, j_top):
        """6. Test every move that pays for a grain whose weight went down (flag 2; bits 16
        and 32: done, for a grain within xi of the band twice), then propagate
        (`lower_from`). Leaves flag all zero; returns the number of nodes lowered."""
        for q in range(path_len[b]):
            for o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[o, 0]
                nj = path[b, q, 1] + offsets[o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    if (flag[b, ni, nj] & 3) == 2 and (flag[b, ni, nj] & 16) == 0:
                        flag[b, ni, nj] |= ti.i8(16)
                        for m in range(mstep.shape[0]):         # the grain's own moves
                            vi = ni + mstep[m, 0]
                            vj = nj + mstep[m, 1]
                            if 0 <= vi < n_r and 0 <= vj < n_h:
                                lower(b, ni, nj, m, vi, vj, c, h, mcell, mcw, mnc, mlb, G,
                                      hkey, hnode, hpos, hsize, n_h, j_top)
                        for k in range(xm.shape[0] - 1):        # the crossers
                            m = xm[k]
                            ui = ni - xcell[k, 0]
                            uj = nj - xcell[k, 1]
                            vi = ui + mstep[m, 0]
                            vj = uj + mstep[m, 1]
                            if 0 <= ui < n_r and 0 <= uj < n_h and 0 <= vi < n_r \
                                    and 0 <= vj < n_h:
                                lower(b, ui, uj, m, vi, vj, c, h, mcell, mcw, mnc, mlb, G,
                                      hkey, hnode, hpos, hsize, n_h, j_top)
        # the moves that end on a lowered grain: a grain whose own h fell is queued, and
        # `lower_from` tests every move into it when it is taken out, with its final h; only
        # the moves into the others are tested here
        for q in range(path_len[b]):
            for o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[o, 0]
                nj = path[b, q, 1] + offsets[o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    if (flag[b, ni, nj] & 48) == 16 and hpos[b, ni * n_h + nj] < 0:
                        flag[b, ni, nj] |= ti.i8(32)
                        for m in range(mstep.shape[0]):
                            ui = ni - mstep[m, 0]
                            uj = nj - mstep[m, 1]
                            if 0 <= ui < n_r and 0 <= uj < n_h:
                                lower(b, ui, uj, m, ni, nj, c, h, mcell, mcw, mnc, mlb, G,
                                      hkey, hnode, hpos, hsize, n_h, j_top)
        n_lowered = lower_from(b, c, h, mstep, mcell, mcw, mnc, mlb, G, hkey, hnode, hpos,
                               hsize, n_r, n_h, j_top)
        for q in range(path_len[b]):
            for o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[o, 0]
                nj = path[b, q, 1] + offsets[o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    flag[b, ni, nj] = ti.i8(0)
        return n_lowered

    return lower_from, repair
