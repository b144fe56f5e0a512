"""Executors: serial, ``--jobs 2`` and a Dask cluster give byte-identical artifacts; failures.

The Dask tests start a ``LocalCluster`` (2 worker processes, one thread each) once for
the module, after putting the test's plug-in modules on ``PYTHONPATH`` so that the
workers can import them. They are skipped when the ``dask`` extra is not installed.
"""

import json
import os
import sys
import time
from pathlib import Path

# Imported before the cluster's threads start: pytest rewrites this plug-in's modules
# with ast.parse when they are first imported, and CPython 3.11's AST conversion is not
# safe beside another thread doing the same (gh-106905: a spurious SystemError).
import hypothesis  # noqa: F401
import pytest
from cliutil import artifacts, one_error_line, wm
from plugin_src import FLAKY, TASKS

from wmbench.runs import base as tasks_mod
from wmbench.runs.base import Part
from wmbench.runs.base import chunks as _chunks
from wmbench.runs.execute import Failure, PoolExecutor, make_executor

TINY = """
schema = 1
[defaults]
curriculum = "tiny"
epochs = 2
batch = 4
steps = 40
[curriculum.tiny]
suffix = ""
train = 8
val = 4
[model.gru_ekf]
arch = "gru"
anchor = "ekf"
[model.ssm_dr]
arch = "ssm"
anchor = "dr"
"""

EVAL = ("--steps", "40")
CL = ("closedloop", "-o", "dr,ekf,gru_ekf", "-c", "nominal,compound", "--seeds", "6", *EVAL)
RO = ("rollout", "-o", "ekf,ssm_dr", "-c", "nominal,compound", "--seeds", "5", *EVAL,
      "--H", "5,20", "--k", "1,inf")


@pytest.fixture(autouse=True)
def _split_small_units(monkeypatch):
    """Split even these small units across workers (the client chunks): the identity
    tests then cover units assembled from seed ranges computed on different workers."""
    monkeypatch.setattr(tasks_mod, "MIN_SPLIT_RUNS", 1)


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    """A directory with the test plug-ins, on sys.path and PYTHONPATH (for every worker)."""
    d = tmp_path_factory.mktemp("plugins")
    (d / "flaky_obs.py").write_text(FLAKY)
    (d / "exec_tasks.py").write_text(TASKS)
    (d / "models.toml").write_text(TINY)
    flag = d / "fail"
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(d))
    mp.setenv("PYTHONPATH", os.pathsep.join([str(d), *filter(None, [os.environ.get(
        "PYTHONPATH")])]))
    mp.setenv("WMBENCH_TEST_FLAKY_FLAG", str(flag))
    mp.setenv("WMBENCH_MODELS", str(d / "models.toml"))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def cluster(plugins):
    """A local Dask cluster: 2 worker processes x 1 thread; the scheduler retries a task
    whose worker died once (default 3) to keep the worker-death test short."""
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        c = LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                         dashboard_address=":0", silence_logs=50)
    try:
        yield c.scheduler_address
    finally:
        c.close()


