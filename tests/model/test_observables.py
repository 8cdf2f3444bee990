"""Observables on hand-built accumulators with known answers."""
import numpy as np
import pytest

from taichi_shear.model.observables import (MIN_CROSSING, band_center_width, fractions, jackknife,
                                            smoothed_profile)


def omega_rows(ends_per_replica, n_r=20):
    """omega in halves for one row from bands crossing it at the given columns."""
    B = len(ends_per_replica)
    om = np.zeros((B, n_r, 1), dtype=np.int64)
    for b, ends in enumerate(ends_per_replica):
        for e in ends:
            if e is None:          # this band does not cross the row
                continue
            om[b, :e, 0] += 2      # inside
            om[b, e, 0] += 1       # on the band: one half
    return om


def test_identical_bands_give_the_band_position_and_zero_error():
    om = omega_rows([[7] * 10] * 4)
    R, W = band_center_width(om, n_bands=10, R_over_d=10, j=0)
    assert R.value == pytest.approx(0.7) and R.stderr == pytest.approx(0.0)
    assert W.value == pytest.approx(0.05)      # a one-grain band: half a grain either side


def test_symmetric_spread_is_centred_and_has_the_right_width():
    ends = [5, 6, 6, 7] * 25                     # columns 5, 6, 6, 7: mean 6, sd sqrt(1/2)
    R, W = band_center_width(omega_rows([ends, ends]), n_bands=100, R_over_d=1, j=0)
    assert R.value == pytest.approx(6.0)
    assert W.value == pytest.approx(np.sqrt(0.5 + 0.25), rel=1e-9)   # plus the band's own half-grain


def test_rows_crossed_by_too_few_bands_have_no_position():
    n = 1000
    few = int(0.5 * MIN_CROSSING * n)
    ends = [8] * few + [None] * (n - few)
    R, W = band_center_width(omega_rows([ends, ends]), n_bands=n, R_over_d=10, j=0)
    assert R is None and W is None
    many = int(3 * MIN_CROSSING * n)
    ends = [8] * many + [None] * (n - many)
    R, _ = band_center_width(omega_rows([ends, ends]), n_bands=n, R_over_d=10, j=0)
    assert R.value == pytest.approx(0.8)


def zone_of(counts):
    """One replica's bands ending at column c counts[c] times (a zone's histogram)."""
    return omega_rows([[c for c, n in enumerate(counts) for _ in range(n)]], n_r=len(counts) + 2)


def gaussian_counts(centre, sd, n_r=40, total=20000):
    c = np.arange(n_r)
    return np.rint(total * np.exp(-0.5 * ((c - centre) / sd) ** 2)).astype(int)


def test_the_smoothed_peak_keeps_a_gaussian_zones_centre():
    """Smoothing by a Gaussian keeps a Gaussian's peak: the smoothed R_h is the raw one."""
    counts = gaussian_counts(18.3, 4.0)
    n = int(counts.sum())
    raw, _ = band_center_width(zone_of(counts), n_bands=n, R_over_d=1, j=0, peak="raw")
    smooth, _ = band_center_width(zone_of(counts), n_bands=n, R_over_d=1, j=0)
    # a band on node c gives half of omega there: its shear sits at column c
    assert smooth.value == pytest.approx(18.3, abs=0.02)
    assert raw.value == pytest.approx(18.3, abs=0.05)


def test_a_spike_on_a_broad_zone_moves_the_raw_peak_but_not_the_smoothed_one():
    """The failure the smoothed peak mends: on a broad zone the largest sample can be a
    fluctuation a few grains off the centre; the raw argmax jumps to it."""
    counts = gaussian_counts(18.3, 4.0)
    counts[20] += int(0.15 * counts.max())           # one stray maximum 1.7 grains out
    n = int(counts.sum())
    raw, _ = band_center_width(zone_of(counts), n_bands=n, R_over_d=1, j=0, peak="raw")
    smooth, _ = band_center_width(zone_of(counts), n_bands=n, R_over_d=1, j=0)
    assert raw.value > 19.0                          # the parabola through 19, 20, 21
    assert abs(smooth.value - 18.3) < 0.4


