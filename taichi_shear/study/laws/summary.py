"""Reading a run's summary.json for the fits: the cases' points and the transitions' rows.

Both are validated: a malformed summary is a FitError, not a silent skip. ``collect_points``
gives one observable of the cases (stderr raised to the floor, ``STDERR_FLOOR``; open cases
only where asked, ``MIN_OPEN_FRACTION``); ``read_transitions`` the open-transition records of
``summary["transitions"]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List

import numpy as np

from .logistic import parse_lam
from .result import FitError, json_key

__all__ = ["STDERR_FLOOR", "MIN_OPEN_FRACTION", "Points", "as_case_list", "finite_number",
           "case_h_lam", "fraction_open", "lam_key", "collect_points", "read_transitions",
           "lam_list"]

#: Smallest stderr used as a weight, in the observable's own unit (see the package docstring).
STDERR_FLOOR = 1e-3
#: A case counts as "open" for the position and width fits when at least this fraction of its
#: bands is open (a missing/null fraction_open is taken as open: the value then decides alone).
MIN_OPEN_FRACTION = 0.5


@dataclass
class Points:
    """One observable of the cases, one entry per case that has it."""
    H: np.ndarray        # H/R
    lam: np.ndarray      # lam as float (inf allowed)
    keys: List[Any]      # lam as given, one canonical key per distinct lam value
    y: np.ndarray        # observable value
    sig: np.ndarray      # floored stderr
    fo: np.ndarray       # fraction_open of the case (NaN where null)

    @property
    def n(self) -> int:
        return int(self.H.size)

    def groups(self):
        """(key, index array) per distinct lam, in increasing lam."""
        out = []
        for value in np.unique(self.lam):
            idx = np.flatnonzero(self.lam == value)
            out.append((self.keys[idx[0]], idx))
        return out

    def subset(self, mask) -> "Points":
        idx = np.flatnonzero(mask)
        return Points(self.H[idx], self.lam[idx], [self.keys[i] for i in idx], self.y[idx],
                      self.sig[idx], self.fo[idx])


def as_case_list(cases) -> list:
    """The list of case dicts, given that list or the summary dict; FitError otherwise."""
    if isinstance(cases, dict):
        if "cases" not in cases:
            raise FitError("expected a list of cases or a summary dict with a 'cases' list")
        cases = cases["cases"]
    if not isinstance(cases, (list, tuple)):
        raise FitError(f"cases must be a list of dicts (got {type(cases).__name__})")
    for i, case in enumerate(cases):
        if not isinstance(case, dict):
            raise FitError(f"case {i} is a {type(case).__name__}, not a dict")
    return list(cases)


def finite_number(value, what: str) -> float:
    """value as a float; FitError (naming `what`) unless it is a finite number."""
    if value is None or isinstance(value, (bool, str)):
        raise FitError(f"{what} must be a finite number (got {value!r})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FitError(f"{what} must be a finite number (got {value!r})") from None
    if not math.isfinite(v):
        raise FitError(f"{what} must be a finite number (got {value!r})")
    return v


def case_h_lam(case: dict, i: int):
    """(H/R, lam as float) of case i, validated (every case is, used or not)."""
    h = finite_number(case.get("H_over_R"), f"case {i}: H_over_R")
    if h <= 0:
        raise FitError(f"case {i}: H_over_R must be > 0 (got {h!r})")
    if "lam" not in case:
        raise FitError(f"case {i}: no 'lam'")
    return h, parse_lam(case["lam"])


def fraction_open(case: dict, i: int) -> float:
    """fraction_open of case i, NaN where it is null or missing."""
    fo = case.get("fraction_open")
    return math.nan if fo is None else finite_number(fo, f"case {i}: fraction_open")


def _observable(case: dict, name: str, i: int):
    """(value, stderr) of an observable, or None where it does not exist for this case."""
    obs = case.get(name)
    if obs is None:
        return None
    if isinstance(obs, dict):
        if obs.get("value") is None:
            return None
        value = finite_number(obs["value"], f"case {i}: {name}.value")
        # A missing stderr is treated as 0, i.e. as "unknown, use the floor".
        err = obs.get("stderr")
        err = 0.0 if err is None else finite_number(err, f"case {i}: {name}.stderr")
        if err < 0:
            raise FitError(f"case {i}: {name}.stderr must be >= 0 (got {err!r})")
        return value, err
    return finite_number(obs, f"case {i}: {name}"), 0.0


def lam_key(lv: float, given):
    """Canonical key of a lam: "inf" for a free surface, else the value as given."""
    return "inf" if math.isinf(lv) else given


def collect_points(cases, name: str, *, open_only: bool, min_open_fraction: float,
                   floor: float) -> Points:
    """The cases' observable `name` as Points (stderr floored; open cases only if asked)."""
    if not (floor > 0 and math.isfinite(floor)):
        raise FitError(f"stderr floor must be a finite number > 0 (got {floor!r})")
    H, lam, keys, y, sig, fos = [], [], [], [], [], []
    canonical: Dict[float, Any] = {}
    for i, case in enumerate(as_case_list(cases)):
        h, lv = case_h_lam(case, i)
        fo = fraction_open(case, i)
        obs = _observable(case, name, i)
        if obs is None:
            continue
        if open_only and fo < min_open_fraction:        # NaN (null) compares False: open
            continue
        H.append(h)
        lam.append(lv)
        keys.append(canonical.setdefault(lv, lam_key(lv, case["lam"])))
        y.append(obs[0])
        sig.append(max(obs[1], floor))
        fos.append(fo)
    return Points(np.array(H, float), np.array(lam, float), keys, np.array(y, float),
                  np.array(sig, float), np.array(fos, float))


