"""The fluctuation-free ("narrow") shear band of the split-bottom cell.

Lengths are in units of the disk radius R (R = 1). The band is a curve in the (r, h) half-plane
from the split point (1, 0) to the top surface h = H ("open"), to the axis r = 0 at a height
0 < h < H ("closed": a buried dome), or along the bottom to the axis ("bottom": the disk slips
under the whole pile). It minimises the dissipation

    E = integral of w ds,   w(r, h) = r^2 p(h),

with p from `taichi_shear.physics.pressure` (exact at lam = 0 and lam = inf).

This module compares the three families and reports the band: the open and closed candidates
are geodesics of the metric w |dx|, shot from their free end (`geodesic.py`,
which also holds the closed form at uniform pressure); the bottom band is the straight segment
h = 0, E = p(0)/3, with no shooting; a layer thinner than 1e-5 R gets the exact thin-layer
limit of the open band. The candidate with the smallest E wins (`narrow_band`), and
`open_threshold` is the height at which the open band stops winning.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.optimize import brentq

from .geodesic import (N_PROFILE, NarrowBand, closed_candidates, open_candidates,
                              profile_from, shoot_closed, shoot_open, uniform_height,
                              uniform_open_height)
from ..physics import pressure, pressure_line

__all__ = [
    "NarrowBand",
    "narrow_band",
    "open_threshold",
    "band_radius_at",
    "uniform_height",
    "uniform_open_height",
]

# Layers thinner than this (in units of R) get the thin-layer limit of the open band (see
# `_thin_open`): there 1 - R_H/R ~ H^2 falls below the finest shooting grid point (1e-12) and
# below what a float next to 1 resolves, while the limit is exact to O(H^2) ~ 1e-10 relative.
_H_THIN = 1e-5


def _check_args(H_over_R, lam):
    try:
        H = float(H_over_R)
    except (TypeError, ValueError):
        raise ValueError(f"H_over_R must be a finite number > 0 (got {H_over_R!r})") from None
    if not (H > 0.0) or math.isinf(H):
        raise ValueError(f"H_over_R must be a finite number > 0 (got {H_over_R!r})")
    try:
        lm = float(lam)
    except (TypeError, ValueError):
        raise ValueError(f"lam must be a number in [0, inf] (got {lam!r})") from None
    if not (lm >= 0.0):
        raise ValueError(f"lam must be a number in [0, inf] (got {lam!r})")
    return H, lm


def _thin_open(H, lam):
    """The open band of a layer thinner than _H_THIN: the linearised problem, solved exactly.

    With r = 1 - x(h), x = O(H^2), the dissipation is int p (1 - 2x + x'^2/2) dh + O(H^4 p),
    whose Euler-Lagrange equation (p x')' = -2p with x(0) = 0 and a natural (vertical) top
    gives x'(h) = 2 int_h^H p / p(h). With p = a z + b (z = H - h the depth; a, b as in
    physics.pressure) that is x' = z + (b/a)(1 - b/(a z + b)), so
        1 - R_H = x(H) = H^2/2 + (b/a) (H - (b/a) ln(1 + a H / b)),
    H^2 for uniform p and H^2/2 for a free surface; E is that integral along x (relative error
    O(H^4)).
    """
    a, b = pressure_line(lam)
    z = np.linspace(H, 0.0, N_PROFILE)              # depth, from the split (h = 0) up
    if b == 0.0:
        x_prime = z
    else:
        u = a * z / b
        # z + (b/a)(1 - 1/(1 + u)) = z + z / (1 + u): no cancellation at small a.
        x_prime = z + z / (1.0 + u)
    h = H - z
    # x(h) = int_0^h x'(h') dh', exact for the piecewise-linear integrand on this fine grid
    # up to O(H^3/n^2), far below the float resolution of 1 - x near 1.
    x = np.concatenate([[0.0], np.cumsum(0.5 * (x_prime[1:] + x_prime[:-1]) * np.diff(h))])
    u_top = a * H / b if b > 0.0 else math.inf
    if b == 0.0:
        x_top = 0.5 * H * H
    elif u_top < 1e-4:
        x_top = H * H * (1.0 - u_top / 3.0 + u_top * u_top / 6.0)    # series of the log
    else:
        x_top = 0.5 * H * H + (b / a) * (H - (b / a) * math.log1p(u_top))
    R_H = 1.0 - x_top
    # int p dh exactly, times the O(H^2) correction of the bent band (trapezoid on the grid)
    p = a * z + b
    corr = p * (-2.0 * x + 0.5 * x_prime * x_prime)
    E = (0.5 * a * H * H + b * H) + float(np.sum(0.5 * (corr[1:] + corr[:-1]) * np.diff(h)))
    prof = np.column_stack([1.0 - x, h])
    prof[-1] = (R_H, H)
    return NarrowBand("open", H, lam, float(R_H), None, float(E), prof)


def _bottom(H, lam):
    p0 = float(pressure(0.0, H, lam))
    prof = np.column_stack([np.linspace(1.0, 0.0, N_PROFILE), np.zeros(N_PROFILE)])
    return NarrowBand("bottom", H, lam, None, None, p0 / 3.0, prof)


def _solve(H, lam, want_profile=True):
    """Best band; returns (NarrowBand or None if want_profile is False, E_open, E_other)."""
    if H < _H_THIN:
        # A thin layer: the open band (E ~ p H) beats the bottom band (E = p(0)/3) and any dome
        # by a factor ~ 1/(3H), so only the open family needs solving, in its thin limit.
        band = _thin_open(H, lam)
        return band, band.dissipation, float(pressure(0.0, H, lam)) / 3.0
    cands = []   # (E, kind, parameter)
    for a in open_candidates(H, lam):
        cands.append((shoot_open(a, H, lam).E, "open", a))
    for ha in closed_candidates(H, lam):
        cands.append((shoot_closed(ha, H, lam).E, "closed", ha))
    E_bottom = float(pressure(0.0, H, lam)) / 3.0
    # Any pressure gradient lifts the bottom band into a dome (NarrowBand.kind); for a nearly
    # flat pressure the dome's gain is below the quadrature's rounding (at lam = 1e-9 the two
    # differ by 1e-17 relative), so a dome within that rounding of the bottom band wins.
    domes = [c[0] for c in cands if c[1] == "closed" and math.isfinite(c[0])]
    if not domes or min(domes) > E_bottom * (1.0 + 1e-12):
        cands.append((E_bottom, "bottom", None))
    cands = [c for c in cands if math.isfinite(c[0])]
    cands.sort(key=lambda c: c[0])
    E_open = min((c[0] for c in cands if c[1] == "open"), default=math.inf)
    E_other = min(c[0] for c in cands if c[1] != "open")
    if not want_profile:
        return None, E_open, E_other
    E, kind, x = cands[0]
    if kind == "open":
        shot = shoot_open(x, H, lam, dense=True)
        band = NarrowBand("open", H, lam, float(x), None, float(shot.E),
                          profile_from(shot, (x, H)))
    elif kind == "closed":
        shot = shoot_closed(x, H, lam, dense=True)
        band = NarrowBand("closed", H, lam, None, float(x), float(shot.E),
                          profile_from(shot, (0.0, x)))
    else:
        band = _bottom(H, lam)
    return band, E_open, E_other


def narrow_band(H_over_R: float, lam: float, layers=()) -> NarrowBand:
    """The fluctuation-free band of least dissipation.

    Args:
        H_over_R: layer height H/R, finite and > 0.
        lam: g~/P~ in [0, inf]; 0 is uniform pressure, math.inf a free surface.
        layers: a stack of layers (as Case's `layers`); the band then refracts at the
            interfaces (layered.py). () or one layer of density 1 and strength 1 is
            one uniform material, solved here.
    Returns:
        NarrowBand (kind, end point, dissipation, profile from (1, 0)).
    Raises:
        ValueError: H_over_R not a finite number > 0, lam negative / NaN / not a number, a
            bad stack or one that H does not exceed (one line naming `layers`).
    """
    H, lm = _check_args(H_over_R, lam)
    if layers:
        from ..layers import LayersError, check_height, normalize_layers

        try:
            stack = normalize_layers(layers)
        except LayersError as err:
            raise ValueError(err.one_line()) from None
        if stack:
            why = check_height(stack, H)
            if why:
                raise ValueError(f"layers: {why}")
            from .layered import layered_band

            return layered_band(H, lm, stack)
    return _solve(H, lm)[0]


def open_threshold(lam: float) -> float:
    """H*(lam)/R: the smallest H/R at which the least-dissipation band is no longer open.

    Args:
        lam: g~/P~ in [0, inf].
    Returns:
        H*/R.
    Raises:
        ValueError: lam negative, NaN or not a number.
    """
    _, lm = _check_args(1.0, lam)
    return _open_threshold(lm)


# A pure function of lam that costs 5-7 s (about 17 band solves of about 90 shots each), and
# a process may ask for the same lam again (the transition finder's start row, then a check
# of it, or the finder for another base case): each lam is solved once per process, and a
# second call returns the first call's float.
@functools.lru_cache(maxsize=256)
def _open_threshold(lm: float) -> float:
    def d(H):
        _, E_open, E_other = _solve(H, lm, want_profile=False)
        return E_open - E_other   # +inf where no open band exists

    lo, hi = 0.05, 0.1
    while d(hi) < 0.0:
        lo, hi = hi, 1.5 * hi
        if hi > 50.0:
            raise RuntimeError("open band kept winning up to H/R = 50")
    # d is finite and continuous while the open family exists; if the open family folds away
    # before d changes sign, d jumps to +inf and the threshold is the fold: bisection on the
    # sign covers both cases, brentq speeds up the finite one.
    dh = d(hi)
    if math.isfinite(dh):
        return brentq(d, lo, hi, xtol=1e-10, rtol=1e-10)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        dm = d(mid)
        if dm < 0.0:
            lo = mid
        elif math.isfinite(dm):
            return brentq(d, lo, mid, xtol=1e-10, rtol=1e-10)
        else:
            hi = mid
        if hi - lo < 1e-10 * hi:
            break
    return 0.5 * (lo + hi)


def band_radius_at(band: NarrowBand, h_over_R):
    """Radius r/R of the band at height(s) h/R (monotone interpolation along the profile).

    Args:
        band: an "open" or "closed" NarrowBand (their h rises monotonically from the split).
        h_over_R: scalar or array of heights within [0, h_end], h_end = H (open) or the apex
            height (closed).
    Returns:
        r/R, float or array like `h_over_R`; never NaN.
    Raises:
        ValueError: a "bottom" band (not a function of h), or a height outside [0, h_end].
    """
    if band.kind == "bottom":
        raise ValueError("a bottom band has no radius as a function of h (it lies on h = 0)")
    r, h = band.profile[:, 0], band.profile[:, 1]
    h_arr = np.asarray(h_over_R, dtype=np.float64)
    h_end = h[-1]
    if np.any(np.isnan(h_arr)) or np.any(h_arr < 0.0) or np.any(h_arr > h_end * (1 + 1e-12)):
        raise ValueError(f"h_over_R must lie in [0, {h_end}] for this band (got {h_over_R})")
    keep = np.concatenate([[True], np.diff(h) > 0])
    # scipy.interpolate (a second's import on a busy machine): only where a radius is asked
    from scipy.interpolate import PchipInterpolator

    out = PchipInterpolator(h[keep], r[keep])(np.clip(h_arr, 0.0, h_end))
    return float(out) if np.ndim(out) == 0 else out
