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
    "name": {"kind": "name", "required": True,
             "doc": "names the run: its directory is renders/<name>/ unless --out says otherwise"},
    "description": {"kind": "str", "default": "", "doc": "free text, kept with the results"},
    "model": {"kind": "enum", "values": MODELS, "default": "fluctuating",
              "doc": "narrow: the continuum band (no kernels); deterministic: the lattice band "
                     "with every strength 1; fluctuating: the fluctuating-band model"},
    # the cell: the split-bottom disk, or the linear split-bottom cell (model/linear.py)
    "geometry": {"kind": "enum", "values": GEOMETRIES, "default": "disk",
                 "doc": "disk: the split-bottom disk of radius R; linear: the bottom split "
                        "along a straight line"},
    # the numerical knobs a scenario leaves out come from this level (model/accuracy.py)
    "accuracy": {"kind": "enum", "values": ACCURACY_LEVELS, "default": DEFAULT_LEVEL,
                 "doc": "sets the knobs left out (stencil, replicas, bands, burn_in, precision) "
                        "to a measured accuracy level; a knob given explicitly wins"},
    # a stack of layers from the bottom up (model/layers.py); null: one uniform material
    "layers": {"kind": "layers", "default": None, "nullable": True,
               "doc": "a stack of materials from the bottom up, each {thickness, density, "
                      "strength}; the top one has no thickness and fills up to H; null: one "
                      "uniform material"},
    "lattice": {"kind": "section", "doc": "the lattice of grains", "keys": {
        "R_over_d": dict(num(4, 2000, integer=True), default=40,
                         doc="disk radius in grain diameters: the grain size (physics, not a "
                             "numerical knob); the paper's is 100"),
        # default (null): the accuracy level's (32 at standard: converged, convergence.md)
        "stencil": {"kind": "enum", "values": STENCILS, "default": None, "nullable": True,
                    "doc": "neighbours a move may reach; null: the accuracy level's (32)"},
        "move_cost": {"kind": "enum", "values": MOVE_COSTS, "default": "grains",
                      "doc": "grains: a move pays for every grain it crosses; endpoints: only "
                             "for its two end grains (the older convention)"},
        "margin": dict(num(0, 10000, integer=True), default=0,
                       doc="columns past the split, in grains; 0: max(4, 0.1 R/d) for the "
                           "disk, 1.2 H/d + 12 on each side for the linear cell"),
    }},
    "fluctuations": {"kind": "section", "doc": "the local strengths, P(mu_eff)", "keys": {
        "distribution": {"kind": "enum", "values": DISTRIBUTIONS, "default": "lognormal",
                         "doc": "family of P(mu_eff); constant: no fluctuations; table: "
                                "samples read from fluctuations.table"},
        # only "a number" here: the family checks its own range (uniform, core_tail: (0, 1),
        # normal: (0, 1], lognormal/gamma/weibull: (0, 2]; see load_scenario and Strengths);
        # constant and table do not use it and keep the generic range WIDTH_UNUSED
        "width": dict(num(), default=0.25,    # see Case
                      doc="the family's spread: half-width (uniform, core_tail, in (0, 1)), "
                          "standard deviation (normal, in (0, 1]) or coefficient of variation "
                          "(lognormal, gamma, weibull, in (0, 2])"),
        "radius": dict(num(0, 10), default=1.3,
                       doc="refresh radius xi in grains: the strengths within xi of a band's "
                           "grains are redrawn after it"),
        "table": {"kind": "path", "default": None,
                  "doc": "file of strength samples for distribution: table (relative to the "
                         "scenario file)"},
        # core_tail only: fraction of tail grains, [0, 1) (1 is refused by Strengths)
        "tail": dict(num(0, 1), default=0.0,
                     doc="core_tail only: the fraction of strong grains, below 1"),
    }},
    "sampling": {"kind": "section", "doc": "how many bands, and how they are read", "keys": {
        # default (null): the accuracy level's
        "replicas": dict(num(1, 100000, integer=True), default=None, nullable=True,
                         doc="independent replicas, the units of the jackknife error; null: "
                             "the accuracy level's"),
        "bands": dict(num(1, 10**8, integer=True), default=None, nullable=True,
                      doc="bands recorded per replica (the cap with target_stderr); null: the "
                          "accuracy level's"),
        "burn_in": dict(num(0, 10**8, integer=True), default=None, nullable=True,
                        doc="bands per replica discarded first; null: the accuracy level's"),
        "seed": dict(num(0, 2**32 - 1, integer=True), default=1,
                     doc="the random numbers are a hash of (seed, replica, step, node): the "
                         "same seed gives the same numbers on any thread count"),
        # how R_h locates the shear rate's peak (model/observables.py, PEAKS); "legacy": what
        # a run directory written before this key computed, so it is not taken for today's
        "peak": {"kind": "enum", "values": PEAKS, "default": DEFAULT_PEAK, "legacy": "raw",
                 "doc": "how R_h locates the shear rate's maximum: smoothed (a Gaussian of half "
                        "the zone's width, refined by a parabola) or raw (the largest sample)"},
        # sample each case until these jackknife stderrs are met (bands is then the cap)
        "target_stderr": {"kind": "section", "default": None, "nullable": True,
                          "doc": "sample each case in chunks until every named jackknife "
                                 "stderr is met (bands is then the cap); null: no target",
                          "keys": {
            name: dict(num(0, lo_open=True), default=None, nullable=True,
                       doc=f"target stderr of {name}" + (" (the linear cell's centre)"
                                                         if name == "X_H" else ""))
            # X_H: the linear cell's centre (each geometry's own, checked by Case)
            for name in TARGET_OBSERVABLES + ("X_H",)}},
    }},
    "numerics": {"kind": "section", "doc": "how the kernels run", "keys": {
        "precision": {"kind": "enum", "values": ("f64", "f32"), "default": None,
                      "nullable": True,
                      "doc": "floating-point precision of the kernels; null: the accuracy "
                             "level's (f64)"},
        "arch": {"kind": "enum", "values": ("cpu", "cuda", "auto"), "default": "cpu",
                 "doc": "Taichi backend; cuda is refused where there is no CUDA"},
        "threads": dict(num(1, 1024, integer=True), default=None, nullable=True,
                        doc="Taichi CPU threads; null: all cores (results do not depend on it)"),
    }},
    "cases": {"kind": "cases", "default": [],
              "doc": "a list of cases, each {H_over_R, g, P} or {H_over_R, lam}"},
    "grid": {"kind": "grid", "default": None,
             "doc": "lists of H_over_R, g, P (or lam) whose cartesian product is added to the "
                    "cases"},
    # renders: [] is a numbers-only run (summary and arrays, no images).
    "renders": {"kind": "enumlist", "values": FIGURE_NAMES, "default": ["cases"],
                "allow_empty": True,
                "doc": "the images to draw; []: numbers only (summary and arrays)"},
    "animation": {"kind": "section", "doc": "the GIF of the renders' animation", "keys": {
        "case": dict(num(0, 10**6, integer=True), default=0,
                     doc="index of the case animated (its cases/NNN.npz)"),
        "bands": dict(num(1, 10000, integer=True), default=60,
                      doc="bands of replica 0 kept for the animation"),
    # nullable: a run directory's scenario.yaml (the resolved scenario) writes `animation: null`
    }, "default": None, "nullable": True},
    # refine the open -> closed transition of each lam to one lattice row (study/transition.py);
    # the run's summary.json then holds the curves under "transitions"
    "transitions": {"kind": "section", "default": None, "nullable": True,
                    "doc": "refine each lam's open -> closed transition to one lattice row "
                           "(summary.json then holds the curves under transitions)",
                    "keys": {
        # default (null): every lam of the scenario's cases
        "lam": {"kind": "lams", "default": None, "nullable": True,
                "doc": "the lam values refined; null: every lam of the cases"},
        "plateau": dict(num(0.5, 0.999999, lo_open=True), default=0.99,
                        doc="open fraction that counts as the open plateau"),
        "floor": dict(num(0, 0.5, lo_open=True), default=1e-3,
                      doc="the tail is followed upward until the open fraction (or its bound) "
                          "is below this"),
        "min_open_bands": dict(num(1, 10**6, integer=True), default=20,
                               doc="open bands a tail row needs (or a bound below floor)"),
        "max_bands": dict(num(1, 10**9, integer=True), default=100_000,
                          doc="bands per row at most"),
    }},
    "preset": {"kind": "str", "default": None, "nullable": True,
               "doc": "the name of one of presets, deep-merged over the file"},
    "presets": {"kind": "presets", "default": {},
                "doc": "named partial scenarios (any key but name, preset, presets)"},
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
