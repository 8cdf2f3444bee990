"""A case: one cell (H/R, g~, P~ or lam) plus how it is sampled (lattice, fluctuations, replicas).

A Case is plain data, validated on construction, so it can be written to YAML/JSON, sent to
another process and run anywhere with `simulate`.
"""
from __future__ import annotations

import math
import numbers
import os
from dataclasses import asdict, dataclass, field, replace

from .accuracy import ACCURACY_LEVELS, DEFAULT_LEVEL, KNOBS, LEVELS
from .lattice import GEOMETRIES, MOVE_COSTS, STENCILS, Lattice
from .observables import DEFAULT_PEAK, PEAKS
from .physics import format_lam, lam_from
from .strengths import DISTRIBUTIONS, Strengths, read_table

__all__ = ["Case", "ACCUMULATORS", "PRECISIONS", "ARCHS", "TARGET_OBSERVABLES",
           "TARGETS_BY_GEOMETRY"]

ACCUMULATORS = ("occurrence", "omega")
PRECISIONS = ("f32", "f64")
ARCHS = ("cpu", "cuda", "auto")
#: Observables a case can be sampled to a target stderr on (names as in summary.json, less
#: the "_over_R" suffix): R_H/R, W_H/R, Omega_H(0)/Omega, the open fraction, h_axis/R.
TARGET_OBSERVABLES = ("R_H", "W_H", "Omega_H0", "fraction_open", "h_axis")
#: The observables each geometry has: the linear cell has no axis, so no Omega_H(0) and no
#: h_axis, and its zone's centre is X_H (the split at x = 0) rather than a radius R_H.
TARGETS_BY_GEOMETRY = {"disk": TARGET_OBSERVABLES, "linear": ("X_H", "W_H", "fraction_open")}


def _check(cond, key, allowed, value):
    if not cond:
        raise ValueError(f"{key} must be {allowed} (got {value!r})")


#: The numeric fields of a Case: a bool (True == 1 in Python) is refused in each.
_NUMERIC_FIELDS = ("H_over_R", "g", "P", "lam", "R_over_d", "stencil", "margin", "width",
                   "radius", "tail", "replicas", "bands", "burn_in", "seed")


