"""predict's inputs: one point (H/R, lam, R/d) from dimensionless or SI arguments, or a refusal.

Dimensionless: H_over_R with lam, or with g and P as g~ = g/g_earth and P~ = P_ext/P0.
SI: H (m), R (m), g (m/s^2 or a body name), P (Pa), density (kg/m^3), optionally d (m).
R_over_d may be given in either system (not together with d). Mixing the systems, lam with g
and P, or a bad number is refused with an ``InputError`` whose one-line message names the
option (as the command line spells it) and what is allowed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import units

__all__ = ["InputError", "Point", "read_point", "check_confidence"]

_SI = ("H", "R", "density", "d")
_DIMENSIONLESS = ("H_over_R", "lam")
_FLAG = {"H_over_R": "--H-over-R", "lam": "--lam", "g": "--g", "P": "--P", "H": "--H",
         "R": "--R", "density": "--density", "d": "--d", "R_over_d": "--R-over-d",
         "confidence": "--confidence"}


class InputError(ValueError):
    """Bad input for predict: one line naming the option and what is allowed."""


@dataclass
class Point:
    """Where to predict: H/R, lam, R/d (None: not given), and the SI values when given."""
    H_over_R: float
    lam: float
    R_over_d: float | None
    units: str                 # "SI" or "dimensionless"
    inputs: dict               # what was given, JSON-ready
    g_tilde: float | None = None
    P_tilde: float | None = None
    si: dict | None = None     # {"H", "R", "g", "P", "density", "P0"} in SI


def _number(name, value, ok, allowed):
    flag = _FLAG[name]
    if isinstance(value, bool):
        raise InputError(f"{flag} must be {allowed} (got {value!r})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{flag} must be {allowed} (got {value!r})") from None
    if math.isnan(v) or not ok(v):
        raise InputError(f"{flag} must be {allowed} (got {value!r})")
    return v


def _positive(name, value, what):
    return _number(name, value, lambda v: 0 < v < math.inf, f"{what}, a finite number > 0")


def _lam(value):
    if isinstance(value, str) and value.strip().lower() in ("inf", "+inf", "infinity"):
        return math.inf
    return _number("lam", value, lambda v: v >= 0, "a number >= 0 or 'inf'")


def _gravity(value, si):
    try:
        return units.gravity(value)
    except ValueError:
        what = "gravity in m/s^2" if si else "g~ = g/g_earth"
        raise InputError(f"--g must be {what}: a number >= 0 or one of "
                         f"{', '.join(units.body_names())} (got {value!r})") from None


def read_point(H_over_R=None, lam=None, g=None, P=None, H=None, R=None, density=None, d=None,
               R_over_d=None) -> Point:
    """Check the arguments and return the Point they describe.

    Raises:
        InputError: the first problem, in one line naming the option.
    """
    given = {k: v for k, v in dict(H_over_R=H_over_R, lam=lam, g=g, P=P, H=H, R=R,
                                   density=density, d=d, R_over_d=R_over_d).items()
             if v is not None}
    si = [k for k in _SI if k in given]
    dimless = [k for k in _DIMENSIONLESS if k in given]
    if si and dimless:
        raise InputError(f"{_FLAG[dimless[0]]} is dimensionless and {_FLAG[si[0]]} is SI: give "
                         "--H-over-R with --lam (or --g --P as g~, P~), or --H --R --g --P "
                         "--density in SI, not both")
    if "lam" in given and ("g" in given or "P" in given):
        raise InputError("--lam is g~/P~: give --lam, or --g and --P, not both")
    if "d" in given and "R_over_d" in given:
        raise InputError("--d gives R/d with --R: give --d or --R-over-d, not both")
    rd = None
    if "R_over_d" in given:
        rd = _positive("R_over_d", R_over_d, "the grain size R/d")
    if si:
        return _si_point(given, rd)
    return _dimensionless_point(given, rd)


def _dimensionless_point(given, rd) -> Point:
    if "H_over_R" not in given:
        raise InputError("--H-over-R is required (with --lam, or --g and --P), or give SI "
                         "inputs --H --R --g --P --density")
    h = _number("H_over_R", given["H_over_R"], lambda v: 0 < v <= 10, "a number in (0, 10]")
    gt = pt = None
    if "lam" in given:
        lam = _lam(given["lam"])
    elif "g" in given and "P" in given:
        gt = _gravity(given["g"], si=False)
        if isinstance(given["g"], str) and given["g"].strip().lower() in units.BODIES:
            gt = gt / units.G_EARTH          # a body's g~
        pt = _number("P", given["P"], lambda v: 0 <= v < math.inf, "P~ = P_ext/P0, a finite "
                     "number >= 0")
        try:
            lam = units.lam_dimensionless(gt, pt)
        except ValueError:
            raise InputError("--g and --P are both 0: give g~ > 0 or P~ > 0") from None
    else:
        raise InputError("--lam is required with --H-over-R (or --g and --P as g~, P~)")
    checked = {"H_over_R": h, "lam": "inf" if math.isinf(lam) else lam,
               "g": _as_given(given, "g", gt), "P": pt, "R_over_d": rd}
    inputs = {k: checked[k] for k in ("H_over_R", "lam", "g", "P", "R_over_d") if k in given}
    return Point(h, lam, rd, "dimensionless", inputs, gt, pt)


def _si_point(given, rd) -> Point:
    missing = [k for k in ("H", "R", "g", "P", "density") if k not in given]
    if missing:
        raise InputError(f"{_FLAG[missing[0]]} is required with SI inputs (--H m, --R m, "
                         "--g m/s^2 or a body, --P Pa, --density kg/m^3)")
    H = _positive("H", given["H"], "the depth in m")
    R = _positive("R", given["R"], "the radius in m")
    rho = _positive("density", given["density"], "the bulk density in kg/m^3")
    g = _gravity(given["g"], si=True)
    P = _number("P", given["P"], lambda v: 0 <= v < math.inf,
                "the lid pressure in Pa, a finite number >= 0")
    if "d" in given:
        rd = R / _positive("d", given["d"], "the grain size in m")
    h = H / R
    if not h <= 10:
        raise InputError(f"--H must be at most 10 R = {10 * R:g} m (got {given['H']!r})")
    try:
        lam = units.lam_si(rho, g, R, P)
    except ValueError:
        raise InputError("--g and --P are both 0: give g > 0 or P > 0") from None
    P0 = units.reference_pressure(rho, R)
    checked = {"H": H, "R": R, "g": _as_given(given, "g", g), "P": P, "density": rho,
               "d": R / rd if "d" in given else None, "R_over_d": rd}
    inputs = {k: checked[k] for k in ("H", "R", "g", "P", "density", "d", "R_over_d")
              if k in given}
    return Point(h, lam, rd, "SI", inputs, g / units.G_EARTH, P / P0,
                 {"H": H, "R": R, "g": g, "P": P, "density": rho, "P0": P0})


def _as_given(given, key, value):
    """A body's name as given (lower case), else the checked number."""
    v = given.get(key)
    if isinstance(v, str) and v.strip().lower() in units.BODIES:
        return v.strip().lower()
    return value


def check_confidence(value) -> float:
    """The confidence level, a number in (0, 1); InputError otherwise."""
    return _number("confidence", value, lambda v: 0 < v < 1, "a number in (0, 1)")
