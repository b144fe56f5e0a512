"""Which offline score should I trust? Every score against one closed-loop target.

A pure library function in the style of rliable: arrays in, a typed result out, no I/O,
the randomness from explicit ``numpy.random.Generator`` objects::

    res = evaluate_proxies(scores, target, observers, conditions, ProxyOptions(),
                           rng=np.random.default_rng([0, 2]),
                           split_rng=np.random.default_rng(0))
    res.rows()[0]            # the best score by the criterion, with its intervals
    res.heldout.summary()    # does choosing by that criterion generalize?

For each offline score (lower is better, like the target):

* every statistic of ``wmbench rank`` (Spearman rho, per-condition rho, pairwise
  accuracy, top-1 failures, mean / median / max / CVaR regret; wmbench.stats.agreement,
  the numpy twin of the rank SQL) on the data, and its seed-bootstrap interval: per
  condition the evaluation seeds are resampled with replacement, the same draws for
  every score and the target (``intervals.seed_resample_counts_from``; with
  ``default_rng([boot_seed, 2])`` they are exactly ``wmbench rank --seed-bootstrap``'s);
* its paired difference to a baseline score on the criterion, with the interval over the
  same resamples and the share of resamples in which it beats the baseline;
* held-out selection: ``splits`` times, the conditions are split in half at random
  (``split_rng``); on the first half ("select") the score best by the criterion is
  chosen (ties: the first listed), on the other half ("evaluate") every statistic of
  the chosen score is recorded. The selection never sees the evaluation half.

Formulas and choices: docs/statistics.md, "Proxy leaderboard".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from wmbench.errors import WmbenchError
from wmbench.stats import statistics as statistic_table
from wmbench.stats.agreement import Agreement, agreement, better
from wmbench.stats.intervals import basic_interval, seed_resample_counts_from

AGGREGATIONS = ("mean", "rms")
MAX_SPLITS = 100_000
MAX_SEED_BOOTSTRAP = 100_000
# Rows of the seed bootstrap processed at once (bounds the pairwise temporaries).
_CELLS_PER_CHUNK = 1 << 19


@dataclass(frozen=True)
class SeedScores:
    """One score's per-seed values. O observers, C conditions, S seeds, P steps.

    values (O, C, S) or (O, C, S, P): per-run values (agg ``mean``) or per-run MSEs
    (agg ``rms``), with P the rollout steps averaged (1 for a step-H score);
    weights: same shape (fork counts for ``rms``), None = 1. Non-finite values are
    left out (weight 0), as the rank SQL drops them. The score of an (observer,
    condition) is, with c_s the times seed s counts (1 on the data):

        m_p = sum_s c_s w_sp v_sp / sum_s c_s w_sp,   score = mean_p f(m_p),

    f the identity (``mean``) or the square root (``rms``), scores.sql's rule.
    """

    name: str
    values: np.ndarray
    weights: np.ndarray | None = None
    agg: str = "mean"

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.ndim == 3:
            v = v[..., None]
        if v.ndim != 4:
            raise ValueError(f"{self.name}: values must be (O, C, S) or (O, C, S, P), "
                             f"got {np.shape(self.values)}")
        w = np.ones_like(v) if self.weights is None else np.asarray(self.weights, float)
        if w.ndim == 3:
            w = w[..., None]
        w = np.broadcast_to(w, v.shape)
        if self.agg not in AGGREGATIONS:
            raise ValueError(f"{self.name}: agg must be one of {AGGREGATIONS}, got {self.agg!r}")
        ok = np.isfinite(v) & np.isfinite(w)
        object.__setattr__(self, "values", np.where(ok, v, 0.0))
        object.__setattr__(self, "weights", np.where(ok, w, 0.0))

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.values.shape[:3]

    def score(self, counts: np.ndarray) -> np.ndarray:
        """Scores (R, O, C) under seed counts (R, C, S); NaN where no finite seed counts."""
        wv = self.weights * self.values
        num = np.einsum("rcs,ocsp->rocp", counts, wv, optimize=True)
        den = np.einsum("rcs,ocsp->rocp", counts, self.weights, optimize=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
        if self.agg == "rms":
            m = np.sqrt(m)
        return m.mean(-1)

    def finite_seeds(self) -> np.ndarray:
        """(O, C) seeds with at least one finite value."""
        return (self.weights > 0).any(-1).sum(-1)


@dataclass(frozen=True)
class ProxyOptions:
    """What to compute. ``criterion``: the statistic that sorts the leaderboard and
    chooses on the selection half (higher rho is better, lower regret is better; see
    wmbench.stats.statistics); ``baseline``: the score the paired differences are taken
    against (None: no differences)."""

    seed_bootstrap: int = 1000
    splits: int = 200
    criterion: str = "rho"
    baseline: str | None = None
    cvar_pct: int = 20

    def __post_init__(self) -> None:
        if not 0 <= self.seed_bootstrap <= MAX_SEED_BOOTSTRAP:
            raise WmbenchError(f"--seed-bootstrap must be in 0..{MAX_SEED_BOOTSTRAP}, got "
                               f"{self.seed_bootstrap}")
        if not 0 <= self.splits <= MAX_SPLITS:
            raise WmbenchError(f"--splits must be in 0..{MAX_SPLITS}, got {self.splits}")
        if self.criterion not in statistic_table.names():
            raise WmbenchError(f"--sort: unknown criterion {self.criterion!r}; known: "
                               f"{', '.join(statistic_table.names())}")
        if not 1 <= self.cvar_pct <= 100:
            raise WmbenchError(f"CVaR percent must be in 1..100, got {self.cvar_pct}")


@dataclass(frozen=True)
class Estimate:
    """A statistic on the data with its 95% interval (None without one)."""

    value: float | None
    lo: float | None = None
    hi: float | None = None


@dataclass(frozen=True)
class ScoreSummary:
    """One leaderboard row: every statistic (``stats``, also as attributes: ``row.rho``)
    with its seed-bootstrap interval."""

    score: str
    place: int  # 1 = best by the criterion
    stats: dict[str, Estimate]
    n_choice_tied: int
    n_rho_cond: int
    vs_baseline: Estimate | None  # criterion(score) - criterion(baseline), paired
    p_better: float | None  # share of seed resamples where it beats the baseline
    chosen_share: float | None  # held out: share of splits that choose it
    heldout: Estimate | None  # held out: its criterion on the evaluation halves

    def __getattr__(self, name: str) -> Estimate:
        stats = self.__dict__.get("stats", {})
        if name in stats:
            return stats[name]
        raise AttributeError(name)


@dataclass(frozen=True)
class HeldOutSummary:
    """What choosing by the criterion on half the conditions gives on the other half.

    chosen: every statistic of the chosen score on the evaluation half (mean over
    splits; lo / hi: the 2.5% and 97.5% quantiles over splits); baseline: the same for
    always using the baseline; oracle: the best score on each evaluation half
    (hindsight, the most any choice could give); optimism: how much better the chosen
    score's criterion is on its selection half than on the evaluation half (mean over
    splits; positive: the choice looked better than it turned out).
    """

    criterion: str
    n_splits: int
    select_size: int
    eval_size: int
    chosen: dict[str, Estimate]
    baseline: dict[str, Estimate] | None
    oracle: Estimate
    optimism: float
    share_tied: float  # splits whose selection half had a tie for the best criterion
    share_not_worse: float | None  # splits where the chosen is at least the baseline
    most_chosen: str
    most_chosen_share: float


@dataclass(frozen=True)
class HeldOut:
    """Held-out selection over ``n_splits`` random halves of the conditions. M scores.

    select (N, C // 2) and evaluate (N, C - C // 2): condition indices (sorted) of the
    halves; select_stats / eval_stats (N, M, statistics): every score's
    statistics on each half; chosen (N,): the score chosen on the selection half.
    """

    criterion: str
    scores: tuple[str, ...]
    select: np.ndarray
    evaluate: np.ndarray
    select_stats: np.ndarray
    eval_stats: np.ndarray
    chosen: np.ndarray
    tied: np.ndarray
    baseline: int | None = None
    statistics: tuple[str, ...] = ()  # the order of the last axis of the *_stats arrays

    def __post_init__(self) -> None:
        if not self.statistics:
            object.__setattr__(self, "statistics", statistic_table.names())

    @property
    def n_splits(self) -> int:
        return int(self.chosen.size)

    def chosen_share(self) -> np.ndarray:
        """(M,) the share of splits that choose each score."""
        return np.bincount(self.chosen, minlength=len(self.scores)) / max(self.n_splits, 1)

    def chosen_eval(self) -> np.ndarray:
        """(N, statistics) the chosen score's statistics on each evaluation half."""
        return self.eval_stats[np.arange(self.n_splits), self.chosen]

    def summary(self) -> HeldOutSummary:
        ci = self.statistics.index(self.criterion)
        ch = self.chosen_eval()
        chosen = {s: _over_splits(ch[:, i]) for i, s in enumerate(self.statistics)}
        base = None
        not_worse = None
        if self.baseline is not None:
            b = self.eval_stats[:, self.baseline]
            base = {s: _over_splits(b[:, i]) for i, s in enumerate(self.statistics)}
            sign = 1.0 if better(self.criterion) == "higher" else -1.0
            diff = sign * (ch[:, ci] - b[:, ci])
            not_worse = float(np.mean(np.nan_to_num(diff, nan=0.0) >= 0))
        ev = self.eval_stats[:, :, ci]
        best = _best(ev, self.criterion)
        oracle = _over_splits(ev[np.arange(self.n_splits), best])
        sel = self.select_stats[np.arange(self.n_splits), self.chosen, ci]
        sign = 1.0 if better(self.criterion) == "higher" else -1.0
        share = self.chosen_share()
        top = int(np.argmax(share))
        return HeldOutSummary(
            criterion=self.criterion, n_splits=self.n_splits,
            select_size=int(self.select.shape[1]), eval_size=int(self.evaluate.shape[1]),
            chosen=chosen, baseline=base, oracle=oracle,
            optimism=_f(np.nanmean(sign * (sel - ch[:, ci]))),
            share_tied=float(self.tied.mean()),
            share_not_worse=not_worse, most_chosen=self.scores[top],
            most_chosen_share=float(share[top]))


@dataclass(frozen=True)
class ProxyResult:
    """The leaderboard. M scores, R seed resamples, statistics in ``statistics`` order.

    point (M, n_stat): on the data; replicates (R, M, n_stat) or None: per seed
    resample; lo / hi (M, n_stat): 2.5% / 97.5% quantiles over the replicates (NaN
    without); order: score indices best first by the criterion (stable: ties keep the
    listed order).
    """

    scores: tuple[str, ...]
    target: str
    observers: tuple[str, ...]
    conditions: tuple[str, ...]
    n_seeds: int
    options: ProxyOptions
    point: np.ndarray
    replicates: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray
    n_choice_tied: np.ndarray
    n_rho_cond: np.ndarray
    cvar_k: int
    heldout: HeldOut | None
    order: np.ndarray = field(default=None)  # type: ignore[assignment]
    statistics: tuple[str, ...] = ()  # the order of the last axis of point, lo, hi, ...
    # per condition, the selection regret of picking by each score: (M, C) on the data,
    # (R, M, C) per seed resample (performance profiles); None where not computed
    regret: np.ndarray | None = None
    regret_replicates: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.statistics:
            object.__setattr__(self, "statistics", statistic_table.names())
        if self.order is None:
            ci = self.statistics.index(self.options.criterion)
            v = self.point[:, ci]
            key = -v if better(self.options.criterion) == "higher" else v
            key = np.where(np.isnan(key), np.inf, key)  # undefined: last
            object.__setattr__(self, "order", np.argsort(key, kind="stable"))

    def index(self, name: str) -> int:
        try:
            return self.scores.index(name)
        except ValueError:
            raise KeyError(name) from None

    def statistic(self, stat: str) -> np.ndarray:
        """(M,) a statistic on the data, in the listed score order."""
        return self.point[:, self.statistics.index(stat)]

    def vs_baseline(self, stat: str | None = None) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray, np.ndarray] | None:
        """(diff, lo, hi, p_better), each (M,): stat(score) - stat(baseline) on the data,
        its interval over the paired seed resamples, and the share of resamples in which
        the score is strictly better than the baseline. None without a baseline."""
        if self.options.baseline is None:
            return None
        stat = stat or self.options.criterion
        i, b = self.statistics.index(stat), self.index(self.options.baseline)
        diff = self.point[:, i] - self.point[b, i]
        M = len(self.scores)
        if self.replicates is None:
            nan = np.full(M, np.nan)
            return diff, nan, nan, nan
        d = self.replicates[:, :, i] - self.replicates[:, b:b + 1, i]
        lo, hi = basic_interval(diff, d)
        sign = 1.0 if better(stat) == "higher" else -1.0
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # undefined in every resample
            p = np.nanmean(np.where(np.isnan(d), np.nan, sign * d > 0), axis=0)
        return diff, lo, hi, p

    def rows(self) -> list[ScoreSummary]:
        """The leaderboard, best first."""
        vb = self.vs_baseline()
        share = self.heldout.chosen_share() if self.heldout is not None else None
        ci = self.statistics.index(self.options.criterion)
        out = []
        for place, m in enumerate(self.order, start=1):
            est = {s: Estimate(_f(self.point[m, i]), _f(self.lo[m, i]), _f(self.hi[m, i]))
                   for i, s in enumerate(self.statistics)}
            ho = None
            if self.heldout is not None:
                ho = _over_splits(self.heldout.eval_stats[:, m, ci])
            out.append(ScoreSummary(
                score=self.scores[m], place=place, stats=est,
                n_choice_tied=int(self.n_choice_tied[m]), n_rho_cond=int(self.n_rho_cond[m]),
                vs_baseline=None if vb is None else Estimate(_f(vb[0][m]), _f(vb[1][m]),
                                                             _f(vb[2][m])),
                p_better=None if vb is None else _f(vb[3][m]),
                chosen_share=None if share is None else float(share[m]), heldout=ho))
        return out


