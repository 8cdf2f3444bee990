"""runs/schema.py key by key: every default, every range's edges and refusal, the checkers of
the schema's own kinds (cases, grid, lams, presets, layers) with their refusals matched in
full, and the typed records of the sections.

These are fast focused tests of the module (tools/mutate.py): scenarios are loaded from text,
nothing runs.
"""
import dataclasses
import math
from pathlib import Path

import pytest

from taichi_shear.runs.identity import filled
from taichi_shear.runs.scenario import ScenarioError, load_scenario
from taichi_shear.runs.schema import (EXTRA_KINDS, KNOB_SECTIONS, SCHEMA, SECTIONS,
                                      check_case, check_controls)
from taichi_shear.runs.yamlcheck import CheckError, Ctx, check

MIN = "name: m\ncases: [{H_over_R: 0.5, lam: 1}]\n"       # the extra text starts at line 3


def load(extra="", overrides=()):
    return load_scenario("m.yaml", overrides, text=MIN + extra)


def refused(extra, overrides=()):
    with pytest.raises(ScenarioError) as err:
        load(extra, overrides)
    return str(err.value)


def set_key(path, value):
    """The YAML of one key path set to `value` ("a.b" -> "a: {b: value}")."""
    *outer, last = path.split(".")
    text = f"{{{last}: {value}}}" if outer else f"{last}: {value}"
    for part in reversed(outer[1:]):
        text = f"{{{part}: {text}}}"
    return f"{outer[0]}: {text}\n" if outer else text + "\n"


# --- defaults -------------------------------------------------------------------------------
def test_every_key_left_out_is_at_its_default():
    assert load().settings == {
        "name": "m", "description": "", "model": "fluctuating", "geometry": "disk",
        "accuracy": "standard", "layers": None,
        "lattice": {"R_over_d": 40, "stencil": 32, "move_cost": "grains", "margin": 0},
        "fluctuations": {"distribution": "lognormal", "width": 0.25, "radius": 1.3,
                         "table": None, "tail": 0.0},
        "sampling": {"replicas": 8, "bands": 500, "burn_in": 200, "seed": 1,
                     "peak": "smoothed", "target_stderr": None},
        "numerics": {"precision": "f64", "arch": "cpu", "threads": None},
        "cases": [{"H_over_R": 0.5, "lam": 1.0}], "grid": None, "renders": ["cases"],
        "animation": None, "transitions": None, "preset": None, "presets": {}}


def test_an_empty_optional_section_is_at_its_defaults():
    s = load("animation: {}\ntransitions: {}\nsampling: {target_stderr: {}}\n").settings
    assert s["animation"] == {"case": 0, "bands": 60}
    assert s["transitions"] == {"lam": None, "plateau": 0.99, "floor": 1e-3,
                                "min_open_bands": 20, "max_bands": 100_000}
    assert s["sampling"]["target_stderr"] == {
        "R_H": None, "W_H": None, "Omega_H0": None, "fraction_open": None, "h_axis": None,
        "X_H": None}
    assert own(["sampling", "target_stderr"], {"X_H": 0.0001, "R_H": None}) == {
        "R_H": None, "W_H": None, "Omega_H0": None, "fraction_open": None, "h_axis": None,
        "X_H": 0.0001}


def test_the_accuracy_level_fills_the_knobs_left_out_and_a_knob_given_wins():
    s = load("accuracy: draft\nsampling: {bands: 7}\nnumerics: {precision: f32}\n").settings
    assert (s["lattice"]["stencil"], s["sampling"]["replicas"], s["sampling"]["bands"],
            s["sampling"]["burn_in"], s["numerics"]["precision"]) == (32, 4, 7, 200, "f32")
    assert s["sampling"]["seed"] == 1 and s["lattice"]["R_over_d"] == 40   # not knobs
    assert KNOB_SECTIONS == {"stencil": "lattice", "replicas": "sampling", "bands": "sampling",
                             "burn_in": "sampling", "precision": "numerics"}


