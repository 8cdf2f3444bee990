"""The open -> closed transition of one lam, resolved to one lattice row, tail included.

H is quantised: a lattice of R/d grains per R has round(H R/d) rows, so one row (H/R = d/R) is
the finest step in H that means anything. For each lam the finder

1. brackets the crossover: starting at the continuum band's threshold (narrow.open_threshold)
   it steps down until a row is on the plateau (open fraction >= `plateau`, 0.99) and up until
   a row is in the tail (open fraction bounded below `floor`, 1e-3), doubling the step;
2. fills every row between the last plateau row and the first tail row, by bisection of the
   gaps whose ends are not both on the plateau or both in the tail (the open fraction falls
   with H, so a gap between two plateau rows, or two tail rows, holds no information);
3. samples each row's tail: a row whose open fraction is small gets more bands (new replicas,
   pooled) until at least `min_open_bands` open bands are counted or the fraction is bounded
   below `floor` (95 % Clopper-Pearson upper bound), up to `max_bands` bands per row.

Per lam it reports H*(lam) (open fraction 1/2, with an interval), the decay's range
(0.99 -> 1e-3), the whole curve with binomial (Clopper-Pearson) and replica-jackknife intervals,
and how many cases and bands it needed against a uniform one-row grid giving the same curve.

Why counts and two kinds of interval: Omega_H(0)/Omega is the fraction of open bands, so the
curve is a count k of N. Bands within one replica are correlated (an open band tends to stay
open for a few bands), so the binomial interval is too narrow where the fraction is moderate;
the replica jackknife sees that correlation, but needs open bands in several replicas.

Every row case runs from its own Case (seed derived from the scenario's seed, lam, row and
pass), so the finder's decisions, and its numbers, are reproducible; with a `cache` folder each
finished row case is kept on disk and a rerun after a kill replays them instead of recomputing.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from ..model.case import Case
from ..model.physics import format_lam

__all__ = ["FinderSettings", "RowCounts", "find_transition", "find_transitions",
           "assemble_transitions", "row_key", "RowCache", "MemoryRowCache", "row_case",
           "clopper_pearson", "simulate_counts", "open_counts"]


@dataclass(frozen=True)
class FinderSettings:
    """How hard the finder looks (scenario section `transitions`, CLI `threshold`).

    Attributes:
        plateau: a row with open fraction >= this is on the plateau (0.99).
        floor: a row whose open fraction is bounded below this is in the tail (1e-3).
        min_open_bands: a tail row gets bands until this many open bands are counted (20) ...
        max_bands: ... or until this many bands are counted in all (pooled over replicas and
            passes; per row), whichever comes first after the fraction is bounded below floor.
        confidence: two-sided level of every interval (0.95).
    """
    plateau: float = 0.99
    floor: float = 1e-3
    min_open_bands: int = 20
    max_bands: int = 100_000
    confidence: float = 0.95

    def __post_init__(self):
        for key, ok, allowed in (
                ("plateau", 0.5 < self.plateau < 1, "in (0.5, 1)"),
                ("floor", 0 < self.floor < 0.5, "in (0, 0.5)"),
                ("min_open_bands", isinstance(self.min_open_bands, int)
                 and self.min_open_bands >= 1, "an integer >= 1"),
                ("max_bands", isinstance(self.max_bands, int) and self.max_bands >= 1,
                 "an integer >= 1"),
                ("confidence", 0 < self.confidence < 1, "in (0, 1)")):
            if not ok:
                raise ValueError(f"transitions.{key} must be {allowed} (got "
                                 f"{getattr(self, key)!r})")


def clopper_pearson(k: int, n: int, confidence: float = 0.95):
    """Exact binomial interval [lo, hi] of k successes in n trials."""
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


@dataclass
class RowCounts:
    """Open-band counts of one row, pooled over passes (each pass: new replicas).

    k, n: per replica of every pass, open bands and bands counted.
    """
    row: int
    H_over_R: float
    k: list = field(default_factory=list)
    n: list = field(default_factory=list)
    passes: int = 0
    bands_computed: int = 0        # burn-in included: the cost
    nodes_settled: int = 0
    seconds: float = 0.0

    @property
    def n_open(self) -> int:
        return int(sum(self.k))

    @property
    def n_bands(self) -> int:
        return int(sum(self.n))

    @property
    def fraction(self) -> float:
        return self.n_open / self.n_bands

    def stderr(self):
        """Replica-jackknife stderr of the pooled fraction (None: fewer than 2 replicas)."""
        k, n = np.asarray(self.k, float), np.asarray(self.n, float)
        B = k.size
        if B < 2:
            return None
        loo = (k.sum() - k) / (n.sum() - n)
        return float(math.sqrt((B - 1) / B * np.sum((loo - loo.mean()) ** 2)))

    def to_json(self, confidence: float) -> dict:
        lo, hi = clopper_pearson(self.n_open, self.n_bands, confidence)
        # all replicas open, or none: the jackknife says 0 +- 0, which is no error bar
        se = self.stderr() if 0 < self.n_open < self.n_bands else None
        jk = None
        if se is not None:
            q = float(stats.t.ppf(0.5 + confidence / 2, len(self.k) - 1))
            jk = [max(0.0, self.fraction - q * se), min(1.0, self.fraction + q * se)]
        return {"row": self.row, "H_over_R": self.H_over_R, "n_open": self.n_open,
                "n_bands": self.n_bands, "fraction_open": self.fraction, "stderr": se,
                "binomial_interval": [lo, hi], "jackknife_interval": jk,
                "replicas": len(self.k), "passes": self.passes,
                "bands_computed": self.bands_computed, "nodes_settled": self.nodes_settled,
                "seconds": self.seconds}


def _derived_seed(seed: int, lam: float, row: int, pass_: int) -> int:
    text = f"{seed}:{format_lam(lam)}:{row}:{pass_}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


def row_case(base: Case, lam: float, row: int, pass_: int = 0, bands: int | None = None) -> Case:
    """The Case of one pass of one row: the base case's physics and numerics at H = row d/R,
    only the band kinds recorded (no maps: the open fraction is all the finder needs)."""
    return base.with_(H_over_R=row / base.R_over_d, lam=lam, g=None, P=None, accumulate=(),
                      target_stderr=(), seed=_derived_seed(base.seed, lam, row, pass_),
                      **({"bands": bands} if bands is not None else {}))


def open_counts(res) -> dict:
    """What a row case gives the finder: the open bands per replica of a simulate.Result, the
    bands per replica, and its cost."""
    from ..model.lattice import KIND_OPEN

    k = (res.records_kind == KIND_OPEN).sum(axis=1)
    return {"k": [int(x) for x in k], "n": [int(res.n_bands)] * len(k),
            "nodes_settled": int(res.extra.get("nodes_settled") or 0),
            "seconds": float(res.seconds)}


def simulate_counts(case: Case, threads=None) -> dict:
    """The default runner: simulate the case and count its open bands per replica."""
    from ..model.simulate import simulate

    return open_counts(simulate(case, threads=threads))


def row_key(case: Case) -> str:
    """A row case's key: its whole Case (so changed settings never reuse an old number)."""
    return hashlib.sha256(json.dumps(case.to_json(), sort_keys=True).encode()).hexdigest()[:24]


