"""Load the versioned SQL files and run them with bound parameters."""

from __future__ import annotations

import itertools
from functools import cache
from pathlib import Path

import duckdb
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.store.views import sql_arrow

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


# How every SQL file reads its artifacts ($files: their Parquet paths). run_sql puts a view
# over the verified tables in its place, so DuckDB never reads an artifact by path (the
# bytes it sees are the bytes the store hashed); the files' text is unchanged, since the
# rank SQL files' text is part of the rank artifacts' keys.
FILES_SOURCE = "read_parquet($files, union_by_name = true)"
_VIEWS = itertools.count()


def run_sql(name: str, params: dict | None = None,
            con: duckdb.DuckDBPyConnection | None = None) -> pa.Table:
    """Execute one SQL file with named parameters ($name) and return an Arrow table.

    ``files`` (artifact Parquet paths) are read through the store and verified
    (``wmbench.store.views.read_verified``); a damaged one is DamagedArtifact."""
    con = con or duckdb.connect()
    text = sql_text(name)
    parts: list[str] = []
    view = None
    if params and "files" in params:
        from wmbench.store.views import read_verified, register_tables

        code = "\n".join(ln.split("--", 1)[0] for ln in text.splitlines())
        if code.count(FILES_SOURCE) != code.count("$files") or FILES_SOURCE not in code:
            raise WmbenchError(f"internal error: {name}.sql reads $files other than by "
                               f"{FILES_SOURCE}")
        view = f"_wm_files_{next(_VIEWS)}"
        try:
            parts = register_tables(con, view, read_verified(params["files"]))
        except (pa.ArrowException, duckdb.Error) as e:
            raise WmbenchError(f"{name}.sql failed: {str(e).splitlines()[0]}") from None
        text = text.replace(FILES_SOURCE, f'"{view}"')
        params = {k: v for k, v in params.items() if k != "files"}
    try:
        return sql_arrow(con, text, params)
    except duckdb.Error as e:
        shown = Path(name).name if name.endswith(".sql") else f"{name}.sql"
        raise WmbenchError(f"{shown} failed: {str(e).splitlines()[0]}") from None
    finally:
        if view is not None:
            from wmbench.store.views import unregister

            unregister(con, view, parts)
