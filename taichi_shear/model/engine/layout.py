"""How a replica's nodes lie in memory: the lattice padded by the stencil's reach, flat.

The engine's per-node arrays (c, h, g, pred, hpos) hold every replica's lattice one
after the other, each as (n_r + 2 pad) x (n_h + 2 pad) nodes in row-major order, where pad
is the stencil's reach (the longest move's largest |di| or |dj|). Node (i, j) of replica b is
b * size + (i + pad) * row + (j + pad), and a move or a grain of it is a constant offset
di * row + dj. Why: a move from an inside node then always lands in the array, so the
kernels' inner loops need no bounds test and no two-index arithmetic per neighbour; the
pad itself is made to fail every test instead (`tables`):
  * h is infinite there, so no move into the pad can ever win;
  * `stop` is 1 there and on the targets, so no move *from* them is ever followed (a band
    ends on a target; the pad is not the lattice);
  * c is 0 there, so a move into the pad has a finite cost (and then loses on h).
Index order is kept: (i, j) < (i', j') lexicographically iff their padded indices are, so
the search's tie rule (the smallest node) is the same as on the plain lattice.

Everything outside the kernels (the checkpoint, `BandEngine.fields`, the tests) sees the
plain (n_r, n_h) grids: `interior` and `embed` convert.
"""
import numpy as np

__all__ = ["Layout", "MAX_CELLS"]

#: The most grains one move of any stencil pays for (48 neighbours: 8). The device's move
#: tables are flat, a row of MAX_CELLS per move (`mcoff`, `mcw`), so a row starts at a
#: compile-time multiple of m: no stride is loaded per move. (Here, not in stencil.py, so
#: that the layout and the memory estimate need no taichi.)
MAX_CELLS = 8


class Layout:
    """The padded, flat layout of one lattice (module docstring)."""

    def __init__(self, lattice):
        self.pad = max(max(abs(a), abs(b)) for a, b, _ in lattice.moves)
        self.n_r, self.n_h = lattice.n_r, lattice.n_h
        self.row = self.n_h + 2 * self.pad
        self.size = (self.n_r + 2 * self.pad) * self.row

    def node(self, i, j):
        """The flat index of node (i, j) within a replica."""
        return (i + self.pad) * self.row + (j + self.pad)

    def ij(self, flat):
        """Flat indices within a replica as their nodes (i, j): an (n, 2) int array, the
        inverse of `node`."""
        flat = np.asarray(flat)
        return np.stack([flat // self.row - self.pad, flat % self.row - self.pad], axis=1)

    def offset(self, di, dj):
        """The flat offset of a move or grain (di, dj)."""
        return di * self.row + dj

    def embed(self, grid, fill):
        """Grids (..., n_r, n_h) as flat padded arrays (..., size), the pad set to fill."""
        grid = np.asarray(grid)
        p, lead = self.pad, grid.shape[:-2]
        out = np.full(lead + (self.n_r + 2 * p, self.row), fill, dtype=grid.dtype)
        out[..., p:p + self.n_r, p:p + self.n_h] = grid
        return out.reshape(lead + (self.size,))

    def interior(self, flat):
        """Flat padded arrays (..., size) as the grids (..., n_r, n_h) they hold."""
        flat = np.asarray(flat)
        p, lead = self.pad, flat.shape[:-1]
        grid = flat.reshape(lead + (self.n_r + 2 * p, self.row))
        return np.ascontiguousarray(grid[..., p:p + self.n_r, p:p + self.n_h])

    def tables(self, lattice, xcell):
        """The stencil's tables in flat offsets, and where no move is followed from (module
        docstring): (stop (size,) int8, 1 on the pad and the targets, 0 elsewhere; moff
        (n_moves,) each move's offset; mcoff (n_moves * MAX_CELLS,) each grain's offset, a
        row per move, 0 past mnc (stencil.py); xoff (n_x + 1,) each interior crosser's
        offset, int32)."""
        stop = self.embed(lattice.target_mask().astype(np.int8), 1)
        mcoff = np.zeros((len(lattice.moves), MAX_CELLS), dtype=np.int32)
        for m, cells in enumerate(lattice.cells):
            mcoff[m, :len(cells)] = [self.offset(di, dj) for di, dj, _ in cells]
        moff = np.array([self.offset(a, b) for a, b, _ in lattice.moves], dtype=np.int32)
        xoff = np.array([self.offset(di, dj) for di, dj in xcell], dtype=np.int32)
        return stop, moff, mcoff.reshape(-1), xoff