@dataclass(frozen=True)
class Case:
    """One split-bottom case.

    Give g and P, or lam.

    Physics:
        H_over_R: layer height over disk radius, > 0.
        g: g~ = g / g_earth, >= 0.
        P: P~ = P_ext / P0 (P0: the pressure of a 0.1 R pile at Earth gravity), >= 0.
        lam: g~/P~ in [0, inf]; inf is a free surface (P = 0), 0 a weightless layer under a lid.
    Lattice:
        R_over_d: disk radius in grain diameters (lattice units); the paper uses 100.
        stencil: 4, 8, 16, 32 or 48 neighbours (the lattice's accuracy knob; R_over_d is the
            grain size, i.e. physics). Default: the accuracy level's.
        move_cost: "grains" (default: a move pays, and its band refreshes, every grain it
            crosses) or "endpoints" (the older convention: only its two end grains).
        margin: columns beyond the split in grains; 0 picks max(4, 0.1 R/d) (the linear
            cell: the columns on each side of the split; 0 picks a measured width,
            lattice.default_half_width).
        geometry: "disk" (default: the split-bottom disk) or "linear" (the linear split-bottom
            cell, see model/linear.py; there R is the reference length of P0 and R_over_d
            the grains per R).
    Layers:
        layers: a stack of layers from the bottom up (model/layers.py), each a mapping
            {thickness (in R; not for the top layer, which fills up to H), density, strength}
            or a layers.Layer; kept normalized (adjacent identical layers merged, one layer
            of density 1 and strength 1 is no stack: ()). The pressure is lithostatic through
            the layers, the mean of P(mu_eff) scales with each layer's strength.
    Fluctuations:
        distribution, width: P(mu_eff), see Strengths; "constant" gives the narrow band.
        radius: refresh radius xi in grains (0: only the band's own nodes are redrawn).
        table: samples of P(mu_eff) for distribution "table", or the path (str or Path) of a
            table file, read as a scenario's fluctuations.table (strengths.read_table) and
            kept as the tuple of its values.
        tail: fraction of tail grains for distribution "core_tail" (Strengths), in [0, 1).
    Sampling:
        replicas: independent replicas (error bars come from their spread; >= 2 for errors,
            and with a target_stderr).
        bands: bands recorded per replica (the cap, when sampling to a target); burn_in:
            bands discarded first.
        target_stderr: {observable: stderr} (any of TARGET_OBSERVABLES): record bands chunk
            by chunk until every named observable's jackknife stderr is at or below its
            target, or `bands` is reached. A target on an observable the case does not have
            (R_H of a closed zone, h_axis of an open one) is not applicable: it neither holds
            the sampling back nor ends it (with only such targets the case runs to `bands`);
            one without an error estimate yet holds it back.
        seed: reproduces the run exactly on the same machine, precision and arch.
        peak: how R_h locates the shear rate's maximum: "smoothed" (default: the peak of the
            sampled profile smoothed over half the zone's width, whose error bars are honest on
            broad zones) or "raw" (the largest sample, the former definition); observables.PEAKS.
    Numerics:
        accuracy: "draft", "standard" (default) or "paper": the setting of stencil, replicas,
            bands, burn_in and precision that the speed/accuracy front chose for a stated
            error (accuracy.py); any of those given explicitly overrides the level.
        precision: "f64" or "f32"; arch: "cpu", "cuda" or "auto".
        accumulate: which maps to accumulate: "occurrence" (P(r, h), for Fig. 2) and/or
            "omega" (rotating side, needed for R_h, W_h and Omega_H(0)).
    """
    H_over_R: float
    g: float | None = None
    P: float | None = None
    lam: float | None = None
    R_over_d: int = 40
    stencil: int | None = None
    move_cost: str = "grains"
    margin: int = 0
    geometry: str = "disk"
    # Default P(mu_eff): lognormal, coefficient of variation 0.25, refreshed within 1.3 grains
    # of the band. The paper does not print its P(mu_eff); this one is calibrated so that the
    # full laws protocol gives the paper's a, b, c, beta and alpha over three seeds
    # (benchmarks/calibration.md). The former default is uniform, width 0.1, radius 1.
    distribution: str = "lognormal"
    width: float = 0.25
    radius: float = 1.3
    table: tuple = field(default=(), repr=False)
    tail: float = 0.0          # fraction of tail grains, distribution "core_tail" only
    replicas: int | None = None
    bands: int | None = None
    burn_in: int | None = None
    seed: int = 1
    target_stderr: tuple = ()
    peak: str = DEFAULT_PEAK
    precision: str | None = None
    accuracy: str = DEFAULT_LEVEL
    arch: str = "cpu"
    accumulate: tuple = ACCUMULATORS
    layers: tuple = ()

    def __post_init__(self):
        # one step per concern, each refusing one field in one line
        self._read_table_file()
        self._fill_knobs()
        self._check_controls()
        self._check_layers()
        self._check_numerics()
        self._check_table()
        self._check_targets()
        self.strengths()   # validates width / table for the family

    def _read_table_file(self):
        """Booleans refused for numbers; a table given as a file is read into its values."""
        for key in _NUMERIC_FIELDS:
            v = getattr(self, key)
            _check(not isinstance(v, bool), key, "a number, not a bool", v)
        if isinstance(self.table, (str, os.PathLike)):
            try:        # a table file: the scenario's reader and checks, kept as its values
                values = read_table(self.table)
            except ValueError as err:
                raise ValueError(f"table: {str(err).splitlines()[0]}") from None
            object.__setattr__(self, "table", values)

    def _fill_knobs(self):
        """The numerical knobs left out take the accuracy level's values."""
        _check(self.accuracy in ACCURACY_LEVELS, "accuracy", f"one of {ACCURACY_LEVELS}",
               self.accuracy)
        for knob in KNOBS:
            if getattr(self, knob) is None:
                object.__setattr__(self, knob, LEVELS[self.accuracy][knob])

    def _check_controls(self):
        """H/R, and lam (or g and P, from which lam follows); the peak estimator."""
        _check(self.peak in PEAKS, "peak", f"one of {PEAKS}", self.peak)
        _check(isinstance(self.H_over_R, (int, float)) and 0 < self.H_over_R <= 10,
               "H_over_R", "a number in (0, 10]", self.H_over_R)
        if self.lam is None:
            _check(self.g is not None and self.P is not None, "g/P", "both given (or lam instead)",
                   (self.g, self.P))
            for key in ("g", "P"):
                v = getattr(self, key)
                _check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, key,
                       "a finite number >= 0", v)
            _check(not (self.g == 0 and self.P == 0), "g/P", "not both 0", (self.g, self.P))
            object.__setattr__(self, "lam", lam_from(self.g, self.P))
        else:
            _check(isinstance(self.lam, (int, float)) and not math.isnan(self.lam)
                   and self.lam >= 0, "lam", "a number in [0, inf]", self.lam)
            if self.g is not None and self.P is not None:
                _check(lam_from(self.g, self.P) == self.lam, "lam", "equal to g/P when all three are given",
                       self.lam)

    def _check_layers(self):
        """The stack normalized (layers.normalize_layers), and H above its lower layers."""
        from .layers import LayersError, check_height, normalize_layers

        try:
            layers = normalize_layers(self.layers)
        except LayersError as err:
            raise ValueError(err.one_line()) from None
        object.__setattr__(self, "layers", layers)
        why = check_height(layers, self.H_over_R)
        if why:
            raise ValueError(f"layers: {why}")

    def _check_numerics(self):
        """Grain size, stencil, strengths' family and radius, sampling, precision, arch."""
        _check(isinstance(self.R_over_d, int) and 4 <= self.R_over_d <= 2000, "R_over_d",
               "an integer in [4, 2000]", self.R_over_d)
        _check(round(self.H_over_R * self.R_over_d) >= 1, "H_over_R",
               f"at least one grain thick at R_over_d={self.R_over_d}", self.H_over_R)
        _check(self.stencil in STENCILS, "stencil", f"one of {STENCILS}", self.stencil)
        _check(self.move_cost in MOVE_COSTS, "move_cost", f"one of {MOVE_COSTS}", self.move_cost)
        _check(self.geometry in GEOMETRIES, "geometry", f"one of {GEOMETRIES}", self.geometry)
        _check(isinstance(self.margin, int) and self.margin >= 0, "margin", "an integer >= 0",
               self.margin)
        _check(self.distribution in DISTRIBUTIONS, "distribution", f"one of {DISTRIBUTIONS}",
               self.distribution)
        _check(isinstance(self.radius, (int, float)) and 0 <= self.radius <= 10, "radius",
               "a number of grains in [0, 10]", self.radius)
        for key, lo in (("replicas", 1), ("bands", 1), ("burn_in", 0)):
            v = getattr(self, key)
            _check(isinstance(v, int) and v >= lo, key, f"an integer >= {lo}", v)
        _check(isinstance(self.seed, int) and 0 <= self.seed < 2**32, "seed",
               "an integer in [0, 2**32)", self.seed)
        _check(self.precision in PRECISIONS, "precision", f"one of {PRECISIONS}", self.precision)
        _check(self.arch in ARCHS, "arch", f"one of {ARCHS}", self.arch)
        acc = tuple(self.accumulate)
        _check(all(a in ACCUMULATORS for a in acc), "accumulate", f"a subset of {ACCUMULATORS}",
               self.accumulate)
        object.__setattr__(self, "accumulate", acc)

    def _check_table(self):
        try:
            table = tuple(self.table)
        except TypeError:
            table = None
        _check(table is not None and all(isinstance(v, numbers.Real) and not isinstance(v, bool)
                                         for v in table),
               "table", "a sequence of numbers or the path of a table file", self.table)
        object.__setattr__(self, "table", table)

    def _check_targets(self):
        """Targets: known observables, finite > 0, computable (omega, two replicas)."""
        targets = self.target_stderr
        items = targets.items() if isinstance(targets, dict) else targets
        try:
            items = tuple(sorted((str(k), v) for k, v in items))
        except (TypeError, ValueError):
            _check(False, "target_stderr", "a mapping of observable to stderr", targets)
        allowed = TARGETS_BY_GEOMETRY.get(self.geometry, TARGET_OBSERVABLES)
        for k, v in items:
            _check(k in allowed, "target_stderr", f"keyed by {allowed}", k)
            _check(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   and v > 0, f"target_stderr.{k}", "a finite number > 0", v)
        object.__setattr__(self, "target_stderr", tuple((k, float(v)) for k, v in items))
        need_omega = [k for k, _ in items if k in ("R_H", "X_H", "W_H", "Omega_H0")]
        _check(not need_omega or "omega" in self.accumulate, "accumulate",
               f"to include 'omega' for a target on {', '.join(need_omega)}", self.accumulate)
        _check(not items or self.replicas >= 2, "replicas",
               "at least 2 with a target_stderr (a jackknife error needs two replicas)",
               self.replicas)

    def strengths(self) -> Strengths:
        return Strengths(self.distribution, self.width, self.table, self.tail)

    def lattice(self) -> Lattice:
        return Lattice(self.H_over_R, self.R_over_d, self.stencil, self.lam, self.margin,
                       self.move_cost, geometry=self.geometry, layers=self.layers)

    def with_(self, **changes) -> "Case":
        """A copy with some fields changed (validated again). A new `accuracy` moves every
        knob that followed the old level (and is not changed here) to the new level's value."""
        if "accuracy" in changes:
            for knob in KNOBS:
                if knob not in changes and getattr(self, knob) == LEVELS[self.accuracy][knob]:
                    changes[knob] = None
        if ("g" in changes or "P" in changes) and "lam" not in changes:
            changes["lam"] = None
        return replace(self, **changes)

    def to_json(self) -> dict:
        d = asdict(self)
        d["lam"] = format_lam(self.lam)
        d["accumulate"] = list(self.accumulate)
        d["table"] = list(self.table)
        d["target_stderr"] = dict(self.target_stderr)
        if self.geometry == "disk":
            # the default cell is left out, so a disk case's JSON (and its .npz meta) is what
            # it was before the linear cell existed, byte for byte
            d.pop("geometry")
        if not self.layers:
            # no stack is left out too: today's case JSON and .npz meta, byte for byte
            d.pop("layers")
        else:
            d["layers"] = [dict(layer) for layer in d["layers"]]
        return d

    def label(self) -> str:
        """Short human label, e.g. 'H/R=0.55, g~=1, P~=1 (lam=1)'."""
        lam = "inf" if math.isinf(self.lam) else f"{self.lam:g}"
        if self.geometry == "linear":
            return (f"linear, H/d={round(self.H_over_R * self.R_over_d)} "
                    f"(H/R={self.H_over_R:g}), lam={lam}")
        if self.g is not None and self.P is not None:
            return f"H/R={self.H_over_R:g}, g~={self.g:g}, P~={self.P:g} (lam={lam})"
        return f"H/R={self.H_over_R:g}, lam={lam}"