def parquet_bytes(root: Path) -> dict[str, bytes]:
    """Every Parquet file's bytes; a training history without its ``wall_s`` column (the
    seconds each epoch took: a measurement, the one column no executor can reproduce)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = {}
    for p in root.rglob("*.parquet"):
        data = p.read_bytes()
        if p.parent.name == "train_history":
            t = pq.read_table(p)
            assert "wall_s" in t.column_names
            sink = pa.BufferOutputStream()
            pq.write_table(t.drop_columns(["wall_s"]), sink)
            data = sink.getvalue().to_pybytes()
        out[p.relative_to(root).as_posix()] = data
    return out


def statuses(res) -> dict[str, str]:
    j = json.loads(res.stdout)
    if "models" in j:  # train
        return {m["model"]: m["status"] for m in j["models"]}
    return {a["unit"]: a["status"] for a in j["artifacts"]}


# ---------------------------------------------------------------------------- chunking
def test_chunks_are_balanced_cover_every_seed_and_respect_the_cap():
    class U:
        def __init__(self, key, n):
            self.key, self.seeds = key, tuple(range(n))

    parts = [Part(U("a", 7), 0, 7), Part(U("b", 5), 0, 5), Part(U("c", 9), 2, 9)]
    for cap, n_min in ((100, 1), (100, 4), (5, 1), (5, 8), (3, 2), (1, 1), (100, 50)):
        chunks = _chunks(parts, cap, 1, n_min)
        sizes = [sum(p.n for p in c) for c in chunks]
        assert max(sizes) <= cap and max(sizes) - min(sizes) <= 1, (cap, n_min, sizes)
        assert len(chunks) >= min(n_min, 19)
        covered = [(p.unit.key, s) for c in chunks for p in c for s in range(p.lo, p.hi)]
        assert covered == [(p.unit.key, s) for p in parts for s in range(p.lo, p.hi)]


# ---------------------------------------------------------------------------- identity
def _run_all(store: Path, *opts: str) -> None:
    for args in (("train", "--model", "gru_ekf,ssm_dr"), CL, RO):
        r = wm(store, *opts, *args, "--json")
        assert r.exit_code == 0, (opts, args, r.output)
        assert set(statuses(r).values()) == {"computed"}, (opts, args)


@pytest.fixture(scope="module")
def serial_store(plugins, tmp_path_factory):
    store = tmp_path_factory.mktemp("serial")
    # --workers 1: train alone runs its stacks in 2 processes by default
    r = wm(store, "train", "--model", "gru_ekf,ssm_dr", "--workers", "1", "--json")
    assert r.exit_code == 0, r.output
    for args in (CL, RO):
        r = wm(store, *args, "--json")
        assert r.exit_code == 0, r.output
    files = parquet_bytes(store)
    kinds = {k.split("/")[0] for k in files}
    assert {"checkpoint", "closedloop", "rollout", "trajectories"} <= kinds
    return files


def test_jobs_2_gives_the_serial_bytes(serial_store, tmp_path):
    _run_all(tmp_path / "jobs", "--jobs", "2")
    assert parquet_bytes(tmp_path / "jobs") == serial_store


def test_dask_cluster_gives_the_serial_bytes(serial_store, cluster, tmp_path):
    _run_all(tmp_path / "dask", "--scheduler", cluster)
    assert parquet_bytes(tmp_path / "dask") == serial_store


def test_two_workers_split_units_into_seed_ranges(plugins, tmp_path):
    """The identity tests above cover chunked units: with 2 workers a unit's seeds are
    spread over several tasks (the client reassembles them)."""
    from wmbench import api
    from wmbench.runs.plan import bind_all, plan
    from wmbench.runs.tasks import build_tasks

    res = api.closedloop("dr,ekf", "nominal", 6, episode=api.episode(None, 40),
                         store=tmp_path, dry_run=True)
    units = [s.unit for s in plan(res.store, bind_all(res.store, res.units)).todo]
    tasks = build_tasks(res.store, units, workers=2)
    assert len(tasks) == 2 and all(sum(p.n for p in t.runs) == 3 for t in tasks)
    assert any(p.lo > 0 for t in tasks for p in t.runs)
    assert len(build_tasks(res.store, units, workers=1)) == 1


# ---------------------------------------------------------------------------- failures
@pytest.fixture(params=["jobs", "dask"])
def parallel_opts(request, plugins):
    if request.param == "jobs":
        return ("--jobs", "2")
    return ("--scheduler", request.getfixturevalue("cluster"))


def test_a_task_that_raises_is_reported_the_rest_lands_a_rerun_computes_only_it(
        parallel_opts, plugins, tmp_path):
    flag = plugins / "fail"
    flag.write_text("")
    args = ("closedloop", "-o", "dr,flaky_obs:Flaky", "-c", "nominal,compound", "--seeds",
            "4", *EVAL, "--json")
    try:
        r = wm(tmp_path, *parallel_opts, *args)
    finally:
        flag.unlink()
    line = one_error_line(r)
    # the observers of a closed loop share a world: the task's DR runs fail with it
    assert "2 unit(s) failed" in line and "compound" in line and "nominal" not in line
    assert "boom on a worker" in line and "a rerun computes only the failed ones" in line
    assert len([a for a in artifacts(tmp_path) if a.startswith("closedloop/")
                and a.endswith(".parquet")]) == 2
    again = wm(tmp_path, *args)  # any executor: the plan holds only the failed units
    assert again.exit_code == 0, again.output
    assert statuses(again) == {"dr @ nominal": "cached", "dr @ compound": "computed",
                               "flaky_obs:Flaky @ nominal": "cached",
                               "flaky_obs:Flaky @ compound": "computed"}


def test_unreachable_scheduler_exits_2_with_one_line_and_writes_nothing(tmp_path,
                                                                        monkeypatch):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    monkeypatch.setenv("WMBENCH_SCHEDULER_TIMEOUT", "1")
    store = tmp_path / "store"
    r = wm(store, "--scheduler", "tcp://127.0.0.1:1", "closedloop", "-o", "dr", "-c",
           "nominal", "--seeds", "2", *EVAL)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in one_error_line(r)
    assert not store.exists() or artifacts(store) == []
    # the environment variable is the same option
    monkeypatch.setenv("WMBENCH_SCHEDULER", "tcp://127.0.0.1:1")
    r = wm(store, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2", *EVAL)
    one_error_line(r)
    assert not store.exists() or artifacts(store) == []


def test_bad_scheduler_address_and_missing_dask_are_one_line(tmp_path, monkeypatch):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    r = wm(tmp_path, "--scheduler", "nonsense", "closedloop", "-o", "dr", "-c", "nominal",
           "--seeds", "2", *EVAL)
    assert "not a Dask scheduler address" in one_error_line(r)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    r = wm(tmp_path, "--scheduler", "tcp://127.0.0.1:8786", "closedloop", "-o", "dr", "-c",
           "nominal", "--seeds", "2", *EVAL)
    assert "pip install 'wmbench[dask]'" in one_error_line(r)
    assert artifacts(tmp_path) == []


def test_a_cached_command_needs_no_scheduler(tmp_path):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    assert wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2",
              *EVAL).exit_code == 0
    r = wm(tmp_path, "--scheduler", "tcp://127.0.0.1:1", "closedloop", "-o", "dr", "-c",
           "nominal", "--seeds", "2", *EVAL, "--json")
    assert r.exit_code == 0 and statuses(r) == {"dr @ nominal": "cached"}


# ---------------------------------------------------------------------------- interface
def _collect(executor, tasks, stop_after: int | None = None):
    done, ticks = [], []

    def on_done(task, outs):
        done.append(task.name)
        assert outs == [task.name]
        if stop_after is not None and len(done) >= stop_after:
            raise KeyboardInterrupt

    failures = executor.run(tasks, on_done, ticks.append)
    return done, failures, ticks


def test_pool_reports_raising_task_and_dead_worker(plugins):
    from exec_tasks import Task

    ex = PoolExecutor(2)
    try:
        done, failures, ticks = _collect(ex, [Task("a"), Task("b", action="raise"),
                                              Task("c"), Task("d")])
        assert sorted(done) == ["a", "c", "d"] and len(ticks) == 3
        assert [(f.task.name, f.error) for f in failures] == [
            ("b", "task b failed on purpose")]
        done, failures, _ = _collect(ex, [Task("e"), Task("f", 0.5, action="die")])
        assert "f" in {f.task.name for f in failures} and all(
            "worker process died" in f.error for f in failures)
        # the next run gets a fresh pool
        done, failures, _ = _collect(ex, [Task("g"), Task("h")])
        assert sorted(done) == ["g", "h"] and failures == []
    finally:
        ex.close()


def _idle(client, timeout: float = 20.0) -> bool:
    """True once the scheduler holds no task of ours (an eventual condition, not a timing)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not any(ws for ws in client.processing().values()) and not client.who_has():
            return True
        time.sleep(0.1)
    return False


