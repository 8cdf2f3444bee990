"""Scenario files (their keys: schema.py), validated completely before anything runs.

Every refusal is one line: "FILE:LINE: KEY: what is allowed (got VALUE)", raised as
ScenarioError, which the CLI turns into exit status 2 before any work or any file is written.
"""
from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..model.accuracy import LEVELS
from ..model.case import Case
from .schema import (EXTRA_KINDS, FIGURE_NAMES, KNOB_SECTIONS, MODELS, SCHEMA, SECTIONS,
                     WIDTH_UNUSED, AnimationSection, FluctuationsSection, LatticeSection,
                     NumericsSection, SamplingSection, TransitionsSection)
from ..model.strengths import read_table
from .identity import case_count
from ..texts import first_line
from .yamlcheck import (CheckError, Ctx, DuplicateKey, YamlTooBig, bounded_compose, check,
                        check_num, deep_merge, key_lines, yaml_load)

__all__ = ["ScenarioError", "Scenario", "load_scenario", "MAX_CASES", "figures_for", "case_path",
           "fail_at", "MODELS", "FIGURE_NAMES", "SCHEMA"]


#: The most cases a scenario may have unless the user raises it (--max-cases): the paper's
#: largest grid is 171 cases, and 10^4 cases of the default lattice take hours here.
MAX_CASES = 10_000


class ScenarioError(CheckError):
    """A scenario that cannot run; the message is one line naming file, key and what is allowed."""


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
        value = yaml_load(text)
    except (DuplicateKey, YamlTooBig) as err:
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

    @property
    def model(self) -> str:
        return self.settings["model"]

    @property
    def geometry(self) -> str:
        return self.settings["geometry"]

    def _section(self, key):
        d = self.settings[key]
        return None if d is None else SECTIONS[key](**d)

    @property
    def lattice(self) -> LatticeSection:
        return self._section("lattice")

    @property
    def fluctuations(self) -> FluctuationsSection:
        return self._section("fluctuations")

    @property
    def sampling(self) -> SamplingSection:
        return self._section("sampling")

    @property
    def numerics(self) -> NumericsSection:
        return self._section("numerics")

    @property
    def animation(self) -> AnimationSection | None:
        return self._section("animation")

    @property
    def transitions(self) -> TransitionsSection | None:
        return self._section("transitions")

    @property
    def renders(self) -> list:
        return list(self.settings["renders"])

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
        """Case objects, in run order; built once (at load), so the strength table is read
        once and every part of a run sees the same cases."""
        if "_cases" not in self.__dict__:
            object.__setattr__(self, "_cases", tuple(self._build_cases()))
        return list(self.__dict__["_cases"])

    def _build_cases(self) -> list:
        s = self.settings
        lat, fl, sa, nu = s["lattice"], s["fluctuations"], s["sampling"], s["numerics"]
        common = dict(R_over_d=lat["R_over_d"], stencil=lat["stencil"], margin=lat["margin"],
                      move_cost=lat["move_cost"],
                      distribution=fl["distribution"], width=fl["width"], radius=fl["radius"],
                      tail=fl["tail"],
                      replicas=sa["replicas"], bands=sa["bands"], burn_in=sa["burn_in"],
                      seed=sa["seed"], peak=sa["peak"], precision=nu["precision"], arch=nu["arch"],
                      accuracy=s["accuracy"], geometry=s["geometry"],
                      target_stderr={k: v for k, v in (sa["target_stderr"] or {}).items()
                                     if v is not None})
        if fl["table"]:
            common["table"] = tuple(_read_table(fl["table"]))
        if s["layers"]:
            common["layers"] = s["layers"]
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
        from ..study.transition import FinderSettings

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
    Ctx(scenario.source, scenario.lines, scenario.overrides, ScenarioError).fail(list(path), message)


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


def _check_case_count(settings: dict, ctx, max_cases: int):
    n = case_count(settings)             # counted, not built
    if n <= max_cases:
        return
    grid = settings.get("grid") or {}
    parts = ([f"cases: {len(settings['cases'])}"] if settings.get("cases") else []) + (
        [f"grid: {' x '.join(f'{len(v)} {k}' for k, v in grid.items())}"] if grid else [])
    ctx.fail(["grid"] if grid else ["cases"],
             f"{n} cases ({', '.join(parts)}), more than the limit of {max_cases}; check the "
             f"grid for a typo, or raise the limit with --max-cases {n}")


