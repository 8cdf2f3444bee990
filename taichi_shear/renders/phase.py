"""Figures drawn from summary.json alone: the paper's Fig. 3 (phase maps over (g~, H/R) with
the open/closed line) and Fig. 4 (top-surface characteristics against g~, lam and H)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import halo, same_value, estimate_of, fmt, lam_value, save_png, pyplot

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


#: The lids whose open/closed thresholds Fig. 3a draws from refined transitions, as multiples
#: of the maps' P~ (the paper: "the dotted lines represent the same threshold for other values
#: of P_ext"; which values it does not say).
FIG3_OTHER_LIDS = (0.25, 4.0)


def _threshold_lines(summary, P_main, gs):
    """{P~: (g~, H*/R)} from the run's refined transitions: H* depends on g~ and P~ only
    through lam = g~/P~, so one set of transitions gives the threshold under every lid; drawn
    where g~/P~ lies inside the refined lam (no extrapolation). {} without transitions."""
    lams = [t for t in (summary.get("transitions") or {}).get("lams", [])
            if isinstance(t, dict) and (t.get("H_star") or {}).get("value") is not None]
    pts = sorted((lam_value(t["lam"]), t["H_star"]["value"]) for t in lams)
    pts = [(lam, h) for lam, h in pts if 0 < lam < math.inf]
    if len(pts) < 2:
        return {}
    x = np.log([lam for lam, _ in pts])
    y = np.array([h for _, h in pts])
    g = np.geomspace(min(gs), max(gs), 200)
    out = {}
    for P in (P_main, *(f * P_main for f in FIG3_OTHER_LIDS)):
        lx = np.log(g / P)
        keep = (lx >= x[0]) & (lx <= x[-1])
        if keep.sum() >= 2:
            out[P] = (g[keep], np.interp(lx[keep], x, y))
    return out


def _draw_thresholds(ax, refined, line, Ps, P_main):
    """Fig. 3's open/closed lines: dashed under the maps' lid, dotted under the others; from
    the refined transitions when the run has them, else from the grid's cases (line(P))."""
    lines = refined or {P: line(P) for P in Ps}
    main = next(((gl, Hl) for P, (gl, Hl) in lines.items() if same_value(P, P_main)), None)
    for P, (gl, Hl) in lines.items():
        if not np.isfinite(Hl).any():
            continue
        main_lid = same_value(P, P_main)
        ax.plot(gl, Hl, "k--" if main_lid else "k:", lw=1.6, path_effects=halo(),
                label=rf"open/closed, $\tilde P$ = {P:g}")
        if not main_lid:
            # each dotted line says its lid where it lies farthest from the dashed one: the
            # lines meet where H* saturates (both ends of g~), so labels there would overlap
            ok = np.flatnonzero(np.isfinite(Hl))
            at, up = ok[-1], True
            if main is not None and np.isfinite(main[1]).sum() >= 2:
                finite = np.isfinite(main[1])
                gap = Hl[ok] - np.interp(np.log(gl[ok]), np.log(main[0][finite]),
                                         main[1][finite])
                at, up = ok[int(np.argmax(np.abs(gap)))], bool(gap[np.argmax(np.abs(gap))] >= 0)
            ax.annotate(rf"$\tilde P$={P:g}", (gl[at], Hl[at]), xytext=(-8, 6 if up else -11),
                        textcoords="offset points", fontsize=7, path_effects=halo())


def select_fig3(cases, summary):
    rows = [c for c in _summary_cases(summary) if c.get("g") is not None and c["g"] > 0
            and c.get("P") is not None]
    Ps = sorted({float(c["P"]) for c in rows})
    # The paper's maps are at P~ = 1; other P~ only add their transition lines (dotted).
    P_main = 1.0 if any(same_value(p, 1.0) for p in Ps) else (
        max(Ps, key=lambda p: sum(same_value(c["P"], p) for c in rows)) if Ps else None)
    main = [c for c in rows if P_main is not None and same_value(c["P"], P_main)]
    gs = sorted({float(c["g"]) for c in main})
    Hs = sorted({float(c["H_over_R"]) for c in main})
    if len(gs) < 2 or len(Hs) < 2:
        raise ValueError("fig3 needs cases at >= 2 values of g~ (> 0) and >= 2 values of H/R "
                         f"at one P~ (got g~ = {gs}, H/R = {Hs} at P~ = {P_main})")
    return rows, Ps, P_main, main, gs, Hs, summary.get("transitions")


