"""Observables from the accumulators, each with a standard error across replicas.

Bands within one replica are correlated (each grows from the last), replicas are not; so every
error bar is a leave-one-replica-out jackknife of the pooled estimate.

Definitions (README.md, "The model"): omega(r, h)/Omega is the fraction of bands for which (r, h) is on the
rotating side. At height h the shear rate is s = -d omega / dr, sampled between columns
(r = (i + 1/2) d). R_h: where s peaks (PEAKS: by default the peak of s smoothed over half the
zone's width, else of s itself; each refined by a parabola); W_h: the standard deviation of s
around R_h. Both are None at heights crossed by fewer than MIN_CROSSING of the bands.
Omega_H(0)/Omega: omega on the axis node of the top row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lattice import KIND_BOTTOM, KIND_CLOSED, KIND_OPEN

__all__ = ["Estimate", "jackknife", "shear_profile", "zone_center_width", "band_center_width", "fractions",
           "axis_height", "PEAKS", "DEFAULT_PEAK", "smoothed_profile"]

#: How R_h locates the peak of the sampled shear rate s:
#: "smoothed" (default): the argmax of s smoothed by a Gaussian of standard deviation W/2
#:   (W: the standard deviation of s about its mean; at least one grain). On a broad zone the
#:   raw samples have several near-equal maxima; their argmax jumps between them from replica
#:   to replica, and the replica jackknife, which needs a smooth statistic, misjudges that
#:   scatter (benchmarks/center_estimators.py: sd over 24 seeds 0.0110 R against a stderr of
#:   0.0176 R; smoothed 0.0042 R against 0.0042 R). A Gaussian zone keeps its peak under the
#:   smoothing, so it is still "where the shear rate reaches its maximum".
#: "raw": the argmax of s itself (the definition before the smoothed one; the paper does not
#:   say how it located the maximum).
PEAKS = ("smoothed", "raw")
DEFAULT_PEAK = "smoothed"


@dataclass(frozen=True)
class Estimate:
    """A value with its standard error (stderr is None when it cannot be estimated,
    e.g. from a single replica)."""
    value: float
    stderr: float | None

    def __str__(self):
        if self.stderr is None:
            return f"{self.value:.4g} (no error estimate)"
        return f"{self.value:.4g} ± {self.stderr:.2g}"

    def to_json(self):
        return {"value": float(self.value),
                "stderr": None if self.stderr is None else float(self.stderr)}


def jackknife(statistic, per_replica: np.ndarray):
    """Pooled statistic and its leave-one-replica-out jackknife error.

    Args:
        statistic: f(sum over replicas of per_replica) -> float or None (undefined).
        per_replica: array (B, ...) of additive per-replica tallies.
    Returns:
        Estimate, or None if the pooled statistic is undefined. stderr is None for B = 1 or
        when some leave-one-out subset leaves it undefined.
    """
    total = per_replica.sum(axis=0)
    value = statistic(total)
    if value is None:
        return None
    B = per_replica.shape[0]
    if B < 2:
        return Estimate(float(value), None)
    loo = [statistic(total - per_replica[b]) for b in range(B)]
    if any(v is None for v in loo):
        return Estimate(float(value), None)
    loo = np.asarray(loo, dtype=float)
    return Estimate(float(value), float(math.sqrt((B - 1) / B * np.sum((loo - loo.mean()) ** 2))))


def shear_profile(omega_halves_row: np.ndarray, n_bands: int) -> np.ndarray:
    """s_{i+1/2} = omega_i - omega_{i+1} on one row (omega from counts in halves)."""
    omega = omega_halves_row / (2.0 * n_bands)
    return omega[:-1] - omega[1:]


#: R_h and W_h are reported only at heights that at least this fraction of the bands cross:
#: a peak made by a handful of stray bands (53 of 64000 open bands in a closed zone) is real
#: but is not the position of the zone.
MIN_CROSSING = 0.01


def smoothed_profile(s: np.ndarray) -> np.ndarray:
    """s convolved with a Gaussian of standard deviation max(1, W/2) samples (W: the standard
    deviation of s about its mean), normalised by the kernel's weight inside the lattice: an
    edge (the axis, the outer wall) neither pulls the peak in nor pushes it out where s is
    flat there."""
    n = len(s)
    xs = np.arange(n) + 0.5
    weight = np.clip(s, 0.0, None)
    mean = float(np.sum(weight * xs) / weight.sum())
    sigma = max(1.0, 0.5 * math.sqrt(float(np.sum(weight * (xs - mean) ** 2) / weight.sum())))
    half = int(math.ceil(4.0 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    # "full" then the centred slice: valid for any n, also one shorter than the kernel
    num = np.convolve(s, kernel)[half:half + n]
    den = np.convolve(np.ones(n), kernel)[half:half + n]
    return num / den


def _peak_and_width(s: np.ndarray, peak: str = DEFAULT_PEAK):
    """(R, W) in lattice units of a shear-rate sample s at x = i + 1/2, or None where (almost)
    no band crosses: sum(s) = omega on the axis = the fraction of bands crossing this row."""
    weight = np.clip(s, 0.0, None)
    if weight.sum() < MIN_CROSSING:
        return None
    if peak == "smoothed":
        s = smoothed_profile(s)
    elif peak != "raw":
        raise ValueError(f"peak must be one of {PEAKS} (got {peak!r})")
    k = int(np.argmax(s))
    x = k + 0.5
    if 0 < k < len(s) - 1:
        curv = s[k - 1] - 2.0 * s[k] + s[k + 1]
        if curv < 0:
            x += 0.5 * (s[k - 1] - s[k + 1]) / curv
    xs = np.arange(len(s)) + 0.5
    width = math.sqrt(float(np.sum(weight * (xs - x) ** 2) / weight.sum()))
    return x, width


def zone_center_width(omega_halves: np.ndarray, n_bands: int, j: int, locate):
    """The zone's centre and width at row j, each an Estimate with its jackknife stderr over
    replicas (None where no band crosses the row). W's stderr is None where every
    leave-one-out subset holds a single band (2 replicas of 1 band).

    Args:
        omega_halves: (B, n_r, n_h) rotating-side counts in halves.
        n_bands: bands recorded per replica.
        j: row index (h = j d).
        locate: the geometry's statistic: locate(s) -> (centre, width) in units of R from one
            row's shear-rate sample s (`shear_profile`), or None where (almost) no band
            crosses. The disk's is the peak (band_center_width), the linear cell's the mean.
    """
    B = omega_halves.shape[0]
    # Last channel: the number of bands in the tally, so any (leave-one-out) sum normalises itself.
    per = np.concatenate([omega_halves[:, :, j].astype(np.float64), np.full((B, 1), n_bands)], axis=1)

    def part(k):
        def stat(total):
            cw = locate(shear_profile(total[:-1], total[-1]))
            return None if cw is None else cw[k]
        return stat

    w = jackknife(part(1), per)
    if w is not None and w.stderr is not None and n_bands * (B - 1) < 2 \
            and not np.all(per == per[0]):
        # Each leave-one-out subset is one band, whose width is 0 whatever the zone's: their
        # spread (0) is no error estimate. (Identical replicas, the deterministic model's
        # bands, keep their exact 0.)
        w = Estimate(w.value, None)
    return jackknife(part(0), per), w


def band_center_width(omega_halves: np.ndarray, n_bands: int, R_over_d: int, j: int,
                      peak: str = DEFAULT_PEAK):
    """R_h/R and W_h/R at row j (zone_center_width): the peak of the shear rate (located as
    `peak` says, PEAKS) and the standard deviation about it.

    Args:
        omega_halves: (B, n_r, n_h) rotating-side counts in halves.
        n_bands: bands recorded per replica.
        R_over_d: lattice units per R.
        j: row index (h = j d).
        peak: "smoothed" or "raw" (PEAKS).
    """
    def locate(s):
        pw = _peak_and_width(s, peak)
        return None if pw is None else (pw[0] / R_over_d, pw[1] / R_over_d)

    return zone_center_width(omega_halves, n_bands, j, locate)


def fractions(records_kind: np.ndarray):
    """Fractions of open, closed and bottom bands, each an Estimate (jackknife over replicas)."""
    out = {}
    for name, code in (("open", KIND_OPEN), ("closed", KIND_CLOSED), ("bottom", KIND_BOTTOM)):
        per = np.stack([(records_kind == code).sum(axis=1), np.full(len(records_kind),
                        records_kind.shape[1])], axis=1).astype(float)
        out[name] = jackknife(lambda t: t[0] / t[1], per)
    return out


def axis_height(records_kind: np.ndarray, records_end: np.ndarray, R_over_d: int):
    """Mean height h/R where closed bands meet the axis (Estimate), None if none is closed."""
    closed = records_kind == KIND_CLOSED
    per = np.stack([(records_end[:, :, 1] * closed).sum(axis=1), closed.sum(axis=1)],
                   axis=1).astype(float)
    return jackknife(lambda t: None if t[1] == 0 else t[0] / t[1] / R_over_d, per)
