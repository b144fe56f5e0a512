"""wmbench diff STORE_A STORE_B (wmbench.store.diff, api.diff): artifacts in one store only,
and the summary numbers of units in both whose bytes differ (same key, or same slot)."""

from __future__ import annotations

import csv
import io
import json
import shutil

import pyarrow as pa
import pyarrow.compute as pc
import pytest
from cliutil import one_error_line, runner, wm

from wmbench import api
from wmbench.cli import app, common
from wmbench.store import Store
from wmbench.store.diff import compare_tables, summarize
from wmbench.store.store import artifact_key


def _label_key(store: Store, kind: str, label: str) -> str:
    (key,) = [m["key"] for m in store.list(kind) if m["label"] == label]
    return key


def _rewrite(store: Store, kind: str, key: str, table: pa.Table, moved: bool = False
             ) -> str:
    """Write ``table`` as the artifact (kind, key) with its own manifest's config, inputs,
    slot and label; ``moved``: the same unit under another key (as after a version bump:
    one more config field). Returns the key written."""
    man = store.manifest(kind, key)
    extra = {k: man[k] for k in ("slot", "label", "command") if k in man}
    config = man["config"]
    if moved:
        store.remove(kind, key)
        config = {**config, "note": "another code version"}
        key = artifact_key(kind, config, man.get("inputs"))
    store.write(kind, key, table.drop_columns(["artifact"]), config, man.get("inputs"),
                extra=extra)
    return key


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """A: closedloop dr,ekf @ nominal x 2 seeds. B: a copy where ekf's ct_rmse_m of seed 0
    is 1 m higher, dr's artifact is stored under another key (same slot, same numbers), and
    dr @ compound is added."""
    root = tmp_path_factory.mktemp("diff")
    a, b = root / "a", root / "b"
    res = wm(a, "closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2", "-q")
    assert res.exit_code == 0, res.output
    shutil.copytree(a, b)
    sb = Store(b)
    ekf = _label_key(sb, "closedloop", "ekf @ nominal")
    t = sb.read("closedloop", ekf)
    ct = t["ct_rmse_m"].to_pylist()
    bumped = [v + 1.0 if s == 0 else v for v, s in zip(ct, t["seed"].to_pylist(), strict=True)]
    t = t.set_column(t.schema.get_field_index("ct_rmse_m"), "ct_rmse_m", pa.array(bumped))
    _rewrite(sb, "closedloop", ekf, t)
    dr = _label_key(sb, "closedloop", "dr @ nominal")
    moved = _rewrite(sb, "closedloop", dr, sb.read("closedloop", dr), moved=True)
    res = wm(b, "closedloop", "-o", "dr", "-c", "compound", "--seeds", "2", "-q")
    assert res.exit_code == 0, res.output
    mean_a = sum(ct) / len(ct)
    return a, b, ekf, (dr, moved), mean_a


def test_api_diff(stores):
    a, b, ekf, dr, mean_a = stores
    d = api.diff(a, b)
    assert d.only_a == ()
    assert [(x.kind, x.label) for x in d.only_b] == [("closedloop", "dr @ compound")]
    by_label = {c.label: c for c in d.changed}
    assert set(by_label) == {"ekf @ nominal", "dr @ nominal"}
    e = by_label["ekf @ nominal"]
    assert (e.key_a, e.key_b) == (ekf, ekf)
    # only the number that changed, as the mean over the two seeds: +1 m on one seed
    assert [(n.where, n.number) for n in e.numbers] == [
        ("observer=ekf, condition=nominal", "ct_rmse_m")]
    (n,) = e.numbers
    assert n.a == pytest.approx(mean_a) and n.delta == pytest.approx(0.5)
    moved = by_label["dr @ nominal"]  # same slot under another key: matched, no number moved
    assert (moved.key_a, moved.key_b) == dr and dr[0] != dr[1] and moved.numbers == ()
    assert d.same == 0
    assert api.diff(a, a).empty and api.diff(a, a).same == 2
    # a tolerance above the change hides it
    assert all(not c.numbers for c in api.diff(a, b, tolerance=0.6).changed)


def test_summary_rules():
    t = pa.table({"observer": ["x", "x", "y"], "condition": ["n"] * 3, "seed": [0, 1, 0],
                  "v": [1.0, 3.0, 5.0], "artifact": ["k"] * 3})
    assert summarize(t) == {"observer=x, condition=n": {"v": 2.0},
                            "observer=y, condition=n": {"v": 5.0}}
    # a rollout-like table is read at its horizon (pos@H), h is an index, not a number
    r = pa.table({"observer": ["x"] * 3, "h": [1, 2, 2], "horizon": [2, 2, 2],
                  "pos": [9.0, 1.0, 3.0]})
    assert summarize(r) == {"observer=x": {"horizon": 2.0, "pos": 2.0}}
    t2 = t.filter(pc.equal(t["observer"], "x"))
    numbers, only_a, only_b = compare_tables(t, t2)
    assert numbers == () and only_a == ("observer=y, condition=n",) and only_b == ()


def test_cli_json_csv_and_table(stores):
    a, b, ekf, _, _ = stores
    res = runner.invoke(app, ["diff", str(a), str(b), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert (out["only_a"], out["only_b"], out["changed"]) == (0, 1, 2)
    rows = {(r["status"], r["label"]) for r in out["rows"]}
    assert ("only_b", "dr @ compound") in rows and ("bytes_differ", "dr @ nominal") in rows
    res = runner.invoke(app, ["diff", str(a), str(b), "--csv"])
    assert res.exit_code == 0, res.output
    recs = list(csv.DictReader(io.StringIO(res.stdout)))
    (ch,) = [r for r in recs if r["status"] == "changed"]
    assert ch["key_a"] == ekf and ch["number"] == "ct_rmse_m"
    assert float(ch["delta"]) == pytest.approx(0.5)  # full precision, not a rounded string
    console = common.stdout.real()
    old = console._width
    try:
        for width in (80, 100, 120):
            console.width = width
            res = runner.invoke(app, ["diff", str(a), str(b)])
            assert res.exit_code == 0, res.output
            lines = res.stdout.splitlines()
            assert max(len(x) for x in lines) <= width, width
            assert "…" not in res.stdout and ekf in res.stdout and "ct_rmse_m" in res.stdout
    finally:
        console._width = old
    assert "0 identical, 2 changed, 0 only in A" in res.stderr


def test_bad_stores(stores, tmp_path):
    a = stores[0]
    line = one_error_line(runner.invoke(app, ["diff", str(a), str(tmp_path / "nope")]))
    assert "STORE_B" in line and "no such folder" in line
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "x.txt").write_text("mine")
    line = one_error_line(runner.invoke(app, ["diff", str(tmp_path / "notes"), str(a)]))
    assert "STORE_A" in line and "not a wmbench store" in line
    (tmp_path / "file").write_text("x")
    assert "not a folder" in one_error_line(runner.invoke(app, ["diff", str(a),
                                                                str(tmp_path / "file")]))
