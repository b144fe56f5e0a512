"""Replay and closed-loop artifacts: per-run metrics (and optional per-step tables)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.observers.registry import ObserverSpec
from wmbench.protocols.episode import Log, run_episodes
from wmbench.protocols.metrics import closedloop_metrics, estimate_errors
from wmbench.protocols.replay import run_observer
from wmbench.runs.base import SILENT, EpisodeSettings, Reporter, Unit, UnitStatus, dedupe, plan
from wmbench.runs.logs import load_logs, unit_condition, world_for
from wmbench.sim.geometry import wrap
from wmbench.sim.landmarks import MAP_VERSION
from wmbench.store.store import Store


def replay_unit(spec: ObserverSpec, traj: Unit) -> Unit:
    cfg = {"protocol": "replay", "observer": spec.identity()}
    return Unit("replay", cfg, inputs={"trajectories": traj.key},
                label=f"{spec.name} @ {traj.config['condition']['name']}")


def _per_run_columns(observer: str, conds: Sequence[Condition], seeds: np.ndarray) -> dict:
    return {"observer": [observer] * len(seeds), "condition": [c.name for c in conds],
            "seed": seeds}


def ensure_replay(store: Store, specs: Sequence[ObserverSpec], trajs: Sequence[Unit],
                  force: bool = False, rep: Reporter = SILENT) -> list[UnitStatus]:
    """Replay each observer over each trajectory unit; one artifact per (observer, unit)."""
    pairs = {replay_unit(s, t).key: (s, t) for s in specs for t in trajs}
    units = [replay_unit(s, t) for s, t in pairs.values()]
    cached, todo = plan(store, units, force, also=("replay_steps",))
    out = [UnitStatus(u, "cached") for u in cached]
    by_obs: dict[str, list[Unit]] = {}
    for u in todo:
        by_obs.setdefault(u.config["observer"]["name"], []).append(u)
    for name, units_o in by_obs.items():
        spec = pairs[units_o[0].key][0]
        t0 = time.perf_counter()
        traj_units = [pairs[u.key][1] for u in units_o]
        logs = load_logs(store, traj_units)
        obs = spec.make()
        T = logs.u_odo.shape[1]
        with rep.progress(f"replay {name} ({len(traj_units)} condition(s))", T) as tick:
            est, _ = run_observer(obs, logs.pose0, logs.context(), logs.u_odo, logs.z,
                                  logs.mask, progress=lambda k: tick())
        errs = estimate_errors(est, logs.target)
        wall = (time.perf_counter() - t0) / len(units_o)
        lo = 0
        for u, tu in zip(units_o, traj_units, strict=True):
            n = tu.config["seeds"]
            sl = slice(lo, lo + n)
            conds, seeds = logs.conditions[sl], logs.seeds[sl]
            metrics = pa.table({**_per_run_columns(name, conds, seeds),
                                **{k: v[sl] for k, v in errs.items()}})
            steps = _replay_steps_table(name, conds, seeds, est[sl], logs.target[sl])
            store.write("replay_steps", u.key, steps, u.config, u.inputs, wall_s=wall, extra={"label": u.label})
            store.write(u.kind, u.key, metrics, u.config, u.inputs, wall_s=wall, extra={"label": u.label})
            out.append(UnitStatus(u, "computed", metrics.num_rows))
            lo += n
    return out


def _replay_steps_table(observer, conds, seeds, est, target) -> pa.Table:
    n, T = est.shape[:2]
    pos = np.linalg.norm(est[..., :2] - target[..., :2], axis=-1)
    head = wrap(est[..., 2] - target[..., 2])
    return pa.table({
        "observer": [observer] * (n * T),
        "condition": np.repeat([c.name for c in conds], T),
        "seed": np.repeat(seeds, T), "step": np.tile(np.arange(T), n),
        "x_est_m": est[..., 0].ravel(), "y_est_m": est[..., 1].ravel(),
        "theta_est_rad": est[..., 2].ravel(),
        "pos_err_m": pos.ravel(), "head_err_rad": head.ravel(),
    })


# ---------------------------------------------------------------------------- closed loop
def closedloop_unit(spec: ObserverSpec, cond: Condition, n_seeds: int,
                    ep: EpisodeSettings) -> Unit:
    cond.check_episode(ep.n_steps)
    cfg = {"protocol": "closedloop", "observer": spec.identity(), "condition": cond.to_json(),
           "seeds": n_seeds, "episode": asdict(ep), "landmark_map": MAP_VERSION}
    return Unit("closedloop", cfg, label=f"{spec.name} @ {cond.name}")


def ensure_closedloop(store: Store, specs: Sequence[ObserverSpec], conds: Sequence[Condition],
                      n_seeds: int, ep: EpisodeSettings, force: bool = False,
                      traces: bool = False, rep: Reporter = SILENT) -> list[UnitStatus]:
    """Closed-loop runs of every observer on every condition (common random numbers)."""
    specs_by = {s.name: s for s in specs}
    units = dedupe([closedloop_unit(s, c, n_seeds, ep) for s in specs for c in conds])
    cached, todo = plan(store, units, force, also=("closedloop_steps",) if traces else ())
    out = [UnitStatus(u, "cached") for u in cached]
    # Observers missing the same conditions run together on one tiled world.
    by_conds: dict[tuple[str, ...], list[Unit]] = {}
    obs_conds: dict[str, list[Unit]] = {}
    for u in todo:
        obs_conds.setdefault(u.config["observer"]["name"], []).append(u)
    for us in obs_conds.values():
        by_conds.setdefault(tuple(u.config["condition"]["name"] for u in us), []).extend(us)
    for cond_names, us in by_conds.items():
        names = list(dict.fromkeys(u.config["observer"]["name"] for u in us))
        observers = [specs_by[n].make() for n in names]
        cond_units = [u for u in us if u.config["observer"]["name"] == names[0]]
        t0 = time.perf_counter()
        world = world_for(cond_units, "closedloop", randomize_path=False)
        with rep.progress(f"closed loop {', '.join(names)} x {len(cond_names)} condition(s)",
                          ep.n_steps) as tick:
            log, path = run_episodes(world, ep.controller, ep.timing, observers,
                                     progress=lambda k: tick())
        metrics, ct = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage)
        wall = (time.perf_counter() - t0) / len(us)
        B0 = world.batch
        for j, name in enumerate(names):
            lo = j * B0
            for cu in cond_units:
                u = closedloop_unit(specs_by[name], unit_condition(cu), n_seeds, ep)
                sl = slice(lo, lo + n_seeds)
                cond = unit_condition(cu)
                table = pa.table({**_per_run_columns(name, [cond] * n_seeds, np.arange(n_seeds)),
                                  **{k: v[sl] for k, v in metrics.items()}})
                if traces:
                    steps = _closedloop_steps_table(name, cond, log, ct, sl)
                    store.write("closedloop_steps", u.key, steps, u.config, wall_s=wall, extra={"label": u.label})
                store.write(u.kind, u.key, table, u.config, wall_s=wall, extra={"label": u.label})
                out.append(UnitStatus(u, "computed", table.num_rows))
                lo += n_seeds
    return out


def _closedloop_steps_table(observer: str, cond: Condition, log: Log, ct: np.ndarray,
                            sl: slice) -> pa.Table:
    tg, est = log.target[sl], log.est[sl]
    n, T = tg.shape[:2]
    return pa.table({
        "observer": [observer] * (n * T), "condition": [cond.name] * (n * T),
        "seed": np.repeat(np.arange(n), T), "step": np.tile(np.arange(T), n),
        "x_true_m": tg[..., 0].ravel(), "y_true_m": tg[..., 1].ravel(),
        "theta_true_rad": tg[..., 2].ravel(),
        "x_est_m": est[..., 0].ravel(), "y_est_m": est[..., 1].ravel(),
        "theta_est_rad": est[..., 2].ravel(),
        "ct_m": ct[sl].ravel(), "v_cmd": log.u_cmd[sl][..., 0].ravel(),
        "omega_cmd": log.u_cmd[sl][..., 1].ravel(), "outage": log.outage[sl].ravel(),
    })

