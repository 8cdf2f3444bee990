"""The Taichi kernels of the engine: one fluctuating-band step, replica per thread.

Each replica keeps its own strength field mu, node weights c, and h: a consistent lower
bound of the cost-to-go (the minimal cost from a node to any target: top row or axis
column), exact at the start. A move m from node u costs sum_k w[m, k] * c(u + cell[m, k])
over the grains it pays for (`Lattice.cells`: every grain its segment crosses, weighted by
the length inside it, or just its two ends for the "endpoints" convention); the kernels see
only that table. One step (band) of one replica, one `ti.func` each, in this order:
  1. search: an A* search from the split node with h as its heuristic, until the first
     target is popped: the cheapest band, exactly (search.py);
  2. trace: the band from the target back to the split node along the search's
     predecessors: every grain its moves pay for, in order (the band is that chain), and
     its cost, summed from the target as a cost-to-go is;
  3. record: it (accumulators, per-band records) once the burn-in is over;
  4. update: h(x) = C* - g(x) on every node the search expanded (Adaptive A*: still a
     consistent lower bound, and exact along the band) (search.py);
  5. refresh: redraw mu within the refresh radius xi of the band's grains;
  6. repair: where a weight went down, lower h until it is consistent again (repair.py);
     the chain's cost under the new weights is the next search's limit.
Move costs are in stencil.py, the queue in heap.py, and how the per-node
arrays lie in memory (flat, each replica's lattice padded so that no move needs a bounds
test; `o` is a replica's offset) in layout.py. `advance` runs the steps, band after band;
with `phase` >= 0 it runs one step of one band, which is how the benchmark times each step
(bench.bench_breakdown) with the same code.

Why this is cheap: a weight that goes up never breaks a lower bound, so the only repair is
where weights went down, and the search expands only the nodes whose f = g + h is below the
band's cost: near the band, where the update keeps h sharp. The former engine kept the exact
cost-to-go below the split and re-settled, after every refresh, every node whose route ran
through a weight that went up (~850 nodes per band at R/d 100); the bands are the same
(benchmarks/engine.md).

Random numbers are counter-based (a hash of seed, replica, step, node), so a replica's
sequence of bands does not depend on which thread runs it, on the thread count, or on the
other replicas; saving (seed, step) saves the whole RNG state.

The outermost loop of each kernel runs over replicas, one replica per thread; this needs
`ti.init(make_cpu_multithreading_loop=False)` plus `ti.loop_config(block_dim=1)` (see
runtime.py), otherwise Taichi packs up to 512 iterations per thread and runs on one core.
"""

import taichi as ti

from .heap import heap_funcs
from .repair import repair_funcs
from .search import search_funcs
from .stencil import stencil_funcs
from ..lattice import KIND_BOTTOM, KIND_CLOSED, KIND_OPEN

__all__ = ["kernels"]

_KERNELS = {}


