"""Load the versioned SQL files and run them with bound parameters."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import duckdb
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.store.views import glob_escape, sql_arrow

SQL_DIR = Path(__file__).parent / "sql"


STATISTICS_SLOT = "{{statistics}}"  # where a file lists every ranking statistic
BOUNDS_SLOT = "{{bounds}}"  # ... and their ranges (seed_interval.sql)


@cache
def _file_text(name: str) -> str:
    path = Path(name) if name.endswith(".sql") else SQL_DIR / f"{name}.sql"
    if not path.is_file():
        raise WmbenchError(f"no SQL file {path.name} in {path.parent}")
    return path.read_text()


def sql_text(name: str) -> str:
    """The SQL of ``wmbench/stats/sql/<name>.sql`` (or of a path ending in .sql: a plug-in's
    file), with ``{{statistics}}`` replaced by the columns of every ranking statistic
    (``wmbench.stats.statistics.interval_columns``) and ``{{bounds}}`` by their ranges
    (``bounds_rows``): what runs, and what the rank key's fingerprint hashes."""
    text = _file_text(name)
    if STATISTICS_SLOT in text or BOUNDS_SLOT in text:
        from wmbench.stats.statistics import bounds_rows, interval_columns

        text = text.replace(STATISTICS_SLOT, interval_columns())
        text = text.replace(BOUNDS_SLOT, bounds_rows())
    return text


def run_sql(name: str, params: dict | None = None,
            con: duckdb.DuckDBPyConnection | None = None) -> pa.Table:
    """Execute one SQL file with named parameters ($name) and return an Arrow table."""
    con = con or duckdb.connect()
    if params and "files" in params:  # literal paths: a '*' in a store path globs nothing
        params = {**params, "files": [glob_escape(f) for f in params["files"]]}
    try:
        return sql_arrow(con, sql_text(name), params)
    except duckdb.Error as e:
        shown = Path(name).name if name.endswith(".sql") else f"{name}.sql"
        raise WmbenchError(f"{shown} failed: {str(e).splitlines()[0]}") from None
