"""runs/yamlcheck.py function by function: the limits of bounded_compose, duplicate keys,
the lines of keys, and the checks of each kind with their refusals matched in full.

These are the fast focused tests of the module (tools/mutate.py): no run, no Taichi.
"""
import math
from pathlib import Path

import pytest
import yaml

from taichi_shear.runs.yamlcheck import (MAX_BYTES, CheckError, Ctx,
                                         DuplicateKey, YamlTooBig,
                                         bounded_compose, check, check_num, construct,
                                         deep_merge, dotted, key_lines, num, range_text,
                                         yaml_load)


def refusal(call, *args, error=CheckError):
    with pytest.raises(error) as err:
        call(*args)
    return str(err.value)


# --- the limits ------------------------------------------------------------------------------
def test_a_text_of_the_size_limit_is_read_one_more_character_is_refused():
    at_limit = "a: 1\n#" + "x" * (MAX_BYTES - 7) + "\n"
    assert len(at_limit) == MAX_BYTES
    assert construct(bounded_compose(at_limit)) == {"a": 1}
    assert refusal(bounded_compose, at_limit + " ", error=YamlTooBig) == \
        "1048577 characters of YAML (the limit is 1048576)"


def nested(depth):
    """The value of `depth` nested flow lists, [[...[]...]]."""
    value = []
    for _ in range(depth - 1):
        value = [value]
    return value


def flow(depth):
    return "a: " + "[" * depth + "]" * depth + "\n"


def block(depth):
    """`depth` nested block mappings (no brackets)."""
    return "".join(f"{'  ' * i}k:\n" for i in range(depth - 1)) + f"{'  ' * (depth - 1)}k: 1\n"


def test_nesting_to_the_depth_limit_is_read_one_level_more_is_refused():
    deep = "nested more than 64 levels deep (the limit is 64)"
    # flow brackets are counted before the parser sees them; the top mapping is one level
    assert construct(bounded_compose(flow(63)))["a"] == nested(63)
    assert refusal(bounded_compose, flow(64), error=YamlTooBig) == deep
    assert refusal(bounded_compose, "[" * 65 + "]" * 65, error=YamlTooBig) == deep
    assert construct(bounded_compose("[" * 64 + "]" * 64)) == nested(64)
    # block mappings are counted on the parser's events
    doc = construct(bounded_compose(block(64)))
    for _ in range(63):
        doc = doc["k"]
    assert doc == {"k": 1}
    assert refusal(bounded_compose, block(65), error=YamlTooBig) == deep


@pytest.mark.parametrize("text", ["[" * 65 + "]" * 65, "a: " + "[[], " * 64 + "]" * 64,
                                  "a: " + "{b: " * 65 + "1" + "}" * 65])
def test_deep_brackets_are_refused_before_the_parser_reads_them(monkeypatch, text):
    """The parser's scanner looks 1024 characters ahead at every open bracket: a deep run of
    brackets is counted (outside quotes and comments) before it is parsed."""
    def parse(*args, **kwargs):
        raise AssertionError("parsed")

    monkeypatch.setattr(yaml, "parse", parse)
    assert refusal(bounded_compose, text, error=YamlTooBig) == \
        "nested more than 64 levels deep (the limit is 64)"


def test_a_closed_level_is_one_level_less():
    """After a closed mapping, the depth is one less: a list whose second item nests 64 block
    mappings is 65 levels deep, and one of 63 is 64."""
    def item(depth):
        return "- " + "".join(f"{'  ' * (i + 1)}k:\n" for i in range(depth - 1))[2:] + \
            f"{'  ' * depth}k: 1\n"

    assert len(construct(bounded_compose("- {a: 1}\n" + item(63)))) == 2
    assert refusal(bounded_compose, "- {a: 1}\n" + item(64), error=YamlTooBig) == \
        "nested more than 64 levels deep (the limit is 64)"


def test_depth_counts_open_levels_not_siblings():
    # 100 sibling mappings (block and flow) in one list: two levels deep, not a hundred
    siblings = "".join(f"- k{i}: {i}\n" for i in range(100))
    assert len(construct(bounded_compose(siblings))) == 100
    assert construct(bounded_compose("a: [" + ", ".join(["[]"] * 100) + "]\n")) == {"a": [[]] * 100}


def test_brackets_in_quotes_and_comments_are_not_nesting():
    text = ("a: '" + "[" * 100 + "'\n"
            'b: "' + "{" * 100 + '\\"' + "[" * 100 + '"\n'
            "# " + "[" * 100 + "\n"
            "c: 1\n")
    assert construct(bounded_compose(text)) == {"a": "[" * 100, "b": "{" * 100 + '"' + "[" * 100,
                                                "c": 1}