def test_the_smoothed_profile_is_flat_where_the_shear_rate_is_flat_up_to_an_edge():
    """The kernel is normalised by its weight inside the lattice: a flat profile stays flat
    at the axis and at the outer edge (zero padding would bend it down there)."""
    s = np.ones(12)
    assert np.allclose(smoothed_profile(s), 1.0)
    # a zone piled against the axis keeps its peak at the axis
    counts = np.array([400, 300, 200, 100, 50, 20, 5, 0, 0, 0])
    R, _ = band_center_width(zone_of(counts), n_bands=int(counts.sum()), R_over_d=1, j=0)
    assert R.value < 0.75


def test_an_unknown_peak_estimator_is_refused():
    from taichi_shear import Case

    with pytest.raises(ValueError, match="peak"):
        Case(H_over_R=0.5, lam=1.0, peak="max")


def test_jackknife_of_a_mean_is_the_standard_error():
    rng = np.random.default_rng(0)
    x = rng.normal(size=12)
    per = np.stack([x, np.ones_like(x)], axis=1)
    est = jackknife(lambda t: t[0] / t[1], per)
    assert est.value == pytest.approx(x.mean())
    assert est.stderr == pytest.approx(x.std(ddof=1) / np.sqrt(len(x)))
    assert jackknife(lambda t: t[0], per[:1]).stderr is None      # one replica: no error


def test_fractions_add_up():
    kinds = np.array([[0, 0, 1, 2], [0, 1, 1, 1]], dtype=np.int8)
    f = fractions(kinds)
    assert f["open"].value == pytest.approx(3 / 8) and f["closed"].value == pytest.approx(4 / 8)
    assert sum(v.value for v in f.values()) == pytest.approx(1.0)


@pytest.mark.usefixtures("taichi_cpu")
def test_error_bars_match_the_scatter_between_independent_runs():
    """The jackknife stderr of one run predicts how much independent runs (other seeds) differ.

    Measured (benchmarks/error_bars.py, the calibrated default, the smoothed peak): sd across 48
    seeds / rms stderr = 1.02 for R_H and 0.98 for W_H here (R/d 40, H/R 0.3, lam 1), 0.88 and
    0.89 at H/R 0.5, lam 100, 0.81 and 0.94 at R/d 100. The ratio's own spread, measured by
    resampling these 48 runs (4000 bootstrap draws of 48 runs with replacement): sd 0.121 for
    R_H, 0.090 for W_H. The bounds are 1 +- 2 of those sd: an error bar 25 % too small or too
    large fails.
    """
    from taichi_shear import Case, simulate

    runs = [simulate(Case(H_over_R=0.3, lam=1.0, R_over_d=40, replicas=6, bands=200, burn_in=50,
                          seed=seed, accumulate=("omega",))) for seed in range(1, 49)]
    for name in ("R_H", "W_H"):
        values = np.array([getattr(r, name).value for r in runs])
        errors = np.array([getattr(r, name).stderr for r in runs])
        ratio = values.std(ddof=1) / np.sqrt(np.mean(errors ** 2))
        spread = {"R_H": 0.121, "W_H": 0.090}[name]
        assert abs(ratio - 1) < 2 * spread, (name, ratio)


