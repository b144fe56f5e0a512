"""Rollouts: one observer's H-step rollouts from forks of the replay (update interval k;
None = inf), measured (the logged odometry) or policy-coupled (a copy of the plant driven
by the rollout's own estimate), one row per (seed, h); and the rollout scores' names."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.runs.base import (
    _NOTICK,
    BuildContext,
    Command,
    Output,
    Part,
    Sizing,
    Tick,
    UnitBase,
    group_by,
    make_observer,
    observer_columns,
    seed_option,
    settings_columns,
    step_cost,
    units_of,
    whole,
    world_of,
)
from wmbench.runs.kinds.learned import observer_params, observer_upstream
from wmbench.runs.kinds.replay import ReplayUnit, replay_outputs
from wmbench.runs.kinds.trajectories import LazyLogs, LogArrays, TrajectoriesUnit
from wmbench.stats.catalog import Metric
from wmbench.vocabulary import MODES, k_label

if TYPE_CHECKING:
    from wmbench.observers.registry import ObserverSpec

VERSION = 3  # bump when the numbers could change
SEED_VALUES = "seed_values_rollout"  # the SQL that reads a score's per-seed values from it
KIND_NAME = "rollout"


@dataclass(frozen=True)
class RolloutUnit(UnitBase):
    """One observer's H-step rollouts (update interval k; None = inf) on a trajectories unit."""

    kind: ClassVar[str] = "rollout"
    observer: ObserverSpec
    trajectories: TrajectoriesUnit
    mode: str
    H: int
    k: int | None
    warmup: int = 10
    stride: int = 10

    def __post_init__(self) -> None:
        from wmbench.protocols.rollout import check_grid

        if self.k is not None and int(self.k) > int(self.H):  # delivers nothing: it is inf
            object.__setattr__(self, "k", None)
        if self.mode not in MODES:
            raise WmbenchError(f"unknown rollout mode {self.mode!r}; known: {', '.join(MODES)}")
        try:
            check_grid(self.trajectories.episode.n_steps, [(self.H, self.k)], self.warmup,
                       self.stride)
        except ValueError as e:
            raise WmbenchError(str(e)) from None

    def upstream(self):
        return {"trajectories": self.trajectories, **observer_upstream(self.observer)}

    seeds = property(lambda self: self.trajectories.seeds)
    condition = property(lambda self: self.trajectories.condition)
    episode = property(lambda self: self.trajectories.episode)

    @property
    def config(self):
        cfg = {"protocol": "rollout", "version": VERSION,
               "observer": self.observer.identity(), "mode": self.mode, "H": int(self.H),
               "k": k_label(self.k), "warmup": int(self.warmup), "stride": int(self.stride)}
        if self.mode == "policy":  # the plant's time-indexed law (the unicycle's: POLICY_CONTROLLER)
            ep = self.trajectories.episode
            cfg["controller"] = ep.scenario.plant.policy_controller if ep.builtin_controller \
                else ep.controller_name  # a plug-in's or a policy's own law (its identity:
            # the episode's)
        return cfg

    @property
    def label(self) -> str:
        return (f"{self.observer.name} @ {self.trajectories.condition.name} H={self.H} "
                f"k={k_label(self.k)}" + (" policy" if self.mode == "policy" else ""))

    @property
    def slot(self) -> str:
        return (f"rollout|{self.observer.name}|{self.mode}|{self.H}|{k_label(self.k)}|"
                f"{self.warmup}|{self.stride}|{self.trajectories.slot}")

    def cli(self) -> Command:
        t = self.trajectories
        lists = [("--observers", (self.observer.name,)), ("--conditions", (t.condition.name,)),
                 ("--H", (str(self.H),))]
        if self.mode != "policy" or self.k is not None:  # policy without k: no measurements
            lists.append(("--k", (k_label(self.k),)))
        extra = ["--mode", "policy"] if self.mode == "policy" else []
        if self.warmup != 10:
            extra += ["--warmup", str(self.warmup)]
        if self.stride != 10:
            extra += ["--stride", str(self.stride)]
        return Command("rollout", tuple(lists),
                       (*seed_option(t.seeds), *extra, *t.episode.options()))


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
        return [*self.units, *units_of(p for p in self.replays if p is not None)]

    @property
    def ticks(self) -> int:
        from wmbench.protocols.rollout import rollout_steps

        T = self.trajs[0].unit.episode.n_steps
        if self.mode == "policy":
            return T + max(H for H, _ in self.grid)
        return T + rollout_steps(self.grid)

    def cost(self) -> float:
        """Runs x steps x the observer's step cost (``wmbench.runs.tasks.work_estimate``)."""
        return sum(p.n for p in self.trajs) * self.ticks * step_cost(self.observer)

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.rollout import measured_rollouts, policy_rollouts

        t0 = time.perf_counter()
        lg = self.logs.load()
        obs = make_observer(self.observer, self.params)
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
            out += replay_outputs([(rp, rows[p.unit.key][0]) for rp, p in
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
        **observer_columns(u.observer, rows), **settings_columns(u, rows, u.trajectories),
    })


