"""Rollout artifacts: one unit per (observer, trajectories, mode, warm-up, stride, H, k).

Each unit's table (kind ``rollout``) is tidy, one row per (seed, h), h = 1..H:

    observer, condition, seed, mode, horizon (= H), k (DOUBLE, +inf for inf),
    k_label ('1', 'inf'), h, n_forks, pos_rmse_m, pos_mse_m2, head_rmse_rad, head_mse_rad2

where the RMSE/MSE are over the run's forks at rollout step h. The horizon column
is not called ``H`` because DuckDB identifiers are case-insensitive (``H`` and
``h`` would clash); the step-H rows are ``WHERE h = horizon``. Scores (what
``rank`` reads, see ``parse_rollout_metric``), per (observer, condition):

* ``pos`` / ``head``: RMSE over forks and seeds at h = H, i.e.
  ``sqrt(avg over seeds of pos_mse_m2 at h = H)`` (every seed has the same forks);
* ``posmean`` / ``headmean``: the mean over h = 1..H of that pooled RMSE at h.
  Per seed, the mean over h of the ``pos_rmse_m`` rows is the same idea.

``ensure_rollout`` computes all missing units of a command together: per
observer one replay of all its conditions' logs concatenated, all forks, all
(H, k) of the grid in one lockstep pass, then one artifact per unit.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.observers.registry import ObserverSpec
from wmbench.protocols.rollout import (
    MODES,
    PolicyPlant,
    RolloutErrors,
    check_grid,
    measured_rollouts,
    policy_rollouts,
)
from wmbench.runs.base import SILENT, Reporter, Unit, UnitStatus, dedupe, plan
from wmbench.runs.logs import LogArrays, load_logs, unit_episode, world_for
from wmbench.sim.sensing import odometry
from wmbench.store.store import Store

ROLLOUT_VERSION = 2  # 2: horizon column renamed from H
POLICY_CONTROLLER = "pure_pursuit_time"
QUANTITIES = ("pos", "head", "posmean", "headmean")
# The study's offline rollout metrics (SPEC section 6).
STUDY_GRID: list[tuple[int, int | None]] = (
    [(H, k) for H in (5, 20, 80) for k in (1, 5, 20, None)]
    + [(20, k) for k in (2, 10)]
)
STUDY_POLICY_H = (20,)

GridT = Sequence[tuple[int, int | None]]


# ---------------------------------------------------------------------------- names
def k_label(k: int | None) -> str:
    return "inf" if k is None else str(int(k))


def rollout_metric_name(quantity: str, H: int, k: int | None = None,
                        mode: str = "measured") -> str:
    """'rollout_pos_H20_kinf', 'rollout_posmean_H20_k5', 'policy_head_H20', ..."""
    if quantity not in QUANTITIES:
        raise WmbenchError(f"unknown rollout quantity {quantity!r}; known: {', '.join(QUANTITIES)}")
    if mode == "policy":
        if k is not None:
            raise WmbenchError("policy rollouts deliver no measurements: k must be inf")
        return f"policy_{quantity}_H{int(H)}"
    if mode != "measured":
        raise WmbenchError(f"unknown rollout mode {mode!r}; known: {', '.join(MODES)}")
    return f"rollout_{quantity}_H{int(H)}_k{k_label(k)}"


_NAME = re.compile(r"^(?:rollout_(?P<q>pos|head|posmean|headmean)_H(?P<H>\d+)_k(?P<k>\d+|inf)"
                   r"|policy_(?P<pq>pos|head|posmean|headmean)_H(?P<pH>\d+))$")


def parse_rollout_metric(name: str) -> tuple[str, int, int | None, str]:
    """'rollout_pos_H20_k5' -> ('pos', 20, 5, 'measured'); 'policy_pos_H20' -> ('pos', 20,
    None, 'policy'). k None means inf. Raises WmbenchError for anything else."""
    m = _NAME.match(name.strip())
    if m is None:
        raise WmbenchError(
            f"not a rollout metric: {name!r} (expected rollout_<q>_H<H>_k<k|inf> or "
            f"policy_<q>_H<H>, q in {'|'.join(QUANTITIES)}, e.g. rollout_pos_H20_kinf)")
    if m["q"]:
        H, k = int(m["H"]), (None if m["k"] == "inf" else int(m["k"]))
        quantity, mode = m["q"], "measured"
    else:
        H, k, quantity, mode = int(m["pH"]), None, m["pq"], "policy"
    if H < 1:
        raise WmbenchError(f"rollout metric {name!r}: H must be >= 1")
    if k is not None and k < 1:
        raise WmbenchError(f"rollout metric {name!r}: k must be >= 1 or inf")
    return quantity, H, k, mode


def is_rollout_metric(name: str) -> bool:
    return _NAME.match(name.strip()) is not None


def rollout_metric_names(grid: GridT = STUDY_GRID, policy_H: Sequence[int] = STUDY_POLICY_H,
                         quantities: Sequence[str] = QUANTITIES) -> list[str]:
    """The metric names of a grid (default: the study's H x k grid, k sweep and policy H=20)."""
    names = [rollout_metric_name(q, H, k) for H, k in grid for q in quantities]
    names += [rollout_metric_name(q, H, None, "policy") for H in policy_H for q in quantities]
    return list(dict.fromkeys(names))


# ---------------------------------------------------------------------------- units
def _check_mode_k(mode: str, k: int | None) -> None:
    if mode not in MODES:
        raise WmbenchError(f"unknown rollout mode {mode!r}; known: {', '.join(MODES)}")
    if mode == "policy" and k is not None:
        raise WmbenchError("--mode policy delivers no measurements during the rollout: "
                           "use --k inf (the default)")


def rollout_unit(spec: ObserverSpec, traj: Unit, *, H: int, k: int | None, mode: str,
                 warmup: int = 10, stride: int = 10) -> Unit:
    """The unit of one observer's H-step rollouts (update interval k; None = inf) on a log."""
    _check_mode_k(mode, k)
    n_steps = unit_episode(traj).n_steps
    try:
        check_grid(n_steps, [(int(H), k)], int(warmup), int(stride))
    except ValueError as e:
        raise WmbenchError(str(e)) from None
    cfg: dict[str, Any] = {"protocol": "rollout", "version": ROLLOUT_VERSION,
                           "observer": spec.identity(), "mode": mode, "H": int(H),
                           "k": k_label(k), "warmup": int(warmup), "stride": int(stride)}
    if mode == "policy":
        cfg["controller"] = POLICY_CONTROLLER
    label = f"{spec.name} @ {traj.config['condition']['name']} H={H} k={k_label(k)}"
    return Unit("rollout", cfg, inputs={"trajectories": traj.key},
                label=label + (" policy" if mode == "policy" else ""))


def _normalize_grid(grid: GridT, mode: str) -> list[tuple[int, int | None]]:
    out = list(dict.fromkeys((int(H), None if k is None else int(k)) for H, k in grid))
    if not out:
        raise WmbenchError("no (H, k) given")
    for _, k in out:
        _check_mode_k(mode, k)
    return out


# ---------------------------------------------------------------------------- compute
def _policy_plant(logs: LogArrays, traj_units: Sequence[Unit]) -> PolicyPlant:
    """Regenerate each run's odometry noise and check that it reproduces the log."""
    world = world_for(traj_units, "replay", randomize_path=True)
    B, T = logs.u_odo.shape[:2]
    if not np.allclose(world.amplitude, logs.amplitude, rtol=0, atol=1e-9):
        raise WmbenchError("the regenerated noise does not match the trajectory logs "
                           "(path amplitude differs); resimulate them with --force")
    params = {p: np.repeat(world.params[p], T) for p in ("slip", "sig_v", "gyro_bias", "sig_w")}
    odo = odometry(logs.u_cmd.reshape(-1, 2), params, world.odo_noise.reshape(-1, 2))
    if not np.allclose(odo, logs.u_odo.reshape(-1, 2), rtol=0, atol=1e-9):
        raise WmbenchError("the regenerated odometry noise does not reproduce the trajectory "
                           "logs; resimulate them with --force")
    return PolicyPlant.build(logs.states, logs.amplitude, logs.speed, world.params,
                             world.odo_noise, unit_episode(traj_units[0]).timing)


def _unit_table(observer: str, condition: str, seeds: np.ndarray, mode: str,
                err: RolloutErrors, sl: slice) -> pa.Table:
    H = err.H
    n = seeds.size
    pos_mse = err.pos_mse()[sl].ravel()  # (n * H,) seed-major
    head_mse = err.head_mse()[sl].ravel()
    k = math.inf if err.k is None else float(err.k)
    kl = k_label(err.k)
    rows = n * H
    return pa.table({
        "observer": pa.array([observer] * rows, pa.string()),
        "condition": pa.array([condition] * rows, pa.string()),
        "seed": np.repeat(seeds.astype(np.int64), H),
        "mode": pa.array([mode] * rows, pa.string()),
        "horizon": np.full(rows, H, dtype=np.int64),
        "k": np.full(rows, k),
        "k_label": pa.array([kl] * rows, pa.string()),
        "h": np.tile(np.arange(1, H + 1, dtype=np.int64), n),
        "n_forks": np.full(rows, err.n_forks, dtype=np.int64),
        "pos_rmse_m": np.sqrt(pos_mse), "pos_mse_m2": pos_mse,
        "head_rmse_rad": np.sqrt(head_mse), "head_mse_rad2": head_mse,
    })


def _group_by_episode(trajs: Sequence[Unit]) -> list[list[Unit]]:
    groups: dict[str, list[Unit]] = {}
    for t in trajs:
        groups.setdefault(repr(sorted(t.config["episode"].items())), []).append(t)
    return list(groups.values())


def ensure_rollout(store: Store, specs: Sequence[ObserverSpec], trajs: Sequence[Unit],
                   grid: GridT, mode: str = "measured", warmup: int = 10, stride: int = 10,
                   force: bool = False, rep: Reporter = SILENT) -> list[UnitStatus]:
    """Rollouts of every observer on every trajectory unit for every (H, k) of ``grid``.

    Missing units are computed together (per observer and episode setting: one
    replay of all the logs, all forks, the whole grid in one pass); one artifact
    is written per unit. Statuses are returned in (observer, trajectories, grid) order.
    """
    grid = _normalize_grid(grid, mode)
    trajs = dedupe(trajs)
    units = {}
    for s in specs:
        for t in trajs:
            for H, k in grid:
                u = rollout_unit(s, t, H=H, k=k, mode=mode, warmup=warmup, stride=stride)
                units.setdefault(u.key, (u, s, t, (H, k)))
    cached, todo = plan(store, [u for u, *_ in units.values()], force)
    status: dict[str, UnitStatus] = {u.key: UnitStatus(u, "cached") for u in cached}
    by_obs: dict[str, list[str]] = {}
    for u in todo:
        by_obs.setdefault(units[u.key][1].name, []).append(u.key)
    for keys in by_obs.values():
        spec = units[keys[0]][1]
        need = {units[key][2].key: units[key][2] for key in keys}
        for group in _group_by_episode(list(need.values())):
            gkeys = {t.key for t in group}
            mine = [key for key in keys if units[key][2].key in gkeys]
            sub_grid = list(dict.fromkeys(units[key][3] for key in mine))
            _compute(store, spec, group, sub_grid, mode, warmup, stride,
                     [units[key] for key in mine], status, rep)
    return [status[key] for key in units]


def _compute(store: Store, spec: ObserverSpec, trajs: list[Unit], grid: list, mode: str,
             warmup: int, stride: int, todo: list, status: dict, rep: Reporter) -> None:
    t0 = time.perf_counter()
    logs = load_logs(store, trajs)
    obs = spec.make()
    T = logs.u_odo.shape[1]
    # replay steps + per distinct k the longest horizon paired with it (policy: one pass)
    longest = {k: max(H for H, kk in grid if kk == k) for _, k in grid}
    n_ticks = T + sum(longest.values())
    what = f"{mode} rollouts {spec.name} ({len(trajs)} condition(s), {len(grid)} (H, k))"
    args = (obs, logs.pose0, logs.context(), logs.u_odo, logs.z, logs.mask)
    with rep.progress(what, n_ticks) as tick:
        if mode == "policy":
            res = policy_rollouts(*args, _policy_plant(logs, trajs), [H for H, _ in grid],
                                  warmup, stride, progress=lambda: tick())
        else:
            res = measured_rollouts(*args, logs.target, grid, warmup, stride,
                                    progress=lambda: tick())
    wall = (time.perf_counter() - t0) / len(todo)
    rows: dict[str, slice] = {}
    lo = 0
    for t in trajs:
        rows[t.key] = slice(lo, lo + t.config["seeds"])
        lo += t.config["seeds"]
    for u, _, t, g in todo:
        sl = rows[t.key]
        table = _unit_table(spec.name, t.config["condition"]["name"], logs.seeds[sl], mode,
                            res.errors[g], sl)
        store.write(u.kind, u.key, table, u.config, u.inputs, wall_s=wall,
                    extra={"label": u.label})
        status[u.key] = UnitStatus(u, "computed", table.num_rows)


# ---------------------------------------------------------------------------- scores
def read_rollouts(store: Store, units: Sequence[Unit],
                  columns: list[str] | None = None) -> pa.Table:
    """The rollout tables of ``units`` concatenated (with their ``artifact`` key column)."""
    import pyarrow.dataset as ds

    if not units:
        return pa.table({})
    for u in units:
        if not store.exists(u.kind, u.key):
            raise WmbenchError(f"artifact {u.kind}/{u.key} ({u.label}) not found; run "
                               "`wmbench rollout` first")
    files = [str(store.ref(u.kind, u.key).path) for u in units]
    try:
        return ds.dataset(files, format="parquet").to_table(columns=columns)
    except (pa.ArrowException, OSError) as e:
        raise WmbenchError(f"rollout artifacts unreadable ({str(e).splitlines()[0][:160]}); "
                           "rerun with --force") from None


def rollout_scores(store: Store, units: Sequence[Unit]) -> list[dict[str, Any]]:
    """Per unit: observer, condition, mode, H, k, seeds, n_forks, the four scores
    (pos_m, posmean_m, head_rad, headmean_rad; see the module docstring), the same
    under their metric names, and the pooled growth curves over h = 1..H
    (pos_curve_m, head_curve_rad: RMSE over forks and seeds at each h)."""
    if not units:
        return []
    t = read_rollouts(store, units, ["artifact", "condition", "h", "n_forks", "pos_mse_m2",
                                     "head_mse_rad2"])
    key = t.column("artifact").to_numpy(zero_copy_only=False)
    cond = t.column("condition").to_numpy(zero_copy_only=False)
    h = t.column("h").to_numpy()
    pos_mse, head_mse = t.column("pos_mse_m2").to_numpy(), t.column("head_mse_rad2").to_numpy()
    n_forks = t.column("n_forks").to_numpy()
    order = np.lexsort((h, key))  # by unit, then h (stable: seeds keep their order)
    sk = key[order]
    bounds = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1], True])
    rows = {sk[a]: order[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)}
    out = []
    for u in units:
        idx = rows[u.key]
        H = int(u.config["H"])
        n_seeds = idx.size // H
        pos_c = np.sqrt(pos_mse[idx].reshape(H, n_seeds).mean(1))
        head_c = np.sqrt(head_mse[idx].reshape(H, n_seeds).mean(1))
        k = None if u.config["k"] == "inf" else int(u.config["k"])
        mode = u.config["mode"]
        scores = {"pos": float(pos_c[-1]), "posmean": float(pos_c.mean()),
                  "head": float(head_c[-1]), "headmean": float(head_c.mean())}
        out.append({
            "observer": u.config["observer"]["name"], "condition": str(cond[idx[0]]),
            "mode": mode, "H": H, "k": u.config["k"], "seeds": n_seeds,
            "n_forks": int(n_forks[idx[0]]),
            "pos_m": scores["pos"], "posmean_m": scores["posmean"],
            "head_rad": scores["head"], "headmean_rad": scores["headmean"],
            "metrics": {rollout_metric_name(q, H, k, mode): v for q, v in scores.items()},
            "pos_curve_m": pos_c.tolist(), "head_curve_rad": head_c.tolist(),
        })
    return out


