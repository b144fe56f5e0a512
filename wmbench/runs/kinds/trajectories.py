"""Trajectories: expert trajectory logs of one condition for a seed set (the replay and
rollout protocols' input), written as one wide per-step table."""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.errors import WmbenchError
from wmbench.runs.base import (
    _NOTICK,
    BuildContext,
    Command,
    Episode,
    Output,
    Part,
    Seeds,
    Sizing,
    Tick,
    UnitBase,
    check_condition,
    group_by,
    seed_option,
    seeds_json,
    seeds_label,
    settings_columns,
    shared_key,
    units_of,
    whole,
    world_of,
)

if TYPE_CHECKING:
    from wmbench.observers.protocol import ObserverContext

VERSION = 2  # bump when the numbers could change


@dataclass(frozen=True)
class TrajectoriesUnit(UnitBase):
    """Expert trajectory logs of one condition for a seed set (the replay protocol's input)."""

    kind: ClassVar[str] = "trajectories"
    condition: Condition
    seeds: Seeds
    episode: Episode

    def __post_init__(self) -> None:
        check_condition(self.condition, self.episode)

    @functools.cached_property
    def key(self) -> str:
        return shared_key(self)

    @property
    def config(self):
        return {"protocol": "replay-log", "version": VERSION,
                "condition": self.condition.to_json(), "seeds": seeds_json(self.seeds),
                "episode": self.episode.to_json()}

    @property
    def label(self) -> str:
        return f"{self.condition.name} x {len(self.seeds)} seeds"

    @property
    def slot(self) -> str:
        return f"trajectories|{self.condition.name}|{seeds_label(self.seeds)}|" \
               f"{self.episode.label()}"

    def cli(self) -> Command:
        return Command("simulate", (("--conditions", (self.condition.name,)),),
                       (*seed_option(self.seeds), *self.episode.options()))


@dataclass(frozen=True)
class TrajectoriesTask:
    parts: tuple[Part, ...]  # TrajectoriesUnit parts sharing one episode

    @property
    def label(self) -> str:
        return f"simulate {len(self.parts)} condition(s)"

    @property
    def produces(self) -> list:
        return units_of(self.parts)

    @property
    def ticks(self) -> int:
        return self.parts[0].unit.episode.n_steps

    def cost(self) -> float:
        """Runs x steps (``wmbench.runs.tasks.work_estimate``)."""
        return sum(p.n for p in self.parts) * self.ticks

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.episode import run_episodes

        t0 = time.perf_counter()
        ep = self.parts[0].unit.episode
        world = world_of(self.parts, "replay", True)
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
    """The wide per-step table of a part's runs; its state, command, proprioception and
    sensing columns are named by the plant's layout (the unicycle's: x_m, y_m, theta_rad,
    v_cmd, omega_cmd, v_odo, omega_odo, r{i}_m, b{i}_rad, m{i})."""
    n = p.n
    T = log.u_cmd.shape[1]
    plant = p.unit.episode.scenario.plant
    lay = plant.layout
    K = p.unit.episode.scenario.K
    cols: dict[str, Any] = {
        "condition": np.repeat(np.array([p.unit.condition.name] * n, dtype=object), T),
        "seed": np.repeat(np.array(p.seeds, dtype=np.int64), T),
        "step": np.tile(np.arange(T), n),
    }
    nx = lay.n_state
    st, tg = log.states[sl, :T].reshape(-1, nx), log.target[sl].reshape(-1, nx)
    cols |= {c: st[:, i] for i, c in enumerate(lay.state_columns())}
    cols |= {c: tg[:, i] for i, c in enumerate(lay.state_columns("_true"))}
    uc = log.u_cmd[sl].reshape(-1, lay.n_control)
    uo = log.u_odo[sl].reshape(-1, lay.n_proprio)
    cols |= {c: uc[:, i] for i, c in enumerate(lay.control_columns())}
    cols |= {c: uo[:, i] for i, c in enumerate(lay.proprio_columns())}
    cols["outage"] = log.outage[sl].reshape(-1)
    if plant.can_crash:
        cols["dead"] = log.dead[sl].reshape(-1)
    C = log.z.shape[2]
    z, m = log.z[sl].reshape(-1, C, 2), log.mask[sl].reshape(-1, C)
    for i, (c0, c1, cm) in enumerate(lay.channel_columns(K)):
        cols[c0], cols[c1], cols[cm] = z[:, i, 0], z[:, i, 1], m[:, i]
    for name, v in world.path.items():
        cols[f"path_{name}"] = np.repeat(v[sl], T)
    cols["speed_mps"] = np.repeat(world.v_cmd[sl], T)
    return pa.table(cols | settings_columns(p.unit, n * T))


