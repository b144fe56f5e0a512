"""DuckDB over the store: one view per artifact kind, plus an ``artifacts`` catalogue.

The views are built from the exact list of verified files (``Store.scan``):
each group of files of one kind with one schema is a registered
``pyarrow.dataset`` (no path strings reach DuckDB, so nothing is globbed), and
a kind's view is ``UNION ALL BY NAME`` over its groups (the semantics of
``read_parquet(..., union_by_name = true)``: a column missing from a file reads
as NULL). Damaged artifacts are left out and reported through ``on_problem``.

By default the connection is then locked down: no file system access by path
(no COPY TO, ATTACH, read_*(), glob(), EXPORT), no extension install or
autoload, no Python replacement scans, and the configuration is locked so SQL
cannot undo it. ``unsafe=True`` skips the lock-down.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import duckdb
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.store.store import Problem, Store

LOCKDOWN = (
    "SET enable_external_access = false",
    "SET autoinstall_known_extensions = false",
    "SET autoload_known_extensions = false",
    "SET python_enable_replacements = false",
    "SET lock_configuration = true",
)
CATALOGUE = "artifacts"


def connect(store: Store, *, unsafe: bool = False,
            on_problem: Callable[[Problem], None] | None = None) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB with a view per kind over every verified artifact of that kind.

    Each row carries its ``artifact`` key; the same (observer, condition, seed) can
    appear in several artifacts (different configs), so filter on the key or the
    config columns when that matters. Damaged artifacts are skipped and passed to
    ``on_problem``. Read-only over the store unless ``unsafe``.
    """
    scan = store.scan()
    for p in scan.problems:
        if on_problem is not None:
            on_problem(p)
    con = duckdb.connect()
    by_kind: dict[str, list] = {}
    for v in scan.artifacts:
        by_kind.setdefault(v.ref.kind, []).append(v)
    for kind, vs in by_kind.items():
        if kind == CATALOGUE:  # the catalogue's name wins
            continue
        register_files(con, kind, [v.ref.path for v in vs], [v.schema for v in vs],
                       dedupe=True, defaults=VIEW_DEFAULTS)
    mans = [v.manifest for v in scan.artifacts]
    cat = pa.table({
        "kind": pa.array([m["kind"] for m in mans], pa.string()),
        "key": pa.array([m["key"] for m in mans], pa.string()),
        "created": pa.array([str(m.get("created")) for m in mans], pa.string()),
        "rows": pa.array([m["rows"] for m in mans], pa.int64()),
        "bytes": pa.array([m["bytes"] for m in mans], pa.int64()),
        "wall_s": pa.array([_num(m.get("wall_s")) for m in mans], pa.float64()),
        "sha256": pa.array([m["sha256"] for m in mans], pa.string()),
        "config": pa.array([json.dumps(m.get("config"), sort_keys=True, default=str)
                            for m in mans], pa.string()),
        "inputs": pa.array([json.dumps(m.get("inputs") or {}, sort_keys=True, default=str)
                            for m in mans], pa.string()),
    })
    con.register(CATALOGUE, cat)
    if not unsafe:
        for stmt in LOCKDOWN:
            con.execute(stmt)
    return con


_GLOB = {"[": "[[]", "*": "[*]", "?": "[?]"}


def glob_escape(path: str | Path) -> str:
    """A path DuckDB's read_parquet takes literally (``*``, ``?``, ``[`` as characters)."""
    return "".join(_GLOB.get(ch, ch) for ch in str(path))


DEDUPE_COLUMNS = ("config_key", "seed", "n_seeds", "artifact")
# Columns every view has: a table written without one holds its default. Every artifact
# written before the plant seam is a unicycle's, and a unicycle's tables are still
# written without the column (so they stay byte-identical): ``plant`` reads "unicycle".
VIEW_DEFAULTS = {"plant": "unicycle"}


