"""The narrow band through a stack of layers: geodesics that refract at the interfaces.

The band minimises E = int r^2 q(h) ds with the row factor q = p s of layers.Stack (R = 1).
Inside a layer s is constant and p linear in h, so the band is a geodesic of the metric
r^2 q |dx| with geodesic.py's equation, dt/ds = -2 sin t / r + (q'/q) cos t, q'/q = p'/p.

Refraction. At a horizontal interface h = z, move the crossing point along it by
delta x = (delta r, 0): the first variation of E is [r^2 q t_r] delta r, with t_r = cos t the
radial component of the unit tangent. r is the same on both sides, so q_- sin(phi_-) =
q_+ sin(phi_+), phi measured from the vertical (sin phi = cos t): Snell's law with q as the
refractive index. A density interface leaves q continuous (the band kinks in curvature only);
a strength interface makes q jump and the band bends.

Where it cannot cross. Going down from a layer of larger q into one of smaller q (the strength
steps up going up: s_+ > s_-), a band flatter than the critical angle, q_+ sin(phi_+) > q_-,
has no refracted continuation. The underside of such an interface is a valley of q in h (q
grows downward in the lower layer and jumps up across the interface): the band can run along
it, paying q_-(z) r^2 per length (the head wave of seismics). The same first variation joins
the pieces: the lower piece meets the interface tangentially (t_r = -1 on the creep), the upper
one leaves it at the critical angle, q_+ |t_r| = q_-. So for such an interface the solver adds
two families to the open, closed and bottom ones: split -> lower piece tangent at r1 -> creep
to the axis (closed, h_axis = z: a detachment under the strong layer); and split -> lower
piece to r1 -> creep inward to r2 <= r1 -> upper piece leaving at the critical angle, to the top
(open) or to the axis above the interface (closed). Each piece is shot from its own free end,
as in geodesic.py, and the two pieces meet on the creep, so they are found independently.
A stack with two such interfaces could need a band that creeps twice, a family not among these
candidates: it is refused (ValueError) rather than answered wrongly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

# the shooting grids and tolerances of the single-layer solver: the same resolution
from .geodesic import (_ATOL, _RTOL, N_PROFILE, NarrowBand, _closed_grid, _open_grid,
                              geodesic_rhs, sign_change_roots)
from ..layers import Stack
from ..physics import pressure_at_depth

__all__ = ["layered_band", "valley_interfaces"]

#: Interfaces are crossed 1e-12 R past them, so a trace that starts on one (a creep's end)
#: does not count as crossing it again.
_EPS_Z = 1e-12


@dataclass
class _Trace:
    """One integrated piece from a free end: `status` "split" (passed r = 1; miss = h there),
    "bottom" (reached h = 0; miss = r - 1), "stop" (reached the asked interface going down,
    `end` = [r, h, t, E] on its upper side) or "lost" (the axis, the top, total reflection)."""
    status: str
    miss: float
    E: float
    end: list
    segments: list = field(default_factory=list, repr=False)


def valley_interfaces(stack: Stack) -> list:
    """Indices i of the interfaces z[i] whose upper layer is stronger (s[i+1] > s[i]): the
    ones a band going down may be unable to cross, and may run along from below."""
    return [i for i in range(len(stack.z)) if stack.s[i + 1] > stack.s[i]]


class _Solver:
    def __init__(self, stack: Stack):
        self.st = stack
        self.n = len(stack.layers)
        self.H = stack.H
        self.a = stack.a
        self.b = float(pressure_at_depth(0.0, stack.lam))   # p at zero weighted depth
        self.s_max = 20.0 * (self.H + 2.0)

    # --- the medium, scalar and fast (layer k's own formula, also just past its ends) ---
    def p(self, k, h):
        st = self.st
        D = st.D_top[k] + st.rho[k] * (min(st.top[k], self.H) - h)
        return self.a * max(D, 0.0) + self.b

    def q(self, k, h):
        return self.st.s[k] * self.p(k, h)

    def dlogq(self, k, h):
        return -self.a * self.st.rho[k] / max(self.p(k, h), 1e-12)

    def _rhs(self, k):
        return geodesic_rhs(lambda h: (self.q(k, h), self.dlogq(k, h)))

    # --- one piece, refracting at every interface it meets ---
    def trace(self, y0, k, axis_eps, stop=None, dense=False) -> _Trace:
        st, y, used, segs = self.st, list(y0), 0.0, []
        for _ in range(4 * self.n + 8):
            tags, events = [], []

            def add(tag, fun, direction):
                fun.terminal, fun.direction = True, direction
                tags.append(tag)
                events.append(fun)

            if k == 0:
                add("bottom", lambda s, y: y[1], -1)
            else:
                zb = st.bottom[k] - _EPS_Z
                add("down", lambda s, y, zb=zb: y[1] - zb, -1)
            add("split", lambda s, y: y[0] - 1.0, +1)
            add("axis", lambda s, y: y[0] - axis_eps, -1)
            zt = (st.top[k] if k < self.n - 1 else self.H) + _EPS_Z
            add("up", lambda s, y, zt=zt: y[1] - zt, +1)
            sol = solve_ivp(self._rhs(k), (0.0, self.s_max - used), y, method="DOP853",
                            rtol=_RTOL, atol=_ATOL, events=events, dense_output=dense)
            segs.append(sol)
            hit = [i for i, te in enumerate(sol.t_events) if te.size]
            if not hit:
                return _Trace("lost", math.nan, math.nan, list(sol.y[:, -1]), segs)
            tag = tags[hit[0]]
            y = list(sol.y_events[hit[0]][0])
            used += float(sol.t_events[hit[0]][0])
            if tag == "split":
                return _Trace("split", y[1], y[3], y, segs)
            if tag == "bottom":
                return _Trace("bottom", y[0] - 1.0, y[3], y, segs)
            if tag == "axis" or (tag == "up" and k == self.n - 1):
                return _Trace("lost", math.nan, math.nan, y, segs)
            k_new = k - 1 if tag == "down" else k + 1
            if stop is not None and tag == "down" and k_new == stop:
                return _Trace("stop", math.nan, y[3], y, segs)
            h_if = st.top[k_new] if tag == "down" else st.bottom[k_new]
            c = self.q(k, h_if) / self.q(k_new, h_if) * math.cos(y[2])
            if abs(c) > 1.0:       # total reflection: no geodesic continues through here
                return _Trace("lost", math.nan, math.nan, y, segs)
            y[2] = math.atan2(math.copysign(math.sqrt(1.0 - c * c), math.sin(y[2])), c)
            k = k_new
        return _Trace("lost", math.nan, math.nan, y, segs)

    # --- the free ends ---
    def shoot_open(self, R_H, stop=None, dense=False) -> _Trace:
        """From the top at r = R_H, heading straight down (a loaded top meets the band at a
        right angle; a free surface's regular solution too, see geodesic.py)."""
        k, H = self.n - 1, self.H
        if self.p(k, H) > 0.0:
            y0 = [R_H, H, -0.5 * math.pi, 0.0]
        else:
            # free surface: q'/q = -1/depth whatever the top layer's density and strength
            d = min(1e-7 * H, 1e-5 * R_H)
            E0 = 0.5 * R_H ** 2 * d * d * self.st.s[k] * self.st.rho[k] * self.a
            y0 = [R_H + d * d / (2 * R_H), H - d, -0.5 * math.pi + d / R_H, E0]
        return self.trace(y0, k, 1e-9, stop, dense)

    def shoot_closed(self, h_a, stop=None, dense=False) -> _Trace:
        """From the axis at height h_a, heading outward (the regular solution there)."""
        k = int(self.st.layer_of(h_a))
        if np.any(np.abs(self.st.z - h_a) < 1e-9):
            return _Trace("lost", math.nan, math.nan, [])
        p_a, g_a = self.p(k, h_a), self.dlogq(k, h_a)
        if not (p_a > 0.0) or g_a == 0.0:
            return _Trace("lost", math.nan, math.nan, [])
        kk = g_a / 3.0
        d = min(1e-6, 1e-3 / abs(kk))
        y0 = [d, h_a + 0.5 * kk * d * d, kk * d, self.st.s[k] * p_a * d ** 3 / 3.0]
        return self.trace(y0, k, 0.5 * d, stop, dense)

    def shoot_tangent(self, r1, i, dense=False) -> _Trace:
        """From (r1, z[i]) on the underside of interface i, heading outward horizontally:
        the lower piece of a creeping band."""
        return self.trace([r1, float(self.st.z[i]), 0.0, 0.0], i, 1e-9, None, dense)

    def critical(self, shot, i) -> float:
        """0 where an upper piece reaches interface i at the critical angle heading outward:
        q_+ cos t / q_- - 1 (nan if it does not reach the interface)."""
        if shot.status != "stop":
            return math.nan
        z = float(self.st.z[i])
        return self.q(i + 1, z) * math.cos(shot.end[2]) / self.q(i, z) - 1.0


def _roots(f, grid):
    """Every parameter on `grid` where f changes sign, refined (nan values skipped)."""
    return sign_change_roots(f, grid, [f(x) for x in grid])


def _h_grid(sv: _Solver):
    """Apex heights to scan: the single-layer grid, the weak-gradient domes, and both sides
    of every interface (a dome may sit just under a strong layer)."""
    H = sv.H
    h_est = -sv.dlogq(0, 0.0) / 6.0
    parts = [_closed_grid(H)]
    if h_est > 1e-12:
        parts.append(h_est * np.logspace(-1.5, 1.5, 7))
    for z in sv.st.z:
        u = np.logspace(-8, -1, 8)
        parts += [z * (1.0 - u), z + (H - z) * u]
    g = np.unique(np.concatenate(parts))
    return g[(g > 0.0) & (g < H)]


_R_GRID = np.sort(np.concatenate([np.logspace(-6, -1.2, 8), np.linspace(0.1, 0.9, 9),
                                  1.0 - np.logspace(-1.2, -6, 8)]))


def _profile(pieces) -> np.ndarray:
    """Points [r, h] from the split point (1, 0) to the band's free end. `pieces`, in order
    from the split: ("trace", _Trace) pieces are integrated from their free end, so they are
    sampled backwards; ("line", (r_from, r_to, h)) is a creep."""
    pts = []
    for kind, piece in pieces:
        if kind == "line":
            r0, r1, h = piece
            r = np.linspace(r0, r1, 41)
            pts.append(np.column_stack([r, np.full_like(r, h)]))
            continue
        for sol in reversed(piece.segments):
            s_end = float(sol.t[-1])         # each piece ends on an event
            n = max(8, int(N_PROFILE * s_end / max(1e-12, _length(piece))))
            s = np.linspace(s_end, 0.0, n)
            pts.append(sol.sol(s)[:2].T)
    out = np.vstack(pts)
    out[0] = (1.0, 0.0)                # the residual is ~1e-14: pin the split exactly
    return out


def _length(trace) -> float:
    return sum(float(sol.t[-1]) for sol in trace.segments)


def layered_band(H, lam, layers):
    """The narrow band of least dissipation through a stack (see the module docstring).

    Args:
        H: layer height H/R (above the lower layers' total); lam: g~/P~ in [0, inf];
        layers: a normalized, non-empty stack (layers.normalize_layers).
    Returns:
        narrow.NarrowBand; its dissipation is int r^2 p s ds (R = 1).
    Raises:
        ValueError: a stack with more than one interface where the strength steps up.
    """
    sv = _Solver(Stack(layers, H, lam))
    valleys = valley_interfaces(sv.st)
    if len(valleys) > 1:
        raise ValueError("narrow band: at most one interface where the strength steps up "
                         f"going up is supported (got {len(valleys)}: a band could creep under "
                         "each); the lattice models take any stack")
    cands = []    # (E, kind, end, builder of the profile's pieces)
    for R_H in _roots(lambda x: sv.shoot_open(x).miss, _open_grid()):
        cands.append((sv.shoot_open(R_H).E, "open", R_H,
                      lambda R_H=R_H: [("trace", sv.shoot_open(R_H, dense=True))]))
    h_grid = _h_grid(sv)
    for h_a in _roots(lambda x: sv.shoot_closed(x).miss, h_grid):
        cands.append((sv.shoot_closed(h_a).E, "closed", h_a,
                      lambda h_a=h_a: [("trace", sv.shoot_closed(h_a, dense=True))]))
    for i in valleys:
        cands += _creeping(sv, i, h_grid)
    E_bottom = sv.q(0, 0.0) / 3.0
    domes = [c[0] for c in cands if c[1] == "closed" and math.isfinite(c[0])]
    if not domes or min(domes) > E_bottom * (1.0 + 1e-12):
        cands.append((E_bottom, "bottom", None, None))
    cands = sorted((c for c in cands if math.isfinite(c[0])), key=lambda c: c[0])
    E, kind, end, build = cands[0]
    if kind == "bottom":
        prof = np.column_stack([np.linspace(1.0, 0.0, N_PROFILE), np.zeros(N_PROFILE)])
        return NarrowBand("bottom", H, lam, None, None, float(E), prof)
    prof = _profile(build())
    if kind == "open":
        prof = np.vstack([prof, [end, H]]) if np.hypot(*(prof[-1] - (end, H))) > 1e-13 else prof
        return NarrowBand("open", H, lam, float(end), None, float(E), prof)
    prof = np.vstack([prof, [0.0, end]]) if np.hypot(*(prof[-1] - (0.0, end))) > 1e-13 else prof
    return NarrowBand("closed", H, lam, None, float(end), float(E), prof)


def _creeping(sv: _Solver, i, h_grid) -> list:
    """The candidates that run along the underside of valley interface i."""
    z = float(sv.st.z[i])
    q_creep = sv.q(i, z)                 # the weak side's q at the interface
    lower = [(r1, sv.shoot_tangent(r1, i).E)
             for r1 in _roots(lambda x: sv.shoot_tangent(x, i).miss, _R_GRID)]
    out = []
    for r1, E_L in lower:
        out.append((E_L + q_creep * r1 ** 3 / 3.0, "closed", z,
                    lambda r1=r1: [("trace", sv.shoot_tangent(r1, i, dense=True)),
                                   ("line", (r1, 0.0, z))]))
    uppers = []
    for R_H in _roots(lambda x: sv.critical(sv.shoot_open(x, stop=i), i), _open_grid()):
        uppers.append(("open", R_H, sv.shoot_open(R_H, stop=i),
                       lambda R_H=R_H: sv.shoot_open(R_H, stop=i, dense=True)))
    above = h_grid[h_grid > z]
    for h_a in _roots(lambda x: sv.critical(sv.shoot_closed(x, stop=i), i), above):
        uppers.append(("closed", h_a, sv.shoot_closed(h_a, stop=i),
                       lambda h_a=h_a: sv.shoot_closed(h_a, stop=i, dense=True)))
    for kind, end, up, dense_up in uppers:
        r2 = up.end[0]
        for r1, E_L in lower:
            if r2 <= r1:
                E = up.E + q_creep * (r1 ** 3 - r2 ** 3) / 3.0 + E_L
                out.append((E, kind, end,
                            lambda r1=r1, r2=r2, dense_up=dense_up: [
                                ("trace", sv.shoot_tangent(r1, i, dense=True)),
                                ("line", (r1, r2, z)), ("trace", dense_up())]))
    return out
