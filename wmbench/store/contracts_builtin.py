"""The contract of every built-in artifact kind (see ``wmbench.store.contract``).

One entry per kind: its columns and types, and what its unit's config says the table
covers. Each entry is self-contained (a function of the manifest, and of an upstream
manifest where the unit's coverage lives there), so that it can move into its kind's
module (``wmbench/runs/kinds/``) as it is; the store imports nothing from the runs layer.

The store asks an entry only for an artifact whose config hashes to its key (with
``KEY_KIND``), i.e. the very config its unit wrote: a config that is still not what its
kind writes is damage (ContractError).
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa

from wmbench.store.contract import Contract, ContractError, Lookup, register_contract

S, I64, I32, F64, B = pa.string(), pa.int64(), pa.int32(), pa.float64(), pa.bool_()


def _cols(spec: str, ty: pa.DataType) -> dict[str, pa.DataType]:
    return {n: ty for n in spec.split()}


# every per-run row carries its settings (docs/architecture.md) and its key
SETTINGS = {**_cols("scenario controller timing config_key artifact", S),
            **_cols("steps n_seeds", I64)}
RUN = {"observer": S, "condition": S, "seed": I64, "observer_id": S, **SETTINGS}


def _config(man: dict[str, Any], protocol: str) -> dict[str, Any] | None:
    cfg = man.get("config")
    if not isinstance(cfg, dict) or "protocol" not in cfg:
        return None  # not a unit's artifact
    if cfg["protocol"] != protocol:
        raise ContractError(f"config protocol {cfg['protocol']!r} is not {protocol!r}")
    return cfg


def _get(d: Any, *path: str) -> Any:
    for p in path:
        if not isinstance(d, dict) or p not in d:
            raise ContractError(f"config has no {'.'.join(path)}")
        d = d[p]
    return d


def _count(v: Any, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ContractError(f"config {what} is not a count")
    return v


def _seeds(cfg: dict[str, Any]) -> range | frozenset:
    """A unit's seeds: ``n`` for 0..n-1, or the list (``wmbench.runs.units.seeds_json``)."""
    s = _get(cfg, "seeds")
    if isinstance(s, list) and all(isinstance(x, int) and not isinstance(x, bool) for x in s):
        return frozenset(s)
    return range(_count(s, "seeds"))


def _name(cfg: dict[str, Any], part: str) -> str:
    v = _get(cfg, part, "name")
    if not isinstance(v, str):
        raise ContractError(f"config {part}.name is not a name")
    return v


def _run(cfg: dict[str, Any], per_step: int | None = None, **more: Any) -> dict[str, Any]:
    """Coverage of a unit that runs its observer (if any) on one condition's seeds."""
    seeds = _seeds(cfg)
    out = {"rows": len(seeds) * (per_step or 1),
           "unique": ("seed", "step") if per_step else ("seed",),
           "within": {"seed": seeds, **({"step": range(per_step)} if per_step else {})}}
    out.update(more)
    return out


def _steps(cfg: dict[str, Any]) -> int:
    return _count(_get(cfg, "episode", "n_steps"), "episode.n_steps")


def _upstream(man: dict[str, Any], lookup: Lookup) -> dict[str, Any] | None:
    """The config of a unit's trajectories (where a replay's seeds and condition are)."""
    key = (man.get("inputs") or {}).get("trajectories")
    up = lookup("trajectories", key) if isinstance(key, str) else None
    return _config(up, "replay-log") if up is not None else None


def _per_run(man, lookup, *, kind: str, protocol: str, columns, steps: bool = False,
             upstream: bool = False) -> Contract | None:
    """``columns``: a column -> type mapping, or a function of the plant kind giving one
    (the plant of the unit's episode; its trajectories' when ``upstream``)."""
    cfg = _config(man, protocol)
    if cfg is None:
        return None
    key = man["key"]
    const: dict[str, Any] = {"artifact": key}
    const["observer"] = _name(cfg, "observer")
    src = _upstream(man, lookup) if upstream else cfg
    if callable(columns):  # the plant's columns; without the upstream, the common ones
        columns = columns(_episode_plant(src)) if src is not None else \
            {c: t for c, t in RUN.items()}
    if src is None:  # the trajectories it was made from are gone: columns and uniqueness
        uniq = ("seed", "step") if steps else ("seed",)
        return Contract(kind, columns, unique=uniq, constant=const)
    const["condition"] = _name(src, "condition")
    cov = _run(src, _steps(src) if steps else None)
    return Contract(kind, columns, cov["rows"], cov["unique"], const, cov["within"])


