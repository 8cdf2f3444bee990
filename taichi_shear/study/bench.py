"""`taichi-shear bench engine`: bands per second of the Taichi engine against scipy.

Both sides do the same steps on the same lattice (R/d = 100, H/R = 0.7, lam = 1) with the same
move costs: find the minimal band, redraw the strengths within xi of it, repeat. scipy gets a
prebuilt CSR graph and only rewrites its edge weights per step (one sparse product). Both are
measured in one process, on this machine, after warm-up (Taichi's compile is excluded), taking
turns in SLICES slices each (scipy, engine, scipy, ...; both loops resume where they stopped),
so that a drift of the machine's speed during a measurement falls on both sides; the ratio of
each slice is reported with the whole, and their spread is the measurement's error bar.

The headline is what a Case runs by default (32 neighbours, chain-of-grains move costs,
the default P(mu_eff): lognormal, CV 0.25, refreshed within xi = 1.3); `others` repeats the
measurement for the older benchmark setting (16 neighbours, xi = 0, half-width 0.5) with both
move-cost conventions, so the price of the grain costs is on record too.
"""
from __future__ import annotations

import os
import time

import numpy as np

__all__ = ["bench_engine", "bench_breakdown"]

LATTICE = dict(H_over_R=0.7, R_over_d=100, lam=1.0)
#: The resolutions of the scaling table (the Case default otherwise): scipy is measured at each.
SIZES = (50, 100, 200, 400)
#: (name, stencil, move_cost, half-width, xi) of the other settings measured.
OTHERS = (
    ("16 neighbours, xi 0, width 0.5, grains", 16, "grains", 0.5, 0.0),
    ("16 neighbours, xi 0, width 0.5, endpoints", 16, "endpoints", 0.5, 0.0),
)


class _ScipyBands:
    """The scipy baseline's band loop, resumable: `run(seconds)` does bands until `seconds`
    have passed (and at least `min_bands`) and returns (bands, seconds)."""

    def __init__(self, lattice, strengths, xi, seed=0):
        from ..model.engine.band_engine import refresh_offsets
        from ..model.reference import ReferenceGraph

        self.lattice = lattice
        self.ref = ReferenceGraph(lattice)
        self.rng = np.random.default_rng(seed)
        # mu = Q(u) by linear interpolation of the quantile table: the engine's own P(mu_eff)
        self.qtab = strengths.quantile_table()
        self.u_grid = np.linspace(0.0, 1.0, len(self.qtab))
        self.mu = self._draw(lattice.n_r * lattice.n_h).reshape(lattice.n_r, lattice.n_h)
        self.offsets = np.array(refresh_offsets(xi))

    def _draw(self, n):
        return np.interp(self.rng.random(n), self.u_grid, self.qtab)

    def run(self, seconds, min_bands=5):
        lat, mu = self.lattice, self.mu
        n, t0 = 0, time.perf_counter()
        while True:
            self.ref.set_node_weight(lat.node_weight(mu))
            _, nodes = self.ref.band()
            # the same refresh as the engine: every node within xi of the band, once
            near = (nodes[:, None, :] + self.offsets[None, :, :]).reshape(-1, 2)
            keep = ((near[:, 0] >= 0) & (near[:, 0] < lat.n_r) & (near[:, 1] >= 0)
                    & (near[:, 1] < lat.n_h))
            near = np.unique(near[keep], axis=0)
            mu[near[:, 0], near[:, 1]] = self._draw(len(near))
            n += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds and n >= min_bands:
                return n, elapsed


class _EngineBands:
    """The Taichi engine's bands, resumable like _ScipyBands: one engine, warmed up and sized
    from a probe's rate so that `total_seconds` of bands fit (Taichi's compile excluded)."""

    def __init__(self, lattice, strengths, xi, replicas, total_seconds, maps):
        from ..model.engine.band_engine import BandEngine

        def engine(n_bands):
            return BandEngine(lattice, strengths, replicas, n_bands, 0, xi, 1,
                              "f64", want_occurrence=maps, want_omega=maps)

        probe = engine(50)
        probe.advance(10)                      # compile + warm-up
        t0 = time.perf_counter()
        probe.advance(40)
        self.rate = replicas * 40 / (time.perf_counter() - t0)      # bands/s, a first guess
        self.replicas = replicas
        # room for twice the guess: a slice that runs short of bands would time less
        self.eng = engine(max(50, int(2 * self.rate * total_seconds / replicas)))

    def run(self, seconds):
        steps = max(5, int(self.rate * seconds / self.replicas))
        t0 = time.perf_counter()
        done = self.eng.advance(steps)
        elapsed = time.perf_counter() - t0
        if done:
            self.rate = self.replicas * done / elapsed
        return self.replicas * done, elapsed


def _taichi_bands_per_s(lattice, strengths, xi, replicas, seconds, maps):
    eng = _EngineBands(lattice, strengths, xi, replicas, seconds, maps)
    n, t = eng.run(seconds)
    return n / t


#: Slices of a measurement: scipy and the engine take turns, so that a change of the
#: machine's speed during it (this VM's moves by up to 25 % between runs) falls on both.
SLICES = 3


