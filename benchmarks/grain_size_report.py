"""Figures and Markdown tables of the grain-size record (benchmarks/grain_size.py draws and
prints with these: renders/grain_size_width.png, renders/grain_size_transition.png, and
``python benchmarks/grain_size.py --tables``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: the study's grain sizes, as the axes label them
GRAIN_SIZES = (25, 50, 100, 200, 400)


def _rd_axis(ax):
    """A log R/d axis labelled at the study's grain sizes."""
    from matplotlib.ticker import NullFormatter, NullLocator

    ax.set_xscale("log")
    ax.set_xlim(20, 500)
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticks(list(GRAIN_SIZES), [str(v) for v in GRAIN_SIZES])


def draw(record, out_dir: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = record["width"]["per_series"]
    lams = ["0.01", "0.1", "1", "inf"]
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.6), sharey=True)
    for ax, lam in zip(axes, lams):
        items = [v for v in per.values() if v["lam"] == lam]
        cmap = plt.get_cmap("viridis")
        for i, v in enumerate(sorted(items, key=lambda v: v["H_over_R"])):
            col = cmap(i / max(1, len(items) - 1))
            p = v["points"]
            ax.errorbar(p["R_over_d"], p["W"], yerr=p["stderr"], fmt="o", color=col, ms=4,
                        capsize=2, label=f"H/R {v['H_over_R']:g}: γ = {v['fit']['gamma']:.3f}")
            x = np.geomspace(min(p["R_over_d"]), max(p["R_over_d"]), 50)
            ax.plot(x, v["fit"]["W_ref"] * (x / 100.0) ** v["fit"]["gamma"], "-", color=col,
                    lw=1)
        if items:
            # the directed polymer's slope, through the lowest series at R/d 100, shifted down
            low = min(items, key=lambda v: v["H_over_R"])["fit"]["W_ref"] * 0.7
            x = np.geomspace(25, 400, 10)
            ax.plot(x, low * (x / 100.0) ** (-1 / 3), "k:", lw=1, label="slope −1/3")
        _rd_axis(ax)
        ax.set_yscale("log")
        ax.set_title(f"λ = {'∞' if lam == 'inf' else lam}")
        ax.set_xlabel("R/d")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("W_H / R")
    pooled = record["width"]["pooled"]
    fig.suptitle(f"Width of the zone at the top against the grain size (points: H ≤ 0.8 H*; "
                 f"lines: W ∝ (R/d)^γ per series); pooled γ = {pooled['gamma']:.3f} "
                 f"[{pooled['interval'][0]:.3f}, {pooled['interval'][1]:.3f}]", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_dir / "grain_size_width.png", dpi=110)
    plt.close(fig)

    table = record["constants"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4))
    ax = axes[0]
    for lam, mk in zip(lams, "osD^"):
        t = table.get(f"H_star[{lam}]")
        if not t:
            continue
        lo = [v - i[0] for v, i in zip(t["value"], t["interval"])]
        hi = [i[1] - v for v, i in zip(t["value"], t["interval"])]
        ax.errorbar(t["R_over_d"], t["value"], yerr=[lo, hi], fmt=mk + "-", capsize=3,
                    label=f"λ = {'∞' if lam == 'inf' else lam}")
    _rd_axis(ax)
    ax.set_xlabel("R/d"), ax.set_ylabel("H*/R (open fraction ½, 95 %)")
    ax.set_title("The transition against the grain size")
    ax.legend(fontsize=8), ax.grid(True, which="both", alpha=0.3)
    ax = axes[1]
    for name, mk in (("sigma", "o"),):
        t = table.get(name)
        if t:
            lo = [v - i[0] for v, i in zip(t["value"], t["interval"])]
            hi = [i[1] - v for v, i in zip(t["value"], t["interval"])]
            ax.errorbar(t["R_over_d"], t["value"], yerr=[lo, hi], fmt=mk, capsize=3,
                        label="σ (axial law)")
    for lam, mk in zip(lams, "osD^"):
        t = table.get(f"decay_width[{lam}]")
        if t:
            ax.plot(t["R_over_d"], t["value"], mk + "--", ms=4, alpha=0.8,
                    label=f"decay 0.99 → floor, λ = {'∞' if lam == 'inf' else lam} (H/R)")
    t = table.get("decay_width[inf]")
    if t and 100 in t["R_over_d"]:
        g = pooled["gamma"]
        x = np.geomspace(25, 400, 20)
        ax.plot(x, t["value"][t["R_over_d"].index(100)] * (x / 100.0) ** g, "k-", lw=1,
                label=f"the width's slope (pooled γ = {g:.3f}), through λ = ∞ at R/d 100")
    _rd_axis(ax)
    ax.set_yscale("log")
    ax.set_xlabel("R/d")
    ax.set_title("The axial decay's scale against the zone's width")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "grain_size_transition.png", dpi=110)
    plt.close(fig)


def _iv(v, i, nd=3):
    return f"{v:.{nd}f} [{i[0]:.{nd}f}, {i[1]:.{nd}f}]"


