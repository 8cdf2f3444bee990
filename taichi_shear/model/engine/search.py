"""Steps 1 and 4 of a band (kernels.py): find the band by A*, then sharpen the lower bound;

Each replica keeps h, a *consistent lower bound* of the cost-to-go (the cost from a node to
the nearest target): h(target) = 0 and h(u) <= cost(u, m) + h(u + m) for every move. With
it, an A* search from the split node (key f = g + h, g the cost from the split) pops the
targets in order of their cost, so the first target popped ends the cheapest band, exactly:
the band a Dijkstra over the whole lattice would give (`tests/model/test_engine.py` checks
it against scipy band after band). The better h, the fewer nodes the search expands.

* `search` expands nodes until a target is popped. A move is followed only if its start's g
  plus its cost (stencil.py) beats its end's g, and its f can still reach `limit`: the cost
  of the previous band's chain under the refreshed weights, a real path and hence at least
  the new band's cost (times 1 + LIMIT_SLACK, far above rounding). If rounding ever left no
  target within the limit, the search runs again without it.
* `update` (Adaptive A*, Koenig and Likhachev 2005): every expanded node x lies on a path
  split -> x -> target of cost >= C*, so h(x) = C* - g(x) is still a lower bound, and
  raising h to it keeps h consistent. The nodes near the band learn their cost-to-go.

Weights that go up keep h a consistent lower bound; weights that go down are repaired in
repair.py. g holds a node's state as well as its cost: infinite if the search has not reached
it, its cost while it is open, -infinity once it is expanded (its cost is kept in
`g_expanded`), so a move into an expanded node loses its test like any other move that
cannot win, and no other test of a node's state is needed. Every move is costed and one
branch decides it: on this flat landscape a test per move that could skip the cost (a lower
bound of it, or g(v) <= g(x)) mispredicts about as often as it passes, and costs more than
the sum it would save (benchmarks/engine.md). Each search leaves g infinite again
on what it touched (`update` does the expanded nodes and the goal). Nodes are flat indices
of the padded lattice (layout.py): a move is `x + moff[m]`, and a move into the pad loses on
its infinite h, so no bounds are tested.

Built per precision by `search_funcs`, from the heap's and the stencil's functions.
"""
import taichi as ti

__all__ = ["search_funcs", "LIMIT_SLACK"]

#: Relative slack on the search's limit (the previous chain's cost): rounding is ~1e-7 in
#: f32 and ~1e-16 in f64, so no node of the band is ever cut off by it.
LIMIT_SLACK = 1e-4


