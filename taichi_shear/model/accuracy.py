"""Named accuracy levels: how much a user pays for how small an error.

Each level is one setting of the numerical knobs (stencil, replicas, bands, burn-in,
precision), chosen in `benchmarks/tradeoff.py` as the cheapest setting on the measured
speed/accuracy front whose worst error of R_H/R and of W_H/R, over open free-surface and lidded
cases at the paper's R/d = 100 and the default P(mu_eff), meets the level's stated error. The
grain size R/d is not part of a level: it is physics, not resolution. 8 and 16 neighbours are
on no level: their bias (R_H/R off by 0.025-0.033 and 0.024-0.042 with the calibrated default)
is larger than what 32 neighbours with a sixteenth of the bands get wrong, and f32 is no faster
than f64 on the CPU.

With the calibrated default P(mu_eff) (lognormal CV 0.25, xi 1.3) the zone is broader than
with the former one (uniform 0.1, xi 1), and the same sampling locates R_H less precisely:
measured with the smoothed peak (observables.PEAKS), 8 x 500 bands give R_H within 0.0068 R
where the former default gave 0.0028. The stated errors of 'standard' and 'paper' were raised
to what their settings deliver (0.005 -> 0.01 and 0.002 -> 0.003 in R_H) rather than the
settings to what the old statements need (8 x 2000 and more than 16 x 4000 bands: 4x and 8x the
cost of every run at those levels); benchmarks/tradeoff.md gives the settings that buy the
smaller errors. The former default's measurement is kept in benchmarks/tradeoff_uniform.json.

A knob given explicitly (in a Case or a scenario) overrides the level's value for that knob.
"""
from __future__ import annotations

__all__ = ["ACCURACY_LEVELS", "DEFAULT_LEVEL", "KNOBS", "LEVELS", "STATED_ERRORS"]

KNOBS = ("stencil", "replicas", "bands", "burn_in", "precision")
ACCURACY_LEVELS = ("draft", "standard", "paper")
DEFAULT_LEVEL = "standard"

#: Stated errors (R_H/R, W_H/R) each level is chosen to meet (benchmarks/tradeoff.py): the worst
#: error over the open cases at R/d = 100 with the default P(mu_eff).
STATED_ERRORS = {"draft": (0.02, 0.005), "standard": (0.01, 0.003), "paper": (0.003, 0.0015)}

#: The settings `python benchmarks/tradeoff.py` chose (benchmarks/tradeoff.json, "levels");
#: tests/model/test_accuracy.py checks that this table is the measured one.
LEVELS = {
    # R_H/R within 0.0156, W_H/R within 0.0045
    "draft": dict(stencil=32, replicas=4, bands=250, burn_in=200, precision="f64"),
    # R_H/R within 0.0068, W_H/R within 0.0026
    "standard": dict(stencil=32, replicas=8, bands=500, burn_in=200, precision="f64"),
    # R_H/R within 0.0026, W_H/R within 0.0012
    "paper": dict(stencil=32, replicas=8, bands=2000, burn_in=200, precision="f64"),
}
