"""The surface profile omega(r)/Omega at the top in closed form, and its distance from the model's.

Fenistein and van Hecke (Nature 425, 256 (2003)) found the surface flow of a split-bottom cell to
be an error function of r, centred on the zone and as wide as it. With the zone's centre R_H and
width W_H as this model defines them (the peak and the standard deviation of the shear rate
-d omega/dr at the top), the error-function profile is

    omega(r)/Omega = Omega_H(0)/Omega * (1/2) erfc((r - R_H) / (sqrt(2) W_H)),

the rotating fraction of a Gaussian shear-rate profile of standard deviation W_H (Fenistein and van
Hecke's own width is sqrt(2) W_H). The factor Omega_H(0)/Omega is the share of bands that reach
the top: near the transition only those carry the surface. ``compare`` measures the distance of
a sampled top row from this form; benchmarks/predict_coverage.py reports it over its held-out
simulations.
"""
from __future__ import annotations

import math

__all__ = ["erf_profile", "profile_band", "compare", "top_profile"]


def erf_profile(r, R_H: float, W_H: float, omega_axis: float = 1.0) -> list:
    """omega(r)/Omega of the error-function form at the radii r (in R).

    Args:
        r: iterable of radii r/R.
        R_H, W_H: the zone's centre and width at the top, in R (W_H > 0).
        omega_axis: Omega_H(0)/Omega, the profile's value at r = 0 far inside the zone.
    """
    s = math.sqrt(2.0) * W_H
    return [omega_axis * 0.5 * math.erfc((x - R_H) / s) for x in r]


def profile_band(r, R_H: dict, W_H: dict, Omega_H0: dict, steps: int = 5):
    """Envelope of the erf profile over the intervals of R_H, W_H and Omega_H(0).

    Each observable is {"value", "interval"}; the profile is evaluated on a steps^3 grid
    spanning the three intervals and the lowest and highest value at each r kept.

    Returns:
        (low, high): lists over r.
    """
    def grid(iv):
        lo, hi = iv
        return [lo + (hi - lo) * k / (steps - 1) for k in range(steps)]

    lows = [math.inf] * len(r)
    highs = [-math.inf] * len(r)
    for rh in grid(R_H["interval"]):
        for wh in grid(W_H["interval"]):
            if wh <= 0:
                continue
            for oa in grid(Omega_H0["interval"]):
                for i, v in enumerate(erf_profile(r, rh, wh, oa)):
                    lows[i], highs[i] = min(lows[i], v), max(highs[i], v)
    return lows, highs


def top_profile(result):
    """(r/R per column, omega/Omega per column) of a simulate.Result's top row."""
    om = result.omega()[:, result.lattice.j_top]
    rd = result.R_over_d
    return [i / rd for i in range(om.shape[0])], [float(v) for v in om]


def compare(r, omega, R_H: float, W_H: float, omega_axis: float) -> dict:
    """Distance of a sampled top profile from the erf form with the given R_H, W_H, axis value.

    Returns:
        {"max_abs", "rms"}: over all columns, in units of Omega.
    """
    model = erf_profile(r, R_H, W_H, omega_axis)
    d = [a - b for a, b in zip(omega, model)]
    return {"max_abs": max(abs(x) for x in d), "rms": math.sqrt(sum(x * x for x in d) / len(d))}
