"""Scenario files: one YAML schema, validated completely before anything runs.

    name: quickstart
    model: fluctuating            # narrow | deterministic | fluctuating
    lattice: {R_over_d: 40, stencil: 16}
    fluctuations: {distribution: uniform, width: 0.5, radius: 0}
    sampling: {replicas: 8, bands: 500, burn_in: 100, seed: 1}
    cases: [{H_over_R: 0.5, g: 1, P: 0}]
    grid: {H_over_R: [0.48, 0.55], g: [0.01, 1, 100], P: [1]}   # lam: may replace g/P

Every refusal is one line: "FILE:LINE: KEY: what is allowed (got VALUE)", raised as
ScenarioError, which the CLI turns into exit status 2 before any work or any file is written.
"""
from __future__ import annotations

import copy
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .accuracy import ACCURACY_LEVELS, DEFAULT_LEVEL, LEVELS
from .case import TARGET_OBSERVABLES, Case
from .lattice import MOVE_COSTS, STENCILS
from .strengths import DISTRIBUTIONS, read_table

__all__ = ["ScenarioError", "Scenario", "load_scenario", "figures_for", "case_path", "MODELS",
           "FIGURE_NAMES"]

MODELS = ("narrow", "deterministic", "fluctuating")
FIGURE_NAMES = ("cases", "fig2", "fig3", "fig4", "fig5b", "animation", "laws")


class ScenarioError(ValueError):
    """A scenario that cannot run; the message is one line naming file, key and what is allowed."""


# --- the schema: (kind, default, allowed) per key; "section" nests ---------------------------
def _num(lo=None, hi=None, lo_open=False, integer=False, allow_inf=False):
    return {"kind": "int" if integer else "num", "lo": lo, "hi": hi, "lo_open": lo_open,
            "allow_inf": allow_inf}


SCHEMA = {
    "name": {"kind": "name", "required": True},
    "description": {"kind": "str", "default": ""},
    "model": {"kind": "enum", "values": MODELS, "default": "fluctuating"},
    # the numerical knobs a scenario leaves out come from this level (accuracy.py)
    "accuracy": {"kind": "enum", "values": ACCURACY_LEVELS, "default": DEFAULT_LEVEL},
    "lattice": {"kind": "section", "keys": {
        "R_over_d": dict(_num(4, 2000, integer=True), default=40),
        # default (null): the accuracy level's (32 at standard: converged, convergence.md)
        "stencil": {"kind": "enum", "values": STENCILS, "default": None, "nullable": True},
        "move_cost": {"kind": "enum", "values": MOVE_COSTS, "default": "grains"},
        "margin": dict(_num(0, 10000, integer=True), default=0),
    }},
    "fluctuations": {"kind": "section", "keys": {
        "distribution": {"kind": "enum", "values": DISTRIBUTIONS, "default": "uniform"},
        # only "a number" here: the family checks its own range (uniform, core_tail: (0, 1),
        # normal: (0, 1], lognormal/gamma/weibull: (0, 2]; see load_scenario and Strengths);
        # constant and table do not use it and keep the generic range _WIDTH_UNUSED
        "width": dict(_num(), default=0.1),    # see Case
        "radius": dict(_num(0, 10), default=1.0),
        "table": {"kind": "path", "default": None},
        # core_tail only: fraction of tail grains, [0, 1) (1 is refused by Strengths)
        "tail": dict(_num(0, 1), default=0.0),
    }},
    "sampling": {"kind": "section", "keys": {
        # default (null): the accuracy level's
        "replicas": dict(_num(1, 100000, integer=True), default=None, nullable=True),
        "bands": dict(_num(1, 10**8, integer=True), default=None, nullable=True),
        "burn_in": dict(_num(0, 10**8, integer=True), default=None, nullable=True),
        "seed": dict(_num(0, 2**32 - 1, integer=True), default=1),
        # sample each case until these jackknife stderrs are met (bands is then the cap)
        "target_stderr": {"kind": "section", "default": None, "nullable": True, "keys": {
            name: dict(_num(0, lo_open=True), default=None, nullable=True)
            for name in TARGET_OBSERVABLES}},
    }},
    "numerics": {"kind": "section", "keys": {
        "precision": {"kind": "enum", "values": ("f64", "f32"), "default": None,
                      "nullable": True},
        "arch": {"kind": "enum", "values": ("cpu", "cuda", "auto"), "default": "cpu"},
        "threads": dict(_num(1, 1024, integer=True), default=None, nullable=True),
    }},
    "cases": {"kind": "cases", "default": []},
    "grid": {"kind": "grid", "default": None},
    # renders: [] is a numbers-only run (summary and arrays, no images).
    "renders": {"kind": "enumlist", "values": FIGURE_NAMES, "default": ["cases"], "allow_empty": True},
    "animation": {"kind": "section", "keys": {
        "case": dict(_num(0, 10**6, integer=True), default=0),
        "bands": dict(_num(1, 10000, integer=True), default=60),
    }, "default": None},
    # refine the open -> closed transition of each lam to one lattice row (transition.py);
    # the run's summary.json then holds the curves under "transitions"
    "transitions": {"kind": "section", "default": None, "nullable": True, "keys": {
        # default (null): every lam of the scenario's cases
        "lam": {"kind": "lams", "default": None, "nullable": True},
        "plateau": dict(_num(0.5, 0.999999, lo_open=True), default=0.99),
        "floor": dict(_num(0, 0.5, lo_open=True), default=1e-3),
        "min_open_bands": dict(_num(1, 10**6, integer=True), default=20),
        "max_bands": dict(_num(1, 10**9, integer=True), default=100_000),
    }},
    "preset": {"kind": "str", "default": None, "nullable": True},
    "presets": {"kind": "presets", "default": {}},
}

