"""The proxy leaderboard's figures (wmbench.report.proxy_figures) on a synthetic result."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from wmbench.report.proxy_figures import family, heldout_plot, interval_plot
from wmbench.stats.proxies import ProxyOptions, SeedScores, evaluate_proxies


def _result(splits=20):
    rng = np.random.default_rng(0)
    y = rng.lognormal(size=(4, 8, 3))
    names = ["replay_pos", "rollout_pos_H20_kinf", "policy_pos_H20_k5", "far_off"]
    sig = [0.2, 0.5, 0.1, 5.0]
    scores = [SeedScores(n, y * rng.lognormal(sigma=s, size=y.shape))
              for n, s in zip(names, sig, strict=True)]
    return evaluate_proxies(scores, SeedScores("closedloop_ct", y),
                            [f"o{i}" for i in range(4)], [f"c{j}" for j in range(8)],
                            ProxyOptions(seed_bootstrap=100, splits=splits,
                                         baseline="replay_pos"),
                            rng=np.random.default_rng(1), split_rng=np.random.default_rng(2))


def test_interval_plot_one_row_per_score_best_on_top():
    res = _result()
    fig = interval_plot(res)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    ticks = fig.axes[0].get_yticklabels()
    top_down = [t.get_text() for t in sorted(ticks, key=lambda t: -t.get_position()[1])]
    assert top_down == [res.scores[m] for m in res.order]  # the best is the top row
    fig = interval_plot(res, stats=("rho", "pairwise_acc", "regret_cvar"), top=2)
    assert len(fig.axes) == 3 and len(fig.axes[0].get_yticklabels()) == 2
    with pytest.raises(ValueError):
        interval_plot(res, stats=("auc",))


def test_heldout_plot_needs_splits():
    assert isinstance(heldout_plot(_result()), Figure)
    with pytest.raises(ValueError, match="held-out"):
        heldout_plot(_result(splits=0))
    assert [family(n) for n in ("replay_lat", "rollout_pos_H5_k1", "policy_pos_H20", "x")] \
        == ["replay", "rollout", "policy", "other"]


def test_condition_regret_matches_the_statistics():
    """The per-condition regret a profile is drawn from averages to the leaderboard's mean
    regret (on the data and in every seed resample), and its share of zeros is top-1
    accuracy."""
    res = _result()
    i_mean, i_acc = res.statistics.index("regret_mean"), res.statistics.index("top1_acc")
    assert res.regret.shape == (4, 8) and res.regret_replicates.shape == (100, 4, 8)
    np.testing.assert_allclose(res.regret.mean(-1), res.point[:, i_mean], atol=1e-12)
    np.testing.assert_allclose((res.regret == 0).mean(-1), res.point[:, i_acc], atol=1e-12)
    np.testing.assert_allclose(res.regret_replicates.mean(-1), res.replicates[:, :, i_mean],
                               atol=1e-12)


def test_performance_profile_and_aggregate_view():
    from wmbench.report.proxy_figures import AGGREGATES, performance_profile

    res = _result()
    fig = performance_profile(res, top=2)
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.lines]
    best = [res.scores[m] for m in res.order[:2]]
    assert [lb.removesuffix(" (baseline)") for lb in labels[:2]] == best
    assert sum(lb.endswith(" (baseline)") for lb in labels) == 1
    # a profile: non-decreasing from top-1 accuracy at tau = 0 to 1 at the largest regret
    first = ax.lines[0].get_ydata()
    m = res.order[0]
    assert first[0] == pytest.approx((res.regret[m] == 0).mean())
    assert np.all(np.diff(first) >= 0) and first[-1] == 1.0
    assert len(ax.collections) == len(labels)  # one band each
    assert len({(ln.get_linestyle(), ln.get_marker()) for ln in ax.lines}) == len(labels)
    agg = interval_plot(res, stats=AGGREGATES)
    assert [a.get_xlabel() for a in agg.axes] == [
        "median regret (m)", "mean regret (m)", "CVaR-20% regret (m)", "top-1 accuracy"]
