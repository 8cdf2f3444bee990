"""Figures drawn from the saved maps and profiles of cases: one panel per case ("cases"), the
paper's Fig. 2 (occurrence maps) and Fig. 5b (R_h in the bulk)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import (OCC_CMAP, OCC_LABEL, FigureSlot, case_label, draw_interfaces,
                     draw_occurrence, draw_profile, extent, figure_slot, fmt, lam_value, mirror,
                     occ_norm, pyplot, same_value, save_png)

#: The paper's Fig. 2 grid (P~ = 1).
FIG2_H = (0.48, 0.55, 0.77, 0.88, 1.10)
FIG2_G = (0.01, 1.0, 100.0)
#: Fig. 2's panels: each this wide (inches), rows this far apart (inches, on average).
FIG2_PANEL_IN, FIG2_ROW_GAP_IN = 3.6, 0.3
#: Fig. 5b: H/R and the three lam.
FIG5B_H = 0.55
FIG5B_LAM = (0.25, 0.5, math.inf)


def select_cases(cases, summary):
    return cases


#: The case panel (13 x 5.2 in): the map's box and the profile's, as figure fractions (left,
#: right, bottom); their top is PANEL_TOP_IN below the figure's top, and a line lower for
#: each line the title adds (a stack of layers).
PANEL_SIZE = (13, 5.2)
PANEL_MAP = (0.0432, 0.6210)
PANEL_PROFILE = (0.7341, 0.9968)
PANEL_BOTTOM = 0.0914
PANEL_TOP_IN, PANEL_LINE_IN = 0.55, 0.194


def draw_cases(cases, out_dir: Path) -> list:
    """One PNG per case (case_NNN.png), each cell's kind drawn on one figure of this process
    (common.figure_slot), cleared and drawn again per case: matplotlib's text metrics and
    glyphs are computed once for the scenario, not once per case."""
    paths = []
    for stem, arr in cases:
        if arr["meta"].get("geometry") == "linear":   # x, not r: nothing mirrored
            from .linear import draw_case

            paths.append(draw_case(stem, arr, out_dir, figure_slot((11, 6))))
        else:
            paths.append(draw_case_panel(stem, arr, out_dir, figure_slot(PANEL_SIZE, None)))
    return paths


def draw_case_panel(stem: str, arr: dict, out_dir: Path, slot=None) -> Path:
    """A disk case: the mirrored occurrence map and the profile R_h(h) with the continuum
    narrow band, as case_STEM.png.

    The panel's layout is fixed (PANEL_*: what constrained layout gives a one-line title),
    so a panel is drawn once, not laid out first: a third of the time.

    Args:
        slot: a FigureSlot of size PANEL_SIZE without a layout engine to draw on (one of its
            own if None).
    """
    own = slot is None
    slot = FigureSlot(PANEL_SIZE, None) if own else slot
    try:
        meta = arr["meta"]
        fig = slot.fig
        title = f"case {stem}: {case_label(meta)}"
        top = 1.0 - (PANEL_TOP_IN + PANEL_LINE_IN * title.count("\n")) / PANEL_SIZE[1]
        ax0, ax1 = slot.axes_at(*[(lo, PANEL_BOTTOM, hi - lo, top - PANEL_BOTTOM)
                                  for lo, hi in (PANEL_MAP, PANEL_PROFILE)])
        occ = arr.get("occurrence")
        im = draw_occurrence(ax0, arr, occ_norm(1.0 if occ is None else float(occ.max())))
        if im is not None:
            # An inset in axes coordinates follows the box left after aspect="equal", so the
            # bar is as tall as the map (a plain colorbar would span the whole panel height).
            fig.colorbar(im, cax=ax0.inset_axes([1.015, 0.0, 0.025, 1.0]), label=OCC_LABEL)
        # y=1.0: where matplotlib puts a title over axes whose ticks and labels are all
        # below (so these never move it), given, so that drawing does not measure the axes
        # again to find it (a fifth of a panel's drawing)
        ax0.set_title("occurrence probability P(r, h), mirrored section", y=1.0)
        draw_interfaces(ax0, meta, label=False)
        drew = draw_profile(ax1, arr, meta)
        draw_interfaces(ax1, meta)
        if not drew:
            ax1.text(0.5, 0.5, "no $R_h$ defined\n(omega not accumulated\nor no open band)",
                     ha="center", va="center", transform=ax1.transAxes)
        ax1.set_xlim(0.0, max(1.05, float(arr["r_over_R"][-1])))
        ax1.set_ylim(0.0, float(arr["h_over_R"][-1]) * 1.02)
        ax1.set_xlabel(r"$R_h/R$")
        ax1.set_ylabel("h/R")
        ax1.set_title(r"shear-zone centre $R_h(h)$", y=1.0)
        ax1.grid(alpha=0.3)
        ax1.legend(loc="best", fontsize=9)
        fig.suptitle(title, y=0.992, va="top")
        return slot.save(out_dir / f"case_{stem}.png")
    finally:
        if own:
            slot.close()


def _find(cases, H=None, g=None, lam=None, P=None):
    """Cases matching every given control (P = 1 preferred over P missing)."""
    hits = []
    for stem, arr in cases:
        m = arr["meta"]
        if H is not None and not same_value(m["H_over_R"], H):
            continue
        if g is not None and not same_value(m.get("g"), g):
            continue
        if lam is not None and not same_value(lam_value(m["lam"]), lam):
            continue
        if P is not None and m.get("P") is not None and not same_value(m["P"], P):
            continue
        hits.append((stem, arr))
    if P is not None:
        hits.sort(key=lambda sa: sa[1]["meta"].get("P") is None)
    return hits


def select_fig2(cases, summary):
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


def draw_fig2(grid, out_dir: Path) -> list:
    """The grid of occurrence maps on a fixed layout (inches: each panel FIG2_PANEL_IN wide
    and as tall as its map, aspect "equal"), drawn once rather than laid out first."""
    vmax = max(float(a["occurrence"].max()) for _, a in grid.values())
    norm = occ_norm(vmax)
    rows = FIG2_H[::-1]             # the paper: H grows from the bottom row to the top row
    r_max = max(float(a["r_over_R"][-1]) for _, a in grid.values())
    h_tops = [float(grid[H, FIG2_G[0]][1]["h_over_R"][-1]) for H in rows]
    dh = 1.0 / float(grid[rows[0], FIG2_G[0]][1]["meta"]["R_over_d"])
    # aspect="equal": the figure is sized so that the panels fill it
    scale = FIG2_PANEL_IN / (2 * r_max + dh)
    maps_in = scale * sum(h + dh for h in h_tops)
    n = len(rows)
    width, height = 13.0, maps_in + FIG2_ROW_GAP_IN * n + 1.2
    left, top, bottom, col_gap = 1.12, 0.72, 0.48, 0.1
    row_gap = FIG2_ROW_GAP_IN * n / max(n - 1, 1)
    right = left + len(FIG2_G) * FIG2_PANEL_IN + (len(FIG2_G) - 1) * col_gap
    fig = pyplot().figure(figsize=(width, height))
    gs = fig.add_gridspec(n, len(FIG2_G), left=left / width, right=right / width,
                          bottom=bottom / height, top=1.0 - top / height,
                          height_ratios=[h + dh for h in h_tops],
                          hspace=row_gap / (maps_in / n), wspace=col_gap / FIG2_PANEL_IN)
    axes = gs.subplots(sharex=True, squeeze=False)
    im = None
    for i, H in enumerate(rows):
        for k, g in enumerate(FIG2_G):
            ax = axes[i, k]
            im = draw_occurrence(ax, grid[H, g][1], norm, labels=False)
            ax.set_xlim(-r_max, r_max)
            if i == 0:
                ax.set_title(rf"$\tilde g$ = {g:g}", fontsize=13, y=1.0)    # as the panel's
            if k == 0:
                ax.set_ylabel(f"H/R = {H:g}\n\nh/R", fontsize=11)
            else:
                ax.tick_params(labelleft=False)
            if i == len(rows) - 1:
                ax.set_xlabel("r/R")
    bar_h = 0.6 * (1.0 - (top + bottom) / height)
    cax = fig.add_axes([(right + 0.15) / width, 0.5 - bar_h / 2 + (bottom - top) / (2 * height),
                        0.16 / width, bar_h])
    fig.colorbar(im, cax=cax, label=OCC_LABEL)
    fig.suptitle(r"Fig. 2: occurrence probability of the shear band, $\tilde P$ = 1",
                 fontsize=14, y=1.0 - 0.08 / height, va="top")
    return [save_png(fig, out_dir / "fig2.png")]


def select_fig5b(cases, summary):
    picked, missing = [], []
    for lam in FIG5B_LAM:
        hit = [sa for sa in _find(cases, H=FIG5B_H, lam=lam) if "R_h" in sa[1]]
        if hit:
            picked.append((lam, hit[0]))
        else:
            missing.append(fmt(lam).replace("∞", "inf"))
    if missing:
        raise ValueError(f"fig5b needs H/R={FIG5B_H:g} cases (with omega) at lam 0.25, 0.5, inf;"
                         f" missing lam {', '.join(missing)}")
    return picked


def draw_fig5b(picked, out_dir: Path) -> list:
    fig, ax = pyplot().subplots(figsize=(8.5, 7), layout="constrained")
    for i, (lam, (stem, arr)) in enumerate(picked):
        draw_profile(ax, arr, arr["meta"], color=f"C{i}", label=f"λ = {fmt(lam)}",
                      narrow_label=f"λ = {fmt(lam)}, narrow band (continuum)")
    ax.set_xlabel(r"$R_h/R$")
    ax.set_ylabel("h/R")
    ax.set_ylim(0.0, FIG5B_H * 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="upper left")
    ax.set_title(f"Fig. 5b: shear-zone centre in the bulk, H/R = {FIG5B_H:g}\n"
                 "solid: fluctuating band ± stderr, dashed: continuum narrow band")
    return [save_png(fig, out_dir / "fig5b.png")]