#: The range of fluctuations.width where the distribution does not use it (constant, table).
_WIDTH_UNUSED = _num(0, 2, lo_open=True)

#: Where each numerical knob of an accuracy level lives in a scenario.
_KNOB_SECTIONS = {"stencil": "lattice", "replicas": "sampling", "bands": "sampling",
                  "burn_in": "sampling", "precision": "numerics"}

CASE_KEYS = {
    "H_over_R": dict(_num(0, 10, lo_open=True)),
    "g": dict(_num(0)),
    "P": dict(_num(0)),
    "lam": dict(_num(0, allow_inf=True)),
}


# --- YAML with line numbers, duplicate keys refused ----------------------------------------
class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key, line, first_line):
        super().__init__(f"duplicate key {key!r} (first given at line {first_line})")
        self.key, self.line, self.first_line = key, line, first_line


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (plain YAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue            # '<<' merges are overridden by design
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in seen:
                        raise _DuplicateKey(key, line, seen[key])
                    seen[key] = line
                except TypeError:       # an unhashable key: the base class refuses it
                    pass
        return super().construct_mapping(node, deep=deep)


def _yaml_load(text):
    """yaml.safe_load that refuses duplicate keys (raises _DuplicateKey, a YAMLError)."""
    return yaml.load(text, Loader=_UniqueKeyLoader)


def _lines(node, prefix=(), out=None):
    """Map key paths (tuples) to 1-based line numbers from a composed YAML node tree."""
    out = {} if out is None else out
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = prefix + (k.value,)
            out[key] = k.start_mark.line + 1
            _lines(v, key, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            out[prefix + (i,)] = v.start_mark.line + 1
            _lines(v, prefix + (i,), out)
    return out


def _dotted(path):
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


class _Ctx:
    """Where a key came from: `lines` maps key paths of the file to their lines, `overrides`
    the key paths a --set assigned to the --set's own key ("sampling.bands")."""

    def __init__(self, file, lines, overrides=None):
        self.file, self.lines = file, lines
        self.overrides = {} if overrides is None else overrides

    def set_at(self, path):
        """(the --set key, its path length) whose value holds `path`, or None."""
        for n in range(len(path), 0, -1):
            key = self.overrides.get(tuple(path[:n]))
            if key is not None:
                return key, n
        return None

    def fail(self, path, message):
        path = list(path)
        by_set = self.set_at(path)            # a value from --set is blamed on the --set
        if by_set is not None:
            key, n = by_set
            inner = f"{_dotted(path)}: " if n < len(path) else ""
            raise ScenarioError(f"--set {key}: {inner}{message}")
        line = None
        for n in range(len(path), 0, -1):
            line = self.lines.get(tuple(path[:n]))
            if line:
                break
        where = f"{self.file}:{line}" if line else f"{self.file}"
        raise ScenarioError(f"{where}: {_dotted(path)}: {message}")


def _check_num(ctx, path, v, spec):
    integer = spec["kind"] == "int"
    if isinstance(v, str) and spec.get("allow_inf") and v.strip().lower() in ("inf", ".inf"):
        v = math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        ctx.fail(path, f"must be {'an integer' if integer else 'a number'}{_range_text(spec)} (got {v!r})")
    if isinstance(v, float) and (math.isnan(v) or (math.isinf(v) and not spec.get("allow_inf"))):
        ctx.fail(path, f"must be a finite number{_range_text(spec)} (got {v!r})")
    lo, hi = spec.get("lo"), spec.get("hi")
    if lo is not None and (v < lo or (spec.get("lo_open") and v == lo)):
        ctx.fail(path, f"must be{_range_text(spec)} (got {v!r})")
    if hi is not None and v > hi:
        ctx.fail(path, f"must be{_range_text(spec)} (got {v!r})")
    return float(v) if not integer else int(v)


def _range_text(spec):
    lo, hi = spec.get("lo"), spec.get("hi")
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if spec.get('lo_open') else '>='} {lo}" + (" or inf" if spec.get("allow_inf") else "")
    left = "(" if spec.get("lo_open") else "["
    return f" in {left}{lo}, {hi}]"


def _check(ctx, path, v, spec, base_dir):
    kind = spec["kind"]
    if v is None and spec.get("nullable"):
        return None
    if kind in ("num", "int"):
        return _check_num(ctx, path, v, spec)
    if kind == "enum":
        if v not in spec["values"] or isinstance(v, bool):
            ctx.fail(path, f"must be one of {', '.join(map(str, spec['values']))} (got {v!r})")
        return v
    if kind == "name":
        # it names the run directory renders/<name>/: '.' and '..' would be renders/ itself
        # or the working directory, so a name cannot start with a dot
        if not isinstance(v, str) or not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", v):
            ctx.fail(path, f"must be a name of letters, digits, '_', '-', '.', not starting "
                     f"with '.' (got {v!r})")
        return v
    if kind == "str":
        if not isinstance(v, str):
            ctx.fail(path, f"must be a string (got {v!r})")
        return v
    if kind == "path":
        if v is None:
            return None
        if not isinstance(v, str):
            ctx.fail(path, f"must be a file path (got {v!r})")
        p = (base_dir / v) if not Path(v).is_absolute() else Path(v)
        if not p.is_file():
            ctx.fail(path, f"file not found: {p}")
        return str(p)
    if kind == "enumlist":
        if not isinstance(v, list) or not (v or spec.get("allow_empty")):
            what = "a list" if spec.get("allow_empty") else "a non-empty list"
            ctx.fail(path, f"must be {what} of {', '.join(spec['values'])} (got {v!r})")
        for i, item in enumerate(v):
            if item not in spec["values"]:
                ctx.fail(path + [i], f"must be one of {', '.join(spec['values'])} (got {item!r})")
        return list(v)
    if kind == "section":
        if not isinstance(v, dict):
            ctx.fail(path, f"must be a mapping with keys {', '.join(spec['keys'])} (got {v!r})")
        out = {}
        for k in v:
            if k not in spec["keys"]:
                ctx.fail(path + [k], f"unknown key; allowed: {', '.join(spec['keys'])}")
        for k, sub in spec["keys"].items():
            out[k] = _check(ctx, path + [k], v[k], sub, base_dir) if k in v else sub.get("default")
        return out
    if kind == "cases":
        if not isinstance(v, list):
            ctx.fail(path, f"must be a list of cases like {{H_over_R: 0.5, g: 1, P: 1}} (got {v!r})")
        return [_check_case(ctx, path + [i], c) for i, c in enumerate(v)]
    if kind == "grid":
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
            out[k] = [_check_num(ctx, path + [k, i], x, CASE_KEYS[k]) for i, x in enumerate(vals)]
        _check_controls(ctx, path, out)
        return out
    if kind == "lams":
        if not isinstance(v, list) or not v:
            ctx.fail(path, f"must be a non-empty list of lam values (numbers >= 0 or inf) (got {v!r})")
        return [_check_num(ctx, path + [i], x, CASE_KEYS["lam"]) for i, x in enumerate(v)]
    if kind == "presets":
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
    raise AssertionError(kind)


def _check_controls(ctx, path, d):
    if "H_over_R" not in d:
        ctx.fail(path, "needs H_over_R")
    has_gp = "g" in d or "P" in d
    if "lam" in d and has_gp:
        ctx.fail(path, "give either g and P, or lam, not both")
    if "lam" not in d and not ("g" in d and "P" in d):
        ctx.fail(path, "needs both g and P (or lam instead)")


def _check_case(ctx, path, c):
    if not isinstance(c, dict):
        ctx.fail(path, f"must be a mapping like {{H_over_R: 0.5, g: 1, P: 1}} (got {c!r})")
    out = {}
    for k, v in c.items():
        if k not in CASE_KEYS:
            ctx.fail(path + [k], f"unknown key; allowed: {', '.join(CASE_KEYS)}")
        out[k] = _check_num(ctx, path + [k], v, CASE_KEYS[k])
    _check_controls(ctx, path, out)
    if "g" in out and out["g"] == 0 and out["P"] == 0:
        ctx.fail(path, "g and P cannot both be 0 (no pressure at all)")
    return out


def _deep_merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _apply_set(raw, assignment, ctx):
    """--set key.path=value (value parsed as YAML) on the raw mapping."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected key.path=value")
    key, text = assignment.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not text.strip():
        raise ScenarioError(f"--set {key}: empty value; give a YAML value after '='")
    try:
        value = _yaml_load(text)
    except _DuplicateKey as err:
        raise ScenarioError(f"--set {key}: {err}") from None
    except yaml.YAMLError:
        raise ScenarioError(f"--set {key}: value {text!r} is not valid YAML") from None
    node = raw
    spec = {"kind": "section", "keys": SCHEMA}
    for i, p in enumerate(parts):
        if spec.get("kind") != "section" or p not in spec["keys"]:
            allowed = ", ".join(spec["keys"]) if spec.get("kind") == "section" else "(none)"
            raise ScenarioError(f"--set {key}: unknown key {p!r}; allowed here: {allowed}")
        spec = spec["keys"][p]
        if i == len(parts) - 1:
            node[p] = value
            ctx.overrides[tuple(parts)] = key
        else:
            if not isinstance(node.get(p), dict):
                node[p] = {}
            node = node[p]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: `settings` holds every key with defaults filled in; `lines` maps
    key paths of the file to their line numbers (for messages about a key)."""
    settings: dict
    source: str
    lines: dict = field(default_factory=dict, compare=False, repr=False)
    #: one-line remarks for the user (e.g. a preset that changes the grain size)
    notes: list = field(default_factory=list, compare=False, repr=False)
    #: key paths a --set assigned, to the --set's key (messages blame the --set, not a line)
    overrides: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def name(self) -> str:
        return self.settings["name"]

    def case_controls(self) -> list:
        """The cases' controls: the explicit list, then the grid (cartesian product)."""
        out = list(self.settings["cases"])
        grid = self.settings["grid"]
        if grid:
            keys = [k for k in ("H_over_R", "g", "P", "lam") if k in grid]
            for combo in itertools.product(*(grid[k] for k in keys)):
                out.append(dict(zip(keys, combo)))
        return out

    def cases(self) -> list:
        """Case objects, in run order."""
        s = self.settings
        lat, fl, sa, nu = s["lattice"], s["fluctuations"], s["sampling"], s["numerics"]
        common = dict(R_over_d=lat["R_over_d"], stencil=lat["stencil"], margin=lat["margin"],
                      move_cost=lat["move_cost"],
                      distribution=fl["distribution"], width=fl["width"], radius=fl["radius"],
                      tail=fl["tail"],
                      replicas=sa["replicas"], bands=sa["bands"], burn_in=sa["burn_in"],
                      seed=sa["seed"], precision=nu["precision"], arch=nu["arch"],
                      accuracy=s["accuracy"],
                      target_stderr={k: v for k, v in (sa["target_stderr"] or {}).items()
                                     if v is not None})
        if fl["table"]:
            common["table"] = tuple(_read_table(fl["table"]))
        if s["model"] == "deterministic":
            # No fluctuations: every band is the same narrow lattice band.
            common.update(distribution="constant", replicas=2, bands=1, burn_in=0)
        # Model only what the scene needs: omega feeds R_h, W_h and Omega_H(0) (always in the
        # summary); the occurrence map only the renders that draw it.
        maps = {"cases", "fig2", "animation"} & set(s["renders"])
        common["accumulate"] = ("occurrence", "omega") if maps else ("omega",)
        return [Case(**ctrl, **common) for ctrl in self.case_controls()]

    def transition_lams(self) -> list:
        """The lam values whose transitions a run refines: transitions.lam, else every distinct
        lam of the cases; each once, in increasing order."""
        tr = self.settings["transitions"]
        if tr is None:
            return []
        if tr["lam"] is not None:
            return sorted(set(tr["lam"]))          # a lam given twice is refined once
        return sorted({c.lam for c in self.cases()})

    def finder_settings(self):
        """transition.FinderSettings of the `transitions` section (None without one)."""
        from .transition import FinderSettings

        tr = self.settings["transitions"]
        if tr is None:
            return None
        return FinderSettings(plateau=tr["plateau"], floor=tr["floor"],
                              min_open_bands=tr["min_open_bands"], max_bands=tr["max_bands"])

    def resolved_yaml(self) -> str:
        d = copy.deepcopy(self.settings)
        if d.get("transitions") and d["transitions"]["lam"]:
            d["transitions"]["lam"] = ["inf" if math.isinf(x) else x
                                       for x in d["transitions"]["lam"]]
        for c in d["cases"]:
            if "lam" in c and math.isinf(c["lam"]):
                c["lam"] = "inf"
        if d["grid"] and "lam" in d["grid"]:
            d["grid"]["lam"] = ["inf" if math.isinf(x) else x for x in d["grid"]["lam"]]
        return yaml.safe_dump(d, sort_keys=False)


def case_path(scenario: Scenario, k: int) -> list:
    """Key path of case k in the file: ["cases", k] for a listed case, ["grid"] for the grid's."""
    n_listed = len(scenario.settings["cases"])
    return ["cases", k] if k < n_listed else ["grid"]


def fail_at(scenario: Scenario, path, message):
    """Raise the one-line ScenarioError "FILE:LINE: KEY: message" for a key of a loaded scenario."""
    _Ctx(scenario.source, scenario.lines, scenario.overrides).fail(list(path), message)


def figures_for(settings) -> list:
    """The renders a run draws: the narrow model has no per-case maps, so no 'cases' panels."""
    figs = list(settings["renders"])
    if settings["model"] == "narrow":
        figs = [f for f in figs if f != "cases"]
    return figs


def _read_table(path) -> tuple:
    """The values of a strength table file (strengths.read_table); ScenarioError if bad."""
    try:
        return read_table(path)
    except ValueError as err:
        raise ScenarioError(f"fluctuations.table: {err}") from None


def load_scenario(path, overrides=(), text: str | None = None) -> Scenario:
    """Read, merge the selected preset, apply --set overrides, and validate every key.

    Args:
        path: the scenario file (with `text`: only the name messages use, and the folder
            relative paths are taken from).
        overrides: "KEY.PATH=VALUE" assignments (--set).
        text: the scenario's YAML itself, instead of reading `path`.
    Raises:
        ScenarioError: missing file, YAML syntax, unknown key, wrong type or value out of range.
    """
    path = Path(path)
    if text is None:
        if path.is_dir():
            raise ScenarioError(f"{path}: is a directory, not a scenario file")
        if not path.is_file():
            raise ScenarioError(f"{path}: scenario file not found")
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as err:
            raise ScenarioError(f"{path}: not a text (UTF-8) scenario file: byte {err.start} is "
                                f"0x{err.object[err.start]:02x}") from None
        except OSError as err:
            raise ScenarioError(f"{path}: cannot read the scenario file "
                                f"({err.strerror or err})") from None
    try:
        node = yaml.compose(text)
        raw = _yaml_load(text)
    except _DuplicateKey as err:
        raise ScenarioError(f"{path}:{err.line}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ScenarioError(f"{path}{line}: not valid YAML: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: must be a YAML mapping with at least 'name' and cases or grid")
    ctx = _Ctx(str(path), _lines(node) if node is not None else {})
    for assignment in overrides:
        _apply_set(raw, assignment, ctx)
    for k in raw:
        if k not in SCHEMA:
            ctx.fail([k], f"unknown key; allowed: {', '.join(SCHEMA)}")
    presets = _check(ctx, ["presets"], raw.get("presets", {}), SCHEMA["presets"], path.parent)
    preset = raw.get("preset")
    if preset is not None:
        if preset not in presets and preset != "paper":
            ctx.fail(["preset"], f"must be one of {', '.join(['paper', *presets])} (got {preset!r})")
        if preset in presets:
            lattice = raw.get("lattice")
            grains_before = lattice.get("R_over_d") if isinstance(lattice, dict) else None
            raw = _deep_merge(raw, presets[preset])
            for assignment in overrides:    # explicit --set wins over the preset
                if not assignment.startswith("preset="):
                    _apply_set(raw, assignment, ctx)
    settings = {}
    for k, spec in SCHEMA.items():
        if k in raw:
            settings[k] = _check(ctx, [k], raw[k], spec, path.parent)
        elif spec.get("required"):
            ctx.fail([k], "missing (required)")
        else:
            # Absent sections get their defaults; an absent optional section (animation) is None.
            settings[k] = _check(ctx, [k], {}, spec, path.parent) \
                if spec["kind"] == "section" and "default" not in spec \
                else copy.deepcopy(spec.get("default"))
    for knob, section in _KNOB_SECTIONS.items():
        if settings[section][knob] is None:
            settings[section][knob] = LEVELS[settings["accuracy"]][knob]
    if settings["fluctuations"]["distribution"] == "table" and not settings["fluctuations"]["table"]:
        ctx.fail(["fluctuations", "table"], "required when distribution is table (a file of values)")
    fl = settings["fluctuations"]
    if fl["distribution"] not in ("table", "constant"):
        from .strengths import Strengths

        try:        # each family's own range of width (and tail), named at its line
            Strengths(fl["distribution"], fl["width"], tail=fl["tail"])
        except ValueError as err:
            key = "tail" if str(err).startswith("tail") else "width"
            ctx.fail(["fluctuations", key], str(err).splitlines()[0])
    else:           # not used by these two: the generic range
        _check_num(ctx, ["fluctuations", "width"], fl["width"], _WIDTH_UNUSED)
    if fl["table"]:
        try:
            read_table(fl["table"])
        except ValueError as err:
            ctx.fail(["fluctuations", "table"], str(err).splitlines()[0])
    sa = settings["sampling"]
    if (settings["model"] == "fluctuating" and sa["replicas"] < 2
            and any(v is not None for v in (sa["target_stderr"] or {}).values())):
        # a target is a jackknife stderr, which one replica cannot give: blame the key the
        # user just set (a --set), else the replicas
        set_paths = [list(k) for k in ctx.overrides
                     if tuple(k[:2]) == ("sampling", "target_stderr")]
        blame = set_paths[0] if set_paths and not ctx.set_at(["sampling", "replicas"]) \
            else ["sampling", "replicas"]
        ctx.fail(blame, "a target_stderr needs replicas >= 2 (a jackknife error needs two "
                 f"replicas) (got replicas {sa['replicas']})")
    sc = Scenario(settings, str(path), ctx.lines, overrides=dict(ctx.overrides))
    if preset in presets:
        # R/d is the grain size: a preset that changes it answers another physical question
        file_Rd = grains_before or SCHEMA["lattice"]["keys"]["R_over_d"]["default"]
        Rd = settings["lattice"]["R_over_d"]
        if Rd != file_Rd:
            sc.notes.append(f"preset {preset!r} sets lattice.R_over_d = {Rd} (the file: "
                            f"{file_Rd}): other grains, i.e. another granular layer, not the "
                            "same answer for less; for that use --set accuracy=draft")
    if not sc.case_controls():
        ctx.fail(["cases"], "no cases: give a list under 'cases' or a 'grid'")
    try:
        cases = sc.cases()
    except ValueError as err:   # anything Case itself refuses (e.g. too thin for R_over_d)
        raise ScenarioError(f"{path}: {str(err).splitlines()[0]}") from None
    anim = settings["animation"]
    if anim is not None and anim["case"] >= len(cases):
        ctx.fail(["animation", "case"], f"must be a case index in [0, {len(cases) - 1}] (got {anim['case']})")
    if "animation" in settings["renders"] and anim is None:
        ctx.fail(["renders"], "'animation' needs an 'animation:' section ({case: 0, bands: 60})")
    if settings["model"] == "narrow" and settings["transitions"] is not None:
        ctx.fail(["transitions"], "needs a lattice model (fluctuating or deterministic); the "
                 "narrow model's threshold is `taichi-shear narrow` / open_threshold(lam)")
    if settings["model"] == "narrow" and set(settings["renders"]) - {"cases", "fig4", "fig3"}:
        ctx.fail(["renders"], "the narrow model has no maps; allowed renders: cases, fig3, fig4")
    return sc