@dataclass(frozen=True)
class LogArrays:
    """Trajectory logs back as arrays. B runs (part-major), T steps."""

    conditions: list[Condition]  # per run
    seeds: np.ndarray  # (B,)
    pose0: np.ndarray  # (B, n) true start state
    states: np.ndarray  # (B, T, n) s_k
    target: np.ndarray  # (B, T, n)
    u_cmd: np.ndarray  # (B, T, u)
    u_odo: np.ndarray  # (B, T, p)
    z: np.ndarray  # (B, T, C, 2)
    mask: np.ndarray  # (B, T, C)
    outage: np.ndarray  # (B, T)
    path: dict[str, np.ndarray]  # the runs' path parameters, each (B,)
    speed: np.ndarray  # (B,)
    scenario: Any = None  # the scenario of the logs (wmbench.scenario.Scenario)
    dead: np.ndarray | None = None  # (B, T) the plant had crashed (plants that can crash)

    def context(self) -> ObserverContext:
        from wmbench.observers.protocol import ObserverContext

        sc = self.scenario
        plant = sc.plant
        if plant.kind == "unicycle":
            return ObserverContext(**{k: np.array([getattr(c, k) for c in self.conditions])
                                      for k in ("sig_v", "sig_w", "sig_r", "sig_b")},
                                   landmarks=sc.landmark_xy, dt=sc.dt)
        params = {k: np.array([getattr(c, k) for c in self.conditions])
                  for k in plant.axes.told}
        return ObserverContext.from_params(params, sc.landmark_xy, sc.dt, plant)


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
    sc = parts[0].unit.episode.scenario
    lay = sc.layout
    K = lay.landmark_count(pieces[0][1].column_names)
    chans = lay.channel_columns(K)

    def col(t, name, n, T):
        return t.column(name).to_numpy().reshape(n, T)

    conds, seeds = [], []
    fields = ("states", "target", "u_cmd", "u_odo", "z", "mask", "outage", "speed")
    arrays: dict[str, list] = {k: [] for k in (*fields, "dead")}
    path: dict[str, list] = {}
    for p, t, T in pieces:
        conds += [p.unit.condition] * p.n
        seeds.append(np.array(p.seeds, dtype=np.int64))
        c = functools.partial(col, t, n=p.n, T=T)
        arrays["states"].append(np.stack([c(q) for q in lay.state_columns()], -1))
        arrays["target"].append(np.stack([c(q) for q in lay.state_columns("_true")], -1))
        arrays["u_cmd"].append(np.stack([c(q) for q in lay.control_columns()], -1))
        arrays["u_odo"].append(np.stack([c(q) for q in lay.proprio_columns()], -1))
        arrays["z"].append(np.stack([np.stack([c(a), c(b)], -1) for a, b, _ in chans], 2))
        arrays["mask"].append(np.stack([c(m) for _, _, m in chans], -1).astype(bool))
        arrays["outage"].append(c("outage").astype(bool))
        arrays["speed"].append(c("speed_mps")[:, 0])
        if sc.plant.can_crash:
            arrays["dead"].append(c("dead").astype(bool))
        for name in t.column_names:
            if name.startswith("path_"):
                path.setdefault(name[5:], []).append(c(name)[:, 0])
    cat = {k: np.concatenate(arrays[k]) for k in fields}
    return LogArrays(conditions=conds, seeds=np.concatenate(seeds),
                     pose0=cat["states"][:, 0].copy(), **cat,
                     path={k: np.concatenate(v) for k, v in path.items()},
                     scenario=sc,
                     dead=np.concatenate(arrays["dead"]) if arrays["dead"] else None)


def build(ctx: BuildContext, units: list[TrajectoriesUnit], size: Sizing) -> list:
    """Tasks of one level's trajectories units: one per episode setting and chunk."""
    tasks = []
    for group in group_by(units, lambda u: u.episode).values():
        for ch in size.chunks(whole(group), group[0].episode.n_steps):
            tasks.append(TrajectoriesTask(tuple(ch)))
    return tasks
