"""Steps 1 and 4 of a band (kernels.py): find the band by A*, then sharpen the lower bound;

Each replica keeps h, a *consistent lower bound* of the cost-to-go (the cost from a node to
the nearest target): h(target) = 0 and h(u) <= cost(u, m) + h(u + m) for every move. With
it, an A* search from the split node (key f = g + h, g the cost from the split) pops the
targets in order of their cost, so the first target popped ends the cheapest band, exactly:
the band a Dijkstra over the whole lattice would give (`tests/model/test_engine.py` checks
it against scipy band after band). The better h, the fewer nodes the search expands.

* `search` expands nodes until a target is popped. A move is followed only if its start's g
  plus a lower bound of its cost (stencil.py) can still beat its end's g, and its f can still
  reach `limit`: the cost of the previous band's chain under the refreshed weights, a real
  path and hence at least the new band's cost (times 1 + LIMIT_SLACK, far above rounding).
  If rounding ever left no target within the limit, the search runs again without it.
* `update` (Adaptive A*, Koenig and Likhachev 2005): every expanded node x lies on a path
  split -> x -> target of cost >= C*, so h(x) = C* - g(x) is still a lower bound, and
  raising h to it keeps h consistent. The nodes near the band learn their cost-to-go.

Weights that go up keep h a consistent lower bound; weights that go down are repaired in
repair.py. Nodes a search reaches are stamped (`seen` = 4 step + 1 open, + 2 closed; a retry
uses + 3, + 4), so nothing is cleared between searches.

Built per precision by `search_funcs`, from the heap's and the stencil's functions.
"""
import taichi as ti

__all__ = ["search_funcs", "LIMIT_SLACK"]

#: Relative slack on the search's limit (the previous chain's cost): rounding is ~1e-7 in
#: f32 and ~1e-16 in f64, so no node of the band is ever cut off by it.
LIMIT_SLACK = 1e-4