def kernels(fp, want_occurrence, want_omega, want_span=False):
    """Kernels specialised at compile time on precision and on which accumulators exist.

    want_span: record each band's leftmost and rightmost column (the linear cell's check that
    no band reaches a side edge); compiled out otherwise, so the disk's kernels are the code
    they were.

    Stencil moves and refresh offsets are data (small ndarrays), not unrolled code: unrolling
    the 32-neighbour stencil made one compile take minutes, for no measurable gain.
    """
    key = (fp, want_occurrence, want_omega, want_span)
    if key in _KERNELS:
        return _KERNELS[key]

    INF = float("inf")
    nd = ti.types.ndarray

    @ti.func
    def mix32(x):
        # lowbias32 integer hash: full avalanche, so neighbouring counters give unrelated draws.
        x ^= x >> ti.u32(16)
        x *= ti.u32(0x7FEB352D)
        x ^= x >> ti.u32(15)
        x *= ti.u32(0x846CA68B)
        x ^= x >> ti.u32(16)
        return x

    @ti.func
    def draw_mu(qtab: ti.template(), seed: ti.u32, b: ti.i32, step: ti.i32, node: ti.i32):
        h = mix32(seed ^ mix32(ti.u32(b) ^ mix32(ti.u32(step) * ti.u32(0x9E3779B9)
                                                  ^ mix32(ti.u32(node) + ti.u32(0x632BE5AB)))))
        u = (ti.cast(h >> ti.u32(8), fp) + 0.5) * (1.0 / 16777216.0)   # in (0, 1)
        x = u * ti.cast(qtab.shape[0] - 1, fp)
        k = ti.min(ti.cast(ti.floor(x), ti.i32), qtab.shape[0] - 2)
        f = x - ti.cast(k, fp)
        # in the engine's precision: Python literals are f64 (default_fp), and an f32 field
        # assigned an f64 value makes Taichi warn at every compile
        return ti.cast(qtab[k] * (1.0 - f) + qtab[k + 1] * f, fp)

    # an indexed binary min-heap per replica (key: f = g + h in the search, h in the repair)
    heap_set, heap_pop = heap_funcs(fp)
    is_target, move_cost = stencil_funcs(fp)
    search, update, chain_cost = search_funcs(fp, heap_set, heap_pop, move_cost)
    lower_from, repair = repair_funcs(fp, heap_set, heap_pop, move_cost)

    @ti.func
    def padded_node(i, j, row, pad):
        """Lattice node (i, j) as a replica's padded flat index (layout.Layout.node)."""
        return (i + pad) * row + j + pad

    @ti.func
    def trace(b, o, goal, pred: ti.template(), c: ti.template(), moff: ti.template(),
              mcoff: ti.template(), mcell: ti.template(), mcw: ti.template(),
              mnc: ti.template(), chain: ti.template(), path: ti.template(),
              path_len: ti.template(), bcost: ti.template(), err: ti.template(), n_nodes,
              row, pad, i_split, x_split):
        """2. The band from the goal back to the split node along the predecessors (into
        `chain`, target first), then written out from the split: every grain its moves pay
        for, in order (a move's first grain is the previous move's last, listed once), as
        lattice coordinates (i, j). The last entry of the path is the target the band ends
        on. Returns the chain's moves. Its cost is summed from the target, T(u) = T(v) +
        cost(u, m), as a cost-to-go field sums it, so the recorded cost is the one the
        former engine's field gave."""
        n_moves = 0
        if goal < 0:
            err[b] = 1              # no path to a target: cannot happen on a valid lattice
        else:
            v = goal
            total = ti.cast(0.0, fp)
            while v != x_split and n_moves < n_nodes:
                m = ti.cast(pred[o + v], ti.i32)
                chain[o + n_moves] = v
                n_moves += 1
                u = v - moff[m]
                total = total + move_cost(o, u, m, c[o + u], c[o + v], c, mcoff, mcw, mnc)
                v = u
            bcost[b] = total
        path[b, 0, 0] = i_split
        path[b, 0, 1] = 0
        n_path = 1
        for t in range(n_moves):
            v = chain[o + n_moves - 1 - t]
            m = ti.cast(pred[o + v], ti.i32)
            u = v - moff[m]
            i, j = u // row - pad, u % row - pad
            for kc in range(1, mnc[m]):
                path[b, n_path, 0] = i + mcell[m, kc, 0]
                path[b, n_path, 1] = j + mcell[m, kc, 1]
                n_path += 1
        path_len[b] = n_path
        return n_moves

    @ti.func
    def count_occurrence(b, path: ti.template(), n_path, counted: ti.template(),
                         occurrence: ti.template()):
        """A grain the band crosses twice (two moves touching it) counts once: `counted`
        marks it while counting."""
        for q in range(n_path):
            pi, pj = path[b, q, 0], path[b, q, 1]
            if counted[b, pi, pj] == 0:
                counted[b, pi, pj] = ti.i8(1)
                occurrence[b, pi, pj] += 1
        for q in range(n_path):
            counted[b, path[b, q, 0], path[b, q, 1]] = ti.i8(0)

    @ti.func
    def count_omega(b, path: ti.template(), n_path, i_end, j_end, scratch: ti.template(),
                    omega: ti.template(), n_r, n_h, j_top):
        """Rotating side = inside the curve band + axis + disk: parity of band crossings of
        the ray from a node towards +r (half-open in h); the band's own nodes count one half
        (omega is kept in halves)."""
        for q in range(n_path - 1):
            i1, j1 = path[b, q, 0], path[b, q, 1]
            i2, j2 = path[b, q + 1, 0], path[b, q + 1, 1]
            if j1 != j2:
                lo = ti.min(j1, j2)
                hi = ti.max(j1, j2)
                for jr in range(lo, hi):
                    r = ti.cast(i1, ti.f64) + ti.cast(i2 - i1, ti.f64) * \
                        ti.cast(jr - j1, ti.f64) / ti.cast(j2 - j1, ti.f64)
                    kk = ti.cast(ti.ceil(r), ti.i32) - 1
                    if kk >= 0:
                        scratch[b, kk, jr] ^= ti.i8(1)
        if j_end == j_top and i_end >= 1:   # an open band closes along the top
            scratch[b, i_end - 1, j_top] ^= ti.i8(1)
        for q in range(n_path):
            scratch[b, path[b, q, 0], path[b, q, 1]] |= ti.i8(2)
        for jr in range(n_h):
            par = 0
            for ii in range(n_r):
                ir = n_r - 1 - ii
                t = ti.cast(scratch[b, ir, jr], ti.i32)
                par ^= t & 1
                if t & 2:
                    omega[b, ir, jr] += 1
                else:
                    omega[b, ir, jr] += 2 * par
                scratch[b, ir, jr] = ti.i8(0)

    @ti.func
    def record(b, k, bcost: ti.template(), path: ti.template(), path_len: ti.template(),
               counted: ti.template(), occurrence: ti.template(), omega: ti.template(),
               scratch: ti.template(), rec_kind: ti.template(), rec_end: ti.template(),
               rec_cost: ti.template(), rec_span: ti.template(), n_r, n_h, i_split, j_top):
        """3. Record band k (k >= 0: past the burn-in): its kind, end and cost, its span of
        columns if asked, and the accumulators this case asked for (compiled in or out)."""
        n_path = path_len[b]
        i, j = path[b, n_path - 1, 0], path[b, n_path - 1, 1]
        kind = KIND_CLOSED
        if j == j_top:
            kind = KIND_OPEN
        elif j == 0:
            kind = KIND_BOTTOM
        rec_kind[b, k] = ti.i8(kind)
        rec_end[b, k, 0] = i
        rec_end[b, k, 1] = j
        rec_cost[b, k] = bcost[b]
        if ti.static(want_span):
            lo, hi = i_split, i_split
            for q in range(n_path):
                lo = ti.min(lo, path[b, q, 0])
                hi = ti.max(hi, path[b, q, 0])
            rec_span[b, k, 0] = lo
            rec_span[b, k, 1] = hi
        if ti.static(want_occurrence):
            count_occurrence(b, path, n_path, counted, occurrence)
        if ti.static(want_omega):
            count_omega(b, path, n_path, i, j, scratch, omega, n_r, n_h, j_top)

    @ti.func
    def refresh(b, o, new_step, seed, path: ti.template(), path_len: ti.template(),
                offsets: ti.template(), qtab: ti.template(), w_r: ti.template(),
                p_row: ti.template(), mu: ti.template(), c: ti.template(),
                decreased: ti.template(), n_decreased: ti.template(), n_r, n_h, row, pad):
        """5. Redraw mu within xi of the band (the draw is keyed on the step, so a grain
        reached twice gets the same value twice) and list each grain whose weight went down,
        once, for the repair (repair.py); a weight that went up leaves h a lower bound and
        needs nothing."""
        n_dec = 0
        for q in range(path_len[b]):
            for k_o in range(offsets.shape[0]):
                ni = path[b, q, 0] + offsets[k_o, 0]
                nj = path[b, q, 1] + offsets[k_o, 1]
                if 0 <= ni < n_r and 0 <= nj < n_h:
                    x = padded_node(ni, nj, row, pad)
                    new_mu = draw_mu(qtab, seed, b, new_step, ni * n_h + nj)
                    new_c = ti.cast(w_r[ni] * p_row[nj] * new_mu, fp)
                    if new_c < c[o + x]:
                        decreased[o + n_dec] = x
                        n_dec += 1
                    mu[b, ni, nj] = new_mu
                    c[o + x] = new_c
        n_decreased[b] = n_dec

    @ti.kernel
    def init_replicas(mu: nd(), c: nd(), h: nd(), g: nd(), counted: nd(), ub: nd(),
                      hkey: nd(), hnode: nd(), hpos: nd(), hsize: nd(),
                      w_r: nd(), p_row: nd(), qtab: nd(), moff: nd(), mcoff: nd(), mcw: nd(),
                      mnc: nd(), stop: nd(), seed: ti.u32, j_top: ti.i32,
                      pad: ti.i32):
        """Draw mu (step 0), build c, and solve h exactly: a Dijkstra from every target
        (repair.lower_from from h = infinity, the targets at 0) over the whole lattice. The
        pad (layout.py) gets c = 0 and h = infinity, and keeps them."""
        B, n_r, n_h = mu.shape[0], mu.shape[1], mu.shape[2]
        size = stop.shape[0]
        row = n_h + 2 * pad
        ti.loop_config(block_dim=1)
        for b in range(B):
            o = b * size
            hsize[b] = 0
            ub[b] = ti.cast(INF, fp)         # no previous band: the first search is unlimited
            for x in range(size):
                c[o + x] = ti.cast(0.0, fp)
                h[o + x] = ti.cast(INF, fp)
                g[o + x] = ti.cast(INF, fp)      # what every search starts from (search.py)
                hpos[o + x] = -1
            for i, j in ti.ndrange(n_r, n_h):
                mu[b, i, j] = draw_mu(qtab, seed, b, 0, i * n_h + j)
                c[o + padded_node(i, j, row, pad)] = w_r[i] * p_row[j] * mu[b, i, j]
                if ti.static(want_occurrence):
                    counted[b, i, j] = ti.i8(0)
            for i, j in ti.ndrange(n_r, n_h):
                if is_target(i, j, j_top):
                    x = padded_node(i, j, row, pad)
                    h[o + x] = ti.cast(0.0, fp)
                    heap_set(b, o, x, h[o + x], hkey, hnode, hpos, hsize)
            lower_from(b, o, c, h, moff, mcoff, mcw, mnc, stop, hkey, hnode, hpos, hsize)

    # The step kernel. `phase` < 0 runs a whole band (every step above, in order); phase
    # p >= 0 runs only step p of one band, so the benchmark can time the steps one by one
    # (bench.bench_breakdown). One kernel serves both, so the timed steps are the same code.
    # In the order of BandEngine.PHASES.
    PH_SEARCH, PH_TRACE, PH_RECORD, PH_UPDATE, PH_REFRESH, PH_REPAIR = range(6)

    @ti.kernel
    def advance(mu: nd(), c: nd(), h: nd(), g: nd(), g_expanded: nd(), pred: nd(), counted: nd(),
                hkey: nd(), hnode: nd(), hpos: nd(), hsize: nd(), expanded: nd(), chain: nd(),
                n_expanded: nd(), decreased: nd(), n_decreased: nd(), goal: nd(), nmoves: nd(),
                ub: nd(), bcost: nd(),
                w_r: nd(), p_row: nd(), qtab: nd(), moff: nd(), mcoff: nd(), mcell: nd(),
                mcw: nd(), mnc: nd(), stop: nd(), xm: nd(), xoff: nd(), offsets: nd(),
                path: nd(), path_len: nd(), occurrence: nd(), omega: nd(), scratch: nd(),
                rec_kind: nd(), rec_end: nd(), rec_cost: nd(), rec_span: nd(), steps_done: nd(),
                err: nd(), work: nd(), seed: ti.u32, n_steps: ti.i32, burn_in: ti.i32,
                i_split: ti.i32, j_top: ti.i32, pad: ti.i32, phase: ti.i32):
        """n_steps bands for every replica (phase < 0); bands past the burn-in are recorded.
        phase >= 0: only that step of the current band (n_steps ignored)."""
        B, n_r, n_h = mu.shape[0], mu.shape[1], mu.shape[2]
        n_nodes = n_r * n_h
        size = stop.shape[0]
        row = n_h + 2 * pad
        x_split = padded_node(i_split, 0, row, pad)
        ti.loop_config(block_dim=1)
        for b in range(B):
            o = b * size
            n_loop = n_steps if phase < 0 else 1
            for _s in range(n_loop):
                step = steps_done[b]
                if phase < 0 or phase == PH_SEARCH:
                    # the refresh's list of decreased grains is free until the refresh: the
                    # search lists the targets it pops there
                    goal[b], n_expanded[b] = search(b, o, ub, c, h, g, g_expanded, pred,
                                                    expanded, decreased, moff, mcoff, mcw, mnc,
                                                    stop, hkey, hnode, hpos, hsize, x_split)
                    work[b, 0] += n_expanded[b]
                if phase < 0 or phase == PH_TRACE:
                    nmoves[b] = trace(b, o, goal[b], pred, c, moff, mcoff, mcell, mcw, mnc,
                                      chain, path, path_len, bcost, err, n_nodes, row, pad,
                                      i_split, x_split)
                if (phase < 0 or phase == PH_RECORD) and step >= burn_in:
                    record(b, step - burn_in, bcost, path, path_len, counted, occurrence, omega,
                           scratch, rec_kind, rec_end, rec_cost, rec_span, n_r, n_h, i_split,
                           j_top)
                if (phase < 0 or phase == PH_UPDATE) and goal[b] >= 0:
                    update(b, o, goal[b], n_expanded[b], h, g, g_expanded, expanded)
                if phase < 0 or phase == PH_REFRESH:
                    refresh(b, o, step + 1, seed, path, path_len, offsets, qtab, w_r, p_row, mu,
                            c, decreased, n_decreased, n_r, n_h, row, pad)
                if phase < 0 or phase == PH_REPAIR:
                    work[b, 1] += repair(b, o, decreased, n_decreased, c, h, moff, mcoff, mcw,
                                         mnc, stop, xm, xoff, hkey, hnode, hpos, hsize)
                    ub[b] = chain_cost(b, o, nmoves[b], chain, pred, c, moff, mcoff, mcw, mnc)
                    steps_done[b] = step + 1

    kernels = {"init": init_replicas, "advance": advance}
    _KERNELS[key] = kernels
    return kernels