def sized(n_extra):
    """A list whose expansion is 100 000 + n_extra - 1 nodes: the list, 99 copies of a list
    of 999 items (1 000 nodes each, 98 of them aliases), and 999 + n_extra - 1 more items."""
    inner = "&a [" + ", ".join(["0"] * 999) + "]"
    return "[" + ", ".join([inner] + ["*a"] * 98 + ["1"] * (999 + n_extra - 1)) + "]"


def test_the_expanded_size_limit_counts_every_alias_where_it_is_used():
    doc = construct(bounded_compose(sized(1)))                  # exactly MAX_NODES
    assert len(doc) == 99 + 999 and doc[98] == [0] * 999
    assert refusal(bounded_compose, sized(2), error=YamlTooBig) == (
        "more than 100000 values once its aliases are expanded (the limit is 100000; write the "
        "values out, or use fewer aliases)")


def test_an_alias_bomb_is_refused_and_small_aliases_are_read():
    bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 10)}]\n" for i in range(8))
    assert refusal(bounded_compose, bomb, error=YamlTooBig).startswith(
        "more than 100000 values once its aliases are expanded")
    assert construct(bounded_compose("a: &a [1, 2]\nb: [*a, *a]\nc: *a\n")) == {
        "a": [1, 2], "b": [[1, 2], [1, 2]], "c": [1, 2]}


@pytest.mark.parametrize("text", ["&a [*a]\n", "&a [[1, *a]]\n", "a: &a {b: [1, {c: *a}]}\n"])
def test_an_alias_inside_itself_is_refused(text):
    assert refusal(bounded_compose, text, error=YamlTooBig) == \
        "an alias of a node inside itself (a recursive structure)"


def test_empty_and_broken_yaml():
    assert bounded_compose("") is None and bounded_compose("# only a comment\n") is None
    assert construct(None) is None and yaml_load("") is None
    with pytest.raises(yaml.YAMLError):
        bounded_compose("a: [1, 2\n")


# --- construct, yaml_load and duplicate keys ----------------------------------------------------
def test_construct_builds_the_tree_without_parsing_again():
    node = bounded_compose("a: {b: [1, 2.5, x]}\nc: null\n")
    assert construct(node) == {"a": {"b": [1, 2.5, "x"]}, "c": None}
    assert yaml_load("not: parsed", node=node) == {"a": {"b": [1, 2.5, "x"]}, "c": None}
    assert construct(bounded_compose("a: 1\na: 2\n")) == {"a": 2}          # plain YAML: last


@pytest.mark.parametrize("text, key, line, first", [
    ("a: 1\nb: 2\na: 3\n", "a", 3, 1),
    ("s:\n  x: 1\n  y: 2\n  x: 3\n", "x", 4, 2),
    ("c: [{g: 1, P: 1, g: 2}]\n", "g", 1, 1),
    ("1: a\n2: b\n1: c\n", 1, 3, 1),
])
def test_a_key_given_twice_is_refused_with_both_lines(text, key, line, first):
    with pytest.raises(DuplicateKey) as err:
        yaml_load(text)
    assert str(err.value) == f"duplicate key {key!r} (first given at line {first})"
    assert (err.value.key, err.value.line, err.value.first_line) == (key, line, first)
    assert isinstance(err.value, yaml.YAMLError)


def test_merge_keys_override_and_unhashable_keys_are_the_loaders_refusal():
    text = "base: &b {x: 1, y: 2}\nd:\n  <<: *b\n  x: 3\ne: {<<: *b, <<: *b}\n"
    assert yaml_load(text) == {"base": {"x": 1, "y": 2}, "d": {"x": 3, "y": 2},
                               "e": {"x": 1, "y": 2}}
    with pytest.raises(yaml.constructor.ConstructorError, match="found unhashable key"):
        yaml_load("? [1, 2]\n: v\n")


def test_yaml_load_checks_the_limits_first():
    assert refusal(yaml_load, "&a [*a]\n", error=YamlTooBig) == \
        "an alias of a node inside itself (a recursive structure)"


