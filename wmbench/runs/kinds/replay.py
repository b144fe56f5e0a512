"""Replay: one observer over logged expert trajectories (open loop, every measurement fed),
scored per run (position/heading RMSE, control-aware scores) and per step."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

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
    run_columns,
    seed_option,
    settings_columns,
    step_cost,
    units_of,
    whole,
)
from wmbench.runs.kinds.learned import observer_params, observer_upstream
from wmbench.runs.kinds.trajectories import LazyLogs, LogArrays, TrajectoriesUnit
from wmbench.sim.geometry import wrap
from wmbench.stats.catalog import Metric

if TYPE_CHECKING:
    from wmbench.observers.registry import ObserverSpec

VERSION = 2  # bump when the numbers could change
SEED_VALUES = "seed_values_run"  # the SQL that reads a score's per-seed values from it


@dataclass(frozen=True)
class ReplayUnit(UnitBase):
    """One observer replayed over one trajectories unit."""

    kind: ClassVar[str] = "replay"
    companions: ClassVar[tuple[str, ...]] = ("replay_steps",)
    observer: ObserverSpec
    trajectories: TrajectoriesUnit

    def upstream(self):
        return {"trajectories": self.trajectories, **observer_upstream(self.observer)}

    seeds = property(lambda self: self.trajectories.seeds)
    condition = property(lambda self: self.trajectories.condition)
    episode = property(lambda self: self.trajectories.episode)

    @property
    def config(self):
        return {"protocol": "replay", "version": VERSION,
                "observer": self.observer.identity()}

    @property
    def label(self) -> str:
        return f"{self.observer.name} @ {self.trajectories.condition.name}"

    @property
    def slot(self) -> str:
        return f"replay|{self.observer.name}|{self.trajectories.slot}"

    def cli(self) -> Command:
        t = self.trajectories
        return Command("replay", (("--observers", (self.observer.name,)),
                                 ("--conditions", (t.condition.name,))),
                       (*seed_option(t.seeds), *t.episode.options()))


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
        return units_of(self.parts)

    @property
    def ticks(self) -> int:
        return self.parts[0].unit.trajectories.episode.n_steps

    def cost(self) -> float:
        """Runs x steps x the observer's step cost (``wmbench.runs.tasks.work_estimate``)."""
        return sum(p.n for p in self.parts) * self.ticks * step_cost(self.observer)

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.replay import run_observer

        t0 = time.perf_counter()
        lg = self.logs.load()
        obs = make_observer(self.observer, self.params)
        est, _ = run_observer(obs, lg.pose0, lg.context(), lg.u_odo, lg.z, lg.mask,
                              progress=lambda k: tick())
        bounds = np.cumsum([0, *(p.n for p in self.parts)])
        return replay_outputs([(p, slice(lo, hi)) for p, lo, hi in
                                zip(self.parts, bounds[:-1], bounds[1:], strict=True)],
                               lg, est, t0)


def replay_outputs(parts: Sequence[tuple[Part, slice]], lg: LogArrays, est: np.ndarray,
                    t0: float) -> list[Output]:
    """The replay tables of ReplayUnit parts, each with its rows of ``lg``, from the
    replay's estimates ``est`` (B, T, n) (``t0``: when the task started). Every score is a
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
        per_run = {**run_columns(u.observer.name, conds, seeds),
                   **{k: v[sl] for k, v in errs.items()},
                   **{k: v[sl] for k, v in ctl_run.items()},
                   **observer_columns(u.observer, p.n),
                   **settings_columns(u, p.n, u.trajectories)}
        steps = _replay_steps(u, conds, seeds, est[sl], lg.target[sl],
                              {k: v[sl] for k, v in ctl_step.items()})
        out.append(Output(u.key, p.lo, p.n, {"replay_steps": steps, "replay": pa.table(per_run)},
                          wall))
    return out


def _control_scores(lg: LogArrays, ep, est: np.ndarray):
    """The control-oriented scores of a replay (wmbench.protocols.control_scores): the
    logged episode's path and controller, rebuilt as the expert ran them."""
    from wmbench.protocols.control_scores import replay_control_scores

    sc = ep.scenario
    T = lg.u_odo.shape[1]
    path = sc.make_path(T, overrides=lg.path)
    if not ep.builtin_controller:  # a plug-in or learned controller (its spec)
        from wmbench.observers.registry import load_entry

        spec = ep.controller
        family = getattr(load_entry(spec.entry), "linearized_as", None)

        def controller(rows):
            return sc.make_controller(spec, path.take(rows), lg.speed[rows], T)

        return replay_control_scores(path, controller, est, lg.target, sc,
                                     family if family in sc.plant.controllers else None,
                                     ep.timing)
    kw = sc.controller_kwargs(ep.controller)

    def controller(rows):
        return sc.plant.make_controller(ep.controller, path.take(rows), lg.speed[rows], T,
                                        **kw)

    return replay_control_scores(path, controller, est, lg.target, sc, ep.controller,
                                 ep.timing)


