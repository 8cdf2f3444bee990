"""Steps 5 and 6 of a band (kernels.py): repair the cost-to-go field after a refresh.

5. invalidate: reset to infinity every node whose value ran through an increased weight;
6. requeue (the reset nodes) and reseed (what a decreased weight made cheaper): the queue the
   next relaxation starts from.

What the relaxation needs to end exact (label-setting from upper bounds, stopped once the
split node's key is the smallest): every node y and move m to v with v *not* queued satisfy
T[y] <= cost(y, m) + T[v]. A node that gets a finite value is queued at once, and when it
settles it relaxes all its predecessors; so only the pairs (y, v) with v unqueued need care:
after invalidation, those of a reset y whose v is valid (not reset). Hence the requeue gives a
reset node its best move over its *valid* neighbours only (`best_out(skip_reset=True)`), and
queues it only if it has one: a reset node surrounded by reset nodes waits, at infinity and
unqueued, until a neighbour settles and relaxes it (the relaxation computes its value anyway).
A decreased grain breaks the condition for the moves that pay for it: its own (best_out), the
moves into it (it is queued), and the moves that cross it between their ends (the crossers).

Built per precision by `repair_funcs`, from the heap's and the stencil's functions (one
factory per step).
"""
import taichi as ti

__all__ = ["repair_funcs"]

INF = float("inf")


def repair_funcs(fp, heap_set, is_target, edge_cost, end_bound, best_out, set_succ):
    """(invalidate, requeue_invalid, reseed) as ti.funcs."""
    return (invalidate_func(fp, is_target, set_succ),
            requeue_func(fp, heap_set, is_target, best_out, set_succ),
            reseed_func(heap_set, is_target, edge_cost, end_bound, best_out, set_succ))


