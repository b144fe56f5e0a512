"""What an artifact of a kind promises, checked whenever the store verifies it.

A manifest's sha256 says the Parquet bytes are the bytes written with that manifest; it
cannot say the manifest itself is honest (anyone who rewrites the data can rewrite the
hash). What cannot be forged is the key: ``key = artifact_key(kind, config, inputs)``,
so a manifest whose config hashes to its file name describes the unit that key names,
and that config says what the table must hold. A :class:`Contract` is that promise:

* ``key_kind``: the kind whose key the config and inputs hash to (a companion table,
  ``replay_steps``, shares its unit's key: ``replay``); registered with the function, and
  checked first;
* ``columns``: required columns and their Arrow types (more columns are allowed; a
  tuple of types: any of them, e.g. a checkpoint's float32 or float64 values);
* ``rows``: the exact row count, when the unit fixes it (one row per seed it covers, or
  per seed and step);
* ``unique``: columns whose values, together, identify one row (one row per covered run);
* ``constant``: columns every row holds the same value in (the unit's observer and
  condition; ``artifact`` = the key, always);
* ``within``: columns whose values lie in a set or a range (the unit's seeds, steps
  ``0..T-1``): with ``unique`` and ``rows`` this is exactly one row per covered run.

The store owns the registry: ``register_contract(kind, fn, key_kind)``; for an artifact
whose config hashes to its key, ``fn(manifest, lookup)`` returns its Contract (None: it
promises nothing more). An artifact whose config does not hash to its key is not the
unit's that key names (a table a Store user wrote under a key of their own): no contract,
and never a cache hit. ``lookup(kind, key)`` gives
an upstream artifact's manifest (a replay covers the seeds of its trajectories), or None.
The built-in kinds register theirs in ``wmbench.store.contracts_builtin``, which the
store loads on first use (``wmbench.store.store.contracts``). Checks read the Parquet footer (schema, row count, column statistics) and,
for ``unique``/``within`` and constants the statistics cannot prove, only those columns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

Lookup = Callable[[str, str], dict[str, Any] | None]
ContractFn = Callable[[dict[str, Any], Lookup], "Contract | None"]


class ContractError(ValueError):
    """A manifest whose config is not what a unit of its kind writes."""


@dataclass(frozen=True)
class Contract:
    key_kind: str
    columns: Mapping[str, pa.DataType | tuple[pa.DataType, ...]]
    rows: int | None = None
    unique: tuple[str, ...] = ()
    constant: Mapping[str, Any] = field(default_factory=dict)
    within: Mapping[str, range | frozenset] = field(default_factory=dict)


_REGISTRY: dict[str, tuple[str, ContractFn]] = {}


def register_contract(kind: str, fn: ContractFn, key_kind: str | None = None) -> None:
    """Make ``fn`` the contract of ``kind`` (a later registration replaces it).
    ``key_kind``: the kind whose key its artifacts' config and inputs hash to (default
    ``kind``; a companion table: its unit's kind). An artifact whose config does not hash
    to its key is not a unit's (``fn`` is not asked): it promises nothing more, and the
    planner never takes it for a cache hit."""
    _REGISTRY[kind] = (key_kind or kind, fn)


def contract_fn(kind: str) -> tuple[str, ContractFn] | None:
    """(key kind, contract function) registered for ``kind`` (None: it promises nothing
    more than any artifact)."""
    return _REGISTRY.get(kind)


def registered_kinds() -> list[str]:
    return sorted(_REGISTRY)


def _same_type(have: pa.DataType, want: pa.DataType) -> bool:
    if pa.types.is_list(want):
        return pa.types.is_list(have) and _same_type(have.value_type, want.value_type)
    return have.equals(want)


def check_schema(c: Contract, schema: pa.Schema) -> str | None:
    """Why ``schema`` (from the footer) breaks the contract, or None."""
    have = {f.name: f.type for f in schema}
    if len(have) != len(schema):
        return "a column name appears twice"
    missing = [n for n in c.columns if n not in have]
    if missing:
        return f"column(s) {', '.join(missing[:4])} missing"
    for name, want in c.columns.items():
        wants = want if isinstance(want, tuple) else (want,)
        if not any(_same_type(have[name], w) for w in wants):
            shown = " or ".join(str(w) for w in wants)
            return f"column {name} is {have[name]}, expected {shown}"
    return None


def check_rows(c: Contract, n_rows: int) -> str | None:
    if c.rows is not None and n_rows != c.rows:
        return f"{n_rows} rows where its unit covers {c.rows}"
    return None


def _constant_by_stats(meta: pq.FileMetaData, index: int, value: Any) -> bool:
    """True when every row group's statistics prove the column holds only ``value``."""
    for g in range(meta.num_row_groups):
        col = meta.row_group(g).column(index)
        st = col.statistics
        if st is None or not st.has_min_max or st.null_count is None or st.null_count:
            return False
        if st.min != value or st.max != value or st.num_values != col.num_values:
            return False
    return True


def columns_to_read(c: Contract, meta: pq.FileMetaData) -> tuple[list[str], list[str]]:
    """(constant columns the statistics do not prove, every column to read)."""
    index = {n: i for i, n in enumerate(meta.schema.names)}  # flat tables: leaf = column
    unproved = [n for n, v in c.constant.items()
                if n not in index or not _constant_by_stats(meta, index[n], v)]
    need = list(dict.fromkeys([*unproved, *c.unique, *c.within]))
    return unproved, need


def check_table(c: Contract, table: pa.Table, unproved: list[str]) -> str | None:
    """The value checks on the columns :func:`columns_to_read` named."""
    import pyarrow.compute as pc

    n = table.num_rows
    for name in unproved:
        col = table.column(name)
        want = c.constant[name]
        if col.null_count or (n and not pc.all(pc.equal(col, pa.scalar(want, col.type))
                                               ).as_py()):
            shown = repr(want) if len(repr(want)) < 40 else repr(want)[:37] + "..."
            return f"column {name} is not {shown} in every row"
    for name, dom in c.within.items():
        col = table.column(name)
        if col.null_count:
            return f"column {name} has nulls"
        if n == 0:
            continue
        if isinstance(dom, range):
            lo, hi = pc.min_max(col).values()
            if lo.as_py() < dom.start or hi.as_py() >= dom.stop:
                return (f"column {name} has values outside {dom.start}..{dom.stop - 1} "
                        "(rows of another unit)")
        elif not pc.all(pc.is_in(col, value_set=pa.array(sorted(dom), col.type))).as_py():
            return f"column {name} has values its unit does not cover (rows of another unit)"
    if c.unique and n:
        cols = [table.column(u) for u in c.unique]
        if any(col.null_count for col in cols):
            return f"column(s) {', '.join(c.unique)} have nulls"
        dups = _duplicates([_codes(col) for col in cols])
        if dups:
            return (f"{dups} duplicated row(s): one row per "
                    f"({', '.join(c.unique)}) expected")
    return None


def _codes(col) -> np.ndarray:
    """An integer array whose equal entries are the column's equal values."""
    import pyarrow.compute as pc

    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    if pa.types.is_integer(arr.type):
        return arr.to_numpy()
    return pc.dictionary_encode(arr).indices.to_numpy()


def _duplicates(codes: list[np.ndarray]) -> int:
    """Rows whose values in every column repeat an earlier row's."""
    order = np.lexsort(codes[::-1])
    same = np.ones(max(len(order) - 1, 0), dtype=bool)
    for c in codes:
        s = c[order]
        same &= s[1:] == s[:-1]
    return int(same.sum())
