"""predict --plot: omega(r)/Omega at the top, predicted, with its band, the continuum narrow
band's shape and (with --simulate) the model's own top profile. Imports matplotlib and the
narrow band's solver, so only --plot loads it."""
from __future__ import annotations

import math
import os

__all__ = ["draw_profile"]


def draw_profile(pred, path, sim=None):
    """Write the surface profile of a Prediction to the PNG ``path``.

    Args:
        pred: a Prediction.
        path: the PNG to write (its folder must exist).
        sim: the --simulate record (cli.predict_cmd.simulate_point), or None.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..model.narrow.band import narrow_band

    p = pred.point
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    prof = pred.profile
    pct = f"{100 * pred.confidence:g} %"
    if prof is not None:
        ax.fill_between(prof["r_over_R"], prof["low"], prof["high"], color="tab:blue",
                        alpha=0.25, lw=0, label=f"laws, {pct} band")
        ax.plot(prof["r_over_R"], prof["omega_over_Omega"], color="tab:blue", lw=2,
                label="laws: erf profile (R_H, W_H, Omega_H(0))")
    else:
        # closed: the laws give no surface zone, only the axis value (the open share)
        om = pred.observables["Omega_H0"]
        lo, hi = om["prediction_interval"]
        ax.errorbar([0.0], [om["value"]], yerr=[[om["value"] - lo], [hi - om["value"]]],
                    fmt="o", color="tab:blue", capsize=4, clip_on=False,
                    label=f"laws: closed, Omega_H(0)/Omega = {om['value']:.3g} ({pct})")
    band = narrow_band(p.H_over_R, p.lam)
    if band.kind == "open":
        r0 = band.R_H_over_R
        ax.plot([0, r0, r0, 1.3], [1, 1, 0, 0], color="k", ls="--", lw=1.2,
                label=f"narrow band (no fluctuations): step at R_H/R = {r0:.3f}")
    else:
        ax.plot([0, 1.3], [0, 0], color="k", ls="--", lw=1.2,
                label=f"narrow band (no fluctuations): {band.kind}")
    if sim is not None:
        ax.plot(sim["profile"]["r_over_R"], sim["profile"]["omega_over_Omega"], "o", ms=2.5,
                color="tab:red", label=f"model, {sim['accuracy']} (R/d {sim['R_over_d']})")
    lam = "inf" if math.isinf(p.lam) else f"{p.lam:.3g}"
    title = f"top surface, H/R = {p.H_over_R:.3g}, lam = {lam}: {pred.kind}"
    if p.si is not None:
        title += f"\n(R = {p.si['R']:g} m, H = {p.si['H']:g} m)"
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("r / R")
    ax.set_ylabel("omega(r) / Omega")
    ax.set_xlim(0, 1.3)
    ax.set_ylim(-0.03, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower left")
    fig.tight_layout()
    tmp = f"{path}.tmp.png"
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