class RowCache:
    """Finished row cases on disk, keyed by the whole Case (so changed settings never reuse an
    old number); each file is written atomically."""

    def __init__(self, folder):
        self.folder = Path(folder)

    def _path(self, case: Case) -> Path:
        return self.folder / f"{row_key(case)}.json"

    def all(self) -> dict:
        """{key: counts} of every readable row case kept (what a worker may replay)."""
        out = {}
        for p in sorted(self.folder.glob("*.json")) if self.folder.is_dir() else []:
            try:
                out[p.stem] = json.loads(p.read_text())["counts"]
            except (ValueError, KeyError, UnicodeDecodeError):
                continue
        return out

    def put_key(self, key: str, case_json: dict, counts: dict):
        """Keep a row case computed elsewhere (on a worker), under its key."""
        from ..results import write_json

        self.folder.mkdir(parents=True, exist_ok=True)
        write_json(self.folder / f"{key}.json", {"case": case_json, "counts": counts})


    def get(self, case: Case):
        p = self._path(case)
        if not p.is_file():
            return None
        try:
            return json.loads(p.read_text())["counts"]
        except (ValueError, KeyError):       # unreadable: compute it again
            return None

    def put(self, case: Case, counts: dict):
        from ..results import write_json

        self.folder.mkdir(parents=True, exist_ok=True)
        write_json(self._path(case), {"case": case.to_json(), "counts": counts})