def test_a_run_directory_without_sampling_peak_is_read_as_the_raw_peak():
    """The peak's default changed what is computed: a resolved scenario written before the key
    existed is filled with the old behaviour (raw), a new one gets smoothed."""
    old = load().settings
    del old["sampling"]["peak"]
    assert filled(old)["sampling"]["peak"] == "raw"
    assert filled(old)["sampling"]["seed"] == 1
    assert filled({"name": "m"})["sampling"]["peak"] == "raw"


def test_the_section_records_hold_exactly_the_sections_keys():
    for key, record in SECTIONS.items():
        assert [f.name for f in dataclasses.fields(record)] == list(SCHEMA[key]["keys"]), key
    sc = load("animation: {case: 0, bands: 5}\ntransitions: {max_bands: 9}\n")
    assert sc.lattice.R_over_d == 40 and sc.fluctuations.radius == 1.3
    assert sc.sampling.peak == "smoothed" and sc.numerics.arch == "cpu"
    assert sc.animation.bands == 5 and sc.transitions.max_bands == 9


# --- the ranges -------------------------------------------------------------------------------
# (key, edges accepted, the range a refused value is told)
RANGES = [
    ("lattice.R_over_d", [4, 2000], [3, 2001], "in [4, 2000]"),
    ("lattice.margin", [0, 10000], [-1, 10001], "in [0, 10000]"),
    ("fluctuations.radius", [0, 10], [-0.1, 10.5], "in [0, 10]"),
    ("sampling.replicas", [1, 100000], [0, 100001], "in [1, 100000]"),
    ("sampling.bands", [1, 10**8], [0, 10**8 + 1], "in [1, 100000000]"),
    ("sampling.burn_in", [0, 10**8], [-1, 10**8 + 1], "in [0, 100000000]"),
    ("sampling.seed", [0, 2**32 - 1], [-1, 2**32], "in [0, 4294967295]"),
    ("numerics.threads", [1, 1024], [0, 1025], "in [1, 1024]"),
    ("animation.bands", [1, 10000], [0, 10001], "in [1, 10000]"),
    ("animation.case", [0], [-1, 10**6 + 1], "in [0, 1000000]"),
    ("transitions.plateau", [0.5000001, 0.999999], [0.5, 1], "in (0.5, 0.999999]"),
    ("transitions.floor", [0.0001, 0.5], [0, 0.6], "in (0, 0.5]"),
    ("transitions.min_open_bands", [1, 10**6], [0, 10**6 + 1], "in [1, 1000000]"),
    ("transitions.max_bands", [1, 10**9], [0, 10**9 + 1], "in [1, 1000000000]"),
    ("sampling.target_stderr.R_H", [0.0001], [0, -1], "> 0"),
    ("sampling.target_stderr.X_H", [], [0], "> 0"),     # X_H: the linear cell's only
]


def value_at(settings, path):
    for part in path.split("."):
        settings = settings[part]
    return settings


@pytest.mark.parametrize("path, ok, bad, range_", RANGES, ids=[r[0] for r in RANGES])
def test_each_number_is_accepted_to_its_edges_and_refused_past_them(path, ok, bad, range_):
    for v in ok:
        assert value_at(load(set_key(path, v)).settings, path) == v
    for v in bad:
        assert refused(set_key(path, v)) == f"m.yaml:3: {path}: must be {range_} (got {v!r})"


@pytest.mark.parametrize("path, kind", [
    ("lattice.R_over_d", "an integer in [4, 2000]"), ("lattice.margin", "an integer in [0, 10000]"),
    ("sampling.seed", "an integer in [0, 4294967295]"), ("animation.case", "an integer in [0, 1000000]"),
    ("numerics.threads", "an integer in [1, 1024]"),
    ("transitions.max_bands", "an integer in [1, 1000000000]"),
    ("fluctuations.radius", "a number in [0, 10]"), ("transitions.floor", "a number in (0, 0.5]"),
])
def test_each_integer_is_an_integer(path, kind):
    v = 2.5 if "integer" in kind else "'x'"
    assert refused(set_key(path, v)) == f"m.yaml:3: {path}: must be {kind} (got {v})"