# ---------------------------------------------------------------------------- the kinds
# The state, command and proprioception columns are the plant's (wmbench.sim.plants); a
# config names its plant in its scenario's JSON (``plant.kind``; none: the unicycle).
def _plant_of(scenario: Any) -> str:
    """The plant layout of a scenario's JSON (its ``layout``, else its kind; a unicycle's
    names none)."""
    if not isinstance(scenario, dict):
        raise ContractError("config has no scenario")
    plant = scenario.get("plant", {"kind": "unicycle"})
    kind = plant.get("layout", plant.get("kind")) if isinstance(plant, dict) else None
    if not isinstance(kind, str):
        raise ContractError("config scenario.plant has no kind")
    return kind


def _layout(kind: str):
    from wmbench.errors import WmbenchError
    from wmbench.sim.plants import layout

    try:
        return layout(kind)
    except WmbenchError:
        raise ContractError(f"config names an unknown plant {kind!r}") from None


def _episode_plant(cfg: dict[str, Any]) -> str:
    return _plant_of(_get(cfg, "episode", "scenario"))


def trajectories_columns(kind: str = "unicycle") -> dict[str, pa.DataType]:
    lay = _layout(kind)
    return {"condition": S, "seed": I64, "step": I64,
            **_cols(" ".join([*lay.state_columns(), *lay.state_columns("_true"),
                              *lay.control_columns(), *lay.proprio_columns()]), F64),
            "outage": B, **SETTINGS}


def closedloop_steps_columns(kind: str = "unicycle") -> dict[str, pa.DataType]:
    lay = _layout(kind)
    return {**RUN, "step": I64,
            **_cols(" ".join([*lay.state_columns("_true"), *lay.state_columns("_est"), "ct_m",
                              *lay.control_columns()]), F64), "outage": B}


def replay_steps_columns(kind: str = "unicycle") -> dict[str, pa.DataType]:
    return {**RUN, "step": I64,
            **_cols(" ".join([*_layout(kind).state_columns("_est"), "pos_err_m",
                              "head_err_rad lat_err_m along_err_m goal_err_m v_dev_m_s "
                              "omega_dev_rad_s ctpred_m"]), F64)}


def errorshape_steps_columns(kind: str = "unicycle") -> dict[str, pa.DataType]:
    lay = _layout(kind)
    pos = [*lay.state_columns("_true")[:2], *lay.state_columns("_seen")[:2]]
    return {"shape": S, "step": I64, **_cols(" ".join([*pos, "lat_err_m ct_m"]), F64),
            "artifact": S}


def dataset_columns(kind: str = "unicycle") -> dict[str, pa.DataType]:
    from wmbench.sim.plants import axes
    from wmbench.vocabulary import ANCHORS

    lay = _layout(kind)
    names = [*lay.state_columns("_true"), *lay.proprio_columns(),
             *[f"{a}_{c}" for a in ANCHORS for c in lay.state_columns()],
             *[f"ekf_{q.cov}" for q in lay.state], *lay.state_columns("0"),
             *axes(lay.id).names]
    return {"traj": I64, "step": I64, **_cols(" ".join(names), F64), "extra_outage": B,
            "artifact": S}


TRAJECTORIES = trajectories_columns()
CLOSEDLOOP = {**RUN, **_cols("ct_rmse_m ct_max_m effort_rad2_s2 recovery_s diverged_frac "
                             "pos_rmse_m head_rmse_rad", F64)}
CLOSEDLOOP_STEPS = closedloop_steps_columns()
REPLAY = {**RUN, **_cols("pos_rmse_m head_rmse_rad lat_rmse_m along_rmse_m goal_rmse_m "
                         "cmd_v_rmse_m_s cmd_omega_rmse_rad_s cmd_dev ctpred_rmse_m", F64)}
REPLAY_STEPS = replay_steps_columns()
ROLLOUT = {**RUN, "mode": S, "horizon": I64, "k": F64, "k_label": S, "h": I64,
           "n_forks": I64, "warmup": I64, "stride": I64,
           **_cols("pos_rmse_m pos_mse_m2 head_rmse_rad head_mse_rad2", F64)}
ERRORSHAPE = {"shape": S, **_cols("pos_rmse_m head_rmse_rad ct_rmse_m ct_max_m", F64),
              "artifact": S}