def search_funcs(fp, heap_set, heap_pop, move_cost):
    """(search, update, chain_cost) as ti.funcs for precision fp."""
    INF = float("inf")
    # the retry's limit, and the first band's: above every real path, below the pad's
    # infinite h
    NO_LIMIT = 1.0e38 if fp == ti.f32 else 1.0e300

    @ti.func
    def astar(b, o, limit, c: ti.template(), h: ti.template(), g: ti.template(),
              g_expanded: ti.template(), pred: ti.template(), expanded: ti.template(),
              targets: ti.template(), moff: ti.template(), mcoff: ti.template(),
              mcw: ti.template(), mnc: ti.template(), stop: ti.template(), hkey: ti.template(),
              hnode: ti.template(), hpos: ti.template(), hsize: ti.template(), x_split):
        """One A* search from the split node; returns (goal node or -1, nodes expanded).
        Expanded nodes are listed in `expanded`, their g in `g_expanded`; the heap is left
        empty, and g infinite everywhere but on the expanded nodes (-infinity) and the goal
        (its cost), which `update` resets."""
        g[o + x_split] = ti.cast(0.0, fp)
        pred[o + x_split] = ti.i8(-1)
        heap_set(b, o, x_split, h[o + x_split], hkey, hnode, hpos, hsize)
        goal = -1
        c_star = ti.cast(INF, fp)
        n_closed = 0
        n_targets = 0
        # after the first target, the nodes whose f equals its cost are expanded too: an
        # exactly tied target (the free surface and the axis weigh nothing, so a band can end
        # on either side of the corner for the same cost) is then found, and the one with
        # the smallest node index is the band's end, as the scipy reference picks it
        while hsize[b] > 0 and hkey[o] <= c_star:
            x = heap_pop(b, o, hkey, hnode, hpos, hsize)
            gx = g[o + x]
            if stop[x]:               # a target: no node of the pad is ever queued
                targets[o + n_targets] = x
                n_targets += 1
                if goal < 0 or gx < c_star or (gx == c_star and x < goal):
                    goal = x
                    c_star = gx
                continue
            g[o + x] = -ti.cast(INF, fp)      # closed: no move into it can win any more
            expanded[o + n_closed] = x
            g_expanded[o + n_closed] = gx
            n_closed += 1
            cx = c[o + x]
            for m in range(moff.shape[0]):
                v = x + moff[m]
                gv_old = g[o + v]             # infinite if not reached yet
                # every move is costed, and one branch decides it (module docstring)
                gv = gx + move_cost(o, x, m, cx, c[o + v], c, mcoff, mcw, mnc)
                hv = h[o + v]
                if ti.select(gv < gv_old, gv + hv <= limit, False):
                    g[o + v] = gv
                    pred[o + v] = ti.i8(m)
                    heap_set(b, o, v, gv + hv, hkey, hnode, hpos, hsize)
        for k in range(hsize[b]):          # what is left open is not needed
            v = hnode[o + k]
            hpos[o + v] = -1
            g[o + v] = ti.cast(INF, fp)
        hsize[b] = 0
        for k in range(n_targets):         # nor are the targets popped, but the goal
            if targets[o + k] != goal:
                g[o + targets[o + k]] = ti.cast(INF, fp)
        return goal, n_closed

    @ti.func
    def search(b, o, ub: ti.template(), c: ti.template(), h: ti.template(),
               g: ti.template(), g_expanded: ti.template(), pred: ti.template(),
               expanded: ti.template(), targets: ti.template(), moff: ti.template(),
               mcoff: ti.template(), mcw: ti.template(), mnc: ti.template(), stop: ti.template(),
               hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
               hsize: ti.template(), x_split):
        """1. The band's A* search (module docstring); returns (goal, nodes expanded)."""
        # below infinity even for the first band (no previous chain): a node of the pad, h
        # infinite, is then never reached, and g stays infinite there
        limit = ti.min(ub[b] * (1.0 + LIMIT_SLACK), ti.cast(NO_LIMIT, fp))
        goal, n_closed = astar(b, o, limit, c, h, g, g_expanded, pred, expanded, targets,
                               moff, mcoff, mcw, mnc, stop, hkey, hnode, hpos, hsize, x_split)
        if goal < 0:        # never expected: the limit is a real path's cost, with slack
            for k in range(n_closed):              # start afresh: g infinite everywhere
                g[o + expanded[o + k]] = ti.cast(INF, fp)
            goal, n_closed = astar(b, o, ti.cast(NO_LIMIT, fp), c, h, g, g_expanded, pred,
                                   expanded, targets, moff, mcoff, mcw, mnc, stop, hkey, hnode,
                                   hpos, hsize, x_split)
        return goal, n_closed

    @ti.func
    def update(b, o, goal, n_closed, h: ti.template(), g: ti.template(),
               g_expanded: ti.template(), expanded: ti.template()):
        """4. h(x) = C* - g(x) for every expanded node (never lower than it was); g is reset
        to infinity on them and on the goal, so the next search starts from g = infinity."""
        c_star = g[o + goal]
        for k in range(n_closed):
            x = expanded[o + k]
            h[o + x] = ti.max(h[o + x], c_star - g_expanded[o + k])
            g[o + x] = ti.cast(INF, fp)
        g[o + goal] = ti.cast(INF, fp)

    @ti.func
    def chain_cost(b, o, n_moves, chain: ti.template(), pred: ti.template(), c: ti.template(),
                   moff: ti.template(), mcoff: ti.template(), mcw: ti.template(),
                   mnc: ti.template()):
        """The cost of the band's chain of moves under the current (refreshed) weights, summed
        from the split as the search sums g: the next search's limit (module docstring)."""
        total = ti.cast(0.0, fp)
        for t in range(n_moves):
            v = chain[o + n_moves - 1 - t]         # the chain is stored target first
            m = ti.cast(pred[o + v], ti.i32)
            u = v - moff[m]
            total += move_cost(o, u, m, c[o + u], c[o + v], c, mcoff, mcw, mnc)
        return total

    return search, update, chain_cost
