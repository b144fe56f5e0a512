"""Paired bootstrap, sign-flip test and seed bootstrap against numpy on the same resamples."""

import itertools
import math

import numpy as np
import pytest
from rank_testdata import close, names, rank_arrays, ref_selection, ref_stats

from wmbench.stats.rank import (
    RankOptions,
    bootstrap_indices,
    seed_resample_counts,
    signflip_signs,
)
from wmbench.stats.statistics import BUILTIN as STATISTICS


def two_metrics(rng, n_obs=4, C=12, S=1, shift=0.0, noise=0.1):
    """x_a, x_b, y (n_obs, C, S): two noisy copies of y; B has ``shift`` more noise."""
    y = rng.lognormal(size=(n_obs, C, S))
    a = y * rng.lognormal(sigma=noise, size=y.shape)
    b = y * rng.lognormal(sigma=noise + shift, size=y.shape)
    return a, b, y


def regret_diff(a, b, y):
    ra = ref_selection(a.mean(-1), y.mean(-1))["regret"]
    rb = ref_selection(b.mean(-1), y.mean(-1))["regret"]
    return ra - rb


def ref_signflip(d, signs):
    obs = d.mean()
    m = (signs * d).mean(1)
    return (1 + np.sum(np.abs(m) >= abs(obs) * (1 - 1e-9))) / (len(m) + 1)


@pytest.mark.parametrize("boot_seed", [0, 7])
def test_bootstrap_and_signflip_match_numpy_on_the_same_resamples(tmp_path, boot_seed):
    rng = np.random.default_rng(11)
    a, b, y = two_metrics(rng, C=16, shift=1.0, noise=0.5)
    assert len(np.unique(regret_diff(a, b, y))) >= 6  # a spread the percentiles resolve
    opts = RankOptions(compare="replay_head", boot=3000, perm=3000, boot_seed=boot_seed)
    r = rank_arrays(tmp_path, {"replay_pos": a, "replay_head": b}, y, opts)
    s = r.summary.to_pylist()[0]
    d = regret_diff(a, b, y)
    C = d.size
    idx = bootstrap_indices(C, 3000, boot_seed)
    lo, hi = np.percentile(d[idx].mean(1), [2.5, 97.5])
    assert s["diff_regret_mean"] == pytest.approx(d.mean(), abs=1e-12)
    assert s["diff_lo"] == pytest.approx(lo, abs=1e-12)
    assert s["diff_hi"] == pytest.approx(hi, abs=1e-12)
    assert s["n_boot"] == 3000 and s["n_perm"] == 3000
    assert s["p_signflip"] == pytest.approx(ref_signflip(d, signflip_signs(C, 3000, boot_seed)))
    assert r.summary.to_pylist()[1]["diff_regret_mean"] is None  # B against itself: no row


def test_signflip_p_is_near_the_exact_permutation_p(tmp_path):
    """Random null-ish differences: the Monte-Carlo p is within 4 sd of the exact one."""
    rng = np.random.default_rng(2)
    a, b, y = two_metrics(rng, n_obs=3, C=12, noise=1.0)
    d = regret_diff(a, b, y)
    assert np.count_nonzero(d) >= 3
    flips = np.array(list(itertools.product([-1, 1], repeat=d.size)))
    exact = np.mean(np.abs((flips * d).mean(1)) >= abs(d.mean()) * (1 - 1e-9))
    r = rank_arrays(tmp_path, {"replay_pos": a, "replay_head": b}, y,
                    RankOptions(compare="replay_head", boot=1000, perm=10_000))
    p = r.summary.to_pylist()[0]["p_signflip"]
    assert abs(p - exact) < 4 * math.sqrt(exact * (1 - exact) / 10_000) + 1e-4
    assert p > 0.05  # no real difference: not a small p


