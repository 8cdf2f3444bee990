"""The texts `taichi-shear` prints for results: the fitted laws and the refined transitions
(the same numbers as fits.json and transitions.json, for a terminal)."""
from __future__ import annotations

__all__ = ["describe_fits", "describe_transitions"]


def describe_fits(fits):
    def iv(f, k):
        lo, hi = f["intervals"][k]
        return f"{f['params'][k]:.3g} [{lo:.3g}, {hi:.3g}]"

    lines = []
    for law in ("position", "width", "axial"):
        f = fits.get(law) or {}
        if "error" in f:
            lines.append(f"{law}: not fitted: {f['error']}")
            continue
        parts = [f"{k} = {iv(f, k)}" for k, v in f.get("params", {}).items()
                 if not isinstance(v, dict)]
        gof = "phi (dispersion)" if law == "axial" else "reduced chi2"
        lines.append(f"{law}: " + ", ".join(parts)
                     + f"; {gof} {f.get('reduced_chi2', float('nan')):.2g}, "
                     f"collapse RMS {f.get('collapse_rms', float('nan')):.2g}, "
                     f"{f.get('n_points')} points")
        extra = f.get("extra", {})
        if law == "width" and extra.get("kappa_sensitivity"):
            sens = ", ".join(f"{e['kappa']:g}: {e['beta']:.3g}" for e in
                             extra["kappa_sensitivity"] if "beta" in e)
            lines.append(f"  points with H/R <= {extra.get('kappa')} H*(lam) (beta vs kappa: "
                         f"{sens})")
        if law == "axial":
            per = extra.get("per_lambda", {})
            for key, hc in f["params"].get("H_c", {}).items():
                lo, hi = f["intervals"]["H_c"][key]
                p = per.get(key, {})
                dec = p.get("decades")
                lines.append(f"  lam={key}: H_c/R = {hc:.4g} [{lo:.4g}, {hi:.4g}], "
                             f"{p.get('n_decaying', 0)} decaying rows"
                             + (f" over {dec:.2g} decades" if dec else "")
                             + f" ({p.get('source', '?')}"
                             + ("; fixes alpha, sigma)" if p.get("shape") else ")"))
            for key, (a, b) in extra.get("H_c_unresolved_step", {}).items():
                lines.append(f"  lam={key}: steps from 1 to 0 between H/R {a:g} and {b:g}: "
                             "not fitted (refine its transition)")
            for key, h in extra.get("H_c_lower_bound", {}).items():
                lines.append(f"  lam={key}: no decay up to H/R {h:g} (H_c above it)")
    return "\n".join(lines)


def describe_transitions(result, out):
    lines = []
    for t in result["lams"]:
        star, dec, cost, uni = t["H_star"], t["decay"], t["cost"], t["uniform_grid"]
        head = f"lam={t['lam']}: "
        if star is None:
            head += "no crossing of 1/2 found"
        else:
            lo, hi = star["interval"]
            head += f"H*/R = {star['value']:.4f} [{lo:.4f}, {hi:.4f}]"
        ends = [dec["H_plateau"], dec["H_floor"]]
        if all(e is not None for e in ends):
            head += (f"; decay {dec['plateau']:g} -> {dec['floor']:g} over H/R "
                     f"{ends[0]['value']:.4f} .. {'<= ' if ends[1]['how'] == 'at_most' else ''}"
                     f"{ends[1]['value']:.4f}")
        lines.append(head)
        lines.append(f"  {cost['rows']} rows, {cost['cases']} cases, {cost['bands_computed']} "
                     f"bands (a uniform one-row grid over the same {uni['rows']} rows: "
                     f"{uni['cases']} cases, {uni['bands_computed']} bands)")
        lines.append("    H/R      open / bands      fraction   95 % interval")
        for r in t["rows"]:
            iv = r["jackknife_interval"] or r["binomial_interval"]
            lines.append(f"  {r['H_over_R']:7.4f} {r['n_open']:8d} / {r['n_bands']:<8d} "
                         f"{r['fraction_open']:10.4g}   [{iv[0]:.3g}, {iv[1]:.3g}]")
    lines.append(f"written to {out / 'transitions.json'}")
    return "\n".join(lines)
