"""P(mu_eff): the distribution local strengths are drawn from, as a quantile table.

Every family becomes one table of its quantile function Q(u) on a uniform grid of u; the
kernels turn a counter-based uniform u into mu = Q(u) by linear interpolation. One code path
serves every family (and a user's own table), on every arch. A constant factor on mu changes
no band, so only the shape of the distribution matters.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DISTRIBUTIONS", "Strengths", "QUANTILE_POINTS"]

DISTRIBUTIONS = ("uniform", "normal", "constant", "table")
QUANTILE_POINTS = 4097


@dataclass(frozen=True)
class Strengths:
    """A strength distribution P(mu_eff) (mu > 0).

    Args:
        distribution: "uniform" (mu uniform on [1 - width, 1 + width]),
            "normal" (normal of mean 1 and standard deviation `width`, truncated to
            [max(0.01, 1 - 4 width), 1 + 4 width]), "constant" (mu = 1: no fluctuations, the
            narrow band), or "table" (`values`: samples of P(mu_eff), e.g. from a packing study;
            their empirical quantile function is used).
        width: the family's width (uniform: half-width, 0 < width < 1; normal: sigma > 0).
        values: samples for "table" (all > 0).
    """
    distribution: str = "uniform"
    width: float = 0.1
    values: tuple = field(default=(), repr=False)

    def __post_init__(self):
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {DISTRIBUTIONS} (got {self.distribution!r})")
        if self.distribution == "uniform" and not (0 < self.width < 1):
            raise ValueError(f"width of a uniform distribution must be in (0, 1) (got {self.width})")
        if self.distribution == "normal" and not (0 < self.width <= 1):
            raise ValueError(f"width of a normal distribution must be in (0, 1] (got {self.width})")
        if self.distribution == "table":
            vals = np.asarray(self.values, dtype=float)
            if vals.size < 2 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
                raise ValueError("a table distribution needs at least 2 finite values > 0")

    @property
    def is_constant(self) -> bool:
        return self.distribution == "constant"

    def quantile_table(self) -> np.ndarray:
        """Q(u) at u = k / (QUANTILE_POINTS - 1), float64, non-decreasing, all > 0."""
        u = np.linspace(0.0, 1.0, QUANTILE_POINTS)
        if self.distribution == "constant":
            return np.ones_like(u)
        if self.distribution == "uniform":
            return (1.0 - self.width) + 2.0 * self.width * u
        if self.distribution == "normal":
            from scipy.stats import truncnorm

            lo = max(0.01, 1.0 - 4.0 * self.width)
            hi = 1.0 + 4.0 * self.width
            a, b = (lo - 1.0) / self.width, (hi - 1.0) / self.width
            q = truncnorm.ppf(u, a, b, loc=1.0, scale=self.width)
            q[0], q[-1] = lo, hi
            return q
        vals = np.sort(np.asarray(self.values, dtype=float))
        return np.quantile(vals, u)