def test_the_tail_fraction_is_in_0_1_and_the_family_refuses_1():
    for v in (0, 0.5, 1):
        assert load(f"fluctuations: {{distribution: constant, tail: {v}}}\n") \
            .fluctuations.tail == v
    assert load("fluctuations: {distribution: core_tail, width: 0.5, tail: 0.25}\n") \
        .fluctuations.tail == 0.25
    assert refused("fluctuations: {distribution: constant, tail: -0.1}\n") == \
        "m.yaml:3: fluctuations.tail: must be in [0, 1] (got -0.1)"
    assert refused("fluctuations: {distribution: constant, tail: 1.5}\n") == \
        "m.yaml:3: fluctuations.tail: must be in [0, 1] (got 1.5)"


def test_a_width_the_family_does_not_use_is_in_0_2():
    assert load("fluctuations: {distribution: constant, width: 2}\n").fluctuations.width == 2
    for v in (0.0, 2.5):
        assert refused(f"fluctuations: {{distribution: constant, width: {v}}}\n") == \
            f"m.yaml:3: fluctuations.width: must be in (0, 2] (got {v})"
    assert refused("fluctuations: {width: x}\n") == \
        "m.yaml:3: fluctuations.width: must be a number (got 'x')"


CHOICES = [
    ("model", "narrow, deterministic, fluctuating"),
    ("geometry", "disk, linear"),
    ("accuracy", "draft, standard, paper"),
    ("lattice.stencil", "4, 8, 16, 32, 48"),
    ("lattice.move_cost", "grains, endpoints"),
    ("fluctuations.distribution", "uniform, normal, constant, table, lognormal, gamma, weibull, "
                                  "core_tail"),
    ("sampling.peak", "smoothed, raw"),
    ("numerics.precision", "f64, f32"),
    ("numerics.arch", "cpu, cuda, auto"),
]


@pytest.mark.parametrize("path, allowed", CHOICES, ids=[c[0] for c in CHOICES])
def test_each_choice_names_what_is_allowed(path, allowed):
    assert refused(set_key(path, "other")) == f"m.yaml:3: {path}: must be one of {allowed} (got 'other')"


@pytest.mark.parametrize("path, text, value", [
    ("lattice.stencil", "8", 8), ("lattice.stencil", "null", 32),
    ("lattice.move_cost", "endpoints", "endpoints"), ("model", "deterministic", "deterministic"),
    ("geometry", "disk", "disk"), ("accuracy", "paper", "paper"), ("sampling.peak", "raw", "raw"),
    ("numerics.precision", "f32", "f32"), ("numerics.arch", "auto", "auto"),
    ("description", "text", "text"), ("preset", "null", None), ("layers", "null", None),
    ("numerics.threads", "null", None), ("sampling.replicas", "null", 8),
    ("sampling.target_stderr", "null", None), ("transitions", "null", None),
    ("renders", "[]", []), ("renders", "[cases, fig2, fig3, fig4, fig5b, laws]",
                            ["cases", "fig2", "fig3", "fig4", "fig5b", "laws"]),
])
def test_each_key_takes_its_values(path, text, value):
    assert value_at(load(set_key(path, text)).settings, path) == value


def test_name_is_required_and_a_name_of_the_run_directory():
    with pytest.raises(ScenarioError, match=r"^m\.yaml: name: missing \(required\)$"):
        load_scenario("m.yaml", text="cases: [{H_over_R: 0.5, lam: 1}]\n")
    with pytest.raises(ScenarioError, match=r"^m\.yaml:1: name: must be a name of letters"):
        load_scenario("m.yaml", text="name: .run\ncases: [{H_over_R: 0.5, lam: 1}]\n")
    assert refused("description: 3\n") == "m.yaml:3: description: must be a string (got 3)"
    assert own_refusal(["preset"], 3) == "s.yaml: preset: must be a string (got 3)"
    assert refused("renders: [fig9]\n") == (
        "m.yaml:3: renders[0]: must be one of cases, fig2, fig3, fig4, fig5b, animation, laws, "
        "linear_law (got 'fig9')")


# --- the schema's own kinds: cases, grid, lams, presets, layers --------------------------------
CTX = Ctx("s.yaml", {("cases",): 7})