def _policy_plant(lg: LogArrays, trajs: Sequence[Part], with_sensing: bool = False):
    """Regenerate each run's odometry noise (and its sensing, ``with_sensing``) and check
    that it reproduces the log."""
    from wmbench.protocols.rollout import PolicyPlant, Sensing

    ep = trajs[0].unit.episode
    plant = ep.scenario.plant
    world = world_of(trajs, "replay", True)
    T = lg.u_odo.shape[1]
    if set(world.path) != set(lg.path) or not all(
            np.allclose(world.path[k], lg.path[k], rtol=0, atol=1e-9) for k in world.path):
        raise WmbenchError("the regenerated noise does not match the trajectory logs "
                           "(path parameters differ); resimulate them with --force")
    params = {p: np.repeat(world.params[p], T) for p in plant.proprio_axes}
    n_u, n_p, n_x = (plant.layout.n_control, plant.layout.n_proprio, plant.layout.n_state)
    dead = None if lg.dead is None else lg.dead.reshape(-1)
    odo = plant.proprioception(lg.states.reshape(-1, n_x), lg.u_cmd.reshape(-1, n_u),
                               ep.scenario.dt, params, world.odo_noise.reshape(-1, n_p), dead)
    if not np.allclose(odo, lg.u_odo.reshape(-1, n_p), rtol=0, atol=1e-9):
        raise WmbenchError("the regenerated odometry noise does not reproduce the trajectory "
                           "logs; resimulate them with --force")
    sensing = None
    if with_sensing:
        sensing = Sensing.from_world(world, ep.scenario)
        B = lg.u_odo.shape[0]
        rows = np.repeat(np.arange(B), T)
        steps = np.tile(np.arange(T), B)
        z, m = sensing.sense(lg.target.reshape(-1, n_x), rows, steps)  # z_k is taken at target_k
        if not (np.array_equal(m, lg.mask.reshape(m.shape))
                and np.allclose(z, lg.z.reshape(z.shape), rtol=0, atol=1e-9)):
            raise WmbenchError("the regenerated sensing noise does not reproduce the trajectory "
                               "logs; resimulate them with --force")
    return PolicyPlant.build(lg.states, lg.path, lg.speed, world.params, world.odo_noise,
                             ep.scenario, ep.timing, sensing, lg.u_cmd, lg.dead,
                             controller=None if ep.builtin_controller else ep.controller)




def work(units: Sequence[RolloutUnit]) -> int:
    """Runs x observers the units compute (a rollout's grid shares its runs)."""
    return sum(len(u.trajectories.seeds) for u in {
        (u.observer.id, u.mode, u.warmup, u.stride, u.trajectories.key): u
        for u in units}.values())


def absorb(by_kind: dict[str, list]) -> dict[tuple[str, str], ReplayUnit]:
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


def build(ctx: BuildContext, units: list[RolloutUnit], size: Sizing) -> list:
    """Tasks of one level's rollouts: one per (observer, episode setting, mode, warm-up,
    stride) and chunk of trajectories, each computing its whole (H, k) grid; a measured
    one also writes the replays it absorbed (``absorb``)."""
    folded = ctx.absorbed.get(KIND_NAME, {})
    tasks = []
    groups = group_by(units, lambda u: (u.observer.id, u.trajectories.episode, u.mode, u.warmup,
                                      u.stride))
    for group in groups.values():
        u0 = group[0]
        params = observer_params(ctx.store, u0.observer)
        trajs = list({u.trajectories.key: u.trajectories for u in group}.values())
        grid = tuple(dict.fromkeys((u.H, u.k) for u in group))
        # this group's replays (all its chunks carry their seed ranges); no other group
        # of the observer (another warmup or stride) writes them again
        mine_replays = {t.key: folded.pop((u0.observer.id, t.key), None) for t in trajs} \
            if u0.mode == "measured" else {}
        for ch in size.chunks(whole(trajs), u0.trajectories.episode.n_steps):
            keys = {p.unit.key for p in ch}
            mine = tuple(u for u in group if u.trajectories.key in keys)
            rus = [mine_replays.get(p.unit.key) for p in ch]
            replays = tuple(None if r is None else Part(r, p.lo, p.hi)
                            for r, p in zip(rus, ch, strict=True)) if any(rus) else ()
            tasks.append(RolloutTask(u0.observer, params, u0.mode, u0.warmup, u0.stride, grid,
                                     tuple(ch), mine, LazyLogs(ctx.tables, ch), replays))
    return tasks


