"""Tasks: batches of units (or chunks of their seeds) computed from their typed description.

A task is a frozen, picklable object whose ``run(tick)`` does no I/O: everything
it needs from the store (trajectory logs, a model's tensors, training sets) was
loaded into it when it was built (``build_tasks``, on the client). Its outputs
are Arrow tables per (unit, seed chunk); the client assembles the chunks of a
unit in seed order and writes one artifact per unit. So a task can run in this
process, in a worker process (``--jobs``) or on a Dask worker that has no
access to the store, and a unit computed in chunks is byte-identical to one
computed whole (every computation is batch-invariant: a run's numbers never
depend on the other runs in its batch).

Chunks keep memory bounded: a task holds at most ``max_runs`` runs (observer x
condition x seed), derived from the memory budget by ``runs_for_budget``.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.errors import WmbenchError
from wmbench.observers.checker import guard
from wmbench.observers.protocol import ObserverContext
from wmbench.observers.registry import ObserverSpec
from wmbench.runs.units import (
    CheckpointUnit,
    ClosedLoopUnit,
    DatasetUnit,
    ErrorShapeUnit,
    ReplayUnit,
    RolloutUnit,
    k_label,
)
from wmbench.sim.geometry import wrap

Tick = Callable[[int], None]
_NOTICK: Tick = lambda n=1: None  # noqa: E731

# Bytes per run per step held while a kind computes (measured with tracemalloc on the
# paper's settings, rounded up); budget / (this x steps) = runs per task.
BYTES_PER_RUN_STEP = {"trajectories": 700, "replay": 900, "closedloop": 1200, "rollout": 2500,
                      "errorshape": 1000}


def runs_for_budget(kind: str, n_steps: int, budget_bytes: int) -> int:
    """How many runs of ``kind`` fit the memory budget (at least 1)."""
    return max(1, int(budget_bytes // (BYTES_PER_RUN_STEP.get(kind, 1500) * max(n_steps, 1))))


@dataclass
class Output:
    """One unit's rows for seeds [lo, hi) of its seed set: a table per kind it writes."""

    unit_key: str
    lo: int
    n: int
    tables: dict[str, pa.Table]  # or, once encoded (a whole unit, on a worker), Encoded
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Part:
    """Seeds [lo, hi) (positions in ``unit.seeds``) of one unit."""

    unit: Any
    lo: int
    hi: int

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.unit.seeds[self.lo: self.hi]

    @property
    def n(self) -> int:
        return self.hi - self.lo


def _settings(unit, n_rows: int, seeds_unit=None) -> dict[str, Any]:
    """The constant setting columns every per-run row carries (see docs/architecture.md)."""
    su = seeds_unit or unit
    ep = su.episode
    cols = {k: [v] * n_rows for k, v in ep.columns().items()}
    cols["n_seeds"] = np.full(n_rows, len(su.seeds), dtype=np.int64)
    cols["config_key"] = [unit.cell_key] * n_rows
    return cols


