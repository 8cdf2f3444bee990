"""Named accuracy levels: how much a user pays for how small an error.

Each level is one setting of the numerical knobs (stencil, replicas, bands, burn-in,
precision), chosen in `benchmarks/tradeoff.py` as the cheapest setting on the measured
speed/accuracy front whose worst error of R_H/R and of W_H/R, over open free-surface and lidded
cases at the paper's R/d = 100 and the default P(mu_eff), meets the level's stated error. The
grain size R/d is not part of a level: it is physics, not resolution. 8 and 16 neighbours are
on no level: their bias (R_H/R off by 0.05 and 0.015) is larger than what 32 neighbours with a
quarter of the bands get wrong, and f32 is no faster than f64 on the CPU.

The levels were chosen on the former default P(mu_eff) (uniform 0.1, xi 1;
benchmarks/tradeoff_uniform.json). With the calibrated default (lognormal CV 0.25, xi 1.3) they
miss their stated R_H errors (measured 0.030, 0.019, 0.018; benchmarks/tradeoff.md): R_H is an
argmax of the sampled shear-rate profile, noisy on that broader zone, and its jackknife error
is not honest there. They are not re-chosen until R_H has a smooth estimator.

A knob given explicitly (in a Case or a scenario) overrides the level's value for that knob.
"""
from __future__ import annotations

__all__ = ["ACCURACY_LEVELS", "DEFAULT_LEVEL", "KNOBS", "LEVELS", "STATED_ERRORS"]

KNOBS = ("stencil", "replicas", "bands", "burn_in", "precision")
ACCURACY_LEVELS = ("draft", "standard", "paper")
DEFAULT_LEVEL = "standard"

#: Stated errors (R_H/R, W_H/R) each level is chosen to meet (benchmarks/tradeoff.py).
STATED_ERRORS = {"draft": (0.02, 0.005), "standard": (0.005, 0.002), "paper": (0.002, 0.001)}

#: The settings `python benchmarks/tradeoff.py` chose (benchmarks/tradeoff_uniform.json, "levels");
#: tests/test_accuracy.py checks that this table is the measured one.
LEVELS = {
    # former default: R_H/R within 0.0056, W_H/R within 0.0012 (calibrated: 0.030, 0.0079)
    "draft": dict(stencil=32, replicas=4, bands=250, burn_in=200, precision="f64"),
    # former default: R_H/R within 0.0028, W_H/R within 0.0012 (calibrated: 0.019, 0.0047)
    "standard": dict(stencil=32, replicas=8, bands=500, burn_in=200, precision="f64"),
    # former default: R_H/R within 0.0017, W_H/R within 0.0004 (calibrated: 0.018, 0.0038)
    "paper": dict(stencil=32, replicas=8, bands=2000, burn_in=200, precision="f64"),
}
