"""Execute a plan: build tasks level by level, run them on an executor, write each unit once.

Executors share one interface, ``run(tasks, done, tick) -> failures``:

* ``SerialExecutor`` (default): in this process, in order;
* ``PoolExecutor`` (``--jobs N``): local worker processes
  (``concurrent.futures.ProcessPoolExecutor``, spawn start method: torch and
  OpenMP do not survive fork);
* ``wmbench.runs.dask_executor.DaskExecutor`` (``--scheduler tcp://...``).

Tasks carry everything they need (``wmbench.runs.tasks``), so the executor only
moves them; outputs come back to this process, which writes the store (the
store needs no shared file system). A task that raises does not stop the
others: their units land, and the command then fails naming the failed units
(a rerun computes only those). Ctrl-C cancels what has not started and keeps
every unit already written.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from wmbench.errors import WmbenchError
from wmbench.progress import SILENT, Reporter
from wmbench.runs.base import Output, combine, unit_size
from wmbench.runs.kinds import KINDS, needs_torch
from wmbench.runs.plan import Plan, missing_inputs, plan
from wmbench.runs.tasks import build_tasks
from wmbench.runs.worker import (
    SINGLE_THREAD,
    Failure,
    run_task,
    task_failure,
    warm,
    watch_parent,
)

DEFAULT_BUDGET = 1 << 30  # bytes of working memory a task may hold (--max-memory)
MAX_JOBS = 4096  # --jobs beyond this is a typo (the count is capped at the cores anyway)


class SerialExecutor:
    """Run tasks one after another in this process (per-step progress)."""

    name = "serial"
    workers = 1

    def run(self, tasks: Sequence, done: Callable[[Any, list[Output]], None],
            tick: Callable[[int], None], started: Callable[[], None] | None = None
            ) -> list[Failure]:
        """Run ``tasks``; ``done(task, outputs)`` as each finishes. ``started`` is called
        once every task has been handed out, before the first ``done``: the client's own
        work that can overlap the workers' (``execute`` builds the next level's tasks)."""
        if started is not None:
            started()
        failures = []
        for t in tasks:
            try:
                outs = t.run(tick)
            except WmbenchError as e:
                failures.append(Failure(t, str(e)))
                continue
            done(t, outs)
        return failures


@contextmanager
def _environ(values: dict[str, str]):
    """Set environment variables that are unset, for processes started inside."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _shutdown(pool) -> None:
    pool.shutdown(wait=True, cancel_futures=True)


class PoolExecutor:
    """Local worker processes (``--jobs N``; 0 = every core).

    ``concurrent.futures.ProcessPoolExecutor`` with the spawn start method (torch and
    OpenMP do not survive fork): the standard library, and tasks are few and coarse, so
    loky's or joblib's extras (reusable executors, memmapping) would buy nothing. The
    workers start in ``prepare`` (while this process plans and loads inputs) and serve
    every level of a command, or every command of a study, until the executor is closed
    or collected. A worker that dies breaks the pool: the tasks that had not finished
    fail, the finished ones have landed, and the next level gets a fresh pool.
    """

    name = "jobs"

    def __init__(self, workers: int):
        self.workers = worker_count(workers)
        self._pool = None
        self._finalizer = None

    def prepare(self, units: Sequence = ()) -> None:
        """Start the workers; they import torch only when ``units`` need it."""
        if self.workers > 1:
            self._start(needs_torch(units))

    def _start(self, torch: bool = True):
        import multiprocessing as mp
        import weakref
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            with _environ(SINGLE_THREAD):  # inherited by the workers spawned inside
                # each worker exits when this process is gone (killed, SIGTERM'd): none is
                # left behind holding memory, nor the resource tracker they keep alive
                pool = ProcessPoolExecutor(max_workers=self.workers,
                                           mp_context=mp.get_context("spawn"),
                                           initializer=watch_parent, initargs=(os.getpid(),))
                for _ in range(self.workers):  # workers are spawned on demand: one each
                    pool.submit(warm, torch)
            self._pool = pool
            self._finalizer = weakref.finalize(self, _shutdown, pool)
        return self._pool

    def close(self) -> None:
        """Stop the workers (also done when the executor is collected, or at exit)."""
        if self._finalizer is not None:
            self._finalizer()
        self._pool = self._finalizer = None

    def _kill(self) -> None:
        pool = self._pool
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        if self._finalizer is not None:
            self._finalizer.detach()
        self._pool = self._finalizer = None

    def run(self, tasks, done, tick, started=None) -> list[Failure]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        if not tasks or self.workers == 1 or (len(tasks) == 1 and self._pool is None):
            return SerialExecutor().run(tasks, done, tick, started)
        failures: list[Failure] = []
        broken = False
        pool = self._start()
        try:
            pending = {pool.submit(run_task, t): t for t in tasks}
            if started is not None:
                started()
            while pending:
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for f in finished:
                    t = pending.pop(f)
                    try:
                        outs = f.result()
                    except BrokenProcessPool:
                        broken = True
                        failures.append(Failure(t, "a worker process died while it ran "
                                                   "(killed, or out of memory?)"))
                        continue
                    except KeyboardInterrupt:
                        raise
                    except BaseException as e:  # any error of a task is that task's
                        failures.append(task_failure(t, e))
                        continue
                    done(t, outs)
                    tick(t.ticks)
        except BaseException:
            self._kill()  # Ctrl-C: nothing more starts; what was written stays
            raise
        if broken:
            self._kill()
        return failures


