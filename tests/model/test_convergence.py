"""Convergence of the lattice narrow band (mu = 1) to the continuum narrow band.

Uses benchmarks/convergence.py (one BandEngine step per band; every lattice band here takes
milliseconds to a tenth of a second, so the "full" checks run in CI too).

Which error is monotone in the stencil: the dissipation. The move sets are nested
(4 c 8 c 16 c 32), so on the same lattice every path of a poorer stencil is a path of a richer
one and the minimal lattice cost can only go down; and the cost of any lattice path is, up to
the O(d^2) trapezoid error, the continuum cost of that polyline, which is >= the continuum
minimum E. So E_lat/E - 1 is positive and non-increasing in the stencil (ties where the extra
moves are not used: 4 and 8 give the same straight vertical band in shallow layers). R_H/R has
no such guarantee: it is the end of a minimiser, quantised to 1/(R/d), and does go the wrong
way (H/R = 0.5, lam = inf at R/d = 100: |error| 0.0041 with 8 and 16 neighbours, 0.0059 with 32).
"""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import benchmark_module

pytestmark = pytest.mark.usefixtures("taichi_cpu")

ROOT = Path(__file__).resolve().parents[2]
cv = benchmark_module("convergence")

INF = math.inf
OPEN_CASES = [(0.3, 1.0), (0.5, 1.0), (0.3, INF), (0.4, INF), (0.5, INF), (0.3, 0.0)]
CLOSED_CASE = (1.0, 1.0)


def test_normalisation_exact_on_known_paths():
    """E_lat = cost / (R/d): checked on bands whose continuum integral is known exactly.

    The 4-neighbour band of a shallow layer is the vertical r = R from the split to the top:
    int_0^H p dh = lam H^2/2 + 0.1 H (lam <= 1; trapezoid rule exact for linear p). The
    4-neighbour band of the deep closed case runs along the bottom: p(0) * trapezoid of r^2 on
    [0, 1] = p(0) (1/3 + 1/(6 n^2)), n = R/d.
    """
    for n in (25, 100, 400):
        b = cv.lattice_band(0.3, 1.0, n, 4)
        assert b["kind"] == "open" and b["end"] == [n, b["end"][1]]
        H = b["H_lat"]
        assert b["dissipation"] == pytest.approx(H * H / 2 + 0.1 * H, rel=1e-12)
        b = cv.lattice_band(1.0, 1.0, n, 4)
        assert b["kind"] == "bottom" and b["end"] == [0, 0]
        assert b["dissipation"] == pytest.approx(1.1 * (1 / 3 + 1 / (6 * n * n)), rel=1e-12)


@pytest.mark.parametrize("H, lam", [(0.5, 1.0), (0.5, INF)])
def test_dissipation_error_shrinks_strictly_with_stencil(H, lam):
    """(1) At R/d = 100 the dissipation error falls strictly 4 -> 8 -> 16 -> 32."""
    errs = [cv.compare(H, lam, 100, s)["dissipation_rel_error"] for s in cv.STENCILS]
    assert all(e > 0 for e in errs), errs
    assert errs[0] > errs[1] > errs[2] > errs[3], errs


@pytest.mark.parametrize("n", [50, 100, 200])
@pytest.mark.parametrize("H, lam", OPEN_CASES + [CLOSED_CASE])
def test_lattice_cost_non_increasing_in_stencil(H, lam, n):
    """Nested move sets: the minimal cost never rises with the stencil, and the error stays > 0
    (R/d >= 50, where H R/d is an integer for every case here); 8 -> 16 -> 32 is strict."""
    rows = [cv.compare(H, lam, n, s) for s in cv.STENCILS]
    costs = [r["lattice"]["cost"] for r in rows]
    assert costs[0] >= costs[1] > costs[2] > costs[3], costs
    assert all(r["dissipation_rel_error"] > 0 for r in rows)


@pytest.mark.parametrize("H, lam", OPEN_CASES)
def test_R_H_32_neighbours_R200_within_0_01(H, lam):
    """(2) 32 neighbours at R/d = 200: R_H/R within 0.01 of the continuum (measured: <= 0.003,
    i.e. the 1/(R/d) = 0.005 quantisation of the end node plus the stencil's direction error)."""
    r = cv.compare(H, lam, 200, 32)
    assert r["kind_match"] and r["lattice"]["kind"] == "open"
    assert abs(r["end_error"]) < 0.01, r["end_error"]


def test_closed_dome_16_and_32_neighbours():
    """The deep case closes on the lattice too (16, 32 neighbours; 4 and 8 give the bottom
    band: their straight moves cannot bend the band into the dome cheaply enough), with the
    apex within 0.015 R and the dissipation within 2 %."""
    for s in (16, 32):
        for n in (100, 200):
            r = cv.compare(*CLOSED_CASE, n, s)
            assert r["kind_match"], r["lattice"]
            assert abs(r["end_error"]) < 0.015
            assert 0 < r["dissipation_rel_error"] < 0.02
    for s in (4, 8):
        assert cv.compare(*CLOSED_CASE, 100, s)["lattice"]["kind"] == "bottom"


