"""The narrow band's geometry: the closed form at uniform pressure and the geodesic shooting,
and the result they give (`NarrowBand`, shared by band.py and layered.py).

Lengths are in units of the disk radius R (R = 1); the band is a curve in the (r, h) half-plane
from the split point (1, 0), of least dissipation E = integral of w ds, w(r, h) = r^2 p(h)
(``taichi_shear.narrow`` compares the families and picks the band).

Method. E is the length of the curve in the conformal metric w |dx|, so extremals are its
geodesics: with tangent (cos t, sin t), dt/ds = d(ln w)/dn = -2 sin t / r + (p'/p) cos t
(n is the left normal). The ODE holds for either direction of travel, which lets every family be
shot *from its singular / free end*, where the wanted solution is the stable one:

* open: start on the top at r = R_H heading straight down (natural boundary condition: the band
  meets a loaded top surface at a right angle; for a free surface, p(H) = 0, the regular
  solution is also vertical, with tilt ~ depth / R_H, every other solution turns horizontal
  before reaching the surface). Shoot on R_H until the curve passes through (1, 0).
* closed: start on the axis at height h_a heading outward horizontally (a smooth surface of
  revolution; the other solutions blow up like 1/r^2 as they approach the axis). Shoot on h_a.

Integrating forward from the split instead would need to hit both singular ends exactly, which
is a far worse conditioned problem. Each family is scanned on a grid of the shooting parameter
and every sign change is refined with brentq (``open_candidates``, ``closed_candidates``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar
from scipy.special import gamma, hyp2f1

from ..physics import format_lam, pressure_line

__all__ = [
    "NarrowBand",
    "geodesic_rhs",
    "sign_change_roots",
    "uniform_height",
    "uniform_open_height",
    "p_dlogp",
    "shoot_open",
    "shoot_closed",
    "open_candidates",
    "closed_candidates",
    "profile_from",
    "N_PROFILE",
]

# Integrate(0 .. inf) dt / sqrt(t^4 - 1) = Gamma(1/4)^2 / (4 sqrt(2 pi)) ~ 1.31103.
_J_INF = gamma(0.25) ** 2 / (4.0 * math.sqrt(2.0 * math.pi))

# ODE tolerances: the shooting residual must be resolved far below the 1e-8 level at which
# results are compared, so integrate tightly (the problems are small and smooth).
_RTOL = 1e-10
_ATOL = 1e-13
# Domes lower than this (in units of R; lam below ~1e-11) are reported as the bottom band:
# their dissipation differs from p(0)/3 by far less than 1e-12 relative.
_DOME_MIN = 1e-12
#: Number of points in a reported profile.
N_PROFILE = 241


# --------------------------------------------------------------------------------------------
# The result (shared by band.py and layered.py)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NarrowBand:
    """The minimal-dissipation band for one (H/R, lam).

    Attributes:
        kind: "open", "closed" or "bottom". Any pressure gradient lifts the bottom band into a
            dome (bowing it up lowers p at first order, lengthens it at second), so "bottom"
            wins only at lam = 0 exactly, or where the dome would be lower than 1e-12 R
            (lam below ~1e-11); as lam -> 0 the closed dome tends to it continuously.
        H_over_R: layer height H/R.
        lam: g~/P~ (math.inf for a free surface).
        R_H_over_R: radius where an open band meets the top, else None.
        h_axis_over_R: height where a closed band meets the axis, else None.
        dissipation: E = int r^2 p ds with p = physics.pressure and R = 1 (bottom: p(0)/3).
        profile: array (n, 2) of [r/R, h/R] from the split point (1, 0) to the end.
    """
    kind: str
    H_over_R: float
    lam: float
    R_H_over_R: float | None
    h_axis_over_R: float | None
    dissipation: float
    profile: np.ndarray = field(repr=False, compare=False)

    def to_json(self) -> dict:
        """JSON-ready dict: kind, H_over_R, lam ("inf" for a free surface), R_H_over_R,
        h_axis_over_R, dissipation, profile (list of [r, h] pairs)."""
        return {
            "kind": self.kind,
            "H_over_R": float(self.H_over_R),
            "lam": format_lam(self.lam),
            "R_H_over_R": None if self.R_H_over_R is None else float(self.R_H_over_R),
            "h_axis_over_R": None if self.h_axis_over_R is None else float(self.h_axis_over_R),
            "dissipation": float(self.dissipation),
            "profile": [[float(r), float(h)] for r, h in self.profile],
        }

    def describe(self) -> str:
        """A few lines for people: kind, where the band ends, its dissipation."""
        lines = [f"narrow band, H/R = {self.H_over_R:g}, lam = {format_lam(self.lam)}",
                 f"  kind: {self.kind}"]
        if self.kind == "open":
            lines.append(f"  meets the top at R_H/R = {self.R_H_over_R:.6f}"
                         f"  (1 - R_H/R = {1 - self.R_H_over_R:.4g})")
        elif self.kind == "closed":
            lines.append(f"  meets the axis at h/R = {self.h_axis_over_R:.6f}")
        else:
            lines.append("  runs along the bottom: the disk slips under the whole pile")
        lines.append(f"  dissipation (int r^2 p ds, R = 1): {self.dissipation:.8g}")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Uniform pressure: the paper's closed form
# --------------------------------------------------------------------------------------------
def uniform_height(r_over_R, A: float):
    """Height of the uniform-pressure band at radius r: h(r) = int_r^1 dr' / sqrt(r'^4/A^2 - 1).

    The paper writes the antiderivative as r sqrt(z - 1) 2F1(3/4, 1; 5/4; z), z = r^4/A^2 > 1,
    i.e. on the branch cut of 2F1. Continued with the principal branch it equals
    (A/r) 2F1(1/2, 1/4; 5/4; A^2/r^4) minus the complex constant (1 + i) sqrt(A) J_inf, where
    J_inf = int_1^inf dt/sqrt(t^4 - 1); the constant cancels in h(r) = Phi(1) - Phi(r). We
    evaluate the real form, whose argument A^2/r^4 lies in [0, 1] and which is finite at the
    turning point r = sqrt(A) (there c - a - b = 1/2 > 0, so Gauss's sum applies).

    Args:
        r_over_R: radius (scalar or array), sqrt(A) <= r <= 1.
        A: the Euler-Lagrange constant, 0 < A <= 1 (A = R_H^2: the band is vertical where
            r = sqrt(A)).
    Returns:
        h(r)/R, float or array like `r_over_R`.
    Raises:
        ValueError: A outside (0, 1] or r outside [sqrt(A), 1].
    """
    if not (0.0 < A <= 1.0):
        raise ValueError(f"A must be in (0, 1] (got {A})")
    r = np.asarray(r_over_R, dtype=np.float64)
    rmin = math.sqrt(A)
    if np.any(r < rmin * (1 - 1e-14)) or np.any(r > 1.0 + 1e-14) or np.any(np.isnan(r)):
        raise ValueError(f"r must be in [sqrt(A), 1] = [{rmin}, 1] (got {r_over_R})")
    r = np.clip(r, rmin, 1.0)

    def phi(x):  # int_x^inf dr'/sqrt(r'^4/A^2 - 1)
        return (A / x) * hyp2f1(0.5, 0.25, 1.25, np.minimum(A * A / x ** 4, 1.0))

    out = phi(r) - phi(1.0)
    return float(out) if np.ndim(out) == 0 else out


def uniform_open_height(R_H_over_R: float) -> float:
    """Layer height H/R whose uniform-pressure open band reaches the top at R_H/R.

    H = h(R_H) with A = R_H^2 = R_H (J_inf - R_H 2F1(1/2, 1/4; 5/4; R_H^4)). It rises from 0,
    has a maximum (beyond it no open band exists at lam = 0) and falls back to 0 at R_H = 1.

    Args:
        R_H_over_R: in (0, 1].
    Returns:
        H/R.
    Raises:
        ValueError: outside (0, 1].
    """
    a = float(R_H_over_R)
    if not (0.0 < a <= 1.0):
        raise ValueError(f"R_H_over_R must be in (0, 1] (got {R_H_over_R})")
    return a * _J_INF - a * a * float(hyp2f1(0.5, 0.25, 1.25, a ** 4))


# --------------------------------------------------------------------------------------------
# Pressure and the geodesic ODE
# --------------------------------------------------------------------------------------------
def p_dlogp(h: float, H: float, lam: float):
    """p(h) (same normalisation as physics.pressure) and p'(h)/p(h), scalar and fast."""
    depth = H - h
    if depth < 0.0:
        depth = 0.0
    slope, top = pressure_line(lam)
    p = slope * depth + top
    # Above the free surface (trial steps only) keep the log-derivative finite: the step is then
    # rejected by the error control or cut by the h = H event, never used.
    return p, -slope / max(p, 1e-12)


def geodesic_rhs(weight):
    """The geodesic ODE in arc length for state (r, h, t, E), given weight(h) -> (w, d ln w/dh)
    with the band's weight r^2 w(h): dt/ds = -2 sin t / r + (ln w)' cos t, dE/ds = r^2 w.
    One layer: w = p (`_rhs`); a layered stack: w = q = p s inside one layer (layered.py)."""
    def f(_s, y):
        r, h, t, _e = y
        w, g = weight(h)
        c, s = math.cos(t), math.sin(t)
        return [c, s, -2.0 * s / r + g * c, r * r * w]
    return f


def _rhs(H: float, lam: float):
    """geodesic_rhs with w = p (p_dlogp's arithmetic, the same floats), written out: the
    shots spend most of their time here, and Python floats are cheaper than numpy's."""
    slope, top = pressure_line(lam)
    cos, sin = math.cos, math.sin

    def f(_s, y):
        r, h, t, _e = y.tolist()
        depth = H - h
        if depth < 0.0:
            depth = 0.0
        p = slope * depth + top
        c, s = cos(t), sin(t)
        return [c, s, -2.0 * s / r + (-slope / max(p, 1e-12)) * c, r * r * p]
    return f


def _event(fun, direction):
    fun.terminal = True
    fun.direction = direction
    return fun


def _integrate(y0, H, lam, events, s_max, dense=False):
    return solve_ivp(_rhs(H, lam), (0.0, s_max), y0, method="DOP853", rtol=_RTOL, atol=_ATOL,
                     events=events, dense_output=dense)


@dataclass(frozen=True)
class _Shot:
    """One integrated trial curve: residual g (0 when it passes through the split point)."""
    g: float
    E: float
    sol: object = field(repr=False, default=None)
    start: tuple = ()      # (r, h) of the exact free end (top point or apex)


def shoot_open(R_H: float, H: float, lam: float, dense=False) -> _Shot:
    """Shoot down from (R_H, H); g = r(h=0) - 1 if the bottom comes first, else h at r = 1."""
    p_top, _ = p_dlogp(H, H, lam)
    E0 = 0.0
    if p_top > 0.0:
        y0 = [R_H, H, -0.5 * math.pi, 0.0]
    else:
        # Free surface: start a little below the top on the regular solution, tilt = depth/R_H
        # (the other solutions carry a C/depth term that decays going down, so the error from
        # the truncated series dies out; the cost of the skipped piece is ~ R_H^2 d^2/2).
        d = min(1e-7 * H, 1e-5 * R_H)
        y0 = [R_H + d * d / (2 * R_H), H - d, -0.5 * math.pi + d / R_H, 0.0]
        E0 = 0.5 * R_H ** 2 * d * d
    bottom = _event(lambda s, y: y[1], -1)
    split = _event(lambda s, y: y[0] - 1.0, +1)
    axis = _event(lambda s, y: y[0] - 1e-9, -1)
    up = _event(lambda s, y: y[1] - H - 1e-12, +1)
    sol = _integrate(y0, H, lam, [bottom, split, axis, up], 20.0 * (H + 2.0), dense)
    g, E = _residual(sol)
    if math.isnan(g):
        return _Shot(math.nan, math.nan)
    return _Shot(g, E + E0, sol if dense else None, (R_H, H))


def _residual(sol):
    """(miss, dissipation) of a shot that came back to the bottom (miss = r - 1 there) or to
    the split radius (miss = h there); (nan, nan) if it hit neither."""
    if sol.t_events[0].size:
        return sol.y_events[0][0][0] - 1.0, sol.y_events[0][0][3]
    if sol.t_events[1].size:
        return sol.y_events[1][0][1], sol.y_events[1][0][3]
    return math.nan, math.nan


def shoot_closed(h_a: float, H: float, lam: float, dense=False) -> _Shot:
    """Shoot outward from the axis at height h_a; same residual convention as shoot_open."""
    p_a, g_a = p_dlogp(h_a, H, lam)
    if not (p_a > 0.0) or g_a == 0.0:
        return _Shot(math.nan, math.nan)
    # Regular solution near the axis: t ~ k r, k = (p'/p)/3, h ~ h_a + k r^2 / 2.
    k = g_a / 3.0
    d = min(1e-6, 1e-3 / abs(k))   # keep the series in its range when the apex nears p = 0
    y0 = [d, h_a + 0.5 * k * d * d, k * d, p_a * d ** 3 / 3.0]
    bottom = _event(lambda s, y: y[1], -1)
    split = _event(lambda s, y: y[0] - 1.0, +1)
    axis = _event(lambda s, y: y[0] - 0.5 * d, -1)
    up = _event(lambda s, y: y[1] - H, +1)
    sol = _integrate(y0, H, lam, [bottom, split, axis, up], 20.0 * (H + 2.0), dense)
    g, E = _residual(sol)
    if math.isnan(g):
        return _Shot(math.nan, math.nan)
    return _Shot(g, E, sol if dense else None, (0.0, h_a))


def sign_change_roots(f, grid, values):
    """Every interval of `grid` (increasing) where `values` (f on the grid) changes sign,
    refined with brentq on f; a value exactly 0 is a root, nan values are skipped."""
    roots = []
    for i in range(len(grid) - 1):
        a, b = values[i], values[i + 1]
        if math.isnan(a) or math.isnan(b):
            continue
        if a == 0.0:
            roots.append(grid[i])
        elif a * b < 0.0:
            roots.append(brentq(f, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-14, maxiter=200))
    return roots


def _roots(shoot, grid):
    """All parameters on `grid` (increasing) where the residual changes sign, refined."""
    gs = np.array([shoot(x).g for x in grid])
    return sign_change_roots(lambda x: shoot(x).g, grid, gs), gs


def _open_grid():
    # R_H close to 1 (shallow layers: 1 - R_H ~ H^2 or H^2.5) and close to 0 both matter.
    u = np.concatenate([np.logspace(-12, -1.2, 16), np.linspace(0.1, 0.9, 9),
                        1.0 - np.logspace(-1.2, -6, 8)])
    return np.sort(1.0 - u)


def _closed_grid(H):
    # Small lam gives domes of height ~ (p'/p)/6, down to ~1e-7 H; lam = inf packs them below H.
    u = np.concatenate([np.logspace(-11, -1.2, 14), np.linspace(0.1, 0.9, 9),
                        1.0 - np.logspace(-1.2, -6, 6)])
    return np.sort(H * u)


def open_candidates(H, lam):
    """R_H of every open band through the split point (grid scan, sign changes refined)."""
    shoot = lambda a: shoot_open(a, H, lam)
    grid = _open_grid()
    roots, gs = _roots(shoot, grid)
    if not roots:
        # Near the fold of the open family the negative window of g can slip between grid
        # points: look for it at the grid minimum before declaring that no open band exists.
        finite = np.where(np.isfinite(gs))[0]
        if finite.size:
            i = finite[np.argmin(gs[finite])]
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
            res = minimize_scalar(lambda a: _nan_big(shoot(a).g), bounds=(lo, hi),
                                  method="bounded", options={"xatol": 1e-13})
            # A window only if g is positive on both sides of the negative minimum (at the
            # grid's edge, or when every residual is negative, there is nothing to bracket).
            if res.fun < 0.0 and shoot(lo).g > 0.0 and shoot(hi).g > 0.0:
                roots = [brentq(lambda x: shoot(x).g, lo, res.x, xtol=1e-15, rtol=1e-14),
                         brentq(lambda x: shoot(x).g, res.x, hi, xtol=1e-15, rtol=1e-14)]
    return roots


def _nan_big(x):
    return 1e3 if math.isnan(x) else x


def closed_candidates(H, lam):
    """Apex height h_a of every closed band through the split point (none at lam = 0)."""
    if lam == 0.0:
        return []  # uniform p: r^2 sin t is conserved, so no curve reaches the axis above h = 0
    # A weak gradient G = |p'/p| lifts the bottom band into a dome of height ~ G/6 (from the
    # axis series h = h_a - G r^2/6 through (1, 0)). Put grid points around that estimate; a
    # dome lower than _DOME_MIN is the bottom band to every digit we report.
    h_est = -p_dlogp(0.0, H, lam)[1] / 6.0
    if h_est < _DOME_MIN:
        return []
    grid = np.concatenate([_closed_grid(H), h_est * np.logspace(-1.5, 1.5, 7)])
    grid = np.unique(grid[(grid > 0.0) & (grid < H)])
    roots, _ = _roots(lambda ha: shoot_closed(ha, H, lam), grid)
    return [x for x in roots if 0.0 < x < H]


def profile_from(shot: _Shot, end_point) -> np.ndarray:
    """N_PROFILE points [r, h] of a dense shot, from the split point (1, 0) to `end_point`."""
    sol = shot.sol
    s_end = sol.t[-1]
    s = np.linspace(s_end, 0.0, N_PROFILE)       # reversed: from the split to the free end
    pts = sol.sol(s)[:2].T.copy()
    pts[0] = (1.0, 0.0)                          # the residual is ~1e-14: pin it exactly
    end = np.asarray(end_point, dtype=np.float64)
    if np.hypot(*(pts[-1] - end)) < 1e-13:      # shot started exactly there: no duplicate
        pts = pts[:-1]
    return np.vstack([pts, end])
