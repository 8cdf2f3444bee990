"""Property-based tests (hypothesis): every input either works or is refused in one line.

* scenario schema: generated scenario files (valid and broken values for every key) either
  validate, schema and preflight checks included, or are refused with one ScenarioError line
  naming the file; through the CLI, exit 0 or exit 2 with one line on stderr;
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
import subprocess
import sys

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_shear.cli import main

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
junk = st.one_of(st.none(), st.booleans(), st.text(max_size=6),
                 st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
                 st.lists(st.integers(-3, 3), max_size=2), st.dictionaries(st.text(max_size=3),
                                                                           st.integers(), max_size=2))


def maybe(good):
    """Mostly a valid value, sometimes junk."""
    return st.one_of(good, good, good, junk)


H = st.one_of(st.floats(0.05, 3.0), st.sampled_from([0.48, 0.55, 0.77, 0.88, 1.10, 10.0]))
G = st.one_of(st.floats(0, 100), st.sampled_from([0.0, 0.01, 1.0, 100.0]))
LAM = st.one_of(st.floats(0, 1e6), st.just("inf"), st.sampled_from([0.25, 0.5, 1.0]))

case_st = st.one_of(
    st.fixed_dictionaries({"H_over_R": maybe(H), "g": maybe(G), "P": maybe(G)}),
    st.fixed_dictionaries({"H_over_R": maybe(H), "lam": maybe(LAM)}),
    st.dictionaries(st.sampled_from(["H_over_R", "g", "P", "lam", "mu"]), maybe(H), max_size=4),
)
grid_st = st.one_of(
    st.fixed_dictionaries({"H_over_R": st.lists(maybe(H), min_size=1, max_size=3),
                           "g": st.lists(maybe(G), min_size=1, max_size=3),
                           "P": st.lists(maybe(G), min_size=1, max_size=2)}),
    st.fixed_dictionaries({"H_over_R": st.lists(maybe(H), min_size=1, max_size=3),
                           "lam": st.lists(maybe(LAM), min_size=1, max_size=3)}),
    junk,
)
sections = {
    "lattice": st.fixed_dictionaries({}, optional={
        "R_over_d": maybe(st.sampled_from([4, 16, 20, 40, 2000, 3000])),
        "stencil": maybe(st.sampled_from([4, 8, 16, 32, 48, 12])),
        "margin": maybe(st.integers(-2, 50))}),
    "fluctuations": st.fixed_dictionaries({}, optional={
        "distribution": maybe(st.sampled_from(["uniform", "normal", "constant", "table", "x"])),
        "width": maybe(st.floats(0, 1.5)), "radius": maybe(st.floats(-1, 12))}),
    "sampling": st.fixed_dictionaries({}, optional={
        "replicas": maybe(st.sampled_from([1, 2, 8, 64, 100000])),
        "bands": maybe(st.sampled_from([1, 10, 500, 10**8])),
        "burn_in": maybe(st.integers(-1, 1000)), "seed": maybe(st.integers(-1, 2**33))}),
    "numerics": st.fixed_dictionaries({}, optional={
        "precision": maybe(st.sampled_from(["f64", "f32", "f16"])),
        "arch": maybe(st.sampled_from(["cpu", "auto", "cuda", "tpu"])),
        "threads": maybe(st.one_of(st.none(), st.integers(0, 4)))}),
}
scenario_st = st.fixed_dictionaries(
    {"name": maybe(st.sampled_from(["fz", "a-b.c", "x y"]))},
    optional={
        "model": maybe(st.sampled_from(["narrow", "deterministic", "fluctuating"])),
        **{k: maybe(v) for k, v in sections.items()},
        "cases": maybe(st.lists(case_st, max_size=3)),
        "grid": grid_st,
        "renders": maybe(st.lists(st.sampled_from(["cases", "fig2", "fig3", "fig4", "fig5b",
                                                   "animation", "fig9"]), max_size=3, unique=True)),
        "animation": maybe(st.fixed_dictionaries({"case": st.integers(-1, 4),
                                                  "bands": st.integers(0, 80)})),
        "colour": st.just("red"),
    })


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _validate_in_process(path):
    from taichi_shear.runs.preflight import check_scenario
    from taichi_shear.runs.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(path)
        check_scenario(sc)
    except ScenarioError as err:
        msg = str(err)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        return None
    return sc


@bounded(60)
@given(raw=scenario_st)
def test_generated_scenarios_validate_or_are_refused_in_one_line(raw, fuzz_dir):
    path = fuzz_dir / "s.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    sc = _validate_in_process(path)
    if sc is not None:
        cases = sc.cases()
        assert cases and all(c.replicas >= 1 and 0 < c.H_over_R <= 10 for c in cases)
    code, out, err = run_cli(["validate", str(path)])
    assert code == (0 if sc is not None else 2)
    if code == 0:
        assert out.startswith(f"{path}: ok")
    else:
        assert assert_one_line(err).startswith(str(path))


def test_generated_scenarios_through_the_command_line(fuzz_dir):
    """A few generated scenarios through a real `taichi-shear validate` process."""
    examples = []

    @bounded(4)
    @given(raw=scenario_st)
    def collect(raw):
        examples.append(raw)
    collect()
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    for i, raw in enumerate(examples[:4]):
        path = fuzz_dir / f"cli{i}.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        expect = 0 if _validate_in_process(path) is not None else 2
        proc = subprocess.run([sys.executable, "-m", "taichi_shear", "validate", str(path)],
                              capture_output=True, text=True, env=env, timeout=120)
        assert proc.returncode == expect, proc.stderr
        if expect == 2:
            assert assert_one_line(proc.stderr).startswith(str(path))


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
