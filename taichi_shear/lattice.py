"""The (r, h) lattice of the fluctuating-band model: nodes, stencils, node weights.

Node (i, j) sits at r = i d, h = j d. Node weight c = (r/R)^2 * p(h) * mu; an edge u -> v of
Euclidean length L (in units of d) costs L * (c_u + c_v) / 2. The band starts at the split
node (R/d, 0) and ends on the first target: the top row (open) or the axis column (closed;
"bottom" when it reaches the axis along h = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .physics import pressure

__all__ = ["STENCILS", "stencil_moves", "Lattice", "KIND_OPEN", "KIND_CLOSED", "KIND_BOTTOM",
           "KIND_NAMES"]

STENCILS = (4, 8, 16, 32)

# Band kinds as stored in per-band records (int codes shared with the kernels).
KIND_OPEN, KIND_CLOSED, KIND_BOTTOM = 0, 1, 2
KIND_NAMES = ("open", "closed", "bottom")


def stencil_moves(stencil: int):
    """Moves (a, b) = (di, dj) of a stencil with their lengths.

    4: von Neumann. 8, 16, 32: every (a, b) with gcd(|a|, |b|) = 1 and max(|a|, |b|) <= m,
    m = 1, 2, 3; such moves never jump over a lattice node, so a band is a chain of nodes.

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
        m = {8: 1, 16: 2, 32: 3}[stencil]
        moves = [(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1)
                 if (a, b) != (0, 0) and math.gcd(abs(a), abs(b)) == 1]
        # Inward/upward moves first: the band mostly rises towards the axis.
        moves.sort(key=lambda ab: (-ab[1], ab[0], abs(ab[0]) + abs(ab[1])))
    return [(a, b, math.hypot(a, b)) for a, b in moves]


@dataclass(frozen=True)
class Lattice:
    """Geometry of one case's lattice.

    Args:
        H_over_R: layer height H/R (> 0).
        R_over_d: disk radius in grain diameters (the lattice unit).
        stencil: 4, 8, 16 or 32.
        lam: g~/P~ in [0, inf].
        margin: extra columns beyond the split, in units of d. The band pays r^2 for every
            step outwards, so it stays near r <= R; `margin` only has to be wide enough that
            results do not depend on it (tested).
    """
    H_over_R: float
    R_over_d: int
    stencil: int
    lam: float
    margin: int = 0

    def __post_init__(self):
        if self.margin == 0:
            # Default margin: 10 % of R, at least 4 grains; fluctuations rarely push a band
            # more than a few grains past the split.
            object.__setattr__(self, "margin", max(4, int(math.ceil(0.1 * self.R_over_d))))

    @property
    def i_split(self) -> int:
        return int(self.R_over_d)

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
    def radial_weight(self) -> np.ndarray:
        """(r/R)^2 at each column i (float64)."""
        return (np.arange(self.n_r, dtype=np.float64) / self.R_over_d) ** 2

    @cached_property
    def row_pressure(self) -> np.ndarray:
        """p(h) at each row j, with the lattice's own H = j_top d so the top row is exact."""
        H = self.j_top / self.R_over_d
        return pressure(np.arange(self.n_h, dtype=np.float64) / self.R_over_d, H, self.lam)

    def node_weight(self, mu: np.ndarray) -> np.ndarray:
        """c = (r/R)^2 p(h) mu for a strength field mu of shape (n_r, n_h)."""
        return self.radial_weight[:, None] * self.row_pressure[None, :] * mu

    def target_mask(self) -> np.ndarray:
        """Bool (n_r, n_h): the top row and the axis column, where a band ends."""
        mask = np.zeros((self.n_r, self.n_h), dtype=bool)
        mask[0, :] = True
        mask[:, self.j_top] = True
        return mask

    def classify(self, i_end: int, j_end: int) -> int:
        """Kind code of a band ending at node (i_end, j_end)."""
        if j_end == self.j_top:
            return KIND_OPEN
        return KIND_BOTTOM if j_end == 0 else KIND_CLOSED