def invalidate_func(fp, is_target, set_succ):
    """Step 5 as a ti.func."""

    @ti.func
    def push_invalid(b, yi, yj, top, flag: ti.template(), stack: ti.template()):
        """Put (yi, yj) on the invalid list once (bit 8 of flag); returns the new length."""
        t = top
        if (flag[b, yi, yj] & 8) == 0:
            flag[b, yi, yj] |= ti.i8(8)
            stack[b, t, 0] = yi
            stack[b, t, 1] = yj
            t += 1
        return t

    @ti.func
    def invalidate_seeds(b, path: ti.template(), path_len: ti.template(), offsets: ti.template(),
                         flag: ti.template(), succ: ti.template(), xm: ti.template(),
                         xcell: ti.template(), stack: ti.template(), n_r, n_h):
        """5a. The nodes whose successor move pays for an increased grain: the grain itself
        (its move starts there), and the starts of the moves that cross it between their
        ends (the flat crossers table; "endpoints" moves have none). The moves that end on it
        are found by the walk (its predecessors). Bit 16 of flag: scan done.
        Returns the length of the invalid list."""
        top = 0
        for q in range(path_len[b]):
            for o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[o, 0]
                nj = path[b, q, 1] + offsets[o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    if (flag[b, ni, nj] & 3) == 1 and (flag[b, ni, nj] & 16) == 0:
                        flag[b, ni, nj] |= ti.i8(16)
                        top = push_invalid(b, ni, nj, top, flag, stack)
                        for k in range(xm.shape[0] - 1):
                            yi = ni - xcell[k, 0]
                            yj = nj - xcell[k, 1]
                            if 0 <= yi < n_r and 0 <= yj < n_h:
                                if succ[b, yi, yj] == xm[k]:
                                    top = push_invalid(b, yi, yj, top, flag, stack)
        return top

    @ti.func
    def invalidate(b, path: ti.template(), path_len: ti.template(), offsets: ti.template(),
                   flag: ti.template(), T: ti.template(), succ: ti.template(),
                   child: ti.template(), mstep: ti.template(), xm: ti.template(),
                   xcell: ti.template(), stack: ti.template(), n_r, n_h, j_top):
        """5. Invalidate every node whose value runs through an increase: the seeds (5a),
        then their descendants in the successor tree, by a breadth-first walk that reads
        each node's children from its mask (lowest move first: the order of a scan of its
        predecessors), and reset them to infinity (their values were too low). Work is
        O(|invalid|), not O(lattice). Returns the length of the invalid list."""
        top = invalidate_seeds(b, path, path_len, offsets, flag, succ, xm, xcell, stack, n_r, n_h)
        head = 0
        while head < top:
            xi, xj = stack[b, head, 0], stack[b, head, 1]
            head += 1
            mask = child[b, xi, xj]
            while mask != 0:
                low = mask & (-mask)
                m = ti.math.popcnt(low - 1)
                mask ^= low
                top = push_invalid(b, xi - mstep[m, 0], xj - mstep[m, 1], top, flag, stack)
        for q in range(top):
            xi, xj = stack[b, q, 0], stack[b, q, 1]
            if not is_target(xi, xj, j_top):
                T[b, xi, xj] = ti.cast(INF, fp)
                set_succ(b, xi, xj, -1, succ, child, mstep)
            else:       # listed for the walk only: its value (0) stands, the requeue uses it
                flag[b, xi, xj] &= ti.i8(~8)
        return top

    return invalidate


def requeue_func(fp, heap_set, is_target, best_out, set_succ):
    """Step 6a as a ti.func."""

    @ti.func
    def requeue_invalid(b, top, stack: ti.template(), flag: ti.template(), c: ti.template(),
                        T: ti.template(), succ: ti.template(), child: ti.template(),
                        mstep: ti.template(), mcell: ti.template(), mcw: ti.template(),
                        mnc: ti.template(), mlb: ti.template(), G: ti.template(),
                        hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                        hsize: ti.template(), n_r, n_h, j_top):
        """6a. Re-evaluate each reset node from its valid neighbours (a real path: an upper
        bound) and queue it if it has one (see the module docstring). The flags stay for 6b,
        which clears them."""
        for q in range(top):
            xi, xj = stack[b, q, 0], stack[b, q, 1]
            if not is_target(xi, xj, j_top):
                best, arg = best_out(b, xi, xj, INF, True, c, T, flag, mstep, mcell, mcw, mnc,
                                     mlb, G, n_r, n_h)
                if arg >= 0:
                    T[b, xi, xj] = best
                    set_succ(b, xi, xj, arg, succ, child, mstep)
                    heap_set(b, xi * n_h + xj, best, hkey, hnode, hpos, hsize)
                else:
                    # stays at infinity: out of the queue if a previous band left it there
                    heap_set(b, xi * n_h + xj, ti.cast(INF, fp), hkey, hnode, hpos, hsize)

    return requeue_invalid


def reseed_func(heap_set, is_target, edge_cost, end_bound, best_out, set_succ):
    """Step 6b as a ti.func."""

    @ti.func
    def improve_crossers(b, ni, nj, flag: ti.template(), c: ti.template(), T: ti.template(),
                         succ: ti.template(), child: ti.template(),
                         mstep: ti.template(), mcell: ti.template(), mcw: ti.template(),
                         mnc: ti.template(), mlb: ti.template(), G: ti.template(),
                         xm: ti.template(), xcell: ti.template(), hkey: ti.template(),
                         hnode: ti.template(), hpos: ti.template(), hsize: ti.template(),
                         n_r, n_h, j_top):
        """The moves that cross a decreased grain (ni, nj) between their ends got cheaper:
        relax each from its start, queueing any start that improves. A reset start is left
        out: the requeue already gave it its best valid move under the new weights."""
        for k in range(xm.shape[0] - 1):
            m = xm[k]
            yi = ni - xcell[k, 0]
            yj = nj - xcell[k, 1]
            vi = yi + mstep[m, 0]
            vj = yj + mstep[m, 1]
            if 0 <= yi < n_r and 0 <= yj < n_h and 0 <= vi < n_r \
                    and 0 <= vj < n_h and not is_target(yi, yj, j_top) \
                    and (flag[b, yi, yj] & 8) == 0 \
                    and T[b, vi, vj] + mlb[m, 0] * G[yi, yj] < T[b, yi, yj] \
                    and T[b, vi, vj] + end_bound(m, c[b, yi, yj], c[b, vi, vj], G[yi, yj],
                                                 mlb) < T[b, yi, yj]:
                cand = T[b, vi, vj] + edge_cost(b, yi, yj, m, c, mcell, mcw, mnc)
                if cand < T[b, yi, yj]:
                    T[b, yi, yj] = cand
                    set_succ(b, yi, yj, m, succ, child, mstep)
                    heap_set(b, yi * n_h + yj, cand, hkey, hnode, hpos, hsize)

    @ti.func
    def reseed(b, top, stack: ti.template(), path: ti.template(), path_len: ti.template(),
               offsets: ti.template(),
               flag: ti.template(), c: ti.template(), T: ti.template(),
               succ: ti.template(), child: ti.template(), mstep: ti.template(),
               mcell: ti.template(),
               mcw: ti.template(), mnc: ti.template(), mlb: ti.template(), G: ti.template(),
               xm: ti.template(), xcell: ti.template(), hkey: ti.template(),
               hnode: ti.template(), hpos: ti.template(), hsize: ti.template(), n_r, n_h, j_top):
        """6b. Seed the next relaxation with what a decreased grain made cheaper, from upper
        bounds: the grain's own moves (best_out, only what beats its current value), the
        moves into it (the grain is queued: relax visits its predecessors when it settles;
        its own value almost always falls, its cell being the start of all its moves), and
        the moves that cross it between their ends; of these, only what the requeue did
        not do already (a reset grain or start got its best valid move there, under the new
        weights). Leaves flag all zero."""
        for q in range(path_len[b]):
            for o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[o, 0]
                nj = path[b, q, 1] + offsets[o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    if (flag[b, ni, nj] & 3) == 2:
                        if (flag[b, ni, nj] & 8) == 0:      # reset: the requeue did this
                            if not is_target(ni, nj, j_top):
                                best, arg = best_out(b, ni, nj, T[b, ni, nj], False, c, T,
                                                     flag, mstep, mcell, mcw, mnc, mlb, G,
                                                     n_r, n_h)
                                if arg >= 0:
                                    T[b, ni, nj] = best
                                    set_succ(b, ni, nj, arg, succ, child, mstep)
                            heap_set(b, ni * n_h + nj, T[b, ni, nj], hkey, hnode, hpos, hsize)
                        improve_crossers(b, ni, nj, flag, c, T, succ, child, mstep, mcell, mcw,
                                         mnc, mlb, G, xm, xcell, hkey, hnode, hpos, hsize, n_r,
                                         n_h, j_top)
                    flag[b, ni, nj] &= ti.i8(~3)
        for q in range(top):
            flag[b, stack[b, q, 0], stack[b, q, 1]] = ti.i8(0)

    return reseed
