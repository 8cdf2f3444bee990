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

Nodes are flat indices of the padded lattice (layout.py): no move here is bounds-tested; one
into the pad fails on its infinite h, one from the pad or from a target on `stop` (a target's
h stays 0). In `lower` a move is costed only where h at its end is below h at its start (a
cost is >= 0, so it could not lower h otherwise); `lower_own` takes the least over the grain's
moves without a branch. Both choices were measured (benchmarks/engine.md).

Built per precision by `repair_funcs`, from the heap's and the stencil's functions.
"""
import taichi as ti

__all__ = ["repair_funcs"]


def repair_funcs(fp, heap_set, heap_pop, move_cost):
    """(lower_from, repair) as ti.funcs for precision fp."""

    @ti.func
    def lower(b, o, u, m, hv, cv, c: ti.template(), h: ti.template(), mcoff: ti.template(),
              mcw: ti.template(), mnc: ti.template(), stop: ti.template(),
              hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
              hsize: ti.template()):
        """h(u) = min(h(u), cost(u, m) + h(v)) for the move m from u to a node v with h hv
        and c cv (the callers pass them: in their loops they do not change), queueing u if
        it fell."""
        hu = h[o + u]
        if hv < hu:
            w = hv + move_cost(o, u, m, c[o + u], cv, c, mcoff, mcw, mnc)
            if w < hu:
                if stop[u] == 0:
                    h[o + u] = w
                    heap_set(b, o, u, w, hkey, hnode, hpos, hsize)

    @ti.func
    def lower_own(b, o, u, c: ti.template(), h: ti.template(), moff: ti.template(),
                  mcoff: ti.template(), mcw: ti.template(), mnc: ti.template(),
                  hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                  hsize: ti.template()):
        """`lower` over every move from a grain u of the lattice at once: h(u) takes the
        least of them, and u is queued once, with it (the repair's outcome does not depend
        on the order in which its moves are tested: module docstring). A target's h is 0
        and never falls."""
        hu = h[o + u]
        h_old = hu
        cu = c[o + u]
        for m in range(moff.shape[0]):
            v = u + moff[m]
            hu = ti.min(hu, h[o + v] + move_cost(o, u, m, cu, c[o + v], c, mcoff, mcw, mnc))
        if hu < h_old:
            h[o + u] = hu
            heap_set(b, o, u, hu, hkey, hnode, hpos, hsize)

    @ti.func
    def lower_into(b, o, v, c: ti.template(), h: ti.template(), moff: ti.template(),
                   mcoff: ti.template(), mcw: ti.template(), mnc: ti.template(),
                   stop: ti.template(), hkey: ti.template(), hnode: ti.template(),
                   hpos: ti.template(), hsize: ti.template()):
        """`lower` for every move into v."""
        hv = h[o + v]
        cv = c[o + v]
        for m in range(moff.shape[0]):
            lower(b, o, v - moff[m], m, hv, cv, c, h, mcoff, mcw, mnc, stop, hkey, hnode,
                  hpos, hsize)

    @ti.func
    def lower_from(b, o, c: ti.template(), h: ti.template(), moff: ti.template(),
                   mcoff: ti.template(), mcw: ti.template(), mnc: ti.template(),
                   stop: ti.template(), hkey: ti.template(), hnode: ti.template(),
                   hpos: ti.template(), hsize: ti.template()):
        """Pop the queued nodes in increasing h and test the moves into each (module
        docstring) until the queue is empty. Returns the number of nodes popped."""
        n_popped = 0
        while hsize[b] > 0:
            x = heap_pop(b, o, hkey, hnode, hpos, hsize)
            n_popped += 1
            lower_into(b, o, x, c, h, moff, mcoff, mcw, mnc, stop, hkey, hnode, hpos, hsize)
        return n_popped

    @ti.func
    def repair(b, o, decreased: ti.template(), n_decreased: ti.template(), c: ti.template(),
               h: ti.template(), moff: ti.template(), mcoff: ti.template(), mcw: ti.template(),
               mnc: ti.template(), stop: ti.template(), xm: ti.template(),
               xoff: ti.template(), hkey: ti.template(), hnode: ti.template(),
               hpos: ti.template(), hsize: ti.template()):
        """6. Test every move that pays for a grain whose weight went down (the refresh
        listed them in `decreased`, each once), then propagate (`lower_from`). Returns the
        number of nodes lowered."""
        for k_d in range(n_decreased[b]):
            n = decreased[o + k_d]
            lower_own(b, o, n, c, h, moff, mcoff, mcw, mnc, hkey, hnode, hpos,
                      hsize)                                    # the grain's own moves
            for k in range(xm.shape[0] - 1):                    # the crossers
                m = xm[k]
                u = n - xoff[k]
                v = u + moff[m]
                lower(b, o, u, m, h[o + v], c[o + v], c, h, mcoff, mcw, mnc, stop, hkey,
                      hnode, hpos, hsize)
        # the moves that end on a lowered grain: a grain whose own h fell is queued, and
        # `lower_from` tests every move into it when it is taken out, with its final h; only
        # the moves into the others are tested here
        for k_d in range(n_decreased[b]):
            n = decreased[o + k_d]
            if hpos[o + n] < 0:
                lower_into(b, o, n, c, h, moff, mcoff, mcw, mnc, stop, hkey, hnode, hpos,
                           hsize)
        return lower_from(b, o, c, h, moff, mcoff, mcw, mnc, stop, hkey, hnode, hpos, hsize)

    return lower_from, repair