def _replay_steps(u: ReplayUnit, conds, seeds, est, target,
                  extra: dict[str, np.ndarray]) -> pa.Table:
    n, T = est.shape[:2]
    pos = np.linalg.norm(est[..., :2] - target[..., :2], axis=-1)
    head = wrap(est[..., 2] - target[..., 2])
    lay = u.trajectories.episode.scenario.layout
    return pa.table({
        "observer": [u.observer.name] * (n * T),
        "condition": np.repeat([c.name for c in conds], T),
        "seed": np.repeat(np.asarray(seeds, dtype=np.int64), T),
        "step": np.tile(np.arange(T), n),
        **{c: est[..., i].ravel() for i, c in enumerate(lay.state_columns("_est"))},
        "pos_err_m": pos.ravel(), "head_err_rad": head.ravel(),
        **{k: v.ravel() for k, v in extra.items()},
        **observer_columns(u.observer, n * T), **settings_columns(u, n * T, u.trajectories),
    })


def build(ctx: BuildContext, units: list[ReplayUnit], size: Sizing) -> list:
    """Tasks of one level's replays: one per (observer, episode setting) and chunk, each
    reading its rows of the level's shared trajectory tables when it runs."""
    tasks = []
    for group in group_by(units, lambda u: (u.observer.id, u.trajectories.episode)).values():
        spec = group[0].observer
        params = observer_params(ctx.store, spec)
        for ch in size.chunks(whole(group), group[0].trajectories.episode.n_steps):
            traj_parts = [Part(p.unit.trajectories, p.lo, p.hi) for p in ch]
            tasks.append(ReplayTask(spec, params, tuple(ch), LazyLogs(ctx.tables, traj_parts)))
    return tasks


# ---------------------------------------------------------------------------- scores
SCORES: dict[str, Metric] = {m.name: m for m in [
    Metric.per_run("replay_pos", "replay", "pos_rmse_m", "m",
                   "replay position RMSE over all steps (mean over seeds)"),
    Metric.per_run("replay_head", "replay", "head_rmse_rad", "rad",
                   "replay heading RMSE over all steps (mean over seeds)"),
    Metric.per_run("replay_lat", "replay", "lat_rmse_m", "m",
                   "replay lateral (path-normal) error RMSE of the estimate"),
    Metric.per_run("replay_along", "replay", "along_rmse_m", "m",
                   "replay along-track error RMSE of the estimate"),
    Metric.per_run("replay_goal", "replay", "goal_rmse_m", "m",
                   "replay look-ahead error: RMS distance between the controller's goal point "
                   "from the estimate and from the true pose"),
    Metric.per_run("replay_cmd", "replay", "cmd_dev", "1",
                   "replay command deviation: RMS of the (v, omega) command from the estimate minus "
                   "from the true pose, each as a fraction of its actuator range"),
    Metric.per_run("replay_cmdw", "replay", "cmd_omega_rmse_rad_s", "rad/s",
                   "replay yaw-rate command deviation (RMS, estimate vs true pose)"),
    Metric.per_run("replay_cmdv", "replay", "cmd_v_rmse_m_s", "m/s",
                   "replay speed command deviation (RMS, estimate vs true pose)"),
    Metric.per_run("replay_ctpred", "replay", "ctpred_rmse_m", "m",
                   "replay predicted cross-track: the yaw-rate command deviation through the "
                   "linearized tracking loop (RMS)"),
]}


def unit_for(m: Metric, spec: ObserverSpec, cond, seeds, ep, warmup: int = 10,
             stride: int = 10) -> ReplayUnit:
    """The unit that holds score ``m`` of one observer and condition."""
    return ReplayUnit(spec, TrajectoriesUnit(cond, tuple(seeds), ep))
