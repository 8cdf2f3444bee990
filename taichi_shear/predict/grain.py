"""How the prediction depends on the grain size R/d.

The laws are fitted at one grain size (R/d = 100 for the shipped constants, the paper's). R/d is
physics, not resolution: it is the grain size of another material, and the zone's width in
particular is made of grains. Until the dependence on R/d is measured, no adjustment is applied:
the prediction is the laws' at their own R/d, with a warning that says so.
"""
from __future__ import annotations

__all__ = ["grain_size_adjustment"]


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
        This version applies no dependence on R/d (``adjusted`` equals ``observables``) and
        warns whenever R/d differs from ``fitted_R_over_d`` or that is unknown.
    """
    adjusted = {k: (dict(v) if isinstance(v, dict) else v) for k, v in observables.items()}
    warnings = []
    if fitted_R_over_d is None:
        warnings.append(f"R/d = {R_over_d:g} is the grain size; the R/d these laws were fitted "
                        "at is unknown, no grain-size dependence is applied")
    elif float(R_over_d) != float(fitted_R_over_d):
        warnings.append(f"R/d = {R_over_d:g} is the grain size, a different material: the laws "
                        f"were fitted at R/d = {fitted_R_over_d:g} and no dependence on R/d is "
                        "applied")
    return adjusted, warnings
