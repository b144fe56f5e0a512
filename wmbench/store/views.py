"""DuckDB over the store: one view per artifact kind, plus an ``artifacts`` catalogue.

The views are built from the exact list of verified files (``Store.scan``):
each group of files of one kind with one schema is a registered
``pyarrow.dataset`` (no path strings reach DuckDB, so nothing is globbed), and
a kind's view is ``UNION ALL BY NAME`` over its groups (the semantics of
``read_parquet(..., union_by_name = true)``: a column missing from a file reads
as NULL). Damaged artifacts are left out and reported through ``on_problem``.

Each view reads the files the scan has just hashed (page checksums on), and after the
query :func:`query` checks that none of them changed since (its file signatures), so a
result is never made of bytes other than the verified ones through the file system.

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
    return _connect(store, unsafe, on_problem)[0]


def _connect(store: Store, unsafe: bool, on_problem) -> tuple[duckdb.DuckDBPyConnection,
                                                              list]:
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
    return con, scan.artifacts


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


_STORES: dict[str, Store] = {}  # root -> Store, so that a store's journal is read once


def _store_of(root: Path) -> Store:
    """The store a command works with (``store.live``: what its planner verified is known),
    kept here too so that a store made for paths alone reads its journal once."""
    from wmbench.store.store import live

    st = live(root)
    key = str(root.absolute())
    if _STORES.get(key) is not st:
        if len(_STORES) >= 8:
            _STORES.clear()
        _STORES[key] = st
    return st


def artifact_of(path: str | Path) -> tuple[Store, str, str] | None:
    """(store, kind, key) of an artifact's Parquet path ``<root>/<kind>/<key>.parquet``;
    None for a path not laid out so (a file of the caller's own, not a store's)."""
    from wmbench.store.store import KEY_RE, KIND_RE

    p = Path(path)
    if p.suffix != ".parquet" or not KEY_RE.fullmatch(p.stem) or \
            not KIND_RE.fullmatch(p.parent.name):
        return None
    return _store_of(p.parent.parent), p.parent.name, p.stem


def read_verified(files: Sequence[str | Path]) -> list[pa.Table]:
    """The tables of artifact files, each read through its store (``Store.read``: the
    bytes parsed are the bytes hashed, the kind's contract kept), in order. A damaged
    artifact is DamagedArtifact (one line naming the repair). A path that is not a store's
    artifact (a file the caller made) is read as it is, page checksums checked."""
    import pyarrow.parquet as pq

    from wmbench.store.store import _pmap

    def one(f):
        ref = artifact_of(f)
        if ref is not None:
            return ref[0].read(ref[1], ref[2])
        try:
            return pq.read_table(f, page_checksum_verification=True)
        except (pa.ArrowException, OSError) as e:
            raise WmbenchError(f"cannot read {f}: {str(e).splitlines()[0][:160]}") from None

    return _pmap(one, list(files))


def register_tables(con: duckdb.DuckDBPyConnection, name: str, tables: Sequence[pa.Table]
                    ) -> list[str]:
    """View ``name`` over ``tables`` in order, with the semantics of ``read_parquet(files,
    union_by_name = true)``: consecutive tables of one schema are one registered Arrow
    table, and the view is ``UNION ALL BY NAME`` over those (a column missing from one
    reads as NULL). Returns the names registered (for :func:`unregister`)."""
    if not tables:
        raise WmbenchError(f"no files for view {name}")
    runs: list[list[pa.Table]] = []
    for t in tables:
        t = t.replace_schema_metadata(None)
        if runs and runs[-1][0].schema.equals(t.schema):
            runs[-1].append(t)
        else:
            runs.append([t])
    parts = []
    for i, run in enumerate(runs):
        part = f"{name}_{i}"
        con.register(part, pa.concat_tables(run) if len(run) > 1 else run[0])
        parts.append(part)
    con.execute(f'CREATE OR REPLACE TEMP VIEW "{name}" AS '
                + " UNION ALL BY NAME ".join(f'SELECT * FROM "{p}"' for p in parts))
    return parts


def unregister(con: duckdb.DuckDBPyConnection, name: str, parts: Sequence[str]) -> None:
    try:
        con.execute(f'DROP VIEW IF EXISTS "{name}"')
        for p in parts:
            con.unregister(p)
    except duckdb.Error:
        pass


def _num(v) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def duckdb_message(e: BaseException) -> str:
    """DuckDB's error on one line with its hints kept (``Did you mean "closedloop"?``,
    ``Candidate bindings: ...``) and the place it points at (``at line 1: 'observr'``)."""
    lines = str(e).splitlines()
    if not lines:
        return type(e).__name__
    out, where = [], ""
    for i, line in enumerate(lines):
        m = re.match(r"^LINE (\d+): ?(.*)$", line)
        if m is not None:
            caret = lines[i + 1] if i + 1 < len(lines) else ""
            start = caret.find("^") - (len(line) - len(m.group(2)))
            n = len(caret.strip())
            token = m.group(2)[start:start + n] if start >= 0 and n else ""
            where = f" (at line {m.group(1)}" + (f": {token!r})" if token.strip() else ")")
            break
        if line.strip():
            out.append(line.strip())
    return " ".join(out) + where


def query(store: Store, sql: str, *, unsafe: bool = False,
          on_problem: Callable[[Problem], None] | None = None) -> pa.Table:
    """Run ``sql`` over the store's views (see :func:`connect`); errors are WmbenchError."""
    con = None
    try:
        said: set[str] = set()

        def once(p: Problem) -> None:  # a problem is reported once, whatever the attempts
            if on_problem is not None and p.name not in said:
                said.add(p.name)
                on_problem(p)

        for _ in range(QUERY_ATTEMPTS):
            con, used = _connect(store, unsafe, once)
            res = sql_arrow(con, sql)
            # The views read by path the files the scan hashed: a file replaced since (its
            # signature changed) counts only if it holds other bytes now (a rewrite of the
            # same bytes, `--force` of an identical run, is the same result).
            changed = [v for v in used if v.changed() and not _same_bytes(store, v)]
            if not changed:
                return res
            con.close()
            con = None
        v = changed[0]
        raise WmbenchError(f"artifact {v.ref.kind}/{v.ref.key} changed while the query read "
                           f"it ({QUERY_ATTEMPTS} times); run the query again")
    except duckdb.Error as e:
        msg = duckdb_message(e)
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


QUERY_ATTEMPTS = 3


def _same_bytes(store: Store, v) -> bool:
    """The artifact now holds the very bytes ``v`` was checked with (and verifies)."""
    try:
        man = store.manifest(v.ref.kind, v.ref.key)
    except WmbenchError:
        return False
    return man.get("sha256") == v.manifest.get("sha256") and \
        store.verify(v.ref.kind, v.ref.key) is None


def sql_arrow(con: duckdb.DuckDBPyConnection, text: str, params=None) -> pa.Table:
    """Run one statement and return Arrow (``to_arrow_table`` in DuckDB 2, ``arrow`` before)."""
    rel = con.sql(text, params=params or None)
    if rel is None:  # a statement without a result (CREATE ...)
        return pa.table({})
    fn = getattr(rel, "to_arrow_table", None) or rel.arrow
    return fn()
