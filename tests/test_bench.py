"""The benchmark command runs and reports what it promises (speed itself is never asserted)."""
import json

import pytest

from taichi_shear.cli import main

pytestmark = pytest.mark.usefixtures("taichi_cpu")


def test_bench_engine_json_has_the_contract_keys(capsys):
    assert main(["bench", "engine", "--json", "--seconds", "0.2", "--replicas", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"bands_per_s", "scipy_bands_per_s", "ratio"} <= set(out)
    assert out["bands_per_s"] > 0 and out["scipy_bands_per_s"] > 0
    assert out["ratio"] == pytest.approx(out["bands_per_s"] / out["scipy_bands_per_s"])
    assert out["lattice"]["R_over_d"] == 100 and out["lattice"]["stencil"] == 32
    assert out["lattice"]["move_cost"] == "grains"
    assert [o["move_cost"] for o in out["others"]] == ["grains", "endpoints"]
    for o in out["others"]:
        assert o["ratio"] == pytest.approx(o["bands_per_s"] / o["scipy_bands_per_s"])


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "engine", "--seconds", "-1"]) == 2
    assert main(["bench", "gpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--seconds" in err[0] and "engine" in err[1]