def worker_count(jobs: int) -> int:
    """Worker processes for ``--jobs N``: N, at most the cores (0 = every core). A negative
    or non-integer N is one WmbenchError; more workers than cores only slow a CPU-bound
    run down (and each holds its own interpreter: a process limit or the memory runs out
    first), so N is capped at the cores (the CLI says so)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 0 <= jobs <= MAX_JOBS:
        shown = str(jobs) if len(str(jobs)) <= 24 else str(jobs)[:21] + "..."
        raise WmbenchError(f"--jobs must be a whole number in 0..{MAX_JOBS} (0 = every "
                           f"core), got {shown}")
    cores = os.cpu_count() or 1
    return cores if jobs == 0 else min(jobs, cores)


def make_executor(jobs: int | None = None, scheduler: str | None = None):
    """The executor the global options ask for (serial by default)."""
    if scheduler:
        from wmbench.runs.dask_executor import DaskExecutor

        return DaskExecutor(scheduler)
    if jobs is None:
        return SerialExecutor()
    n = worker_count(jobs)
    return SerialExecutor() if n == 1 else PoolExecutor(n)


@dataclass
class Run:
    """What an execution did: its plan, and per unit key the final status."""

    plan: Plan
    status: dict[str, str] = field(default_factory=dict)  # key -> cached|computed|failed
    wall_s: float = 0.0
    # key -> what a task handed back beside its tables (Output.memo: a rank table's SQL)
    memos: dict[str, Any] = field(default_factory=dict)

    def statuses(self, targets: Sequence) -> list[tuple[Any, str]]:
        """(unit, status) of each target (bound as planned), in order."""
        by = self.plan.by_key()
        out = []
        for t in targets:
            step = by.get(t.key)
            out.append((step.unit if step else t, self.status.get(t.key, "cached")))
        return out


def execute(store, targets: Sequence, *, force: bool = False,
            computable: Sequence[str] | None = None, executor=None,
            rep: Reporter = SILENT, budget_bytes: int = DEFAULT_BUDGET,
            store_hint: str = "", planned: Plan | None = None) -> Run:
    """Plan ``targets`` and compute whatever is missing, lowest dependency level first.

    Targets should already be bound (``wmbench.runs.plan.bind_all``). Raises
    WmbenchError when a needed unit cannot be computed here (``blocked``) or when
    some tasks failed (after every other unit of their level has been written).
    """
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    pl = planned or plan(store, targets, force, computable, store_hint)
    pl.raise_blocked()
    run = Run(pl, {s.unit.key: ("cached" if s.status == "cached" else "todo")
                   for s in pl.steps})
    if pl.todo:
        remote = [s.unit for s in pl.todo if not KINDS[s.unit.kind].local]
        prepare = getattr(executor, "prepare", None)
        if prepare is not None and remote:  # start workers, reach the scheduler: fails
            prepare(remote)  # before any write
        check = getattr(store, "check_writable", None)
        if check is not None:
            check()
    preflight(store, [s.unit for s in pl.todo])  # while the workers start: before any write
    for s in pl.todo:
        if s.status == "damaged":
            rep.warn(f"recomputing damaged artifact {s.unit.kind}/{s.unit.key} "
                     f"({s.unit.label}): {s.reason}")
    levels = pl.levels()
    built: dict[int, list] = {}

    def build(i: int) -> list:  # (a Dask executor's worker count asks the scheduler)
        return built.pop(i, None) or build_tasks(store, levels[i], budget_bytes=budget_bytes,
                                                 workers=getattr(executor, "workers", 1))

    def started(i: int) -> None:
        """While the workers run level i: the next level's tasks, unless they read what
        level i makes when they are built."""
        if i + 1 < len(levels) and not any(KINDS[u.kind].read_when_built for u in levels[i]):
            built[i + 1] = build(i + 1)

    failures: list[Failure] = []
    count = [0, len(pl.todo)]

    def announce(unit, wall: float) -> None:
        count[0] += 1
        rep.finished(unit.kind, unit.label, count[0], count[1], wall)

    for i, units in enumerate(levels):
        _compute(store, units, build(i), executor, rep, run, failures,
                 lambda i=i: started(i), announce)
        if failures:
            break
    run.wall_s = time.perf_counter() - t0
    if failures:
        # a unit split into seed ranges fails once, however many of its tasks failed
        names = list(dict.fromkeys(u.label for f in failures for u in f.task.produces))
        shown = ", ".join(names[:4]) + (f" (+{len(names) - 4} more)" if len(names) > 4 else "")
        wrote = any(v == "computed" for v in run.status.values())
        raise WmbenchError(f"{len(names)} unit(s) failed ({shown}): {failures[0].error}"
                           + ("; the other units were written, a rerun computes only the "
                              "failed ones" if wrote else ""))
    return run


def _world_of(unit) -> tuple[dict[str, float], Any, float, Any]:
    """(nominal sigmas, landmark map, dt, plant) an observer of ``unit`` runs with: the
    unit's own (``observer_world()``: a log's, the unicycle's layout, plant None), else its
    condition's and scenario's."""
    own = getattr(unit, "observer_world", None)
    if own is not None:
        return (*own(), None)
    c, sc = unit.condition, unit.episode.scenario
    return ({k: float(getattr(c, k)) for k in sc.plant.axes.told}, sc.landmark_xy, sc.dt,
            sc.plant)


def preflight(store, units: Sequence) -> None:
    """Build every observer a plan will run and check its first init/step on a tiny batch.

    A defect (wrong shapes, non-finite values, an exception, a failed import) stops the
    command with one line before anything is written.
    """
    import numpy as np

    from wmbench.observers.checker import guard
    from wmbench.observers.protocol import ObserverContext
    from wmbench.observers.registry import check_supports
    from wmbench.runs.kinds.learned import observer_params as _params

    seen: set[str] = set()
    for u in units:
        spec = getattr(u, "observer", None)
        if spec is None or spec.id in seen:
            continue
        seen.add(spec.id)
        sigmas, landmarks, dt, plant = _world_of(u)
        if plant is not None:
            check_supports(spec, u.episode.scenario)
        obs = guard(spec.make(_params(store, spec)), spec.name)
        B = 2
        if plant is None:  # a user's log: the unicycle's layout
            from wmbench.sim.plants import UNICYCLE as plant
        lay = plant.layout
        ctx = ObserverContext.from_params({k: np.full(B, float(v)) for k, v in sigmas.items()},
                                          landmarks, dt, plant)
        pose0 = np.zeros((B, lay.n_state))
        pose0[1, :3] = (1.0, -0.5, 0.5)
        state = obs.init(pose0, ctx)
        K = landmarks.shape[0]
        C = lay.n_channels(K)
        z, mask = np.zeros((B, C, 2)), np.zeros((B, C), dtype=bool)
        d = ctx.landmarks[0] - np.array([0.0, 0.0])
        j = C - K  # the first landmark's channel
        z[0, j] = (np.hypot(*d), np.arctan2(d[1], d[0]))
        mask[0, j] = True
        u_odo = np.tile(np.array([[1.0, 0.1, 0.0], [0.8, -0.2, 0.0]]), (1, 2))[:, :lay.n_proprio]
        obs.step(state, u_odo, z, mask)
    preflight_controllers(units)


def preflight_controllers(units: Sequence) -> None:
    """Build every plug-in or learned controller a plan will run on two runs of its
    scenario's path and check its first init/act (wmbench.controllers.checker): a defect is
    one line before anything is written."""
    import numpy as np

    seen: set[str] = set()
    for u in units:
        ep = getattr(u, "episode", None)
        if ep is None and getattr(u, "trajectories", None) is not None:
            ep = u.trajectories.episode
        if ep is None or ep.builtin_controller or ep.controller.id in seen:
            continue
        seen.add(ep.controller.id)
        sc = ep.scenario
        T = ep.n_steps
        path = sc.make_path(T).take(np.zeros(2, dtype=np.int64))
        ctrl = sc.make_controller(ep.controller, path, np.full(2, sc.speed), T)
        pose = sc.plant.start_state(path)
        ctrl.act(ctrl.init(2), pose, 0)


def _compute(store, units, tasks, executor, rep: Reporter, run: Run,
             failures: list[Failure], started=None, announce=None) -> None:
    by_key = {u.key: u for u in units}
    pending: dict[str, list[Output]] = {}

    def done(task, outs: list[Output]) -> None:
        for o in outs:
            if o.unit_key not in by_key:
                continue  # a task may compute rows nobody asked for (shared grid)
            if o.memo is not None:
                run.memos[o.unit_key] = o.memo
            pending.setdefault(o.unit_key, []).append(o)
            u = by_key[o.unit_key]
            if sum(x.n for x in pending[o.unit_key]) == unit_size(u):
                wall = _write(store, u, pending.pop(o.unit_key))
                run.status[u.key] = "computed"
                if announce is not None:
                    announce(u, wall)

    total = sum(t.ticks for t in tasks)
    what = tasks[0].label if len(tasks) == 1 else f"{len(units)} unit(s) in {len(tasks)} task(s)"
    local = [t for t in tasks if KINDS[t.produces[0].kind].local]
    remote = [t for t in tasks if not KINDS[t.produces[0].kind].local]
    with rep.progress(what, total) as tick:
        failures += executor.run(remote, done, tick, started)
        if local:
            failures += _run_local(local, done, tick, getattr(executor, "workers", 1))
    for f in failures:
        for u in f.task.produces:
            run.status[u.key] = "failed"
    torn = [u for u in units if run.status.get(u.key) == "todo"]
    if torn:  # a bug in the tasks, never a state to leave silently
        raise WmbenchError(f"internal error: {len(torn)} unit(s) came back incomplete "
                           f"({', '.join(u.label for u in torn[:3])}); they were not written")


def _run_local(tasks: Sequence, done, tick, workers: int) -> list[Failure]:
    """Tasks that read the store by path (``Kind.local``), on ``workers`` threads here (at
    most the cores): each is single-threaded SQL and numpy that release the GIL, and each
    gives the same bytes whichever thread runs it. ``done`` is called here, in this thread,
    as each task finishes (so only the tables in flight are held)."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    n = max(1, min(int(workers or 1), os.cpu_count() or 1, len(tasks)))
    if n == 1:
        return SerialExecutor().run(tasks, done, tick)
    failures = []
    with ThreadPoolExecutor(n) as pool:
        futures = {pool.submit(t.run): t for t in tasks}
        for f in as_completed(futures):
            t = futures[f]
            try:
                outs = f.result()
            except WmbenchError as e:
                failures.append(Failure(t, str(e)))
                continue
            done(t, outs)
            tick(t.ticks)
    return failures


