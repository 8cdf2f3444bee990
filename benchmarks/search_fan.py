"""How far from its band a search looks, against the grain size: where the engine's exponent
comes from, measured.

The engine's work per band (nodes the A* search expands, nodes the repair lowers) grows as
N^0.78 from R/d = 100 to 400 (benchmarks/engine.md), while the band itself has
~R/d grains (N^0.5). This script measures the search's part band by band: the nodes it
expanded, their distance (in grains) to the band it found, and how that distance grows with
R/d. If the search only looked near the band, the expanded nodes per band grain and their
distance to the band would stay put as R/d grows; if they spread with the band's length, the
work per band grows faster than the band.

One replica set (2 replicas, replica 0 measured), Case default (32 neighbours, grain costs,
lognormal CV 0.25, xi 1.3), H/R 0.7, lam 1, f64, for each of seeds 1 and 2 (`--seeds`):
`burn_in` bands, then `bands` more run one step at a time (`BandEngine.advance_phase`, the
same code as `advance`), reading the expanded list after each search, the band after its
trace and the repair's count of lowered nodes (the engine's work counter) after it. The
nodes the repair lowers are not listed by the engine, so only their number is measured.

    python benchmarks/search_fan.py                  # R/d 50 100 200 400, 200 bands, seeds 1 2
    python benchmarks/search_fan.py --sizes 100 400 --bands 30 --seeds 3 --json out.json

Prints a row per seed and R/d and writes benchmarks/search_fan.json (with the command and commit).
"""
from __future__ import annotations

import sys

import numpy as np

from band_sweep import study_engine, sweep


def measure(R_over_d: int, bands: int, burn_in: int, seed: int = 1) -> dict:
    from scipy.spatial import cKDTree

    lat, eng = study_engine(R_over_d, bands, burn_in, seed)
    eng.advance(burn_in)
    per_band = []
    previous = eng.last_band(0)
    for _ in range(bands):
        lowered_before = int(eng.work.to_numpy()[0, 1])
        eng.advance_phase("search")
        n_exp = int(eng.n_expanded.to_numpy()[0])
        nodes = eng.layout.ij(eng.expanded.to_numpy()[:n_exp])   # replica 0: offset 0
        eng.advance_phase("trace")
        band = eng.last_band(0)                           # every grain of the new band
        for phase in ("record", "update", "refresh", "repair"):
            eng.advance_phase(phase)
        lowered = int(eng.work.to_numpy()[0, 1]) - lowered_before     # by this band's repair
        dist, _ = cKDTree(band).query(nodes)
        # the search starts from the previous band's h: its distance to either band
        both, _ = cKDTree(np.concatenate([band, previous])).query(nodes)
        per_band.append((n_exp, len(band), np.percentile(dist, 50), np.percentile(dist, 90),
                         dist.max(), lowered, np.percentile(both, 90)))
        previous = band
    a = np.array(per_band, dtype=float)
    return {"R_over_d": R_over_d, "n_nodes": lat.n_nodes, "bands": bands, "burn_in": burn_in,
            "expanded": float(a[:, 0].mean()), "lowered": float(a[:, 5].mean()),
            "band_grains": float(a[:, 1].mean()),
            "expanded_per_band_grain": float((a[:, 0] / a[:, 1]).mean()),
            # distance of an expanded node to the nearest grain of the band found, in grains:
            # per band the median, the 90th percentile and the farthest, averaged over bands
            "distance_median": float(a[:, 2].mean()), "distance_p90": float(a[:, 3].mean()),
            "distance_max": float(a[:, 4].mean()),
            # the same percentile over bands' median instead of mean (a few bands that jump
            # to another route weigh less), and the distance to the nearer of the new band and
            # the one before it
            "distance_p90_median_band": float(np.median(a[:, 3])),
            "distance_p90_either_band": float(a[:, 6].mean())}


KEYS = ("expanded", "lowered", "expanded_per_band_grain", "distance_median", "distance_p90",
        "distance_max", "distance_p90_median_band", "distance_p90_either_band")


def describe(r) -> str:
    return (f"expanded {r['expanded']:5.0f}, lowered {r['lowered']:5.0f}, band "
            f"{r['band_grains']:4.0f} grains, {r['expanded_per_band_grain']:4.2f} expanded per "
            f"grain; distance to the band: median {r['distance_median']:4.2f}, p90 "
            f"{r['distance_p90']:5.2f} (median band {r['distance_p90_median_band']:5.2f}, to "
            f"either band {r['distance_p90_either_band']:5.2f}), max {r['distance_max']:5.2f} "
            f"grains")


if __name__ == "__main__":
    sys.exit(sweep(sys.argv[1:], script=__file__, description=__doc__.split("\n")[0],
                   measure=measure, describe=describe, keys=KEYS, bands=200))
