"""Figures of the fitted laws (the paper's Fig. 4c-f), drawn from summary.json and fits.json.

    fig4c_collapse  (1 - R_H/R)/f(lam) vs H/R with (H/R)^(5/2); inset: f(lam) vs ln lam.
    fig4d_width     W_H/R vs H/R per lam (left out of the fit: open symbols); inset: the
                    collapse W_H/(R f_W(lam)) with the fitted (H/R)^beta, f_W the width law's
                    own logistic.
    fig4e_axial     Omega_H(0)/Omega vs H/R per lam (the refined transition rows where the run
                    has them); inset: H_c(lam) vs ln lam with its intervals.
    fig4f_collapse  Omega_H(0)/Omega vs H~ = f(lam)(H - H_c)/R on a log axis, as in the
                    paper, with the fitted exp[-(H~/sigma)^alpha]; a row without an open band
                    is drawn at its 95 % upper bound (a down triangle).

Nothing here imports taichi. Each figure is drawn only if the fit it needs succeeded.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from matplotlib import ticker

from ..results import read_summary
from .common import same_value, estimate_of, fmt, lam_value, save_png, pyplot

__all__ = ["render_fits", "draw_fits"]


def _key_lookup(d: dict, lam: float):
    """Value of a dict keyed by str(lam) ("inf", "0.25", "1", ...) at lam; None if absent."""
    for k, v in (d or {}).items():
        try:
            if same_value(lam_value(k if k == "inf" else float(k)), lam):
                return v
        except (TypeError, ValueError):
            continue
    return None


def _plain_log_ticks(ax, which="xy"):
    """Decimal tick labels (0.5, not 5x10^-1); minor ones only on ranges under a decade."""
    axes = {"x": (ax.xaxis, ax.get_xlim()), "y": (ax.yaxis, ax.get_ylim())}
    for name in which:
        axis, lim = axes[name]
        axis.set_major_formatter(ticker.FormatStrFormatter("%g"))
        short = lim[0] > 0 and lim[1] / lim[0] < 10.0
        axis.set_minor_formatter(ticker.FormatStrFormatter("%g") if short
                                 else ticker.NullFormatter())


def _lam_colours(lams):
    ls = sorted(set(lams))
    cmap = pyplot().get_cmap("plasma")
    return {l: cmap(0.85 * i / max(1, len(ls) - 1)) for i, l in enumerate(ls)}


def _ln_lam_axis(ins, lams, curve=None):
    """x positions of lam on a ln-lam inset axis (inf to the right of the finite ones, 0 to
    the left) and the axis' ticks; curve(lam array) is drawn over the finite range."""
    finite = sorted(l for l in set(lams) if 0 < l < math.inf) or [1.0]
    lo, hi = math.log(finite[0]) - 2.0, math.log(finite[-1]) + 2.0
    x_inf = hi + 1.5
    if curve is not None:
        ll = np.linspace(lo, hi, 200)
        ins.plot(ll, curve(np.exp(ll)), "k-", lw=1.2)
    # ticks at whole multiples of a step that gives ~5 of them over the finite range (set
    # here, not read from the axis: with nothing drawn yet it would still be 0 ... 1)
    step = max(1, round((hi - lo) / 5))
    ticks = [float(t) for t in range(math.ceil(lo / step) * step, math.floor(hi) + 1, step)]
    if any(math.isinf(l) for l in lams):
        ins.set_xticks(ticks + [x_inf], [f"{t:g}" for t in ticks] + ["∞"])
    else:
        ins.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ins.set_xlim(lo - 0.5, x_inf + 0.7)
    ins.set_xlabel("ln λ", fontsize=9)
    ins.tick_params(labelsize=8)
    return lambda l: x_inf if math.isinf(l) else (lo if l == 0 else math.log(l))


def _open_points(rows, obs, min_open):
    out = []
    for c in rows:
        v, e = estimate_of(c.get(obs))
        fo = c.get("fraction_open")
        if math.isfinite(v) and v > 0 and (fo is None or fo >= min_open):
            out.append((c, v, e))
    return out


# --------------------------------------------------------------------------------------------
# Fig. 4c: position
# --------------------------------------------------------------------------------------------