def test_clear_difference_gives_the_smallest_p_and_an_interval_off_zero(tmp_path):
    C = 24
    y = np.stack([np.ones(C), np.full(C, 2.0)])[:, :, None]
    good = y.copy()  # always picks o0: regret 0
    bad = y[::-1].copy() + np.linspace(0, 1, C)[None, :, None]  # always picks o1
    r = rank_arrays(tmp_path, {"replay_pos": good, "replay_head": bad}, y,
                    RankOptions(compare="replay_head", boot=2000, perm=10_000))
    s = r.summary.to_pylist()[0]
    assert s["diff_regret_mean"] == pytest.approx(-1.0)
    assert s["p_signflip"] == pytest.approx(1 / 10_001)
    assert s["diff_hi"] < 0


def test_exactly_null_difference_gives_p_one(tmp_path):
    rng = np.random.default_rng(4)
    a, _, y = two_metrics(rng)
    r = rank_arrays(tmp_path, {"replay_pos": a, "replay_head": a * 2}, y,
                    RankOptions(compare="replay_head", boot=500, perm=500))
    s = r.summary.to_pylist()[0]
    assert s["diff_regret_mean"] == 0 and s["p_signflip"] == 1.0
    assert s["diff_lo"] == 0 == s["diff_hi"]


def test_resample_generators_are_documented_numpy_calls():
    assert np.array_equal(bootstrap_indices(24, 5, 3),
                          np.random.default_rng(3).integers(0, 24, size=(5, 24)))
    sg = signflip_signs(24, 100, 3)
    assert set(np.unique(sg)) == {-1, 1} and sg.shape == (100, 24)
    cnt = seed_resample_counts(6, 10, 50, 3)
    assert cnt.shape == (50, 6, 10) and (cnt.sum(-1) == 10).all()
    idx = np.random.default_rng([3, 2]).integers(0, 10, size=(50, 6, 10))
    assert np.array_equal(cnt[7, 2], np.bincount(idx[7, 2], minlength=10))


# each statistic's range, written out here (the table's own bounds are what is tested)
RANGES = {"rho": (-1, 1), "rho_cond_median": (-1, 1), "rho_cond_min": (-1, 1),
          "pairwise_acc": (0, 1), "top1_acc": (0, 1), "regret_mean": (0, np.inf),
          "regret_median": (0, np.inf), "regret_max": (0, np.inf), "regret_cvar": (0, np.inf)}


def basic(t, vals, stat=None, n_conditions=None):
    """The basic bootstrap interval [2t - q97.5, 2t - q2.5], clipped to the range."""
    q_lo, q_hi = np.percentile(vals, [2.5, 97.5])
    lo, hi = 2 * t - q_hi, 2 * t - q_lo
    a, b = (0, n_conditions) if stat == "top1_failures" else RANGES.get(stat, (-np.inf, np.inf))
    return float(np.clip(lo, a, b)), float(np.clip(hi, a, b))


def test_seed_bootstrap_matches_numpy(tmp_path):
    """Every statistic's seed-bootstrap interval, recomputed in numpy from the same counts."""
    rng = np.random.default_rng(8)
    n_obs, C, S, N = 4, 5, 4, 60
    y = rng.lognormal(size=(n_obs, C, S))
    x = y * rng.lognormal(sigma=0.4, size=y.shape)
    b = y * rng.lognormal(sigma=0.8, size=y.shape)
    opts = RankOptions(seed_bootstrap=N, boot_seed=5, compare="replay_head", boot=100, perm=100)
    r = rank_arrays(tmp_path, {"replay_pos": x, "replay_head": b}, y, opts)
    s = r.summary.to_pylist()[0]
    cnt = seed_resample_counts(C, S, N, 5)  # (N, C, S)

    def rescore(v):
        return np.einsum("ncs,ocs->noc", cnt, v) / S

    xs, bs, ys = rescore(x), rescore(b), rescore(y)
    reps = [ref_stats(xs[i], ys[i]) for i in range(N)]
    # the point estimates are the data's, untouched by the resamples
    want = ref_stats(x.mean(-1), y.mean(-1))
    assert all(close(s[k], want[k]) for k in STATISTICS)
    clipped = 0
    for stat in STATISTICS:
        vals = [rp[stat] for rp in reps if rp[stat] is not None]
        lo, hi = basic(want[stat], vals, stat, C)
        assert close(s[f"{stat}_lo"], lo), (stat, s[f"{stat}_lo"], lo)
        assert close(s[f"{stat}_hi"], hi), (stat, s[f"{stat}_hi"], hi)
        raw = basic(want[stat], vals)
        clipped += raw != (lo, hi)
    assert clipped  # some interval reached past its statistic's range and was clipped
    d0 = want["regret_mean"] - ref_stats(b.mean(-1), y.mean(-1))["regret_mean"]
    diff = [ref_stats(xs[i], ys[i])["regret_mean"] - ref_stats(bs[i], ys[i])["regret_mean"]
            for i in range(N)]
    lo, hi = basic(d0, diff)  # a difference is not clipped
    assert close(s["diff_regret_mean_seed_lo"], lo)
    assert close(s["diff_regret_mean_seed_hi"], hi)


