"""`taichi-shear bench engine`: bands per second of the Taichi engine against scipy.

Both sides do the same steps on the same lattice (R/d = 100, H/R = 0.7, lam = 1) with the same
move costs: find the minimal band, redraw the strengths within xi of it, repeat. scipy gets a
prebuilt CSR graph and only rewrites its edge weights per step (one sparse product). Both are
measured in one process, on this machine, after warm-up (Taichi's compile is excluded).

The headline is what a Case runs by default (32 neighbours, chain-of-grains move costs,
uniform strengths of half-width 0.1 refreshed within xi = 1); `others` repeats the
measurement for the older benchmark setting (16 neighbours, xi = 0, half-width 0.5) with both
move-cost conventions, so the price of the grain costs is on record too.
"""
from __future__ import annotations

import os
import time

import numpy as np

__all__ = ["bench_engine"]

LATTICE = dict(H_over_R=0.7, R_over_d=100, lam=1.0)
#: (name, stencil, move_cost, half-width, xi) of the other settings measured.
OTHERS = (
    ("16 neighbours, xi 0, width 0.5, grains", 16, "grains", 0.5, 0.0),
    ("16 neighbours, xi 0, width 0.5, endpoints", 16, "endpoints", 0.5, 0.0),
)


def _scipy_bands_per_s(lattice, width, xi, seconds, seed=0):
    from .engine import refresh_offsets
    from .reference import ReferenceGraph

    ref = ReferenceGraph(lattice)
    rng = np.random.default_rng(seed)
    mu = rng.uniform(1 - width, 1 + width, (lattice.n_r, lattice.n_h))
    offsets = np.array(refresh_offsets(xi))
    n, t0 = 0, time.perf_counter()
    while True:
        ref.set_node_weight(lattice.node_weight(mu))
        _, nodes = ref.band()
        # the same refresh as the engine: every node within xi of the band, once
        near = (nodes[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
        keep = (near[:, 0] >= 0) & (near[:, 0] < lattice.n_r) & (near[:, 1] >= 0) & (near[:, 1] < lattice.n_h)
        near = np.unique(near[keep], axis=0)
        mu[near[:, 0], near[:, 1]] = rng.uniform(1 - width, 1 + width, len(near))
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds and n >= 20:
            return n / elapsed


def _taichi_bands_per_s(lattice, width, xi, replicas, seconds, maps):
    from .engine import BandEngine
    from .strengths import Strengths

    def engine(n_bands):
        return BandEngine(lattice, Strengths("uniform", width), replicas, n_bands, 0, xi, 1,
                          "f64", want_occurrence=maps, want_omega=maps)

    probe = engine(50)
    probe.advance(10)                      # compile + warm-up
    t0 = time.perf_counter()
    probe.advance(40)
    rate = replicas * 40 / (time.perf_counter() - t0)
    n_bands = max(50, int(rate * seconds / replicas))
    eng = engine(n_bands)
    t0 = time.perf_counter()
    eng.advance(n_bands)
    return replicas * n_bands / (time.perf_counter() - t0)


def _pair(lattice, width, xi, replicas, seconds, maps=False):
    scipy_rate = _scipy_bands_per_s(lattice, width, xi, seconds)
    rate = _taichi_bands_per_s(lattice, width, xi, replicas, seconds, maps=maps)
    return rate, scipy_rate


def bench_engine(seconds: float = 5.0, replicas: int | None = None, threads: int | None = None):
    """Measure both engines; returns a dict with bands_per_s, scipy_bands_per_s and ratio
    (the Case defaults), the same with maps, and `others` (older settings)."""
    from .case import Case
    from .lattice import Lattice
    from .runtime import init_taichi

    init_taichi("cpu", threads)
    threads = threads or os.cpu_count()
    replicas = replicas or 4 * threads
    d = Case(H_over_R=LATTICE["H_over_R"], lam=LATTICE["lam"])
    lattice = Lattice(LATTICE["H_over_R"], LATTICE["R_over_d"], d.stencil, LATTICE["lam"],
                      move_cost=d.move_cost)
    rate, scipy_rate = _pair(lattice, d.width, d.radius, replicas, seconds)
    rate_maps = _taichi_bands_per_s(lattice, d.width, d.radius, replicas, seconds, maps=True)
    others = []
    for name, stencil, move_cost, width, xi in OTHERS:
        lat = Lattice(LATTICE["H_over_R"], LATTICE["R_over_d"], stencil, LATTICE["lam"],
                      move_cost=move_cost)
        r, sr = _pair(lat, width, xi, replicas, seconds)
        others.append({"name": name, "stencil": stencil, "move_cost": move_cost,
                       "width": width, "xi": xi, "bands_per_s": r, "scipy_bands_per_s": sr,
                       "ratio": r / sr})
    return {
        "bands_per_s": rate,
        "scipy_bands_per_s": scipy_rate,
        "ratio": rate / scipy_rate,
        "bands_per_s_with_maps": rate_maps,
        "ratio_with_maps": rate_maps / scipy_rate,
        "strengths": {"distribution": d.distribution, "width": d.width, "xi": d.radius},
        "others": others,
        "replicas": replicas,
        "threads": threads,
        "lattice": {"R_over_d": LATTICE["R_over_d"], "H_over_R": LATTICE["H_over_R"],
                    "lam": LATTICE["lam"], "stencil": d.stencil, "move_cost": d.move_cost,
                    "n_r": lattice.n_r, "n_h": lattice.n_h},
    }
