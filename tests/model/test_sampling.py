"""Sampling to a target error (sampling.target_stderr): stop when met, respect the cap."""
import json

import numpy as np
import pytest

from taichi_shear import Case, simulate
from taichi_shear.cli import main
from taichi_shear.model.simulate import CHUNK

pytestmark = pytest.mark.usefixtures("taichi_cpu")

BASE = dict(H_over_R=0.4, lam=1.0, R_over_d=24, replicas=8, burn_in=CHUNK)


def test_target_met_stops_early_and_the_stderr_is_at_or_below_it():
    free = simulate(Case(bands=40 * CHUNK, **BASE))
    target = 2.0 * free.R_H.stderr          # reachable with far fewer bands than the cap
    r = simulate(Case(bands=40 * CHUNK, target_stderr={"R_H": target}, **BASE))
    assert r.target_met() is True
    assert r.R_H.stderr <= target
    assert r.n_bands < 40 * CHUNK and r.n_bands % CHUNK == 0
    # the same seed, stopped early, is the uninterrupted run's first bands
    np.testing.assert_array_equal(r.records_end, free.records_end[:, :r.n_bands])
    s = r.summary()
    assert s["bands_used"] == r.n_bands and s["bands"] == 40 * CHUNK and s["target_met"] is True


def test_unreachable_target_runs_to_the_cap_and_says_so():
    r = simulate(Case(bands=4 * CHUNK, target_stderr={"R_H": 1e-9, "W_H": 1e-9}, **BASE))
    assert r.n_bands == 4 * CHUNK
    assert r.target_met() is False and r.summary()["target_met"] is False


def test_target_met_after_one_chunk_stops_there():
    r = simulate(Case(bands=100 * CHUNK, target_stderr={"R_H": 0.5, "fraction_open": 0.5},
                      **BASE))
    assert r.n_bands == CHUNK and r.target_met() is True


def test_an_observable_the_case_lacks_does_not_hold_it_back():
    """A deep layer has no R_H (closed zone): only Omega_H0 decides."""
    deep = dict(BASE, H_over_R=1.3)
    r = simulate(Case(bands=50 * CHUNK, target_stderr={"R_H": 1e-9, "Omega_H0": 0.05}, **deep))
    assert r.R_H is None and r.n_bands == CHUNK and r.target_met() is True


def test_no_target_runs_every_band():
    r = simulate(Case(bands=3 * CHUNK, **BASE))
    assert r.n_bands == 3 * CHUNK and r.target_met() is None
    assert r.summary()["target_met"] is None and r.summary()["nodes_settled"] > 0


@pytest.mark.parametrize("bad, key", [({"R_X": 0.1}, "target_stderr"),
                                      ({"R_H": 0.0}, "target_stderr.R_H"),
                                      ({"W_H": float("nan")}, "target_stderr.W_H")])
def test_bad_targets_are_refused_naming_the_key(bad, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        Case(bands=10, target_stderr=bad, **BASE)


def test_scenario_key_reaches_summary(tmp_path, capsys):
    scen = tmp_path / "t.yaml"
    scen.write_text("name: t\nlattice: {R_over_d: 24}\n"
                    "sampling: {replicas: 8, bands: 2000, burn_in: 50,"
                    " target_stderr: {fraction_open: 0.5}}\n"
                    "cases: [{H_over_R: 0.4, lam: 1}]\nrenders: []\n")
    assert main(["run", str(scen), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    entry = json.loads((tmp_path / "run" / "summary.json").read_text())["cases"][0]
    assert entry["bands"] == 2000 and entry["bands_used"] == 50 and entry["target_met"] is True
    scen.write_text(scen.read_text().replace("fraction_open", "R_X"))
    assert main(["validate", str(scen)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "sampling.target_stderr.R_X" in err and "R_H" in err
