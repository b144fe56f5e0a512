"""Expert trajectory logs: the ``trajectories`` artifact, written and read back."""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.errors import WmbenchError
from wmbench.observers.protocol import ObserverContext
from wmbench.protocols.episode import Log, run_episodes
from wmbench.runs.base import SILENT, EpisodeSettings, Reporter, Unit, UnitStatus, dedupe, plan
from wmbench.sim.landmarks import MAP_VERSION
from wmbench.sim.noise import World, draw_world
from wmbench.store.store import Store


def trajectory_unit(cond: Condition, n_seeds: int, ep: EpisodeSettings) -> Unit:
    cond.check_episode(ep.n_steps)
    cfg = {"protocol": "replay-log", "condition": cond.to_json(), "seeds": n_seeds,
           "episode": asdict(ep), "landmark_map": MAP_VERSION}
    return Unit("trajectories", cfg, label=f"{cond.name} x {n_seeds} seeds")


def unit_condition(u: Unit) -> Condition:
    return Condition(**u.config["condition"])


def unit_episode(u: Unit) -> EpisodeSettings:
    return EpisodeSettings(**u.config["episode"])


def world_for(units: Sequence[Unit], protocol: str, randomize_path: bool) -> World:
    conds, seeds = [], []
    for u in units:
        c = unit_condition(u)
        conds += [c] * u.config["seeds"]
        seeds += list(range(u.config["seeds"]))
    return draw_world(conds, seeds, protocol, unit_episode(units[0]).n_steps, randomize_path)


def _group_by_episode(units: Sequence[Unit]) -> dict[str, list[Unit]]:
    groups: dict[str, list[Unit]] = {}
    for u in units:
        groups.setdefault(repr(sorted(u.config["episode"].items())), []).append(u)
    return groups


def _trajectory_table(cond: str, n: int, log: Log, world: World, lo: int) -> pa.Table:
    sl = slice(lo, lo + n)
    T = log.u_cmd.shape[1]
    K = log.z.shape[2]
    cols: dict[str, Any] = {
        "condition": np.repeat(np.array([cond] * n, dtype=object), T),
        "seed": np.repeat(np.arange(n), T),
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
    cols["amplitude_m"] = np.repeat(world.amplitude[sl], T)
    cols["speed_mps"] = np.repeat(world.v_cmd[sl], T)
    return pa.table(cols)


def ensure_trajectories(store: Store, units: Sequence[Unit], force: bool = False,
                        rep: Reporter = SILENT) -> list[UnitStatus]:
    """Materialize expert trajectory logs (computed together, one artifact per unit)."""
    units = dedupe(units)
    cached, todo = plan(store, units, force)
    out = [UnitStatus(u, "cached") for u in cached]
    for group in _group_by_episode(todo).values():
        t0 = time.perf_counter()
        ep = unit_episode(group[0])
        world = world_for(group, "replay", randomize_path=True)
        with rep.progress(f"simulate {len(group)} condition(s)", ep.n_steps) as tick:
            log, _ = run_episodes(world, ep.controller, ep.timing, None, progress=lambda k: tick())
        wall = (time.perf_counter() - t0) / len(group)
        lo = 0
        for u in group:
            n = u.config["seeds"]
            table = _trajectory_table(u.config["condition"]["name"], n, log, world, lo)
            store.write(u.kind, u.key, table, u.config, u.inputs, wall_s=wall, extra={"label": u.label})
            out.append(UnitStatus(u, "computed", table.num_rows))
            lo += n
    return out


@dataclass(frozen=True)
class LogArrays:
    """A trajectories artifact back as arrays. B runs (condition-major), T steps."""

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
    amplitude: np.ndarray  # (B,)
    speed: np.ndarray  # (B,)

    def context(self) -> ObserverContext:
        return ObserverContext(**{k: np.array([getattr(c, k) for c in self.conditions])
                                  for k in ("sig_v", "sig_w", "sig_r", "sig_b")})


def load_logs(store: Store, units: Sequence[Unit]) -> LogArrays:
    """Read trajectory units (in order) into one LogArrays batch."""
    parts = []
    for u in units:
        t = store.read("trajectories", u.key)
        n, T = u.config["seeds"], unit_episode(u).n_steps
        if t.num_rows != n * T:
            raise WmbenchError(f"artifact trajectories/{u.key} is corrupted (rows "
                               f"{t.num_rows} != {n * T}); rerun with --force")
        parts.append((u, t, n, T))
    K = sum(1 for c in parts[0][1].column_names if c.startswith("m") and c[1:].isdigit())

    def col(t, name, *, n, T):
        return t.column(name).to_numpy().reshape(n, T)

    conds, seeds, arrays = [], [], {k: [] for k in
                                    ("states", "target", "u_cmd", "u_odo", "z", "mask",
                                     "outage", "amplitude", "speed")}
    for u, t, n, T in parts:
        conds += [unit_condition(u)] * n
        seeds.append(np.arange(n))
        c = functools.partial(col, t, n=n, T=T)
        arrays["states"].append(np.stack([c("x_m"), c("y_m"), c("theta_rad")], -1))
        arrays["target"].append(np.stack([c("x_true_m"), c("y_true_m"), c("theta_true_rad")], -1))
        arrays["u_cmd"].append(np.stack([c("v_cmd"), c("omega_cmd")], -1))
        arrays["u_odo"].append(np.stack([c("v_odo"), c("omega_odo")], -1))
        arrays["z"].append(np.stack([np.stack([c(f"r{i}_m"), c(f"b{i}_rad")], -1)
                                     for i in range(K)], 2))
        arrays["mask"].append(np.stack([c(f"m{i}") for i in range(K)], -1).astype(bool))
        arrays["outage"].append(c("outage").astype(bool))
        arrays["amplitude"].append(c("amplitude_m")[:, 0])
        arrays["speed"].append(c("speed_mps")[:, 0])
    cat = {k: np.concatenate(v) for k, v in arrays.items()}
    return LogArrays(conditions=conds, seeds=np.concatenate(seeds),
                     pose0=cat["states"][:, 0].copy(), **cat)


