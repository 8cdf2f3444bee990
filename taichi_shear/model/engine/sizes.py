"""What a BandEngine allocates, known before allocating it and without taichi: `array_specs`
(the one table of the engine's arrays, read by the allocation and the estimate alike) and
`memory_estimate` (what `validate` and a run's preflight check against the memory and the
32-bit index range)."""
import math

from ..lattice import Lattice
from .layout import Layout

__all__ = ["array_specs", "memory_estimate"]

_BYTES = {"f32": 4, "f64": 8, "i32": 4, "i8": 1, "i64": 8}


def array_specs(lattice: Lattice, n_replicas: int, n_bands: int, precision: str = "f64",
                want_occurrence: bool = True, want_omega: bool = True) -> dict:
    """Every array a BandEngine allocates: {name: (dtype, shape)}.

    The one table both the allocation and the memory estimate read, so they cannot drift
    apart. Accumulators a case did not ask for get a 1-element stand-in, never filled.
    The arrays the inner loops read per node are flat and padded (layout.py: "padded").
    """
    B, n_r, n_h = n_replicas, lattice.n_r, lattice.n_h
    n = n_r * n_h
    fp = precision
    grid = (B, n_r, n_h)
    padded = (B * Layout(lattice).size,)
    n_rec = max(n_bands, 1)
    return {
        "mu": (fp, grid), "c": (fp, padded),
        "h": (fp, padded),                    # the lower bound of the cost-to-go
        # the search: cost from the split (which also says open or expanded, search.py) and
        # the move into each node
        "g": (fp, padded), "pred": ("i8", padded),
        "counted": ("i8", grid if want_occurrence else (1, 1, 1)),   # kernels.py
        "hkey": (fp, padded), "hnode": ("i32", padded), "hpos": ("i32", padded),
        "hsize": ("i32", (B,)),
        "expanded": ("i32", padded),          # the nodes the search expanded
        "g_expanded": (fp, padded),           # and their g (the update's C* - g)
        "n_expanded": ("i32", (B,)),          # how many, between two steps of a band
        # the grains whose weight the refresh lowered, for the repair, and how many
        "decreased": ("i32", padded), "n_decreased": ("i32", (B,)),
        "chain": ("i32", padded),             # the band's move ends, target first
        "nmoves": ("i32", (B,)), "goal": ("i32", (B,)),
        "bcost": (fp, (B,)),                  # the band's cost
        "ub": (fp, (B,)),                     # the next search's limit (search.py)
        # a band has at most n - 1 moves (a minimal path visits no node twice), each adding
        # at most max_cells - 1 grains
        "path": ("i32", (B, (n - 1) * (lattice.max_cells - 1) + 1, 2)), "path_len": ("i32", (B,)),
        "steps_done": ("i32", (B,)), "err": ("i32", (B,)),
        # work done per replica: [nodes expanded by the searches, nodes lowered by repairs]
        "work": ("i64", (B, 2)),
        "occurrence": ("i32", grid if want_occurrence else (1, 1, 1)),
        "omega": ("i32", grid if want_omega else (1, 1, 1)),
        "scratch": ("i8", grid if want_omega else (1, 1, 1)),
        "rec_kind": ("i8", (B, n_rec)), "rec_end": ("i32", (B, n_rec, 2)),
        "rec_cost": (fp, (B, n_rec)),
        # the linear cell's leftmost and rightmost column of each band (its side-edge check)
        "rec_span": ("i32", (B, n_rec, 2) if lattice.geometry == "linear" else (1, 1, 2)),
    }


def memory_estimate(lattice: Lattice, n_replicas: int, n_bands: int, precision: str = "f64",
                    want_occurrence: bool = True, want_omega: bool = True) -> dict:
    """What a case would allocate, before allocating it.

    Returns:
        {"bytes": total bytes of the engine's arrays, "max_elements": the largest array's
        element count (Taichi and the kernels index with 32-bit integers: it must stay below
        2**31), "largest": that array's name}.
    """
    specs = array_specs(lattice, n_replicas, n_bands, precision, want_occurrence, want_omega)
    sizes = {name: math.prod(shp) for name, (_, shp) in specs.items()}
    largest = max(sizes, key=sizes.get)
    return {"bytes": sum(_BYTES[specs[k][0]] * v for k, v in sizes.items()),
            "max_elements": sizes[largest], "largest": largest}