def search_funcs(fp, heap_set, heap_pop, is_target, edge_cost, end_bound):
    """(search, update, chain_cost) as ti.funcs for precision fp."""
    INF = float("inf")

    @ti.func
    def astar(b, s_open, limit, c: ti.template(), h: ti.template(), g: ti.template(),
              seen: ti.template(), pred: ti.template(), stack: ti.template(),
              mstep: ti.template(), mcell: ti.template(), mcw: ti.template(),
              mnc: ti.template(), mlb: ti.template(), G: ti.template(), hkey: ti.template(),
              hnode: ti.template(), hpos: ti.template(), hsize: ti.template(),
              n_r, n_h, i_split, j_top):
        """One A* search from the split node; returns (goal node or -1, nodes expanded).
        Expanded nodes are listed in `stack`; the heap is left empty."""
        s_closed = s_open + 1
        g[b, i_split, 0] = ti.cast(0.0, fp)
        seen[b, i_split, 0] = s_open
        pred[b, i_split, 0] = ti.i8(-1)
        heap_set(b, i_split * n_h, h[b, i_split, 0], hkey, hnode, hpos, hsize)
        goal = -1
        c_star = ti.cast(INF, fp)
        n_closed = 0
        # after the first target, the nodes whose f equals its cost are expanded too: an
        # exactly tied target (the free surface and the axis weigh nothing, so a band can end
        # on either side of the corner for the same cost) is then found, and the one with
        # the smallest node index is the band's end, as the scipy reference picks it
        while hsize[b] > 0 and hkey[b, 0] <= c_star:
            x = heap_pop(b, hkey, hnode, hpos, hsize)
            xi = x // n_h
            xj = x % n_h
            if is_target(xi, xj, j_top):
                gx = g[b, xi, xj]
                if goal < 0 or gx < c_star or (gx == c_star and x < goal):
                    goal = x
                    c_star = gx
                continue
            seen[b, xi, xj] = s_closed
            stack[b, n_closed, 0] = xi
            stack[b, n_closed, 1] = xj
            n_closed += 1
            gx = g[b, xi, xj]
            cx = c[b, xi, xj]
            gb = G[xi, xj]
            for m in range(mstep.shape[0]):
                vi = xi + mstep[m, 0]
                vj = xj + mstep[m, 1]
                if 0 <= vi < n_r and 0 <= vj < n_h:
                    sv = seen[b, vi, vj]
                    if sv != s_closed:
                        gv_old = ti.cast(INF, fp)
                        if sv == s_open:
                            gv_old = g[b, vi, vj]
                        hv = h[b, vi, vj]
                        lb = gx + mlb[m, 0] * gb
                        if lb < gv_old and lb + hv <= limit:
                            lb2 = gx + end_bound(m, cx, c[b, vi, vj], gb, mlb)
                            if lb2 < gv_old and lb2 + hv <= limit:
                                gv = gx + edge_cost(b, xi, xj, m, c, mcell, mcw, mnc)
                                if gv < gv_old and gv + hv <= limit:
                                    g[b, vi, vj] = gv
                                    seen[b, vi, vj] = s_open
                                    pred[b, vi, vj] = ti.i8(m)
                                    heap_set(b, vi * n_h + vj, gv + hv, hkey, hnode, hpos,
                                             hsize)
        for k in range(hsize[b]):          # what is left open is not needed
            hpos[b, hnode[b, k]] = -1
        hsize[b] = 0
        return goal, n_closed

    @ti.func
    def search(b, step, ub: ti.template(), c: ti.template(), h: ti.template(),
               g: ti.template(), seen: ti.template(), pred: ti.template(),
               stack: ti.template(), mstep: ti.template(), mcell: ti.template(),
               mcw: ti.template(), mnc: ti.template(), mlb: ti.template(), G: ti.template(),
               hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
               hsize: ti.template(), n_r, n_h, i_split, j_top):
        """1. The band's A* search (module docstring); returns (goal, nodes expanded)."""
        limit = ub[b] * (1.0 + LIMIT_SLACK)
        goal, n_closed = astar(b, 4 * step + 1, limit, c, h, g, seen, pred, stack, mstep,
                               mcell, mcw, mnc, mlb, G, hkey, hnode, hpos, hsize, n_r, n_h,
                               i_split, j_top)
        if goal < 0:        # never expected: the limit is a real path's cost, with slack
            goal, n_closed = astar(b, 4 * step + 3, ti.cast(INF, fp), c, h, g, seen, pred,
                                   stack, mstep, mcell, mcw, mnc, mlb, G, hkey, hnode, hpos,
                                   hsize, n_r, n_h, i_split, j_top)
        return goal, n_closed

    @ti.func
    def update(b, goal, n_closed, h: ti.template(), g: ti.template(), stack: ti.template(),
               n_h):
        """4. h(x) = C* - g(x) for every expanded node (never lower than it was)."""
        c_star = g[b, goal // n_h, goal % n_h]
        for k in range(n_closed):
            xi, xj = stack[b, k, 0], stack[b, k, 1]
            h[b, xi, xj] = ti.max(h[b, xi, xj], c_star - g[b, xi, xj])

    @ti.func
    def chain_cost(b, n_moves, chain: ti.template(), pred: ti.template(), c: ti.template(),
                   mstep: ti.template(), mcell: ti.template(), mcw: ti.template(),
                   mnc: ti.template()):
        """The cost of the band's chain of moves under the current (refreshed) weights, summed
        from the split as the search sums g: the next search's limit (module docstring)."""
        total = ti.cast(0.0, fp)
        for t in range(n_moves):
            k = n_moves - 1 - t                   # the chain is stored target first
            vi, vj = chain[b, k, 0], chain[b, k, 1]
            m = ti.cast(pred[b, vi, vj], ti.i32)
            total += edge_cost(b, vi - mstep[m, 0], vj - mstep[m, 1], m, c, mcell, mcw, mnc)
        return total

    return search, update, chain_cost