def load_scenario(path, overrides=(), text: str | None = None,
                  max_cases: int | None = None) -> Scenario:
    """Read, merge the selected preset, apply --set overrides, and validate every key.

    Args:
        path: the scenario file (with `text`: only the name messages use, and the folder
            relative paths are taken from).
        overrides: "KEY.PATH=VALUE" assignments (--set).
        text: the scenario's YAML itself, instead of reading `path`.
        max_cases: refuse more cases than this (default MAX_CASES), counted before any is
            built.
    Raises:
        ScenarioError: missing file, YAML syntax or past its limits, unknown key, wrong type,
            value out of range, more cases than max_cases.
    """
    path = Path(path)
    node, raw = _parse(path, _read_text(path) if text is None else text)
    ctx = Ctx(str(path), key_lines(node) if node is not None else {}, error=ScenarioError)
    for assignment in overrides:
        _apply_set(raw, assignment, ctx)
    for k in raw:
        if k not in SCHEMA:
            ctx.fail([k], f"unknown key; allowed: {', '.join(SCHEMA)}")
    raw, preset_note = _with_preset(raw, overrides, ctx, path)
    settings = _checked_settings(raw, ctx, path)
    _check_case_count(settings, ctx, MAX_CASES if max_cases is None else max_cases)
    _check_strengths(settings["fluctuations"], ctx)
    _check_targets(settings, ctx)
    sc = Scenario(settings, str(path), ctx.lines, overrides=dict(ctx.overrides))
    if preset_note:
        sc.notes.append(preset_note)
    _check_cases(sc, ctx)
    return sc


def _read_text(path: Path) -> str:
    """The scenario file's text (refused: a folder, a missing file, not UTF-8, unreadable)."""
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario file")
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not a text (UTF-8) scenario file: byte {err.start} is "
                            f"0x{err.object[err.start]:02x}") from None
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read the scenario file "
                            f"({err.strerror or err})") from None