class MemoryRowCache:
    """A RowCache in memory, for a worker: replays `kept` ({key: counts}) and collects what it
    computes in `new` ({key: (case json, counts)}) for the client to keep."""

    def __init__(self, kept: dict):
        self.kept, self.new = dict(kept), {}

    def get(self, case: Case):
        return self.kept.get(row_key(case))

    def put(self, case: Case, counts: dict):
        self.new[row_key(case)] = (case.to_json(), counts)


class _Sampler:
    def __init__(self, base, lam, settings, runner, cache, on_case, stop):
        self.base, self.lam, self.s = base, lam, settings
        self.runner, self.cache, self.on_case, self.stop = runner, cache, on_case, stop
        self.rows: dict[int, RowCounts] = {}
        self.cases = 0
        # the fluctuation-free lattice band: every band is the same, nothing to sample
        self.exact = base.distribution == "constant"

    def _run(self, case):
        if self.stop is not None and self.stop():
            raise KeyboardInterrupt
        counts = self.cache.get(case) if self.cache is not None else None
        if counts is None:
            counts = self.runner(case)
            if self.cache is not None:
                self.cache.put(case, counts)
        self.cases += 1
        if self.on_case is not None:
            self.on_case(case, counts)
        return counts

    def _add(self, rc: RowCounts, case: Case, counts: dict):
        rc.k += counts["k"]
        rc.n += counts["n"]
        rc.passes += 1
        rc.bands_computed += case.replicas * (case.bands + case.burn_in)
        rc.nodes_settled += counts["nodes_settled"]
        rc.seconds += counts["seconds"]

    def needs_more(self, rc: RowCounts) -> int:
        """Bands still wanted for the tail (0: enough)."""
        s, k, n = self.s, rc.n_open, rc.n_bands
        if self.exact or k >= s.min_open_bands or n >= s.max_bands:
            return 0
        if clopper_pearson(k, n, s.confidence)[1] < s.floor:
            return 0
        if rc.fraction > 0.5:     # a moderate or high fraction is not a tail
            return 0
        # the fewest bands that give min_open_bands at the fraction seen, or bound it below
        # floor at that fraction, whichever comes first (with none open yet: the count that
        # bounds 0 of it below floor, ln(alpha/2) / ln(1 - floor), ~3.7/floor at 95 %)
        p = rc.fraction
        want = (s.min_open_bands / p if k > 0
                else math.log((1 - s.confidence) / 2) / math.log1p(-s.floor))
        m = n if k > 0 else want
        while k > 0 and m < want:
            m *= 1.25
            if clopper_pearson(int(round(p * m)), int(m), s.confidence)[1] < s.floor:
                break
        return int(min(s.max_bands, math.ceil(1.1 * min(want, m))) - n)

    def row(self, r: int) -> RowCounts:
        if r in self.rows:
            return self.rows[r]
        rc = RowCounts(row=r, H_over_R=r / self.base.R_over_d)
        case = row_case(self.base, self.lam, r, 0)
        self._add(rc, case, self._run(case))
        while (more := self.needs_more(rc)) > 0:
            per = max(self.base.bands, math.ceil(more / self.base.replicas))
            case = row_case(self.base, self.lam, r, rc.passes, bands=per)
            self._add(rc, case, self._run(case))
        self.rows[r] = rc
        return rc

    def plateau(self, r):
        return self.row(r).fraction >= self.s.plateau

    def tail(self, r):
        rc = self.row(r)
        return (rc.fraction < self.s.floor
                or (not self.exact) and clopper_pearson(rc.n_open, rc.n_bands, self.s.confidence)[1] < self.s.floor)


