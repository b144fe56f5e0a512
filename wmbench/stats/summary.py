"""Seed-level summaries of per-run artifacts (summary.sql) and rollout scores per unit."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError

CLOSEDLOOP_METRICS = ("ct_rmse_m", "ct_max_m", "diverged_frac", "recovery_s", "effort_rad2_s2",
                      "pos_rmse_m", "head_rmse_rad")
REPLAY_METRICS = ("pos_rmse_m", "head_rmse_rad")


T975_MAX_DF = 1000  # beyond: 1.96 (t(0.975, 1000) = 1.962)


@lru_cache(maxsize=1)
def t975() -> tuple[float, ...]:
    """t(0.975, df) for df = 1..T975_MAX_DF (index df - 1): scipy.stats.t.ppf's values,
    written out in wmbench/stats/t975.py (importing scipy.stats takes about a second)."""
    from wmbench.stats.t975 import T975

    assert len(T975) == T975_MAX_DF
    return T975


def summarize(files: Sequence[str], observers: Sequence[str], conditions: Sequence[str],
              metrics: Sequence[str]) -> pa.Table:
    """Long table (observer, condition, metric, n, mean, sd, ci95) over the given files;
    ci95 is the Student-t 95% half-width of the mean over seeds."""
    from wmbench.stats.sqlfiles import run_sql  # DuckDB: imported when a summary is read

    return run_sql("summary", {"files": list(files), "observers": list(observers),
                               "conditions": list(conditions), "metrics": list(metrics),
                               "t975": list(t975())})


def read_rollouts(store, units: Sequence, columns: list[str] | None = None) -> pa.Table:
    """The rollout tables of ``units`` concatenated (with their ``artifact`` key column)."""
    if not units:
        return pa.table({})
    parts = [store.read(u.kind, u.key, columns=columns) for u in units]
    return pa.concat_tables(parts, promote_options="default")


def rollout_scores(store, units: Sequence) -> list[dict[str, Any]]:
    """Per unit: observer, condition, mode, H, k, seeds, n_forks, the scores (pos_m and
    head_rad: each seed's RMSE over its forks at h = H, averaged over seeds, the paper's;
    pospool_m, headpool_rad: the RMSE over all forks and seeds at h = H; posmean_m,
    headmean_rad: the pooled RMSE averaged over h = 1..H), the same under their metric
    names, and the pooled growth curves over h = 1..H (pos_curve_m, head_curve_rad)."""
    from wmbench.stats.catalog import k_label, rollout_metric_name

    if not units:
        return []
    t = read_rollouts(store, units, ["artifact", "condition", "h", "n_forks", "pos_mse_m2",
                                     "head_mse_rad2", "pos_rmse_m", "head_rmse_rad"])
    key = t.column("artifact").to_numpy(zero_copy_only=False)
    cond = t.column("condition").to_numpy(zero_copy_only=False)
    h = t.column("h").to_numpy()
    pos_mse, head_mse = t.column("pos_mse_m2").to_numpy(), t.column("head_mse_rad2").to_numpy()
    pos_rmse, head_rmse = t.column("pos_rmse_m").to_numpy(), t.column("head_rmse_rad").to_numpy()
    n_forks = t.column("n_forks").to_numpy()
    order = np.lexsort((h, key))  # by unit, then h (stable: seeds keep their order)
    sk = key[order]
    bounds = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1], True])
    rows = {sk[a]: order[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)}
    out = []
    for u in units:
        idx = rows.get(u.key)
        if idx is None:
            raise WmbenchError(f"artifact rollout/{u.key} ({u.label}) has no rows")
        H = int(u.H)
        n_seeds = idx.size // H
        pos_c = np.sqrt(pos_mse[idx].reshape(H, n_seeds).mean(1))
        head_c = np.sqrt(head_mse[idx].reshape(H, n_seeds).mean(1))
        last = idx.reshape(H, n_seeds)[-1]  # the h = H row of every seed
        scores = {"pos": float(pos_rmse[last].mean()), "head": float(head_rmse[last].mean()),
                  "pospool": float(pos_c[-1]), "headpool": float(head_c[-1]),
                  "posmean": float(pos_c.mean()), "headmean": float(head_c.mean())}
        out.append({
            "observer": u.observer.name, "condition": str(cond[idx[0]]),
            "mode": u.mode, "H": H, "k": k_label(u.k), "seeds": n_seeds,
            "n_forks": int(n_forks[idx[0]]),
            "pos_m": scores["pos"], "pospool_m": scores["pospool"],
            "posmean_m": scores["posmean"], "head_rad": scores["head"],
            "headpool_rad": scores["headpool"], "headmean_rad": scores["headmean"],
            "metrics": {rollout_metric_name(q, H, u.k, u.mode): v for q, v in scores.items()},
            "pos_curve_m": pos_c.tolist(), "head_curve_rad": head_c.tolist(),
        })
    return out
