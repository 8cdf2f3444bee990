"""The constants the laws are evaluated with: read from a fits.json, shipped, or the paper's.

A ``Constants`` holds, for each of the three laws, the parameter values, their covariance, the
fit's degrees of freedom and its residual scatter, plus the tables H_c(lam) (law 3) and
H_star(lam) (where the open fraction is 1/2, which bounds the width law's range), the range the
laws were fitted over and where they came from. ``laws.py`` evaluates them.

Sources:

* ``shipped()``: the project's laws for the default material at R/d = 100, kept in
  ``data/default_laws.json`` (built by ``constants_from_run`` from the laws run
  ``benchmarks/calibration/logn_s6``, whose provenance the file carries);
* ``from_fits(path)``: another fits.json (its summary.json beside it, if present, gives the
  fitted range and the residual scatter of law 3);
* ``paper()``: the paper's a, b, c, beta, alpha; what the paper does not print is taken from the
  shipped laws and listed in ``notes``.

Residual scatter (the honest widening of an interval, laws.py): law 1 the fit's unweighted RMS
residual of R_H/R (``rms_residual``); law 2 the RMS residual of ln W_H/R (the fit's
``collapse_rms``: ln(W/(R f_W)) - beta ln(H/R)); law 3 the RMS residual of
u = ln(-ln(Omega_H(0)/Omega)) about alpha ln(H~/sigma) over the decaying rows
(0 < k/N < 0.99, H > H_c), computed from summary.json's count rows.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

__all__ = ["Constants", "ConstantsError", "PAPER", "shipped", "from_fits", "paper",
           "constants_from_run", "SHIPPED_PATH"]

SHIPPED_PATH = os.path.join(os.path.dirname(__file__), "data", "default_laws.json")

#: The paper's printed constants (Fig. 4c: a ~ 2.7, b ~ -1.7, c ~ 1.5; eq. WHR: beta = 2/3;
#: eq. OmegaH: alpha ~ 2.8).
PAPER = {"a": 2.7, "b": -1.7, "c": 1.5, "beta": 2.0 / 3.0, "alpha": 2.8}

_POSITION = ("a", "b", "c")
_WIDTH = ("a_W", "b_W", "c_W", "beta")
_SCHEMA = "taichi_shear.predict.constants/1"


class ConstantsError(ValueError):
    """A fits.json (or shipped file) that cannot be used: one line saying why."""


@dataclass
class Constants:
    """Parameters, covariances and tables of the three laws (see the module docstring).

    Attributes:
        position: {"params": {a, b, c}, "covariance": 3x3 list, "dof", "scatter"}.
        width: {"params": {a_W, b_W, c_W, beta}, "covariance": 4x4, "dof", "scatter",
            "kappa"}.
        axial: {"params": {alpha, sigma}, "H_c": [[lam, value], ...] (lam float, inf last),
            "covariance": over (alpha, sigma, H_c...), "dof", "scatter" (None: unknown)}.
        H_star: [[lam, H_star/R], ...], the open fraction's 1/2 crossing per fitted lam.
        range: {"lam": [min, max], "H_over_R": [min, max] or None, "R_over_d": int or None,
            "Omega_H0_floor": the smallest open fraction the rows resolved, or None}.
        confidence: the level of the fit's own intervals (informative only).
        source: where they came from (path, provenance), JSON-ready.
        notes: which quantities come from where (the paper's constants).
    """
    position: dict
    width: dict
    axial: dict
    H_star: list
    range: dict
    confidence: float = 0.95
    source: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def to_json(self) -> dict:
        enc = lambda v: "inf" if isinstance(v, float) and math.isinf(v) else v  # noqa: E731
        out = {"schema": _SCHEMA, "confidence": self.confidence, "source": self.source,
               "notes": list(self.notes),
               "position": self.position, "width": self.width,
               "axial": {**self.axial, "H_c": [[enc(l), v] for l, v in self.axial["H_c"]]},
               "H_star": [[enc(l), v] for l, v in self.H_star],
               "range": {**self.range, "lam": [enc(v) for v in self.range["lam"]]}}
        return out

    @classmethod
    def from_json(cls, d: dict, where: str) -> "Constants":
        try:
            if d.get("schema") != _SCHEMA:
                raise ConstantsError(f"{where}: not a predict constants file")
            lam = lambda v: math.inf if v == "inf" else float(v)  # noqa: E731
            axial = dict(d["axial"])
            axial["H_c"] = [[lam(l), float(v)] for l, v in axial["H_c"]]
            rng = dict(d["range"])
            rng["lam"] = [lam(v) for v in rng["lam"]]
            return cls(position=d["position"], width=d["width"], axial=axial,
                       H_star=[[lam(l), float(v)] for l, v in d["H_star"]], range=rng,
                       confidence=float(d["confidence"]), source=d.get("source", {}),
                       notes=list(d.get("notes", [])))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ConstantsError):
                raise
            raise ConstantsError(f"{where}: malformed ({type(exc).__name__}: {exc})") from None


def _lam_of(key) -> float:
    if isinstance(key, str) and key.strip().lower() in ("inf", "+inf", "infinity"):
        return math.inf
    value = float(key)
    if not (value >= 0):
        raise ValueError(f"lam {key!r} is not >= 0")
    return value


def _finite(x, what):
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
        raise ConstantsError(f"{what} must be a finite number (got {x!r})")
    return float(x)


def _square(cov, n, what):
    if not (isinstance(cov, list) and len(cov) == n
            and all(isinstance(r, list) and len(r) == n for r in cov)):
        raise ConstantsError(f"{what}.covariance must be a {n}x{n} list")
    return [[_finite(v, f"{what}.covariance") for v in r] for r in cov]


def _block(fits: dict, law: str, names):
    d = fits.get(law)
    if not isinstance(d, dict) or "error" in d or "params" not in d:
        why = d.get("error") if isinstance(d, dict) and "error" in d else "missing"
        raise ConstantsError(f"fits.json: the {law} fit is not usable ({why})")
    params = {n: _finite(d["params"].get(n), f"{law}.params.{n}") for n in names}
    if list(d.get("param_names", names))[:len(names)] != list(names):
        raise ConstantsError(f"fits.json: {law}.param_names must start with {list(names)}")
    return d, params


def constants_from_fits(fits: dict, summary: dict | None = None, source: dict | None = None
                        ) -> Constants:
    """Constants from a fits.json dict (and, optionally, the run's summary.json dict).

    Raises:
        ConstantsError: a law missing or failed, a non-finite number, a malformed table.
    """
    if not isinstance(fits, dict):
        raise ConstantsError("fits.json must hold a JSON object")
    pos, pp = _block(fits, "position", _POSITION)
    wid, wp = _block(fits, "width", _WIDTH)
    ax = fits.get("axial")
    if not isinstance(ax, dict) or "error" in ax or "params" not in ax:
        raise ConstantsError(f"fits.json: the axial fit is not usable "
                             f"({ax.get('error') if isinstance(ax, dict) else 'missing'})")
    try:
        hc = sorted((_lam_of(k), _finite(v, f"axial.params.H_c[{k}]"))
                    for k, v in ax["params"]["H_c"].items())
        names = ax["param_names"]
        hc_names = [_lam_of(n[len("H_c["):-1]) for n in names[2:]]
        hstar = wid.get("extra", {}).get("H_star", {})
        H_star = sorted((_lam_of(k), _finite(v["value"], f"H_star[{k}]"))
                        for k, v in hstar.items() if v.get("value") is not None)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConstantsError(f"fits.json: malformed axial or width table ({exc})") from None
    if hc_names != [l for l, _ in hc] or names[:2] != ["alpha", "sigma"]:
        raise ConstantsError("fits.json: axial.param_names must be alpha, sigma, H_c[lam]... "
                             "in increasing lam")
    position = {"params": pp, "covariance": _square(pos["covariance"], 3, "position"),
                "dof": int(pos["dof"]), "scatter": _finite(pos["rms_residual"], "rms_residual")}
    width = {"params": wp, "covariance": _square(wid["covariance"], 4, "width"),
             "dof": int(wid["dof"]), "scatter": _finite(wid["collapse_rms"], "collapse_rms"),
             "kappa": wid.get("extra", {}).get("kappa")}
    axial = {"params": {n: _finite(ax["params"][n], f"axial.params.{n}")
                        for n in ("alpha", "sigma")},
             "H_c": [[l, v] for l, v in hc],
             "covariance": _square(ax["covariance"], 2 + len(hc), "axial"),
             "dof": int(ax["dof"]), "scatter": None}
    lams = [l for l, _ in hc]
    rng = {"lam": [min(lams), max(lams)], "H_over_R": None, "R_over_d": None,
           "Omega_H0_floor": None}
    c = Constants(position, width, axial, [[l, v] for l, v in H_star], rng,
                  confidence=float(fits.get("confidence", 0.95)), source=source or {})
    if summary is not None:
        _from_summary(c, summary)
    return c


def _from_summary(c: Constants, summary: dict):
    """The fitted H/R range, R/d, the rows' floor and law 3's residual scatter in u."""
    from . import laws   # the law functions, for law 3's residuals

    cases = summary.get("cases") or []
    heights = [k["H_over_R"] for k in cases if isinstance(k, dict) and k.get("R_H_over_R")
               and (k.get("fraction_open") or 0) >= 0.5]
    if heights:
        c.range["H_over_R"] = [min(heights), max(k["H_over_R"] for k in cases)]
    rds = {k.get("R_over_d") for k in cases if isinstance(k, dict)}
    c.range["R_over_d"] = rds.pop() if len(rds) == 1 else None
    resid, floor = [], None
    for entry in (summary.get("transitions") or {}).get("lams", []):
        lv = _lam_of(entry["lam"])
        for row in entry.get("rows") or []:
            q = row["n_open"] / row["n_bands"]
            if 0 < q < 0.99:
                floor = q if floor is None else min(floor, q)
                u = laws.axial_u(c, row["H_over_R"], lv)
                if u is not None:
                    resid.append(math.log(-math.log(q)) - u)
    if resid:
        c.axial["scatter"] = math.sqrt(sum(r * r for r in resid) / len(resid))
        c.range["Omega_H0_floor"] = floor


def _read_json(path, what):
    try:
        with open(path, "r", encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise ConstantsError(f"{what}: no such file {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConstantsError(f"{what}: {path} is not readable JSON "
                             f"({type(exc).__name__})") from None


def from_fits(path) -> Constants:
    """Constants of the fits.json at ``path`` (a file, or a run directory holding one).

    Raises:
        ConstantsError: unreadable or unusable file (one line).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, "fits.json")
    fits = _read_json(path, "--fits")
    run = os.path.dirname(os.path.abspath(path))
    summary_path = os.path.join(run, "summary.json")
    summary = _read_json(summary_path, "--fits") if os.path.exists(summary_path) else None
    return constants_from_fits(fits, summary, source={"fits": path, "summary": (
        summary_path if summary is not None else None)})


def constants_from_run(run_dir, commit: str | None = None) -> Constants:
    """The shipped constants' builder: fits.json + summary.json + provenance.json of a laws run.

    Args:
        run_dir: the laws run directory (benchmarks/calibration/logn_s6 for the shipped file).
        commit: the commit the run was made from, if provenance.json does not say.
    """
    run_dir = os.fspath(run_dir)
    fits = _read_json(os.path.join(run_dir, "fits.json"), "laws run")
    summary = _read_json(os.path.join(run_dir, "summary.json"), "laws run")
    prov_path = os.path.join(run_dir, "provenance.json")
    prov = _read_json(prov_path, "laws run") if os.path.exists(prov_path) else {}
    source = {"run": run_dir.replace(os.sep, "/"), "commit": prov.get("commit", commit),
              **{k: prov.get(k) for k in ("scenario_file", "scenario_fingerprint", "seed",
                                          "model", "version", "numpy", "scipy", "taichi")},
              "material": (summary.get("transitions") or {}).get("settings", {}).get(
                  "base_case")}
    return constants_from_fits(fits, summary, source=source)


def shipped() -> Constants:
    """The project's laws for the default material at R/d = 100 (package data)."""
    return Constants.from_json(_read_json(SHIPPED_PATH, "shipped constants"), SHIPPED_PATH)


def paper() -> Constants:
    """The paper's a, b, c, beta, alpha; the rest from the shipped laws (listed in notes).

    The paper prints no uncertainties: the covariances are the shipped fit's (how well the same
    constants are determined in this model), centred on the paper's values.
    """
    c = shipped()
    c.position = {**c.position, "params": {k: PAPER[k] for k in _POSITION}}
    c.width = {**c.width, "params": {**c.width["params"], "beta": PAPER["beta"]}}
    c.axial = {**c.axial, "params": {**c.axial["params"], "alpha": PAPER["alpha"]}}
    c.source = {"constants": "paper", "borrowed_from": c.source}
    c.notes = [
        "a, b, c, beta, alpha: the paper's (Fig. 4c, eqs. WHR and OmegaH)",
        "not in the paper, taken from the shipped laws (default material, R/d 100): the width "
        "law's prefactor logistic a_W, b_W, c_W (the paper gives W_H/R only up to a factor), "
        "sigma and the table H_c(lam) of law 3 (the paper shows H_c only in the inset of "
        "Fig. 4e), H_star(lam), the fitted range, the residual scatter",
        "the paper prints no uncertainties: the intervals use the shipped fit's covariance of "
        "the same constants",
    ]
    return c


#: The command that writes the shipped file (recorded in it).
BUILD_COMMAND = ("python -c \"from taichi_shear.predict.constants import write_shipped; "
                 "write_shipped('benchmarks/calibration/logn_s6', '378facc')\"")


def write_shipped(run_dir, commit: str | None = None, path: str = SHIPPED_PATH) -> dict:
    """Build the shipped constants from a laws run and write them to ``path`` (package data)."""
    c = constants_from_run(run_dir, commit)
    c.source["built_by"] = BUILD_COMMAND
    d = c.to_json()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(d, fh, indent=1, allow_nan=False)
        fh.write("\n")
    return d
