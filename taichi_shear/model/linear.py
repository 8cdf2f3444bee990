"""The linear split-bottom cell: a trough whose bottom is split along a straight line, the
half x < 0 sliding, the half x > 0 at rest.

Along the split everything is translation invariant, so a band is a curve in the (x, h) plane
and its dissipation is E = int p(h) mu ds: the disk's functional without the r^2 weight (no
curvature). The lattice is the disk's with three changes (`Lattice(geometry="linear")`):
columns x = (i - i_split) d with weight 1, the split node (i_split, 0) in the middle, and as
many columns on each side of it (`margin`). The kernels are the disk's: a band ends on the top
row or on column 0, which here is the left side edge; a band that reaches a side edge (column 0,
recorded as kind "closed", or the last column) ran into the lattice's boundary, which a valid
run never does: each band's leftmost and rightmost column is recorded (`records_span`), the
bands that touched a side edge are counted (`side_edge_bands`) and reported in the summary.

Units: the code's lengths are in units of a reference length R, as in the disk, but here R is
not a radius: it is the length that fixes the reference pressure P0 = rho g_earth (0.1 R), hence
lam and the lid's overburden h0 = 0.1 R / lam, and R_over_d is the grains per R. H_over_R and
R_over_d keep the disk's meaning for grids and the schema; H/d = H_over_R * R_over_d is the
layer's height in grains. At lam = 0 (uniform p) and lam = inf (p = H - h) R drops out
altogether: the band depends on H/d alone.

Observables: omega/Omega is the fraction of bands with the grain on the moving side (x < 0,
left of the band: the disk's "rotating side" parity, unchanged); at each height the shear rate
s = -d omega/dx, the zone's centre X_h (the mean of s) and width W_h (its standard deviation
about X_h); at the top X_H and W_H. For bands that cross a row once, s is the distribution of
the band's position there, so X_h and W_h are the mean and spread of where the instantaneous
bands are. The centre is the mean, not the disk's peak: the zone is symmetric about the split
in law, and a mean is a smooth function of the tallies, so its jackknife error holds, while
the peak of a broad, flat-topped s jumps between noisy maxima and its jackknife error does
not (measured: at H/d = 80 the peak put X_H/d at 1.04 +- 0.21 at lam = inf and
1.56 +- 0.28 at lam = 0, 5 stderr off 0).
`peak_center_width` keeps the disk's definition for comparison. There is no axis: no
Omega_H(0), no h_axis.
"""
from __future__ import annotations

import math

import numpy as np

from .lattice import HALF_WIDTH_MIN, HALF_WIDTH_PER_ROW, default_half_width
from .observables import MIN_CROSSING, Estimate, band_center_width, zone_center_width
from .physics import format_lam, pressure

__all__ = ["default_half_width", "center_width", "peak_center_width", "side_edge_bands", "farthest_excursion",
           "narrow_line", "narrow_summary", "summary_entry", "HALF_WIDTH_MIN",
           "HALF_WIDTH_PER_ROW"]

def _mean_and_width(s, x):
    """(mean, standard deviation) over x of a row's shear-rate sample s, or None where fewer
    than MIN_CROSSING of the bands cross the row. Negative samples (a band crossing the row
    more than once) get no weight, as in the disk's width."""
    w = np.clip(s, 0.0, None)
    if w.sum() < MIN_CROSSING:
        return None
    mean = float(np.sum(w * x) / w.sum())
    return mean, math.sqrt(float(np.sum(w * (x - mean) ** 2) / w.sum()))


def center_width(omega_halves: np.ndarray, n_bands: int, lattice, j: int):
    """X_h/R and W_h/R at row j: the mean and the standard deviation of the shear rate, each
    an Estimate with its jackknife stderr over replicas (observables.zone_center_width; None
    where fewer than 1 % of the bands cross the row)."""
    # shear-rate samples sit between columns, at x = (i + 1/2 - i_split) d
    x = (np.arange(lattice.n_r - 1) + 0.5 - lattice.i_split) / lattice.R_over_d
    return zone_center_width(omega_halves, n_bands, j, lambda s: _mean_and_width(s, x))


