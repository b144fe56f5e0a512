"""A hostile store (issue 25, themes 1-3): wrong numbers are never served, one bad file
breaks no command, and no store command reads through, writes, moves or deletes anything
outside the store. Every fixture is built here, on a scratch store of real artifacts."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from cliutil import one_error_line, wm
from storeutil import CLI, CLOSEDLOOP, keys, no_traceback, paths, scratch

import wmbench.store.store as store_mod


@pytest.fixture
def store(tmp_path):
    return scratch(tmp_path / "store")


def _forge(store: Path, key: str, table: pa.Table, manifest=None) -> None:
    """Replace a closedloop artifact's table and rewrite its manifest to match: what an
    editor who knows the format does (sha256, size, rows and columns all agree)."""
    pq_path, js_path = paths(store, key)
    pq.write_table(table, pq_path, write_page_checksum=True)
    data = pq_path.read_bytes()
    man = json.loads(js_path.read_text())
    man.update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data),
               rows=table.num_rows, columns=table.column_names)
    if manifest is not None:
        man = manifest(man)
    js_path.write_text(json.dumps(man))


def _table(store, key):
    return pq.read_table(paths(store, key)[0])


def _set(t: pa.Table, name: str, values, type_=None) -> pa.Table:
    i = t.column_names.index(name)
    return t.set_column(i, name, pa.array(values, type_ or t.schema.field(i).type))


FORGED = {  # name -> (store, bad key, other key) -> forged table (or manifest edit)
    "rows_of_another_artifact": lambda s, b, o: _table(s, o),
    "ct_rmse_m_dropped": lambda s, b, o: _table(s, b).drop_columns(["ct_rmse_m"]),
    "observer_dropped": lambda s, b, o: _table(s, b).drop_columns(["observer"]),
    "duplicated_rows": lambda s, b, o: pa.concat_tables([_table(s, b), _table(s, b)]),
    "zero_rows": lambda s, b, o: _table(s, b).slice(0, 0),
    "seed_of_another_type": lambda s, b, o: _set(_table(s, b), "seed", ["0", "1"],
                                                 pa.string()),
    "a_seed_twice": lambda s, b, o: _set(_table(s, b), "seed", [0, 0]),
    "a_seed_not_covered": lambda s, b, o: _set(_table(s, b), "seed", [0, 7]),
    "another_observer": lambda s, b, o: _set(_table(s, b), "observer", ["x", "x"]),
    "artifact_column_of_another_key": lambda s, b, o: _set(_table(s, b), "artifact",
                                                           [o, o]),
}


@pytest.mark.parametrize("name", sorted(FORGED))
def test_a_manifest_rewritten_to_match_altered_data_is_damage(store, name):
    """Theme 1, cause: verification checked the bytes against the manifest only, not
    what the unit promises (wmbench.store.contract)."""
    good = {k: paths(store, k)[0].read_bytes() for k in keys(store)}
    bad, ok = keys(store)
    _forge(store, bad, FORGED[name](store, bad, ok))

    res = wm(store, "artifacts", "verify", "--json")
    assert res.exit_code == 1, res.output
    (p,) = json.loads(res.stdout)["problems"]
    assert p["key"] == bad and "contract" in p["reason"], p

    # the view skips it with one warning naming the repair, and works
    res = wm(store, "sql", "SELECT count(*) AS n, min(artifact) AS a FROM closedloop",
             "--json")
    no_traceback(res)
    assert res.exit_code == 0 and json.loads(res.stdout) == [{"n": 2, "a": ok}]
    assert f"skipping damaged artifact closedloop/{bad}" in res.stderr
    assert "verify --repair" in res.stderr

    # the planner recomputes it, saying so: the very bytes of the original
    res = wm(store, *CLOSEDLOOP)
    assert res.exit_code == 0, res.output
    assert f"recomputing damaged artifact closedloop/{bad}" in res.stderr
    assert {k: paths(store, k)[0].read_bytes() for k in keys(store)} == good


def test_an_edited_config_is_no_cache_hit(store):
    """Theme 1: the config (what the contract is read from) must hash to the key."""
    bad, _ = keys(store)
    _forge(store, bad, pa.concat_tables([_table(store, bad)] * 2),
           lambda m: {**m, "config": {**m["config"], "seeds": 4}})
    res = wm(store, *CLOSEDLOOP)
    assert res.exit_code == 0 and f"recomputing damaged artifact closedloop/{bad}" in res.stderr
    assert "do not hash to its key" in res.stderr


def _rot(store: Path, key: str, column="ct_rmse_m", factor=3.0) -> None:
    """Change a value in place and leave every signature the journal knows as it was:
    what a change below the file system (bit rot) looks like to wmbench."""
    p, j = paths(store, key)
    before = os.stat(p)
    t = _table(store, key)
    t = _set(t, column, [v * factor for v in t.column(column).to_pylist()])
    pq.write_table(t, p, write_page_checksum=True)
    data = p.read_bytes()
    if len(data) < before.st_size:
        data += b"\0" * (before.st_size - len(data))
    with open(p, "r+b") as f:
        f.write(data[:before.st_size])
    # the journal says these very files (their signatures now) passed every check
    sig = store_mod._signature(store_mod.Store(store).ref("closedloop", key))
    with open(store / ".verified", "a") as f:
        f.write(store_mod._journal_line("closedloop", key, sig, True) + "\n")


def test_summaries_read_only_verified_bytes(store):
    """Theme 1, cause: summaries (and compare, rank, the report: every SQL file over
    artifacts) read Parquet by path after the planner had trusted the journal. Now each
    file is read through the store (hashed as parsed) and handed to DuckDB as Arrow."""
    res = wm(store, *CLOSEDLOOP, "--json")
    truth = {(r["observer"], r["metric"]): r["mean"] for r in json.loads(res.stdout)["summary"]}
    bad = keys(store)[0]
    _rot(store, bad)
    res = wm(store, *CLOSEDLOOP, "--json")
    no_traceback(res)
    assert res.exit_code == 2 and res.stdout == ""
    line = one_error_line(res)
    assert f"closedloop/{bad} is corrupted" in line and "verify --repair" in line
    # the repair named fixes it, and the numbers are the true ones again
    assert wm(store, "artifacts", "verify", "--repair").exit_code == 0
    res = wm(store, *CLOSEDLOOP, "--json")
    assert {(r["observer"], r["metric"]): r["mean"]
            for r in json.loads(res.stdout)["summary"]} == truth
    # compare reads through the same door
    _rot(store, keys(store)[0])
    res = wm(store, "compare", "ekf", "dr", "-m", "closedloop_ct", "-c", "nominal",
             "--seeds", "2")
    no_traceback(res)
    assert res.exit_code == 2 and "is corrupted" in res.stderr


def test_sql_refuses_a_result_read_from_files_that_changed(store, monkeypatch):
    """Theme 1: `wmbench sql` reads by path the files its scan hashed; a file that changes
    while the query runs (other bytes) fails the query instead of giving a mixed result;
    a rewrite of the very same bytes (identical --force runs) is no change."""
    import wmbench.store.views as views

    real = views.sql_arrow
    key = keys(store)[0]
    p, j = paths(store, key)
    good, man = p.read_bytes(), json.loads(j.read_text())
    n = [0]

    def same(con, text, params=None):
        p.write_bytes(good)  # a rewrite of the same bytes: a new ctime
        return real(con, text, params)

    def other(con, text, params=None):  # a writer replacing it with another valid table
        n[0] += 1
        t = _table(store, key).drop_columns(["artifact"])
        t = _set(t, "ct_rmse_m", [v + n[0] for v in t.column("ct_rmse_m").to_pylist()])
        store_mod.Store(store).write("closedloop", key, t, man["config"], man["inputs"])
        return real(con, text, params)

    monkeypatch.setattr(views, "sql_arrow", same)
    res = wm(store, "sql", "SELECT count(*) AS n FROM closedloop", "--json")
    assert res.exit_code == 0 and json.loads(res.stdout) == [{"n": 4}]
    monkeypatch.setattr(views, "sql_arrow", other)
    line = one_error_line(wm(store, "sql", "SELECT count(*) FROM closedloop"))
    assert "changed while the query read it" in line and n[0] == 3


# ---------------------------------------------------------------- theme 2: one bad file
COMMANDS = [("artifacts", "list"), ("sql", "SELECT count(*) FROM closedloop"),
            ("artifacts", "verify"), ("artifacts", "show", "KEY"), CLOSEDLOOP,
            ("artifacts", "rm", "--key", "KEY", "--dry-run"), ("artifacts", "verify",
                                                               "--repair")]


def test_a_manifest_nested_1200_deep_is_one_damaged_artifact(store):
    """Theme 2, cause: manifests were parsed without a bound on nesting (RecursionError in
    every command that lists the store)."""
    bad = keys(store)[0]
    js = paths(store, bad)[1]
    js.write_text(js.read_text()[:-1] + ', "deep": ' + "[" * 1200 + "]" * 1200 + "}")
    for args in COMMANDS:
        res = wm(store, *[bad if a == "KEY" else a for a in args])
        no_traceback(res)
        assert res.exit_code in (0, 1, 2), (args, res.output)
        assert "RecursionError" not in res.output
    assert json.loads(js.read_text())["key"] == bad  # closedloop recomputed it


def test_a_huge_sparse_file_is_not_read(store):
    """Theme 2, cause: the Parquet file was read whole before its size was compared."""
    bad = keys(store)[0]
    p = paths(store, bad)[0]
    with open(p, "r+b") as f:
        f.truncate(4 << 30)  # 4 GiB, sparse: no disk used
    code = ("import atexit, resource, sys\nfrom wmbench.cli import main\n"
            "sys.argv = ['wmbench', '--store', sys.argv[1], 'artifacts', 'verify', '--json']\n"
            "atexit.register(lambda: print('MAXRSS', resource.getrusage("
            "resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr))\nmain()\n")
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-c", code, str(store)], capture_output=True,
                         text=True, timeout=120)
    assert time.monotonic() - t0 < 30
    assert res.returncode == 1 and "size 4294967296 bytes" in res.stdout, res.stderr
    rss_kb = int(res.stderr.split("MAXRSS")[1].split()[0])
    assert rss_kb < 1_000_000, rss_kb  # far below the 4 GiB a whole read would take


@pytest.mark.parametrize("what", ["journal", "manifest", "parquet"])
def test_a_fifo_blocks_nothing(store, what):
    """Theme 2, cause: store files were opened with a blocking open (a FIFO without a
    writer hangs every command)."""
    bad = keys(store)[0]
    target = {"journal": store / ".verified", "manifest": paths(store, bad)[1],
              "parquet": paths(store, bad)[0]}[what]
    target.unlink(missing_ok=True)
    os.mkfifo(target)
    for args in (CLOSEDLOOP, ("artifacts", "verify"), ("sql", "SELECT 1")):
        res = subprocess.run([*CLI, "--store", str(store), *args], capture_output=True,
                             text=True, timeout=60)
        assert "Traceback" not in res.stderr, res.stderr
        assert res.returncode in (0, 1), (args, res.stderr)
    assert os.path.exists(target)  # a FIFO journal is left alone (not written, not read)


def test_an_unreadable_kind_folder_is_reported(store, monkeypatch):
    """Theme 2, cause: an unreadable folder was silently left out of `list`/`verify`, and
    an exists() that met it raised (a traceback in `replay`). Simulated (the tests may run
    as root, whom chmod does not stop)."""
    d = store / "closedloop"
    real_scandir, real_lstat = store_mod._scandir, os.lstat

    def scandir(p):
        if Path(p) == d:
            raise PermissionError(13, "Permission denied")
        return real_scandir(p)

    def lstat(p, *a, **k):
        if Path(p).parent == d:
            raise PermissionError(13, "Permission denied")
        return real_lstat(p, *a, **k)

    monkeypatch.setattr(store_mod, "_scandir", scandir)
    res = wm(store, "artifacts", "verify", "--json")
    assert res.exit_code == 1
    (p,) = json.loads(res.stdout)["problems"]
    assert p["kind"] == "closedloop" and "unreadable" in p["reason"]
    res = wm(store, "artifacts", "list")
    assert res.exit_code == 0 and "skipping folder closedloop/" in res.stderr
    monkeypatch.setattr(store_mod.os, "lstat", lstat)
    res = wm(store, *CLOSEDLOOP)
    no_traceback(res)
    assert res.exit_code in (0, 2)


# ---------------------------------------------------------------- theme 3: outside
def _outside(tmp_path: Path) -> Path:
    out = tmp_path / "outside"
    (out / "keep").mkdir(parents=True)
    (out / "notes.txt").write_text("the user's notes")
    (out / f"{'a' * 20}.json").write_text("{}")
    (out / f"{'b' * 20}.parquet").write_bytes(b"PAR1")
    (out / f"{'c' * 20}.parquet.tmp-1-1").write_bytes(b"x")  # a dead writer's temp name
    return out


def _state(d: Path) -> dict:
    return {p.relative_to(d).as_posix(): (p.read_bytes() if p.is_file() else None,
                                          p.stat().st_mtime_ns)
            for p in sorted(d.rglob("*"))}


@pytest.mark.parametrize("link", ["kind_folder", "quarantine", "journal"])
def test_nothing_outside_the_store_is_touched_through_a_link(store, tmp_path, link):
    """Theme 3, cause: the store followed symbolic links under its root (gc --temp and
    rm --kind deleted out there, verify --repair moved files there, every command appended
    to an outside .verified)."""
    out = _outside(tmp_path)
    bad = keys(store)[0]
    if link == "kind_folder":
        (store / "replay").symlink_to(out, target_is_directory=True)
    elif link == "quarantine":
        (store / ".quarantine").symlink_to(out, target_is_directory=True)
        paths(store, bad)[0].write_bytes(b"damaged")  # something for --repair to move
    else:
        (out / ".verified").write_text("")
        (store / ".verified").unlink(missing_ok=True)
        (store / ".verified").symlink_to(out / ".verified")
    before = _state(out)
    for args in (("artifacts", "gc", "--temp", "--max-age", "0"),
                 ("artifacts", "rm", "--kind", "replay"), ("artifacts", "verify", "--repair"),
                 CLOSEDLOOP, ("sql", "SELECT 1"), ("artifacts", "rm", "--all")):
        res = wm(store, *args)
        no_traceback(res)
        assert res.exit_code in (0, 1, 2), (args, res.output)
        assert _state(out) == before, args
    # a process that ends writes its journal (an exit handler): not through the link
    res = subprocess.run([*CLI, "--store", str(store), *CLOSEDLOOP], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert _state(out) == before


def test_the_store_root_is_validated(tmp_path, monkeypatch):
    """Theme 3, cause: `--store ''` was the current directory, and `rm --all` removed any
    empty folder with a kind-like name (the user's ./build and ./notes)."""
    project = tmp_path / "project"
    for d in ("build", "notes", "src"):
        (project / d).mkdir(parents=True)
    (project / "src" / "main.py").write_text("print('hi')\n")
    monkeypatch.chdir(project)
    before = _state(project)
    line = one_error_line(wm("", "artifacts", "rm", "--all"))
    assert "store path is empty" in line
    line = one_error_line(wm(".", "artifacts", "rm", "--all"))
    assert "does not look like a wmbench store" in line
    for args in (("artifacts", "gc", "--temp"), ("artifacts", "verify", "--repair")):
        assert "does not look like a wmbench store" in one_error_line(wm(".", *args))
    assert _state(project) == before
    # in a real store, rm --all removes the kind folders it emptied, nothing else
    store = scratch(tmp_path / "store")
    (store / "build").mkdir()
    assert wm(store, "artifacts", "rm", "--all").exit_code == 0
    assert sorted(p.name for p in store.iterdir() if p.is_dir()) == ["build"]


@pytest.mark.parametrize("age", ["nan", "inf", "-1"])
def test_gc_max_age_must_be_a_finite_number(store, age):
    """Theme 3, cause: `gc --max-age nan` compared as 'older' and removed a live writer's
    temp file."""
    live = store / "closedloop" / f"{keys(store)[0]}.parquet.tmp-{os.getpid()}-1"
    live.write_bytes(b"a write in progress")
    res = wm(store, "artifacts", "gc", "--temp", "--max-age", age)
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert live.exists()
