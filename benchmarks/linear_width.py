"""The width of the linear cell's shear zone against the layer's height.

    python benchmarks/linear_width.py [--heights 10 20 ...] [--lams 0 inf] [--out benchmarks/linear_width]

With no curvature the zone's width can only come from the disorder, so W_H against H tests
the fluctuating-band model against the wandering of a directed polymer in a random medium,
W ~ H^(2/3). For each lam (0: a weightless layer under a lid, p uniform; inf: a free surface,
p = H - h; at both R drops out and only H/d matters) and each height H/d, one linear case
at the default P(mu_eff) (lognormal, CV 0.25, xi = 1.3 grains), 32 neighbours, its default
width (checked: no band may reach a side edge), R/d = 40 (H/R = H/d / 40; R does not enter at
these two lam). Each row records W_H/d and X_H/d with their jackknife stderr over replicas,
the same W_H from the first and the second half of the recorded bands (a drift between them
would mean the burn-in was too short), the bands that reached a side edge and the farthest
excursion from the split, and the cost. Then, per lam: the exponent of W_H/d = A (H/d)^beta by
least squares on log W against log H weighted by the jackknife errors (sigma of log W =
stderr / W), with its 95 % interval (Student t, n - 2 degrees of freedom, the errors scaled
up by sqrt(chi2/dof) when that exceeds 1).

Rows are appended to OUT.json and OUT.md as they finish; a rerun skips finished rows, so a
kill loses at most the row in progress. The figure (OUT.png) is drawn off-screen at the end.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import time
from pathlib import Path

#: Heights in grains: 1.6 decades, log-spaced by about sqrt(2) up to 226, then 400 (320 is left
#: out: its two rows would add about 8 minutes to the ~20 of the rest here).
HEIGHTS = (10, 14, 20, 28, 40, 56, 80, 113, 160, 226, 400)
LAMS = (0.0, math.inf)
R_OVER_D = 40
#: the exponents the measurement is compared with: a directed polymer's wandering, and the
#: disk's beta at the default P(mu_eff) (benchmarks/calibration.md)
DPRM = 2.0 / 3.0
DISK_BETA = 0.673   # the seed mean of the smoothed-peak calibration (0.664 with the raw argmax)
#: the upper decade, fitted alone: where the grain scale (a band is one grain wide) matters
#: less, if the local slope still drifts at the bottom of the range
UPPER_FROM = 40


def sampling_for(H_over_d: int) -> tuple:
    """(replicas, bands, burn_in per replica): a band costs about H/d, so fewer bands at the
    top heights, spread over more replicas (independent samples, and a jackknife error with
    more degrees of freedom, where a band takes longer to wander across the zone)."""
    if H_over_d <= 56:
        return 8, 1500, 300
    if H_over_d <= 113:
        return 8, 1000, 300
    return 16, 500, 300


def lam_key(lam: float):
    return "inf" if math.isinf(lam) else float(lam)


def measure(H_over_d: int, lam: float, seed: int = 1) -> dict:
    """One row: the case run in two halves, so W_H can be compared between them."""
    import numpy as np

    from taichi_shear import Case
    from taichi_shear.model.engine.band_engine import BandEngine
    from taichi_shear.model.linear import farthest_excursion, peak_center_width
    from taichi_shear.model.engine.runtime import init_taichi
    from taichi_shear.model.simulate import _result

    replicas, bands, burn_in = sampling_for(H_over_d)
    case = Case(H_over_R=H_over_d / R_OVER_D, lam=lam, R_over_d=R_OVER_D, geometry="linear",
                replicas=replicas, bands=bands, burn_in=burn_in, seed=seed,
                accumulate=("omega",))
    arch = init_taichi(case.arch, None)
    t0 = time.perf_counter()
    eng = BandEngine(case.lattice(), case.strengths(), case.replicas, case.bands, case.burn_in,
                     case.radius, case.seed, case.precision, want_occurrence=False,
                     want_omega=True)
    t1 = time.perf_counter()
    eng.advance(burn_in + bands // 2)
    half = eng.export()
    eng.advance(bands - bands // 2)
    full = eng.export()
    t2 = time.perf_counter()
    n1 = half["n_recorded"]
    second = dict(full, omega_halves=full["omega_halves"] - half["omega_halves"],
                  records_kind=full["records_kind"][:, n1:], records_end=full["records_end"][:, n1:],
                  records_cost=full["records_cost"][:, n1:], records_span=full["records_span"][:, n1:])
    res = [_result(case, out, t2 - t1, t1 - t0, arch, []) for out in (full, half, second)]
    r = res[0]
    in_d = lambda e: None if e is None else {  # noqa: E731
        "value": e.value * R_OVER_D, "stderr": None if e.stderr is None else e.stderr * R_OVER_D}
    lat = r.lattice
    # the disk's definition (peak, and the spread about it), for comparison
    X_peak, W_peak = peak_center_width(r.omega_halves, r.n_bands, lat, lat.j_top)
    return {"H_over_d": H_over_d, "lam": lam_key(lam), "H_over_R": case.H_over_R,
            "R_over_d": R_OVER_D, "stencil": case.stencil, "replicas": replicas,
            "bands": bands, "burn_in": burn_in, "half_width_over_d": lat.margin,
            "W_H_over_d": in_d(r.W_H), "X_H_over_d": in_d(r.X_H),
            "W_H_over_d_first_half": in_d(res[1].W_H), "W_H_over_d_second_half": in_d(res[2].W_H),
            "W_H_over_d_about_peak": in_d(W_peak), "X_H_over_d_peak": in_d(X_peak),
            "fraction_open": r.fractions["open"].value,
            "bands_at_side_edge": r.side_edge_bands,
            "farthest_excursion_over_d": farthest_excursion(r.records_span, lat.i_split),
            "nodes_settled": int(full["nodes_settled"]), "seconds": round(t2 - t1, 2),
            "setup_seconds": round(t1 - t0, 2)}


def fit_exponent(rows, key="W_H_over_d") -> dict | None:
    """W = A H^beta by weighted least squares in logs (taichi_shear.study.linear_width, the
    fit the `linear_law` render draws), with whether 2/3 and the disk's beta lie in beta's
    95 % interval; None with fewer than 3 usable rows."""
    from taichi_shear.study.linear_width import MIN_HEIGHTS, fit_power_law

    # a row without an error has no weight, and a zero width no logarithm
    pts = [(r["H_over_d"], r[key]["value"], r[key]["stderr"]) for r in rows
           if r.get(key) is not None and r[key]["stderr"] and r[key]["value"] > 0]
    if len(pts) < MIN_HEIGHTS:
        return None
    fit = fit_power_law(*zip(*pts))
    lo, hi = fit["interval95"]
    return {**fit, "dprm_2_3_inside": bool(lo <= DPRM <= hi),
            "disk_beta_inside": bool(lo <= DISK_BETA <= hi)}


def _fmt(e, d=2):
    if e is None:
        return "—"
    return f"{e['value']:.{d}f} ± {e['stderr']:.{d}f}" if e["stderr"] is not None \
        else f"{e['value']:.{d}f}"


HEADER = ("| λ | H/d | bands × replicas (burn-in) | W_H/d | first half | second half | X_H/d | "
          "W_H/d about the peak | X_H/d peak | edge bands | farthest (d) | half-width (d) | s |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")


def md_row(r) -> str:
    return (f"| {r['lam']} | {r['H_over_d']} | {r['bands']} × {r['replicas']} ({r['burn_in']}) | "
            f"{_fmt(r['W_H_over_d'])} | {_fmt(r['W_H_over_d_first_half'])} | "
            f"{_fmt(r['W_H_over_d_second_half'])} | {_fmt(r['X_H_over_d'])} | "
            f"{_fmt(r['W_H_over_d_about_peak'])} | {_fmt(r['X_H_over_d_peak'])} | "
            f"{r['bands_at_side_edge']} | {r['farthest_excursion_over_d']} | "
            f"{r['half_width_over_d']} | {r['seconds']:.1f} |\n")


def draw(rows, fits, path: Path, upper=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7.5, 5.5), layout="constrained")
    for k, lam in enumerate(sorted({r["lam"] for r in rows}, key=str)):
        sub = sorted((r for r in rows if r["lam"] == lam and r["W_H_over_d"]),
                     key=lambda r: r["H_over_d"])
        H = np.array([r["H_over_d"] for r in sub], dtype=float)
        W = np.array([r["W_H_over_d"]["value"] for r in sub])
        s = np.array([r["W_H_over_d"]["stderr"] or 0.0 for r in sub])
        name = "∞" if lam == "inf" else f"{lam:g}"
        ax.errorbar(H, W, yerr=s, fmt="o", color=f"C{k}", ms=4, capsize=2,
                    label=f"λ = {name}")
        fit = fits.get(str(lam))
        if fit:
            hh = np.geomspace(H.min(), H.max(), 50)
            lo, hi = fit["interval95"]
            ax.plot(hh, fit["A"] * hh ** fit["beta"], "-", color=f"C{k}", lw=1,
                    label=f"fit λ = {name}, 10-400: β = {fit['beta']:.3f} [{lo:.3f}, {hi:.3f}]")
        fit = (upper or {}).get(str(lam))
        if fit:
            hh = np.geomspace(UPPER_FROM, H.max(), 50)
            lo, hi = fit["interval95"]
            ax.plot(hh, fit["A"] * hh ** fit["beta"], ":", color=f"C{k}", lw=1.6,
                    label=f"fit λ = {name}, {UPPER_FROM}-400: β = {fit['beta']:.3f} "
                          f"[{lo:.3f}, {hi:.3f}]")
    if rows:
        H = np.array([r["H_over_d"] for r in rows], dtype=float)
        W = np.array([r["W_H_over_d"]["value"] for r in rows if r["W_H_over_d"]])
        hh = np.geomspace(H.min(), H.max(), 50)
        ref = math.exp(np.mean(np.log(W))) * (hh / math.exp(np.mean(np.log(H)))) ** DPRM
        ax.plot(hh, ref, "k--", lw=0.8, label="slope 2/3 (directed polymer)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("H/d (layer height in grains)")
    ax.set_ylabel(r"$W_H/d$ (zone width at the top, in grains)")
    ax.set_title("linear split-bottom cell: width of the shear zone at the top")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heights", type=int, nargs="+", default=list(HEIGHTS))
    ap.add_argument("--lams", nargs="+", default=["0", "inf"])
    ap.add_argument("--out", default=str(Path(__file__).with_name("linear_width")))
    args = ap.parse_args(argv)
    out = Path(args.out)
    js, md = out.with_suffix(".json"), out.with_suffix(".md")
    doc = json.loads(js.read_text()) if js.exists() else {
        "protocol": __doc__, "started": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": platform.platform(), "rows": []}
    if not md.exists():
        md.write_text("# Linear cell: W_H against H (benchmarks/linear_width.py)\n\n"
                      "`python benchmarks/linear_width.py` (the protocol is its docstring, and "
                      "every number below is in linear_width.json). Lengths in grains d; errors "
                      "are jackknife stderrs over replicas.\n\n" + HEADER)
    done = {(r["lam"], r["H_over_d"]) for r in doc["rows"]}
    lams = [math.inf if v == "inf" else float(v) for v in args.lams]
    # smallest first, both lam at each height: a partial run already spans both
    for H in sorted(args.heights):
        for lam in lams:
            if (lam_key(lam), H) in done:
                continue
            row = measure(H, lam)
            doc["rows"].append(row)
            tmp = js.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=1))
            tmp.replace(js)
            with md.open("a") as f:
                f.write(md_row(row))
            print(md_row(row), end="", flush=True)
    by_lam = {str(lam_key(lam)): [r for r in doc["rows"] if r["lam"] == lam_key(lam)]
              for lam in lams}
    fits = {lam: fit_exponent(rows) for lam, rows in by_lam.items()}
    doc["fits"] = fits
    # the same fit on the disk's width (about the shear rate's peak), for comparison
    doc["fits_about_peak"] = {lam: fit_exponent(rows, "W_H_over_d_about_peak")
                              for lam, rows in by_lam.items()}
    doc["fits_upper_decade"] = {lam: fit_exponent([r for r in rows
                                                   if r["H_over_d"] >= UPPER_FROM])
                                for lam, rows in by_lam.items()}
    # the local slope between neighbouring heights (how the exponent drifts with H)
    doc["local_slopes"] = {lam: [[a["H_over_d"], b["H_over_d"], math.log(
        b["W_H_over_d"]["value"] / a["W_H_over_d"]["value"]) / math.log(
        b["H_over_d"] / a["H_over_d"])] for a, b in zip(
        sorted(rows, key=lambda r: r["H_over_d"]), sorted(rows, key=lambda r: r["H_over_d"])[1:])]
        for lam, rows in by_lam.items()}
    # and on the second half of each case's bands alone: a burn-in too short for the deep
    # layers would show as a smaller exponent here
    doc["fits_second_half"] = {lam: fit_exponent(rows, "W_H_over_d_second_half")
                               for lam, rows in by_lam.items()}
    doc["cost_seconds"] = round(sum(r["seconds"] + r["setup_seconds"] for r in doc["rows"]), 1)
    js.write_text(json.dumps(doc, indent=1))
    lines = ["\n## Fits: W_H/d = A (H/d)^beta, weighted least squares in logs\n\n",
             f"| λ | β | 95 % interval | A | χ²/dof | points | 2/3 inside | disk β {DISK_BETA} inside |\n",
             "|---|---|---|---|---|---|---|---|\n"]
    for lam, f in fits.items():
        if f:
            lines.append(f"| {lam} | {f['beta']:.3f} ± {f['stderr']:.3f} | "
                         f"[{f['interval95'][0]:.3f}, {f['interval95'][1]:.3f}] | {f['A']:.3f} | "
                         f"{f['chi2_per_dof']:.2f} | {f['points']} | {f['dprm_2_3_inside']} | "
                         f"{f['disk_beta_inside']} |\n")
    lines.append("\nThe same fit on W_H about the shear rate's peak (the disk's definition):\n\n")
    for lam, f in doc["fits_about_peak"].items():
        if f:
            lines.append(f"- λ = {lam}: β = {f['beta']:.3f} ± {f['stderr']:.3f}, 95 % "
                         f"[{f['interval95'][0]:.3f}, {f['interval95'][1]:.3f}], "
                         f"χ²/dof {f['chi2_per_dof']:.2f}\n")
    lines.append(f"\nThe same fit on the upper decade alone, H/d >= {UPPER_FROM}:\n\n")
    for lam, f in doc["fits_upper_decade"].items():
        if f:
            lines.append(f"- λ = {lam}: β = {f['beta']:.3f} ± {f['stderr']:.3f}, 95 % "
                         f"[{f['interval95'][0]:.3f}, {f['interval95'][1]:.3f}], "
                         f"χ²/dof {f['chi2_per_dof']:.2f}, {f['points']} points; 2/3 inside: "
                         f"{f['dprm_2_3_inside']}, {DISK_BETA} inside: {f['disk_beta_inside']}\n")
    lines.append("\nLocal slopes d ln W / d ln H between neighbouring heights:\n\n")
    for lam, sl in doc["local_slopes"].items():
        lines.append(f"- λ = {lam}: " + ", ".join(f"{a}-{b}: {v:.2f}" for a, b, v in sl) + "\n")
    lines.append("\nThe same fit on the second half of each case's bands alone (a burn-in too "
                 "short would show here):\n\n")
    for lam, f in doc["fits_second_half"].items():
        if f:
            lines.append(f"- λ = {lam}: β = {f['beta']:.3f} ± {f['stderr']:.3f}, 95 % "
                         f"[{f['interval95'][0]:.3f}, {f['interval95'][1]:.3f}], "
                         f"χ²/dof {f['chi2_per_dof']:.2f}\n")
    lines.append(f"\nTotal compute: {doc['cost_seconds']} s (rows' seconds plus set-up), "
                 "on the 2 loaded cores here.\n")
    text = md.read_text().split("\n## Fits")[0].rstrip("\n") + "\n" + "".join(lines)
    md.write_text(text)
    draw(doc["rows"], fits, out.with_suffix(".png"), doc["fits_upper_decade"])
    print("".join(lines))


if __name__ == "__main__":
    main()