def tables(record) -> str:
    """The record's results as Markdown tables (what grain_size.md quotes)."""
    lines = []
    rds = sorted(int(r) for r in record["runs"])
    lines += ["| R/d | " + " | ".join(map(str, rds)) + " |",
              "|---|" + "---|" * len(rds)]
    cons = record["constants"]
    names = ["a", "b", "c", "a_W", "b_W", "c_W", "beta", "alpha", "sigma"]
    names += sorted(k for k in cons if k.startswith("H_c["))
    names += sorted(k for k in cons if k.startswith("H_star["))
    for n in names:
        t = cons.get(n)
        if not t:
            continue
        cells = []
        for rd in rds:
            if rd in t["R_over_d"]:
                j = t["R_over_d"].index(rd)
                nd = 4 if n.startswith("H_star") else 3
                cells.append(_iv(t["value"][j], t["interval"][j], nd) if t["interval"][j]
                             else f"{t['value'][j]:.3f}")
            else:
                cells.append("")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines += ["", "| constant | slope per e-fold of R/d (95 %) | moves (one value rejected "
              "at 5 %)? | chi2 of one value, p |",
              "|---|---|---|---|"]
    for n in names + sorted(k for k in cons if k.startswith("f_free[")):
        tr = cons.get(n, {}).get("trend")
        if tr and "slope" in tr:
            sl = tr["slope"]
            lines.append(f"| {n} | {_iv(sl['value'], sl['interval'], 4)} | "
                         f"{'yes' if tr['moves'] else 'no'} | {tr['constant_chi2']:.1f}, "
                         f"{tr['constant_p']:.3g} |")
    lines += ["", "| H/R | lam | R/d | gamma (95 %) | chi2_red | windows of 3 R/d | "
              "local exponent at the top R/d (curvature) |", "|---|---|---|---|---|---|---|"]
    for v in record["width"]["per_series"].values():
        f = v["fit"]
        win = "; ".join(f"{int(w['R_over_d'][0])}-{int(w['R_over_d'][1])}: "
                        f"{_iv(w['gamma'], w['interval'])}"
                        for w in (v["sliding"] if isinstance(v["sliding"], list) else []))
        cur = v["curvature"]
        loc = (_iv(cur["local_exponent_at_max"]["value"],
                   cur["local_exponent_at_max"]["interval"]) if cur and "gamma" in cur else "")
        lines.append(f"| {v['H_over_R']:g} | {v['lam']} | {int(f['R_over_d'][0])}-"
                     f"{int(f['R_over_d'][1])} | {_iv(f['gamma'], f['interval'])} | "
                     f"{f['reduced_chi2']:.2f} | {win} | {loc} |")
    lines += ["", "| pooled over | gamma (95 %) | chi2_red | points | series |",
              "|---|---|---|---|---|"]
    w = record["width"]
    for fit in [w["pooled"]] + w["pooled_sliding"] + w["pooled_pairs"]:
        if "gamma" in fit:
            lines.append(f"| R/d {int(fit['R_over_d'][0])}-{int(fit['R_over_d'][1])} | "
                         f"{_iv(fit['gamma'], fit['interval'])} | {fit['reduced_chi2']:.2f} | "
                         f"{fit['n_points']} | {fit['n_series']} |")
    cur = w.get("pooled_curvature") or {}
    if "gamma" in cur:
        le = cur["local_exponent_at_max"]
        gam = cur["gamma"]
        lines.append(f"\npooled curvature: gamma(100) {_iv(gam['value'], gam['interval'])}, "
                     f"delta {_iv(cur['delta']['value'], cur['delta']['interval'], 4)} "
                     f"(drift significant: {cur['drift_significant']}), local exponent at R/d "
                     f"{le['R_over_d']:g}: {_iv(le['value'], le['interval'])}, -1/3 inside: "
                     f"{cur['target_in_local_interval']}; chi2_red {cur['reduced_chi2']:.2f}")
    fac = w["factors"]
    lines += ["", "| R/d | W(R/d)/W(100) (95 %) | (1 - R_H/R) factor (95 %) |", "|---|---|---|"]
    pf = record["position_factors"]["factors"]
    for j, rd in enumerate(fac["R_over_d"]):
        k = pf["R_over_d"].index(rd) if rd in pf["R_over_d"] else None
        lines.append(f"| {int(rd)} | {_iv(fac['factor'][j], fac['interval'][j])} | "
                     + (_iv(pf["factor"][k], pf["interval"][k]) if k is not None else "") + " |")
    lines.append(f"\nwidth factors: chi2_red {fac['reduced_chi2']:.2f} over {fac['n_points']} "
                 f"points, {fac['n_series']} series; position factors: chi2_red "
                 f"{pf['reduced_chi2']:.2f} over {pf['n_points']} points")
    lines += ["", "| scale | exponent in R/d (95 %) | chi2_red |", "|---|---|---|"]
    for n, v in record["scale_with_width"].items():
        fit = v.get("fit", v)
        if "gamma" in fit:
            lines.append(f"| {n} | {_iv(fit['gamma'], fit['interval'])} | "
                         f"{fit['reduced_chi2']:.2f} |")
    for cov in record.get("coverage", []):
        lines += ["", f"predict's coverage at R/d {cov['R_over_d']} ({cov['n_cases']} held-out "
                  "cases): share inside the 95 % prediction interval (fit interval), median "
                  "abs error", "", "| observable | n | with the dependence | without (the laws "
                  "at R/d 100) |", "|---|---|---|---|"]
        for name, w in cov["with_dependence"].items():
            o = cov["without"].get(name, {})
            lines.append(f"| {name} | {w['n']} | {100 * w['prediction']:.0f} % "
                         f"({100 * w['fit']:.0f} %), {w['median_abs_error']:.4f} | "
                         f"{100 * o.get('prediction', 0):.0f} % ({100 * o.get('fit', 0):.0f} %), "
                         f"{o.get('median_abs_error', 0):.4f} |")
    return "\n".join(lines)
