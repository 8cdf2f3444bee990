"""The engine: all replicas of one case, resident in Taichi ndarrays (host side).

`BandEngine` allocates a case's arrays (the one table `array_specs` of sizes.py, shared with
`memory_estimate`), uploads the lattice's data (radial weights, row pressures, the quantile
table of P(mu_eff), the stencil's moves with the grains each pays for, the refresh offsets),
and drives the kernels of kernels.py chunk by chunk; `export` is the one way out to NumPy and
`get_state`/`set_state` the checkpoint of a case between chunks. The algorithm itself (an
A* search per band over a lower bound of the cost-to-go that the bands keep sharp, trace,
record, refresh, repair) is described in kernels.py.
"""

import math

import numpy as np
import taichi as ti

from .kernels import kernels
from ..lattice import Lattice
from .layout import Layout
from .sizes import array_specs, memory_estimate
from .stencil import MAX_CELLS, crossers

__all__ = ["BandEngine", "array_specs", "memory_estimate", "refresh_offsets"]


def refresh_offsets(xi: float):
    """Lattice offsets within Euclidean distance xi (in grains) of a band node."""
    m = int(math.floor(xi))
    return [(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1) if a * a + b * b <= xi * xi]


_TI_DTYPES = {"f32": ti.f32, "f64": ti.f64, "i32": ti.i32, "i8": ti.i8, "i64": ti.i64}