def _crossing(rows, level, key=lambda r: r["fraction_open"]):
    """H where the curve first crosses `level` going down, or None if it never does.

    Returns (H, how, (row_a, row_b)): "interpolated" linearly in logit(fraction) between the two bracketing
    rows; "between_rows" (the midpoint) when one of them is exactly 0 or 1, where a logit does
    not exist (the deterministic model's step, or a tail row without an open band).
    """
    def logit(p):
        return math.log(p / (1 - p))

    for a, b in zip(rows, rows[1:]):
        pa, pb = key(a), key(b)
        if pa >= level > pb:
            if pb <= 0 or pa >= 1:
                return 0.5 * (a["H_over_R"] + b["H_over_R"]), "between_rows", (a, b)
            t = (logit(pa) - logit(level)) / (logit(pa) - logit(pb))
            return a["H_over_R"] + t * (b["H_over_R"] - a["H_over_R"]), "interpolated", (a, b)
    return None


def find_transition(base: Case, lam: float, settings: FinderSettings = FinderSettings(), *,
                    runner=None, cache=None, on_case=None, stop=None, start_row=None) -> dict:
    """Locate and sample the open -> closed transition of one lam (module docstring).

    Args:
        base: the case settings (R/d, stencil, P(mu), replicas, bands, burn-in, seed, ...);
            its H and lam are replaced row by row.
        lam: g~/P~ in [0, inf].
        settings: FinderSettings.
        runner: callable(Case) -> {"k": [...], "n": [...], "nodes_settled", "seconds"}
            (default: simulate the case and count its open bands per replica).
        cache: RowCache (or None): finished row cases are kept and replayed.
        on_case: callable(case, counts) after every row case (progress).
        stop: callable() -> bool, checked before every row case (KeyboardInterrupt if true).
        start_row: first row to look at (default: the continuum band's threshold).
    Returns:
        dict: JSON-ready; lam, H_star {value, interval}, decay {H_plateau, H_floor}, rows (the
        curve, by row), cost {cases, bands_computed, nodes_settled, seconds}, uniform_grid
        {rows, cases, bands_computed}, settings.
    """
    runner = runner or simulate_counts
    sp = _Sampler(base, lam, settings, runner, cache, on_case, stop)
    Rd = base.R_over_d
    top = int(round(10 * Rd))            # H/R <= 10: the largest layer a case accepts
    if start_row is None:
        from ..model.narrow.band import open_threshold

        start_row = int(round(open_threshold(lam) * Rd))
    r0 = min(max(start_row, 1), top)
    _bracket(sp, r0, top)
    _fill(sp)
    rows = [sp.rows[r].to_json(settings.confidence) for r in sorted(sp.rows)]
    return _report(base, lam, settings, sp, rows)


def _bracket(sp: _Sampler, r0: int, top: int):
    """Step 1, bracket: from r0 down to a plateau row, up to a tail row (doubling steps)."""
    lo, step = r0, 1
    while not sp.plateau(lo) and lo > 1:
        lo, step = max(1, lo - step), 2 * step
    hi, step = r0, 1
    while not sp.tail(hi) and hi < top:
        hi, step = min(top, hi + step), 2 * step