# ---------------------------------------------------------------------------- helpers
def _f(v) -> float | None:
    v = float(v)
    return None if not np.isfinite(v) else v


def _basic(point: np.ndarray, reps: np.ndarray, stat_names: Sequence[str], n_conditions: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """Basic bootstrap intervals (M, n_stat) of ``point`` (M, n_stat) from ``reps`` (R, M,
    n_stat), each clipped to its statistic's range: seed_interval.sql's rule."""
    b = [statistic_table.get(s).bounds(n_conditions) for s in stat_names]
    lower = np.array([np.nan if lo is None else lo for lo, _ in b])
    upper = np.array([np.nan if hi is None else hi for _, hi in b])
    return basic_interval(point, reps, lower=lower, upper=upper)


def _over_splits(v: np.ndarray) -> Estimate:
    """Mean over splits and the 2.5-97.5% range over splits (undefined splits left out)."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Estimate(None)
    lo, hi = np.percentile(v, [2.5, 97.5])
    return Estimate(float(v.mean()), float(lo), float(hi))


def _best(values: np.ndarray, criterion: str) -> np.ndarray:
    """Index of the best score along the last axis (first on ties; NaN is worst)."""
    if better(criterion) == "higher":
        return np.argmax(np.where(np.isnan(values), -np.inf, values), axis=-1)
    return np.argmin(np.where(np.isnan(values), np.inf, values), axis=-1)


def _is_tied(values: np.ndarray, criterion: str) -> np.ndarray:
    """Whether more than one score shares the best value along the last axis."""
    b = np.take_along_axis(values, _best(values, criterion)[..., None], axis=-1)
    return (values == b).sum(-1) > 1


def random_halves(rng: np.random.Generator, n_conditions: int, n_splits: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(select (N, C // 2), evaluate (N, C - C // 2)): condition indices of each split,
    each half sorted. Split i is the first C // 2 of ``rng.permuted`` of 0..C-1 (one
    call for all splits), the rest is its evaluation half."""
    C = int(n_conditions)
    if C < 2:
        raise WmbenchError(f"held-out selection needs at least 2 conditions, got {C}")
    perm = rng.permuted(np.tile(np.arange(C), (int(n_splits), 1)), axis=1)
    h = C // 2
    return np.sort(perm[:, :h], axis=1), np.sort(perm[:, h:], axis=1)


def condition_regret(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., C): per condition, the target's excess of the observer the offline score x
    picks (its lowest; the first on ties) over the best, x (..., O, C) and y broadcast to
    it: the regret the statistics average (wmbench.stats.agreement)."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    chosen = np.argmin(x, axis=-2)
    return np.take_along_axis(y, chosen[..., None, :], axis=-2)[..., 0, :] - y.min(-2)


def _stats(x: np.ndarray, y: np.ndarray, cvar_pct: int) -> tuple[np.ndarray, Agreement]:
    a = agreement(x, y, cvar_pct)
    return a.stack(), a


# ---------------------------------------------------------------------------- compute
def evaluate_proxies(scores: Sequence[SeedScores], target: SeedScores,
                     observers: Sequence[str], conditions: Sequence[str],
                     options: ProxyOptions = ProxyOptions(), *,
                     rng: np.random.Generator, split_rng: np.random.Generator
                     ) -> ProxyResult:
    """The leaderboard of ``scores`` against ``target`` (see the module docstring).

    Every SeedScores has the same (O, C, S) = (observers, conditions, seeds). ``rng``
    draws the seed resamples, ``split_rng`` the condition halves. Raises WmbenchError on
    mismatched shapes, duplicate names, an unknown baseline or an (observer, condition)
    without a finite value.
    """
    names = [s.name for s in scores]
    if not names:
        raise WmbenchError("no offline score given")
    if len(set(names)) != len(names):
        raise WmbenchError("a score is listed twice")
    n_obs, C, S = len(observers), len(conditions), target.shape[2]
    if n_obs < 2:
        raise WmbenchError("ranking needs at least two observers")
    for s in [*scores, target]:
        if s.shape != (n_obs, C, S):
            raise WmbenchError(f"{s.name}: per-seed values are {s.shape}, expected "
                               f"(observers, conditions, seeds) = {(n_obs, C, S)}")
        lack = np.argwhere(s.finite_seeds() == 0)
        if lack.size:
            shown = ", ".join(f"{observers[o]}@{conditions[c]}" for o, c in lack[:4])
            more = f" (+{len(lack) - 4} more)" if len(lack) > 4 else ""
            raise WmbenchError(f"{s.name} has no finite value for {shown}{more}")
    if options.baseline is not None and options.baseline not in names:
        raise WmbenchError(f"baseline {options.baseline!r} is not one of the scores")
    stat_names = statistic_table.names()
    M, R, k_stat = len(names), options.seed_bootstrap, len(stat_names)

    ones = np.ones((1, C, S))
    x0 = np.stack([s.score(ones)[0] for s in scores])  # (M, O, C)
    y0 = target.score(ones)[0]  # (O, C)
    point, a0 = _stats(x0, y0, options.cvar_pct)

    reps = reg_reps = None
    lo = hi = np.full((M, k_stat), np.nan)
    if R:
        counts = seed_resample_counts_from(rng, C, S, R).astype(float)  # (R, C, S)
        xr = np.stack([s.score(counts) for s in scores], axis=1)  # (R, M, O, C)
        yr = target.score(counts)[:, None]  # (R, 1, O, C)
        reps = np.empty((R, M, k_stat))
        step = max(1, _CELLS_PER_CHUNK // max(1, M * n_obs * n_obs * C))
        for r0 in range(0, R, step):
            reps[r0:r0 + step] = _stats(xr[r0:r0 + step], yr[r0:r0 + step],
                                        options.cvar_pct)[0]
        lo, hi = _basic(point, reps, stat_names, C)
        reg_reps = condition_regret(xr, yr)

    held = None
    if options.splits:
        sel, ev = random_halves(split_rng, C, options.splits)

        def half(idx):  # (N, M, O, h) scores, (N, 1, O, h) target
            xs = np.moveaxis(x0[:, :, idx], 2, 0)
            ys = np.moveaxis(y0[:, idx], 1, 0)[:, None]
            return _stats(xs, ys, options.cvar_pct)[0]

        s_stats, e_stats = half(sel), half(ev)
        crit = s_stats[:, :, stat_names.index(options.criterion)]
        held = HeldOut(options.criterion, tuple(names), sel, ev, s_stats, e_stats,
                       _best(crit, options.criterion), _is_tied(crit, options.criterion),
                       None if options.baseline is None else names.index(options.baseline),
                       stat_names)
    return ProxyResult(tuple(names), target.name, tuple(observers), tuple(conditions), S,
                       options, point, reps, lo, hi, a0.n_choice_tied, a0.n_rho_cond,
                       a0.cvar_k, held, statistics=stat_names,
                       regret=condition_regret(x0, y0), regret_replicates=reg_reps)