def register_files(con: duckdb.DuckDBPyConnection, name: str, files: Sequence[str | Path],
                   schemas: Sequence[pa.Schema | None] | None = None,
                   dedupe: bool = False, defaults: dict[str, str] | None = None) -> None:
    """Create view ``name`` over exactly ``files`` (Parquet), with the semantics of
    ``read_parquet(files, union_by_name = true)`` but no path ever reaching DuckDB, so
    nothing is globbed (a ``*`` or ``[`` in a path is just a character) and it works with
    external access disabled. ``schemas`` (one per file, e.g. ``Verified.schema``) saves
    reading the footers again. Pages are read with their CRC checked.

    ``dedupe``: when every file has per-run rows (``config_key``, ``seed``, ``n_seeds``,
    ``artifact``), a seed held by several artifacts with identical settings (the same
    ``config_key``: e.g. ``--seeds 10`` then ``--seeds 20``) appears once, from the
    artifact with the most seeds (then the smallest key); ``<name>_all`` keeps every
    copy.

    ``defaults``: column -> text value a file without that column reads (``VIEW_DEFAULTS``
    for the store's views).
    """
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise WmbenchError(f"bad view name {name!r}")
    if not files:
        raise WmbenchError(f"no files for view {name}")
    import pyarrow.dataset as ds  # here: only views need it (about 0.1 s to import)
    import pyarrow.fs as pafs
    import pyarrow.parquet as pq

    fmt = ds.ParquetFileFormat(default_fragment_scan_options=ds.ParquetFragmentScanOptions(
        page_checksum_verification=True))
    fs = pafs.LocalFileSystem()
    groups: dict[str, tuple[pa.Schema, list[str]]] = {}
    for i, f in enumerate(files):
        schema = schemas[i] if schemas is not None and schemas[i] is not None else None
        try:
            schema = (schema or pq.read_schema(f)).remove_metadata()
        except (pa.ArrowException, OSError) as e:
            raise WmbenchError(f"cannot read {f}: {str(e).splitlines()[0][:160]}") from None
        groups.setdefault(schema.to_string(), (schema, []))[1].append(str(Path(f).absolute()))
    parts = []
    for i, (schema, paths) in enumerate(groups.values()):
        part = f"_wm_{name}_{i}"
        con.register(part, ds.dataset(paths, schema=schema, format=fmt, filesystem=fs))
        fill = "".join(f", '{v}' AS \"{c}\"" for c, v in (defaults or {}).items()
                       if c not in schema.names and re.fullmatch(r"[a-z0-9_]+", v))
        parts.append(f'SELECT *{fill} FROM "{part}"')
    union = " UNION ALL BY NAME ".join(parts)
    if dedupe and all(set(DEDUPE_COLUMNS) <= set(s.names) for s, _ in groups.values()):
        con.execute(f'CREATE OR REPLACE VIEW "{name}_all" AS {union}')
        con.execute(
            f'CREATE OR REPLACE VIEW "{name}" AS SELECT * FROM "{name}_all" QUALIFY artifact = '
            "first_value(artifact) OVER (PARTITION BY config_key, seed "
            "ORDER BY n_seeds DESC, artifact)")
        return
    con.execute(f'CREATE OR REPLACE VIEW "{name}" AS ' + union)


def _num(v) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def query(store: Store, sql: str, *, unsafe: bool = False,
          on_problem: Callable[[Problem], None] | None = None) -> pa.Table:
    """Run ``sql`` over the store's views (see :func:`connect`); errors are WmbenchError."""
    con = None
    try:
        con = connect(store, unsafe=unsafe, on_problem=on_problem)
        return sql_arrow(con, sql)
    except duckdb.Error as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        if isinstance(e, duckdb.PermissionException) and not unsafe:
            msg += " (wmbench sql is read-only over the store; --unsafe lifts this)"
        raise WmbenchError(f"SQL error: {msg}") from None
    except (pa.ArrowException, OSError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise WmbenchError(f"SQL error: reading the artifacts failed ({msg[:200]}); "
                           "run wmbench artifacts verify") from None
    finally:
        if con is not None:
            con.close()


def sql_arrow(con: duckdb.DuckDBPyConnection, text: str, params=None) -> pa.Table:
    """Run one statement and return Arrow (``to_arrow_table`` in DuckDB 2, ``arrow`` before)."""
    rel = con.sql(text, params=params or None)
    if rel is None:  # a statement without a result (CREATE ...)
        return pa.table({})
    fn = getattr(rel, "to_arrow_table", None) or rel.arrow
    return fn()
