"""Property-based tests (hypothesis): every input either works or is refused in one line.

* scenario schema: generated scenario files (a good or a bad value for every key, the branches
  weighted explicitly) either validate, schema and preflight checks included, or are refused
  with one ScenarioError line naming the file and the key drawn bad; at least a fifth of the
  draws are valid, and every key, figure, the memory and the arch check are reached; through
  the CLI, exit 0 or exit 2 with the same line on stderr;
* narrow solver: over its whole accepted domain, H/R in (0, 10] and lam in [0, inf] with
  extreme magnitudes, the band is finite; any command-line text gives finite JSON or exit 2.

Bounded for CI (derandomized, a few dozen examples each); TAICHI_SHEAR_FUZZ_EXAMPLES=500
HYPOTHESIS_SEED=... (any) widens a local search.
"""
import contextlib
import io
import json
import math
import os
import random
import re
import subprocess
import sys

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_shear.cli import main
from taichi_shear.results import FIGURES

SCALE = int(os.environ.get("TAICHI_SHEAR_FUZZ_EXAMPLES", "0"))
WIDE = SCALE > 0


def bounded(n):
    return settings(max_examples=SCALE or n, deadline=None, derandomize=not WIDE, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def run_cli(argv):
    """main(argv) in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def assert_one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def finite_json(text):
    def refuse(c):
        raise AssertionError(f"non-finite number {c} in JSON")
    return json.loads(text, parse_constant=refuse)


# --- scenario schema -------------------------------------------------------------------------
# A draw is a seed; the scenario is built from it with explicit weights (hypothesis's own
# choices favour its simplest values, which would leave most figures and keys unreached):
# half the draws have no bad key, two in five one bad key (a top-level key, then one of its
# keys), one in ten each key bad one time in BAD_IN. Each key gets a value of its own kind
# (good) or a value its check must refuse (bad); the draw records the keys made bad. A draw
# with no bad key is valid or refused by a check across keys or before the compute; one with
# bad keys is refused at one of them.
BAD_IN = 12


def _h(rng):
    return rng.choice([round(rng.uniform(0.3, 3.0), 3), 0.48, 0.55, 0.77, 0.88, 1.10, 10.0])


def _g(rng):
    return rng.choice([round(rng.uniform(0, 100), 3), 0.0, 0.01, 1.0, 100.0])


def _p(rng):              # g = P = 0 is refused: P > 0
    return rng.choice([round(rng.uniform(0.01, 100), 3), 0.01, 1.0, 100.0])


def _lam(rng):
    return rng.choice([round(rng.uniform(0, 1e6), 1), "inf", 0.25, 0.5, 1.0, math.inf])


def _case(rng):
    if rng.random() < 0.5:
        return {"H_over_R": _h(rng), "g": _g(rng), "P": _p(rng)}
    return {"H_over_R": _h(rng), "lam": _lam(rng)}


def _cases(rng, lo=1, hi=3):
    return [_case(rng) for _ in range(rng.randint(lo, hi))]


def _grid(rng):
    n = lambda: rng.randint(1, 2)   # noqa: E731
    if rng.random() < 0.5:
        return {"H_over_R": [_h(rng) for _ in range(n())], "g": [_g(rng) for _ in range(n())],
                "P": [_p(rng) for _ in range(n())]}
    return {"H_over_R": [_h(rng) for _ in range(n())], "lam": [_lam(rng) for _ in range(n())]}


def _renders(rng):
    if rng.random() < 0.25:
        return rng.choice([[], ["cases"]])
    return rng.sample(FIGURES, rng.randint(1, 3))


BAD_CASES = [{"H_over_R": 0, "lam": 1}, {"H_over_R": 10.5, "lam": 1}, {"g": 1, "P": 1},
             {"H_over_R": 0.5, "g": 1}, {"H_over_R": 0.5, "g": 1, "P": 1, "lam": 1},
             {"H_over_R": 0.5, "lam": 1, "mu": 0.6}, {"H_over_R": 0.5, "g": 0, "P": 0},
             {"H_over_R": "x", "lam": 1}, {"H_over_R": 0.5, "lam": -1}, "case"]
pick = lambda *values: lambda rng: rng.choice(values)     # noqa: E731

# key path -> (a good value from a random.Random, values the key's own check refuses)
KEYS = {
    "name": (pick("fz", "a-b.c", "run_1"), [".hidden", "x y", "", 3, None]),
    "description": (pick("", "a run", "fz: ü"), [5, [1], {"a": 1}]),
    "model": (pick("narrow", "deterministic", "fluctuating", "fluctuating"), ["fluid", 1, None]),
    "geometry": (pick(*["disk"] * 4, "linear"), ["sphere", 0]),
    "accuracy": (pick("draft", "standard", "paper"), ["exact", 2, None]),
    "layers": (pick(None, [{"thickness": 0.05, "strength": 2.0}, {}],
                    [{"thickness": 0.1, "density": 2.0}, {"strength": 0.5}]),
               ["stack", [{"thickness": -1}, {}], [{"thickness": 0.1, "hue": 1}, {}]]),
    "lattice.R_over_d": (pick(4, 16, 20, 40), [3, 2001, 16.5, "16", True]),
    "lattice.stencil": (pick(None, 4, 8, 16, 32, 48), [12, 0, "32", True]),
    "lattice.move_cost": (pick("grains", "endpoints"), ["all", 1]),
    "lattice.margin": (lambda rng: rng.randint(0, 50), [-1, 10001, 1.5]),
    "fluctuations.distribution": (pick("uniform", "normal", "constant", "lognormal", "gamma",
                                       "weibull"), ["x", 1, None]),
    "fluctuations.width": (lambda rng: round(rng.uniform(0.05, 0.95), 3),
                           ["w", float("nan"), -0.5, 3.0]),
    "fluctuations.radius": (lambda rng: round(rng.uniform(0, 10), 3), [-1, 10.5, "r"]),
    "sampling.replicas": (pick(None, 2, 3, 8), [0, 100001, 2.5, "8"]),
    "sampling.bands": (pick(None, 1, 10, 500), [0, 10**8 + 1, "b"]),
    "sampling.burn_in": (lambda rng: rng.choice([None, rng.randint(0, 1000)]), [-1, 0.5]),
    "sampling.seed": (lambda rng: rng.randint(0, 2**32 - 1), [-1, 2**32, 1.5]),
    "sampling.peak": (pick("smoothed", "raw"), ["max", None]),
    "sampling.target_stderr": (pick(None, {"R_H": 0.01}, {"W_H": 0.02, "fraction_open": 0.05}),
                               [{"R_H": 0}, {"mass": 1}, "x"]),
    "numerics.precision": (pick(None, "f64", "f32"), ["f16", 64]),
    "numerics.arch": (pick("cpu", "cpu", "cpu", "auto", "auto", "cuda"), ["tpu", None]),
    "numerics.threads": (pick(None, 1, 2, 4), [0, 1025, "2"]),
    "cases": (_cases, "cases"),           # bad: good cases and one of BAD_CASES, or not a list
    "grid": (_grid, ["x", {"H_over_R": []}, {"H_over_R": [0.5]}, {"mu": [1]},
                     {"H_over_R": [0.5], "lam": [None]}]),
    "renders": (_renders, [["fig9"], "cases", [1], ["cases", None]]),
    "animation": (lambda rng: {"bands": rng.randint(1, 80)} if rng.random() < 0.7 else {},
                  [{"case": -1}, {"bands": 0}, {"frames": 3}, "x"]),
    "transitions": (pick(None, {}, {"plateau": 0.9, "min_open_bands": 5},
                         {"lam": [1.0, "inf"], "floor": 0.01}),
                    [{"plateau": 0.4}, {"floor": 0.6}, {"lam": []}, "x"]),
    "colour": (None, ["red"]),            # not a key of the schema: only ever drawn bad
}
TOP_KEYS = tuple(dict.fromkeys(k.partition(".")[0] for k in KEYS))
SECTIONS = ("lattice", "fluctuations", "sampling", "numerics")
# outcome keys a scenario without bad keys may be refused at: the checks across keys
# (scenario.py) and before the compute (preflight.py); "" is a case Case itself refuses
CROSS_KEYS = ("cases", "grid", "renders", "animation.case", "layers", "transitions",
              "sampling.replicas", "numerics.arch", "")


def _bad(rng, key):
    if key == "cases":
        if rng.random() < 0.8:
            return _cases(rng, 0, 2) + [rng.choice(BAD_CASES)]
        return rng.choice(["x", {"H_over_R": 0.5}])
    return rng.choice(KEYS[key][1])


def build_scenario(seed):
    """(raw scenario mapping, the key paths drawn bad) for one seed."""
    rng = random.Random(seed)
    kind = rng.randrange(10)
    one_bad = None
    if 5 <= kind <= 8:
        top = rng.choice(TOP_KEYS)
        one_bad = rng.choice([k for k in KEYS if k.partition(".")[0] == top])
    raw, bad = {}, []
    for key, (good, _) in KEYS.items():
        is_bad = key == one_bad or (kind == 9 and key != "colour" and rng.randrange(BAD_IN) == 0)
        # name is required; the others are present in about 3 draws of 5
        if not is_bad and (key == "colour" or (key != "name" and rng.random() >= 0.6)):
            continue
        value = _bad(rng, key) if is_bad else good(rng)
        section, _, sub = key.partition(".")
        if sub:
            raw.setdefault(section, {})[sub] = value
        else:
            raw[key] = value
        if is_bad:
            bad.append(key)
    if "cases" not in raw and "grid" not in raw:
        raw["cases"] = _cases(rng, 1, 2)
    # what the checks across keys ask of good values: an animation section for the animation,
    # and the linear cell draws only its own figures and has no transition
    if "renders" not in bad:
        renders = raw.get("renders", [])
        if "animation" in renders and "animation" not in bad:
            raw["animation"] = {"case": 0, "bands": 10}
        if raw.get("geometry") == "linear":
            raw["renders"] = rng.choice([[], ["cases"], ["linear_law"], ["cases", "linear_law"]])
            if "transitions" not in bad:
                raw.pop("transitions", None)
    return raw, bad


scenario_st = st.integers(0, 2**32 - 1).map(build_scenario)


def refused_key(msg, path):
    """The key path a refusal names ("lattice.stencil", "cases[1].g"), "" when none."""
    rest = msg[len(str(path)):]
    m = re.match(r"(?::\d+)?: ([A-Za-z_][\w.\[\]]*): ", rest)
    return m.group(1) if m else ""


def names_key(named, key):
    return named == key or named.startswith(key + ".") or named.startswith(key + "[")


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _validate_in_process(path):
    """(scenario or None, refusal line or None, whether the schema passed)."""
    from taichi_shear.runs.preflight import check_scenario
    from taichi_shear.runs.scenario import ScenarioError, load_scenario

    schema_ok = False
    try:
        sc = load_scenario(path)
        schema_ok = True
        check_scenario(sc)
    except ScenarioError as err:
        msg = str(err)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        return None, msg, schema_ok
    return sc, None, schema_ok


def check_memory_rule(sc):
    """Every valid lattice scenario: fits at twice its largest case's estimate, is refused one
    byte below, naming that case."""
    from taichi_shear.runs.preflight import MEMORY_FACTOR, check_scenario
    from taichi_shear.runs.scenario import ScenarioError, case_path
    from taichi_shear.runs.yamlcheck import dotted

    found = check_scenario(sc)
    largest = found["largest_case"]
    if largest is None:
        assert sc.model == "narrow"
        return
    need = MEMORY_FACTOR * largest["bytes"]
    assert check_scenario(sc, available=need)["largest_case"] == largest
    with pytest.raises(ScenarioError) as err:
        check_scenario(sc, available=need - 1)
    # the first case that does not fit is the (first) largest one
    assert refused_key(str(err.value), sc.source) == dotted(case_path(sc, largest["case"]))
    assert "needs about" in str(err.value), str(err.value)


def test_generated_scenarios_validate_or_are_refused_at_the_key_drawn_bad(fuzz_dir):
    """Valid draws pass (exit 0), bad keys are refused at the key, and every section, figure,
    the memory and the arch check are reached; at least a fifth of the draws are valid."""
    from taichi_shear.model.engine.runtime import cuda_available

    seen = {"valid": 0, "draws": 0, "refused_at": set(), "valid_with": set(), "figures": set(),
            "checks": set()}

    @bounded(200)
    @given(drawn=scenario_st)
    def one(drawn):
        raw, bad = drawn
        path = fuzz_dir / "s.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        sc, msg, schema_ok = _validate_in_process(path)
        seen["draws"] += 1
        if bad:
            assert sc is None, (bad, raw)
            named = refused_key(msg, path)
            assert any(names_key(named, k) for k in bad) or (
                # a bad case Case itself refuses (its message names no key)
                named == "" and "cases" in bad), (bad, msg)
            if len(bad) == 1:
                assert names_key(named, bad[0]) or (named == "" and bad == ["cases"]), (bad, msg)
            seen["refused_at"].update(k for k in bad if names_key(named, k))
        elif sc is None:
            named = refused_key(msg, path)
            assert any(names_key(named, k) for k in CROSS_KEYS), msg
            if named.startswith("renders["):
                seen["checks"].add("figure")
            if named == "numerics.arch":
                seen["checks"].add("arch")
                assert "cuda requested" in msg
        else:
            seen["valid"] += 1
            seen["valid_with"].update(k for k in raw)
            seen["valid_with"].update(f"{s}.{k}" for s in SECTIONS for k in raw.get(s, {}))
            assert sc.cases() and all(c.replicas >= 1 and 0 < c.H_over_R <= 10 for c in sc.cases())
            check_memory_rule(sc)
            if sc.model != "narrow":
                seen["checks"].add("memory")
        if schema_ok:
            # every figure asked for was checked on the cases' stand-ins
            seen["figures"].update(raw.get("renders") or [])
            if raw.get("numerics", {}).get("arch") == "cuda" and raw.get("model") != "narrow" \
                    and not cuda_available():
                assert sc is None and refused_key(msg, path).startswith(("renders", "numerics.arch"))
        code, out, err = run_cli(["validate", str(path)])
        assert code == (0 if sc is not None else 2)
        if code == 0:
            assert out.startswith(f"{path}: ok")
        else:
            assert assert_one_line(err) == msg
    one()
    assert seen["valid"] >= seen["draws"] / 5, seen
    if not WIDE:           # the bounded run reaches every key valid, every section refused
        assert set(KEYS) - {"colour"} <= seen["valid_with"], set(KEYS) - seen["valid_with"]
        refused_top = {k.partition(".")[0] for k in seen["refused_at"]}
        assert set(TOP_KEYS) <= refused_top, (set(TOP_KEYS) - refused_top, seen)
        assert set(FIGURES) <= seen["figures"], set(FIGURES) - seen["figures"]
        assert {"figure", "arch", "memory"} <= seen["checks"], seen["checks"]


def test_generated_scenarios_through_the_command_line(fuzz_dir):
    """Generated scenarios through a real `taichi-shear validate` process: a valid one and
    refused ones."""
    examples = []

    @bounded(12)
    @given(drawn=scenario_st)
    def collect(drawn):
        examples.append(drawn[0])
    collect()
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    expected = []
    for i, raw in enumerate(examples):
        path = fuzz_dir / f"cli{i}.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        sc, msg, _ = _validate_in_process(path)
        expected.append((path, msg))
    valid = [e for e in expected if e[1] is None][:1]
    refused = [e for e in expected if e[1] is not None][:2]
    assert valid and refused
    for path, msg in valid + refused:
        proc = subprocess.run([sys.executable, "-m", "taichi_shear", "validate", str(path)],
                              capture_output=True, text=True, env=env, timeout=120)
        assert proc.returncode == (0 if msg is None else 2), proc.stderr
        if msg is not None:
            assert assert_one_line(proc.stderr) == msg


# --- the narrow solver's whole domain --------------------------------------------------------
def log_uniform(lo_exp, hi_exp):
    """10**e for e uniform in [lo_exp, hi_exp] (hi_exp <= 308: no overflow)."""
    return st.floats(lo_exp, hi_exp).map(lambda e: 10.0 ** e)


H_DOMAIN = st.one_of(st.floats(0, 10, exclude_min=True), log_uniform(-320, 1).filter(lambda h: 0 < h <= 10),
                     st.sampled_from([5e-324, 1e-300, 1e-9, 9.99e-6, 1e-5, 1.01e-5, 10.0]))
LAM_DOMAIN = st.one_of(st.just(0.0), st.just(math.inf), st.floats(0, allow_infinity=True),
                       log_uniform(-310, 308), st.sampled_from([5e-324, 1e-300, 1e300, 1.7e308]))


@bounded(40)
@given(H=H_DOMAIN, lam=LAM_DOMAIN)
def test_narrow_band_is_finite_on_its_whole_domain(H, lam):
    import numpy as np

    from taichi_shear import narrow_band

    band = narrow_band(H, lam)
    assert band.kind in ("open", "closed", "bottom")
    assert math.isfinite(band.dissipation) and band.dissipation >= 0
    assert np.isfinite(band.profile).all() and tuple(band.profile[0]) == (1.0, 0.0)
    if band.kind == "open":
        assert 0.0 <= band.R_H_over_R <= 1.0
    if band.kind == "closed":
        assert 0.0 < band.h_axis_over_R < H
    finite_json(json.dumps(band.to_json()))


number_text = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                        st.tuples(st.floats(1, 9.99), st.integers(-330, 330)).map(
                            lambda t: f"{t[0]:.3g}e{t[1]}"), st.text(max_size=8),
                        st.sampled_from(["inf", "-inf", "nan", "1e300", "1e-9", "0", "-0", "10",
                                         "10.000001", "1_0", "0x1", " 2 ", ""]))


@bounded(30)
@given(h=number_text, lam=number_text)
def test_narrow_command_gives_finite_json_or_one_line_exit_2(h, lam):
    code, out, err = run_cli(["narrow", "--H-over-R", h, "--lam", lam, "--json"])
    assert code in (0, 2), (code, err)
    if code == 0:
        band = finite_json(out)
        assert band["kind"] in ("open", "closed", "bottom")
    else:
        assert out == ""
        assert_one_line(err)