def _chunks(parts: list[Part], max_runs: int, weight: int = 1, n_min: int = 1
            ) -> list[list[Part]]:
    """Split parts (whole units or seed ranges) into lists of at most max_runs x weight runs.

    The lists are as equal as possible (their run counts differ by at most one), and there
    are at least ``n_min`` of them when there are that many runs (``--jobs``/Dask: enough
    tasks to keep every worker busy). Where the splits fall changes no computed byte.
    """
    total = sum(p.n for p in parts)
    if total == 0:
        return []
    cap = max(1, max_runs // max(weight, 1))
    n = min(total, max(-(-total // cap), n_min))
    sizes = [total // n + (1 if i < total % n else 0) for i in range(n)]
    out: list[list[Part]] = [[]]
    room = sizes[0]
    for p in parts:
        lo = p.lo
        while lo < p.hi:
            if room == 0:
                out.append([])
                room = sizes[len(out) - 1]
            take = min(room, p.hi - lo)
            out[-1].append(Part(p.unit, lo, lo + take))
            lo += take
            room -= take
    return [c for c in out if c]


def _units_of(parts) -> list:
    return list({p.unit.key: p.unit for p in parts}.values())


def _whole(units) -> list[Part]:
    return [Part(u, 0, len(u.seeds)) for u in units]


# ---------------------------------------------------------------------------- worlds
def _world(parts: Sequence[Part], protocol: str, randomize_path: bool):
    from wmbench.sim.noise import draw_world

    ep = parts[0].unit.episode
    conds: list[Condition] = []
    seeds: list[int] = []
    for p in parts:
        conds += [p.unit.condition] * p.n
        seeds += list(p.seeds)
    return draw_world(conds, seeds, protocol, ep.n_steps, randomize_path, ep.scenario)


# ---------------------------------------------------------------------------- trajectories
@dataclass(frozen=True)
class TrajectoriesTask:
    parts: tuple[Part, ...]  # TrajectoriesUnit parts sharing one episode

    @property
    def label(self) -> str:
        return f"simulate {len(self.parts)} condition(s)"

    @property
    def produces(self) -> list:
        return _units_of(self.parts)

    @property
    def ticks(self) -> int:
        return self.parts[0].unit.episode.n_steps

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.episode import run_episodes

        t0 = time.perf_counter()
        ep = self.parts[0].unit.episode
        world = _world(self.parts, "replay", True)
        log, _ = run_episodes(world, ep.scenario, ep.controller, ep.timing, None,
                              progress=lambda k: tick())
        wall = (time.perf_counter() - t0) / len(self.parts)
        out, lo = [], 0
        for p in self.parts:
            sl = slice(lo, lo + p.n)
            out.append(Output(p.unit.key, p.lo, p.n, {"trajectories": _trajectory_table(
                p, log, world, sl)}, wall))
            lo += p.n
        return out


def _trajectory_table(p: Part, log, world, sl: slice) -> pa.Table:
    n = p.n
    T = log.u_cmd.shape[1]
    K = log.z.shape[2]
    cols: dict[str, Any] = {
        "condition": np.repeat(np.array([p.unit.condition.name] * n, dtype=object), T),
        "seed": np.repeat(np.array(p.seeds, dtype=np.int64), T),
        "step": np.tile(np.arange(T), n),
    }
    st, tg = log.states[sl, :T].reshape(-1, 3), log.target[sl].reshape(-1, 3)
    cols |= {"x_m": st[:, 0], "y_m": st[:, 1], "theta_rad": st[:, 2],
             "x_true_m": tg[:, 0], "y_true_m": tg[:, 1], "theta_true_rad": tg[:, 2]}
    uc, uo = log.u_cmd[sl].reshape(-1, 2), log.u_odo[sl].reshape(-1, 2)
    cols |= {"v_cmd": uc[:, 0], "omega_cmd": uc[:, 1], "v_odo": uo[:, 0], "omega_odo": uo[:, 1]}
    cols["outage"] = log.outage[sl].reshape(-1)
    z, m = log.z[sl].reshape(-1, K, 2), log.mask[sl].reshape(-1, K)
    for i in range(K):
        cols[f"r{i}_m"], cols[f"b{i}_rad"], cols[f"m{i}"] = z[:, i, 0], z[:, i, 1], m[:, i]
    for name, v in world.path.items():
        cols[f"path_{name}"] = np.repeat(v[sl], T)
    cols["speed_mps"] = np.repeat(world.v_cmd[sl], T)
    return pa.table(cols | _settings(p.unit, n * T))


@dataclass(frozen=True)
class LogArrays:
    """Trajectory logs back as arrays. B runs (part-major), T steps."""

    conditions: list[Condition]  # per run
    seeds: np.ndarray  # (B,)
    pose0: np.ndarray  # (B, 3) true start pose
    states: np.ndarray  # (B, T, 3) s_k
    target: np.ndarray  # (B, T, 3)
    u_cmd: np.ndarray  # (B, T, 2)
    u_odo: np.ndarray  # (B, T, 2)
    z: np.ndarray  # (B, T, K, 2)
    mask: np.ndarray  # (B, T, K)
    outage: np.ndarray  # (B, T)
    path: dict[str, np.ndarray]  # the runs' path parameters, each (B,)
    speed: np.ndarray  # (B,)
    scenario: object = None  # the scenario of the logs

    def context(self) -> ObserverContext:
        sc = self.scenario
        return ObserverContext(**{k: np.array([getattr(c, k) for c in self.conditions])
                                  for k in ("sig_v", "sig_w", "sig_r", "sig_b")},
                               landmarks=sc.landmark_xy, dt=sc.dt)


class TrajectoryTables:
    """The verified trajectories tables the tasks of one level read, each read from the
    store once: a level's replay and rollout tasks (one per observer and chunk) read the
    same few artifacts over and over. Holds at most ``max_bytes`` of tables (least
    recently used dropped first); the lock serializes the pool's feeder thread and the
    main thread."""

    def __init__(self, store, max_bytes: int = 256 << 20):
        import threading

        self.store, self.max_bytes = store, max_bytes
        self._tables: dict[str, tuple[pa.Table, int]] = {}  # key -> (table, bytes)
        self._bytes = 0
        self._lock = threading.Lock()

    def read(self, kind: str, key: str) -> pa.Table:
        with self._lock:
            hit = self._tables.pop(key, None)
            if hit is None:
                t = self.store.read(kind, key)
                hit = (t, t.nbytes)
                self._bytes += hit[1]
            self._tables[key] = hit  # most recently used last
            while self._bytes > self.max_bytes and len(self._tables) > 1:
                self._bytes -= self._tables.pop(next(iter(self._tables)))[1]
            return hit[0]


class LazyLogs:
    """Trajectory logs a task reads, loaded when it runs (or when it is pickled to be
    sent to a worker), not when it is built: a plan of thousands of units holds only
    the logs of the tasks in flight. The arrays are never kept on the client side.
    ``store``: the store, or a :class:`TrajectoryTables` over it shared by a level."""

    def __init__(self, store, parts: Sequence[Part]):
        self.store, self.parts, self._arrays = store, tuple(parts), None

    def load(self) -> LogArrays:
        return self._arrays if self._arrays is not None else load_logs(self.store, self.parts)

    def __getstate__(self):
        return {"parts": self.parts, "arrays": self.load()}

    def __setstate__(self, state):
        self.store, self.parts, self._arrays = None, state["parts"], state["arrays"]


def load_logs(store, parts: Sequence[Part]) -> LogArrays:
    """Read the trajectories of ``parts`` (TrajectoriesUnit parts, in order) as one batch."""
    cache: dict[str, pa.Table] = {}
    pieces = []
    for p in parts:
        u = p.unit
        if u.key not in cache:
            cache[u.key] = store.read("trajectories", u.key)
        t = cache[u.key]
        n, T = len(u.seeds), u.episode.n_steps
        if t.num_rows != n * T:
            raise WmbenchError(f"artifact trajectories/{u.key} is corrupted (rows "
                               f"{t.num_rows} != {n * T}); rerun with --force")
        pieces.append((p, t.slice(p.lo * T, p.n * T), T))
    K = sum(1 for c in pieces[0][1].column_names if c.startswith("m") and c[1:].isdigit())

    def col(t, name, n, T):
        return t.column(name).to_numpy().reshape(n, T)

    conds, seeds = [], []
    arrays: dict[str, list] = {k: [] for k in ("states", "target", "u_cmd", "u_odo", "z",
                                                "mask", "outage", "speed")}
    path: dict[str, list] = {}
    for p, t, T in pieces:
        conds += [p.unit.condition] * p.n
        seeds.append(np.array(p.seeds, dtype=np.int64))
        c = functools.partial(col, t, n=p.n, T=T)
        arrays["states"].append(np.stack([c("x_m"), c("y_m"), c("theta_rad")], -1))
        arrays["target"].append(np.stack([c("x_true_m"), c("y_true_m"), c("theta_true_rad")], -1))
        arrays["u_cmd"].append(np.stack([c("v_cmd"), c("omega_cmd")], -1))
        arrays["u_odo"].append(np.stack([c("v_odo"), c("omega_odo")], -1))
        arrays["z"].append(np.stack([np.stack([c(f"r{i}_m"), c(f"b{i}_rad")], -1)
                                     for i in range(K)], 2))
        arrays["mask"].append(np.stack([c(f"m{i}") for i in range(K)], -1).astype(bool))
        arrays["outage"].append(c("outage").astype(bool))
        arrays["speed"].append(c("speed_mps")[:, 0])
        for name in t.column_names:
            if name.startswith("path_"):
                path.setdefault(name[5:], []).append(c(name)[:, 0])
    cat = {k: np.concatenate(v) for k, v in arrays.items()}
    return LogArrays(conditions=conds, seeds=np.concatenate(seeds),
                     pose0=cat["states"][:, 0].copy(), **cat,
                     path={k: np.concatenate(v) for k, v in path.items()},
                     scenario=parts[0].unit.episode.scenario)


# ---------------------------------------------------------------------------- observers
def _make(spec: ObserverSpec, params) -> Any:
    return guard(spec.make(params), spec.name)


def _obs_cols(spec: ObserverSpec, n: int) -> dict[str, Any]:
    return {"observer_id": [spec.id] * n}


# ---------------------------------------------------------------------------- replay
@dataclass(frozen=True)
class ReplayTask:
    observer: ObserverSpec
    params: Any  # the observer's tensors (learned) or None
    parts: tuple[Part, ...]  # ReplayUnit parts
    logs: LazyLogs  # the rows of the parts, in order

    @property
    def label(self) -> str:
        return f"replay {self.observer.name} ({len(self.parts)} condition(s))"

    @property
    def produces(self) -> list:
        return _units_of(self.parts)

    @property
    def ticks(self) -> int:
        return self.parts[0].unit.trajectories.episode.n_steps

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.replay import run_observer

        t0 = time.perf_counter()
        lg = self.logs.load()
        obs = _make(self.observer, self.params)
        est, _ = run_observer(obs, lg.pose0, lg.context(), lg.u_odo, lg.z, lg.mask,
                              progress=lambda k: tick())
        bounds = np.cumsum([0, *(p.n for p in self.parts)])
        return _replay_outputs([(p, slice(lo, hi)) for p, lo, hi in
                                zip(self.parts, bounds[:-1], bounds[1:], strict=True)],
                               lg, est, t0)


def _replay_outputs(parts: Sequence[tuple[Part, slice]], lg: LogArrays, est: np.ndarray,
                    t0: float) -> list[Output]:
    """The replay tables of ReplayUnit parts, each with its rows of ``lg``, from the
    replay's estimates ``est`` (B, T, 3) (``t0``: when the task started). Every score is a
    function of a run's own rows: the rows of ``lg`` no part names change nothing."""
    from wmbench.protocols.metrics import estimate_errors

    errs = estimate_errors(est, lg.target)
    ctl = _control_scores(lg, parts[0][0].unit.trajectories.episode, est)
    ctl_run, ctl_step = ctl.per_run(), ctl.per_step()
    wall = (time.perf_counter() - t0) / len(parts)
    out = []
    for p, sl in parts:
        u: ReplayUnit = p.unit
        seeds, conds = lg.seeds[sl], lg.conditions[sl]
        per_run = {**_per_run(u.observer.name, conds, seeds),
                   **{k: v[sl] for k, v in errs.items()},
                   **{k: v[sl] for k, v in ctl_run.items()},
                   **_obs_cols(u.observer, p.n), **_settings(u, p.n, u.trajectories)}
        steps = _replay_steps(u, conds, seeds, est[sl], lg.target[sl],
                              {k: v[sl] for k, v in ctl_step.items()})
        out.append(Output(u.key, p.lo, p.n, {"replay_steps": steps, "replay": pa.table(per_run)},
                          wall))
    return out


def _per_run(observer: str, conds: Sequence[Condition], seeds: np.ndarray) -> dict[str, Any]:
    return {"observer": [observer] * len(seeds), "condition": [c.name for c in conds],
            "seed": np.asarray(seeds, dtype=np.int64)}


def _control_scores(lg: LogArrays, ep, est: np.ndarray):
    """The control-oriented scores of a replay (wmbench.protocols.control_scores): the
    logged episode's path and controller, rebuilt as the expert ran them."""
    from wmbench.protocols.control_scores import replay_control_scores
    from wmbench.sim.controllers import make_controller

    sc = ep.scenario
    T = lg.u_odo.shape[1]
    path = sc.make_path(T, overrides=lg.path)
    kw = sc.controller_kwargs(ep.controller)

    def controller(rows):
        return make_controller(ep.controller, path.take(rows), lg.speed[rows], T, **kw)

    return replay_control_scores(path, controller, est, lg.target, sc, ep.controller,
                                 ep.timing)


def _replay_steps(u: ReplayUnit, conds, seeds, est, target,
                  extra: dict[str, np.ndarray]) -> pa.Table:
    n, T = est.shape[:2]
    pos = np.linalg.norm(est[..., :2] - target[..., :2], axis=-1)
    head = wrap(est[..., 2] - target[..., 2])
    return pa.table({
        "observer": [u.observer.name] * (n * T),
        "condition": np.repeat([c.name for c in conds], T),
        "seed": np.repeat(np.asarray(seeds, dtype=np.int64), T),
        "step": np.tile(np.arange(T), n),
        "x_est_m": est[..., 0].ravel(), "y_est_m": est[..., 1].ravel(),
        "theta_est_rad": est[..., 2].ravel(),
        "pos_err_m": pos.ravel(), "head_err_rad": head.ravel(),
        **{k: v.ravel() for k, v in extra.items()},
        **_obs_cols(u.observer, n * T), **_settings(u, n * T, u.trajectories),
    })


# ---------------------------------------------------------------------------- closed loop
@dataclass(frozen=True)
class ClosedLoopTask:
    """Observers x (condition, seed-range) runs on one tiled world (common random numbers)."""

    observers: tuple[ObserverSpec, ...]
    params: tuple[Any, ...]
    runs: tuple[Part, ...]  # parts of the FIRST observer's units: define the world rows
    units: tuple[tuple[ClosedLoopUnit, ...], ...]  # units[j][i]: observer j, run part i

    @property
    def label(self) -> str:
        return (f"closed loop {', '.join(o.name for o in self.observers)} x "
                f"{len(self.runs)} condition(s)")

    @property
    def produces(self) -> list:
        return list({u.key: u for col in self.units for u in col}.values())

    @property
    def ticks(self) -> int:
        return self.runs[0].unit.episode.n_steps

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.episode import run_episodes
        from wmbench.protocols.metrics import closedloop_metrics

        t0 = time.perf_counter()
        ep = self.runs[0].unit.episode
        sc = ep.scenario
        world = _world(self.runs, "closedloop", False)
        observers = [_make(o, p) for o, p in zip(self.observers, self.params, strict=True)]
        log, path = run_episodes(world, sc, ep.controller, ep.timing, observers,
                                 progress=lambda k: tick(), record_sensing=False)
        metrics, ct = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage,
                                         sc.cross_track, sc.dt)
        n_out = len(self.observers) * len(self.runs)
        wall = (time.perf_counter() - t0) / n_out
        B0 = world.batch
        out = []
        for j, spec in enumerate(self.observers):
            lo = j * B0
            for i, rp in enumerate(self.runs):
                u = self.units[j][i]
                sl = slice(lo, lo + rp.n)
                seeds = np.array(rp.seeds, dtype=np.int64)
                table = pa.table({**_per_run(spec.name, [u.condition] * rp.n, seeds),
                                  **{k: v[sl] for k, v in metrics.items()},
                                  **_obs_cols(spec, rp.n), **_settings(u, rp.n)})
                tables = {"closedloop": table}
                if u.traces:
                    tables = {"closedloop_steps": _closedloop_steps(u, seeds, log, ct, sl),
                              **tables}
                out.append(Output(u.key, rp.lo, rp.n, tables, wall))
                lo += rp.n
        return out


def _closedloop_steps(u: ClosedLoopUnit, seeds, log, ct, sl: slice) -> pa.Table:
    tg, est = log.target[sl], log.est[sl]
    n, T = tg.shape[:2]
    return pa.table({
        "observer": [u.observer.name] * (n * T), "condition": [u.condition.name] * (n * T),
        "seed": np.repeat(seeds, T), "step": np.tile(np.arange(T), n),
        "x_true_m": tg[..., 0].ravel(), "y_true_m": tg[..., 1].ravel(),
        "theta_true_rad": tg[..., 2].ravel(),
        "x_est_m": est[..., 0].ravel(), "y_est_m": est[..., 1].ravel(),
        "theta_est_rad": est[..., 2].ravel(),
        "ct_m": ct[sl].ravel(), "v_cmd": log.u_cmd[sl][..., 0].ravel(),
        "omega_cmd": log.u_cmd[sl][..., 1].ravel(), "outage": log.outage[sl].ravel(),
        **_obs_cols(u.observer, n * T), **_settings(u, n * T),
    })


# ---------------------------------------------------------------------------- rollout
@dataclass(frozen=True)
class RolloutTask:
    """One observer's rollouts on trajectory parts for a grid of (H, k)."""

    observer: ObserverSpec
    params: Any
    mode: str
    warmup: int
    stride: int
    grid: tuple[tuple[int, int | None], ...]
    trajs: tuple[Part, ...]  # TrajectoriesUnit parts, in log row order
    units: tuple[RolloutUnit, ...]  # the units to emit (each on one of trajs' units)
    logs: LazyLogs
    # ReplayUnit parts of the same observer, one per part of ``trajs`` (the same rows; None
    # where none is wanted), or (): a measured rollout starts with that replay
    replays: tuple[Part | None, ...] = ()

    @property
    def label(self) -> str:
        return (f"{self.mode} rollouts {self.observer.name} ({len(self.trajs)} condition(s), "
                f"{len(self.grid)} (H, k))")

    @property
    def produces(self) -> list:
        return [*self.units, *_units_of(p for p in self.replays if p is not None)]

    @property
    def ticks(self) -> int:
        from wmbench.protocols.rollout import rollout_steps

        T = self.trajs[0].unit.episode.n_steps
        if self.mode == "policy":
            return T + max(H for H, _ in self.grid)
        return T + rollout_steps(self.grid)

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.rollout import measured_rollouts, policy_rollouts

        t0 = time.perf_counter()
        lg = self.logs.load()
        obs = _make(self.observer, self.params)
        args = (obs, lg.pose0, lg.context(), lg.u_odo, lg.z, lg.mask)
        if self.mode == "policy":
            ks = list(dict.fromkeys(k for _, k in self.grid))
            res = policy_rollouts(*args, _policy_plant(lg, self.trajs, any(
                k is not None for k in ks)), list(dict.fromkeys(H for H, _ in self.grid)),
                self.warmup, self.stride, progress=lambda: tick(), intervals=ks)
        else:
            res = measured_rollouts(*args, lg.target, list(self.grid), self.warmup,
                                    self.stride, progress=lambda: tick())
        wall = (time.perf_counter() - t0) / max(len(self.units), 1)
        rows: dict[str, tuple[slice, Part]] = {}
        lo = 0
        for p in self.trajs:
            rows[p.unit.key] = (slice(lo, lo + p.n), p)
            lo += p.n
        out = []
        for u in self.units:
            sl, p = rows[u.trajectories.key]
            table = _rollout_table(u, lg.seeds[sl], res.errors[(u.H, u.k)], sl)
            out.append(Output(u.key, p.lo, p.n, {"rollout": table}, wall))
        if self.replays:
            out += _replay_outputs([(rp, rows[p.unit.key][0]) for rp, p in
                                    zip(self.replays, self.trajs, strict=True)
                                    if rp is not None], lg, res.replay_est, t0)
        return out


def _rollout_table(u: RolloutUnit, seeds: np.ndarray, err, sl: slice) -> pa.Table:
    H, n = err.H, seeds.size
    pos_mse = err.pos_mse()[sl].ravel()  # (n * H,) seed-major
    head_mse = err.head_mse()[sl].ravel()
    k = math.inf if err.k is None else float(err.k)
    rows = n * H
    return pa.table({
        "observer": pa.array([u.observer.name] * rows, pa.string()),
        "condition": pa.array([u.trajectories.condition.name] * rows, pa.string()),
        "seed": np.repeat(seeds.astype(np.int64), H),
        "mode": pa.array([u.mode] * rows, pa.string()),
        "horizon": np.full(rows, H, dtype=np.int64),
        "k": np.full(rows, k),
        "k_label": pa.array([k_label(err.k)] * rows, pa.string()),
        "h": np.tile(np.arange(1, H + 1, dtype=np.int64), n),
        "n_forks": np.full(rows, err.n_forks, dtype=np.int64),
        "pos_rmse_m": np.sqrt(pos_mse), "pos_mse_m2": pos_mse,
        "head_rmse_rad": np.sqrt(head_mse), "head_mse_rad2": head_mse,
        "warmup": np.full(rows, u.warmup, dtype=np.int64),
        "stride": np.full(rows, u.stride, dtype=np.int64),
        **_obs_cols(u.observer, rows), **_settings(u, rows, u.trajectories),
    })


def _policy_plant(lg: LogArrays, trajs: Sequence[Part], with_sensing: bool = False):
    """Regenerate each run's odometry noise (and its sensing, ``with_sensing``) and check
    that it reproduces the log."""
    from wmbench.protocols.rollout import PolicyPlant, Sensing
    from wmbench.sim.sensing import odometry

    ep = trajs[0].unit.episode
    world = _world(trajs, "replay", True)
    T = lg.u_odo.shape[1]
    if set(world.path) != set(lg.path) or not all(
            np.allclose(world.path[k], lg.path[k], rtol=0, atol=1e-9) for k in world.path):
        raise WmbenchError("the regenerated noise does not match the trajectory logs "
                           "(path parameters differ); resimulate them with --force")
    params = {p: np.repeat(world.params[p], T) for p in ("slip", "sig_v", "gyro_bias", "sig_w")}
    odo = odometry(lg.u_cmd.reshape(-1, 2), params, world.odo_noise.reshape(-1, 2))
    if not np.allclose(odo, lg.u_odo.reshape(-1, 2), rtol=0, atol=1e-9):
        raise WmbenchError("the regenerated odometry noise does not reproduce the trajectory "
                           "logs; resimulate them with --force")
    sensing = None
    if with_sensing:
        sensing = Sensing.from_world(world, ep.scenario)
        B = lg.u_odo.shape[0]
        rows = np.repeat(np.arange(B), T)
        steps = np.tile(np.arange(T), B)
        z, m = sensing.sense(lg.target.reshape(-1, 3), rows, steps)  # z_k is taken at target_k
        if not (np.array_equal(m, lg.mask.reshape(m.shape))
                and np.allclose(z, lg.z.reshape(z.shape), rtol=0, atol=1e-9)):
            raise WmbenchError("the regenerated sensing noise does not reproduce the trajectory "
                               "logs; resimulate them with --force")
    return PolicyPlant.build(lg.states, lg.path, lg.speed, world.params, world.odo_noise,
                             ep.scenario, ep.timing, sensing)


# ---------------------------------------------------------------------------- error shapes
@dataclass(frozen=True)
class ErrorShapeSettings:
    n_steps: int = 220
    pos_rmse: float = 0.30  # m
    heading_bias: float = 0.10  # rad
    outage_len: int = 14
    outage_period: int = 45
    persist: int = 20  # steps a post-outage displacement lasts
    hf_period: int = 4  # steps
    slow_period: int = 110  # steps

    def __post_init__(self) -> None:
        if not 20 <= self.n_steps <= 100_000:
            raise WmbenchError(f"--steps must be in 20..100000, got {self.n_steps}")
        if not 0 < self.pos_rmse <= 5:
            raise WmbenchError(f"--pos-rmse must be in (0, 5] m, got {self.pos_rmse}")
        if not abs(self.heading_bias) <= np.pi:
            raise WmbenchError(f"--heading-bias must be within ±pi rad, got {self.heading_bias}")
        if not 1 <= self.outage_len < self.outage_period:
            raise WmbenchError("--outage-len must be >= 1 and below --outage-period")
        if self.persist < 1 or self.hf_period < 2 or self.slow_period < 2:
            raise WmbenchError("--persist must be >= 1 and the periods >= 2 steps")

    def options(self) -> str:
        d, out = ErrorShapeSettings(), ""
        for f, opt in (("n_steps", "--steps"), ("pos_rmse", "--pos-rmse"),
                       ("heading_bias", "--heading-bias"), ("persist", "--persist")):
            if getattr(self, f) != getattr(d, f):
                out += f" {opt} {getattr(self, f)}"
        return out


@dataclass(frozen=True)
class ErrorShapeTask:
    unit: ErrorShapeUnit

    label = "error shapes"
    ticks = 1

    @property
    def produces(self) -> list:
        return [self.unit]

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.errorshape import SHAPES, run_error_shapes

        t0 = time.perf_counter()
        r = run_error_shapes(self.unit.scenario, **asdict(self.unit.settings))
        wall = time.perf_counter() - t0
        S, T = r["states"].shape[:2]
        steps = pa.table({
            "shape": np.repeat(r["shape"], T), "step": np.tile(np.arange(T), S),
            "x_true_m": r["states"][..., 0].ravel(), "y_true_m": r["states"][..., 1].ravel(),
            "x_seen_m": r["seen"][..., 0].ravel(), "y_seen_m": r["seen"][..., 1].ravel(),
            "lat_err_m": r["lat_err"].ravel(), "ct_m": r["ct"].ravel(),
        })
        table = pa.table({k: r[k] for k in ("shape", "pos_rmse_m", "head_rmse_rad", "ct_rmse_m",
                                            "ct_max_m")})
        assert list(table.column("shape").to_pylist()) == list(SHAPES)
        tick()
        return [Output(self.unit.key, 0, 1, {"errorshape_steps": steps, "errorshape": table}, wall)]


# ---------------------------------------------------------------------------- learning
@dataclass(frozen=True)
class DatasetTask:
    unit: DatasetUnit

    @property
    def label(self) -> str:
        return f"dataset {self.unit.label}"

    @property
    def produces(self) -> list:
        return [self.unit]

    @property
    def ticks(self) -> int:
        return 3 * self.unit.spec.steps

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.learned.datasets import simulate, to_table

        t0 = time.perf_counter()
        ds = simulate(self.unit.spec, tick)
        return [Output(self.unit.key, 0, 1, {"dataset": to_table(ds)}, time.perf_counter() - t0,
                       {"extra_outage_trajectories": int(ds.extra.any(1).sum())})]


@dataclass(frozen=True)
class TrainTask:
    """A stack of compatible models trained together (wmbench.learned.train)."""

    units: tuple[CheckpointUnit, ...]
    data: dict  # dataset key -> Dataset

    @property
    def label(self) -> str:
        return f"train {', '.join(u.entry.name for u in self.units)}"

    @property
    def produces(self) -> list:
        return list(self.units)

    @property
    def ticks(self) -> int:
        return self.units[0].entry.train.epochs

    def run(self, tick: Tick = _NOTICK, epoch=None) -> list[Output]:
        import torch

        from wmbench.learned.train import Job, train_stack, training_tables

        jobs = [Job(u.entry, u.key, u.upstream()["train"].key, u.upstream()["val"].key)
                for u in self.units]
        first = jobs[0].name

        def on_epoch(name, e, epochs, tr, va, best):
            if name == first:
                tick()
            if epoch is not None:
                epoch(name, e, epochs, tr, va, best)

        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # one thread everywhere: bit-identical on any executor
        try:
            results = train_stack(jobs, self.data, on_epoch)
        finally:
            torch.set_num_threads(threads)
        out = []
        for job, res in zip(jobs, results, strict=True):
            tables, extra = training_tables(job, res)
            out.append(Output(job.key, 0, 1, tables, res["wall_s"], extra))
        return out


# ---------------------------------------------------------------------------- building
def _params(store, spec: ObserverSpec):
    """A learned observer's tensors from its checkpoint (None for observers without)."""
    if spec.model is None:
        return None
    from wmbench.learned.checkpoints import read_params

    return read_params(store, CheckpointUnit(spec.model).key, spec.name)


# Tasks per worker each kind of a level is split into when there are several workers.
# One: a level holds tasks of several kinds and observers, handed out largest first
# (_work_estimate), which evens out their unequal costs; more tasks would add each task's
# fixed cost (a Python loop over the steps for every observer, pickling) once more. The
# paper's cold evaluation with --jobs 2: 29.4 s with one, 30.2 s with two
# (docs/performance.md, "Executors").
TASKS_PER_WORKER = 1
# A task is not split below this many runs for the workers' sake: below it the per-step
# fixed cost of every observer outweighs its batch (30 runs of the six primary observers
# cost three times their share of a 240-run batch).
MIN_SPLIT_RUNS = 100


@dataclass(frozen=True)
class _Sizing:
    """How many runs a task of one kind holds: the memory budget, and the worker count."""

    kind: str
    budget_bytes: int
    max_runs: int | None
    workers: int
    total: int  # runs x observers of this kind in the level

    def chunks(self, parts: list[Part], n_steps: int, weight: int = 1) -> list[list[Part]]:
        cap = self.max_runs or runs_for_budget(self.kind, n_steps, self.budget_bytes)
        n_min = 1
        if self.workers > 1:  # this group's share of workers x TASKS_PER_WORKER tasks
            runs = sum(p.n for p in parts)
            n_min = -(-self.workers * TASKS_PER_WORKER * runs * weight // max(self.total, 1))
            n_min = max(1, min(n_min, runs // MIN_SPLIT_RUNS))
        return _chunks(parts, cap, weight, n_min)


def _work(kind: str, units: Sequence) -> int:
    """Runs x observers the units of one kind compute (a rollout's grid shares its runs)."""
    if kind == "rollout":
        return sum(len(u.trajectories.seeds) for u in {
            (u.observer.id, u.mode, u.warmup, u.stride, u.trajectories.key): u
            for u in units}.values())
    return sum(unit_size(u) for u in units)


def unit_size(u) -> int:
    """Seeds of a unit (1 for a unit without seeds: a dataset, a checkpoint, ...)."""
    seeds = getattr(u, "seeds", None)
    return len(seeds) if seeds is not None else 1


def build_tasks(store, units: Sequence, max_runs: int | None = None,
                budget_bytes: int = 2 << 30, workers: int = 1) -> list:
    """Tasks computing ``units`` (all of one dependency level), inputs loaded from the store.

    Each task holds at most what the memory budget allows (``max_runs`` overrides it);
    with several workers, a level is split into at least ``workers x TASKS_PER_WORKER``
    tasks of equal size, none below ``MIN_SPLIT_RUNS`` runs for that reason.
    """
    by_kind: dict[str, list] = {}
    for u in units:
        by_kind.setdefault(u.kind, []).append(u)
    folded = _fold_replays(by_kind)
    tasks: list = []
    tables = TrajectoryTables(store)  # the replays and rollouts of a level share their reads
    for kind, us in by_kind.items():
        size = _Sizing(kind, budget_bytes, max_runs, max(1, int(workers)), _work(kind, us))
        if kind == "trajectories":
            for group in _group(us, lambda u: u.episode).values():
                for ch in size.chunks(_whole(group), group[0].episode.n_steps):
                    tasks.append(TrajectoriesTask(tuple(ch)))
        elif kind == "replay":
            for group in _group(us, lambda u: (u.observer.id, u.trajectories.episode)).values():
                spec = group[0].observer
                params = _params(store, spec)
                for ch in size.chunks(_whole(group), group[0].trajectories.episode.n_steps):
                    traj_parts = [Part(p.unit.trajectories, p.lo, p.hi) for p in ch]
                    tasks.append(ReplayTask(spec, params, tuple(ch),
                                            LazyLogs(tables, traj_parts)))
        elif kind == "closedloop":
            tasks += _closedloop_tasks(store, us, size)
        elif kind == "rollout":
            tasks += _rollout_tasks(store, us, size, tables, folded)
        elif kind == "errorshape":
            tasks += [ErrorShapeTask(u) for u in us]
        elif kind == "dataset":
            tasks += [DatasetTask(u) for u in us]
        elif kind == "checkpoint":
            tasks += _train_tasks(store, us, workers)
        else:
            raise WmbenchError(f"no computation for artifact kind {kind!r}")
    return sorted(tasks, key=lambda t: -_work_estimate(t))  # stable: training keeps its order


LEARNED_STEP_COST = 3  # a learned observer's step, in analytic observer steps (about)


def _work_estimate(task) -> float:
    """A rough cost of an evaluation task (runs x steps x observers, a learned observer
    counted LEARNED_STEP_COST times) to hand out the largest first: the last tasks of a
    level are then small, and no worker idles long while another finishes a big one.
    Training and dataset tasks get 0 and keep their order (``make_groups`` balances)."""
    cost = lambda spec: LEARNED_STEP_COST if spec.model is not None else 1  # noqa: E731
    if isinstance(task, ClosedLoopTask):
        return sum(p.n for p in task.runs) * task.ticks * sum(cost(o) for o in task.observers)
    if isinstance(task, RolloutTask):
        return sum(p.n for p in task.trajs) * task.ticks * cost(task.observer)
    if isinstance(task, ReplayTask):
        return sum(p.n for p in task.parts) * task.ticks * cost(task.observer)
    if isinstance(task, TrajectoriesTask):
        return sum(p.n for p in task.parts) * task.ticks
    return 0.0


def _group(units, key) -> dict:
    out: dict = {}
    for u in units:
        out.setdefault(repr(key(u)), []).append(u)
    return out


def _closedloop_tasks(store, units: list[ClosedLoopUnit], size: _Sizing) -> list:
    tasks = []
    for group in _group(units, lambda u: u.episode).values():
        by_obs: dict[str, list[ClosedLoopUnit]] = {}
        specs: dict[str, ObserverSpec] = {}
        for u in group:
            by_obs.setdefault(u.observer.id, []).append(u)
            specs[u.observer.id] = u.observer
        # Observers missing the same (condition, seeds) run together on one tiled world.
        together: dict[str, list[str]] = {}
        for oid, us in by_obs.items():
            sig = repr([(u.condition.name, u.seeds, u.condition) for u in us])
            together.setdefault(sig, []).append(oid)
        for oids in together.values():
            obs = [specs[o] for o in oids]
            params = tuple(_params(store, s) for s in obs)
            first = by_obs[oids[0]]
            for ch in size.chunks(_whole(first), first[0].episode.n_steps, weight=len(obs)):
                cols = []
                for o in oids:
                    mine = {(u.condition.name, u.seeds): u for u in by_obs[o]}
                    cols.append(tuple(mine[(p.unit.condition.name, p.unit.seeds)] for p in ch))
                tasks.append(ClosedLoopTask(tuple(obs), params, tuple(ch), tuple(cols)))
    return tasks


def _fold_replays(by_kind: dict[str, list]) -> dict[tuple[str, str], ReplayUnit]:
    """Take out of ``by_kind["replay"]`` the replays that a measured rollout of the same
    observer on the same trajectories computes anyway (the rollout's first pass is that
    replay, run on the same rows): (observer id, trajectories key) -> replay unit."""
    rolled = {(u.observer.id, u.trajectories.key) for u in by_kind.get("rollout", ())
              if u.mode == "measured"}
    folded = {(u.observer.id, u.trajectories.key): u for u in by_kind.get("replay", ())
              if (u.observer.id, u.trajectories.key) in rolled}
    if folded:
        taken = {r.key for r in folded.values()}
        rest = [u for u in by_kind["replay"] if u.key not in taken]
        if rest:
            by_kind["replay"] = rest
        else:
            del by_kind["replay"]
    return folded


def _rollout_tasks(store, units: list[RolloutUnit], size: _Sizing, tables,
                   folded: dict[tuple[str, str], ReplayUnit]) -> list:
    tasks = []
    groups = _group(units, lambda u: (u.observer.id, u.trajectories.episode, u.mode, u.warmup,
                                      u.stride))
    for group in groups.values():
        u0 = group[0]
        params = _params(store, u0.observer)
        trajs = list({u.trajectories.key: u.trajectories for u in group}.values())
        grid = tuple(dict.fromkeys((u.H, u.k) for u in group))
        # this group's replays (all its chunks carry their seed ranges); no other group
        # of the observer (another warmup or stride) writes them again
        mine_replays = {t.key: folded.pop((u0.observer.id, t.key), None) for t in trajs} \
            if u0.mode == "measured" else {}
        for ch in size.chunks(_whole(trajs), u0.trajectories.episode.n_steps):
            keys = {p.unit.key for p in ch}
            mine = tuple(u for u in group if u.trajectories.key in keys)
            rus = [mine_replays.get(p.unit.key) for p in ch]
            replays = tuple(None if r is None else Part(r, p.lo, p.hi)
                            for r, p in zip(rus, ch, strict=True)) if any(rus) else ()
            tasks.append(RolloutTask(u0.observer, params, u0.mode, u0.warmup, u0.stride, grid,
                                     tuple(ch), mine, LazyLogs(tables, ch), replays))
    return tasks


def _train_tasks(store, units: list[CheckpointUnit], workers: int) -> list:
    from wmbench.learned.datasets import load_dataset
    from wmbench.learned.train import Job, make_groups

    jobs = {u.key: u for u in units}
    groups = make_groups([Job(u.entry, u.key, u.upstream()["train"].key,
                              u.upstream()["val"].key) for u in units], workers)
    tasks = []
    for g in groups:
        us = tuple(jobs[j.key] for j in g)
        data = {}
        for u in us:
            for d in u.upstream().values():
                if d.key not in data:
                    data[d.key] = load_dataset(store, d)
        tasks.append(TrainTask(us, data))
    return tasks


def encode_whole(units, outputs: list[Output]) -> None:
    """Encode, in place, the tables of every output that is a whole unit of ``units`` to
    the Parquet bytes the store writes (``store.encode``), exactly as ``combine`` and
    ``Store.write`` would: a worker then hands the writing process bytes, not tables."""
    from wmbench.store.store import encode

    size = {u.key: unit_size(u) for u in units}
    for o in outputs:
        if isinstance(o, Output) and o.lo == 0 and size.get(o.unit_key) == o.n:
            o.tables = {k: encode(t.combine_chunks(), o.unit_key) for k, t in o.tables.items()}


def combine(unit, outputs: list[Output]) -> tuple[dict[str, Any], float, dict]:
    """One unit's tables from its chunk outputs (seed order), its wall time and extras.
    A whole unit already encoded on a worker (``encode_whole``) passes through."""
    if len(outputs) == 1 and not any(isinstance(t, pa.Table) for t in outputs[0].tables.values()):
        o = outputs[0]
        return dict(o.tables), o.wall_s, dict(o.extra)
    outputs = sorted(outputs, key=lambda o: o.lo)
    kinds = list(outputs[0].tables)
    tables = {k: pa.concat_tables([o.tables[k] for o in outputs]).combine_chunks()
              for k in kinds}
    extra: dict = {}
    for o in outputs:
        extra.update(o.extra)
    return tables, sum(o.wall_s for o in outputs), extra