# --- key_lines, dotted ------------------------------------------------------------------------
@pytest.mark.parametrize("text, value", [
    ("1e-3", 0.001), ("2.5e6", 2.5e6), ("1.5E3", 1500.0), ("-2e+4", -20000.0), (".5e1", 5.0),
    ("1.0e-3", 0.001), ("1.5", 1.5), ("12", 12), ("1e", "1e"), ("e5", "e5"),
    ("1e-3x", "1e-3x"), ("'1e-3'", "1e-3"), ("2001-12-14", __import__("datetime").date(2001, 12, 14)),
])
def test_numbers_with_an_exponent_are_numbers_as_yaml_1_2_reads_them(text, value):
    """1e-3, 2.5e6, 1.5E3 are numbers (YAML 1.2; PyYAML's YAML 1.1 reads them as strings);
    what YAML 1.1 read before is read the same, and a quoted one stays a string."""
    got = yaml_load(f"k: {text}")["k"]
    assert got == value and type(got) is type(value)


def test_key_lines_are_one_based_for_keys_and_items():
    text = "name: a\nsampling:\n  bands: 5\n  seed: 2\ncases:\n  - {H_over_R: 0.5, g: 1}\n  - x\n"
    assert key_lines(bounded_compose(text)) == {
        ("name",): 1, ("sampling",): 2, ("sampling", "bands"): 3, ("sampling", "seed"): 4,
        ("cases",): 5, ("cases", 0): 6, ("cases", 0, "H_over_R"): 6, ("cases", 0, "g"): 6,
        ("cases", 1): 7}
    assert key_lines(bounded_compose("- 1\n- [a, b]\n"), ("top",)) == {
        ("top", 0): 1, ("top", 1): 2, ("top", 1, 0): 2, ("top", 1, 1): 2}
    assert key_lines(bounded_compose("3\n")) == {}


def test_dotted():
    assert dotted(["cases", 0, "H_over_R"]) == "cases[0].H_over_R"
    assert dotted(["grid", "lam", 1]) == "grid.lam[1]"
    assert dotted([0, "a"]) == "[0].a" and dotted([]) == "" and dotted(["a"]) == "a"


# --- Ctx: where a refusal points -------------------------------------------------------------------
class Other(ValueError):
    pass


def test_a_refusal_names_the_file_and_the_line_of_the_deepest_key_it_has():
    ctx = Ctx("s.yaml", {("sampling",): 2, ("sampling", "bands"): 3})
    assert refusal(ctx.fail, ["sampling", "bands"], "bad") == "s.yaml:3: sampling.bands: bad"
    assert refusal(ctx.fail, ["sampling", "seed"], "bad") == "s.yaml:2: sampling.seed: bad"
    assert refusal(ctx.fail, ("name",), "missing") == "s.yaml: name: missing"
    assert refusal(Ctx("s.yaml", {}, error=Other).fail, ["x", 0], "bad", error=Other) == \
        "s.yaml: x[0]: bad"


def test_a_refusal_of_a_set_value_names_the_set():
    ctx = Ctx("s.yaml", {("sampling", "bands"): 3},
              overrides={("sampling",): "sampling", ("sampling", "bands"): "sampling.bands",
                         ("cases",): "cases"})
    assert refusal(ctx.fail, ["sampling", "bands"], "bad") == "--set sampling.bands: bad"
    assert refusal(ctx.fail, ["sampling", "seed"], "bad") == \
        "--set sampling: sampling.seed: bad"
    assert refusal(ctx.fail, ["cases", 0, "g"], "bad") == "--set cases: cases[0].g: bad"
    assert refusal(ctx.fail, ["lattice"], "bad") == "s.yaml: lattice: bad"
    assert ctx.set_at(["sampling", "bands", "x"]) == ("sampling.bands", 2)
    assert ctx.set_at(["cases"]) == ("cases", 1) and ctx.set_at(["grid", "g"]) is None
    assert Ctx("s.yaml", {}).overrides == {} and Ctx("s.yaml", {}).set_at(["a"]) is None


# --- numbers ----------------------------------------------------------------------------------
def test_num_specs():
    assert num() == {"kind": "num", "lo": None, "hi": None, "lo_open": False, "allow_inf": False}
    assert num(0, 10, lo_open=True, integer=True, allow_inf=True) == {
        "kind": "int", "lo": 0, "hi": 10, "lo_open": True, "allow_inf": True}


def test_range_text():
    assert range_text(num()) == ""
    assert range_text(num(0)) == " >= 0"
    assert range_text(num(0, lo_open=True)) == " > 0"
    assert range_text(num(0, allow_inf=True)) == " >= 0 or inf"
    assert range_text(num(1, 5)) == " in [1, 5]"
    assert range_text(num(0, 1, lo_open=True)) == " in (0, 1]"


CTX = Ctx("s.yaml", {("k",): 4})


