"""The fluctuating band in Taichi: many replicas' bands of least dissipation, in parallel.

band_engine (BandEngine: the replicas' lattices, strengths and maps; memory_estimate), kernels
(relax, trace, record, refresh, composed from): heap (the search's queue), stencil (the moves),
search (the A* search of a band over kept lower bounds), repair (the lower bound kept
consistent after a refresh); layout (the flat padded lattice the kernels index), runtime
(ti.init, the arch), sizes (what a case allocates: no taichi, for the preflight). Importing
this package does not import taichi: the names of band_engine are loaded on first use, so a
command that never runs a band never pays for the import.
"""
__all__ = ["BandEngine", "array_specs", "memory_estimate", "refresh_offsets"]


def __getattr__(name):
    if name in ("array_specs", "memory_estimate"):     # sizes: no taichi
        from . import sizes

        return getattr(sizes, name)
    if name in __all__:
        from . import band_engine

        return getattr(band_engine, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