ERRORSHAPE_STEPS = errorshape_steps_columns()
DATASET = dataset_columns()
# values as trained: float32 or float64 (wmbench.learned.checkpoints.params_table)
CHECKPOINT = {"tensor": S, "shape": pa.list_(I64),
              "values": (pa.list_(F64), pa.list_(pa.float32())), "artifact": S}
TRAIN_HISTORY = {"model": S, "epoch": I64, "train_loss": F64, "val_loss": F64, "best": B,
                 "wall_s": F64, "artifact": S}
RANK = {"metric": S, "target": S, **_cols("n_observers n_conditions n_seeds top1_failures",
                                          I64),
        **_cols("rho pairwise_acc top1_acc regret_mean regret_median regret_max regret_cvar",
                F64), "artifact": S}
RANK_CONDITIONS = {"metric": S, "condition": S, "cond_idx": I32, "chosen": S, "oracle": S,
                   **_cols("x_chosen y_chosen y_best regret", F64), "artifact": S}
RANK_REPLICATES = {"metric": S, "rep": I32, **_cols("rho regret_mean", F64), "artifact": S}
RANK_RESAMPLES = {"resample": S, **_cols("rep pos cond_idx seed value", I32), "artifact": S}


def trajectories(man, lookup):
    cfg = _config(man, "replay-log")
    if cfg is None:
        return None
    cov = _run(cfg, _steps(cfg))
    return Contract("trajectories", trajectories_columns(_episode_plant(cfg)), cov["rows"], cov["unique"],
                    {"artifact": man["key"], "condition": _name(cfg, "condition")},
                    cov["within"])


def closedloop(man, lookup):
    return _per_run(man, lookup, kind="closedloop", protocol="closedloop", columns=CLOSEDLOOP)


def closedloop_steps(man, lookup):
    return _per_run(man, lookup, kind="closedloop", protocol="closedloop",
                    columns=closedloop_steps_columns, steps=True)


def replay(man, lookup):
    return _per_run(man, lookup, kind="replay", protocol="replay", columns=REPLAY,
                    upstream=True)


def replay_steps(man, lookup):
    return _per_run(man, lookup, kind="replay", protocol="replay",
                    columns=replay_steps_columns, steps=True, upstream=True)


def rollout(man, lookup):
    cfg = _config(man, "rollout")
    if cfg is None:
        return None
    H = _count(_get(cfg, "H"), "H")
    try:
        k = float(_get(cfg, "k"))
    except (TypeError, ValueError):
        raise ContractError("config k is not a number") from None
    const = {"artifact": man["key"], "observer": _name(cfg, "observer"),
             "mode": _get(cfg, "mode"), "horizon": H, "k": k}
    src = _upstream(man, lookup)
    if src is None:
        return Contract("rollout", ROLLOUT, unique=("seed", "h"), constant=const,
                        within={"h": range(1, H + 1)})
    seeds = _seeds(src)
    const["condition"] = _name(src, "condition")
    return Contract("rollout", ROLLOUT, len(seeds) * H, ("seed", "h"), const,
                    {"seed": seeds, "h": range(1, H + 1)})


def errorshape(man, lookup):
    if _config(man, "errorshape") is None:
        return None
    return Contract("errorshape", ERRORSHAPE, unique=("shape",),
                    constant={"artifact": man["key"]})


def errorshape_steps(man, lookup):
    cfg = _config(man, "errorshape")
    if cfg is None:
        return None
    return Contract("errorshape", errorshape_steps_columns(_plant_of(_get(cfg, "scenario"))),
                    unique=("shape", "step"),
                    constant={"artifact": man["key"]},
                    within={"step": range(_count(_get(cfg, "n_steps"), "n_steps"))})


def dataset(man, lookup):
    cfg = _config(man, "learned-data")
    if cfg is None:
        return None
    n = _count(_get(cfg, "trajectories"), "trajectories")
    T = _count(_get(cfg, "steps"), "steps")
    return Contract("dataset", dataset_columns(_plant_of(_get(cfg, "scenario"))), n * T, ("traj", "step"), {"artifact": man["key"]},
                    {"traj": range(n), "step": range(T)})


def checkpoint(man, lookup):
    if _config(man, "train") is None:
        return None
    return Contract("checkpoint", CHECKPOINT, unique=("tensor",),
                    constant={"artifact": man["key"]})