def _pair(lattice, strengths, xi, replicas, seconds, slices=SLICES):
    """(engine bands/s, scipy bands/s, ratio of each slice): `seconds` of each side in all,
    in `slices` alternating slices (scipy first); each rate is its bands over its time."""
    scipy = _ScipyBands(lattice, strengths, xi)
    eng = _EngineBands(lattice, strengths, xi, replicas, seconds, maps=False)
    totals = np.zeros(4)              # scipy bands, scipy seconds, engine bands, engine seconds
    ratios = []
    for _ in range(slices):
        n_s, t_s = scipy.run(seconds / slices)
        n_e, t_e = eng.run(seconds / slices)
        if n_e == 0:                  # never expected: the engine is sized for twice the guess
            break
        totals += (n_s, t_s, n_e, t_e)
        ratios.append((n_e / t_e) / (n_s / t_s))
    return totals[2] / totals[3], totals[0] / totals[1], ratios


def _exponent(x0, y0, x1, y1):
    """Slope of log y against log x between two points."""
    return float(np.log(y1 / y0) / np.log(x1 / x0))


def _scaling(d, replicas, seconds, sizes, at_100):
    """The Case default at each R/d of `sizes`, both engines measured at each (scipy's rate
    is its own, in this run, at that size), and how time per band (1 / bands_per_s) grows
    with the lattice's node count N: the exponent from R/d 100 to 400, and a least-squares
    slope over every size."""
    from ..model.lattice import Lattice

    rows = []
    for R in sizes:
        lat = Lattice(LATTICE["H_over_R"], R, d.stencil, LATTICE["lam"], move_cost=d.move_cost)
        if R == LATTICE["R_over_d"] and at_100 is not None:
            rate, scipy_rate, ratios = at_100          # the headline pair, not measured twice
        else:
            rate, scipy_rate, ratios = _pair(lat, d.strengths(), d.radius, replicas, seconds)
        rows.append({"R_over_d": R, "n_nodes": lat.n_nodes, "bands_per_s": rate,
                     "scipy_bands_per_s": scipy_rate, "ratio": rate / scipy_rate,
                     "slice_ratios": ratios})
    out = {"sizes": rows}
    by = {r["R_over_d"]: r for r in rows}
    if 100 in by and 400 in by:
        a, b = by[100], by[400]
        # time per band ~ N^exponent, from R/d 100 to 400 (N = lattice nodes)
        out["exponent_100_400"] = _exponent(a["n_nodes"], 1 / a["bands_per_s"],
                                            b["n_nodes"], 1 / b["bands_per_s"])
        out["scipy_exponent_100_400"] = _exponent(a["n_nodes"], 1 / a["scipy_bands_per_s"],
                                                  b["n_nodes"], 1 / b["scipy_bands_per_s"])
    if len(rows) >= 2:
        logn = np.log([r["n_nodes"] for r in rows])
        out["exponent_fit"] = float(np.polyfit(logn, -np.log([r["bands_per_s"] for r in rows]),
                                               1)[0])
    return out


