"""The (r, h) lattice of the fluctuating-band model: grains, stencils, move costs.

Node (i, j) sits at r = i d, h = j d and stands for one grain: the unit cell centred on it.
Node weight c = (r/R)^2 * p(h) * mu. A move u -> u + (a, b) is a straight segment; with the
default move cost "grains" it pays the line integral of c along the segment, i.e. the sum over
the grains it crosses of (length inside the grain) * c(grain), and the band is every grain its
moves cross: a connected chain one grain wide, as in the paper. With "endpoints" (the older
convention) a move of length L pays L * (c_u + c_v) / 2 and the band is its move endpoints
only, so a long move hops over the grains between them without paying or refreshing them.
Both conventions are the same data to the engine: per move, the grains it touches and a weight
for each. The band starts at the split node (R/d, 0) and ends on the first target: the top row
(open) or the axis column (closed; "bottom" when it reaches the axis along h = 0).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .physics import pressure

__all__ = ["STENCILS", "MOVE_COSTS", "GEOMETRIES", "stencil_moves", "move_cells", "Lattice",
           "KIND_OPEN", "KIND_CLOSED", "KIND_BOTTOM", "KIND_NAMES", "default_half_width",
           "HALF_WIDTH_MIN", "HALF_WIDTH_PER_ROW"]

STENCILS = (4, 8, 16, 32, 48)
MOVE_COSTS = ("grains", "endpoints")
#: The cells: the split-bottom disk (an (r, h) half-plane, weight r^2) and the linear
#: split-bottom cell (an (x, h) plane, translation invariant along the split: weight 1).
GEOMETRIES = ("disk", "linear")
_STENCIL_REACH = {8: 1, 16: 2, 32: 3, 48: 4}

# Band kinds as stored in per-band records (int codes shared with the kernels).
KIND_OPEN, KIND_CLOSED, KIND_BOTTOM = 0, 1, 2
KIND_NAMES = ("open", "closed", "bottom")


def stencil_moves(stencil: int):
    """Moves (a, b) = (di, dj) of a stencil with their lengths.

    4: von Neumann. 8, 16, 32, 48: every (a, b) with gcd(|a|, |b|) = 1 and
    max(|a|, |b|) <= m, m = 1, 2, 3, 4; such a move passes through no other node (though it
    crosses the grains between its ends: see `move_cells`).

    Returns:
        list of (a, b, length) tuples, in a fixed order (ties in the trace resolve by it).
    Raises:
        ValueError: stencil not in STENCILS.
    """
    if stencil not in STENCILS:
        raise ValueError(f"stencil must be one of {STENCILS} (got {stencil!r})")
    if stencil == 4:
        moves = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    else:
        m = _STENCIL_REACH[stencil]
        moves = [(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1)
                 if (a, b) != (0, 0) and math.gcd(abs(a), abs(b)) == 1]
        # Inward/upward moves first: the band mostly rises towards the axis.
        moves.sort(key=lambda ab: (-ab[1], ab[0], abs(ab[0]) + abs(ab[1])))
    return [(a, b, math.hypot(a, b)) for a, b in moves]


def move_cells(a: int, b: int, move_cost: str = "grains"):
    """The grains a move (a, b) pays for: `_move_cells`, computed once per move (every case of
    a scenario has the same stencil, and its exact traversal costs a millisecond a move)."""
    return list(_move_cells(a, b, move_cost))


@functools.lru_cache(maxsize=None)
def _move_cells(a: int, b: int, move_cost: str):
    """The grains a move (a, b) from (0, 0) pays for, with the weight of each.

    "grains": an exact grid traversal (Amanatides-Woo) of the segment (0, 0) -> (a, b) through
    the unit cells centred on the nodes; each cell it crosses with a length > 0 is listed with
    that length. Where the segment passes exactly through a cell corner (a and b both odd, at
    the midpoint) it touches the two corner cells over zero length: they are not crossed, and
    the chain steps diagonally there, as it does for an 8-neighbour move.
    "endpoints": the two end cells, each with half the move's length.

    Returns:
        list of (di, dj, length), in order along the segment: first (0, 0), last (a, b); the
        lengths add up to hypot(a, b).
    """
    from fractions import Fraction

    L = math.hypot(a, b)
    if move_cost == "endpoints":
        return ((0, 0, 0.5 * L), (a, b, 0.5 * L))
    if move_cost != "grains":
        raise ValueError(f"move_cost must be one of {MOVE_COSTS} (got {move_cost!r})")
    # Parameters t in (0, 1) where the segment crosses a cell boundary x = k + 1/2 or
    # y = l + 1/2, exactly (fractions), so a corner crossing is one t, not two.
    ts = {Fraction(0), Fraction(1)}
    for n in (a, b):
        for k in range(min(0, n), max(0, n)):
            ts.add(Fraction(2 * k + 1, 2 * n))
    ts = sorted(ts)
    cells = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        tm = (t0 + t1) / 2
        # the cell holding the midpoint of this piece: round to the nearest node (never a tie)
        i, j = math.floor(a * tm + Fraction(1, 2)), math.floor(b * tm + Fraction(1, 2))
        cells.append((i, j, float(t1 - t0) * L))
    assert cells[0][:2] == (0, 0) and cells[-1][:2] == (a, b)
    return tuple(cells)


#: The linear cell (geometry "linear"): the default columns on each side of the split: HALF_WIDTH_MIN + HALF_WIDTH_PER_ROW * H/d.
#: Why about H: column 0 is a target of the kernels, so a band may end there; a detour to it
#: runs a horizontal distance D at the pressure of its height, while the climb from there to
#: the top costs at most the remaining depth times that pressure (p falls with h), so the
#: top wins once D > H. Measured at H/d = 40 (8 x 300 bands): under a uniform pressure
#: (lam = 0) 2397 of 2400 bands ran to the edge at a half-width of 0.9 H, 303 at 1.0 H, 1 at
#: 1.1 H, none at 1.2 H; at lam = inf 2363 at 0.5 H, none at 0.75 H. The width study
#: (benchmarks/linear_width.md) found no band at a side edge at this default, H/d = 10-400.
HALF_WIDTH_MIN = 12
HALF_WIDTH_PER_ROW = 1.2


def default_half_width(n_rows: int) -> int:
    """Columns on each side of the split for a layer n_rows = H/d grains high."""
    return int(HALF_WIDTH_MIN + math.ceil(HALF_WIDTH_PER_ROW * n_rows))


@dataclass(frozen=True)
class Lattice:
    """Geometry of one case's lattice.

    Args:
        H_over_R: layer height H/R (> 0).
        R_over_d: disk radius in grain diameters (the lattice unit).
        stencil: 4, 8, 16, 32 or 48.
        lam: g~/P~ in [0, inf].
        move_cost: "grains" (default: a move pays every grain it crosses) or "endpoints".
        margin: extra columns beyond the split, in units of d. The band pays r^2 for every
            step outwards, so it stays near r <= R; `margin` only has to be wide enough that
            results do not depend on it (tested). In the linear cell: the columns on each side
            of the split (0: `default_half_width`).
        geometry: "disk" (default) or "linear": columns x = (i - i_split) d with weight 1, the
            split in the middle; column 0 (a target) is then the left side edge, and a band
            ending there has reached it (see model/linear.py).
    """
    H_over_R: float
    R_over_d: int
    stencil: int
    lam: float
    margin: int = 0
    move_cost: str = "grains"
    geometry: str = "disk"
    #: a normalized stack of layers (model/layers.py); () is one uniform material
    layers: tuple = ()

    def __post_init__(self):
        if self.geometry == "linear":
            if self.margin == 0:
                object.__setattr__(self, "margin", default_half_width(self.n_h - 1))
        elif self.margin == 0:
            # Default margin: 10 % of R, at least 4 grains; fluctuations rarely push a band
            # more than a few grains past the split.
            object.__setattr__(self, "margin", max(4, int(math.ceil(0.1 * self.R_over_d))))

    @property
    def i_split(self) -> int:
        return int(self.margin) if self.geometry == "linear" else int(self.R_over_d)

    @property
    def n_r(self) -> int:
        return self.i_split + 1 + self.margin

    @property
    def n_h(self) -> int:
        return int(round(self.H_over_R * self.R_over_d)) + 1

    @property
    def j_top(self) -> int:
        return self.n_h - 1

    @property
    def n_nodes(self) -> int:
        return self.n_r * self.n_h

    @cached_property
    def moves(self):
        return stencil_moves(self.stencil)

    @cached_property
    def cells(self):
        """Per stencil move, the grains it pays for: list of [(di, dj, length), ...]."""
        return [move_cells(a, b, self.move_cost) for a, b, _ in self.moves]

    @property
    def max_cells(self) -> int:
        """The most grains one move touches (2 with "endpoints")."""
        return max(len(c) for c in self.cells)

    def _steps(self, nodes: np.ndarray):
        """(start node, grains it pays for) of each move of a chain of move endpoints."""
        index = {(a, b): m for m, (a, b, _) in enumerate(self.moves)}
        for u, v in zip(nodes[:-1], nodes[1:]):
            u = (int(u[0]), int(u[1]))
            yield u, self.cells[index[(int(v[0]) - u[0], int(v[1]) - u[1])]]

    def expand(self, nodes: np.ndarray) -> np.ndarray:
        """The band of a chain of move endpoints: every grain its moves pay for, in order
        (each move's first grain is the previous move's last, listed once)."""
        out = [tuple(nodes[0])]
        for (i, j), cells in self._steps(nodes):
            out.extend((i + di, j + dj) for di, dj, _ in cells[1:])
        return np.array(out, dtype=np.int64)

    def path_cost(self, c: np.ndarray, nodes: np.ndarray) -> float:
        """Cost of a chain of move endpoints under node weights c (n_r, n_h)."""
        return float(sum(w * c[i + di, j + dj] for (i, j), cells in self._steps(nodes)
                         for di, dj, w in cells))

    @cached_property
    def radial_weight(self) -> np.ndarray:
        """(r/R)^2 at each column i (float64); 1 in the linear cell (no curvature)."""
        if self.geometry == "linear":
            return np.ones(self.n_r, dtype=np.float64)
        return (np.arange(self.n_r, dtype=np.float64) / self.R_over_d) ** 2

    @cached_property
    def column_position(self) -> np.ndarray:
        """Each column's position over R: r/R in the disk, x/R (the split at 0) in the
        linear cell."""
        return (np.arange(self.n_r, dtype=np.float64) - (self.i_split if self.geometry ==
                                                         "linear" else 0)) / self.R_over_d

    @cached_property
    def row_pressure(self) -> np.ndarray:
        """p(h) at each row j, with the lattice's own H = j_top d so the top row is exact."""
        H = self.j_top / self.R_over_d
        return pressure(np.arange(self.n_h, dtype=np.float64) / self.R_over_d, H, self.lam)

    @cached_property
    def row_factor(self) -> np.ndarray:
        """q(h) = p(h) s(h) at each row j: what multiplies (r/R)^2 Q(u) in a grain's weight.
        Without layers it is row_pressure itself (the same array: today's numbers); with
        layers p is lithostatic through them and s is the strength of the grain's layer
        (layers.Stack), folded in here so the kernels need no change."""
        if not self.layers:
            return self.row_pressure
        from .layers import Stack

        H = self.j_top / self.R_over_d
        return Stack(self.layers, H, self.lam).row_factor(
            np.arange(self.n_h, dtype=np.float64) / self.R_over_d)

    def node_weight(self, mu: np.ndarray) -> np.ndarray:
        """c = (r/R)^2 q(h) mu for a strength field mu of shape (n_r, n_h)."""
        return self.radial_weight[:, None] * self.row_factor[None, :] * mu

    def target_mask(self) -> np.ndarray:
        """Bool (n_r, n_h): the top row and the axis column, where a band ends."""
        mask = np.zeros((self.n_r, self.n_h), dtype=bool)
        mask[0, :] = True
        mask[:, self.j_top] = True
        return mask
