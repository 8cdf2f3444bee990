"""SI <-> the paper's dimensionless controls, and the table of bodies.

The paper (Shaebani, Toeroek et al.) scales gravity and lid pressure as

    g~ = g / g_earth,        P~ = P_ext / P0,        lam = g~ / P~,

with the reference pressure P0 "that a pile with height H/R = 0.1 consisting of glass beads ...
applies on the bottom disk ... in the gravitational acceleration of the earth", i.e. the weight
per area of a 0.1 R pile of the layer's own material at Earth gravity:

    P0 = rho g_earth (0.1 R).

Hence, for a layer of bulk density rho under gravity g and lid pressure P_ext,

    lam = (g / g_earth) / (P_ext / (rho g_earth 0.1 R)) = rho g (0.1 R) / P_ext,

which is what this module implements (``lam_si``); g_earth cancels. lam is the one combination
the model sees: its dissipation integrand carries 1 - h/H + P_ext/(rho g H), and
P_ext/(rho g H) = 0.1 R / (lam H) (``taichi_shear.model.physics``, where the lid is an extra
overburden of 0.1 R / lam). P_ext = 0 (a free surface) is lam = inf, g = 0 under a lid lam = 0.
The paper's P0 is defined with glass beads; here rho is the density of the layer itself, which is
the same thing for the paper's beads and the only reading under which lam is the model's
control for another material.

Everything else is a ratio: H/R, R/d, and the results R_H/R, W_H/R times R in metres.
"""
from __future__ import annotations

import math

__all__ = ["G_EARTH", "LID_OVERBURDEN", "BODIES", "BODY_SOURCES", "gravity", "reference_pressure",
           "lam_si", "lam_dimensionless", "lid_pressure_for", "body_names"]

#: Standard gravity (m/s^2), the paper's g_earth.
G_EARTH = 9.80665

#: Height of the pile whose weight is the reference pressure P0, in units of R (the paper's 0.1;
#: the same constant as taichi_shear.model.physics.LID_OVERBURDEN, kept here so that predict
#: imports nothing of the model).
LID_OVERBURDEN = 0.1

#: Surface gravity (m/s^2) of bodies a lander or sampler may meet: the gravitational attraction
#: at the mean radius (GM / r^2), rotation not subtracted (on a fast rotator such as Bennu the
#: effective gravity at the equator is lower: give a number with --g for a particular site).
BODIES = {
    "earth": G_EARTH,
    "moon": 1.62,
    "mars": 3.71,
    "mercury": 3.70,
    "venus": 8.87,
    "titan": 1.352,
    "europa": 1.315,
    "ceres": 0.284,
    "vesta": 0.25,
    "phobos": 0.0057,
    "eros": 0.0063,
    "ryugu": 1.5e-4,
    "bennu": 8.1e-5,
}

#: Where the numbers of BODIES come from.
BODY_SOURCES = (
    "earth: standard gravity (CGPM 1901); moon, mars, mercury, venus: NASA planetary fact "
    "sheets (nssdc.gsfc.nasa.gov/planetary/factsheet); titan, europa, ceres, vesta, phobos, "
    "eros: GM / r^2 with the NASA/JPL physical parameters (ssd.jpl.nasa.gov); ryugu: "
    "GM = 30.0 m^3/s^2, r = 448 m (Watanabe et al. 2019); bennu: GM = 4.892 m^3/s^2, "
    "r = 245 m (Lauretta et al. 2019)")


def body_names() -> tuple:
    """The names gravity() accepts, in the table's order."""
    return tuple(BODIES)


def gravity(value) -> float:
    """Gravity in m/s^2 from a number or a body name of BODIES (case-insensitive).

    Args:
        value: a float (m/s^2) or a name such as "moon".
    Returns:
        g in m/s^2 (finite, >= 0).
    Raises:
        ValueError: an unknown name, or a number that is negative or not finite.
    """
    if isinstance(value, str):
        key = value.strip().lower()
        if key in BODIES:
            return BODIES[key]
        try:
            value = float(key)
        except ValueError:
            raise ValueError(f"a number >= 0 (m/s^2) or one of {', '.join(BODIES)} "
                             f"(got {value!r})") from None
    g = float(value)
    if not (math.isfinite(g) and g >= 0):
        raise ValueError(f"a number >= 0 (m/s^2) or one of {', '.join(BODIES)} (got {value!r})")
    return g


def reference_pressure(density: float, R: float) -> float:
    """The paper's P0 for this material and disk: rho g_earth (0.1 R), in Pa.

    Args:
        density: bulk density rho of the layer (kg/m^3), > 0.
        R: radius of the turning disk or fault (m), > 0.
    """
    return density * G_EARTH * LID_OVERBURDEN * R


def lam_si(density: float, g: float, R: float, P_ext: float) -> float:
    """lam = rho g (0.1 R) / P_ext from SI inputs; exactly inf for P_ext = 0.

    Args:
        density: bulk density (kg/m^3), > 0.
        g: gravity (m/s^2), >= 0.
        R: radius of the turning disk or fault (m), > 0.
        P_ext: lid pressure (Pa), >= 0.
    Raises:
        ValueError: g = P_ext = 0 (no stress at all, no band is defined).
    """
    if P_ext == 0:
        if g == 0:
            raise ValueError("g = 0 with P = 0 leaves the layer without any pressure")
        return math.inf
    return density * g * LID_OVERBURDEN * R / P_ext


def lam_dimensionless(g_tilde: float, P_tilde: float) -> float:
    """lam = g~/P~ (the paper's definition); inf for P~ = 0, 0 for g~ = 0.

    Raises:
        ValueError: g~ = P~ = 0.
    """
    if P_tilde == 0:
        if g_tilde == 0:
            raise ValueError("g = 0 with P = 0 leaves the layer without any pressure")
        return math.inf
    return g_tilde / P_tilde


def lid_pressure_for(lam: float, density: float, g: float, R: float) -> float:
    """The lid pressure P_ext (Pa) that gives lam: rho g (0.1 R) / lam (0 for lam = inf).

    The inverse of lam_si, used to state a prediction made in lam in pascals.
    """
    if math.isinf(lam):
        return 0.0
    if lam == 0:
        return math.inf
    return density * g * LID_OVERBURDEN * R / lam