@pytest.mark.parametrize("v, spec, out", [
    (3, num(1, 5, integer=True), 3),
    (1, num(1, 5, integer=True), 1),
    (5, num(1, 5, integer=True), 5),
    (2, num(0, 1, lo_open=True) | {"hi": 3}, 2.0),
    (0.5, num(0, 1, lo_open=True), 0.5),
    (1, num(0, 1, lo_open=True), 1.0),
    (-7.5, num(), -7.5),
    ("inf", num(0, allow_inf=True), math.inf),
    (" .INF ", num(0, allow_inf=True), math.inf),
    (math.inf, num(0, allow_inf=True), math.inf),
    (0, num(0, allow_inf=True), 0.0),
    (1e3, num(1, 5000, integer=True), 1000),         # a whole number written as a float
    (4.0, num(1, 5, integer=True), 4),
])
def test_check_num_accepts_and_normalises(v, spec, out):
    got = check_num(CTX, ["k"], v, spec)
    assert got == out and type(got) is type(out)


@pytest.mark.parametrize("v, spec, message", [
    (2.5, num(1, 5, integer=True), "must be an integer in [1, 5] (got 2.5)"),
    (6.0, num(1, 5, integer=True), "must be in [1, 5] (got 6)"),
    (math.inf, num(1, integer=True), "must be an integer >= 1 (got inf)"),
    (True, num(0, 5, integer=True), "must be an integer in [0, 5] (got True)"),
    (False, num(), "must be a number (got False)"),
    ("3", num(0), "must be a number >= 0 (got '3')"),
    (None, num(0, 1), "must be a number in [0, 1] (got None)"),
    ("inf", num(0), "must be a number >= 0 (got 'inf')"),
    ("infinity", num(0, allow_inf=True), "must be a number >= 0 or inf (got 'infinity')"),
    (math.nan, num(0, allow_inf=True), "must be a finite number >= 0 or inf (got nan)"),
    (math.inf, num(0), "must be a finite number >= 0 (got inf)"),
    (-math.inf, num(), "must be a finite number (got -inf)"),
    (0, num(1, 5, integer=True), "must be in [1, 5] (got 0)"),
    (6, num(1, 5, integer=True), "must be in [1, 5] (got 6)"),
    (0, num(0, 1, lo_open=True), "must be in (0, 1] (got 0)"),
    (0.0, num(0, lo_open=True), "must be > 0 (got 0.0)"),
    (-1e-9, num(0), "must be >= 0 (got -1e-09)"),
    (1.0000001, num(0, 1), "must be in [0, 1] (got 1.0000001)"),
])
def test_check_num_refusals(v, spec, message):
    assert refusal(check_num, CTX, ["k"], v, spec) == f"s.yaml:4: k: {message}"


# --- check, kind by kind -------------------------------------------------------------------
def chk(v, spec, base_dir=Path("."), extra=None, path=("k",)):
    return check(CTX, list(path), v, spec, base_dir, extra)


def refused(v, spec, base_dir=Path("."), extra=None, path=("k",)):
    return refusal(chk, v, spec, base_dir, extra, path)


def test_null_is_accepted_only_where_nullable():
    assert chk(None, {"kind": "int", "nullable": True}) is None
    assert chk(None, {"kind": "enum", "values": ("a",), "nullable": True}) is None
    assert refused(None, num(1, 2)) == "s.yaml:4: k: must be a number in [1, 2] (got None)"
    assert chk(4, dict(num(1, 5, integer=True), nullable=True)) == 4


def test_enum():
    spec = {"kind": "enum", "values": (0, 1, "f64")}
    assert chk(1, spec) == 1 and chk("f64", spec) == "f64"
    assert refused("f32", spec) == "s.yaml:4: k: must be one of 0, 1, f64 (got 'f32')"
    assert refused(True, spec) == "s.yaml:4: k: must be one of 0, 1, f64 (got True)"


@pytest.mark.parametrize("v", ["a", "run_1", "A-b.c", "0", "x.."])
def test_name_accepts(v):
    assert chk(v, {"kind": "name"}) == v


@pytest.mark.parametrize("v", [".", "..", ".hidden", "a b", "a/b", "", 3, None, "a\n"])
def test_name_refuses(v):
    assert refused(v, {"kind": "name"}) == (
        "s.yaml:4: k: must be a name of letters, digits, '_', '-', '.', not starting with '.' "
        f"(got {v!r})")


def test_str():
    assert chk("", {"kind": "str"}) == "" and chk("free text", {"kind": "str"}) == "free text"
    assert refused(3, {"kind": "str"}) == "s.yaml:4: k: must be a string (got 3)"


