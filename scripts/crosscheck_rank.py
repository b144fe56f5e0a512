"""Recompute a rank artifact's pooled Spearman rho and top-1 failures with scipy/numpy.

    python scripts/crosscheck_rank.py RANK_KEY [--store artifacts]

Independent of wmbench's SQL: reads the rank manifest's input keys, the raw
per-seed Parquet files with pyarrow, aggregates over seeds in numpy (mean for
replay/closed loop, RMSE over forks and seeds at h = horizon for rollouts) and
ranks with scipy.stats.spearmanr. Prints both results side by side.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from scipy.stats import spearmanr

COLUMN = {"replay_pos": "pos_rmse_m", "replay_head": "head_rmse_rad", "closedloop_ct": "ct_rmse_m"}


def score(store: Path, metric: str, key: str) -> float:
    for kind in ("replay", "closedloop", "rollout"):
        f = store / kind / f"{key}.parquet"
        if f.exists():
            t = pq.read_table(f).to_pydict()
            break
    else:
        raise SystemExit(f"input {key} not found")
    if kind == "rollout":
        rows = [i for i, (h, hz) in enumerate(zip(t["h"], t["horizon"], strict=True)) if h == hz]
        col = "head_mse_rad2" if "_head_" in metric else "pos_mse_m2"
        w = np.array([t["n_forks"][i] for i in rows], float)
        v = np.array([t[col][i] for i in rows], float)
        return float(np.sqrt((w * v).sum() / w.sum()))
    return float(np.nanmean(np.array(t[COLUMN[metric]], float)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("key")
    ap.add_argument("--store", default="artifacts", type=Path)
    a = ap.parse_args()
    man = json.loads((a.store / "rank" / f"{a.key}.json").read_text())
    values: dict[str, dict[tuple[str, str], float]] = defaultdict(dict)
    for name, key in man["inputs"].items():
        metric, _, oc = name.partition(":")
        obs, _, cond = oc.partition("@")
        values[metric][(obs, cond)] = score(a.store, metric, key)
    summary = {r["metric"]: r for r in pq.read_table(a.store / "rank" / f"{a.key}.parquet")
               .to_pylist()}
    target = man["config"]["target"]["name"]
    y = values[target]
    pairs = sorted(y)
    conds = sorted({c for _, c in pairs})
    obs = man["config"]["observers"]
    for m in (x["name"] for x in man["config"]["metrics"]):
        x = values[m]
        rho = spearmanr([x[p] for p in pairs], [y[p] for p in pairs]).statistic
        fails = 0
        for c in conds:
            pick = min(obs, key=lambda o, c=c: (x[(o, c)], obs.index(o)))
            fails += y[(pick, c)] > min(y[(o, c)] for o in obs)
        r = summary[m]
        print(f"{m:24s} rho scipy {rho:.6f}  wmbench {r['rho']:.6f} | top-1 failures numpy "
              f"{fails}  wmbench {r['top1_failures']}")


if __name__ == "__main__":
    main()