def peak_center_width(omega_halves: np.ndarray, n_bands: int, lattice, j: int):
    """The disk's definition at row j, for comparison: the shear rate's peak (shifted to the
    split) and the standard deviation about it (Estimates, or None)."""
    centre, width = band_center_width(omega_halves, n_bands, lattice.R_over_d, j)
    if centre is not None:
        centre = Estimate(centre.value - lattice.i_split / lattice.R_over_d, centre.stderr)
    return centre, width


def side_edge_bands(records_span: np.ndarray, n_columns: int) -> int:
    """How many recorded bands touched a side edge (column 0 or the last column)."""
    return int(np.count_nonzero((records_span[..., 0] <= 0)
                                | (records_span[..., 1] >= n_columns - 1)))


def farthest_excursion(records_span: np.ndarray, i_split: int) -> int:
    """The farthest any recorded band strayed from the split, in columns (grains)."""
    if records_span.size == 0:
        return 0
    return int(max(i_split - records_span[..., 0].min(), records_span[..., 1].max() - i_split))


def narrow_line(H_over_R: float, lam: float, n: int = 65) -> dict:
    """The continuum narrow band of the linear cell: the vertical line x = 0 above the split.

    Why it is exact for any p(h) >= 0: every path from (0, 0) to the top climbs H, and
    ds >= |dh| with equality only where it runs vertically, so E = int p ds >= int_0^H p dh,
    the vertical line's dissipation (unique where p > 0).

    Returns:
        {"X_H_over_R": 0, "dissipation": int_0^H p dh (mu = 1, p = physics.pressure,
        lengths in R), "profile": (n, 2) array of [x/R, h/R]}.
    """
    h = np.linspace(0.0, H_over_R, n)
    # p is linear in h, so the trapezoid rule is exact
    p = pressure(h, H_over_R, lam)
    dissipation = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(h)))
    return {"X_H_over_R": 0.0, "dissipation": dissipation,
            "profile": np.stack([np.zeros_like(h), h], axis=1)}


def narrow_summary(case) -> dict:
    """summary.json entry of a linear case solved by the continuum narrow band (exact: every
    stderr 0), but its "seconds", which the caller times around it."""
    band = narrow_line(case.H_over_R, case.lam)
    exact = lambda v: {"value": float(v), "stderr": 0.0}  # noqa: E731
    return {"geometry": "linear", "H_over_R": case.H_over_R, "g": case.g, "P": case.P,
            "lam": format_lam(case.lam), "R_over_d": None, "stencil": None, "bands": 1,
            "replicas": 1, "X_H_over_R": exact(band["X_H_over_R"]),
            "W_H_over_R": exact(0.0), "fraction_open": 1.0,
            "dissipation": band["dissipation"]}


def summary_entry(result) -> dict:
    """The summary.json entry of a linear-cell Result (the disk's names where they mean the
    same, X_H for the centre, the side-edge count instead of the axis observables)."""
    c, lat = result.case, result.lattice
    ej = lambda e: None if e is None else e.to_json()  # noqa: E731
    W = result.W_H
    return {
        "geometry": "linear",
        "H_over_R": c.H_over_R, "H_over_d": lat.j_top, "g": c.g, "P": c.P,
        "lam": c.to_json()["lam"], "R_over_d": c.R_over_d, "stencil": c.stencil,
        "move_cost": c.move_cost,
        # columns on each side of the split, in grains (the lattice is 2 * this + 1 wide)
        "half_width_over_d": lat.margin,
        "bands": c.bands, "replicas": c.replicas,
        "bands_used": result.n_bands, "target_met": result.target_met(),
        "targets_not_applicable": result.targets_not_applicable(),
        "nodes_settled": result.extra.get("nodes_settled"),
        "X_H_over_R": ej(result.X_H), "W_H_over_R": ej(W),
        # the width in grains, as a user of the linear cell thinks of it
        "W_H_over_d": None if W is None else Estimate(
            W.value * c.R_over_d, None if W.stderr is None else W.stderr * c.R_over_d).to_json(),
        "fraction_open": result.fractions["open"].value,
        # bands that reached a side edge of the lattice: 0 in a valid run (else widen margin)
        "bands_at_side_edge": result.side_edge_bands,
        "farthest_excursion_over_d": farthest_excursion(result.records_span, lat.i_split),
        "seconds": result.seconds,
    }