def unit_score(store: Store, unit: Unit, quantity: str = "pos") -> float:
    """One unit's score (quantity in QUANTITIES), pooled over its seeds."""
    if quantity not in QUANTITIES:
        raise WmbenchError(f"unknown rollout quantity {quantity!r}; known: {', '.join(QUANTITIES)}")
    row = rollout_scores(store, [unit])[0]
    return row[{"pos": "pos_m", "posmean": "posmean_m", "head": "head_rad",
                "headmean": "headmean_rad"}[quantity]]


# ---------------------------------------------------------------------------- parsing
def parse_horizons(text: str, n_steps: int, warmup: int = 10) -> list[int]:
    """'5,20,80' -> [5, 20, 80]; each H >= 1 and short enough to leave one fork."""
    from wmbench.config import parse_int_list

    if warmup < 0:
        raise WmbenchError(f"--warmup must be >= 0, got {warmup}")
    longest = n_steps - 1 - warmup
    if longest < 1:
        raise WmbenchError(f"--warmup {warmup} leaves no room for a rollout in a "
                           f"{n_steps}-step episode")
    out = []
    for H in parse_int_list(text, "--H", lo=1):
        if H > longest:
            raise WmbenchError(f"--H {H} is beyond the episode: with {n_steps} steps and "
                               f"warm-up {warmup} the longest horizon is {longest}")
        out.append(H)
    return list(dict.fromkeys(out))


def parse_intervals(text: str) -> list[int | None]:
    """'1,5,20,inf' -> [1, 5, 20, None]: whole numbers >= 1, or inf (no measurements)."""
    from wmbench.config import parse_int_list

    out: list[int | None] = []
    for tok in str(text).split(","):
        tok = tok.strip()
        if tok.lower() in ("inf", "infinity", "none"):
            out.append(None)
            continue
        try:
            int(tok)
        except ValueError:
            raise WmbenchError(f"--k: expected whole numbers >= 1 or inf, got {tok!r}") from None
        out.extend(parse_int_list(tok, "--k", lo=1))
    return list(dict.fromkeys(out))
