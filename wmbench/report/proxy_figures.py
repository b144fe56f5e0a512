"""Figures of the proxy leaderboard (wmbench.stats.proxies). Each returns a Figure.

``interval_plot``: every score's statistics on the data with their intervals
(``intervals.INTERVAL_LABEL``), in the interval-estimate style of rliable (Agarwal et al.,
2021: a bar over the interval, a tick at the point estimate, one row per method), best
score on top.
``interval_plot(result, stats=AGGREGATES)`` is rliable's aggregate view: each score's
selection regret aggregated over the conditions (median, mean, CVaR) and its top-1
accuracy, each with its interval. ``performance_profile``: rliable's performance
profile, the share of conditions whose selection regret is at most tau, as a function
of tau, with its band over the seed resamples. ``heldout_plot``: how often held-out
selection chooses each score and what the chosen score gives on the evaluation halves.
No pyplot state; the caller saves the Figure.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from wmbench.report.figures import recorded
from wmbench.stats import statistics
from wmbench.stats.intervals import INTERVAL_LABEL, basic_interval
from wmbench.stats.proxies import ProxyResult

# Okabe & Ito's colour-blind-safe colours, one per family of scores
FAMILY_COLORS = {"replay": "#0072B2", "rollout": "#E69F00", "policy": "#009E73",
                 "other": "#999999"}
FAMILY_HATCH = {"replay": "", "rollout": "//", "policy": "..", "other": "xx"}
# rliable's aggregate metrics, as wmbench's statistics: the regret of choosing by a
# score aggregated over the conditions, and the share of conditions where it is zero
AGGREGATES = ("regret_median", "regret_mean", "regret_cvar", "top1_acc")


def family(score: str) -> str:
    """replay | rollout | policy | other, from the score's name."""
    head = score.split("_", 1)[0]
    return head if head in FAMILY_COLORS else "other"


def _fig(ncols: int, n_rows: int, width: float = 3.4) -> tuple[Figure, list]:
    fig = Figure(figsize=(1.6 + width * ncols, 0.8 + 0.26 * n_rows), layout="constrained")
    return fig, fig.subplots(1, ncols, sharey=True, squeeze=False)[0].tolist()


def _limits(lo: np.ndarray, hi: np.ndarray, point: np.ndarray, n_focus: int
            ) -> tuple[float, float]:
    """x range covering the first ``n_focus`` rows (the best scores) with a margin."""
    v = np.concatenate([lo[:n_focus], hi[:n_focus], point[:n_focus]])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    a, b = float(v.min()), float(v.max())
    pad = 0.06 * (b - a) if b > a else 0.05 * max(abs(a), 1e-3)
    return a - pad, b + pad


@recorded
def interval_plot(result: ProxyResult, stats: Sequence[str] = ("rho", "regret_mean"),
                  unit: str = "m", top: int | None = None, focus: float = 0.9) -> Figure:
    """One panel per statistic (default: pooled rho and mean regret), one row per score in
    leaderboard order (best at the top); bar = the statistic's interval
    (``INTERVAL_LABEL``), tick = the data's value. ``top``: only the best ``top`` scores. ``unit``: of the regrets.
    ``focus``: the x range covers the best ``focus`` share of the rows; a row outside
    it is drawn to the edge and labelled with its value."""
    for s in stats:
        statistics.get(s)  # an unknown name fails here
    order = list(result.order[:top] if top else result.order)
    names = [result.scores[m] for m in order]
    n = len(names)
    y = np.arange(n)[::-1]  # the best at the top
    fig, axes = _fig(len(stats), n)
    for ax, s in zip(axes, stats, strict=True):
        i = result.statistics.index(s)
        point = result.point[order, i]
        lo, hi = result.lo[order, i], result.hi[order, i]
        colors = [FAMILY_COLORS[family(m)] for m in names]
        x0, x1 = _limits(lo, hi, point, max(1, int(np.ceil(focus * n))))
        has = np.isfinite(lo) & np.isfinite(hi)
        a, b = np.clip(lo, x0, x1), np.clip(hi, x0, x1)
        hatches = [FAMILY_HATCH[family(m)] for m in names]
        bars = ax.barh(y[has], (b - a)[has], left=a[has], height=0.62,
                       color=np.array(colors)[has], alpha=0.75, linewidth=0)
        for bar, hatch in zip(bars, np.array(hatches)[has], strict=True):
            bar.set_hatch(hatch)
        inside = (point >= x0) & (point <= x1)
        ax.vlines(point[inside], y[inside] - 0.31, y[inside] + 0.31, color="black",
                  linewidth=1.4)
        for j in np.flatnonzero(np.isfinite(point) & ~inside):
            edge, ha = (x1, "right") if point[j] > x1 else (x0, "left")
            ax.annotate(f"{point[j]:.3g} {'→' if ha == 'right' else '←'}", (edge, y[j]),
                        ha=ha, va="center", fontsize=7)
        ax.set_xlim(x0, x1)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        label = statistics.get(s).axis + (f" ({unit})" if s.startswith("regret") else "")
        ax.set_xlabel(label)
        ax.grid(axis="x", alpha=0.3)
        ax.spines[["top", "right", "left"]].set_visible(False)
        ax.tick_params(axis="y", length=0)
        if result.options.baseline in names:
            b = names.index(result.options.baseline)
            ax.axvline(point[b], color=FAMILY_COLORS[family(names[b])], linestyle=":",
                       linewidth=1)
    axes[0].set_yticks(y, names, fontsize=8)
    axes[0].set_ylim(-0.7, n - 0.3)
    handles = [_patch(c, FAMILY_HATCH[f]) for f, c in FAMILY_COLORS.items()
               if any(family(m) == f for m in names)]
    fams = [f for f in FAMILY_COLORS if any(family(m) == f for m in names)]
    fig.legend(handles, fams, loc="outside lower center", ncols=len(fams), frameon=False,
               fontsize=8)
    boot = result.options.seed_bootstrap
    fig.suptitle(f"offline scores vs {result.target}: {len(result.conditions)} conditions x "
                 f"{len(result.observers)} observers x {result.n_seeds} seeds"
                 + (f"; bars: {INTERVAL_LABEL} ({boot} resamples)" if boot else ""),
                 fontsize=9)
    return fig