def own(path, v):
    """The value at `path` checked by the schema's spec, its own kinds included."""
    spec = {"kind": "section", "keys": SCHEMA}
    for part in path:
        spec = spec["keys"][part]
    return check(CTX, list(path), v, spec, Path("."), EXTRA_KINDS)


def own_refusal(path, v):
    with pytest.raises(CheckError) as err:
        own(path, v)
    return str(err.value)


def test_a_case_is_its_controls_as_numbers():
    assert check_case(CTX, ["cases", 0], {"H_over_R": 1, "g": 2, "P": 0}) == \
        {"H_over_R": 1.0, "g": 2.0, "P": 0.0}
    assert check_case(CTX, ["cases", 0], {"H_over_R": 10, "g": 0, "P": 1}) == \
        {"H_over_R": 10.0, "g": 0.0, "P": 1.0}
    assert check_case(CTX, ["cases", 0], {"H_over_R": 0.5, "lam": "inf"}) == \
        {"H_over_R": 0.5, "lam": math.inf}
    assert check_case(CTX, ["cases", 0], {"H_over_R": 0.5, "lam": 0}) == {"H_over_R": 0.5, "lam": 0.0}
    assert own(["cases"], []) == []
    assert own(["cases"], [{"H_over_R": 1, "lam": 2}, {"H_over_R": 2, "g": 1, "P": 1}]) == \
        [{"H_over_R": 1.0, "lam": 2.0}, {"H_over_R": 2.0, "g": 1.0, "P": 1.0}]


@pytest.mark.parametrize("case, message", [
    (3, "cases[0]: must be a mapping like {H_over_R: 0.5, g: 1, P: 1} (got 3)"),
    ({"H_over_R": 0.5, "lam": 1, "x": 1}, "cases[0].x: unknown key; allowed: H_over_R, g, P, lam"),
    ({"g": 1, "P": 1}, "cases[0]: needs H_over_R"),
    ({"H_over_R": 0.5, "g": 1, "lam": 1}, "cases[0]: give either g and P, or lam, not both"),
    ({"H_over_R": 0.5, "P": 1, "lam": 1}, "cases[0]: give either g and P, or lam, not both"),
    ({"H_over_R": 0.5, "g": 1}, "cases[0]: needs both g and P (or lam instead)"),
    ({"H_over_R": 0.5, "P": 1}, "cases[0]: needs both g and P (or lam instead)"),
    ({"H_over_R": 0.5}, "cases[0]: needs both g and P (or lam instead)"),
    ({"H_over_R": 0.5, "g": 0, "P": 0}, "cases[0]: g and P cannot both be 0 (no pressure at all)"),
    ({"H_over_R": 0, "lam": 1}, "cases[0].H_over_R: must be in (0, 10] (got 0)"),
    ({"H_over_R": 10.5, "lam": 1}, "cases[0].H_over_R: must be in (0, 10] (got 10.5)"),
    ({"H_over_R": 0.5, "g": -1, "P": 1}, "cases[0].g: must be >= 0 (got -1)"),
    ({"H_over_R": 0.5, "g": 1, "P": -1}, "cases[0].P: must be >= 0 (got -1)"),
    ({"H_over_R": 0.5, "lam": -1}, "cases[0].lam: must be >= 0 or inf (got -1)"),
    ({"H_over_R": 0.5, "g": "inf", "P": 1}, "cases[0].g: must be a number >= 0 (got 'inf')"),
])
def test_a_bad_case_is_refused_naming_its_key(case, message):
    assert own_refusal(["cases"], [case]) == f"s.yaml:7: {message}"


def test_cases_must_be_a_list():
    assert own_refusal(["cases"], {"H_over_R": 1}) == (
        "s.yaml:7: cases: must be a list of cases like {H_over_R: 0.5, g: 1, P: 1} "
        "(got {'H_over_R': 1})")