@pytest.mark.parametrize("H, lam", OPEN_CASES + [CLOSED_CASE])
def test_dissipation_converges(H, lam):
    """(3) |E_lat/E - 1| at (32, R/d = 200) is below that at (4, 25), and below 0.5 %."""
    fine = cv.compare(H, lam, 200, 32)["dissipation_rel_error"]
    coarse = cv.compare(H, lam, 25, 4)["dissipation_rel_error"]
    assert abs(fine) < abs(coarse)
    assert 0 < fine < 0.005


@pytest.mark.parametrize("H, lam", OPEN_CASES)
def test_stencil_matters_more_than_resolution(H, lam):
    """The dissipation error plateaus at a stencil-set value: 16 neighbours at R/d = 400 are
    worse than 32 at R/d = 50, and doubling R/d from 200 to 400 changes the 32-neighbour error
    by less than 0.02 percentage points."""
    assert (cv.compare(H, lam, 400, 16)["dissipation_rel_error"]
            > cv.compare(H, lam, 50, 32)["dissipation_rel_error"])
    e200 = cv.compare(H, lam, 200, 32)["dissipation_rel_error"]
    e400 = cv.compare(H, lam, 400, 32)["dissipation_rel_error"]
    assert abs(e200 - e400) < 2e-4


def _run_script(tmp_path, *args):
    out = tmp_path / "conv.json"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "convergence.py"), *args,
                           "--json", str(out)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout, json.loads(out.read_text())


def test_script_quick(tmp_path):
    """The CLI: --quick prints the Markdown tables and writes every row to --json."""
    stdout, data = _run_script(tmp_path, "--quick")
    assert "| stencil | R/d = 25 | R/d = 50 | R/d = 100 |" in stdout
    assert len(data["rows"]) == len(cv.CASES) * len(cv.STENCILS) * len(cv.QUICK_RESOLUTIONS)
    assert data["command"].startswith("python benchmarks/convergence.py --quick --json ")


@pytest.mark.slow
def test_script_full_table_claims(tmp_path):
    """The full table behind benchmarks/convergence.md, and its headline claims: 32 neighbours
    at R/d = 400 put every open R_H/R within 0.003 and every dissipation within 0.5 %."""
    _, data = _run_script(tmp_path)
    rows = data["rows"]
    assert len(rows) == len(cv.CASES) * len(cv.STENCILS) * len(cv.RESOLUTIONS)
    best = [r for r in rows if r["stencil"] == 32 and r["R_over_d"] == 400]
    for r in best:
        assert r["kind_match"]
        assert 0 < r["dissipation_rel_error"] < 0.005
        if r["continuum"]["kind"] == "open":
            assert abs(r["end_error"]) < 0.003


def _zone_R_H(R_over_d, bands, replicas, seed):
    from taichi_shear import Case, simulate

    def R_H(stencil, move_cost="grains"):
        r = simulate(Case(H_over_R=0.6, lam=float("inf"), R_over_d=R_over_d, stencil=stencil,
                          move_cost=move_cost, replicas=replicas, bands=bands, burn_in=200,
                          seed=seed, accumulate=("omega",))).R_H
        return r.value, r.stderr
    return R_H


def _check_zone_convergence(R_H, tol_48, sigmas=0):
    (v32, e32), (v48, e48), (v16, e16) = R_H(32), R_H(48), R_H(16)
    (v32_end, e32_end) = R_H(32, "endpoints")
    # 16 neighbours and the endpoint costs are off by several hundredths ...
    assert v32 - v16 > 0.01 + 3 * np.hypot(e16, e32), (v16, e16, v32, e32)
    assert v32 - v32_end > 3 * np.hypot(e32, e32_end), (v32_end, e32_end, v32, e32)
    # ... 32 and 48 agree (at R/d 100 within 0.0013 R on three seeds with the smoothed peak,
    # benchmarks/convergence.md; the raw argmax's jumps put 48 0.006-0.010 below 32 here)
    assert abs(v48 - v32) < tol_48 + sigmas * np.hypot(e48, e32), (v32, e32, v48, e48)


@pytest.mark.usefixtures("taichi_cpu")
def test_fluctuating_zone_converges_in_the_stencil_with_grain_costs():
    """The fast version (R/d = 40, 8 x 1000 bands), free surface at H/R = 0.6 with
    the default P(mu_eff): with chain-of-grains costs 32 and 48 neighbours agree within 0.012,
    while 16 neighbours are 0.04 below and endpoint costs at 32 neighbours 0.045 below (the
    long moves skipped the grains between their ends). R/d is the grain size, so this is a
    coarser layer than the paper's; the paper-size check is the slow test below.

    The bound on |R_H(48) - R_H(32)| is the spread measured over seeds 4, 1, 2, 3 (this
    test's setting, _zone_R_H(40, 1000, 8, seed)): the differences were -0.0045, +0.0015,
    -0.0001, -0.0032 R (sd 0.0027 R, jackknife errors of the difference 0.0026-0.0040 R);
    the bound is 3 sd, 0.008 R."""
    _check_zone_convergence(_zone_R_H(40, 1000, 8, seed=4), tol_48=0.008)


@pytest.mark.slow
@pytest.mark.usefixtures("taichi_cpu")
def test_fluctuating_zone_converges_in_the_stencil_at_the_papers_grain_size():
    """The same at R/d = 100 with 16 x 4000 bands (benchmarks/zone_convergence.py's setting)."""
    _check_zone_convergence(_zone_R_H(100, 4000, 16, seed=1), tol_48=0.010, sigmas=3)
