"""Interval estimates as pure functions of arrays with an explicit random state.

In the style of rliable: nothing here reads files or keeps state; every resampling
function takes a ``numpy.random.Generator`` (or a seed for one) so a result is a
function of its inputs.

Two intervals, chosen by coverage on planted data (docs/statistics.md, "Intervals";
``benchmarks/bench_coverage.py`` prints the comparison, tests/stats/test_coverage.py
checks it):

* **within one trained model** (one training seed): the *basic* bootstrap interval
  (Davison & Hinkley 1997, eq. 5.6; "reverse percentile") over the stratified seed
  bootstrap (rliable's: evaluation seeds resampled with replacement within each
  condition, the same draws for every observer and score). A resampled mean is noisier
  than the mean it resamples, so a rank statistic of resampled means is biased (rho
  down, top-1 failures up) and the percentile interval sits beside the estimate, not
  around the quantity; the basic interval reflects the replicates about the estimate,
  ``[2 t - q(1 - a/2), 2 t - q(a/2)]``, which removes that bias to first order. BCa
  and the bias-corrected percentile interval need the bias to be small against the
  spread (z0 near 0); here it is often larger, and both then read extreme quantiles.
* **over training seeds** (a design with several): a two-level bootstrap (training seeds
  resampled with replacement; for each draw, one evaluation-seed replicate of that
  training seed), studentized: with five training seeds the percentile interval of the
  resampled mean is too narrow (the plug-in variance and normal quantiles; Hall 1992,
  ch. 3; Hesterberg 2015), and resampling both levels counts the evaluation noise twice
  (Davison & Hinkley 1997, sec. 3.8). The bootstrap-t pivot cancels both.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95
# The one human-readable name of the rank statistics' (and every per-training-seed)
# interval: figure titles, `rank`/`proxies` help and footers, the report.
INTERVAL_LABEL = "95% basic bootstrap CI over evaluation seeds"
# ... and of a claim's interval over training and evaluation seeds together.
POOLED_LABEL = "95% two-level studentized bootstrap CI over training and evaluation seeds"
METHODS = ("basic", "percentile")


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


def t_halfwidth(values, level: float = LEVEL) -> float:
    """Student-t half-width of the mean: t_{(1+level)/2, n-1} * sd / sqrt(n) (NaN for n<2)."""

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n < 2:
        return float("nan")
    from scipy.special import stdtrit

    return float(stdtrit(n - 1, 0.5 + level / 2) * v.std(ddof=1) / np.sqrt(n))


def quantiles(replicates, level: float = LEVEL, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The (1-level)/2 and (1+level)/2 quantiles along ``axis`` (linear, as numpy.percentile
    and DuckDB's quantile_cont), non-finite replicates left out; NaN where none is left."""
    import warnings

    r = np.asarray(replicates, dtype=float)
    r = np.where(np.isfinite(r), r, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices give NaN
        lo, hi = np.nanquantile(r, [0.5 - level / 2, 0.5 + level / 2], axis=axis)
    return lo, hi


def percentile_interval(replicates, level: float = LEVEL) -> tuple[float, float]:
    """The (1-level)/2 and (1+level)/2 quantiles (linear, as numpy.percentile) of the
    finite replicates; (nan, nan) when none is finite."""
    lo, hi = quantiles(np.ravel(replicates), level)
    return float(lo), float(hi)


def basic_interval(estimate, replicates, level: float = LEVEL, axis: int = 0,
                   lower=None, upper=None) -> tuple[np.ndarray, np.ndarray]:
    """The basic bootstrap interval ``[2 t - q_hi, 2 t - q_lo]`` of estimate t (...) from
    its bootstrap replicates (R, ...) along ``axis`` (non-finite ones left out), clipped
    to the statistic's range [lower, upper] (scalars or arrays broadcasting with t; None:
    unbounded). NaN where t or every replicate is undefined."""
    t = np.asarray(estimate, dtype=float)
    q_lo, q_hi = quantiles(replicates, level, axis)
    lo, hi = 2 * t - q_hi, 2 * t - q_lo
    if lower is not None:
        lo, hi = np.fmax(lo, lower), np.fmax(hi, lower)
    if upper is not None:
        lo, hi = np.fmin(lo, upper), np.fmin(hi, upper)
    nan = ~np.isfinite(t) | ~np.isfinite(q_lo)
    return np.where(nan, np.nan, lo), np.where(nan, np.nan, hi)


def replicate_estimate(replicates, level: float = LEVEL, method: str = "basic") -> Estimate:
    """Replicate 0 is the estimate on the data; 1.. are bootstrap replicates. ``method``:
    ``basic`` (the project's) or ``percentile`` (for comparison)."""
    if method not in METHODS:
        raise ValueError(f"unknown interval method {method!r}; known: {METHODS}")
    r = np.asarray(replicates, dtype=float)
    if r.size < 2 or not np.isfinite(r[0]):
        return Estimate(float(r[0]) if r.size else float("nan"))
    if method == "percentile":
        lo, hi = percentile_interval(r[1:], level)
    else:
        lo_a, hi_a = basic_interval(r[0], r[1:], level)
        lo, hi = float(lo_a), float(hi_a)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return Estimate(float(r[0]))
    return Estimate(float(r[0]), lo, hi)


# ---------------------------------------------------------------------------- resampling
def seed_resample_counts_from(rng: np.random.Generator, n_conditions: int, n_seeds: int,
                              n_reps: int) -> np.ndarray:
    """The stratified seed bootstrap's counts (n_reps, C, S): each condition's S seeds
    drawn with replacement, rng.integers(0, S, (n_reps, C, S)), counted per (rep,
    condition). Every observer and score of a replicate shares its counts (paired)."""
    idx = rng.integers(0, n_seeds, size=(n_reps, n_conditions, n_seeds))
    flat = (np.arange(n_reps * n_conditions)[:, None] * n_seeds
            + idx.reshape(-1, n_seeds)).ravel()
    return np.bincount(flat, minlength=n_reps * n_conditions * n_seeds).reshape(
        n_reps, n_conditions, n_seeds)


def seed_bootstrap(samples, fn: Callable[[np.ndarray], np.ndarray], n_boot: int,
                   rng: np.random.Generator | int) -> np.ndarray:
    """Replicates (n_boot + 1, ...) of ``fn`` of per-(observer, condition) means over
    seeds: rep 0 on the data, reps 1.. on stratified seed resamples (per condition, the
    same draws for every observer: paired).

    samples: (O, C, S) per-seed values, or (O, S) for one condition; ``fn`` maps means
    (R, O, C) (or (R, O)) to statistics (R,) or (R, k). A seed where some observer's
    value is missing (non-finite) is left out of that condition for every observer."""
    x = np.asarray(samples, dtype=float)
    one = x.ndim == 2
    if one:
        x = x[:, None, :]
    if x.ndim != 3:
        raise ValueError(f"samples must be (O, C, S) or (O, S), got shape {x.shape}")
    ok = np.all(np.isfinite(x), axis=0)  # (C, S)
    v = np.where(ok, x, 0.0)
    _, C, S = x.shape
    counts = np.ones((1, C, S))
    if n_boot > 0 and S >= 1:
        rng = np.random.default_rng(rng)
        counts = np.concatenate([counts, seed_resample_counts_from(rng, C, S, n_boot)])
    w = counts * ok  # (R, C, S)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.einsum("ocs,rcs->roc", v, w) / w.sum(-1)[:, None, :]  # (R, O, C)
    out = np.asarray(fn(means[:, :, 0] if one else means), dtype=float)
    if out.ndim not in (1, 2) or out.shape[0] != counts.shape[0]:
        raise ValueError(f"fn gave shape {out.shape}, expected ({counts.shape[0]},) or "
                         f"({counts.shape[0]}, k)")
    return out


def bootstrap_mean_diff(a, b, n_boot: int, rng: np.random.Generator | int,
                        level: float = LEVEL) -> Estimate:
    """mean(a - b) over paired samples (seeds) and its basic bootstrap interval: the
    pairs are resampled with replacement ``n_boot`` times. Pairs where either value is
    missing (NaN) are dropped."""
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
    return replicate_estimate(np.r_[d.mean(), d[idx].mean(axis=1)], level)


# ---------------------------------------------------------------------------- two levels
def two_level_interval(replicates: Sequence, n_boot: int, rng: np.random.Generator | int,
                       level: float = LEVEL) -> Estimate:
    """A statistic's mean over training seeds with a two-level studentized bootstrap
    interval over both sources of variation.

    replicates: one array per training seed, (R_t + 1,): rep 0 the statistic on that
    seed's data, reps 1.. its evaluation-seed bootstrap replicates (non-finite ones left
    out). The estimate is the mean of the n reps 0. Replicate b draws n training seeds
    with replacement and, for each draw, one of that seed's replicates (a fresh
    evaluation-seed resample per draw), giving m*_b (their mean) and s*_b (their sample
    sd); the interval inverts the pivot Z*_b = (m*_b - m) / (s*_b / sqrt(n)):
    ``[m - z*(1 - a/2) s / sqrt(n), m - z*(a/2) s / sqrt(n)]`` with s the sample sd of
    the n estimates. n = 1 gives that seed's basic interval; n >= 2 with s = 0 gives
    [m, m]; a seed without replicates, or one whose estimate is undefined, leaves the
    interval undefined."""
    reps = [np.asarray(r, dtype=float).ravel() for r in replicates]
    if not reps or any(r.size == 0 for r in reps):
        return Estimate(float("nan"))
    est = np.array([r[0] for r in reps])
    if not np.all(np.isfinite(est)):
        return Estimate(float(np.mean(est)))
    n, m = est.size, float(est.mean())
    if n == 1:
        return replicate_estimate(reps[0], level)
    inner = [r[1:][np.isfinite(r[1:])] for r in reps]
    if any(r.size == 0 for r in inner) or n_boot <= 0:
        return Estimate(m)
    s = float(est.std(ddof=1))
    if s == 0.0:
        return Estimate(m, m, m)
    rng = np.random.default_rng(rng)
    seeds = rng.integers(0, n, size=(n_boot, n))
    pick = rng.random((n_boot, n))
    sizes = np.array([r.size for r in inner])
    flat = np.concatenate(inner)
    start = np.r_[0, np.cumsum(sizes)[:-1]]
    vals = flat[start[seeds] + np.minimum((pick * sizes[seeds]).astype(int), sizes[seeds] - 1)]
    sd = vals.std(axis=1, ddof=1)
    keep = sd > 0
    if not keep.any():
        return Estimate(m)
    z = (vals.mean(axis=1)[keep] - m) / (sd[keep] / np.sqrt(n))
    z_lo, z_hi = quantiles(z, level)
    se = s / np.sqrt(n)
    return Estimate(m, float(m - z_hi * se), float(m - z_lo * se))
