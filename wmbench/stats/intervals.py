"""Interval estimates as pure functions of arrays with an explicit random state.

In the style of rliable: nothing here reads files or keeps state; every resampling
function takes a ``numpy.random.Generator`` (or a seed for one) so a result is a
function of its inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# What every table, figure and help text calls the interval of a rank statistic.
INTERVAL_LABEL = "95% seed-bootstrap interval"


@dataclass(frozen=True)
class Estimate:
    """A point estimate with an optional interval [lo, hi] (None: no interval)."""

    value: float
    lo: float | None = None
    hi: float | None = None

    def excludes_zero(self) -> int:
        """+1 when the interval lies above zero, -1 below, 0 when it covers zero (or
        there is none)."""
        if self.lo is None or self.hi is None:
            return 0
        return 1 if self.lo > 0 else -1 if self.hi < 0 else 0


def t_halfwidth(values, level: float = 0.95) -> float:
    """Student-t half-width of the mean: t_{(1+level)/2, n-1} * sd / sqrt(n) (NaN for n<2)."""

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n < 2:
        return float("nan")
    from scipy.special import stdtrit

    return float(stdtrit(n - 1, 0.5 + level / 2) * v.std(ddof=1) / np.sqrt(n))


def percentile_interval(replicates, level: float = 0.95) -> tuple[float, float]:
    """The (1-level)/2 and (1+level)/2 quantiles (linear, as numpy.percentile) of the
    finite replicates; (nan, nan) when none is finite."""
    r = np.asarray(replicates, dtype=float)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.quantile(r, [0.5 - level / 2, 0.5 + level / 2])
    return float(lo), float(hi)


def replicate_estimate(replicates, level: float = 0.95) -> Estimate:
    """Replicate 0 is the estimate on the data; 1.. are bootstrap replicates."""
    r = np.asarray(replicates, dtype=float)
    if r.size < 2:
        return Estimate(float(r[0]) if r.size else float("nan"))
    lo, hi = percentile_interval(r[1:], level)
    return Estimate(float(r[0]), lo, hi)


def bootstrap_mean_diff(a, b, n_boot: int, rng: np.random.Generator | int,
                        level: float = 0.95) -> Estimate:
    """mean(a - b) over paired samples (seeds) and its percentile bootstrap interval:
    the pairs are resampled with replacement ``n_boot`` times. Pairs where either
    value is missing (NaN) are dropped."""
    rng = np.random.default_rng(rng)
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in shape: {a.shape} vs {b.shape}")
    d = (a - b)[np.isfinite(a) & np.isfinite(b)]
    if d.size == 0:
        return Estimate(float("nan"))
    if n_boot <= 0 or d.size < 2:
        return Estimate(float(d.mean()))
    idx = rng.integers(0, d.size, size=(n_boot, d.size))
    lo, hi = percentile_interval(d[idx].mean(axis=1), level)
    return Estimate(float(d.mean()), lo, hi)