def _fig4c(rows, fits, out_dir):
    from ..study.laws import MIN_OPEN_FRACTION, logistic_f

    p = fits["position"]["params"]
    a, b, c_ = p["a"], p["b"], p["c"]
    data = _open_points(rows, "R_H_over_R", MIN_OPEN_FRACTION)
    lams = [lam_value(c["lam"]) for c, _, _ in data]
    col = _lam_colours(lams)
    fig, ax = pyplot().subplots(figsize=(9, 7.5), layout="constrained")
    for l in sorted(set(lams)):
        sel = [(c, v, e) for (c, v, e), lv in zip(data, lams) if lv == l]
        f = logistic_f(l, a, b, c_)
        H = np.array([c["H_over_R"] for c, _, _ in sel])
        y = (1.0 - np.array([v for _, v, _ in sel])) / f
        e = np.nan_to_num(np.array([e for _, _, e in sel])) / f
        ok = y > 0
        ax.errorbar(H[ok], y[ok], yerr=e[ok], fmt="o", ms=5, capsize=2, color=col[l],
                    label=f"λ = {fmt(l)}")
    Hs = np.array([c["H_over_R"] for c, _, _ in data] or [0.1, 1.0])
    xx = np.geomspace(Hs.min() / 1.2, Hs.max() * 1.2, 100)
    ax.plot(xx, xx ** 2.5, "k--", label=r"$(H/R)^{5/2}$")
    ax.set(xscale="log", yscale="log", xlabel="H/R", ylabel=r"$(1 - R_H/R)\,/\,f(\lambda)$")
    ax.set_title(f"Fig. 4c: position law collapse; f(λ) = a + b/(1 + exp(−(ln λ + c))),\n"
                 f"a = {a:.3g}, b = {b:.3g}, c = {c_:.3g} (paper: 2.7, −1.7, 1.5)")
    ax.grid(alpha=0.3, which="both")
    _plain_log_ticks(ax)
    ax.legend(loc="upper left", fontsize=9)
    # inset: f(lam) vs ln lam (free per-lam values, if any, and the logistic); the data of a
    # collapse lie along the diagonal, so the lower-right corner is free
    ins = ax.inset_axes([0.6, 0.08, 0.37, 0.33])
    x_of = _ln_lam_axis(ins, lams, lambda x: logistic_f(x, a, b, c_))
    free = fits["position"].get("extra", {}).get("f_free_per_lambda", {})
    for l in sorted(set(lams)):
        fv = _key_lookup(free, l)
        if fv is not None:
            ins.errorbar([x_of(l)], [fv["value"]], yerr=[fv.get("stderr") or 0.0], fmt="o",
                         ms=4, color=col[l], capsize=2)
        else:
            ins.plot([x_of(l)], [logistic_f(l, a, b, c_)], "o", ms=4, color=col[l])
    if any(math.isinf(l) for l in lams):
        ins.axhline(a + b, color="0.5", lw=0.8, ls=":")
    ins.set_ylabel("f(λ)", fontsize=9)
    return save_png(fig, out_dir / "fig4c_collapse.png")


# --------------------------------------------------------------------------------------------
# Fig. 4d: width
# --------------------------------------------------------------------------------------------

def _width_kept(fits):
    """lam -> set of H/R of open cases the width fit left out (above kappa H*), rounded."""
    out = {}
    left = fits["width"].get("extra", {}).get("left_out", {}) or {}
    for key, hs in left.items():
        try:
            l = lam_value(key if key == "inf" else float(key))
        except (TypeError, ValueError):
            continue
        above = hs.get("above_cutoff", []) if isinstance(hs, dict) else (hs or [])
        out[l] = {round(float(h), 9) for h in above}
    return out


