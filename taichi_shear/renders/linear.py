"""The linear cell's figures: the case panel (the occurrence map over both sides of the split,
x is a position, not a radius: nothing to mirror, and the zone's centre X_h and width W_h
against height, with the continuum narrow band, the vertical line x = 0), and the width law
"linear_law" (W_H/d against H/d per lam with the fitted A (H/d)^beta, from summary.json)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..study.linear_width import DPRM, MIN_HEIGHTS, fit_power_law, law_points
from .common import OCC_CMAP, OCC_LABEL, FigureSlot, fmt, lam_value, occ_norm, pyplot, save_png


def label(meta: dict) -> str:
    H_d = round(float(meta["H_over_R"]) * int(meta["R_over_d"]))
    parts = [f"linear cell, H/d = {H_d} (H/R = {meta['H_over_R']:g})"]
    if meta.get("g") is not None and meta.get("P") is not None:
        parts.append(rf"$\tilde g$ = {meta['g']:g}, $\tilde P$ = {meta['P']:g}")
    parts.append(f"λ = {fmt(lam_value(meta['lam']))}")
    parts.append(f"{meta['bands']} bands × {meta['replicas']} replicas")
    return ", ".join(parts)


def _extent(x, h):
    dx = x[1] - x[0] if x.size > 1 else 1.0
    dh = h[1] - h[0] if h.size > 1 else dx
    return [x[0] - dx / 2, x[-1] + dx / 2, -dh / 2, h[-1] + dh / 2]


def draw_case(stem: str, arr: dict, out_dir: Path, slot=None) -> Path:
    """One case: occurrence map P(x, h) and the profiles X_h, X_h ± W_h (lengths in d, the
    grains a user of the linear cell counts in).

    Args:
        slot: a common.FigureSlot of size (11, 6) to draw on (one of its own if None).
    """
    own = slot is None
    slot = FigureSlot((11, 6)) if own else slot
    try:
        return _draw_case(stem, arr, out_dir, slot)
    finally:
        if own:
            slot.close()


def _draw_case(stem, arr, out_dir, slot):
    meta = arr["meta"]
    Rd = float(meta["R_over_d"])
    x, h = arr["x_over_R"] * Rd, arr["h_over_R"] * Rd
    fig = slot.fig
    ax0, ax1 = slot.subplots(1, 2, gridspec_kw={"width_ratios": [1.3, 1]})
    occ = arr.get("occurrence")
    if occ is None:
        ax0.text(0.5, 0.5, "occurrence not accumulated", ha="center", va="center",
                 transform=ax0.transAxes)
    else:
        im = ax0.imshow(occ.T, origin="lower", extent=_extent(x, h), aspect="equal",
                        cmap=OCC_CMAP, norm=occ_norm(float(occ.max())), interpolation="nearest")
        fig.colorbar(im, cax=ax0.inset_axes([1.015, 0.0, 0.025, 1.0]), label=OCC_LABEL)
        # the lattice is made wide enough that no band reaches its edges: show the columns
        # any band crossed, symmetrically about the split, and say how wide the lattice is
        reach = float(np.abs(x[occ.sum(axis=1) > 0]).max(initial=0.0)) + 4.0
        ax0.set_xlim(-reach, reach)
    ax0.axvline(0.0, color="w", lw=0.6, ls=":")
    ax0.set_xlabel(f"x/d (split at 0, x < 0 slides; the lattice spans ±{x[-1]:g})")
    ax0.set_ylabel("h/d")
    ax0.set_title("occurrence probability P(x, h), every column a band crossed")
    if "X_h" in arr:
        X, W = arr["X_h"] * Rd, arr["W_h"] * Rd
        e = np.where(np.isfinite(arr["X_h_stderr"]), arr["X_h_stderr"], 0.0) * Rd
        ax1.plot(X, h, color="C0", lw=1.8, label=r"$X_h$ (fluctuating band)")
        ax1.fill_betweenx(h, X - e, X + e, where=np.isfinite(X), color="C0", alpha=0.3, lw=0)
        for sign in (-1, 1):
            ax1.plot(X + sign * W, h, color="C1", lw=1.0,
                     label=r"$X_h \pm W_h$" if sign < 0 else None)
        ok = np.isfinite(X)
        if ok.any():
            top = np.flatnonzero(ok)[-1]
            ax1.set_title(r"zone centre $X_h$ and width $W_h$" + f"\ntop: X_H = {X[top]:.2f} d,"
                          f" W_H = {W[top]:.2f} d", fontsize=11)
    else:
        ax1.text(0.5, 0.5, "no $X_h$ (omega not accumulated)", ha="center", va="center",
                 transform=ax1.transAxes)
    ax1.plot([0.0, 0.0], [0.0, h[-1]], "k--", lw=1.2, label="narrow band (continuum): x = 0")
    lim = max(4.0, float(np.nanmax(np.abs(np.r_[arr.get("X_h", np.zeros(1)) * Rd
                                                  + 2.0 * arr.get("W_h", np.zeros(1)) * Rd,
                                                  0.0]))))
    ax1.set_xlim(-lim, lim)
    ax1.set_ylim(0.0, h[-1] * 1.02)
    ax1.set_xlabel("x/d")
    ax1.set_ylabel("h/d")
    if not ax1.get_title():
        ax1.set_title(r"zone centre $X_h$ and width $W_h$")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"case {stem}: {label(meta)}")
    return slot.save(out_dir / f"case_{stem}.png")


def _lam(key: str) -> float:
    """A key of law_points ("inf" or str(float)) -> lam."""
    return math.inf if key == "inf" else float(key)


def select_law(summary):
    """The summary's linear cases grouped by lam (law_points), or ValueError unless every lam
    has MIN_HEIGHTS distinct heights: a lam with fewer could not be fitted, and a figure that
    drops it silently would hide that (counted from the heights alone, so validation's
    stand-ins, which have no W_H yet, are checked as the run will be)."""
    groups = law_points(summary)
    if not groups:
        raise ValueError("linear_law needs linear-cell cases (geometry: linear); this run has "
                         "none")
    short = [f"lam {fmt(_lam(k))} has H/d {', '.join(map(str, d['heights']))}"
             for k, d in groups.items() if len(d["heights"]) < MIN_HEIGHTS]
    if short:
        raise ValueError(f"linear_law needs >= {MIN_HEIGHTS} heights H/d per lam to fit "
                         f"W_H/d = A (H/d)^beta; {'; '.join(short)} (add H_over_R values)")
    return groups


def draw_law(groups, out_dir: Path) -> list:
    """W_H/d against H/d on log-log axes, per lam: the points with their jackknife errors and
    the fitted power law, beta and its 95 % interval in the legend; the slope 2/3 (a directed
    polymer's wandering) dashed for reference. A lam whose points cannot be fitted raises
    (the figure is not drawn, the run's numbers are kept)."""
    fits = {}
    for k, d in groups.items():
        try:
            fits[k] = fit_power_law(*(tuple(zip(*d["points"])) or ((), (), ())))
        except ValueError as err:
            raise ValueError(f"linear_law, lam {fmt(_lam(k))}: {err}") from None
    fig, ax = pyplot().subplots(figsize=(8.5, 6.5), layout="constrained")
    allH, allW, handles = [], [], []
    for i, (k, d) in enumerate(groups.items()):
        H, W, e = (np.array(v) for v in zip(*d["points"]))
        allH += list(H)
        allW += list(W)
        f, name = fits[k], fmt(_lam(k))
        lo, hi = f["interval95"]
        handles.append(ax.errorbar(H, W, yerr=e, fmt="o", ms=5, capsize=3, color=f"C{i}",
                                   label=f"λ = {name}: $W_H/d$ ± stderr (jackknife)"))
        hh = np.geomspace(H.min(), H.max(), 60)
        handles += ax.plot(hh, f["A"] * hh ** f["beta"], "-", lw=1.3, color=f"C{i}",
                           label=f"λ = {name} fit: β = {f['beta']:.3f} [{lo:.3f}, {hi:.3f}] "
                                 f"(95 %), A = {f['A']:.3g}, χ²/dof {f['chi2_per_dof']:.2f}")
    # through the geometric mean of all the points, so the reference sits among them
    H, W = np.array(allH), np.array(allW)
    hh = np.geomspace(H.min(), H.max(), 60)
    ref = np.exp(np.log(W).mean()) * (hh / np.exp(np.log(H).mean())) ** DPRM
    handles += ax.plot(hh, ref, "k--", lw=1.0,
                       label="slope 2/3 (directed polymer), for reference")
    ax.set(xscale="log", yscale="log", xlabel="H/d (layer height in grains)",
           ylabel=r"$W_H/d$ (zone width at the top, in grains)")
    from .laws import _plain_log_ticks

    _plain_log_ticks(ax)        # 10, 20, 50, not 10^1 (minor labels only under a decade)
    ax.tick_params(which="both", labelsize=9)
    ax.set_title(r"linear split-bottom cell: $W_H/d = A\,(H/d)^\beta$, weighted least squares"
                 "\nin logs; 95 % Student-t intervals, errors scaled by √(χ²/dof) when > 1",
                 fontsize=10)
    ax.grid(alpha=0.3, which="both")
    # each lam's points next to its fit (left to itself, matplotlib lists every line first)
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    return [save_png(fig, out_dir / "linear_law.png")]
