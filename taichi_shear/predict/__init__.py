"""Predict the shear zone at the top of a layer from the fitted laws, in SI or in lam.

``predict(...)`` (also ``taichi_shear.predict(...)``: this module is callable) and the command
``taichi-shear predict`` answer from the three scaling laws (laws.py) with the project's
constants for the default material at R/d = 100 (constants.py, shipped as package data), another
fits.json, or the paper's constants:

* whether the zone is open (reaches the top) or closed, and the share of bands that reach it;
* R_H/R, W_H/R and Omega_H(0)/Omega with intervals (delta method over the fits' covariance,
  widened by the laws' residual scatter: laws.py), in metres where SI was given;
* the surface profile omega(r)/Omega in the error-function form (profile.py);
* warnings where the point lies outside what the laws were fitted over, or at another grain
  size (grain.py).

lam = g~/P~ = rho g (0.1 R) / P_ext (units.py: the paper's P0 is the weight of a 0.1 R pile at
Earth gravity, so g_earth cancels); P_ext = 0 is lam = inf.

Nothing here imports taichi or matplotlib; the answer takes milliseconds once imported.
"""
from __future__ import annotations

import math
import sys
import types

from . import constants as _constants
from . import laws as _laws
from .constants import Constants, ConstantsError
from .inputs import InputError, Point, check_confidence, read_point
from .profile import erf_profile, profile_band
from .result import Prediction

__all__ = ["predict", "Prediction", "InputError", "ConstantsError", "load_constants",
           "PROFILE_POINTS"]

#: Radii r/R at which the surface profile is given (0 to 1.3 R).
PROFILE_POINTS = [i * 0.01 for i in range(131)]

#: Open fraction above which a zone is "open" without qualification (the rows' plateau edge).
_PLATEAU = 0.99


def load_constants(constants: str = "model", fits=None) -> Constants:
    """The constants to evaluate with.

    Args:
        constants: "model" (the shipped laws, default) or "paper".
        fits: path of a fits.json (or its run directory); overrides "model".
    Raises:
        InputError: an unknown ``constants``, or ``fits`` together with "paper".
        ConstantsError: a fits file that cannot be read or used.
    """
    if constants not in ("model", "paper"):
        raise InputError(f"--constants must be one of model, paper (got {constants!r})")
    if fits is not None:
        if constants == "paper":
            raise InputError("--fits and --constants paper both choose the constants: give one")
        return _constants.from_fits(fits)
    return _constants.paper() if constants == "paper" else _constants.shipped()


def predict(H_over_R=None, lam=None, g=None, P=None, *, H=None, R=None, density=None, d=None,
            R_over_d=None, confidence: float = 0.95, fits=None, constants: str = "model"
            ) -> Prediction:
    """The shear zone at the top predicted from the laws.

    Give either H_over_R with lam (or g, P as g~, P~), or H, R, g, P, density in SI (m, m,
    m/s^2 or a body name of units.BODIES, Pa, kg/m^3); d (m, with R) or R_over_d gives the
    grain size.

    Args:
        H_over_R, lam, g, P: the dimensionless point (lam >= 0 or "inf").
        H, R, g, P, density, d: the SI point.
        R_over_d: the grain size R/d (either system).
        confidence: level of the intervals, in (0, 1).
        fits: another fits.json (path, or its run directory).
        constants: "model" (the project's laws, default) or "paper".
    Returns:
        A Prediction (``to_json()``, ``text()``).
    Raises:
        InputError: bad or inconsistent input (one line naming the option).
        ConstantsError: an unreadable or unusable fits file.
    """
    point = read_point(H_over_R=H_over_R, lam=lam, g=g, P=P, H=H, R=R, density=density, d=d,
                       R_over_d=R_over_d)
    conf = check_confidence(confidence)
    c = load_constants(constants, fits)
    ev = _laws.evaluate(c, point.H_over_R, point.lam, conf)
    warnings = _range_warnings(c, point, ev)
    om = ev["Omega_H0"]
    kind = "open" if om["value"] >= 0.5 else "closed"
    obs = {"R_H_over_R": ev["R_H_over_R"], "W_H_over_R": ev["W_H_over_R"], "Omega_H0": om}
    if kind == "closed":
        obs["R_H_over_R"] = obs["W_H_over_R"] = None
    elif om["value"] < _PLATEAU:
        warnings.append(f"near the transition: the zone reaches the top in "
                        f"{100 * om['value']:.0f} % of the bands, R_H and W_H are those of "
                        "the open ones")
    if point.R_over_d is not None:
        # imported here: the grain-size dependence is only needed when R/d is given
        from .grain import grain_size_adjustment

        obs, more = grain_size_adjustment(point.R_over_d, obs, c.range.get("R_over_d"))
        warnings.extend(more)
    laws_rest = {k: v for k, v in ev.items() if k not in obs}
    return Prediction(point, kind, obs, laws_rest, conf, c, warnings, _profile(obs))


def _range_warnings(c: Constants, point: Point, ev: dict) -> list:
    out = []
    lo, hi = c.range["lam"]
    lam = point.lam
    if lam < lo or lam > hi:
        out.append(f"lam = {lam:.4g} is outside the fitted range [{lo:g}, "
                   f"{'inf' if math.isinf(hi) else f'{hi:g}'}]: H_c and H* are held at the "
                   "nearest fitted lam, f(lam) is the logistic's extrapolation")
    hr = c.range.get("H_over_R")
    h = point.H_over_R
    if hr is None:
        out.append("the H/R range these laws were fitted over is unknown (no summary.json "
                   "beside the fits file)")
    elif h < hr[0] or h > hr[1]:
        out.append(f"H/R = {h:.4g} is outside the fitted range [{hr[0]:g}, {hr[1]:g}]")
    kappa, hs = c.width.get("kappa"), ev.get("H_star_over_R")
    if kappa and hs is not None and h > kappa * hs and ev["Omega_H0"]["value"] >= 0.5:
        out.append(f"W_H: the width law is fitted only up to H/R = {kappa:g} H* = "
                   f"{kappa * hs:.3f} at this lam; closer to the transition the zone widens "
                   "faster than the law")
    floor = c.range.get("Omega_H0_floor")
    if floor is not None and ev["Omega_H0"]["value"] < floor:
        out.append(f"Omega_H(0)/Omega = {ev['Omega_H0']['value']:.2g} is below the smallest "
                   f"open fraction the fit resolved ({floor:.2g}): the law's tail is "
                   "extrapolated")
    return out


def _profile(obs: dict):
    rh, wh, om = obs["R_H_over_R"], obs["W_H_over_R"], obs["Omega_H0"]
    if rh is None or wh is None:
        return None
    band = lambda o: {"value": o["value"], "interval": o["prediction_interval"]}  # noqa: E731
    low, high = profile_band(PROFILE_POINTS, band(rh), band(wh), band(om))
    return {"r_over_R": PROFILE_POINTS,
            "omega_over_Omega": erf_profile(PROFILE_POINTS, rh["value"], wh["value"],
                                            om["value"]),
            "low": low, "high": high,
            "form": "Omega_H(0)/Omega * erfc((r - R_H)/(sqrt(2) W_H)) / 2 (Fenistein and van "
                    "Hecke's error function; W_H the standard deviation of the shear rate)"}


class _CallableModule(types.ModuleType):
    """Lets ``taichi_shear.predict(...)`` call predict() while the subpackage stays a module."""

    def __call__(self, *args, **kwargs):
        return predict(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