# ---------------------------------------------------------------------------- scores
ROLLOUT_QUANTITIES = {  # quantity -> (column, aggregation over seeds, first step averaged)
    # the paper's score: each seed's RMSE over its forks at h = H, averaged over seeds
    "pos": ("pos_rmse_m", "mean", None),
    "head": ("head_rmse_rad", "mean", None),
    # pooled: the RMSE over all forks of all seeds at h = H
    "pospool": ("pos_mse_m2", "rms", None),
    "headpool": ("head_mse_rad2", "rms", None),
    # the pooled RMSE at each h = 1..H, averaged over h
    "posmean": ("pos_mse_m2", "rms", 1),
    "headmean": ("head_mse_rad2", "rms", 1),
}


# Names shown by --list-metrics as examples of the rollout patterns (the paper's grid).
ROLLOUT_EXAMPLES = (
    [f"rollout_pos_H20_k{k}" for k in ("1", "2", "5", "10", "20", "inf")]
    + [f"rollout_pos_H{H}_k{k}" for H in (5, 80) for k in ("1", "5", "20", "inf")]
    + ["rollout_head_H20_kinf", "rollout_pospool_H20_kinf", "rollout_posmean_H20_kinf",
       "rollout_headmean_H20_kinf", "policy_pos_H20"]
    + [f"policy_pos_H{H}_k{k}" for H in (20, 80) for k in (1, 5, 20)] + ["policy_pos_H80"]
)

_NAME = re.compile(r"^(?:rollout_(?P<q>[a-z]+)_H(?P<H>\d+)_k(?P<k>\d+|inf)"
                   r"|policy_(?P<pq>[a-z]+)_H(?P<pH>\d+)(?:_k(?P<pk>\d+|inf))?)$")


def rollout_metric_name(quantity: str, H: int, k: int | None = None,
                        mode: str = "measured") -> str:
    """'rollout_pos_H20_kinf', 'rollout_posmean_H20_k5', 'policy_head_H20' (k = inf),
    'policy_pos_H20_k5', ..."""
    if quantity not in ROLLOUT_QUANTITIES:
        raise WmbenchError(f"unknown rollout quantity {quantity!r}; known: "
                           f"{', '.join(ROLLOUT_QUANTITIES)}")
    if mode == "policy":
        return f"policy_{quantity}_H{int(H)}" + ("" if k is None else f"_k{int(k)}")
    return f"rollout_{quantity}_H{int(H)}_k{k_label(k)}"


def parse_rollout(name: str) -> tuple[str, int, int | None, str] | None:
    """(quantity, H, k, mode) for a rollout metric name (k None = inf), None if it is not one."""
    m = _NAME.match(name.strip())
    if m is None:
        return None
    if m["q"]:
        return m["q"], int(m["H"]), None if m["k"] == "inf" else int(m["k"]), "measured"
    pk = m["pk"]
    return m["pq"], int(m["pH"]), None if pk in (None, "inf") else int(pk), "policy"


def metric(name: str) -> Metric | None:
    """The rollout score a name follows the pattern of (None: not a rollout name); a name
    that follows it with an impossible value is a WmbenchError."""
    name = name.strip()
    parsed = parse_rollout(name)
    if parsed is None:
        return None
    qty, H, k, mode = parsed
    if qty not in ROLLOUT_QUANTITIES:
        raise WmbenchError(f"metric {name!r}: unknown rollout quantity {qty!r} "
                           f"(known: {', '.join(ROLLOUT_QUANTITIES)})")
    if not (1 <= int(H) <= 100_000):
        raise WmbenchError(f"metric {name!r}: horizon must be >= 1")
    if k is not None and int(k) < 1:
        raise WmbenchError(f"metric {name!r}: update interval k must be >= 1 or inf")
    if k is not None and int(k) > int(H):  # delivers no measurement: the same as inf
        k = None
    col, agg, h_from = ROLLOUT_QUANTITIES[qty]
    what = ("policy-coupled" + ("" if k is None else f" (measured every k={k})")
            if mode == "policy" else "measurement-free" if k is None else f"k={k}")
    how = ("per-seed RMSE over forks, mean over seeds" if agg == "mean"
           else "RMSE over all forks and seeds")
    return Metric(name, KIND_NAME, col, agg, "rad" if "head" in qty else "m",
                  f"{what} rollout {'heading' if 'head' in qty else 'position'} error "
                  + (f"averaged over h=1..{H}" if h_from else f"at step H={H}")
                  + f" ({how})",
                  H=int(H), k=None if k is None else int(k), mode=mode,
                  h_from=int(H) if h_from is None else h_from, sql=SEED_VALUES)