def test_dask_ctrl_c_cancels_outstanding_tasks_and_keeps_the_finished(cluster, plugins):
    from exec_tasks import Task

    ex = make_executor(scheduler=cluster)
    assert ex.workers == 2
    tasks = [Task("quick"), *(Task(f"slow{i}", 3.0) for i in range(4))]
    done: list = []

    def on_done(task, outs):
        done.append(task.name)
        raise KeyboardInterrupt  # as if the user pressed Ctrl-C after the first result

    with pytest.raises(KeyboardInterrupt):
        ex.run(tasks, on_done, lambda n=1: None)
    assert done == ["quick"]
    # watched through the executor's own connection: a second client connecting while the
    # scheduler is busy cancelling can trip distributed's handshake (an AssertionError in
    # Client._ensure_connected seen once in CI), which says nothing about the cancel
    try:
        assert _idle(ex._connect()), "the slow tasks were not cancelled"
    finally:
        ex.close()


def test_dask_reports_raising_task_and_dead_worker(cluster, plugins):
    from exec_tasks import Task

    ex = make_executor(scheduler=cluster)
    try:
        done, failures, ticks = _collect(ex, [Task("a"), Task("b", action="raise"),
                                              Task("c")])
        assert sorted(done) == ["a", "c"] and len(ticks) == 2
        assert [(f.task.name, f.error) for f in failures] == [
            ("b", "task b failed on purpose")]
        # alone: tasks queued on a worker that dies are retried, and count its deaths too
        done, failures, _ = _collect(ex, [Task("d", 0.5, action="die")])
        assert done == [] and [f.task.name for f in failures] == ["d"]
        assert isinstance(failures[0], Failure)
        assert "a Dask worker died while running it" in failures[0].error
        done, failures, _ = _collect(ex, [Task("e"), Task("f")])  # the nannies restarted
        assert sorted(done) == ["e", "f"] and failures == []
    finally:
        ex.close()