class BandEngine:
    """All replicas of one case, resident in Taichi ndarrays.

    Args:
        lattice: the case's Lattice.
        strengths: a Strengths (its quantile table is uploaded once).
        n_replicas: independent replicas, run one per thread.
        n_bands: bands to record per replica (after the burn-in).
        burn_in: bands discarded first, per replica.
        xi: refresh radius in grains (0: the band's own nodes).
        seed: 32-bit seed; with the replica index and step it keys every draw.
        precision: "f32" or "f64".
        want_occurrence, want_omega: allocate and fill these accumulators only if asked.
    """

    def __init__(self, lattice: Lattice, strengths, n_replicas: int, n_bands: int, burn_in: int,
                 xi: float, seed: int, precision: str = "f64",
                 want_occurrence: bool = True, want_omega: bool = True):
        self.lattice = lattice
        self.n_replicas, self.n_bands, self.burn_in = n_replicas, n_bands, burn_in
        self.seed = int(seed) & 0xFFFFFFFF
        self.fp = {"f32": ti.f32, "f64": ti.f64}[precision]
        self.np_fp = {"f32": np.float32, "f64": np.float64}[precision]
        self.want_span = lattice.geometry == "linear"
        self.layout = Layout(lattice)
        self._k = kernels(self.fp, want_occurrence, want_omega, self.want_span)
        for name, (dtype, shp) in array_specs(lattice, n_replicas, n_bands, precision,
                                              want_occurrence, want_omega).items():
            setattr(self, name, ti.ndarray(_TI_DTYPES[dtype], shp))
        self.want_occurrence, self.want_omega = want_occurrence, want_omega
        self.w_r = self._upload(lattice.radial_weight)
        self.p_row = self._upload(lattice.row_factor)    # p(h) s(h): layers.py
        qtab = strengths.quantile_table()     # a scipy ppf for the skewed families: once
        self.qtab = self._upload(qtab)
        # The grains each move pays for, and their weights, as data, not literals (a Python
        # float literal would be rounded to Taichi's default_fp before any cast); padded to
        # MAX_CELLS (stencil.py), mnc[m] of them used.
        n_moves, width = len(lattice.moves), MAX_CELLS
        assert lattice.max_cells <= MAX_CELLS
        # move_cost (stencil.py) takes a move's first grain as its start, its last as its end
        assert all(tuple(cells[0][:2]) == (0, 0) and tuple(cells[-1][:2]) == tuple(mv[:2])
                   and len(cells) >= 2 for cells, mv in zip(lattice.cells, lattice.moves))
        cell = np.zeros((n_moves, width, 2), dtype=np.int32)
        weight = np.zeros((n_moves, width), dtype=self.np_fp)
        for m, cells in enumerate(lattice.cells):
            cell[m, :len(cells)] = [(di, dj) for di, dj, _ in cells]
            weight[m, :len(cells)] = [w for _, _, w in cells]
        self.mcell = ti.ndarray(ti.i32, cell.shape)      # as (di, dj): the band's grains
        self.mcell.from_numpy(cell)
        self.mcw = self._upload(weight.reshape(-1))
        self.mnc = ti.ndarray(ti.i32, n_moves)
        self.mnc.from_numpy(np.array([len(c) for c in lattice.cells], dtype=np.int32))
        # the flat table of interior crossers (stencil.py); the moves and grains as offsets
        # in the padded layout, and where no move is followed from (layout.py)
        xm, xcell = crossers(lattice)
        stop, moff, mcoff, xoff = self.layout.tables(lattice, xcell)
        self.stop = ti.ndarray(ti.i8, stop.shape)
        self.stop.from_numpy(stop)
        self.moff, self.mcoff, self.xm, self.xoff = (self._upload_ints(a)
                                                     for a in (moff, mcoff, xm, xoff))
        for arr in (self.occurrence, self.omega, self.steps_done, self.err, self.work):
            arr.fill(0)
        self.scratch.from_numpy(np.zeros(self.scratch.shape, dtype=np.int8))
        self.offsets = self._upload_ints(np.array(refresh_offsets(xi)).reshape(-1, 2))
        self._k["init"](self.mu, self.c, self.h, self.g, self.counted, self.ub, self.hkey,
                        self.hnode, self.hpos, self.hsize, self.w_r, self.p_row, self.qtab,
                        self.moff, self.mcoff, self.mcw, self.mnc, self.stop,
                        self.seed, lattice.j_top, self.layout.pad)
        self.steps = 0

    @staticmethod
    def _upload_ints(values):
        """An int table (any shape) as an int32 ndarray."""
        values = np.ascontiguousarray(values, dtype=np.int32)
        arr = ti.ndarray(ti.i32, values.shape)
        arr.from_numpy(values)
        return arr

    def _upload(self, values):
        """A float table (any shape) as an ndarray in the engine's precision."""
        values = np.ascontiguousarray(values, dtype=self.np_fp)
        arr = ti.ndarray(self.fp, values.shape)
        arr.from_numpy(values)
        return arr

    @property
    def total_steps(self) -> int:
        return self.burn_in + self.n_bands

    def advance(self, n_steps: int):
        """Run n_steps more bands in every replica (clipped to burn-in + bands)."""
        n_steps = min(n_steps, self.total_steps - self.steps)
        if n_steps <= 0:
            return 0
        self._run(n_steps, -1)
        self.steps += n_steps
        return n_steps

    #: The steps of one band, in order (kernels.py): `advance_phase` runs one of them.
    PHASES = ("search", "trace", "record", "update", "refresh", "repair")

    def advance_phase(self, phase: str):
        """Run one step of the current band in every replica: the benchmark's way to time
        the steps one by one. Running every phase of PHASES in order is one `advance(1)`,
        exactly (the same code, the same numbers). Returns 1 when the band is complete."""
        if self.steps >= self.total_steps:
            raise RuntimeError("no band left to run")
        p = self.PHASES.index(phase)
        self._run(1, p)
        if p == len(self.PHASES) - 1:
            self.steps += 1
            return 1
        return 0

    def _run(self, n_steps: int, phase: int):
        lat = self.lattice
        self._k["advance"](self.mu, self.c, self.h, self.g, self.g_expanded, self.pred,
                           self.counted, self.hkey, self.hnode, self.hpos, self.hsize,
                           self.expanded, self.chain, self.n_expanded, self.decreased,
                           self.n_decreased, self.goal, self.nmoves, self.ub, self.bcost,
                           self.w_r, self.p_row, self.qtab, self.moff, self.mcoff, self.mcell,
                           self.mcw, self.mnc, self.stop, self.xm, self.xoff, self.offsets,
                           self.path, self.path_len,
                           self.occurrence, self.omega, self.scratch, self.rec_kind, self.rec_end,
                           self.rec_cost, self.rec_span, self.steps_done, self.err, self.work,
                           self.seed, n_steps,
                           self.burn_in, lat.i_split, lat.j_top, self.layout.pad, phase)

    def export(self) -> dict:
        """The one way out to NumPy: accumulators and records recorded so far.

        Returns:
            dict with "records_kind" (B, n) int8, "records_end" (B, n, 2) int32 (i, j),
            "records_cost" (B, n), "n_recorded" (int), and, if allocated, "occurrence"
            (B, n_r, n_h) band counts and "omega_halves" (B, n_r, n_h) rotating-side counts
            in halves (band nodes count 1, inside nodes 2).
        Raises:
            RuntimeError: a replica lost its way to a target (a bug, never expected).
        """
        if self.err.to_numpy().any():
            raise RuntimeError("a replica found no path to a target; the lattice is inconsistent")
        n = max(0, self.steps - self.burn_in)
        out = {
            "n_recorded": n,
            "records_kind": self.rec_kind.to_numpy()[:, :n],
            "records_end": self.rec_end.to_numpy()[:, :n],
            "records_cost": self.rec_cost.to_numpy()[:, :n].astype(np.float64),
            # the engine's work, summed over replicas (burn-in included): a speed measure
            # that does not depend on the machine
            "nodes_settled": int(self.work.to_numpy()[:, 0].sum()),   # expanded by a search
            "nodes_lowered": int(self.work.to_numpy()[:, 1].sum()),   # lowered by a repair
        }
        if self.want_span:
            out["records_span"] = self.rec_span.to_numpy()[:, :n]
        if self.want_occurrence:
            out["occurrence"] = self.occurrence.to_numpy()
        if self.want_omega:
            out["omega_halves"] = self.omega.to_numpy()
        return out

    # --- checkpoint / resume: the whole state of a case between two chunks ---
    #: Every array a later band reads. The per-band scratch (g, g_expanded, pred, counted,
    #: scratch, the heap, expanded, decreased, chain and their lengths) is empty, zero or
    #: infinite (g) between bands, as a new engine has it, and is not part of the state.
    STATE_ARRAYS = ("mu", "c", "h", "ub", "steps_done", "err", "work", "occurrence", "omega",
                    "rec_kind", "rec_end", "rec_cost", "path", "path_len")

    #: The state arrays the device keeps padded (layout.py), with what their pad holds: a
    #: checkpoint holds their (B, n_r, n_h) grids, so it does not depend on the layout.
    PADDED_STATE = {"c": 0.0, "h": np.inf}

    @property
    def state_arrays(self) -> tuple:
        """STATE_ARRAYS, plus the band spans where they are recorded (the linear cell)."""
        return self.STATE_ARRAYS + (("rec_span",) if self.want_span else ())

    def _grid(self, name):
        """A padded per-node array (c, h) as its (B, n_r, n_h) grids."""
        return self.layout.interior(getattr(self, name).to_numpy().reshape(self.n_replicas, -1))

    def get_state(self) -> dict:
        """The engine's state as NumPy arrays (plus "steps"); `set_state` on an engine built
        with the same arguments continues exactly where this one stopped."""
        state = {name: (self._grid(name) if name in self.PADDED_STATE
                        else getattr(self, name).to_numpy()) for name in self.state_arrays}
        state["steps"] = np.array(self.steps, dtype=np.int64)
        return state

    def set_state(self, state: dict):
        """Load a state saved by `get_state` from an engine with the same arguments.

        Raises:
            ValueError: an array is missing or has another shape or dtype (another case).
        """
        grid = (self.n_replicas, self.lattice.n_r, self.lattice.n_h)
        for name in self.state_arrays:
            arr = getattr(self, name)
            want = np.dtype(arr.to_numpy().dtype)
            shape = grid if name in self.PADDED_STATE else tuple(arr.shape)
            got = state.get(name)
            if got is None or tuple(got.shape) != shape or got.dtype != want:
                raise ValueError(f"checkpoint does not match this case: array {name!r}")
        for name in self.state_arrays:
            values = state[name]
            if name in self.PADDED_STATE:
                values = self.layout.embed(values, self.PADDED_STATE[name]).reshape(-1)
            getattr(self, name).from_numpy(np.ascontiguousarray(values))
        self.steps = int(state["steps"])

    # Introspection used by tests and the benchmark (not needed for runs).
    def fields(self) -> dict:
        """mu, h and c of every replica as (B, n_r, n_h) grids."""
        return {"mu": self.mu.to_numpy(), "h": self._grid("h"), "c": self._grid("c")}

    def last_band(self, b: int):
        """Nodes (i, j) of replica b's most recent band, split node first."""
        n = int(self.path_len.to_numpy()[b])
        return self.path.to_numpy()[b, :n].copy()

    def last_move_ends(self, b: int):
        """The move ends (i, j) of replica b's most recent band, target first (the split
        node, where the chain starts, is not listed)."""
        n = int(self.nmoves.to_numpy()[b])
        return self.layout.ij(self.chain.to_numpy().reshape(self.n_replicas, -1)[b, :n])
