"""Run one case: engine -> accumulators -> observables.

    from taichi_shear import Case, simulate
    result = simulate(Case(H_over_R=0.6, g=1, P=1))
    print(result.R_H)           # value ± stderr, R_H/R at the top surface
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .case import Case

from .observables import Estimate, axis_height, band_center_width, fractions, jackknife

__all__ = ["simulate", "Result"]

#: Bands per replica and kernel launch: small enough for a live progress bar, large enough
#: that launch overhead does not show.
CHUNK = 50


@dataclass
class Result:
    """Everything one case produced. Observables are computed on first access.

    Attributes:
        case: the Case.
        records_kind, records_end, records_cost: per-band records (B, bands) / (B, bands, 2).
        occurrence: (B, n_r, n_h) band counts, or None if not accumulated.
        omega_halves: (B, n_r, n_h) rotating-side counts in halves, or None.
        seconds: wall time of the relaxation (compile excluded), compile_seconds: set-up time.
        arch: the arch that ran it.
        records_span: (B, bands, 2) each band's leftmost and rightmost column (the linear
            cell only; None in the disk).

    The linear cell (case.geometry == "linear", model/linear.py) has X_H and profiles
    "X_h" instead of R_H and "R_h", and no Omega_H0 or h_axis: asking for them is an
    AttributeError, as for any attribute a geometry does not have.
    """
    case: Case
    records_kind: np.ndarray
    records_end: np.ndarray
    records_cost: np.ndarray
    occurrence: np.ndarray | None
    omega_halves: np.ndarray | None
    seconds: float
    compile_seconds: float
    arch: str = "cpu"
    extra: dict = field(default_factory=dict)
    records_span: np.ndarray | None = None

    @property
    def linear(self) -> bool:
        return self.case.geometry == "linear"

    def _only(self, geometry: str, name: str):
        if self.case.geometry != geometry:
            other = {"R_H": "X_H", "X_H": "R_H"}.get(name)
            hint = f" (it has {other})" if other else ""
            raise AttributeError(f"the {self.case.geometry} cell has no {name}{hint}")

    @property
    def n_bands(self) -> int:
        return int(self.records_kind.shape[1])

    @property
    def R_over_d(self) -> int:
        return self.case.R_over_d

    @cached_property
    def lattice(self):
        return self.case.lattice()

    @property
    def bands_per_s(self) -> float:
        total = self.case.replicas * (self.case.bands + self.case.burn_in)
        return total / self.seconds if self.seconds > 0 else float("inf")

    # --- maps ---
    def occurrence_probability(self) -> np.ndarray:
        """P(r, h): fraction of recorded bands through each node, (n_r, n_h)."""
        if self.occurrence is None:
            raise ValueError("this case did not accumulate 'occurrence'")
        return self.occurrence.sum(axis=0) / (self.occurrence.shape[0] * self.n_bands)

    def omega(self) -> np.ndarray:
        """omega(r, h)/Omega, (n_r, n_h)."""
        if self.omega_halves is None:
            raise ValueError("this case did not accumulate 'omega'")
        return self.omega_halves.sum(axis=0) / (2.0 * self.omega_halves.shape[0] * self.n_bands)

    # --- profiles ---
    @cached_property
    def profiles(self):
        """The profiles per height, a dict of "h" (h/R per row), "R_h" and "W_h" (an
        Estimate or None per row; "X_h" instead of "R_h" in the linear cell)."""
        if self.omega_halves is None:
            return None
        rows = [self._center_width(j) for j in range(self.lattice.n_h)]
        return {"h": np.arange(self.lattice.n_h) / self.R_over_d,
                "X_h" if self.linear else "R_h": [r for r, _ in rows],
                "W_h": [w for _, w in rows]}

    def _center_width(self, j: int):
        if self.linear:
            from .linear import center_width

            return center_width(self.omega_halves, self.n_bands, self.lattice, j)
        return band_center_width(self.omega_halves, self.n_bands, self.R_over_d, j, self.case.peak)

    @cached_property
    def _top(self):
        """(R_H or X_H, W_H) from the top row alone (what a target check needs, cheaply)."""
        if self.omega_halves is None:
            return None, None
        return self._center_width(self.lattice.j_top)

    @property
    def R_H(self) -> Estimate | None:
        """R_H/R at the top surface; None when no band reaches it."""
        self._only("disk", "R_H")
        return self._top[0]

    @property
    def X_H(self) -> Estimate | None:
        """The linear cell's X_H/R, the zone's centre at the top (the split at 0)."""
        self._only("linear", "X_H")
        return self._top[0]

    @property
    def side_edge_bands(self) -> int:
        """The linear cell's bands that reached a side edge of the lattice (0 when valid)."""
        self._only("linear", "side_edge_bands")
        from .linear import side_edge_bands

        return side_edge_bands(self.records_span, self.lattice.n_r)

    @property
    def W_H(self) -> Estimate | None:
        return self._top[1]

    def estimate(self, name: str) -> Estimate | None:
        """An observable by its target_stderr name (case.TARGET_OBSERVABLES)."""
        if name == "fraction_open":
            return self.fractions["open"]
        return getattr(self, name)          # R_H, W_H, Omega_H0, h_axis: the same names

    def targets_not_applicable(self) -> list | None:
        """The observables of case.target_stderr this case does not have (R_H of a closed
        zone, h_axis of an open one), by name; None: the case has no target."""
        if not self.case.target_stderr:
            return None
        return [name for name, _ in self.case.target_stderr if self.estimate(name) is None]

    def target_met(self) -> bool | None:
        """Whether the targets of case.target_stderr are met (None: the case has none). A
        target on an observable the case does not have is not applicable: it neither holds
        the sampling back nor ends it, so with no applicable target it is False (the case runs
        to its cap). One with no error estimate (yet) holds it back."""
        if not self.case.target_stderr:
            return None
        applicable = [(self.estimate(name), target) for name, target in self.case.target_stderr
                      if self.estimate(name) is not None]
        if not applicable:
            return False
        return all(e.stderr is not None and e.stderr <= target for e, target in applicable)

    @cached_property
    def Omega_H0(self) -> Estimate | None:
        """Omega_H(r=0)/Omega, omega on the axis at the top."""
        self._only("disk", "Omega_H0")
        if self.omega_halves is None:
            return None
        j_top = self.lattice.j_top
        per = np.stack([self.omega_halves[:, 0, j_top].astype(float),
                        np.full(self.omega_halves.shape[0], 2.0 * self.n_bands)], axis=1)
        return jackknife(lambda t: t[0] / t[1], per)

    @cached_property
    def fractions(self) -> dict:
        """Estimates of the fractions of band kinds, by kind ("open", "closed", "bottom")."""
        return fractions(self.records_kind)

    @cached_property
    def h_axis(self) -> Estimate | None:
        """Mean height h/R at which closed bands meet the axis."""
        self._only("disk", "h_axis")
        return axis_height(self.records_kind, self.records_end, self.R_over_d)

    def summary(self) -> dict:
        """The case's entry of summary.json."""
        if self.linear:
            from .linear import summary_entry

            return summary_entry(self)
        c = self.case
        ej = lambda e: None if e is None else e.to_json()  # noqa: E731
        return {
            "H_over_R": c.H_over_R, "g": c.g, "P": c.P,
            "lam": c.to_json()["lam"], "R_over_d": c.R_over_d, "stencil": c.stencil,
            "move_cost": c.move_cost, "peak": c.peak,
            "bands": c.bands, "replicas": c.replicas,
            # bands recorded per replica (fewer than `bands` when a target stopped it early)
            "bands_used": self.n_bands, "target_met": self.target_met(),
            # targets on observables this case does not have (neither held it back nor ended
            # it); null without a target
            "targets_not_applicable": self.targets_not_applicable(),
            # the engine's work (nodes settled by the relaxation, burn-in included): a cost
            # that does not depend on the machine
            "nodes_settled": self.extra.get("nodes_settled"),
            "R_H_over_R": ej(self.R_H), "W_H_over_R": ej(self.W_H), "Omega_H0": ej(self.Omega_H0),
            "fraction_open": self.fractions["open"].value,
            "fraction_closed": self.fractions["closed"].value,
            "fraction_bottom": self.fractions["bottom"].value,
            "h_axis_over_R": ej(self.h_axis),
            "seconds": self.seconds,
            # the stack a layered case ran with (no key for one uniform material, so a disk
            # case's entry is what it was)
            **({"layers": c.to_json()["layers"]} if c.layers else {}),
        }


