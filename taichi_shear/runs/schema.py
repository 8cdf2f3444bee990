"""The scenario schema: every key a scenario may have, its kind, default and allowed values.

    name: quickstart
    model: fluctuating            # narrow | deterministic | fluctuating
    lattice: {R_over_d: 40, stencil: 16}
    fluctuations: {distribution: uniform, width: 0.5, radius: 0}
    sampling: {replicas: 8, bands: 500, burn_in: 100, seed: 1}
    cases: [{H_over_R: 0.5, g: 1, P: 0}]
    grid: {H_over_R: [0.48, 0.55], g: [0.01, 1, 100], P: [1]}   # lam: may replace g/P

The kinds of its own (cases, grid, lams, presets) are checked here (`EXTRA_KINDS`); the rest by
yamlcheck.check.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..model.accuracy import ACCURACY_LEVELS, DEFAULT_LEVEL
from ..model.case import TARGET_OBSERVABLES
from ..model.lattice import GEOMETRIES, MOVE_COSTS, STENCILS
from ..model.observables import DEFAULT_PEAK, PEAKS
from ..model.strengths import DISTRIBUTIONS
from ..results import FIGURES
from .yamlcheck import check_num, num

__all__ = ["SCHEMA", "CASE_KEYS", "MODELS", "FIGURE_NAMES", "KNOB_SECTIONS", "WIDTH_UNUSED",
           "EXTRA_KINDS", "check_controls", "check_case", "LatticeSection", "FluctuationsSection",
           "SamplingSection", "NumericsSection", "AnimationSection", "TransitionsSection",
           "SECTIONS"]

MODELS = ("narrow", "deterministic", "fluctuating")
FIGURE_NAMES = FIGURES         # one list, the run directory's (results.py)

SCHEMA = {
    "name": {"kind": "name", "required": True},
    "description": {"kind": "str", "default": ""},
    "model": {"kind": "enum", "values": MODELS, "default": "fluctuating"},
    # the cell: the split-bottom disk, or the linear split-bottom cell (model/linear.py)
    "geometry": {"kind": "enum", "values": GEOMETRIES, "default": "disk"},
    # the numerical knobs a scenario leaves out come from this level (model/accuracy.py)
    "accuracy": {"kind": "enum", "values": ACCURACY_LEVELS, "default": DEFAULT_LEVEL},
    # a stack of layers from the bottom up (model/layers.py); null: one uniform material
    "layers": {"kind": "layers", "default": None, "nullable": True},
    "lattice": {"kind": "section", "keys": {
        "R_over_d": dict(num(4, 2000, integer=True), default=40),
        # default (null): the accuracy level's (32 at standard: converged, convergence.md)
        "stencil": {"kind": "enum", "values": STENCILS, "default": None, "nullable": True},
        "move_cost": {"kind": "enum", "values": MOVE_COSTS, "default": "grains"},
        "margin": dict(num(0, 10000, integer=True), default=0),
    }},
    "fluctuations": {"kind": "section", "keys": {
        "distribution": {"kind": "enum", "values": DISTRIBUTIONS, "default": "lognormal"},
        # only "a number" here: the family checks its own range (uniform, core_tail: (0, 1),
        # normal: (0, 1], lognormal/gamma/weibull: (0, 2]; see load_scenario and Strengths);
        # constant and table do not use it and keep the generic range WIDTH_UNUSED
        "width": dict(num(), default=0.25),    # see Case
        "radius": dict(num(0, 10), default=1.3),
        "table": {"kind": "path", "default": None},
        # core_tail only: fraction of tail grains, [0, 1) (1 is refused by Strengths)
        "tail": dict(num(0, 1), default=0.0),
    }},
    "sampling": {"kind": "section", "keys": {
        # default (null): the accuracy level's
        "replicas": dict(num(1, 100000, integer=True), default=None, nullable=True),
        "bands": dict(num(1, 10**8, integer=True), default=None, nullable=True),
        "burn_in": dict(num(0, 10**8, integer=True), default=None, nullable=True),
        "seed": dict(num(0, 2**32 - 1, integer=True), default=1),
        # how R_h locates the shear rate's peak (model/observables.py, PEAKS); "legacy": what
        # a run directory written before this key computed, so it is not taken for today's
        "peak": {"kind": "enum", "values": PEAKS, "default": DEFAULT_PEAK, "legacy": "raw"},
        # sample each case until these jackknife stderrs are met (bands is then the cap)
        "target_stderr": {"kind": "section", "default": None, "nullable": True, "keys": {
            name: dict(num(0, lo_open=True), default=None, nullable=True)
            # X_H: the linear cell's centre (each geometry's own, checked by Case)
            for name in TARGET_OBSERVABLES + ("X_H",)}},
    }},
    "numerics": {"kind": "section", "keys": {
        "precision": {"kind": "enum", "values": ("f64", "f32"), "default": None,
                      "nullable": True},
        "arch": {"kind": "enum", "values": ("cpu", "cuda", "auto"), "default": "cpu"},
        "threads": dict(num(1, 1024, integer=True), default=None, nullable=True),
    }},
    "cases": {"kind": "cases", "default": []},
    "grid": {"kind": "grid", "default": None},
    # renders: [] is a numbers-only run (summary and arrays, no images).
    "renders": {"kind": "enumlist", "values": FIGURE_NAMES, "default": ["cases"], "allow_empty": True},
    "animation": {"kind": "section", "keys": {
        "case": dict(num(0, 10**6, integer=True), default=0),
        "bands": dict(num(1, 10000, integer=True), default=60),
    }, "default": None},
    # refine the open -> closed transition of each lam to one lattice row (study/transition.py);
    # the run's summary.json then holds the curves under "transitions"
    "transitions": {"kind": "section", "default": None, "nullable": True, "keys": {
        # default (null): every lam of the scenario's cases
        "lam": {"kind": "lams", "default": None, "nullable": True},
        "plateau": dict(num(0.5, 0.999999, lo_open=True), default=0.99),
        "floor": dict(num(0, 0.5, lo_open=True), default=1e-3),
        "min_open_bands": dict(num(1, 10**6, integer=True), default=20),
        "max_bands": dict(num(1, 10**9, integer=True), default=100_000),
    }},
    "preset": {"kind": "str", "default": None, "nullable": True},
    "presets": {"kind": "presets", "default": {}},
}

#: The range of fluctuations.width where the distribution does not use it (constant, table).
WIDTH_UNUSED = num(0, 2, lo_open=True)

#: Where each numerical knob of an accuracy level lives in a scenario.
KNOB_SECTIONS = {"stencil": "lattice", "replicas": "sampling", "bands": "sampling",
                  "burn_in": "sampling", "precision": "numerics"}

CASE_KEYS = {
    "H_over_R": dict(num(0, 10, lo_open=True)),
    "g": dict(num(0)),
    "P": dict(num(0)),
    "lam": dict(num(0, allow_inf=True)),
}


def check_controls(ctx, path, d):
    if "H_over_R" not in d:
        ctx.fail(path, "needs H_over_R")
    has_gp = "g" in d or "P" in d
    if "lam" in d and has_gp:
        ctx.fail(path, "give either g and P, or lam, not both")
    if "lam" not in d and not ("g" in d and "P" in d):
        ctx.fail(path, "needs both g and P (or lam instead)")


def check_case(ctx, path, c):
    if not isinstance(c, dict):
        ctx.fail(path, f"must be a mapping like {{H_over_R: 0.5, g: 1, P: 1}} (got {c!r})")
    out = {}
    for k, v in c.items():
        if k not in CASE_KEYS:
            ctx.fail(path + [k], f"unknown key; allowed: {', '.join(CASE_KEYS)}")
        out[k] = check_num(ctx, path + [k], v, CASE_KEYS[k])
    check_controls(ctx, path, out)
    if "g" in out and out["g"] == 0 and out["P"] == 0:
        ctx.fail(path, "g and P cannot both be 0 (no pressure at all)")
    return out


def _cases(ctx, path, v, spec, base_dir):
    if not isinstance(v, list):
        ctx.fail(path, f"must be a list of cases like {{H_over_R: 0.5, g: 1, P: 1}} (got {v!r})")
    return [check_case(ctx, path + [i], c) for i, c in enumerate(v)]


def _grid(ctx, path, v, spec, base_dir):
    if v is None:
        return None
    if not isinstance(v, dict):
        ctx.fail(path, f"must be a mapping of lists, e.g. {{H_over_R: [0.5], g: [1], P: [1]}} (got {v!r})")
    out = {}
    for k, vals in v.items():
        if k not in CASE_KEYS:
            ctx.fail(path + [k], f"unknown key; allowed: {', '.join(CASE_KEYS)}")
        if not isinstance(vals, list) or not vals:
            ctx.fail(path + [k], f"must be a non-empty list of numbers (got {vals!r})")
        out[k] = [check_num(ctx, path + [k, i], x, CASE_KEYS[k]) for i, x in enumerate(vals)]
    check_controls(ctx, path, out)
    return out


def _lams(ctx, path, v, spec, base_dir):
    if not isinstance(v, list) or not v:
        ctx.fail(path, f"must be a non-empty list of lam values (numbers >= 0 or inf) (got {v!r})")
    return [check_num(ctx, path + [i], x, CASE_KEYS["lam"]) for i, x in enumerate(v)]


def _presets(ctx, path, v, spec, base_dir):
    if not isinstance(v, dict):
        ctx.fail(path, f"must map preset names to partial scenarios (got {v!r})")
    for name, body in v.items():
        if not isinstance(body, dict):
            ctx.fail(path + [name], f"must be a mapping of scenario keys (got {body!r})")
        for k in body:
            if k not in SCHEMA or k in ("name", "presets", "preset"):
                ctx.fail(path + [name, k], "unknown or not overridable key; allowed: "
                         + ", ".join(x for x in SCHEMA if x not in ("name", "presets", "preset")))
    return v


def _layers(ctx, path, v, spec, base_dir):
    """Each layer's keys and numbers, at their lines (the stack is normalized in Case; the
    file's own list is kept for the resolved scenario)."""
    from ..model.layers import LayersError, normalize_layers

    try:
        normalize_layers(v)
    except LayersError as err:
        ctx.fail(path + err.path, err.message)
    return [dict(layer) for layer in v]