def train_history(man, lookup):
    if _config(man, "train") is None:
        return None
    return Contract("checkpoint", TRAIN_HISTORY, unique=("epoch",),
                    constant={"artifact": man["key"]})


POLICY = {"tensor": S, "shape": pa.list_(I64), "values": pa.list_(F64), "artifact": S}
POLICY_HISTORY = {"epoch": I64, "train_loss": F64, "artifact": S}


def policy(man, lookup):
    if _config(man, "policy-bc") is None:
        return None
    return Contract("policy", POLICY, unique=("tensor",), constant={"artifact": man["key"]})


def policy_history(man, lookup):
    cfg = _config(man, "policy-bc")
    if cfg is None:
        return None
    n = _count(_get(cfg, "epochs"), "epochs") + 1
    return Contract("policy", POLICY_HISTORY, n, unique=("epoch",),
                    constant={"artifact": man["key"]}, within={"epoch": range(n)})


def _rank(man, columns, per_condition: bool = False, unique=("metric",), rows: bool = True):
    cfg = _config(man, "rank")
    if cfg is None:
        return None
    metrics = _get(cfg, "metrics")
    conds = _get(cfg, "conditions")
    if not isinstance(metrics, list) or not isinstance(conds, list):
        raise ContractError("config metrics/conditions are not lists")
    n = len(metrics) * (len(conds) if per_condition else 1) if rows else None
    return Contract("rank", columns, n, unique, {"artifact": man["key"]})


def rank(man, lookup):
    return _rank(man, RANK)


def rank_conditions(man, lookup):
    return _rank(man, RANK_CONDITIONS, per_condition=True, unique=("metric", "condition"))


def rank_replicates(man, lookup):
    return _rank(man, RANK_REPLICATES, unique=("metric", "rep"), rows=False)


def rank_resamples(man, lookup):
    return _rank(man, RANK_RESAMPLES, unique=(), rows=False)


LOG = {"log": S, "step": I64, "t_s": F64, "v_odo": F64, "omega_odo": F64, "config_key": S,
       "artifact": S}
LOGREPLAY = {"observer": S, "log": S, "observer_id": S,
             **_cols("pos_rmse_m head_rmse_rad nis_per_dof nis_in_95", F64),
             **_cols("n_updates n_steps", I64), "config_key": S, "artifact": S}
LOGREPLAY_STEPS = {"observer": S, "log": S, "step": I64,
                   **_cols("t_s x_est_m y_est_m theta_est_rad nis", F64), "nis_dof": I64,
                   "artifact": S}


def log(man, lookup):
    cfg = _config(man, "log")
    if cfg is None:
        return None
    return Contract("log", LOG, unique=("step",), constant={"artifact": man["key"],
                                                            "log": _get(cfg, "name")})


def logreplay(man, lookup):
    cfg = _config(man, "logreplay")
    if cfg is None:
        return None
    return Contract("logreplay", LOGREPLAY, 1, constant={
        "artifact": man["key"], "observer": _name(cfg, "observer")})


def logreplay_steps(man, lookup):
    cfg = _config(man, "logreplay")
    if cfg is None:
        return None
    return Contract("logreplay", LOGREPLAY_STEPS, unique=("step",), constant={
        "artifact": man["key"], "observer": _name(cfg, "observer")})


CONTRACTS = {
    "trajectories": trajectories, "closedloop": closedloop,
    "closedloop_steps": closedloop_steps, "replay": replay, "replay_steps": replay_steps,
    "rollout": rollout, "errorshape": errorshape, "errorshape_steps": errorshape_steps,
    "dataset": dataset, "checkpoint": checkpoint, "train_history": train_history,
    "rank": rank, "rank_conditions": rank_conditions, "rank_replicates": rank_replicates,
    "rank_resamples": rank_resamples, "log": log, "logreplay": logreplay,
    "logreplay_steps": logreplay_steps, "policy": policy, "policy_history": policy_history,
}
# kind -> the kind its key hashes under (companion tables share their unit's key)
KEY_KIND = {"closedloop_steps": "closedloop", "replay_steps": "replay",
            "errorshape_steps": "errorshape", "train_history": "checkpoint",
            "rank_conditions": "rank", "rank_replicates": "rank", "rank_resamples": "rank",
            "logreplay_steps": "logreplay", "policy_history": "policy"}
for _kind, _fn in CONTRACTS.items():
    register_contract(_kind, _fn, KEY_KIND.get(_kind, _kind))
