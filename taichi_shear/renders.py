"""Figures of a run, redrawn from its files on disk (never from a live simulation).

    from taichi_shear.renders import render_run
    render_run("runs/fig2")                    # figures named in scenario.yaml `renders`
    render_run("runs/fig2", figures=["fig2"])  # or by name, see FIGURES

Reads `summary.json` and `cases/NNN.npz` (see `results`), writes PNGs (and one GIF for
"animation") into `renders/`. Off-screen only: the Agg backend, no window is ever opened.
Nothing here imports taichi, so a run can be redrawn on any machine with numpy and matplotlib.

Figures (the paper's numbering):
    cases      one PNG per case: the mirrored occurrence map P(r, h) and the profile R_h(h)
               with the continuum narrow band.
    fig2       occurrence maps, rows H/R = 0.48 ... 1.10 (bottom to top), columns g~ = 0.01,
               1, 100, all at P~ = 1; one shared colour scale.
    fig3       phase maps over (g~, H/R) of R_H/R, W_H/R and 1 - Omega_H(0)/Omega with the
               open/closed transition (fraction of open bands = 1/2).
    fig4       R_H/R vs g~ and vs lam, W_H/R and Omega_H(0)/Omega vs H/R.
    fig5b      R_h(h) in the bulk for H/R = 0.55 at lam = 0.25, 0.5, inf.
    animation  GIF: each instantaneous band over the occurrence map accumulated so far.
    laws       the fitted laws, Fig. 4c-f (law_renders.py), fitted from summary.json.
The figures of the fitted laws (Fig. 4c-f) are law_renders.py's.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import colors  # noqa: E402
from matplotlib import patheffects  # noqa: E402

from .narrow import narrow_band  # noqa: E402
from .results import load_case, read_summary  # noqa: E402

__all__ = ["FIGURES", "render_run", "check_figures"]

FIGURES = ("cases", "fig2", "fig3", "fig4", "fig5b", "animation", "laws")

#: Matching tolerance for the controls a figure asks for (H/R, g~, P~, lam).
TOL = 1e-9
#: The paper's Fig. 2 grid (P~ = 1).
FIG2_H = (0.48, 0.55, 0.77, 0.88, 1.10)
FIG2_G = (0.01, 1.0, 100.0)
#: Fig. 5b: H/R and the three lam.
FIG5B_H = 0.55
FIG5B_LAM = (0.25, 0.5, math.inf)
#: Animation: at most this many frames (bands are subsampled evenly), frames per second.
MAX_FRAMES = 48
FPS = 10

DPI = 120
# Occurrence probabilities span ~1 near the split down to ~1/bands at the fringe of the zone:
# a square-root scale shows the fringe without saturating the core.
_OCC_GAMMA = 0.5
_OCC_CMAP = "magma"
_OCC_LABEL = "occurrence probability"
# A white halo keeps a thin line readable on any colour of a map.
_HALO = [patheffects.withStroke(linewidth=3.5, foreground="w")]


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

def _lam_value(lam) -> float:
    """lam as saved (float or "inf") -> float (math.inf for a free surface)."""
    if isinstance(lam, str):
        if lam.strip().lower() in ("inf", "+inf", "infinity"):
            return math.inf
        raise ValueError(f"lam must be a number or 'inf' (got {lam!r})")
    return float(lam)


def _close(a, b) -> bool:
    if a is None or b is None:
        return False
    a, b = float(a), float(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= TOL


def _fmt(x) -> str:
    if x is None:
        return "—"
    x = float(x)
    return "∞" if math.isinf(x) else f"{x:g}"


def _load_cases(run_dir: Path) -> list:
    """[(stem, arrays)] of every saved case, in file-name order."""
    return [(p.stem, load_case(p)) for p in sorted((run_dir / "cases").glob("*.npz"))]


def _estimate(obs):
    """(value, stderr) of a summary observable; NaN where it is null."""
    if obs is None:
        return math.nan, math.nan
    if isinstance(obs, dict):
        v = obs.get("value")
        e = obs.get("stderr")
        return (math.nan if v is None else float(v)), (math.nan if e is None else float(e))
    return float(obs), math.nan


@functools.lru_cache(maxsize=64)
def _narrow_profile(H_over_R: float, lam: float) -> np.ndarray:
    return narrow_band(H_over_R, lam).profile


def _case_label(meta: dict) -> str:
    lam = _lam_value(meta["lam"])
    parts = [f"H/R = {meta['H_over_R']:g}"]
    if meta.get("g") is not None:
        parts.append(rf"$\tilde g$ = {meta['g']:g}")
    if meta.get("P") is not None:
        parts.append(rf"$\tilde P$ = {meta['P']:g}")
    parts.append(f"λ = {_fmt(lam)}")
    parts.append(f"R/d = {meta['R_over_d']}")
    parts.append(f"{meta['bands']} bands × {meta['replicas']} replicas")
    return ", ".join(parts)


# --------------------------------------------------------------------------------------------
# Drawing helpers
# --------------------------------------------------------------------------------------------

def _mirror(occ: np.ndarray):
    """(n_r, n_h) map on r >= 0 -> (n_h, 2 n_r - 1) image on -r_max..r_max (row = height)."""
    return np.concatenate([occ[:0:-1], occ], axis=0).T


def _extent(arrays):
    r, h = arrays["r_over_R"], arrays["h_over_R"]
    dr = r[1] - r[0] if r.size > 1 else 1.0
    dh = h[1] - h[0] if h.size > 1 else dr
    return [-r[-1] - dr / 2, r[-1] + dr / 2, -dh / 2, h[-1] + dh / 2]


def _occ_norm(vmax: float):
    return colors.PowerNorm(gamma=_OCC_GAMMA, vmin=0.0, vmax=max(vmax, 1e-12))


def _draw_occurrence(ax, arrays, norm, labels=True):
    """Mirrored occurrence map on ax; returns the image (or None if not accumulated)."""
    if "occurrence" not in arrays:
        ax.text(0.5, 0.5, "occurrence not accumulated", ha="center", va="center",
                transform=ax.transAxes)
        return None
    im = ax.imshow(_mirror(arrays["occurrence"]), origin="lower", extent=_extent(arrays),
                   aspect="equal", cmap=_OCC_CMAP, norm=norm, interpolation="nearest")
    if labels:
        ax.set_xlabel("r/R")
        ax.set_ylabel("h/R")
    return im


def _png(fig, path: Path) -> Path:
    # Fixed metadata keeps the bytes of a redraw identical (no software/date stamp).
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return path


def _draw_profile(ax, arrays, meta, color="C0", label=None, narrow_label=None):
    """R_h(h) with its stderr band and the continuum narrow band (dashed)."""
    drew = False
    if "R_h" in arrays:
        h = arrays["h_over_R"]
        R, e = arrays["R_h"], arrays["R_h_stderr"]
        ax.plot(R, h, color=color, lw=1.8, label=label or r"$R_h$ (fluctuating band)")
        e0 = np.where(np.isfinite(e), e, 0.0)
        # R_h is a radius: an error band reaching past the axis is clipped at r = 0.
        ax.fill_betweenx(h, np.clip(R - e0, 0.0, None), R + e0, where=np.isfinite(R),
                         color=color, alpha=0.25, lw=0)
        drew = bool(np.isfinite(R).any())
    lam = _lam_value(meta["lam"])
    try:
        prof = _narrow_profile(float(meta["H_over_R"]), lam)
    except (ValueError, RuntimeError):   # no continuum band for these controls: draw none
        return drew
    ax.plot(prof[:, 0], prof[:, 1], ls="--", color=color if label else "k", lw=1.3,
            label=narrow_label or "narrow band (continuum)")
    return drew


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------

def _select_cases(cases, summary):
    return cases


def _fig_cases(cases, out_dir: Path) -> list:
    paths = []
    for stem, arr in cases:
        meta = arr["meta"]
        fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 5.2), layout="constrained",
                                       gridspec_kw={"width_ratios": [2.2, 1]})
        occ = arr.get("occurrence")
        im = _draw_occurrence(ax0, arr, _occ_norm(1.0 if occ is None else float(occ.max())))
        if im is not None:
            # An inset in axes coordinates follows the box left after aspect="equal", so the
            # bar is as tall as the map (a plain colorbar would span the whole panel height).
            fig.colorbar(im, cax=ax0.inset_axes([1.015, 0.0, 0.025, 1.0]), label=_OCC_LABEL)
        ax0.set_title("occurrence probability P(r, h), mirrored section")
        drew = _draw_profile(ax1, arr, meta)
        if not drew:
            ax1.text(0.5, 0.5, "no $R_h$ defined\n(omega not accumulated\nor no open band)",
                     ha="center", va="center", transform=ax1.transAxes)
        ax1.set_xlim(0.0, max(1.05, float(arr["r_over_R"][-1])))
        ax1.set_ylim(0.0, float(arr["h_over_R"][-1]) * 1.02)
        ax1.set_xlabel(r"$R_h/R$")
        ax1.set_ylabel("h/R")
        ax1.set_title(r"shear-zone centre $R_h(h)$")
        ax1.grid(alpha=0.3)
        ax1.legend(loc="best", fontsize=9)
        fig.suptitle(f"case {stem}: {_case_label(meta)}")
        paths.append(_png(fig, out_dir / f"case_{stem}.png"))
    return paths


def _find(cases, H=None, g=None, lam=None, P=None):
    """Cases matching every given control (P = 1 preferred over P missing)."""
    hits = []
    for stem, arr in cases:
        m = arr["meta"]
        if H is not None and not _close(m["H_over_R"], H):
            continue
        if g is not None and not _close(m.get("g"), g):
            continue
        if lam is not None and not _close(_lam_value(m["lam"]), lam):
            continue
        if P is not None and m.get("P") is not None and not _close(m["P"], P):
            continue
        hits.append((stem, arr))
    if P is not None:
        hits.sort(key=lambda sa: sa[1]["meta"].get("P") is None)
    return hits


def _select_fig2(cases, summary):
    grid, missing = {}, []
    for H in FIG2_H:
        for g in FIG2_G:
            hit = _find(cases, H=H, g=g, P=1.0)
            if hit and "occurrence" in hit[0][1]:
                grid[H, g] = hit[0]
            else:
                missing.append(f"({H:g}, {g:g})")
    if missing:
        raise ValueError("fig2 needs P~=1 cases with occurrence at (H/R, g~) in "
                         "{0.48, 0.55, 0.77, 0.88, 1.10} x {0.01, 1, 100}; missing: "
                         + ", ".join(missing))
    return grid


def _fig2(grid, out_dir: Path) -> list:
    vmax = max(float(a["occurrence"].max()) for _, a in grid.values())
    norm = _occ_norm(vmax)
    rows = FIG2_H[::-1]             # the paper: H grows from the bottom row to the top row
    r_max = max(float(a["r_over_R"][-1]) for _, a in grid.values())
    h_tops = [float(grid[H, FIG2_G[0]][1]["h_over_R"][-1]) for H in rows]
    dh = 1.0 / float(grid[rows[0], FIG2_G[0]][1]["meta"]["R_over_d"])
    # aspect="equal": size the figure so the panels fill it (panel ~3.6 in wide for 2 r_max).
    scale = 3.6 / (2 * r_max + dh)
    height = scale * sum(h + dh for h in h_tops) + 0.3 * len(rows) + 1.2
    fig, axes = plt.subplots(len(rows), len(FIG2_G), figsize=(13, height), layout="constrained",
                             sharex=True,
                             gridspec_kw={"height_ratios": [h + dh for h in h_tops]})
    im = None
    for i, H in enumerate(rows):
        for k, g in enumerate(FIG2_G):
            ax = axes[i, k]
            im = _draw_occurrence(ax, grid[H, g][1], norm, labels=False)
            ax.set_xlim(-r_max, r_max)
            if i == 0:
                ax.set_title(rf"$\tilde g$ = {g:g}", fontsize=13)
            if k == 0:
                ax.set_ylabel(f"H/R = {H:g}\n\nh/R", fontsize=11)
            else:
                ax.tick_params(labelleft=False)
            if i == len(rows) - 1:
                ax.set_xlabel("r/R")
    fig.colorbar(im, ax=axes, label=_OCC_LABEL, shrink=0.6, aspect=30)
    fig.suptitle(r"Fig. 2: occurrence probability of the shear band, $\tilde P$ = 1",
                 fontsize=14)
    return [_png(fig, out_dir / "fig2.png")]


def _summary_cases(summary) -> list:
    return list(summary.get("cases", []))


def _transition(points):
    """H/R where fraction_open falls through 1/2, from (H, fraction_open) pairs; NaN if never."""
    pts = sorted((h, f) for h, f in points if f is not None)
    for (h0, f0), (h1, f1) in zip(pts, pts[1:]):
        if f0 >= 0.5 > f1 or f0 > 0.5 >= f1:
            return h0 + (f0 - 0.5) * (h1 - h0) / (f0 - f1)
    return math.nan


def _edges(centres, log=False):
    c = np.log10(centres) if log else np.asarray(centres, float)
    if c.size == 1:
        e = np.array([c[0] - 0.5, c[0] + 0.5])
    else:
        mid = 0.5 * (c[1:] + c[:-1])
        e = np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
    return 10 ** e if log else e


def _select_fig3(cases, summary):
    rows = [c for c in _summary_cases(summary) if c.get("g") is not None and c["g"] > 0
            and c.get("P") is not None]
    Ps = sorted({float(c["P"]) for c in rows})
    # The paper's maps are at P~ = 1; other P~ only add their transition lines (dotted).
    P_main = 1.0 if any(_close(p, 1.0) for p in Ps) else (
        max(Ps, key=lambda p: sum(_close(c["P"], p) for c in rows)) if Ps else None)
    main = [c for c in rows if P_main is not None and _close(c["P"], P_main)]
    gs = sorted({float(c["g"]) for c in main})
    Hs = sorted({float(c["H_over_R"]) for c in main})
    if len(gs) < 2 or len(Hs) < 2:
        raise ValueError("fig3 needs cases at >= 2 values of g~ (> 0) and >= 2 values of H/R "
                         f"at one P~ (got g~ = {gs}, H/R = {Hs} at P~ = {P_main})")
    return rows, Ps, P_main, main, gs, Hs


def _fig3(sel, out_dir: Path) -> list:
    rows, Ps, P_main, main, gs, Hs = sel
    keys = ("R_H_over_R", "W_H_over_R", "Omega_H0")
    maps = {k: np.full((len(Hs), len(gs)), np.nan) for k in keys}
    for c in main:
        i, j = Hs.index(float(c["H_over_R"])), gs.index(float(c["g"]))
        for k in keys:
            maps[k][i, j] = _estimate(c.get(k))[0]
    maps["Omega_H0"] = 1.0 - maps["Omega_H0"]

    def line(P):
        pts = [c for c in rows if _close(c["P"], P)]
        g_line = sorted({float(c["g"]) for c in pts})
        H_line = [_transition([(float(c["H_over_R"]), c.get("fraction_open")) for c in pts
                               if _close(c["g"], g)]) for g in g_line]
        return np.array(g_line), np.array(H_line)

    ge, He = _edges(gs, log=True), _edges(Hs)
    titles = ((r"a   $R_H/R$", "R_H_over_R", "viridis"),
              (r"b   $W_H/R$", "W_H_over_R", "plasma"),
              (r"c   $1 - \Omega_H(0)/\Omega$", "Omega_H0", "cividis"))
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), layout="constrained", sharey=True)
    for ax, (title, key, cmap) in zip(axes, titles):
        data = np.ma.masked_invalid(maps[key])
        cm = plt.get_cmap(cmap).with_extremes(bad="0.85")
        mesh = ax.pcolormesh(ge, He, data, cmap=cm, shading="flat")
        fig.colorbar(mesh, ax=ax, label=title.split("   ")[1], shrink=0.9)
        gl, Hl = line(P_main)
        ax.plot(gl, Hl, "k--", lw=1.6, path_effects=_HALO,
                label=rf"open/closed, $\tilde P$ = {P_main:g}")
        for P in Ps:
            if not _close(P, P_main):
                gl, Hl = line(P)
                if np.isfinite(Hl).any():
                    ax.plot(gl, Hl, "k:", lw=1.6, path_effects=_HALO,
                            label=rf"open/closed, $\tilde P$ = {P:g}")
        ax.set_xscale("log")
        ax.set_xlim(ge[0], ge[-1])
        ax.set_ylim(He[0], He[-1])
        ax.set_xlabel(r"$\tilde g$")
        ax.set_title(title)
    axes[0].set_ylabel("H/R")
    axes[0].legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.suptitle(rf"Fig. 3: top-surface phase maps, $\tilde P$ = {P_main:g} "
                 "(grey: undefined; dashed: fraction of open bands = 1/2)")
    return [_png(fig, out_dir / "fig3.png")]


def _lam_axis(ax, lams):
    """Log axis for lam with 0 and inf drawn at the edges; returns lam -> x position."""
    finite = sorted(l for l in lams if 0 < l < math.inf)
    lo = finite[0] if finite else 1.0
    hi = finite[-1] if finite else 1.0
    x_inf, x_zero = 10.0 * hi, 0.1 * lo

    def pos(l):
        return x_inf if math.isinf(l) else (x_zero if l == 0 else l)

    ax.set_xscale("log")
    ticks = [10.0 ** k for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)]
    ticks = [t for t in ticks if lo / 1.01 <= t <= hi * 1.01] or [lo]
    labels = [f"{t:g}" for t in ticks]
    if any(math.isinf(l) for l in lams):
        ticks.append(x_inf)
        labels.append("∞")
        ax.axvline(math.sqrt(hi * x_inf), color="0.6", lw=0.8, ls=":")
    if any(l == 0 for l in lams):
        ticks.insert(0, x_zero)
        labels.insert(0, "0")
        ax.axvline(math.sqrt(lo * x_zero), color="0.6", lw=0.8, ls=":")
    ax.set_xticks(ticks, labels)
    ax.minorticks_off()
    return pos


def _groups(rows, key):
    out = {}
    for c in rows:
        out.setdefault(key(c), []).append(c)
    return dict(sorted(out.items()))


def _errline(ax, x, rows, obs, **kw):
    from .laws import MIN_OPEN_FRACTION

    v, e = zip(*[_estimate(c.get(obs)) for c in rows]) if rows else ((), ())
    x, v, e = np.array(x, float), np.array(v, float), np.array(e, float)
    if obs in ("R_H_over_R", "W_H_over_R"):
        # Position and width of an *open* zone: a handful of open bands in a closed zone give
        # a top-surface peak that is real but says nothing about the open branch (as in fits).
        fo = np.array([c.get("fraction_open", 1.0) for c in rows], float)
        v = np.where(fo >= MIN_OPEN_FRACTION, v, np.nan)
    order = np.argsort(x)
    x, v, e = x[order], v[order], e[order]
    ok = np.isfinite(v)
    if ok.any():
        ax.errorbar(x[ok], v[ok], yerr=np.where(np.isfinite(e[ok]), e[ok], 0.0), capsize=2,
                    marker=kw.pop("marker", "o"), ms=4, **kw)
    return bool(ok.any())


def _select_fig4(cases, summary):
    rows = _summary_cases(summary)
    if len(rows) < 2:
        raise ValueError(f"fig4 needs >= 2 cases in summary.json (got {len(rows)})")
    return [dict(c, _lam=_lam_value(c["lam"])) for c in rows]


def _fig4(rows, out_dir: Path) -> list:
    fig, axes = plt.subplots(2, 2, figsize=(13, 10), layout="constrained")
    (ax_a, ax_b), (ax_d, ax_e) = axes
    by_H = _groups(rows, lambda c: float(c["H_over_R"]))
    Hcol = {H: plt.get_cmap("viridis")(i / max(1, len(by_H) - 1)) for i, H in enumerate(by_H)}
    markers = "osD^vP*X"
    Ps = sorted({float(c["P"]) for c in rows if c.get("P") is not None})

    # a: R_H vs g~ at fixed P~, colour = H, marker = P~
    any_a = False
    for H, grp in by_H.items():
        for m, P in enumerate(Ps):
            sel = [c for c in grp if c.get("g") is not None and c["g"] > 0
                   and _close(c.get("P"), P)]
            if len(sel) >= 1:
                any_a |= _errline(ax_a, [c["g"] for c in sel], sel, "R_H_over_R",
                                  color=Hcol[H], marker=markers[m % len(markers)],
                                  label=rf"H/R = {H:g}, $\tilde P$ = {P:g}")
    ax_a.set_xscale("log")
    ax_a.set_xlabel(r"$\tilde g$")
    ax_a.set_title(r"a   $R_H/R$ vs $\tilde g$")

    # b: R_H vs lam, one line per H
    pos = _lam_axis(ax_b, [c["_lam"] for c in rows])
    any_b = False
    for H, grp in by_H.items():
        any_b |= _errline(ax_b, [pos(c["_lam"]) for c in grp], grp, "R_H_over_R",
                          color=Hcol[H], label=f"H/R = {H:g}")
    ax_b.set_xlabel("λ")
    ax_b.set_title(r"b   $R_H/R$ vs λ")
    for ax in (ax_a, ax_b):
        ax.set_ylabel(r"$R_H/R$")

    # d, e: W_H and Omega_H(0) vs H, one line per lam (thicker: larger g~ at that lam)
    by_lam = _groups(rows, lambda c: c["_lam"])
    n = len(by_lam)
    for ax, obs, title, ylab in ((ax_d, "W_H_over_R", r"d   $W_H/R$ vs H/R", r"$W_H/R$"),
                                 (ax_e, "Omega_H0", r"e   $\Omega_H(0)/\Omega$ vs H/R",
                                  r"$\Omega_H(0)/\Omega$")):
        any_p = False
        for i, (lam, grp) in enumerate(by_lam.items()):
            col = plt.get_cmap("plasma")(0.85 * i / max(1, n - 1))
            by_g = _groups(grp, lambda c: -1.0 if c.get("g") is None else float(c["g"]))
            for k, (g, sub) in enumerate(by_g.items()):
                any_p |= _errline(ax, [c["H_over_R"] for c in sub], sub, obs, color=col,
                                  lw=1.0 + 1.2 * k, label=f"λ = {_fmt(lam)}" if k == 0 else None)
        ax.set_xlabel("H/R")
        ax.set_ylabel(ylab)
        ax.set_title(title)
        if not any_p:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    if not any_a:
        ax_a.text(0.5, 0.5, r"no data (needs $\tilde g$ > 0 and $\tilde P$)", ha="center",
                  va="center", transform=ax_a.transAxes)
    if not any_b:
        ax_b.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax_b.transAxes)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, ncol=2 if len(ax.get_legend_handles_labels()[0]) > 6 else 1)
    fig.suptitle("Fig. 4: top-surface characteristics of the shear zone "
                 r"(a, b, d: open zones only; line width in d, e grows with $\tilde g$)")
    return [_png(fig, out_dir / "fig4.png")]


def _select_fig5b(cases, summary):
    picked, missing = [], []
    for lam in FIG5B_LAM:
        hit = [sa for sa in _find(cases, H=FIG5B_H, lam=lam) if "R_h" in sa[1]]
        if hit:
            picked.append((lam, hit[0]))
        else:
            missing.append(_fmt(lam).replace("∞", "inf"))
    if missing:
        raise ValueError(f"fig5b needs H/R={FIG5B_H:g} cases (with omega) at lam 0.25, 0.5, inf;"
                         f" missing lam {', '.join(missing)}")
    return picked


def _fig5b(picked, out_dir: Path) -> list:
    fig, ax = plt.subplots(figsize=(8.5, 7), layout="constrained")
    for i, (lam, (stem, arr)) in enumerate(picked):
        _draw_profile(ax, arr, arr["meta"], color=f"C{i}", label=f"λ = {_fmt(lam)}",
                      narrow_label=f"λ = {_fmt(lam)}, narrow band (continuum)")
    ax.set_xlabel(r"$R_h/R$")
    ax.set_ylabel("h/R")
    ax.set_ylim(0.0, FIG5B_H * 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="upper left")
    ax.set_title(f"Fig. 5b: shear-zone centre in the bulk, H/R = {FIG5B_H:g}\n"
                 "solid: fluctuating band ± stderr, dashed: continuum narrow band")
    return [_png(fig, out_dir / "fig5b.png")]


def _select_animation(cases, summary):
    hit = next(((s, a) for s, a in cases if "bands_sample" in a), None)
    if hit is None:
        raise ValueError("animation needs a case saved with bands_sample "
                         "(result.extra['bands_sample']); none of the run's cases has one")
    return hit


def _fig_animation(hit, out_dir: Path) -> list:
    import imageio.v3 as iio

    stem, arr = hit
    sample = arr["bands_sample"]
    R_over_d = int(arr["meta"]["R_over_d"])
    n_r, n_h = arr["r_over_R"].size, arr["h_over_R"].size
    K = sample.shape[0]
    frames_at = np.unique(np.linspace(0, K - 1, min(K, MAX_FRAMES)).round().astype(int))
    counts = np.zeros((n_r, n_h))
    ext = _extent(arr)
    # Size the frame to the section (aspect="equal") plus room for the title and labels.
    fig, ax = plt.subplots(figsize=(10, 8.2 * (ext[3] - ext[2]) / (ext[1] - ext[0]) + 1.8),
                           layout="constrained")
    norm = _occ_norm(1.0)
    im = ax.imshow(_mirror(counts), origin="lower", extent=ext, aspect="equal",
                   cmap=_OCC_CMAP, norm=norm, interpolation="nearest")
    fig.colorbar(im, cax=ax.inset_axes([1.015, 0.0, 0.02, 1.0]),
                 label=_OCC_LABEL + "\n(bands so far)")
    right, = ax.plot([], [], color="cyan", lw=2.0, label="instantaneous band")
    left, = ax.plot([], [], color="cyan", lw=2.0)
    ax.set_xlabel("r/R")
    ax.set_ylabel("h/R")
    ax.legend(loc="upper right", fontsize=9)
    title = ax.set_title("")
    frames = []
    nxt = 0
    for k in range(K):
        path = sample[k]
        path = path[path[:, 0] >= 0]
        counts[path[:, 0], path[:, 1]] += 1      # a path visits each node at most once
        if nxt < frames_at.size and k == frames_at[nxt]:
            nxt += 1
            im.set_data(_mirror(counts / (k + 1)))
            r, h = path[:, 0] / R_over_d, path[:, 1] / R_over_d
            right.set_data(r, h)
            left.set_data(-r, h)
            title.set_text(f"case {stem}: {_case_label(arr['meta'])}\nband {k + 1} of {K} "
                           "(replica 0)")
            fig.canvas.draw()
            frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    out = out_dir / "animation.gif"
    iio.imwrite(out, np.stack(frames), extension=".gif", duration=int(1000 / FPS), loop=0)
    return [out]


# name -> (select: picks the cases or raises ValueError saying what is missing, draw)
_FIGS = {"cases": (_select_cases, _fig_cases), "fig2": (_select_fig2, _fig2),
         "fig3": (_select_fig3, _fig3), "fig4": (_select_fig4, _fig4),
         "fig5b": (_select_fig5b, _fig5b), "animation": (_select_animation, _fig_animation),
         "laws": (lambda cases, summary: summary, lambda summary, out: _fig_laws(summary, out))}


def _fig_laws(summary, out_dir: Path) -> list:
    # fitted here from the summary (a run also writes them to fits.json: the same numbers)
    from .law_renders import draw_fits
    from .laws import fit_laws

    return draw_fits(summary, fit_laws(summary), out_dir)


def _figures_from_scenario(run_dir: Path):
    path = run_dir / "scenario.yaml"
    if not path.exists():
        return ["cases"]
    import yaml

    doc = yaml.safe_load(path.read_text()) or {}
    names = doc.get("renders") if isinstance(doc, dict) else None
    if names is None:
        return ["cases"]
    if isinstance(names, str):
        names = [names]
    return list(names)


def _check_names(names, allowed, what="figure"):
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ValueError(f"unknown {what} name(s) {', '.join(map(repr, bad))}; "
                         f"allowed: {', '.join(allowed)}")


def check_figures(names, cases, summary):
    """Run each figure's case selection only, drawing nothing (what validation checks).

    Args:
        names: figure names.
        cases: [(stem, arrays)] as `_load_cases` gives them; the selections read only each
            case's "meta" and which arrays it has, so stand-ins with those keys suffice.
        summary: the summary dict (the selections read the controls of its cases).
    Raises:
        ValueError: an unknown name, or the first figure whose cases are missing (which ones).
    """
    _check_names(names, FIGURES)
    for name in names:
        _FIGS[name][0](cases, summary)


def render_run(run_dir, out_dir=None, figures=None) -> list:
    """Draw a run's figures from its files.

    Args:
        run_dir: directory with summary.json and cases/NNN.npz.
        out_dir: where the files go (default run_dir/renders; created if needed).
        figures: names from FIGURES; None reads the list under `renders` in
            run_dir/scenario.yaml, or draws ["cases"] when there is none.
    Returns:
        list of pathlib.Path of the files written, in the order of `figures`.
    Raises:
        ValueError: an unknown figure name, or a figure whose cases are not in the run (the
            message says which cases it needs).
        FileNotFoundError: no summary.json in run_dir.
    """
    run_dir = Path(run_dir)
    names = _figures_from_scenario(run_dir) if figures is None else list(figures)
    _check_names(names, FIGURES)
    summary = read_summary(run_dir)
    cases = _load_cases(run_dir)
    out_dir = run_dir / "renders" if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # Every figure picks its cases first, so a missing case stops the call before any file
    # is written.
    selected = [(name, _FIGS[name][0](cases, summary)) for name in names]
    paths = []
    for name, sel in selected:
        paths += _FIGS[name][1](sel, out_dir)
    return paths