#: The checkers of the schema's own kinds, for yamlcheck.check.
EXTRA_KINDS = {"cases": _cases, "grid": _grid, "lams": _lams, "presets": _presets,
               "layers": _layers}


# --- the checked sections as typed records (Scenario.lattice, .sampling, ...) ---------------
@dataclass(frozen=True)
class LatticeSection:
    R_over_d: int            # disk radius in grain diameters: the grain size (physics)
    stencil: int             # neighbours of a move: 4, 8, 16, 32, 48
    move_cost: str           # "grains" (every grain a move crosses) or "endpoints"
    margin: int              # extra columns beyond the automatic margin, in grains


@dataclass(frozen=True)
class FluctuationsSection:
    distribution: str        # family of P(mu_eff), or "table"
    width: float             # the family's width (half-width for uniform, else CV)
    radius: float            # refresh radius xi, in grains
    table: str | None        # file of strengths for distribution "table"
    tail: float              # core_tail only: fraction of strong grains


@dataclass(frozen=True)
class SamplingSection:
    replicas: int            # independent replicas (the error bars' units)
    bands: int               # recorded bands per replica (the cap with a target)
    burn_in: int             # bands per replica discarded first
    seed: int                # reproduces a run exactly on the same machine
    peak: str                # how R_h locates the shear rate's peak: "smoothed" or "raw"
    target_stderr: dict | None   # {observable: stderr}: sample until met


@dataclass(frozen=True)
class NumericsSection:
    precision: str           # "f64" or "f32"
    arch: str                # "cpu", "cuda", "auto"
    threads: int | None      # Taichi CPU threads (None: all cores)


@dataclass(frozen=True)
class AnimationSection:
    case: int                # index of the case animated
    bands: int               # bands kept for it


@dataclass(frozen=True)
class TransitionsSection:
    lam: list | None         # lam values refined (None: every lam of the cases)
    plateau: float           # open fraction that counts as the plateau
    floor: float             # tail bound that ends the search upward
    min_open_bands: int      # open bands a tail row needs, or a bound below floor
    max_bands: int           # bands per row at most


#: section key -> its record type
SECTIONS = {"lattice": LatticeSection, "fluctuations": FluctuationsSection,
            "sampling": SamplingSection, "numerics": NumericsSection,
            "animation": AnimationSection, "transitions": TransitionsSection}
