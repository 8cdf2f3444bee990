"""Open -> closed transition thresholds of the fluctuating band.

CI runs the fast versions (R/d = 30); `pytest -m slow` runs the paper-fidelity ones (R/d = 100).
"""
import pytest

from taichi_shear import Case, open_threshold, simulate

pytestmark = pytest.mark.usefixtures("taichi_cpu")


def fluctuating_threshold(lam, R_over_d, bands, lo=0.2, hi=1.4, steps=6):
    """H/R where half of the bands are open, by bisection (fraction_open falls with H)."""
    def open_fraction(H):
        case = Case(H_over_R=H, lam=lam, R_over_d=R_over_d, replicas=4, bands=bands,
                    burn_in=bands // 4, accumulate=())
        return simulate(case).fractions["open"].value

    assert open_fraction(lo) > 0.5 > open_fraction(hi)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if open_fraction(mid) > 0.5:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def check_thresholds(R_over_d, bands, tolerance):
    lams = (0.01, 1.0, 100.0)
    ours = [fluctuating_threshold(lam, R_over_d, bands) for lam in lams]
    continuum = [open_threshold(lam) for lam in lams]
    # gravity against a fixed lid opens the band: the threshold grows with lam ...
    assert ours[0] < ours[1] <= ours[2] + 0.02
    # ... and the fluctuating transition sits near the narrow band's (fluctuations blur it,
    # they do not move it far: the zone is a few grains wide around the narrow band)
    for h, h_star in zip(ours, continuum):
        assert abs(h - h_star) < tolerance, (ours, continuum)
    return ours


def test_thresholds_fast():
    check_thresholds(R_over_d=30, bands=200, tolerance=0.2)


@pytest.mark.slow
def test_thresholds_paper_fidelity():
    check_thresholds(R_over_d=100, bands=800, tolerance=0.15)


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
