"""Open -> closed transition thresholds of the fluctuating band.

CI runs the fast versions (R/d = 30, draft accuracy); `pytest -m slow` runs the paper-fidelity
ones (R/d = 100).
"""
import pytest

from taichi_shear import Case, open_threshold, simulate
from taichi_shear.study.transition import find_transition

pytestmark = pytest.mark.usefixtures("taichi_cpu")


def check_thresholds(R_over_d, accuracy, rows=1.0):
    """The fluctuating open -> closed transition H*(lam) (open fraction 1/2, found row by row
    by the transition finder) against the continuum band's threshold open_threshold(lam),
    within `rows` lattice rows (grains)."""
    lams = (0.01, 1.0, 100.0)
    base = Case(H_over_R=0.5, lam=1.0, R_over_d=R_over_d, accuracy=accuracy)
    ours = [find_transition(base, lam)["H_star"] for lam in lams]
    continuum = [open_threshold(lam) for lam in lams]
    row = rows / R_over_d
    # gravity against a fixed lid opens the band: the threshold grows with lam ...
    assert ours[0]["value"] < ours[1]["value"] < ours[2]["value"] + row
    # ... and fluctuations blur the transition without moving it by more than a grain or so:
    # H* lies near the fluctuation-free band's threshold (with the calibrated P(mu_eff),
    # measured by scenarios/fig3.yaml at R/d 100: 0.3-1.1 rows above it over lam 0.0025-400,
    # intervals 0.4-1.1 rows wide; within one row at R/d 30)
    for star, h in zip(ours, continuum):
        assert abs(star["value"] - h) < row, (ours, continuum)
        assert star["interval"][1] - star["interval"][0] < row
    return ours


def test_thresholds_fast():
    check_thresholds(R_over_d=30, accuracy="draft")


@pytest.mark.slow
def test_thresholds_paper_fidelity():
    check_thresholds(R_over_d=100, accuracy="standard", rows=1.5)


@pytest.mark.slow
def test_fig2_kinds_at_paper_fidelity():
    """Fig. 2 at P~ = 1: H/R = 0.55 is closed at g~ = 0.01 and open at g~ = 1 and 100;
    H/R = 1.10 is closed whatever the gravity."""
    def frac(H, g):
        return simulate(Case(H_over_R=H, g=g, P=1, R_over_d=100, replicas=8, bands=1000,
                             burn_in=250, accumulate=())).fractions["open"].value

    assert frac(0.55, 0.01) < 0.1
    assert frac(0.55, 1) > 0.9 and frac(0.55, 100) > 0.9
    assert frac(1.10, 100) < 0.05