@recorded
def performance_profile(result: ProxyResult, top: int | None = 6, unit: str = "m",
                        n_tau: int = 101) -> Figure:
    """rliable's performance profile of selection regret: for each score (the best ``top``
    by the criterion, and the baseline), the share of conditions whose regret is at most
    tau, tau from 0 (top-1 accuracy) to the largest regret of any score shown; band: its
    interval over the seed resamples (``INTERVAL_LABEL``, clipped to [0, 1]). Each score its own colour, line style and
    marker."""
    if result.regret is None:
        raise ValueError("the result has no per-condition regret")
    order = list(result.order[:top] if top else result.order)
    base = result.options.baseline
    if base in result.scores and result.index(base) not in order:
        order.append(result.index(base))
    reg = result.regret[order]  # (M', C)
    tau = np.linspace(0.0, max(float(np.nanmax(reg)), 1e-12) * 1.02, n_tau)
    fig = Figure(figsize=(5.8, 3.9), layout="constrained")
    ax = fig.subplots()
    styles = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
    markers = "osD^vP*X"
    reps = result.regret_replicates
    for i, m in enumerate(order):
        name = result.scores[m]
        c = _COLORS[i % len(_COLORS)]
        prof = (result.regret[m][None, :] <= tau[:, None] + 1e-12).mean(1)
        ax.plot(tau, prof, linestyle=styles[i % len(styles)], color=c, lw=1.5,
                marker=markers[i % len(markers)], markevery=max(1, n_tau // 8), ms=4,
                label=name + (" (baseline)" if name == base else ""))
        if reps is not None:
            share = (reps[:, m, None, :] <= tau[None, :, None] + 1e-12).mean(-1)  # (R, T)
            lo, hi = basic_interval(prof, share, lower=0.0, upper=1.0)
            ax.fill_between(tau, lo, hi, color=c, alpha=0.15, lw=0, step=None)
    ax.set_xlabel(f"selection regret threshold τ ({unit})")
    ax.set_ylabel("share of conditions with regret ≤ τ")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(tau[0], tau[-1])
    ax.grid(alpha=0.3)
    boot = result.options.seed_bootstrap
    ax.set_title(f"performance profiles: choosing the observer by each score ({len(result.conditions)} "
                 "conditions)" + (f"\nbands: {INTERVAL_LABEL} ({boot} resamples)" if boot
                                  else ""), fontsize=9)
    fig.legend(loc="outside lower center", ncols=2, frameon=False, fontsize=8)
    return fig


@recorded
def heldout_plot(result: ProxyResult, top: int | None = None) -> Figure:
    """Left: the share of splits whose selection half chooses each score; right: each
    score's criterion on the evaluation halves (bar: 2.5-97.5% over splits, tick: mean).
    Rows in leaderboard order."""
    h = result.heldout
    if h is None:
        raise ValueError("the result has no held-out selection (splits = 0)")
    order = list(result.order[:top] if top else result.order)
    names = [result.scores[m] for m in order]
    n = len(names)
    y = np.arange(n)[::-1]
    fig, (a1, a2) = _fig(2, n, width=3.0)
    colors = [FAMILY_COLORS[family(m)] for m in names]
    share = h.chosen_share()[order]
    a1.barh(y, 100 * share, height=0.62, color=colors, alpha=0.75)
    a1.set_xlabel("chosen on the selection half (% of splits)")
    a1.set_xlim(0, 100)
    ci = h.statistics.index(h.criterion)
    ev = h.eval_stats[:, order, ci]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a score undefined on every half
        lo, hi = np.nanpercentile(ev, [2.5, 97.5], axis=0)
        mean = np.nanmean(ev, axis=0)
    a2.barh(y, hi - lo, left=lo, height=0.62, color=colors, alpha=0.75, linewidth=0)
    a2.vlines(mean, y - 0.31, y + 0.31, color="black", linewidth=1.4)
    a2.set_xlabel(f"{statistics.get(h.criterion).axis} on the evaluation half")
    for ax in (a1, a2):
        ax.grid(axis="x", alpha=0.3)
        ax.spines[["top", "right", "left"]].set_visible(False)
        ax.tick_params(axis="y", length=0)
    a1.set_yticks(y, names, fontsize=8)
    a1.set_ylim(-0.7, n - 0.3)
    s = h.summary()
    fig.suptitle(f"held-out selection by {h.criterion}: {s.n_splits} random splits "
                 f"{s.select_size} / {s.eval_size} conditions", fontsize=9)
    return fig


# the profile's lines: Okabe & Ito's colours, each line also its own style and marker
_COLORS = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#000000")


def _patch(color: str, hatch: str = ""):
    from matplotlib.patches import Patch

    return Patch(facecolor=color, alpha=0.75, hatch=hatch, edgecolor="white")