def bench_engine(seconds: float = 5.0, replicas: int | None = None, threads: int | None = None,
                 sizes=SIZES):
    """Measure both engines; returns a dict with bands_per_s, scipy_bands_per_s and ratio
    (the Case defaults), the same with maps, `others` (older settings), and `scaling`: the
    Case default at each R/d of `sizes` (scipy measured at each, in this run) with the
    exponent of time per band against lattice nodes N from R/d 100 to 400."""
    from ..model.case import Case
    from ..model.lattice import Lattice
    from ..model.engine.runtime import init_taichi
    from ..model.strengths import Strengths

    init_taichi("cpu", threads)
    threads = threads or os.cpu_count()
    replicas = replicas or 4 * threads
    d = Case(H_over_R=LATTICE["H_over_R"], lam=LATTICE["lam"])
    lattice = Lattice(LATTICE["H_over_R"], LATTICE["R_over_d"], d.stencil, LATTICE["lam"],
                      move_cost=d.move_cost)
    rate, scipy_rate, ratios = _pair(lattice, d.strengths(), d.radius, replicas, seconds)
    rate_maps = _taichi_bands_per_s(lattice, d.strengths(), d.radius, replicas, seconds,
                                    maps=True)
    others = []
    for name, stencil, move_cost, width, xi in OTHERS:
        lat = Lattice(LATTICE["H_over_R"], LATTICE["R_over_d"], stencil, LATTICE["lam"],
                      move_cost=move_cost)
        r, sr, rs = _pair(lat, Strengths("uniform", width), xi, replicas, seconds)
        others.append({"name": name, "stencil": stencil, "move_cost": move_cost,
                       "width": width, "xi": xi, "bands_per_s": r, "scipy_bands_per_s": sr,
                       "ratio": r / sr, "slice_ratios": rs})
    scaling = _scaling(d, replicas, seconds, sizes, (rate, scipy_rate, ratios))
    return {
        "scaling": scaling,
        "bands_per_s": rate,
        "scipy_bands_per_s": scipy_rate,
        "ratio": rate / scipy_rate,
        # the ratio in each of the measurement's slices: its spread is the error bar
        "slice_ratios": ratios,
        "slices": SLICES,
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


def bench_breakdown(R_over_d: int = 100, replicas: int | None = None, threads: int | None = None,
                    bands: int = 60, warm_up: int = 20, maps: bool = False, seed: int = 1):
    """Where a band's time goes: every step of the band timed on its own, measured.

    The engine runs `warm_up` bands, then `bands` more one step at a time
    (`BandEngine.advance_phase`: the same kernel code as `advance`, one step per launch);
    each launch is timed, minus the launch cost of an empty step (measured here as often).
    A second engine with the same seed then runs the same bands fused (`advance`), for the
    total the steps should add up to. Case defaults otherwise (H/R 0.7, lam 1).

    Returns:
        dict with "phases" {step: seconds per band}, "phase_sum" (their sum), "fused" (seconds
        per band of `advance`), "launch" (the subtracted launch cost per step), per band and
        per replica: "nodes_settled", "nodes_lowered", "ns_per_settled" (search time per expanded
        node, per thread), and the settings. Seconds per band are wall time per band of all
        replicas divided by replicas / threads: one replica's band on one thread.
    """
    from ..model.case import Case
    from ..model.engine.band_engine import BandEngine
    from ..model.lattice import Lattice
    from ..model.engine.runtime import init_taichi
    from ..model.strengths import Strengths

    init_taichi("cpu", threads)
    threads = threads or os.cpu_count()
    replicas = replicas or 4 * threads
    d = Case(H_over_R=LATTICE["H_over_R"], lam=LATTICE["lam"])
    lat = Lattice(LATTICE["H_over_R"], R_over_d, d.stencil, LATTICE["lam"], move_cost=d.move_cost)

    def engine():
        return BandEngine(lat, Strengths(d.distribution, d.width), replicas, warm_up + bands, 0,
                          d.radius, seed, "f64", want_occurrence=maps, want_omega=maps)

    eng = engine()
    eng.advance(warm_up)
    w0 = eng.work.to_numpy().sum(axis=0)
    spent = dict.fromkeys(eng.PHASES, 0.0)
    launch = 0.0
    for _ in range(bands):
        for phase in eng.PHASES:
            t0 = time.perf_counter()
            eng.advance_phase(phase)
            spent[phase] += time.perf_counter() - t0
            t0 = time.perf_counter()
            eng._run(1, len(eng.PHASES))          # an empty step: the launch alone
            launch += time.perf_counter() - t0
    w1 = eng.work.to_numpy().sum(axis=0)
    launch /= bands * len(eng.PHASES)
    fused = engine()
    fused.advance(warm_up)
    t0 = time.perf_counter()
    fused.advance(bands)
    t_fused = time.perf_counter() - t0
    same = bool(np.array_equal(fused.h.to_numpy(), eng.h.to_numpy())
                and np.array_equal(fused.rec_end.to_numpy(), eng.rec_end.to_numpy()))
    per_band = threads / (replicas * bands)          # wall seconds -> seconds per band-thread
    phases = {p: max(spent[p] / bands - launch, 0.0) * threads / replicas for p in eng.PHASES}
    settled = (w1[0] - w0[0]) / (replicas * bands)
    lowered = (w1[1] - w0[1]) / (replicas * bands)
    return {
        "phases": phases,
        "phase_sum": sum(phases.values()),
        "fused": t_fused * per_band,
        "launch": launch,
        "same_as_fused": same,
        "nodes_settled": float(settled),
        "nodes_lowered": float(lowered),
        "ns_per_settled": 1e9 * phases["search"] / settled if settled else None,
        "R_over_d": R_over_d, "n_nodes": lat.n_nodes, "replicas": replicas, "threads": threads,
        "bands": bands, "warm_up": warm_up, "maps": maps,
        "lattice": {"H_over_R": LATTICE["H_over_R"], "lam": LATTICE["lam"], "stencil": d.stencil,
                    "move_cost": d.move_cost},
    }


def format_breakdown(out: dict) -> str:
    """The breakdown as a few printable lines."""
    lines = [f"R/d {out['R_over_d']} ({out['n_nodes']} nodes), {out['replicas']} replicas on "
             f"{out['threads']} threads, {out['bands']} bands; per band of one replica:"]
    total = out["phase_sum"]
    for p, t in out["phases"].items():
        # a step cheaper than the launch it is timed in reads 0 once the launch is subtracted;
        # all of them can on a loaded machine, and then there is no share to give
        share = f"{100 * t / total:5.1f} %" if total > 0 else "    - %"
        lines.append(f"  {p:<10} {1e6 * t:9.1f} us  {share}")
    lines.append(f"  {'sum':<10} {1e6 * out['phase_sum']:9.1f} us   (fused advance: "
                 f"{1e6 * out['fused']:.1f} us; launch {1e6 * out['launch']:.1f} us/step subtracted)")
    lines.append(f"  expanded {out['nodes_settled']:.0f}, lowered {out['nodes_lowered']:.0f} nodes "
                 f"per band; search {out['ns_per_settled']:.0f} ns per expanded node")
    return "\n".join(lines)