def listed() -> list[Metric]:
    """Examples of the rollout patterns (the paper's grid), for --list-metrics."""
    return [m for m in (metric(n) for n in ROLLOUT_EXAMPLES) if m is not None]


UNKNOWN_HINT = ("rollout scores such as rollout_pos_H20_kinf, rollout_head_H20_k5, "
                "rollout_posmean_H20_k5, policy_pos_H20, policy_pos_H20_k5")


def unit_for(m: Metric, spec: ObserverSpec, cond, seeds, ep, warmup: int = 10,
             stride: int = 10) -> RolloutUnit:
    """The unit that holds score ``m`` of one observer and condition."""
    return RolloutUnit(spec, TrajectoriesUnit(cond, tuple(seeds), ep), m.mode, m.H, m.k,
                       warmup, stride)



# ---------------------------------------------------------------------------- summaries
def read_rollouts(store, units: Sequence, columns: list[str] | None = None) -> pa.Table:
    """The rollout tables of ``units`` concatenated (with their ``artifact`` key column)."""
    if not units:
        return pa.table({})
    parts = [store.read(u.kind, u.key, columns=columns) for u in units]
    return pa.concat_tables(parts, promote_options="default")


def _halfwidth(values: np.ndarray) -> float | None:
    """The 95% Student-t half-width of the mean over seeds (None for fewer than 2)."""
    from wmbench.stats.intervals import t_halfwidth

    v = t_halfwidth(values)
    return None if not np.isfinite(v) else v


def rollout_scores(store, units: Sequence) -> list[dict[str, Any]]:
    """Per unit: observer, condition, mode, H, k, seeds, n_forks, the scores (pos_m and
    head_rad: each seed's RMSE over its forks at h = H, averaged over seeds, the paper's,
    with pos_ci95_m and head_ci95_rad, their 95% Student-t half-widths over seeds;
    pospool_m, headpool_rad: the RMSE over all forks and seeds at h = H; posmean_m,
    headmean_rad: the pooled RMSE averaged over h = 1..H), the same under their metric
    names, and the pooled growth curves over h = 1..H (pos_curve_m, head_curve_rad)."""
    if not units:
        return []
    t = read_rollouts(store, units, ["artifact", "condition", "h", "n_forks", "pos_mse_m2",
                                     "head_mse_rad2", "pos_rmse_m", "head_rmse_rad"])
    key = t.column("artifact").to_numpy(zero_copy_only=False)
    cond = t.column("condition").to_numpy(zero_copy_only=False)
    h = t.column("h").to_numpy()
    pos_mse, head_mse = t.column("pos_mse_m2").to_numpy(), t.column("head_mse_rad2").to_numpy()
    pos_rmse, head_rmse = t.column("pos_rmse_m").to_numpy(), t.column("head_rmse_rad").to_numpy()
    n_forks = t.column("n_forks").to_numpy()
    order = np.lexsort((h, key))  # by unit, then h (stable: seeds keep their order)
    sk = key[order]
    bounds = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1], True])
    rows = {sk[a]: order[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)}
    out = []
    for u in units:
        idx = rows.get(u.key)
        if idx is None:
            raise WmbenchError(f"artifact rollout/{u.key} ({u.label}) has no rows")
        H = int(u.H)
        n_seeds = idx.size // H
        pos_c = np.sqrt(pos_mse[idx].reshape(H, n_seeds).mean(1))
        head_c = np.sqrt(head_mse[idx].reshape(H, n_seeds).mean(1))
        last = idx.reshape(H, n_seeds)[-1]  # the h = H row of every seed
        ci = {"pos_ci95_m": _halfwidth(pos_rmse[last]), "head_ci95_rad": _halfwidth(head_rmse[last])}
        scores = {"pos": float(pos_rmse[last].mean()), "head": float(head_rmse[last].mean()),
                  "pospool": float(pos_c[-1]), "headpool": float(head_c[-1]),
                  "posmean": float(pos_c.mean()), "headmean": float(head_c.mean())}
        out.append({
            "observer": u.observer.name, "condition": str(cond[idx[0]]),
            "mode": u.mode, "H": H, "k": k_label(u.k), "seeds": n_seeds,
            "n_forks": int(n_forks[idx[0]]),
            "pos_m": scores["pos"], "pospool_m": scores["pospool"],
            "posmean_m": scores["posmean"], "head_rad": scores["head"],
            "headpool_rad": scores["headpool"], "headmean_rad": scores["headmean"], **ci,
            "metrics": {rollout_metric_name(q, H, u.k, u.mode): v for q, v in scores.items()},
            "pos_curve_m": pos_c.tolist(), "head_curve_rad": head_c.tolist(),
        })
    return out
