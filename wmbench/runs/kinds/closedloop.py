"""Closed loop: each observer's estimate drives the controller; tracking metrics per run
(and, with ``--traces``, per step)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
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
    make_observer,
    observer_columns,
    run_columns,
    seed_option,
    seeds_json,
    seeds_label,
    settings_columns,
    step_cost,
    whole,
    world_of,
)
from wmbench.runs.kinds.learned import observer_params, observer_upstream
from wmbench.stats.catalog import Metric

if TYPE_CHECKING:
    from wmbench.observers.registry import ObserverSpec

VERSION = 2  # bump when the numbers could change
SEED_VALUES = "seed_values_run"  # the SQL that reads a score's per-seed values from it


@dataclass(frozen=True)
class ClosedLoopUnit(UnitBase):
    """One observer driving the controller on one condition for a seed set.

    ``traces`` asks for the per-step companion table too; it is not part of the key
    (the per-run numbers are the same with or without it).
    """

    kind: ClassVar[str] = "closedloop"
    observer: ObserverSpec
    condition: Condition
    seeds: Seeds
    episode: Episode
    traces: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        check_condition(self.condition, self.episode)

    @property
    def companions(self):  # type: ignore[override]
        return ("closedloop_steps",) if self.traces else ()

    def upstream(self):
        return observer_upstream(self.observer)

    @property
    def config(self):
        return {"protocol": "closedloop", "version": VERSION,
                "observer": self.observer.identity(), "condition": self.condition.to_json(),
                "seeds": seeds_json(self.seeds), "episode": self.episode.to_json()}

    @property
    def label(self) -> str:
        return f"{self.observer.name} @ {self.condition.name}"

    @property
    def slot(self) -> str:
        return f"closedloop|{self.observer.name}|{self.condition.name}|" \
               f"{seeds_label(self.seeds)}|{self.episode.label()}"

    def cli(self) -> Command:
        return Command("closedloop", (("--observers", (self.observer.name,)),
                                      ("--conditions", (self.condition.name,))),
                       (*seed_option(self.seeds), *self.episode.options(),
                        *(["--traces"] if self.traces else [])))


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

    def cost(self) -> float:
        """Runs x steps x the observers' step costs (``wmbench.runs.tasks.work_estimate``)."""
        return sum(p.n for p in self.runs) * self.ticks * sum(step_cost(o) for o in self.observers)

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.episode import run_episodes
        from wmbench.protocols.metrics import closedloop_metrics

        t0 = time.perf_counter()
        ep = self.runs[0].unit.episode
        sc = ep.scenario
        world = world_of(self.runs, "closedloop", False)
        observers = [make_observer(o, p) for o, p in zip(self.observers, self.params, strict=True)]
        log, path = run_episodes(world, sc, ep.controller, ep.timing, observers,
                                 progress=lambda k: tick(), record_sensing=False)
        metrics, ct = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage,
                                         sc.cross_track, sc.dt, sc.plant, ep.timing, log.dead)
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
                table = pa.table({**run_columns(spec.name, [u.condition] * rp.n, seeds),
                                  **{k: v[sl] for k, v in metrics.items()},
                                  **observer_columns(spec, rp.n), **settings_columns(u, rp.n)})
                tables = {"closedloop": table}
                if u.traces:
                    tables = {"closedloop_steps": _closedloop_steps(u, seeds, log, ct, sl),
                              **tables}
                out.append(Output(u.key, rp.lo, rp.n, tables, wall))
                lo += rp.n
        return out


def _closedloop_steps(u: ClosedLoopUnit, seeds, log, ct, sl: slice) -> pa.Table:
    """Per-step true and estimated states, tracking error and commands (named by the
    plant's layout; a plant that can crash adds ``dead``)."""
    tg, est = log.target[sl], log.est[sl]
    n, T = tg.shape[:2]
    plant = u.episode.scenario.plant
    lay = plant.layout
    uc = log.u_cmd[sl]
    dead = {"dead": log.dead[sl].ravel()} if plant.can_crash else {}
    return pa.table({
        "observer": [u.observer.name] * (n * T), "condition": [u.condition.name] * (n * T),
        "seed": np.repeat(seeds, T), "step": np.tile(np.arange(T), n),
        **{c: tg[..., i].ravel() for i, c in enumerate(lay.state_columns("_true"))},
        **{c: est[..., i].ravel() for i, c in enumerate(lay.state_columns("_est"))},
        "ct_m": ct[sl].ravel(),
        **{c: uc[..., i].ravel() for i, c in enumerate(lay.control_columns())},
        "outage": log.outage[sl].ravel(), **dead,
        **observer_columns(u.observer, n * T), **settings_columns(u, n * T),
    })


def build(ctx: BuildContext, units: list[ClosedLoopUnit], size: Sizing) -> list:
    """Tasks of one level's closed loops: observers missing the same (condition, seeds) of
    one episode setting run together on one tiled world, chunked."""
    tasks = []
    for group in group_by(units, lambda u: u.episode).values():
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
            params = tuple(observer_params(ctx.store, s) for s in obs)
            first = by_obs[oids[0]]
            for ch in size.chunks(whole(first), first[0].episode.n_steps, weight=len(obs)):
                cols = []
                for o in oids:
                    mine = {(u.condition.name, u.seeds): u for u in by_obs[o]}
                    cols.append(tuple(mine[(p.unit.condition.name, p.unit.seeds)] for p in ch))
                tasks.append(ClosedLoopTask(tuple(obs), params, tuple(ch), tuple(cols)))
    return tasks


# ---------------------------------------------------------------------------- scores
SCORES: dict[str, Metric] = {m.name: m for m in [
    Metric.per_run("closedloop_ct", "closedloop", "ct_rmse_m", "m",
                   "closed-loop cross-track RMSE (mean over seeds)"),
    Metric.per_run("closedloop_ctmax", "closedloop", "ct_max_m", "m",
                   "closed-loop maximum cross-track error"),
    Metric.per_run("closedloop_diverged", "closedloop", "diverged_frac", "1",
                   "closed-loop share of steps with cross-track above 1 m"),
    Metric.per_run("closedloop_effort", "closedloop", "effort_rad2_s2", "rad2/s2",
                   "closed-loop control effort (mean squared omega command)"),
    Metric.per_run("closedloop_recovery", "closedloop", "recovery_s", "s",
                   "closed-loop restricted mean recovery time after outages: an outage "
                   "not recovered by the episode's end counts the time to the end "
                   "(censored), so this is a lower bound on the mean; runs without an "
                   "ended outage are skipped"),
    Metric.per_run("closedloop_pos", "closedloop", "pos_rmse_m", "m",
                   "closed-loop estimate position RMSE"),
    Metric.per_run("closedloop_head", "closedloop", "head_rmse_rad", "rad",
                   "closed-loop estimate heading RMSE"),
]}


def unit_for(m: Metric, spec: ObserverSpec, cond, seeds, ep, warmup: int = 10,
             stride: int = 10) -> ClosedLoopUnit:
    """The unit that holds score ``m`` of one observer and condition."""
    return ClosedLoopUnit(spec, cond, tuple(seeds), ep)
