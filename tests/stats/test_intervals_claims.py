"""Interval estimates and claim verdicts: pure functions, checked by hand and by
simulation."""

import numpy as np
import pytest
from scipy import stats

from wmbench.report.claims import FAILS, HOLDS, OPEN, ClaimResult, ClaimSpec, Measured, verdict
from wmbench.stats.intervals import (
    Estimate,
    basic_interval,
    bootstrap_mean_diff,
    percentile_interval,
    replicate_estimate,
    seed_bootstrap,
    seed_resample_counts_from,
    t_halfwidth,
    two_level_interval,
)


def test_t_halfwidth_by_hand():
    v = [1.0, 2.0, 3.0, 4.0]
    sd = np.std(v, ddof=1)
    assert t_halfwidth(v) == pytest.approx(stats.t.ppf(0.975, 3) * sd / 2)
    assert np.isnan(t_halfwidth([1.0]))
    assert t_halfwidth([1.0, np.nan, 3.0]) == pytest.approx(stats.t.ppf(0.975, 1) * np.sqrt(2)
                                                            / np.sqrt(2))


def test_t_interval_covers_at_its_level():
    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 2.0, size=(4000, 10))
    hw = np.array([t_halfwidth(r) for r in x])
    cover = np.mean(np.abs(x.mean(axis=1) - 5.0) <= hw)
    assert 0.94 < cover < 0.96  # 1.96 * sd / sqrt(n) would cover about 92% at n = 10


def test_percentile_and_basic_intervals_by_hand():
    assert percentile_interval(np.arange(101.0)) == pytest.approx((2.5, 97.5))
    assert np.isnan(percentile_interval([np.nan])[0])
    # basic: the replicates reflected about the estimate, [2t - q97.5, 2t - q2.5]
    e = replicate_estimate(np.r_[7.0, np.arange(101.0)])
    assert (e.value, e.lo, e.hi) == pytest.approx((7.0, 14 - 97.5, 14 - 2.5))
    p = replicate_estimate(np.r_[7.0, np.arange(101.0)], method="percentile")
    assert (p.lo, p.hi) == pytest.approx((2.5, 97.5))
    assert replicate_estimate([3.0]) == Estimate(3.0)
    assert replicate_estimate([np.nan, 1.0, 2.0]).lo is None
    # replicates biased below the estimate move the interval above it
    lo, hi = basic_interval(0.9, np.linspace(0.80, 0.89, 101))
    assert 0.9 < lo < hi
    # clipped to the statistic's range, elementwise, NaN bounds meaning none
    lo, hi = basic_interval(np.array([0.99, 0.5]), np.array([[0.5, 0.4], [0.7, 0.6]]),
                            lower=np.array([-1.0, np.nan]), upper=np.array([1.0, np.nan]))
    # column 0: [1.98 - 0.695, 1.98 - 0.505] clipped to 1; column 1: [1 - 0.595, 1 - 0.405]
    assert lo == pytest.approx([1.0, 0.405]) and hi == pytest.approx([1.0, 0.595])
    with pytest.raises(ValueError):
        replicate_estimate([1.0, 2.0], method="bca")


def test_bootstrap_mean_diff_is_paired_and_seeded():
    rng = np.random.default_rng(1)
    base = rng.normal(0, 10, 50)  # large shared seed effect, small paired difference
    a, b = base + 0.5 + rng.normal(0, 0.1, 50), base
    e = bootstrap_mean_diff(a, b, 2000, 3)
    assert e.value == pytest.approx(np.mean(a - b))
    assert 0.4 < e.lo < e.value < e.hi < 0.6  # pairing removes the seed effect
    assert bootstrap_mean_diff(a, b, 2000, 3) == e
    assert bootstrap_mean_diff(a, b, 2000, 4) != e
    with pytest.raises(ValueError):
        bootstrap_mean_diff(a, b[:3], 10, 0)


def test_seed_bootstrap_is_paired_stratified_and_seeded():
    x = np.array([[1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 2.0, 3.0]])  # row 0 - row 1 == 1 always
    r = seed_bootstrap(x, lambda m: m[..., 0] - m[..., 1], 500, 0)
    assert r.shape == (501,) and np.all(r == 1.0)  # paired: the same draws for every row
    x[1, 2] = np.nan  # the seed is dropped from every row
    r = seed_bootstrap(x, lambda m: m[..., 0], 100, 0)
    assert r[0] == pytest.approx(np.mean([1.0, 2.0, 4.0]))
    # (O, C, S): resampled within each condition with seed_resample_counts_from's draws
    rng = np.random.default_rng(4)
    v = rng.normal(size=(3, 2, 5))
    r = seed_bootstrap(v, lambda m: m[..., 0, 1] - m[..., 2, 0], 20, np.random.default_rng(9))
    cnt = seed_resample_counts_from(np.random.default_rng(9), 2, 5, 20)
    want = (cnt[:, 1] @ v[0, 1] - cnt[:, 0] @ v[2, 0]) / 5
    assert r[1:] == pytest.approx(want) and r[0] == pytest.approx(v[0, 1].mean() - v[2, 0].mean())
    with pytest.raises(ValueError):
        seed_bootstrap(np.zeros(3), lambda m: m, 10, 0)