def read_transitions(source) -> Dict[float, dict]:
    """lam (float) -> {"lam", "H_star" (float or None), "rows" [(H, k, N), ...]} from the
    ``transitions`` record of summary.json (``source`` is that record, None, or a summary
    dict holding it). Absent: {}. Malformed: FitError."""
    if isinstance(source, dict) and "cases" in source:
        source = source.get("transitions")
    if source is None:
        return {}
    if not isinstance(source, dict) or not isinstance(source.get("lams"), list):
        raise FitError("transitions must be a dict with a 'lams' list")
    out: Dict[float, dict] = {}
    for j, entry in enumerate(source["lams"]):
        where = f"transitions.lams[{j}]"
        if not isinstance(entry, dict) or "lam" not in entry:
            raise FitError(f"{where}: must be a dict with a 'lam'")
        lv = parse_lam(entry["lam"])
        hs = entry.get("H_star")
        if hs is not None:
            if not isinstance(hs, dict):
                raise FitError(f"{where}.H_star must be null or a dict with a 'value'")
            hs = None if hs.get("value") is None else finite_number(hs["value"],
                                                                    f"{where}.H_star.value")
        rows = []
        for r, row in enumerate(entry.get("rows") or []):
            w = f"{where}.rows[{r}]"
            if not isinstance(row, dict):
                raise FitError(f"{w}: not a dict")
            h = finite_number(row.get("H_over_R"), f"{w}.H_over_R")
            k = finite_number(row.get("n_open"), f"{w}.n_open")
            n = finite_number(row.get("n_bands"), f"{w}.n_bands")
            if not (h > 0 and n > 0 and 0 <= k <= n):
                raise FitError(f"{w}: needs H_over_R > 0 and 0 <= n_open <= n_bands, n_bands > 0")
            rows.append((h, k, n))
        if lv in out:
            raise FitError(f"{where}: lam = {entry['lam']!r} appears twice")
        out[lv] = {"lam": entry["lam"], "H_star": hs, "rows": rows}
    return out


def lam_list(points: Points) -> str:
    """The distinct lam of some points, as a comma-separated list for messages."""
    return ", ".join(json_key(k) for k, _ in points.groups())
