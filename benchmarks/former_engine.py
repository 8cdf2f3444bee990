"""What the two studies of the former engine share (reset_region.py, adaptive_astar.py).

Both drive a BandEngine of commit c9a9ed6, the engine that kept the exact cost-to-go and
reset it after each refresh, phase by phase, and compare it with plain-Python move costs.
Run them with that checkout first on the path (their docstrings say how); against the current
engine they stop with one line.
"""
import os
import sys

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


def is_former_engine(script: str) -> bool:
    """True if the BandEngine on the path is the former one; otherwise says so on stderr."""
    from taichi_shear.model.engine.band_engine import BandEngine

    if "invalidate" in BandEngine.PHASES:
        return True
    print(f"{script}: measures the former engine; run it with PYTHONPATH set to a checkout "
          "of c9a9ed6 (see its docstring)", file=sys.stderr)
    return False


def warmed_engine(R_over_d: int, bands: int, warm_up: int, seed: int):
    """(lattice, engine): one replica of the Case default (H/R 0.7, lam 1, f64, no maps)
    with room for warm_up + bands + 1 bands, `warm_up` of them run."""
    from taichi_shear.model.case import Case
    from taichi_shear.model.engine.band_engine import BandEngine
    from taichi_shear.model.lattice import Lattice
    from taichi_shear.model.engine.runtime import init_taichi
    from taichi_shear.model.strengths import Strengths

    init_taichi("cpu", 1)
    d = Case(H_over_R=0.7, lam=1.0)
    lattice = Lattice(0.7, R_over_d, d.stencil, 1.0, move_cost=d.move_cost)
    engine = BandEngine(lattice, Strengths(d.distribution, d.width), 1, warm_up + bands + 1,
                        0, d.radius, seed, "f64", want_occurrence=False, want_omega=False)
    engine.advance(warm_up)
    return lattice, engine


def move_cost(lattice):
    """cost(c, i, j, m): move m from node (i, j) under node weights c, as the kernels sum it
    (every grain the move pays for, times its weight)."""
    cells = lattice.cells

    def cost(c, i, j, m):
        return sum(w * c[i + di, j + dj] for di, dj, w in cells[m])

    return cost


def inside(lattice):
    """inside(i, j): whether a node is on the lattice."""
    n_r, n_h = lattice.n_r, lattice.n_h
    return lambda i, j: 0 <= i < n_r and 0 <= j < n_h