def test_seed_bootstrap_keeps_the_pairing_of_metric_and_target(tmp_path):
    """A metric identical to the target agrees perfectly in every seed resample."""
    rng = np.random.default_rng(1)
    y = rng.lognormal(size=(3, 4, 5))
    r = rank_arrays(tmp_path, {"closedloop_pos": y}, y, RankOptions(seed_bootstrap=50))
    s = r.summary.to_pylist()[0]
    assert s["rho_lo"] == pytest.approx(1) and s["top1_failures_hi"] == 0
    assert s["regret_max_hi"] == 0


def test_seed_bootstrap_of_rollout_scores_uses_fork_weights(tmp_path):
    from rank_testdata import write_rollout, write_runs

    from wmbench.runs.kinds import get_metric
    from wmbench.stats.rank import ScoreInput, compute_rank

    rng = np.random.default_rng(6)
    n_obs, C, S, H, N = 3, 4, 3, 2, 40
    mse = rng.lognormal(size=(n_obs, C, S, H))
    forks = rng.integers(1, 5, size=(n_obs, C, S))
    y = rng.lognormal(size=(n_obs, C, S))
    obs, conds = names(n_obs, C)
    m = ScoreInput(get_metric("rollout_pospool_H2_kinf"),
                   (write_rollout(tmp_path / "ro.parquet", mse, forks, H),))
    t = ScoreInput(get_metric("closedloop_ct"),
                   (write_runs(tmp_path / "cl.parquet", "closedloop_ct", y),))
    r = compute_rank([m], t, obs, conds, S, RankOptions(seed_bootstrap=N, boot_seed=2))
    s = r.summary.to_pylist()[0]
    cnt = seed_resample_counts(C, S, N, 2)
    w = cnt[:, None] * forks[None]  # (N, n_obs, C, S)
    xs = np.sqrt((w * mse[None, ..., -1]).sum(-1) / w.sum(-1))
    ys = np.einsum("ncs,ocs->noc", cnt, y) / S
    x0 = np.sqrt((forks * mse[..., -1]).sum(-1) / forks.sum(-1))
    rho = ref_stats(x0, y.mean(-1))["rho"]
    assert close(s["rho"], rho)
    lo, hi = basic(rho, [ref_stats(xs[i], ys[i])["rho"] for i in range(N)], "rho")
    assert close(s["rho_lo"], lo) and close(s["rho_hi"], hi)
    # the paper's score: each seed's RMSE at H, averaged over (resampled) seeds
    m = ScoreInput(get_metric("rollout_pos_H2_kinf"), m.files)
    r = compute_rank([m], t, obs, conds, S, RankOptions(seed_bootstrap=N, boot_seed=2))
    s = r.summary.to_pylist()[0]
    xs = np.einsum("ncs,ocs->noc", cnt, np.sqrt(mse[..., -1])) / S
    rho = ref_stats(np.sqrt(mse[..., -1]).mean(-1), y.mean(-1))["rho"]
    assert close(s["rho"], rho)
    lo, hi = basic(rho, [ref_stats(xs[i], ys[i])["rho"] for i in range(N)], "rho")
    assert close(s["rho_lo"], lo) and close(s["rho_hi"], hi)