def _fig4d(rows, fits, out_dir):
    from ..study.laws import MIN_OPEN_FRACTION, logistic_f

    w = fits["width"]["params"]
    aW, bW, cW, beta = w["a_W"], w["b_W"], w["c_W"], w["beta"]
    data = _open_points(rows, "W_H_over_R", MIN_OPEN_FRACTION)
    lams = [lam_value(c["lam"]) for c, _, _ in data]
    col = _lam_colours(lams)
    left = _width_kept(fits)
    # the collapse (the paper's inset) is a panel of its own: inside it would cover points
    fig, (ax, ins) = pyplot().subplots(1, 2, figsize=(13, 6.5), layout="constrained",
                                       gridspec_kw={"width_ratios": [1.25, 1]})
    for l in sorted(set(lams)):
        sel = [(c, v, e) for (c, v, e), lv in zip(data, lams) if lv == l]
        H = np.array([c["H_over_R"] for c, _, _ in sel])
        W = np.array([v for _, v, _ in sel])
        e = np.nan_to_num(np.array([e for _, _, e in sel]))
        out = np.array([round(h, 9) in left.get(l, set()) for h in H], bool)
        fW = logistic_f(l, aW, bW, cW)
        ax.plot(H, W, "-", color=col[l], lw=0.8, alpha=0.6)
        ax.errorbar(H[~out], W[~out], yerr=e[~out], fmt="o", ms=5, capsize=2, color=col[l],
                    label=f"λ = {fmt(l)}")
        ax.plot(H[out], W[out], "o", ms=5, mfc="none", color=col[l])
        ins.plot(H[~out], W[~out] / fW, "o", ms=3.5, color=col[l])
        ins.plot(H[out], W[out] / fW, "o", ms=3.5, mfc="none", color=col[l])
    Hs = np.array([c["H_over_R"] for c, _, _ in data] or [0.1, 1.0])
    xx = np.geomspace(Hs.min() / 1.1, Hs.max() * 1.1, 100)
    ins.plot(xx, xx ** beta, "k--", lw=1.2)
    ins.set(xscale="log", yscale="log", xlabel="H/R", ylabel=r"$W_H/(R\,f_W(\lambda))$")
    ins.set_title(rf"inset of Fig. 4d: the collapse, with the fitted $(H/R)^{{{beta:.3g}}}$",
                  fontsize=10)
    ins.grid(alpha=0.3, which="both")
    for axis in (ins.xaxis, ins.yaxis):       # 0.1, 0.2, 0.3, 0.5, 1: readable, not crowded
        axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
        axis.set_major_formatter(ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(ticker.NullFormatter())
    ax.set(xscale="log", yscale="log", xlabel="H/R", ylabel=r"$W_H/R$")
    kappa = fits["width"].get("extra", {}).get("kappa")
    rule = (f"\nopen symbols: left out of the fit (H > {kappa:g} H*(λ), near the transition)"
            if kappa is not None else "")
    ax.set_title(r"Fig. 4d: width of the zone at the top, $W_H/R = f_W(\lambda)\,(H/R)^\beta$"
                 f"\nβ = {beta:.3g} (paper 2/3); its own logistic f_W: a_W = {aW:.3g}, "
                 f"b_W = {bW:.3g}, c_W = {cW:.3g}{rule}", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    _plain_log_ticks(ax)
    ax.legend(loc="upper left", fontsize=9)
    return save_png(fig, out_dir / "fig4d_width.png")


# --------------------------------------------------------------------------------------------
# Fig. 4e, 4f: axial angular velocity
# --------------------------------------------------------------------------------------------

def _axial_points(summary):
    """lam -> (H, k, N, source): the refined transition rows where the run has them, else the
    grid cases (k from the open fraction), sorted by H."""
    out = {}
    for t in (summary.get("transitions") or {}).get("lams", []):
        l = lam_value(t["lam"])
        out[l] = (np.array([r["H_over_R"] for r in t["rows"]], float),
                  np.array([r["n_open"] for r in t["rows"]], float),
                  np.array([r["n_bands"] for r in t["rows"]], float), "transitions")
    grid = {}
    for c in summary.get("cases", []):
        l = lam_value(c["lam"])
        if l in out or c.get("fraction_open") is None:
            continue
        n = float((c.get("bands_used") or c.get("bands") or 0) * (c.get("replicas") or 1))
        grid.setdefault(l, []).append((c["H_over_R"], c["fraction_open"] * n, n))
    for l, pts in grid.items():
        pts.sort()
        a = np.array(pts, float)
        out[l] = (a[:, 0], a[:, 1], a[:, 2], "grid")
    return out


def _fig4e(summary, fits, out_dir):
    ax_p = fits["axial"]["params"]
    Hc, Hc_iv = ax_p["H_c"], fits["axial"].get("intervals", {}).get("H_c", {})
    pts = _axial_points(summary)
    col = _lam_colours(pts)
    # the H_c(lam) "inset" is a panel of its own: inside the axes it would cover the curves
    fig, (ax, ins) = pyplot().subplots(1, 2, figsize=(12, 6.5), layout="constrained",
                                       gridspec_kw={"width_ratios": [2.3, 1]})
    for l in sorted(pts):
        H, k, n, src = pts[l]
        ax.plot(H, k / n, "o-", ms=4, lw=1.0, color=col[l],
                label=f"λ = {fmt(l)}" + (" (grid)" if src == "grid" else ""))
    ax.set(xlabel="H/R", ylabel=r"$\Omega_H(0)/\Omega$")
    ax.set_title("Fig. 4e: axial angular velocity at the top (= the fraction of open bands);\n"
                 "near each transition the rows are one lattice row (one grain) apart",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=9)
    fitted = [l for l in pts if _key_lookup(Hc, l) is not None]
    x_of = _ln_lam_axis(ins, fitted or [1.0])
    for l in fitted:
        v = _key_lookup(Hc, l)
        iv = _key_lookup(Hc_iv, l) or [v, v]
        ins.errorbar([x_of(l)], [v], yerr=[[v - iv[0]], [iv[1] - v]], fmt="o", ms=4,
                     capsize=2, color=col[l])
    ins.set_ylabel(r"$H_c/R$ (95 % interval)")
    ins.set_title(r"inset of Fig. 4e: cutoff height $H_c(\lambda)$", fontsize=10)
    ins.grid(alpha=0.3)
    return save_png(fig, out_dir / "fig4e_axial.png")


def _fig4f(summary, fits, out_dir):
    from ..study.laws import logistic_f

    p = fits["position"]["params"]
    ax_p = fits["axial"]["params"]
    alpha, sigma, Hc = ax_p["alpha"], ax_p["sigma"], ax_p["H_c"]
    pts = _axial_points(summary)
    col = _lam_colours(pts)
    fig, ax = pyplot().subplots(figsize=(9, 7), layout="constrained")
    xmax, ymin = sigma, 1.0
    for l in sorted(pts):
        hc = _key_lookup(Hc, l)
        if hc is None:
            continue
        H, k, n, src = pts[l]
        f = logistic_f(l, p["a"], p["b"], p["c"])
        x = f * (H - hc)
        on = x > 0
        seen = on & (k > 0)
        y = k / n
        ax.plot(x[seen], y[seen], "o", ms=5, color=col[l],
                label=f"λ = {fmt(l)}, $H_c/R$ = {hc:.3g}")
        zero = on & (k == 0)
        if zero.any():
            from ..study.transition import clopper_pearson   # the bound the finder stops on

            ub = np.array([clopper_pearson(0, int(m))[1] for m in n[zero]])
            ax.plot(x[zero], ub, "v", ms=5, color=col[l], mfc="none")
            ymin = min(ymin, float(ub.min()))
        if seen.any():
            xmax = max(xmax, float(x[seen].max()))
            ymin = min(ymin, float(y[seen].min()))
    xx = np.linspace(0.0, 1.15 * xmax, 300)
    ax.plot(xx, np.exp(-(xx / sigma) ** alpha), "k--", lw=1.5,
            label=rf"$\exp[-(\tilde H/\sigma)^\alpha]$, α = {alpha:.3g}, σ = {sigma:.3g}")
    ax.set_yscale("log")
    ax.set_ylim(max(ymin / 3, 1e-7), 1.5)
    ax.set_xlim(0, 1.15 * xmax)
    ax.set_xlabel(r"$\tilde H = f(\lambda)\,(H - H_c)/R$")
    ax.set_ylabel(r"$\Omega_H(0)/\Omega$")
    ax.set_title("Fig. 4f: decay of the axial angular velocity (paper: α ≈ 2.8);\n"
                 "▽: no open band counted, drawn at the 95 % upper bound")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower left", fontsize=9)
    return save_png(fig, out_dir / "fig4f_collapse.png")


def render_fits(run_dir, fits: dict, out_dir=None) -> list:
    """The figures of the fitted laws (module docstring).

    Args:
        run_dir: directory with summary.json.
        fits: dict as returned by laws.fit_laws (or read from fits.json).
        out_dir: where the PNGs go (default run_dir/renders).
    Returns:
        paths of the PNGs written; a law whose fit entry is missing or has "error" is skipped
        (4c and 4f also need the position fit).
    """
    run_dir = Path(run_dir)
    return draw_fits(read_summary(run_dir), fits,
                     run_dir / "renders" if out_dir is None else Path(out_dir))


def draw_fits(summary: dict, fits: dict, out_dir) -> list:
    """render_fits from a summary dict already read."""
    rows = list(summary.get("cases", []))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    def ok(name):
        entry = fits.get(name)
        return isinstance(entry, dict) and "error" not in entry and "params" in entry

    paths = []
    if ok("position"):
        paths.append(_fig4c(rows, fits, out_dir))
    if ok("width"):
        paths.append(_fig4d(rows, fits, out_dir))
    if ok("axial"):
        paths.append(_fig4e(summary, fits, out_dir))
        if ok("position"):
            paths.append(_fig4f(summary, fits, out_dir))
    return paths
