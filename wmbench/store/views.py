"""DuckDB over the store: one view per artifact kind, plus an ``artifacts`` catalogue."""

from __future__ import annotations

import json

import duckdb
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.store.store import Store


def connect(store: Store) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB with a view per kind over every complete artifact of that kind.

    Each row carries its ``artifact`` key; the same (observer, condition, seed) can
    appear in several artifacts (different configs), so filter on the key or the
    config columns when that matters.
    """
    con = duckdb.connect()
    manifests = store.list()
    by_kind: dict[str, list[str]] = {}
    for m in manifests:
        if not m.get("corrupted"):
            by_kind.setdefault(m["kind"], []).append(str(store.ref(m["kind"], m["key"]).path))
    for kind, files in by_kind.items():
        lst = ", ".join("'" + f.replace("'", "''") + "'" for f in files)
        con.execute(f"CREATE VIEW {_ident(kind)} AS SELECT * FROM read_parquet([{lst}], "
                    "union_by_name = true)")
    cat = pa.table({
        "kind": [m.get("kind") for m in manifests],
        "key": [m.get("key") for m in manifests],
        "created": [str(m.get("created")) for m in manifests],
        "rows": [m.get("rows") for m in manifests],
        "wall_s": [m.get("wall_s") for m in manifests],
        "config": [json.dumps(m.get("config"), sort_keys=True) for m in manifests],
        "inputs": [json.dumps(m.get("inputs") or {}, sort_keys=True) for m in manifests],
    })
    con.register("artifacts", cat)
    return con


def _ident(name: str) -> str:
    if not name.replace("_", "").isalnum():
        raise WmbenchError(f"bad artifact kind name {name!r}")
    return f'"{name}"'


def query(store: Store, sql: str) -> pa.Table:
    con = connect(store)
    try:
        return sql_arrow(con, sql)
    except duckdb.Error as e:
        raise WmbenchError(f"SQL error: {str(e).splitlines()[0]}") from None


def sql_arrow(con: duckdb.DuckDBPyConnection, text: str, params=None) -> pa.Table:
    """Run one statement and return Arrow (``to_arrow_table`` in DuckDB 2, ``arrow`` before)."""
    rel = con.sql(text, params=params or None)
    if rel is None:  # a statement without a result (CREATE ...)
        return pa.table({})
    fn = getattr(rel, "to_arrow_table", None) or rel.arrow
    return fn()
