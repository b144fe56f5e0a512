"""Seed-level summaries of per-run artifacts (mean and 95% interval), via summary.sql."""

from __future__ import annotations

from collections.abc import Sequence

import pyarrow as pa

from wmbench.stats.sqlfiles import run_sql


def summarize(files: Sequence[str], observers: Sequence[str],
              conditions: Sequence[str]) -> pa.Table:
    """Long table (observer, condition, metric, n, mean, sd, ci95) over the given files."""
    return run_sql("summary", {"files": list(files), "observers": list(observers),
                               "conditions": list(conditions)})