def test_path_is_resolved_from_the_scenarios_folder(tmp_path):
    (tmp_path / "t.txt").write_text("1\n")
    spec = {"kind": "path"}
    assert chk("t.txt", spec, tmp_path) == str(tmp_path / "t.txt")
    assert chk(str(tmp_path / "t.txt"), spec, Path("/nowhere")) == str(tmp_path / "t.txt")
    assert chk(None, spec, tmp_path) is None
    assert refused("u.txt", spec, tmp_path) == f"s.yaml:4: k: file not found: {tmp_path / 'u.txt'}"
    assert refused(".", spec, tmp_path) == f"s.yaml:4: k: file not found: {tmp_path}"
    assert refused(3, spec, tmp_path) == "s.yaml:4: k: must be a file path (got 3)"


def test_enumlist():
    spec = {"kind": "enumlist", "values": ("cases", "fig2")}
    assert chk(["fig2", "cases", "fig2"], spec) == ["fig2", "cases", "fig2"]
    assert refused([], spec) == "s.yaml:4: k: must be a non-empty list of cases, fig2 (got [])"
    assert refused("fig2", spec) == "s.yaml:4: k: must be a non-empty list of cases, fig2 (got 'fig2')"
    assert refused(["cases", "fig9"], spec) == "s.yaml:4: k[1]: must be one of cases, fig2 (got 'fig9')"
    spec["allow_empty"] = True
    assert chk([], spec) == []
    assert refused(None, spec) == "s.yaml:4: k: must be a list of cases, fig2 (got None)"
    value = ["cases"]
    assert chk(value, spec) is not value                          # a copy


SECTION = {"kind": "section", "keys": {
    "n": dict(num(1, 9, integer=True), default=3),
    "x": dict(num(0), default=None, nullable=True),
    "m": {"kind": "enum", "values": ("a", "b"), "default": "a"},
}}


def test_a_section_is_filled_with_its_defaults():
    assert chk({}, SECTION) == {"n": 3, "x": None, "m": "a"}
    assert chk({"x": 2, "m": "b"}, SECTION) == {"n": 3, "x": 2.0, "m": "b"}
    assert chk({"n": 9, "x": None}, SECTION) == {"n": 9, "x": None, "m": "a"}


def test_a_section_refuses_what_it_does_not_hold():
    assert refused([1], SECTION) == "s.yaml:4: k: must be a mapping with keys n, x, m (got [1])"
    assert refused({"n": 3, "colour": 1}, SECTION) == \
        "s.yaml:4: k.colour: unknown key; allowed: n, x, m"
    assert refused({"n": 10}, SECTION) == "s.yaml:4: k.n: must be in [1, 9] (got 10)"
    ctx = Ctx("s.yaml", {("k",): 4, ("k", "m"): 6})
    with pytest.raises(CheckError, match=r"^s\.yaml:6: k\.m: must be one of a, b \(got 'c'\)$"):
        check(ctx, ["k"], {"m": "c"}, SECTION, Path("."))


def test_other_kinds_are_the_extras():
    seen = []

    def pairs(ctx, path, v, spec, base_dir):
        seen.append((ctx, path, v, spec["kind"], base_dir))
        return list(zip(v, v[1:]))

    spec = {"kind": "section", "keys": {"p": {"kind": "pairs", "default": None}}}
    assert chk({"p": [1, 2, 3]}, spec, Path("/b"), {"pairs": pairs}) == {"p": [(1, 2), (2, 3)]}
    assert seen == [(CTX, ["k", "p"], [1, 2, 3], "pairs", Path("/b"))]
    with pytest.raises(AssertionError, match="^pairs$"):
        chk([1], {"kind": "pairs"})


# --- deep_merge ------------------------------------------------------------------------------
def test_deep_merge_merges_mappings_and_replaces_the_rest():
    base = {"a": {"b": 1, "c": {"d": 2}}, "l": [1], "s": 1}
    over = {"a": {"c": {"e": 3}, "b": [9]}, "l": [2], "s": {"t": 1}, "n": {"m": 1}}
    out = deep_merge(base, over)
    assert out == {"a": {"b": [9], "c": {"d": 2, "e": 3}}, "l": [2], "s": {"t": 1}, "n": {"m": 1}}
    assert base == {"a": {"b": 1, "c": {"d": 2}}, "l": [1], "s": 1}       # untouched
    out["l"].append(3)
    out["n"]["m"] = 2
    assert over["l"] == [2] and over["n"] == {"m": 1}                      # copies
    assert deep_merge({"a": 1}, {}) == {"a": 1}
