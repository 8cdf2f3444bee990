"""How the prediction depends on the grain size R/d, as measured.

The laws are fitted at one grain size (R/d = 100 for the shipped constants, the paper's). R/d is
physics, not resolution: it is the grain size of another material, and the zone's width in
particular is made of grains. The grain-size study (benchmarks/grain_size.py, the laws' protocol
at R/d 25, 50, 100, 200, 400) measured how the zone at the top changes with R/d; its result is
shipped with the package (data/grain_size.json) and applied here as two factors on the laws' own
answer at their R/d:

* the width W_H/R times W(R/d)/W(fitted R/d), a factor common to every H/R and lam (the width
  series of the study collapse onto one factor per R/d);
* the position's scale 1 - R_H/R (= f(lam) (H/R)^(5/2), law 1) times its own factor.

Inside the measured range the factors are interpolated between the measured grain sizes;
beyond it they are extrapolated with the exponent fitted over the end window of three R/d, and
their interval grows with that exponent's uncertainty and holds a drift of the exponent as
large as the measured R/d allow (taichi_shear.study.grain_size.dependence); the answer then says
that it extrapolates. Omega_H(0)/Omega is not adjusted: the transition
H*(lam) moves by about a grain over the measured range, and a warning says how far.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..study import grain_size as _gs

__all__ = ["grain_size_adjustment", "DATA_FILE"]

#: The measured dependence (written by benchmarks/grain_size.py).
DATA_FILE = Path(__file__).with_name("data") / "grain_size.json"


def _scaled(obs, factor, lo, hi, transform):
    """obs with value and both intervals mapped by transform(v, f), the bounds by the factor's
    bounds so that the factor's own interval widens them."""
    if obs is None:
        return None
    out = dict(obs)
    out["value"] = transform(obs["value"], factor)
    for key in ("interval", "prediction_interval"):
        if obs.get(key) is not None:
            a, b = obs[key]
            ends = [transform(a, lo), transform(a, hi), transform(b, lo), transform(b, hi)]
            out[key] = [min(ends), max(ends)]
    return out


def _position(v, f):
    # 1 - R_H/R scales by f; R_H/R itself stays in [0, 1]
    return min(1.0, max(0.0, 1.0 - f * (1.0 - v)))


def grain_size_adjustment(R_over_d, observables, fitted_R_over_d=100):
    """Adjust predicted observables from the laws' grain size to R/d = ``R_over_d``.

    predict calls this whenever R/d is given (``--R-over-d N``, or ``--d`` with ``--R``), after
    the laws are evaluated and before anything is printed; the result replaces its input.

    Args:
        R_over_d: the user's grain size, disk (or fault) radius over grain diameter, a finite
            number > 0 (already checked by the caller).
        observables: {"R_H_over_R", "W_H_over_R", "Omega_H0"}: each None (not predicted, e.g.
            a closed zone's R_H) or a dict {"value", "interval", "prediction_interval", ...}
            as laws.evaluate returns them (values dimensionless, intervals [low, high]); any
            other key is passed through untouched.
        fitted_R_over_d: the R/d the constants were fitted at (Constants.range["R_over_d"];
            None when unknown).
    Returns:
        (adjusted, warnings): ``adjusted`` a new dict of the same keys and shapes (the input is
        not modified), ``warnings`` a list of one-line strings to show with the answer.
        W_H/R and 1 - R_H/R are multiplied by the measured factor from ``fitted_R_over_d`` to
        ``R_over_d`` (the factor's interval widens both intervals); Omega_H0 is passed
        through. No adjustment, and a warning, where ``fitted_R_over_d`` is unknown. Nothing
        changes (and nothing is said) at R/d = ``fitted_R_over_d``.
    """
    adjusted = {k: (dict(v) if isinstance(v, dict) else v) for k, v in observables.items()}
    if fitted_R_over_d is None:
        return adjusted, [f"R/d = {R_over_d:g} is the grain size; the R/d these laws were "
                          "fitted at is unknown, no grain-size dependence is applied"]
    if float(R_over_d) == float(fitted_R_over_d):
        return adjusted, []
    table = _gs.load_dependence(DATA_FILE)
    at, base = _gs.dependence(float(R_over_d), table), _gs.dependence(float(fitted_R_over_d),
                                                                      table)
    warnings = []
    for key, name, transform in (("width", "W_H_over_R", lambda v, f: v * f),
                                 ("position", "R_H_over_R", _position)):
        if at[f"{key}_factor"] is None:
            continue
        # from the fitted R/d to the user's: the ratio of the two, their ln half-widths added
        f = at[f"{key}_factor"] / base[f"{key}_factor"]
        half = sum(0.5 * math.log(d[f"{key}_interval"][1] / d[f"{key}_interval"][0])
                   for d in (at, base))
        lo, hi = f * math.exp(-half), f * math.exp(half)
        if name in adjusted:
            adjusted[name] = _scaled(adjusted[name], f, lo, hi, transform)
        at[f"{key}_applied"] = (f, lo, hi)
    lo_rd, hi_rd = at["measured_range"]
    fw = at.get("width_applied")
    fp = at.get("position_applied")
    parts = []
    if fw:
        parts.append(f"W_H x {fw[0]:.3g} [{fw[1]:.3g}, {fw[2]:.3g}]")
    if fp:
        parts.append(f"1 - R_H/R x {fp[0]:.3g} [{fp[1]:.3g}, {fp[2]:.3g}]")
    warnings.append(f"R/d = {R_over_d:g} is the grain size, a different material: the laws "
                    f"were fitted at R/d = {fitted_R_over_d:g}; the measured grain-size "
                    f"dependence (R/d {lo_rd:g}-{hi_rd:g}) gives {', '.join(parts)}")
    if at["extrapolated"]:
        win = table["width"]["above" if R_over_d > hi_rd else "below"]
        warnings.append(f"R/d = {R_over_d:g} is outside the measured R/d {lo_rd:g}-{hi_rd:g}: "
                        f"extrapolated with W_H ~ (R/d)^{win['gamma']:.3f} "
                        f"[{win['interval'][0]:.3f}, {win['interval'][1]:.3f}] (fitted over "
                        f"R/d {win['R_over_d'][0]:g}-{win['R_over_d'][1]:g}); the interval "
                        "grows with the exponent's uncertainty"
                        + (", and holds a drift of the exponent as large as the measured R/d "
                           "allow" if "curvature" in table["width"] else ""))
    hs = _h_star_spread(table)
    if hs is not None and adjusted.get("Omega_H0") is not None:
        warnings.append(f"Omega_H(0)/Omega is the laws' at R/d {fitted_R_over_d:g}: over R/d "
                        f"{lo_rd:g}-{hi_rd:g} the transition H*(lam) was measured to move by "
                        f"up to {hs:.3f} R")
    return adjusted, warnings


def _h_star_spread(table):
    """The largest spread of H*(lam) over the measured R/d (None without the record)."""
    spreads = [max(v["value"]) - min(v["value"]) for v in (table.get("H_star") or {}).values()
               if len(v.get("value", [])) >= 2]
    return max(spreads) if spreads else None