def simulate(case: Case, progress=None, threads: int | None = None, keep_bands: int = 0,
             checkpoint=None) -> Result:
    """Run a case on its arch and return its Result.

    Args:
        case: the Case.
        progress: optional callable(bands_done_per_replica) called after every chunk.
        threads: CPU threads (first call in a process only; default all cores).
        keep_bands: keep the paths of replica 0's first `keep_bands` recorded bands (for an
            animation) in result.extra["bands_sample"]; costs one kernel launch per kept band.
        checkpoint: optional checkpoint.CaseCheckpoint (or anything with `load()` and
            `after_chunk(state_fn)`): the case continues from its saved state, if any, and is
            saved between chunks; the numbers are those of an uninterrupted run.
    Returns:
        Result.
    """
    from .engine.runtime import init_taichi

    arch = init_taichi(case.arch, threads)
    from .engine.band_engine import BandEngine

    t0 = time.perf_counter()
    engine = BandEngine(case.lattice(), case.strengths(), case.replicas, case.bands, case.burn_in,
                        case.radius, case.seed, case.precision,
                        want_occurrence="occurrence" in case.accumulate,
                        want_omega="omega" in case.accumulate)
    sample, before = [], 0.0
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is not None:
        try:
            engine.set_state(saved["engine"])
            sample, before = [np.asarray(p) for p in saved["sample"]], saved["seconds"]
        except ValueError as err:     # another engine layout: start over (same numbers, later)
            print(f"taichi-shear: checkpoint not used ({err}); the case starts over",
                  file=sys.stderr)
        if progress is not None:
            progress(engine.steps)
    t1 = time.perf_counter()

    def state():
        return {"engine": engine.get_state(), "sample": sample,
                "seconds": before + time.perf_counter() - t1}

    while engine.steps < engine.total_steps:
        if len(sample) < keep_bands and engine.steps >= case.burn_in:
            engine.advance(1)
            sample.append(engine.last_band(0))
        elif len(sample) < keep_bands:
            engine.advance(min(CHUNK, case.burn_in - engine.steps))
        else:
            engine.advance(CHUNK)
        if progress is not None:
            progress(engine.steps)
        # The target is checked before the checkpoint: a saved state never has its target
        # met, so a resumed case stops after the same chunk as an uninterrupted one.
        if case.target_stderr and engine.steps > case.burn_in and _result(
                case, engine.export(), 0.0, 0.0, arch, sample).target_met():
            break
        if checkpoint is not None:
            checkpoint.after_chunk(state)
    out = engine.export()
    t2 = time.perf_counter()
    return _result(case, out, before + t2 - t1, t1 - t0, arch, sample)


def _result(case, out, seconds, compile_seconds, arch, sample) -> Result:
    extra = {"nodes_settled": out["nodes_settled"], "nodes_lowered": out["nodes_lowered"]}
    if sample:
        extra["bands_sample"] = sample
    return Result(case=case, records_kind=out["records_kind"], records_end=out["records_end"],
                  records_cost=out["records_cost"], occurrence=out.get("occurrence"),
                  omega_halves=out.get("omega_halves"), seconds=seconds,
                  compile_seconds=compile_seconds, arch=arch, extra=extra,
                  records_span=out.get("records_span"))
