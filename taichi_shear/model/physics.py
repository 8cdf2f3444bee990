"""Dimensionless controls of the split-bottom cell, shared by every solver.

Units: lengths in units of the disk radius R, pressure in units of rho*g*R
(then rescaled, see `pressure`). The paper's controls are g~ = g/g_earth and
P~ = P_ext/P0 with P0 = rho*g_earth*(0.1 R), so the lid acts like an extra
overburden of thickness h0 = 0.1 R / lam with lam = g~/P~.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["LID_OVERBURDEN", "lam_from", "pressure", "pressure_at_depth", "pressure_line",
           "format_lam"]

#: Overburden of the reference pressure P0, in units of R (a 0.1 R pile at Earth gravity).
LID_OVERBURDEN = 0.1


def lam_from(g: float, P: float) -> float:
    """Return lam = g~/P~, exactly inf for a free surface and exactly 0 without gravity.

    Raises:
        ValueError: negative inputs, or g = P = 0 (no stress at all: no band is defined).
    """
    if not (g >= 0 and P >= 0) or math.isnan(g) or math.isnan(P):
        raise ValueError(f"g and P must be >= 0 (got g={g}, P={P})")
    if g == 0 and P == 0:
        raise ValueError("g = P = 0 leaves the layer without any pressure; give g > 0 or P > 0")
    if P == 0:
        return math.inf
    if g == 0:
        return 0.0
    return g / P


def pressure(h_over_R, H_over_R: float, lam: float):
    """Hydrostatic pressure at height h, up to a positive constant factor.

    p(h) is proportional to (H - h) + h0 with h0 = 0.1 R / lam. A constant factor changes
    no band, so the scale is chosen to keep both limits exact, O(1) and continuous in lam:
    lam <= 1: p = lam (H - h)/R + 0.1    (lam = 0: exactly uniform, p = 0.1)
    lam >  1: p = (H - h)/R + 0.1/lam    (lam = inf: exactly H - h, zero at the top)

    Args:
        h_over_R: height(s) h/R, scalar or array, 0 <= h <= H.
        H_over_R: layer height H/R.
        lam: g~/P~ in [0, inf].
    Returns:
        p with the shape of `h_over_R` (float64).
    """
    depth = np.maximum(H_over_R - np.asarray(h_over_R, dtype=np.float64), 0.0)
    return pressure_at_depth(depth, lam)


def pressure_at_depth(depth, lam: float):
    """`pressure` as a function of the depth below the top, in units of R (array or scalar).

    Layers of other densities (model/layers.py) put the density-weighted depth
    int_h^H rho(h')/rho_ref dh' here: p = P_ext + int_h^H rho g dh' in the same scaling.
    """
    a, b = pressure_line(lam)
    return a * depth + b


def pressure_line(lam: float) -> tuple[float, float]:
    """(a, b) of `pressure_at_depth`'s p = a depth + b: (lam, 0.1) for lam <= 1, (1, 0.1/lam)
    above, (1, 0) for a free surface (lam = inf)."""
    if lam <= 1.0:
        return lam, LID_OVERBURDEN
    return 1.0, (0.0 if math.isinf(lam) else LID_OVERBURDEN / lam)


def format_lam(lam: float):
    """JSON form of lam: the string "inf" for a free surface, else the float."""
    return "inf" if math.isinf(lam) else float(lam)
