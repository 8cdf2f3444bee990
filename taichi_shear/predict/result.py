"""A prediction: what predict answers, as JSON and as text."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Prediction", "fmt_lam"]

_OBSERVABLES = ("R_H_over_R", "W_H_over_R", "Omega_H0")


def fmt_lam(lam: float):
    """lam for JSON: a float, or "inf"."""
    return "inf" if math.isinf(lam) else lam


def _public(obs):
    """An observable as the JSON shows it: value, interval (the prediction interval), the fit's
    interval alone and its standard error."""
    if obs is None:
        return None
    return {"value": obs["value"], "interval": obs["prediction_interval"],
            "fit_interval": obs["interval"], "se": obs["se"]}


@dataclass
class Prediction:
    """The answer of ``taichi_shear.predict``.

    Attributes:
        point: the inputs.Point (H/R, lam, R/d, the SI values).
        kind: "open" (Omega_H(0)/Omega >= 1/2: the zone reaches the top most of the time) or
            "closed".
        observables: {"R_H_over_R", "W_H_over_R", "Omega_H0"} as laws.evaluate gives them
            (None where the law does not apply: R_H and W_H of a closed zone).
        laws: the rest of laws.evaluate's answer (H_c, H_star, f, f_W).
        confidence: level of the intervals.
        constants: the constants.Constants used.
        warnings: one-line strings (range, grain size, near the transition).
        profile: {"r_over_R", "omega_over_Omega", "low", "high", "form"} at the top.
    """
    point: object
    kind: str
    observables: dict
    laws: dict
    confidence: float
    constants: object
    warnings: list = field(default_factory=list)
    profile: dict | None = None

    def to_json(self) -> dict:
        p = self.point
        out = {"inputs": p.inputs, "units": p.units, "lam": fmt_lam(p.lam),
               "H_over_R": p.H_over_R, "R_over_d": p.R_over_d,
               "g_tilde": p.g_tilde, "P_tilde": p.P_tilde, "kind": self.kind,
               "confidence": self.confidence}
        for name in _OBSERVABLES:
            out[name] = _public(self.observables.get(name))
        om = self.observables["Omega_H0"]
        out["chance_open"] = {"value": om["value"], "interval": om["prediction_interval"],
                              "meaning": "fraction of the instantaneous bands that reach the "
                                         "top (= Omega_H(0)/Omega in the model)"}
        out["H_c_over_R"] = self.laws["H_c_over_R"]
        out["H_star_over_R"] = self.laws["H_star_over_R"]
        if p.si is not None:
            R = p.si["R"]
            scale = lambda o: None if o is None else {  # noqa: E731
                "value": o["value"] * R, "interval": [v * R for v in o["prediction_interval"]]}
            out["SI"] = {"R_H_m": scale(self.observables.get("R_H_over_R")),
                         "W_H_m": scale(self.observables.get("W_H_over_R")),
                         "H_c_m": self.laws["H_c_over_R"] * R,
                         "H_star_m": (None if self.laws["H_star_over_R"] is None
                                      else self.laws["H_star_over_R"] * R),
                         "g_m_s2": p.si["g"], "P_Pa": p.si["P"], "P0_Pa": p.si["P0"],
                         "density_kg_m3": p.si["density"], "H_m": p.si["H"], "R_m": R}
        out["profile"] = self.profile
        out["constants"] = {"source": self.constants.source, "notes": self.constants.notes,
                            "range": self.constants.to_json()["range"]}
        out["warnings"] = list(self.warnings)
        return out

    def text(self) -> str:
        """The answer as a few lines of text."""
        p = self.point
        pct = f"{100 * self.confidence:g} %"
        lam = "inf" if math.isinf(p.lam) else f"{p.lam:.4g}"
        lines = [f"H/R = {p.H_over_R:.4g}, lam = {lam}"
                 + (f", R/d = {p.R_over_d:.4g}" if p.R_over_d is not None else "")
                 + (f"  (g~ = {p.g_tilde:.4g}, P~ = {p.P_tilde:.4g})"
                    if p.g_tilde is not None else "")]
        if p.si is not None:
            lines.append(f"  from H = {p.si['H']:g} m, R = {p.si['R']:g} m, g = {p.si['g']:g} "
                         f"m/s^2, P = {p.si['P']:g} Pa, density = {p.si['density']:g} kg/m^3 "
                         f"(P0 = rho g_earth 0.1 R = {p.si['P0']:.4g} Pa)")
        om = self.observables["Omega_H0"]
        lines.append(f"kind: {self.kind} (the zone reaches the top in {_pct(om['value'])} of "
                     f"the bands)")
        lines.append(f"{'':14}{'value':>10}  {pct + ' interval':>22}")
        R = p.si["R"] if p.si is not None else None
        for name, label in (("R_H_over_R", "R_H/R"), ("W_H_over_R", "W_H/R"),
                            ("Omega_H0", "Omega_H(0)/Omega")):
            o = self.observables.get(name)
            if o is None:
                lines.append(f"{label:<16}{'-':>8}  (the zone is closed: no surface zone)")
                continue
            lo, hi = o["prediction_interval"]
            row = f"{label:<16}{_num(o['value']):>8}  [{_num(lo)}, {_num(hi)}]"
            if R is not None and name != "Omega_H0":
                row += (f"   = {o['value'] * R:.4g} m [{lo * R:.4g}, {hi * R:.4g}]")
            lines.append(row)
        hs = self.laws["H_star_over_R"]
        lines.append(f"H_c/R = {self.laws['H_c_over_R']:.4f} (Omega_H(0) starts to fall)"
                     + (f", H*/R = {hs:.4f} (open half of the time)" if hs is not None else ""))
        src = self.constants.source
        lines.append("constants: " + (src.get("constants") or src.get("run") or src.get("fits")
                                      or "?"))
        for note in self.constants.notes:
            lines.append(f"  note: {note}")
        for w in self.warnings:
            lines.append(f"warning: {w}")
        return "\n".join(lines)


def _num(x: float) -> str:
    """Four decimals, or four significant digits below 0.001 (a far tail of Omega_H(0))."""
    return f"{x:.4f}" if x == 0 or abs(x) >= 1e-3 else f"{x:.3g}"


def _pct(x: float) -> str:
    if x < 1e-4:
        return "< 0.01 %"
    if x >= 0.9995:
        return "100 %"
    if x >= 0.01:
        return f"{100 * x:.1f} %"
    return f"{100 * x:.2g} %"