@pytest.mark.slow
@pytest.mark.usefixtures("taichi_cpu")
def test_error_bars_are_honest_on_a_broad_zone_at_the_papers_grain_size():
    """The case the smoothed peak was made for: a deep free surface at R/d 100 sampled as
    accuracy 'standard' samples it. The raw argmax's scatter over seeds was 0.60-0.63 of its
    rms jackknife stderr there (benchmarks/error_bars.py, center_estimators.py); the smoothed
    peak's must match its error bars (24 seeds: the sd is known to about +-15 %)."""
    from taichi_shear import Case, simulate

    runs = [simulate(Case(H_over_R=0.6, lam=float("inf"), R_over_d=100, replicas=8, bands=500,
                          burn_in=200, seed=seed, accumulate=("omega",)))
            for seed in range(1, 25)]
    for name in ("R_H", "W_H"):
        values = np.array([getattr(r, name).value for r in runs])
        errors = np.array([getattr(r, name).stderr for r in runs])
        ratio = values.std(ddof=1) / np.sqrt(np.mean(errors ** 2))
        assert 0.7 < ratio < 1.45, (name, ratio)


# --- the small contracts: each stated in a docstring, each checked against its definition ----
def test_an_estimate_is_frozen_and_prints_its_error_to_two_digits():
    import dataclasses

    from taichi_shear.model.observables import Estimate

    e = Estimate(0.123456, 0.012345)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.value = 1.0
    assert hash(e) == hash(Estimate(0.123456, 0.012345))
    assert str(e) == "0.1235 ± 0.012"
    assert str(Estimate(0.5, None)) == "0.5 (no error estimate)"


def test_the_smoothing_kernel_is_a_gaussian_of_half_the_zones_width():
    """smoothed_profile is s convolved with a unit-area Gaussian of sigma = max(1, sd / 2),
    sd the standard deviation of s itself, renormalised at the edges: computed here by the
    definition, sample by sample."""
    s = np.exp(-0.5 * ((np.arange(60) + 0.5 - 27.0) / 6.0) ** 2)
    s[40] += 0.3                                        # not a Gaussian: the width matters
    xs = np.arange(60) + 0.5
    sd = np.sqrt(np.sum(s * (xs - np.sum(s * xs) / s.sum()) ** 2) / s.sum())
    sigma = max(1.0, sd / 2)
    k = np.exp(-0.5 * ((xs[:, None] - xs[None, :]) / sigma) ** 2)
    k[np.abs(xs[:, None] - xs[None, :]) > np.ceil(4 * sigma)] = 0.0
    want = (k @ s) / k.sum(axis=1)
    np.testing.assert_allclose(smoothed_profile(s), want, rtol=1e-12)


def test_an_unknown_peak_is_refused():
    from taichi_shear.model.observables import _peak_and_width

    with pytest.raises(ValueError, match=r"peak must be one of \('smoothed', 'raw'\) \(got 'max'\)"):
        _peak_and_width(np.ones(10), "max")


def test_three_replicas_of_one_band_keep_a_width_error():
    """Only where every leave-one-out subset is a single band (2 replicas of 1 band) is W's
    error dropped; with 3 replicas each subset holds two bands, whose spread is an error."""
    om = omega_rows([[5], [7], [9]])
    _, W = band_center_width(om, n_bands=1, R_over_d=10, j=0)
    assert W.stderr is not None and W.stderr > 0
    _, W2 = band_center_width(omega_rows([[5], [7]]), n_bands=1, R_over_d=10, j=0)
    assert W2.stderr is None


def test_axis_height_is_the_mean_height_of_the_closed_bands():
    from taichi_shear.model.observables import KIND_CLOSED, KIND_OPEN, axis_height

    kinds = np.array([[KIND_CLOSED, KIND_OPEN, KIND_CLOSED], [KIND_CLOSED, KIND_CLOSED, KIND_OPEN]])
    ends = np.zeros((2, 3, 2), dtype=np.int64)
    ends[..., 1] = [[4, 99, 6], [8, 10, 99]]            # the open bands' heights do not count
    est = axis_height(kinds, ends, R_over_d=10)
    assert est.value == pytest.approx((0.5 + 0.9) / 2)   # per replica 5/10 and 9/10, pooled 28/4
    assert axis_height(np.full((2, 3), KIND_OPEN), ends, 10) is None