def draw_fig3(sel, out_dir: Path) -> list:
    rows, Ps, P_main, main, gs, Hs, transitions = sel
    keys = ("R_H_over_R", "W_H_over_R", "Omega_H0")
    maps = {k: np.full((len(Hs), len(gs)), np.nan) for k in keys}
    for c in main:
        i, j = Hs.index(float(c["H_over_R"])), gs.index(float(c["g"]))
        for k in keys:
            maps[k][i, j] = estimate_of(c.get(k))[0]
    maps["Omega_H0"] = 1.0 - maps["Omega_H0"]

    def line(P):
        pts = [c for c in rows if same_value(c["P"], P)]
        g_line = sorted({float(c["g"]) for c in pts})
        H_line = [_transition([(float(c["H_over_R"]), c.get("fraction_open")) for c in pts
                               if same_value(c["g"], g)]) for g in g_line]
        return np.array(g_line), np.array(H_line)

    refined = _threshold_lines({"transitions": transitions}, P_main, gs)
    ge, He = _edges(gs, log=True), _edges(Hs)
    titles = ((r"a   $R_H/R$", "R_H_over_R", "viridis"),
              (r"b   $W_H/R$", "W_H_over_R", "plasma"),
              (r"c   $1 - \Omega_H(0)/\Omega$", "Omega_H0", "cividis"))
    fig, axes = pyplot().subplots(1, 3, figsize=(16, 5.2), layout="constrained", sharey=True)
    for ax, (title, key, cmap) in zip(axes, titles):
        data = np.ma.masked_invalid(maps[key])
        cm = pyplot().get_cmap(cmap).with_extremes(bad="0.85")
        mesh = ax.pcolormesh(ge, He, data, cmap=cm, shading="flat")
        fig.colorbar(mesh, ax=ax, label=title.split("   ")[1], shrink=0.9)
        _draw_thresholds(ax, refined, line, Ps, P_main)
        ax.set_xscale("log")
        ax.set_xlim(ge[0], ge[-1])
        ax.set_ylim(He[0], He[-1])
        ax.set_xlabel(r"$\tilde g$")
        ax.set_title(title)
    axes[0].set_ylabel("H/R")
    axes[0].legend(loc="upper left", fontsize=8, framealpha=0.8)
    others = (f"; dotted: the same threshold under other lids ({'refined transitions' if refined else 'grid'})"
              if (refined and len(refined) > 1) or len(Ps) > 1 else "")
    fig.suptitle(rf"Fig. 3: top-surface phase maps, $\tilde P$ = {P_main:g} "
                 f"(grey: undefined; dashed: half of the bands open{others})")
    return [save_png(fig, out_dir / "fig3.png")]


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
    from ..study.laws import MIN_OPEN_FRACTION

    v, e = zip(*[estimate_of(c.get(obs)) for c in rows]) if rows else ((), ())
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


def select_fig4(cases, summary):
    rows = _summary_cases(summary)
    if len(rows) < 2:
        raise ValueError(f"fig4 needs >= 2 cases in summary.json (got {len(rows)})")
    return [dict(c, _lam=lam_value(c["lam"])) for c in rows]


def draw_fig4(rows, out_dir: Path) -> list:
    fig, axes = pyplot().subplots(2, 2, figsize=(13, 10), layout="constrained")
    (ax_a, ax_b), (ax_d, ax_e) = axes
    by_H = _groups(rows, lambda c: float(c["H_over_R"]))
    Hcol = {H: pyplot().get_cmap("viridis")(i / max(1, len(by_H) - 1)) for i, H in enumerate(by_H)}
    markers = "osD^vP*X"
    Ps = sorted({float(c["P"]) for c in rows if c.get("P") is not None})

    # a: R_H vs g~ at fixed P~, colour = H, marker = P~
    any_a = False
    for H, grp in by_H.items():
        for m, P in enumerate(Ps):
            sel = [c for c in grp if c.get("g") is not None and c["g"] > 0
                   and same_value(c.get("P"), P)]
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
            col = pyplot().get_cmap("plasma")(0.85 * i / max(1, n - 1))
            by_g = _groups(grp, lambda c: -1.0 if c.get("g") is None else float(c["g"]))
            for k, (g, sub) in enumerate(by_g.items()):
                any_p |= _errline(ax, [c["H_over_R"] for c in sub], sub, obs, color=col,
                                  lw=1.0 + 1.2 * k, label=f"λ = {fmt(lam)}" if k == 0 else None)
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
    return [save_png(fig, out_dir / "fig4.png")]