def _write(store, unit, outs: list[Output]) -> float:
    """Write a unit's tables; its wall seconds."""
    tables, wall, extra = combine(unit, outs)
    meta = {**unit.manifest_extra(), **extra}
    for kind in unit.kinds:  # companions first, the main kind (what makes it "exist") last
        store.write(kind, unit.key, tables[kind], unit.config, unit.inputs, wall_s=wall,
                    extra=meta)
    return wall


@dataclass(frozen=True)
class ExecOptions:
    """How a command computes what it may: the executor, the progress reporter, the memory
    budget of a task and the ``--store`` hint of the commands it prints."""

    executor: Any = None
    rep: Reporter = SILENT
    budget_bytes: int = DEFAULT_BUDGET
    store_hint: str = ""


def ensure(store, targets: Sequence, *, computable: Iterable[str], force: bool = False,
           how: ExecOptions = ExecOptions()) -> Run:
    """Have ``targets`` in the store: plan them, compute what ``computable`` allows, and
    stop before computing anything when a unit it may not compute is missing
    (MissingInputs, with the commands that make them; a missing learned model: the
    planner's "train it first" line). Returns the execution's Run (``run.plan``; every
    target cached or computed). The one place a command that reads other commands'
    artifacts (rank, proxies, compare, the report) asks for its inputs."""
    computable = tuple(computable)
    pl = plan(store, targets, force, computable, how.store_hint)
    err = missing_inputs(pl)
    if err is not None:
        raise err
    return execute(store, targets, force=force, computable=computable, executor=how.executor,
                   rep=how.rep, budget_bytes=how.budget_bytes, store_hint=how.store_hint,
                   planned=pl)
