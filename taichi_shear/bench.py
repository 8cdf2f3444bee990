"""`taichi-shear bench engine`: bands per second of the Taichi engine against scipy.

Both sides do the same steps on the same lattice (R/d = 100, H/R = 0.7, lam = 1, 16-neighbour
stencil, xi = 0, uniform strengths): find the minimal band, redraw the strengths on it,
repeat. scipy gets a prebuilt CSR graph and only rewrites its edge weights per step. Both are
measured in one process, on this machine, after warm-up (Taichi's compile is excluded).
"""
from __future__ import annotations

import os
import time

import numpy as np

__all__ = ["bench_engine"]

SETTINGS = dict(H_over_R=0.7, R_over_d=100, stencil=16, lam=1.0, xi=0.0, width=0.5)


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


def bench_engine(seconds: float = 5.0, replicas: int | None = None, threads: int | None = None):
    """Measure both engines; returns a dict with bands_per_s, scipy_bands_per_s and ratio."""
    from .lattice import Lattice
    from .runtime import init_taichi

    init_taichi("cpu", threads)
    threads = threads or os.cpu_count()
    replicas = replicas or 4 * threads
    s = SETTINGS
    lattice = Lattice(s["H_over_R"], s["R_over_d"], s["stencil"], s["lam"])
    scipy_rate = _scipy_bands_per_s(lattice, s["width"], s["xi"], seconds)
    rate = _taichi_bands_per_s(lattice, s["width"], s["xi"], replicas, seconds, maps=False)
    rate_maps = _taichi_bands_per_s(lattice, s["width"], s["xi"], replicas, seconds, maps=True)
    # The same lattice with the default P(mu_eff) of a Case (uniform 0.1, xi = 1), both sides.
    from .case import Case

    default = Case(H_over_R=s["H_over_R"], lam=s["lam"])
    d_scipy = _scipy_bands_per_s(lattice, default.width, default.radius, seconds)
    d_rate = _taichi_bands_per_s(lattice, default.width, default.radius, replicas, seconds,
                                 maps=False)
    return {
        "bands_per_s": rate,
        "scipy_bands_per_s": scipy_rate,
        "ratio": rate / scipy_rate,
        "bands_per_s_with_maps": rate_maps,
        "ratio_with_maps": rate_maps / scipy_rate,
        "default_strengths": {"width": default.width, "xi": default.radius,
                              "bands_per_s": d_rate, "scipy_bands_per_s": d_scipy,
                              "ratio": d_rate / d_scipy},
        "replicas": replicas,
        "threads": threads,
        "lattice": {"R_over_d": s["R_over_d"], "H_over_R": s["H_over_R"], "lam": s["lam"],
                    "stencil": s["stencil"], "n_r": lattice.n_r, "n_h": lattice.n_h},
    }
