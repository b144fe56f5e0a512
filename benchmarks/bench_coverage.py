"""Coverage of bootstrap intervals on planted data: why wmbench reports what it reports.

Two experiments, every draw from an explicit ``numpy.random.Generator``
(docs/statistics.md, "Intervals", quotes this script's output):

1. **Within one trained model** (the rank tables' seed intervals). A planted world of
   6 observers x 24 conditions with infinite-seed scores x and target y; each data set
   draws S per-seed values per (observer, condition) with common random numbers
   (a seed effect shared by the observers of a condition); the stratified seed bootstrap
   (``intervals.seed_bootstrap``, B resamples) gives percentile, basic, bias-corrected
   (BC) and BCa intervals (acceleration from the stratified jackknife: one seed of one
   condition left out). Coverage of the statistic at the infinite-seed scores.
2. **Over training seeds** (a claim's pooled interval). n training seeds, each with a
   random effect (sd tau) on a paired closed-loop difference and S evaluation seeds of
   skewed noise (sd sigma); methods: the plain two-level bootstrap (percentile, basic),
   wmbench's two-level studentized bootstrap (``intervals.two_level_interval``) and the
   Student-t interval over the training seeds' estimates. Coverage of the planted mean
   effect, the mean width, and the share of null data sets (effect 0) rejected.

    .venv/bin/python benchmarks/bench_coverage.py [--sets 300] [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.stats import norm
from scipy.stats import t as student

from wmbench.stats.agreement import agreement
from wmbench.stats.intervals import (
    replicate_estimate,
    seed_bootstrap,
    two_level_interval,
)

STATS = ("rho", "pairwise_acc", "top1_failures", "regret_mean")


def world(rng: np.random.Generator, n_obs: int = 6, n_cond: int = 24):
    """Infinite-seed offline scores and targets (n_obs, n_cond): observers of graded skill,
    conditions of graded difficulty, a score that tracks the target imperfectly."""
    skill = np.array([1.0, 0.2, 0.45, 0.6, 0.15, 0.18])[:n_obs, None]
    scale = rng.uniform(0.5, 2.0, n_cond)[None]
    x = skill * scale * np.exp(rng.normal(0, 0.25, (n_obs, n_cond)))
    y = 0.1 + 0.6 * (skill * scale) ** 0.8 * np.exp(rng.normal(0, 0.3, (n_obs, n_cond)))
    return x, y


def _all_stats(m):  # (R, 2 O, C): scores, then targets -> (R, len(STATS))
    o = m.shape[-2] // 2
    v = agreement(m[..., :o, :], m[..., o:, :]).values
    return np.stack([np.asarray(v[s], dtype=float) for s in STATS], axis=-1)


def _bc(t, reps, accel=0.0, level=0.95):
    """Efron's bias-corrected (accel 0) and BCa percentile interval."""
    r = reps[np.isfinite(reps)]
    p = (np.sum(r < t) + 0.5 * np.sum(r == t)) / r.size
    z0 = norm.ppf(np.clip(p, 1 / (r.size + 1), r.size / (r.size + 1)))
    z = norm.ppf([0.5 - level / 2, 0.5 + level / 2])
    a = norm.cdf(z0 + (z0 + z) / (1 - accel * (z0 + z)))
    lo, hi = np.quantile(r, a)
    return float(lo), float(hi)


def rank_coverage(rng, S: int, noise: float, n_sets: int, B: int) -> dict:
    mx, my = world(rng)
    n_obs, C = mx.shape
    mu = np.concatenate([mx, my])[..., None]
    truth = {s: float(agreement(mx, my).values[s]) for s in STATS}
    cover = {m: dict.fromkeys(STATS, 0) for m in ("percentile", "basic", "BC", "BCa")}
    for _ in range(n_sets):
        shared = rng.normal(0, 1, (1, C, S))
        v = mu * (1 + noise * (0.6 * shared + 0.8 * rng.normal(0, 1, (2 * n_obs, C, S))))
        means = v.mean(-1)
        # stratified jackknife for BCa: leave seed s of condition c out
        jk = np.repeat(means[None], C * S, axis=0)
        for c in range(C):
            loo = (v[:, c, :].sum(-1, keepdims=True) - v[:, c, :]) / (S - 1)  # (2O, S)
            jk[c * S:(c + 1) * S, :, c] = loo.T
        reps_all = seed_bootstrap(v, _all_stats, B, rng)  # (B + 1, statistics)
        jk_all = _all_stats(jk)  # (C S, statistics)
        for i, s in enumerate(STATS):
            reps, t = reps_all[:, i], reps_all[0, i]
            for m in ("percentile", "basic"):
                e = replicate_estimate(reps, method=m)
                cover[m][s] += e.lo is not None and e.lo <= truth[s] <= e.hi
            lo, hi = _bc(t, reps[1:])
            cover["BC"][s] += lo <= truth[s] <= hi
            j = jk_all[:, i]
            d = j.mean() - j
            den = 6 * (d ** 2).sum() ** 1.5
            lo, hi = _bc(t, reps[1:], (d ** 3).sum() / den if den > 0 else 0.0)
            cover["BCa"][s] += lo <= truth[s] <= hi
    return {"truth": truth, **{m: {s: c / n_sets for s, c in v.items()}
                               for m, v in cover.items()}}


