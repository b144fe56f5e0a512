"""Contracts (wmbench.store.contract): an artifact whose config hashes to its key keeps
what its unit promises (columns and types, one row per covered run, the artifact column
equal to its key), checked on the footer where it can be and on the hashed bytes; a
manifest rewritten to match altered data is damage, never a cache hit."""

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from wmbench.errors import WmbenchError
from wmbench.store import Store
from wmbench.store.contract import (
    Contract,
    check_schema,
    check_table,
    contract_fn,
    register_contract,
    registered_kinds,
)
from wmbench.store.store import artifact_key, contracts

contracts()  # the built-in kinds registered

CFG = {"protocol": "toy", "seeds": 3, "observer": {"name": "dr"}}


def _toy(man, lookup):
    cfg = man["config"]
    return Contract("toy", {"observer": pa.string(), "seed": pa.int64(),
                            "artifact": pa.string()},
                    rows=cfg["seeds"], unique=("seed",),
                    constant={"observer": cfg["observer"]["name"], "artifact": man["key"]},
                    within={"seed": range(cfg["seeds"])})


@pytest.fixture
def toy():
    from wmbench.store import contract

    register_contract("toy", _toy)
    yield artifact_key("toy", CFG)
    contract._REGISTRY.pop("toy")


def _good(n=3):
    return pa.table({"observer": ["dr"] * n, "seed": pa.array(range(n), pa.int64())})


def _forge(st: Store, key: str, table: pa.Table) -> None:
    """Replace the Parquet file and rewrite the manifest to match (sha256, size, rows)."""
    r = st.ref("toy", key)
    if "artifact" not in table.column_names:
        table = table.append_column("artifact", pa.array([key] * table.num_rows, pa.string()))
    pq.write_table(table, r.path, write_page_checksum=True)
    data = r.path.read_bytes()
    man = json.loads(r.manifest_path.read_text())
    import hashlib
    man.update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data), rows=table.num_rows)
    r.manifest_path.write_text(json.dumps(man))


def test_every_builtin_kind_has_one_entry():
    assert {"trajectories", "replay", "replay_steps", "closedloop", "closedloop_steps",
            "rollout", "errorshape", "errorshape_steps", "dataset", "checkpoint",
            "train_history", "rank", "rank_conditions", "rank_replicates",
            "rank_resamples"} <= set(registered_kinds())
    assert contract_fn("replay_steps")[0] == "replay"  # a companion shares its unit's key


def test_the_store_layer_does_not_import_the_runs_layer():
    import ast
    from pathlib import Path

    import wmbench.store

    for f in Path(wmbench.store.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.startswith(("wmbench.runs", "wmbench.stats")) for n in names), f


@pytest.mark.parametrize("table,reason", [
    (_good().drop_columns(["observer"]), "observer missing"),
    (_good().set_column(1, "seed", pa.array(["0", "1", "2"])), "seed is string"),
    (pa.concat_tables([_good(), _good()]), "6 rows where its unit covers 3"),
    (_good().slice(0, 0), "0 rows where its unit covers 3"),
    (pa.table({"observer": ["dr"] * 3, "seed": pa.array([0, 0, 2], pa.int64())}),
     "1 duplicated row"),
    (pa.table({"observer": ["dr"] * 3, "seed": pa.array([0, 1, 7], pa.int64())}),
     "outside 0..2"),
    (pa.table({"observer": ["ekf"] * 3, "seed": pa.array([0, 1, 2], pa.int64())}),
     "observer is not 'dr'"),
    (_good().append_column("artifact", pa.array(["f" * 20] * 3)), "artifact is not"),
])
def test_a_forged_table_breaks_the_contract(tmp_path, toy, table, reason):
    st = Store(tmp_path)
    st.write("toy", toy, _good(), CFG)
    assert st.verify("toy", toy) is None
    _forge(st, toy, table)
    why = Store(tmp_path).verify("toy", toy)
    assert why is not None and reason in why, why
    with pytest.raises(WmbenchError, match="contract"):
        Store(tmp_path).read("toy", toy)


def test_an_edited_config_no_longer_hashes_to_its_key(tmp_path, toy):
    st = Store(tmp_path)
    st.write("toy", toy, _good(), CFG)
    r = st.ref("toy", toy)
    man = json.loads(r.manifest_path.read_text())
    man["config"]["seeds"] = 6
    r.manifest_path.write_text(json.dumps(man))
    _forge(st, toy, pa.concat_tables([_good(), _good()]))
    assert "do not hash to its key" in Store(tmp_path).verify("toy", toy)
    # a manifest rewritten into a table without a unit config is no cache hit either
    man = json.loads(r.manifest_path.read_text())
    man["config"] = {"c": 1}
    r.manifest_path.write_text(json.dumps(man))
    assert Store(tmp_path).verify("toy", toy) is None  # a table of a Store user's own ...
    assert "hash" in Store(tmp_path).verify("toy", toy, require_contract=True)  # ... not U's


def test_a_table_that_breaks_its_contract_is_never_written(tmp_path, toy):
    st = Store(tmp_path)
    with pytest.raises(WmbenchError, match="internal error.*contract.*nothing was written"):
        st.write("toy", toy, pa.concat_tables([_good(), _good()]), CFG)
    assert not any(tmp_path.rglob("*.parquet")) and not any(tmp_path.rglob("*.tmp-*"))


def test_the_contract_reads_only_what_the_footer_cannot_prove(tmp_path, toy, monkeypatch):
    st = Store(tmp_path)
    st.write("toy", toy, _good(), CFG)
    st.flush_journal()
    read = []
    real = pq.ParquetFile.read

    def spy(self, columns=None, **kw):
        read.append(tuple(columns or ()))
        return real(self, columns=columns, **kw)

    monkeypatch.setattr(pq.ParquetFile, "read", spy)
    assert Store(tmp_path / "none").verify("toy", toy) == "not in the store"
    fresh = Store(tmp_path)
    fresh._journal_read, fresh._verified = True, {}  # no earlier pass to trust
    assert fresh.verify("toy", toy) is None
    assert read == [("seed",)]  # observer and artifact: proved by the column statistics
    # an earlier pass of these very files (the journal) is trusted for the contract; the
    # bytes are still hashed
    read.clear()
    assert Store(tmp_path).scan().problems == [] and read == []


def test_check_functions_on_small_tables():
    c = Contract("k", {"a": pa.int64(), "v": pa.list_(pa.float64())}, unique=("a", "b"),
                 within={"a": frozenset({1, 2})})
    assert check_schema(c, pa.schema([("a", pa.int64()), ("v", pa.list_(pa.float64()))])) \
        is None
    assert "expected" in check_schema(c, pa.schema([("a", pa.int32()), ("v", pa.float64())]))
    t = pa.table({"a": [1, 2, 2], "b": ["x", "x", "y"]})
    assert check_table(c, t, []) is None
    assert "duplicated" in check_table(c, pa.table({"a": [1, 1], "b": ["x", "x"]}), [])
    assert "does not cover" in check_table(c, pa.table({"a": [1, 3], "b": ["x", "y"]}), [])
