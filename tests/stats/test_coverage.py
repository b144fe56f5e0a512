"""Coverage of the project's intervals on planted data (docs/statistics.md, "Intervals").

Each test plants a quantity of known value, draws many data sets from an explicit
``numpy.random.Generator``, builds the interval exactly as wmbench does
(``wmbench.stats.intervals``) and counts how often it covers the planted value. The
counts are deterministic (fixed generators); the bands allow the Monte-Carlo error of a
few hundred data sets (about +-0.025 at 95%). ``benchmarks/bench_coverage.py`` runs the
same experiments larger and prints every method side by side.
"""

import numpy as np

from wmbench.stats.agreement import spearman
from wmbench.stats.intervals import (
    replicate_estimate,
    seed_bootstrap,
    two_level_interval,
)


def _planted_rank_world(rng, n_obs=6, C=12):
    """Population (infinite-seed) scores x and target y of n_obs observers in C conditions."""
    skill = np.linspace(0.2, 1.0, n_obs)[:, None] * rng.uniform(0.5, 2.0, C)[None]
    x = skill * np.exp(rng.normal(0, 0.2, (n_obs, C)))
    y = 0.1 + 0.6 * skill ** 0.8 * np.exp(rng.normal(0, 0.2, (n_obs, C)))
    return x, y


def _rho():
    def fn(m):  # means (..., 2 n_obs, C): offline scores, then the target
        flat = m.reshape(*m.shape[:-2], 2, -1)
        return spearman(flat[..., 0, :], flat[..., 1, :])
    return fn


def test_rank_interval_covers_the_infinite_seed_statistic():
    """A rho of noisy means is biased toward 0 and a rho of resampled means more so: the
    percentile interval sits below the planted rho, the basic interval covers it."""
    rng = np.random.default_rng(20261218)
    n_obs, C, S, n_sets, B = 6, 12, 10, 300, 200
    mx, my = _planted_rank_world(rng, n_obs, C)
    truth = float(spearman(mx.ravel(), my.ravel()))
    mu = np.concatenate([mx, my])[..., None]  # (2 O, C, 1)
    fn = _rho()
    cover = {"basic": 0, "percentile": 0}
    for _ in range(n_sets):
        shared = rng.normal(0, 1, (1, C, S))  # common random numbers across observers
        v = mu * (1 + 0.3 * (0.6 * shared + 0.8 * rng.normal(0, 1, (2 * n_obs, C, S))))
        reps = seed_bootstrap(v, fn, B, rng)
        for m in cover:
            e = replicate_estimate(reps, method=m)
            cover[m] += e.lo <= truth <= e.hi
    basic, pct = cover["basic"] / n_sets, cover["percentile"] / n_sets
    assert 0.87 <= basic <= 0.99, basic
    assert pct < basic - 0.2, (pct, basic)  # the "estimate at the edge"


def _paired_experiment(rng, effect, n_train, S, tau, sigma):
    """Per training seed: per-seed cross-track of observers A and B (O = 2, S seeds),
    A - B = effect + the training seed's random effect + skewed evaluation noise, plus a
    large seed effect both share (common random numbers)."""
    out = []
    for _ in range(n_train):
        u = rng.normal(0, tau)
        shared = rng.normal(0, 1.0, S)
        noise = sigma * (rng.standard_exponential(S) - 1.0)  # skewed, mean 0
        a = 1.0 + shared + effect + u + noise
        b = 1.0 + shared
        out.append(np.stack([a, b]))
    return out


def _pooled(samples, rng, n_inner=200, n_outer=1000):
    reps = [seed_bootstrap(x, lambda m: m[..., 0] - m[..., 1], n_inner, rng) for x in samples]
    return two_level_interval(reps, n_outer, rng), reps


def test_two_level_interval_covers_a_planted_effect_with_a_training_seed_effect():
    rng = np.random.default_rng(27)
    effect, n_sets = 0.1, 300
    cover = naive = 0
    for _ in range(n_sets):
        samples = _paired_experiment(rng, effect, 5, 30, tau=0.08, sigma=0.1)
        e, reps = _pooled(samples, rng)
        cover += e.lo <= effect <= e.hi
        # the plain (percentile) two-level bootstrap, for contrast: too narrow with 5 seeds
        inner = np.stack([r[1:] for r in reps])
        t = rng.integers(0, 5, (1000, 5))
        m = inner[t, rng.integers(0, inner.shape[1], (1000, 5))].mean(1)
        lo, hi = np.quantile(m, [0.025, 0.975])
        naive += lo <= effect <= hi
    assert 0.92 <= cover / n_sets <= 0.98, cover / n_sets
    assert naive / n_sets <= 0.91 and naive < cover - 10, (naive, cover)


def test_two_level_interval_rejects_a_null_at_its_level():
    rng = np.random.default_rng(2718)
    n_sets, rejected, one_sided = 400, 0, 0
    for _ in range(n_sets):
        samples = _paired_experiment(rng, 0.0, 5, 30, tau=0.05, sigma=0.15)
        e, _ = _pooled(samples, rng)
        rejected += e.excludes_zero() != 0
        one_sided += e.excludes_zero() == 1  # a "holds" verdict for a null claim
    assert 0.02 <= rejected / n_sets <= 0.09, rejected / n_sets
    assert one_sided / n_sets <= 0.05, one_sided / n_sets


def test_two_level_interval_with_evaluation_noise_only():
    """No training-seed effect: the interval still covers, and it is about as wide as the
    Student-t interval over the training seeds' estimates (each holding its evaluation
    noise once); resampling both levels without the pivot would count that noise twice."""
    from scipy.stats import t as student

    rng = np.random.default_rng(5)
    n_sets, cover, width_ratio = 300, 0, []
    for _ in range(n_sets):
        samples = _paired_experiment(rng, 0.1, 5, 30, tau=0.0, sigma=0.2)
        e, _ = _pooled(samples, rng)
        cover += e.lo <= 0.1 <= e.hi
        est = np.array([(x[0] - x[1]).mean() for x in samples])
        width_ratio.append((e.hi - e.lo) / (2 * student.ppf(0.975, 4) * est.std(ddof=1)
                                            / np.sqrt(5)))
    assert 0.92 <= cover / n_sets <= 0.985, cover / n_sets
    assert 0.8 < np.median(width_ratio) < 1.2, np.median(width_ratio)
