"""P(mu_eff): the distribution local strengths are drawn from, as a quantile table.

Every family becomes one table of its quantile function Q(u) on a uniform grid of u; the
kernels turn a counter-based uniform u into mu = Q(u) by linear interpolation. One code path
serves every family (and a user's own table), on every arch. A constant factor on mu changes
no band, so only the shape of the distribution matters.

The skewed families (lognormal, gamma, weibull) have unbounded support; their tables are
truncated to the quantiles [Q(TRUNCATION), Q(1 - TRUNCATION)] (the table is Q at
u' = TRUNCATION + (1 - 2 TRUNCATION) u, i.e. the distribution conditioned on that range) and
then divided by the table's own mean, so every entry is finite and > 0 and the mean the
kernels see is exactly 1. `width` is the coefficient of variation (std/mean) of the
untruncated family; truncation lowers it by under 0.5 % up to width 0.5, by up to 1.5 % at
width 1 and by up to 6 % (lognormal) at width 2. "core_tail" is bounded; its table is divided
by its own mean in the same way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DISTRIBUTIONS", "Strengths", "QUANTILE_POINTS", "TRUNCATION", "read_table"]

DISTRIBUTIONS = ("uniform", "normal", "constant", "table", "lognormal", "gamma", "weibull",
                 "core_tail")
QUANTILE_POINTS = 4097
#: Probability cut off at each end of an unbounded family (see the module docstring).
TRUNCATION = 1e-4
#: Allowed width (coefficient of variation) of the skewed families: (0, MAX_CV].
MAX_CV = 2.0


#: The largest strength table read (64 MiB: millions of samples, far past what a histogram of
#: P(mu_eff) needs), so that a wrong path (a disk image, a device) is refused, not read.
MAX_TABLE_BYTES = 64 << 20


def read_table(path) -> tuple:
    """The samples of P(mu_eff) in a table file: numbers separated by white space or commas,
    '#' starts a comment. Every value must be a finite number > 0, at least 2 of them.

    Returns:
        tuple of floats, in file order.
    Raises:
        ValueError: one line, "FILE:LINE: what is wrong (got TOKEN)" or "FILE: ...".
    """
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p}: is a directory, not a table file")
    try:
        size = p.stat().st_size
        if size > MAX_TABLE_BYTES:
            raise ValueError(f"{p}: {size} bytes, more than a table of P(mu_eff) needs (the "
                             f"limit is {MAX_TABLE_BYTES} bytes, a few million samples)")
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"{p}: table file not found") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"{p}: not a text (UTF-8) file (byte {err.start})") from None
    except OSError as err:
        raise ValueError(f"{p}: cannot read the table file ({err.strerror or err})") from None
    values = []
    for n, line in enumerate(text.splitlines(), start=1):
        for token in line.split("#", 1)[0].replace(",", " ").split():
            try:
                v = float(token)
            except ValueError:
                raise ValueError(f"{p}:{n}: not a number (got {token!r})") from None
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"{p}:{n}: must be a finite number > 0 (got {token!r})")
            values.append(v)
    if len(values) < 2:
        raise ValueError(f"{p}: needs at least 2 values > 0 (got {len(values)})")
    return tuple(values)


def _weibull_shape(cv: float) -> float:
    """Weibull shape k whose coefficient of variation is cv (monotone in k: brentq)."""
    from scipy.optimize import brentq
    from scipy.special import gammaln

    def excess(k):
        return math.sqrt(math.expm1(gammaln(1 + 2 / k) - 2 * gammaln(1 + 1 / k))) - cv

    return brentq(excess, 0.2, 5000.0, xtol=1e-12)


def _unit_mean(q: np.ndarray) -> np.ndarray:
    """q divided by the mean of the linear interpolation the kernels do (trapezoid rule)."""
    return q / (np.sum(q[1:] + q[:-1]) / (2.0 * (q.size - 1)))


@dataclass(frozen=True)
class Strengths:
    """A strength distribution P(mu_eff) (mu > 0).

    Args:
        distribution: one of DISTRIBUTIONS:
            "uniform": mu uniform on [1 - width, 1 + width] (width: half-width, in (0, 1));
            "normal": normal of mean 1 and standard deviation width in (0, 1], truncated to
                [max(0.01, 1 - 4 width), 1 + 4 width];
            "lognormal", "gamma", "weibull": mean 1, coefficient of variation width in
                (0, 2], truncated as in the module docstring (lognormal: ln mu normal with
                s^2 = ln(1 + width^2); gamma: shape 1/width^2; weibull: the shape whose CV
                is width);
            "core_tail": a narrow core plus a tail of strong grains: with probability
                1 - tail mu is uniform on [1 - width, 1 + width] (the core, width its
                half-width in (0, 1), as for "uniform"), with probability tail it is uniform
                on [1 + width, 2 + width] (a tail one mean long); then divided by its mean
                (about 1 + tail (1 + width) / 2) so that it is 1. tail = 0 is "uniform";
            "constant": mu = 1, no fluctuations (the narrow band);
            "table": `values`, samples of P(mu_eff) (their empirical quantile function).
        width: the family's width (see above).
        values: samples for "table" (all > 0).
        tail: fraction of tail grains for "core_tail", in [0, 1) (ignored otherwise).
    Raises:
        ValueError: one line naming the key and what is allowed.
    """
    distribution: str = "uniform"
    width: float = 0.1
    values: tuple = field(default=(), repr=False)
    tail: float = 0.0

    def __post_init__(self):
        d, w = self.distribution, self.width
        if d not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {DISTRIBUTIONS} (got {d!r})")
        if d == "table":
            vals = np.asarray(self.values, dtype=float)
            if vals.size < 2 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
                raise ValueError("a table distribution needs at least 2 finite values > 0")
            return
        if d == "constant":
            return
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
            raise ValueError(f"width of a {d} distribution must be a finite number (got {w!r})")
        allowed = {"uniform": (1.0, False), "core_tail": (1.0, False), "normal": (1.0, True)}
        hi, closed = allowed.get(d, (MAX_CV, True))
        if not (0 < w < hi or (closed and w == hi)):
            raise ValueError(f"width of a {d} distribution must be in (0, {hi:g}"
                             f"{']' if closed else ')'} (got {w!r})")
        t = self.tail
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 <= t < 1:
            raise ValueError(f"tail must be a number in [0, 1) (got {t!r})")
        if t != 0 and d != "core_tail":
            raise ValueError(f"tail must be 0 unless distribution is core_tail (got {t!r} "
                             f"for {d})")

    def quantile_table(self) -> np.ndarray:
        """Q(u) at u = k / (QUANTILE_POINTS - 1), float64, non-decreasing, all > 0."""
        u = np.linspace(0.0, 1.0, QUANTILE_POINTS)
        d, w = self.distribution, self.width
        if d == "constant":
            return np.ones_like(u)
        if d == "uniform":
            return (1.0 - w) + 2.0 * w * u
        if d == "normal":
            from scipy.stats import truncnorm

            lo = max(0.01, 1.0 - 4.0 * w)
            hi = 1.0 + 4.0 * w
            a, b = (lo - 1.0) / w, (hi - 1.0) / w
            q = truncnorm.ppf(u, a, b, loc=1.0, scale=w)
            q[0], q[-1] = lo, hi
            return q
        if d == "core_tail":
            t = self.tail
            core = (1.0 - w) + 2.0 * w * np.minimum(u / (1.0 - t), 1.0)
            tail = (1.0 + w) + np.clip((u - (1.0 - t)) / t, 0.0, 1.0) if t > 0 else 0.0
            return _unit_mean(np.where(u <= 1.0 - t, core, tail))
        if d in ("lognormal", "gamma", "weibull"):
            v = TRUNCATION + (1.0 - 2.0 * TRUNCATION) * u
            if d == "lognormal":
                # ndtri is what scipy.stats.norm.ppf computes (the same bits), without the
                # second or so of importing scipy.stats before the default case's first band
                from scipy.special import ndtri

                s = math.sqrt(math.log1p(w * w))
                q = np.exp(-0.5 * s * s + s * ndtri(v))
            else:
                from scipy import stats

                if d == "gamma":
                    q = stats.gamma.ppf(v, 1.0 / (w * w))
                else:
                    q = stats.weibull_min.ppf(v, _weibull_shape(w))
            return _unit_mean(q)
        vals = np.sort(np.asarray(self.values, dtype=float))
        return np.quantile(vals, u)