def _fill(sp: _Sampler):
    """Step 2, fill: bisect every gap whose ends are not both plateau or both tail."""
    changed = True
    while changed:
        changed = False
        known = sorted(sp.rows)
        for a, b in zip(known, known[1:]):
            if b - a > 1 and not ((sp.plateau(a) and sp.plateau(b)) or (sp.tail(a) and sp.tail(b))):
                sp.row((a + b) // 2)
                changed = True
                break


def _bound(side):
    """Key of the curve of an interval bound (jackknife where it exists, else binomial)."""
    def key(r):
        iv = r["jackknife_interval"] or r["binomial_interval"]
        return iv[side]
    return key


def _h_star(rows, exact: bool):
    """H*: where the curve, and the curves of its interval bounds, cross 1/2 (None if never)."""
    star = _crossing(rows, 0.5)
    H_star = None
    if star is not None:
        a, b = star[2]
        if exact:           # no statistics: the step is somewhere between the two rows
            interval = [a["H_over_R"], b["H_over_R"]]
        else:
            star_lo = _crossing(rows, 0.5, _bound(0))     # the lower curve crosses 1/2 first
            star_hi = _crossing(rows, 0.5, _bound(1))
            lo_h = star_lo[0] if star_lo is not None else rows[0]["H_over_R"]
            hi_h = star_hi[0] if star_hi is not None else rows[-1]["H_over_R"]
            interval = [min(lo_h, star[0]), max(hi_h, star[0])]
            if star[1] == "between_rows":
                interval = [min(interval[0], a["H_over_R"]), max(interval[1], b["H_over_R"])]
        H_star = {"value": star[0], "how": star[1], "interval": interval}
    return H_star


def _report(base: Case, lam: float, settings: FinderSettings, sp: _Sampler, rows) -> dict:
    """The JSON-ready result: H*, the decay's range, the curve, the cost, the uniform grid."""
    d99 = _crossing(rows, settings.plateau)
    dfl = _crossing(rows, settings.floor)
    bands = [r["n_bands"] for r in rows]
    per_pass = base.replicas * base.burn_in
    span = rows[-1]["row"] - rows[0]["row"] + 1
    return {
        "lam": format_lam(lam),
        "R_over_d": base.R_over_d,
        "H_star": _h_star(rows, sp.exact),
        "decay": {"H_plateau": None if d99 is None else {"value": d99[0], "how": d99[1]},
                  "H_floor": None if dfl is None else {"value": dfl[0], "how": dfl[1]},
                  "plateau": settings.plateau, "floor": settings.floor},
        "rows": rows,
        "cost": {"cases": sp.cases, "rows": len(rows),
                 "bands_computed": int(sum(r["bands_computed"] for r in rows)),
                 "nodes_settled": int(sum(r["nodes_settled"] for r in rows)),
                 "seconds": float(sum(r["seconds"] for r in rows))},
        # the same curve from a uniform one-row grid over the same rows: every row would
        # need the largest band count any row needed, in one pass (one burn-in)
        "uniform_grid": {"rows": span, "cases": span,
                         "bands_computed": int(span * (max(bands) + per_pass))},
    }


def find_transitions(base: Case, lams, settings: FinderSettings = FinderSettings(), **kw) -> dict:
    """find_transition for each lam; {"settings": ..., "lams": [...], "cost": totals}."""
    return assemble_transitions(base, settings, [find_transition(base, lam, settings, **kw)
                                                 for lam in lams])


def assemble_transitions(base: Case, settings: FinderSettings, out: list) -> dict:
    """The result of find_transitions from each lam's find_transition result, in lam order
    (wherever each was found: here, or each on its own cluster worker)."""
    tot = {k: sum(t["cost"][k] for t in out) for k in ("cases", "rows", "bands_computed",
                                                       "nodes_settled", "seconds")}
    uni = {k: sum(t["uniform_grid"][k] for t in out) for k in ("cases", "bands_computed")}
    return {"settings": {"plateau": settings.plateau, "floor": settings.floor,
                         "min_open_bands": settings.min_open_bands,
                         "max_bands": settings.max_bands, "confidence": settings.confidence,
                         "base_case": {k: v for k, v in base.to_json().items()
                                       if k not in ("H_over_R", "g", "P", "lam", "accumulate",
                                                    "target_stderr", "table")}},
            "lams": out, "cost": tot, "uniform_grid": uni}
