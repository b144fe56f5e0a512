"""Figures of the study. Each function takes precomputed rows and returns a Figure.

No pyplot global state: figures are ``matplotlib.figure.Figure`` objects, saved
by the caller. Colours are fixed per observer so every figure agrees.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

PALETTE = {
    "dr": "#7f7f7f", "ekf": "#000000", "gru_dr": "#ff7f0e", "ssm_dr": "#d62728",
    "gru_ekf": "#1f77b4", "ssm_ekf": "#2ca02c",
}
EXTRA = ["#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]
plt_rc = {"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 8}


def color(observer: str) -> str:
    """Stable colour: the base model's colour (gru_ekf+lb@1 -> gru_ekf's)."""
    base = observer.split("@")[0].split("+")[0].split("-")[0]
    if base in PALETTE:
        return PALETTE[base]
    return EXTRA[sum(map(ord, observer)) % len(EXTRA)]


def style(observer: str) -> str:
    """Dashed for curriculum variants (+lb, +std300, ...), solid otherwise."""
    return "--" if "+" in observer else "-"


def _fig(nrows: int = 1, ncols: int = 1, w: float = 6.4, h: float = 4.0) -> tuple[Figure, list]:
    import matplotlib

    matplotlib.rcParams.update(plt_rc)
    fig = Figure(figsize=(w, h), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel().tolist()
    return fig, axes


def sweeps(rows: Sequence[dict], observers: Sequence[str],
           axes_def: dict[str, list[tuple[str, float]]], metric_label: str) -> Figure:
    """Closed-loop metric across each sweep. rows: observer, condition, mean, ci95."""
    cell = {(r["observer"], r["condition"]): r for r in rows}
    fig, axes = _fig(2, 2, 9.0, 6.4)
    for ax, (axis, points) in zip(axes, axes_def.items(), strict=False):
        for o in observers:
            pts = [(x, cell[(o, c)]) for c, x in points if (o, c) in cell]
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            m = np.array([p[1]["mean"] for p in pts])
            ci = np.array([p[1]["ci95"] or 0.0 for p in pts])
            ax.plot(x, m, style(o), marker="o", ms=3, color=color(o), label=o)
            ax.fill_between(x, m - ci, m + ci, color=color(o), alpha=0.15, lw=0)
        ax.set_xlabel(_axis_label(axis))
        ax.set_ylabel(metric_label)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(ncols=2)
    return fig


def _axis_label(axis: str) -> str:
    return {"dropout_len": "outage length (steps of 0.1 s)", "sig_r": "range noise sigma_r (m)",
            "n_landmarks": "active landmarks", "gyro_bias": "gyro bias (rad/s)"}.get(axis, axis)


def proxy_scatter(panels: Sequence[dict]) -> Figure:
    """Closed loop vs offline score, one panel per metric: {title, rho, points: [(obs, x, y)]}."""
    fig, axes = _fig(1, len(panels), 4.6 * len(panels), 4.2)
    for ax, p in zip(axes, panels, strict=True):
        for o in dict.fromkeys(pt[0] for pt in p["points"]):
            xy = np.array([(x, y) for ob, x, y in p["points"] if ob == o])
            ax.scatter(xy[:, 0], xy[:, 1], s=14, color=color(o), label=o, alpha=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        # minor-tick labels of a log axis overlap when it spans about one decade
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(p["xlabel"])
        ax.set_ylabel("closed-loop cross-track RMSE (m)")
        ax.set_title(f"{p['title']}  (Spearman rho = {p['rho']:.3f})")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(ncols=2)
    return fig


def growth(panels: Sequence[dict]) -> Figure:
    """Error growth with horizon: panels of {title, curves: {observer: (h, rmse)}}."""
    fig, axes = _fig(1, len(panels), 5.0 * len(panels), 4.0)
    for ax, p in zip(axes, panels, strict=True):
        for o, (h, e) in p["curves"].items():
            ax.plot(np.asarray(h) * 0.1, e, style(o), color=color(o), label=o)
        ax.set_xlabel("rollout horizon (s)")
        ax.set_ylabel("position RMSE over forks (m)")
        ax.set_title(p["title"])
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend()
    return fig


def lines_by_x(rows: Sequence[dict], observers: Sequence[str], xlabel: str,
               ylabel: str, title: str, log: bool = True) -> Figure:
    """Generic: rows of observer, x, mean, ci95 -> one line per observer with bands."""
    fig, (ax,) = _fig()
    for o in observers:
        pts = sorted((r["x"], r["mean"], r.get("ci95") or 0.0) for r in rows if r["observer"] == o)
        if not pts:
            continue
        x, m, ci = (np.array(v) for v in zip(*pts, strict=True))
        ax.plot(x, m, style(o), marker="o", ms=3, color=color(o), label=o)
        ax.fill_between(x, m - ci, m + ci, color=color(o), alpha=0.15, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if log:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(ncols=2)
    return fig


def agreement_vs_k(rows: Sequence[dict], title: str) -> Figure:
    """rows: k_label, rho, top1_failures, n_conditions -> rho and top-1 failures vs k."""
    fig, (ax,) = _fig()
    labels = [r["k_label"] for r in rows]
    x = np.arange(len(rows))
    ax.plot(x, [r["rho"] for r in rows], "o-", color="#1f77b4", label="pooled Spearman rho")
    ax.set_ylabel("Spearman rho", color="#1f77b4")
    ax.set_xticks(x, labels)
    ax.set_xlabel("measurement-update interval k (steps)")
    ax2 = ax.twinx()
    ax2.bar(x, [r["top1_failures"] for r in rows], alpha=0.25, color="#d62728",
            label="top-1 failures")
    ax2.set_ylabel(f"top-1 failures (of {rows[0]['n_conditions']})", color="#d62728")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return fig


def heatmap(values: np.ndarray, row_labels: Sequence[str], col_labels: Sequence[str],
            title: str, fmt: str = "{:.2f}", cbar: str = "") -> Figure:
    """Annotated heatmap (rows x cols)."""
    fig, (ax,) = _fig(1, 1, 5.2, 3.6)
    im = ax.imshow(values, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(col_labels)), col_labels)
    ax.set_yticks(range(len(row_labels)), row_labels)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            v = values[i, j]
            ax.text(j, i, "-" if not np.isfinite(v) else fmt.format(v), ha="center",
                    va="center", color="w" if v < np.nanmean(values) else "k")
    ax.set_xlabel("measurement-update interval k")
    ax.set_ylabel("horizon H (steps)")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label=cbar)
    return fig


def bars(groups: Sequence[str], series: dict[str, Sequence[float]], ylabel: str, title: str,
         errors: dict[str, tuple[Sequence[float], Sequence[float]]] | None = None,
         colors: dict[str, str] | None = None, log: bool = False) -> Figure:
    """Grouped bars: groups on x, one bar per series; optional (low, high) whiskers."""
    fig, (ax,) = _fig(1, 1, max(6.4, 1.1 * len(groups) * max(1, len(series)) / 2), 4.0)
    n = len(series)
    width = 0.8 / max(n, 1)
    x = np.arange(len(groups))
    for i, (name, vals) in enumerate(series.items()):
        c = (colors or {}).get(name)
        pos = x - 0.4 + width * (i + 0.5)
        vals = np.asarray(vals, dtype=float)
        ax.bar(pos, vals, width, label=name, color=c)
        if errors and name in errors:
            lo, hi = (np.asarray(v, dtype=float) for v in errors[name])
            ax.errorbar(pos, vals, yerr=[vals - lo, hi - vals], fmt="none", ecolor="k",
                        capsize=2, lw=0.8)
    ax.set_xticks(x, groups, rotation=20 if max(map(len, groups)) > 10 else 0, ha="right"
                  if max(map(len, groups)) > 10 else "center")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if log:
        ax.set_yscale("log")
    ax.grid(alpha=0.3, axis="y")
    if n > 1:
        ax.legend(ncols=2)
    return fig


def trajectory(path_xy: np.ndarray, runs: dict[str, tuple[np.ndarray, np.ndarray]],
               title: str) -> Figure:
    """Reference path and, per observer, (true xy (T, 2), estimated xy (T, 2))."""
    fig, (ax,) = _fig(1, 1, 7.0, 4.4)
    closed = np.vstack([path_xy, path_xy[:1]])
    ax.plot(closed[:, 0], closed[:, 1], color="#bbbbbb", lw=4, label="reference")
    for o, (true_xy, est_xy) in runs.items():
        ax.plot(true_xy[:, 0], true_xy[:, 1], "-", color=color(o), lw=1.4, label=f"{o}: robot")
        ax.plot(est_xy[:, 0], est_xy[:, 1], ":", color=color(o), lw=1.0, label=f"{o}: estimate")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncols=2)
    return fig