def pooled_coverage(rng, n: int, S: int, tau: float, sigma: float, effect: float,
                    n_sets: int, n_inner: int = 200, n_outer: int = 2000,
                    unstable: float = 0.0) -> dict:
    """``tau``: sd of a normal training-seed effect; with ``unstable`` p > 0 instead, a
    training seed is unstable (its effect + tau) with probability p, else 0 (the mean
    effect is then effect + p tau)."""
    cover, width = {}, {}
    truth = effect + unstable * tau if unstable else effect
    for _ in range(n_sets):
        reps = []
        for _ in range(n):
            u = (tau if rng.random() < unstable else 0.0) if unstable else rng.normal(0, tau)
            shared = rng.normal(0, 1.0, S)
            a = 1 + shared + effect + u + sigma * (rng.standard_exponential(S) - 1)
            reps.append(seed_bootstrap(np.stack([a, 1 + shared]),
                                       lambda m: m[..., 0] - m[..., 1], n_inner, rng))
        est = np.array([r[0] for r in reps])
        m = est.mean()
        inner = np.stack([r[1:] for r in reps])
        draw = inner[rng.integers(0, n, (n_outer, n)),
                     rng.integers(0, n_inner, (n_outer, n))].mean(1)
        q_lo, q_hi = np.quantile(draw, [0.025, 0.975])
        h = student.ppf(0.975, n - 1) * est.std(ddof=1) / np.sqrt(n)
        e = two_level_interval(reps, n_outer, rng)
        for name, (lo, hi) in {"two-level percentile": (q_lo, q_hi),
                               "two-level basic": (2 * m - q_hi, 2 * m - q_lo),
                               "two-level studentized (wmbench)": (e.lo, e.hi),
                               "Student t over training seeds": (m - h, m + h)}.items():
            cover[name] = cover.get(name, 0) + (lo <= truth <= hi)
            width.setdefault(name, []).append(hi - lo)
    return {k: (v / n_sets, float(np.mean(width[k]))) for k, v in cover.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", type=int, default=300, help="planted data sets per cell")
    ap.add_argument("--quick", action="store_true", help="fewer data sets (a smoke run)")
    a = ap.parse_args()
    n_sets = 40 if a.quick else a.sets
    t0 = time.perf_counter()
    print("1. rank statistics within one trained model: coverage of the infinite-seed "
          f"value, 95% intervals, {n_sets} data sets, 400 seed resamples each")
    for S, noise in ((10, 0.1), (10, 0.25), (100, 0.25), (100, 0.5)):
        res = rank_coverage(np.random.default_rng([1, S, int(noise * 100)]), S, noise,
                            n_sets, 400)
        print(f"  S = {S:3d} seeds, per-seed noise {noise:.2f} x the mean "
              f"(truth: {', '.join(f'{s} {v:.3f}' for s, v in res['truth'].items())})")
        for m in ("percentile", "basic", "BC", "BCa"):
            print(f"    {m:10s} " + "  ".join(f"{s} {res[m][s]:.3f}" for s in STATS))
    print(f"\n2. a claim over training seeds: coverage (mean width), {n_sets} data sets; "
          "30 evaluation seeds per training seed")
    for n, tau, sigma, effect, p in ((5, 0.08, 0.1, 0.1, 0), (5, 0.0, 0.2, 0.1, 0),
                                     (5, 0.05, 0.15, 0.0, 0), (3, 0.08, 0.1, 0.1, 0),
                                     (10, 0.08, 0.1, 0.1, 0), (5, 1.0, 0.1, 0.1, 0.3)):
        res = pooled_coverage(np.random.default_rng([2, n, int(tau * 100)]), n, 30, tau,
                              sigma, effect, n_sets, unstable=p)
        what = "null: effect 0, share covering 0" if effect == 0 else f"effect {effect}"
        seeds = (f"unstable with probability {p} (effect + {tau})" if p
                 else f"training-seed sd {tau}")
        print(f"  {n} training seeds, {seeds}, evaluation noise sd {sigma}; {what}")
        for k, (c, w) in res.items():
            print(f"    {k:32s} {c:.3f} ({w:.4f})")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