def _parse(path: Path, text: str):
    """(composed node for the lines, the mapping): YAML syntax and duplicate keys refused."""
    try:
        node = bounded_compose(text)
        raw = yaml_load(text, node)
    except DuplicateKey as err:
        raise ScenarioError(f"{path}:{err.line}: {err}") from None
    except YamlTooBig as err:
        raise ScenarioError(f"{path}: refused: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        problem = getattr(err, "problem", None) or first_line(err)
        raise ScenarioError(f"{path}{line}: not valid YAML: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: must be a YAML mapping with at least 'name' and cases or grid")
    return node, raw


def _with_preset(raw, overrides, ctx, path):
    """The mapping with its selected preset merged (explicit --set still wins), and the note
    to give when the preset changes the grain size (None otherwise)."""
    presets = check(ctx, ["presets"], raw.get("presets", {}), SCHEMA["presets"], path.parent,
                    EXTRA_KINDS)
    preset = raw.get("preset")
    if preset is None:
        return raw, None
    if preset not in presets and preset != "paper":
        ctx.fail(["preset"], f"must be one of {', '.join(['paper', *presets])} (got {preset!r})")
    if preset not in presets:
        return raw, None
    lattice = raw.get("lattice")
    file_Rd = lattice.get("R_over_d") if isinstance(lattice, dict) else None
    file_Rd = file_Rd or SCHEMA["lattice"]["keys"]["R_over_d"]["default"]
    raw = deep_merge(raw, presets[preset])
    for assignment in overrides:
        if not assignment.startswith("preset="):
            _apply_set(raw, assignment, ctx)
    lattice = raw.get("lattice")
    Rd = lattice.get("R_over_d") if isinstance(lattice, dict) else None
    Rd = Rd or SCHEMA["lattice"]["keys"]["R_over_d"]["default"]
    if Rd == file_Rd:
        return raw, None
    # R/d is the grain size: a preset that changes it answers another physical question
    return raw, (f"preset {preset!r} sets lattice.R_over_d = {Rd} (the file: {file_Rd}): "
                 "other grains, i.e. another granular layer, not the same answer for less; "
                 "for that use --set accuracy=draft")


def _checked_settings(raw, ctx, path) -> dict:
    """Every key checked, absent ones at their defaults, the accuracy level's knobs filled."""
    settings = {}
    for k, spec in SCHEMA.items():
        if k in raw:
            settings[k] = check(ctx, [k], raw[k], spec, path.parent, EXTRA_KINDS)
        elif spec.get("required"):
            ctx.fail([k], "missing (required)")
        else:
            # Absent sections get their defaults; an absent optional section (animation) is None.
            settings[k] = check(ctx, [k], {}, spec, path.parent, EXTRA_KINDS) \
                if spec["kind"] == "section" and "default" not in spec \
                else copy.deepcopy(spec.get("default"))
    for knob, section in KNOB_SECTIONS.items():
        if settings[section][knob] is None:
            settings[section][knob] = LEVELS[settings["accuracy"]][knob]
    return settings


def _check_strengths(fl: dict, ctx):
    """The strength family's own range of width (and tail), and the table file, at their lines."""
    if fl["distribution"] == "table" and not fl["table"]:
        ctx.fail(["fluctuations", "table"], "required when distribution is table (a file of values)")
    if fl["distribution"] not in ("table", "constant"):
        from ..model.strengths import Strengths

        try:
            Strengths(fl["distribution"], fl["width"], tail=fl["tail"])
        except ValueError as err:
            key = "tail" if str(err).startswith("tail") else "width"
            ctx.fail(["fluctuations", key], first_line(err))
    else:           # not used by these two: the generic range
        check_num(ctx, ["fluctuations", "width"], fl["width"], WIDTH_UNUSED)
    if fl["table"]:
        try:
            read_table(fl["table"])
        except ValueError as err:
            ctx.fail(["fluctuations", "table"], first_line(err))


def _check_targets(settings: dict, ctx):
    """A target is a jackknife stderr, which one replica cannot give: blame the key the user
    just set (a --set), else the replicas."""
    sa = settings["sampling"]
    if not (settings["model"] == "fluctuating" and sa["replicas"] < 2
            and any(v is not None for v in (sa["target_stderr"] or {}).values())):
        return
    set_paths = [list(k) for k in ctx.overrides if tuple(k[:2]) == ("sampling", "target_stderr")]
    blame = set_paths[0] if set_paths and not ctx.set_at(["sampling", "replicas"]) \
        else ["sampling", "replicas"]
    ctx.fail(blame, "a target_stderr needs replicas >= 2 (a jackknife error needs two "
             f"replicas) (got replicas {sa['replicas']})")


def _check_cases(sc: Scenario, ctx):
    """The cases themselves (built here, once), and what refers to them."""
    settings = sc.settings
    if not sc.case_controls():
        ctx.fail(["cases"], "no cases: give a list under 'cases' or a 'grid'")
    if settings["layers"]:
        from ..model.layers import check_height, normalize_layers

        stack = normalize_layers(settings["layers"])
        for ctrl in sc.case_controls():       # the top layer must have room in every case
            why = check_height(stack, ctrl["H_over_R"])
            if why:
                ctx.fail(["layers"], why)
    try:
        cases = sc.cases()
    except ValueError as err:   # anything Case itself refuses (e.g. too thin for R_over_d)
        raise ScenarioError(f"{sc.source}: {first_line(err)}") from None
    anim = settings["animation"]
    if anim is not None and anim["case"] >= len(cases):
        ctx.fail(["animation", "case"], f"must be a case index in [0, {len(cases) - 1}] "
                 f"(got {anim['case']})")
    if "animation" in settings["renders"] and anim is None:
        ctx.fail(["renders"], "'animation' needs an 'animation:' section ({case: 0, bands: 60})")
    if settings["model"] == "narrow" and settings["transitions"] is not None:
        ctx.fail(["transitions"], "needs a lattice model (fluctuating or deterministic); the "
                 "narrow model's threshold is `taichi-shear narrow` / open_threshold(lam)")
    if settings["geometry"] == "linear":
        _check_linear(settings, ctx)
    elif "linear_law" in settings["renders"]:
        ctx.fail(["renders"], "'linear_law' is the linear cell's W_H(H) law and needs "
                 f"geometry: linear (got geometry: {settings['geometry']}); a disk draws "
                 + ", ".join(f for f in FIGURE_NAMES if f != "linear_law"))
    if settings["model"] == "narrow" and settings["geometry"] == "linear" \
            and set(settings["renders"]) - {"cases"}:
        # the linear cell's narrow band is the vertical line: W_H = 0, no law to fit
        ctx.fail(["renders"], "the narrow model of the linear cell is the vertical line above "
                 "the split (W_H = 0); allowed renders: cases")
    if settings["model"] == "narrow" and set(settings["renders"]) - {"cases", "fig4", "fig3"}:
        ctx.fail(["renders"], "the narrow model has no maps; allowed renders: cases, fig3, fig4")


def _check_linear(settings: dict, ctx):
    """What the linear cell has not: the disk's figures (its axis, its g~ and lam laws; its
    own law is linear_law, whose heights the figure's selection checks in preflight) and
    an open -> closed transition (a linear band never closes: reaching a side edge is the
    lattice's boundary, not a dome)."""
    if settings["transitions"] is not None:
        ctx.fail(["transitions"], "the linear cell has no open -> closed transition "
                 "(geometry: linear); remove the transitions section")
    other = [f for f in settings["renders"] if f not in ("cases", "linear_law")]
    if other:
        ctx.fail(["renders"], f"the linear cell draws only 'cases' (occurrence maps and "
                 f"X_h, W_h profiles) and 'linear_law' (W_H/d against H/d, the fitted "
                 f"power law); not {', '.join(other)}")