def test_the_controls_of_a_grid():
    assert own(["grid"], None) is None
    assert own(["grid"], {"H_over_R": [0.5, 1], "lam": [1, "inf"]}) == \
        {"H_over_R": [0.5, 1.0], "lam": [1.0, math.inf]}
    assert own(["grid"], {"H_over_R": [1], "g": [0, 1], "P": [2]}) == \
        {"H_over_R": [1.0], "g": [0.0, 1.0], "P": [2.0]}
    check_controls(CTX, ["grid"], {"H_over_R": [1], "lam": [1]})            # no refusal


@pytest.mark.parametrize("grid, message", [
    ([1], "grid: must be a mapping of lists, e.g. {H_over_R: [0.5], g: [1], P: [1]} (got [1])"),
    ({"H_over_R": [1], "lam": [1], "x": [1]}, "grid.x: unknown key; allowed: H_over_R, g, P, lam"),
    ({"H_over_R": [1], "lam": []}, "grid.lam: must be a non-empty list of numbers (got [])"),
    ({"H_over_R": 1, "lam": [1]}, "grid.H_over_R: must be a non-empty list of numbers (got 1)"),
    ({"H_over_R": [1], "lam": [1, -2]}, "grid.lam[1]: must be >= 0 or inf (got -2)"),
    ({"lam": [1]}, "grid: needs H_over_R"),
    ({"H_over_R": [1], "lam": [1], "g": [1]}, "grid: give either g and P, or lam, not both"),
    ({"H_over_R": [1], "g": [1]}, "grid: needs both g and P (or lam instead)"),
])
def test_a_bad_grid_is_refused_naming_its_key(grid, message):
    assert own_refusal(["grid"], grid) == f"s.yaml: {message}"


def test_the_lams_of_the_transitions():
    assert own(["transitions", "lam"], [2, "inf", 0]) == [2.0, math.inf, 0.0]
    assert own(["transitions", "lam"], None) is None
    for v in ([], 1, "inf"):
        assert own_refusal(["transitions", "lam"], v) == (
            "s.yaml: transitions.lam: must be a non-empty list of lam values (numbers >= 0 or "
            f"inf) (got {v!r})")
    assert own_refusal(["transitions", "lam"], [1, -1]) == \
        "s.yaml: transitions.lam[1]: must be >= 0 or inf (got -1)"


OVERRIDABLE = ("description, model, geometry, accuracy, layers, lattice, fluctuations, sampling, "
               "numerics, cases, grid, renders, animation, transitions")


def test_presets_name_partial_scenarios():
    body = {"fast": {"sampling": {"bands": 7}}, "deep": {"cases": [], "model": "narrow"}}
    assert own(["presets"], body) == body
    assert own(["presets"], {}) == {}
    assert load("presets: {fast: {sampling: {bands: 7}}}\npreset: fast\n").sampling.bands == 7


@pytest.mark.parametrize("presets, message", [
    ([1], "presets: must map preset names to partial scenarios (got [1])"),
    ({"fast": [1]}, "presets.fast: must be a mapping of scenario keys (got [1])"),
    ({"fast": {"colour": 1}}, f"presets.fast.colour: unknown or not overridable key; allowed: "
                              f"{OVERRIDABLE}"),
    ({"fast": {"name": "x"}}, f"presets.fast.name: unknown or not overridable key; allowed: "
                              f"{OVERRIDABLE}"),
    ({"fast": {"preset": "x"}}, f"presets.fast.preset: unknown or not overridable key; allowed: "
                                f"{OVERRIDABLE}"),
    ({"ok": {}, "fast": {"presets": {}}}, f"presets.fast.presets: unknown or not overridable key; "
                                          f"allowed: {OVERRIDABLE}"),
])
def test_a_bad_preset_is_refused_naming_its_key(presets, message):
    assert own_refusal(["presets"], presets) == f"s.yaml: {message}"


def test_layers_are_checked_at_their_keys_and_kept_as_given():
    layers = [{"thickness": 0.2, "density": 2, "strength": 1}, {"density": 1, "strength": 1}]
    got = own(["layers"], layers)
    assert got == layers and got[0] is not layers[0]
    assert own_refusal(["layers"], [{"density": 1, "strength": 1, "colour": 1}]) == \
        "s.yaml: layers[0].colour: unknown key; allowed: thickness, density, strength"