def test_two_level_interval_by_hand():
    rng = np.random.default_rng(0)
    one = np.r_[0.5, rng.normal(0.5, 0.1, 200)]
    assert two_level_interval([one], 100, 0) == replicate_estimate(one)  # one training seed
    reps = [np.r_[v, rng.normal(v, 0.05, 300)] for v in (0.2, 0.4, 0.3, 0.5, 0.35)]
    e = two_level_interval(reps, 2000, 1)
    assert e.value == pytest.approx(np.mean([0.2, 0.4, 0.3, 0.5, 0.35]))
    assert e.lo < e.value < e.hi and e.lo > 0.15 and e.hi < 0.6
    assert two_level_interval(reps, 2000, 1) == e  # a function of its generator
    same = [np.r_[1.0, np.full(10, 1.0)]] * 3
    assert two_level_interval(same, 100, 0) == Estimate(1.0, 1.0, 1.0)
    assert two_level_interval([np.r_[1.0], np.r_[2.0]], 100, 0) == Estimate(1.5)
    assert np.isnan(two_level_interval([], 10, 0).value)


@pytest.mark.parametrize("est,kind,want", [
    (Estimate(1, 0.5, 2), "positive", HOLDS),
    (Estimate(0.2, -0.1, 0.4), "positive", OPEN),
    (Estimate(-1, -2, -0.5), "positive", FAILS),
    (Estimate(1, None, None), "positive", OPEN),
    (Estimate(-0.1, -0.3, 0.2), "no_gain", HOLDS),
    (Estimate(-0.5, -0.9, -0.1), "no_gain", FAILS),
    (Estimate(0.3), "exact", HOLDS),
    (Estimate(-0.3), "exact", FAILS),
    (Estimate(float("nan")), "exact", OPEN),
])
def test_verdict(est, kind, want):
    assert verdict(est, kind) == want


def test_verdict_unknown_kind():
    with pytest.raises(ValueError):
        verdict(Estimate(1.0), "maybe")


def _result(values, kind="positive", noise=0.05):
    rng = np.random.default_rng(3)
    spec = ClaimSpec("c", "a claim", "-", "stat", lambda d: None, kind)
    res = ClaimResult(spec, "robust")
    for ts, v in enumerate(values):
        res.measured[ts] = Measured(np.r_[v, rng.normal(v, noise, 400)], f"seed {ts}")
    return res


def test_claim_result_pools_training_seeds_and_counts_agreement():
    res = _result([0.3, 0.35, 0.25, 0.32, 0.28])
    assert res.verdict == HOLDS and res.agreeing == 5
    assert res.pooled.value == pytest.approx(0.3) and res.pooled.lo > 0
    assert set(res.seed_verdicts.values()) == {HOLDS}
    # one unstable training seed: the seeds disagree, the pooled interval decides
    res = _result([0.3, 0.35, -0.6, 0.32, 0.28])
    assert res.seed_verdicts[2] == FAILS and res.verdict == OPEN
    assert res.agreeing == 0  # no seed alone is "not resolved": each interval is narrow
    res = _result([-0.3, -0.35, -0.25, -0.32, -0.28], "no_gain")
    assert res.verdict == FAILS and res.agreeing == 5
    res = _result([0.049] * 3, "exact")
    assert res.verdict == HOLDS and res.pooled == Estimate(pytest.approx(0.049))
    assert all(e.lo is None for e in res.estimates.values())


def test_summary_sql_uses_student_t(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from wmbench.stats.summary import summarize

    v = [0.1, 0.4, 0.2, 0.7, 0.3]
    f = tmp_path / "runs.parquet"
    pq.write_table(pa.table({"observer": ["a"] * 5, "condition": ["c"] * 5,
                             "seed": list(range(5)), "ct_rmse_m": v}), f)
    (r,) = summarize([str(f)], ["a"], ["c"], ["ct_rmse_m"]).to_pylist()
    assert r["n"] == 5 and r["mean"] == pytest.approx(np.mean(v))
    assert r["ci95"] == pytest.approx(t_halfwidth(v), rel=1e-12)
