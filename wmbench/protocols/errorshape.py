"""The error-shape experiment (docs/study.md: Offline protocols and closed loop): equal position RMSE, unequal tracking.

A shadow plant with nominal dynamics (no noise) is driven by pure pursuit that
sees the true pose plus a prescribed estimation error. Five error sequences
share the same position RMSE; one is a pure heading bias with zero position
error; a zero-error run is the reference. Position errors are applied along
the robot's lateral (body-y) axis, the direction pure pursuit steers on.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wmbench.errors import WmbenchError
from wmbench.protocols.metrics import path_cross_track
from wmbench.sim.geometry import wrap

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

SHAPES = ("none", "hf_oscillation", "slow_oscillation", "constant_offset", "growing_drift",
          "post_outage_displacement", "heading_bias")


def error_sequences(n_steps: int, pos_rmse: float, heading_bias: float, outage_len: int,
                    outage_period: int, persist: int, hf_period: int,
                    slow_period: int) -> tuple[np.ndarray, np.ndarray]:
    """Lateral position error (S, T) m and heading error (S, T) rad for each of SHAPES.

    Every position-error shape is scaled so that its RMSE over the episode is exactly
    ``pos_rmse``. post_outage_displacement: a constant displacement that appears when
    each outage window (phase 0) ends and persists for ``persist`` steps.
    """
    k = np.arange(n_steps)
    raw = {
        "none": np.zeros(n_steps),
        "hf_oscillation": np.sin(2 * np.pi * k / hf_period + np.pi / 4),
        "slow_oscillation": np.sin(2 * np.pi * k / slow_period),
        "constant_offset": np.ones(n_steps),
        "growing_drift": k / (n_steps - 1),
        "post_outage_displacement": ((k % outage_period) >= outage_len)
        & ((k % outage_period) < outage_len + persist),
        "heading_bias": np.zeros(n_steps),
    }
    lat = np.zeros((len(SHAPES), n_steps))
    head = np.zeros((len(SHAPES), n_steps))
    for i, name in enumerate(SHAPES):
        e = raw[name].astype(float)
        rms = np.sqrt((e**2).mean())
        lat[i] = e * (pos_rmse / rms) if rms > 0 else 0.0
    head[SHAPES.index("heading_bias")] = heading_bias
    return lat, head


def run_error_shapes(scenario: Scenario, n_steps: int = 220, pos_rmse: float = 0.30,
                     heading_bias: float = 0.1, outage_len: int = 14, outage_period: int = 45,
                     persist: int = 20, hf_period: int = 4, slow_period: int = 110
                     ) -> dict[str, np.ndarray]:
    """Shadow-plant rollouts, one per shape (batched), on the scenario's path with its
    pure pursuit (the plant's: the car's on a bicycle). Returns per-shape metrics and
    traces. A plant without a path-tracking planar pose (the quadrotor) has none."""
    plant = scenario.plant
    if not plant.path_tracking or "pure_pursuit" not in plant.controllers:
        raise WmbenchError(f"the error-shape experiment needs a path-tracking robot driven by "
                           f"pure pursuit; the {plant.kind} plant of scenario "
                           f"{scenario.name!r} is not one")
    lat, head = error_sequences(n_steps, pos_rmse, heading_bias, outage_len, outage_period,
                                persist, hf_period, slow_period)
    S = len(SHAPES)
    path = scenario.make_path(n_steps, batch=S)
    ctrl = scenario.make_controller("pure_pursuit", path, np.full(S, scenario.speed), n_steps)
    cstate = ctrl.init(S)
    s = plant.start_state(path)
    u_prev = plant.initial_command(S)
    states = np.empty((S, n_steps, 3))
    seen = np.empty((S, n_steps, 3))
    for k in range(n_steps):
        th = s[:, 2]
        pose = np.stack([s[:, 0] - np.sin(th) * lat[:, k], s[:, 1] + np.cos(th) * lat[:, k],
                         wrap(th + head[:, k])], axis=-1)
        cstate, u = ctrl.act(cstate, pose, k)
        u = plant.clip(u, u_prev)
        states[:, k], seen[:, k] = s, pose
        s, u_prev = plant.step(s, u, scenario.dt), u
    ct = path_cross_track(path, states[..., :2], scenario.cross_track)
    pos_err = np.linalg.norm(seen[..., :2] - states[..., :2], axis=-1)
    return {
        "shape": np.array(SHAPES), "ct_rmse_m": np.sqrt((ct**2).mean(1)), "ct_max_m": ct.max(1),
        "pos_rmse_m": np.sqrt((pos_err**2).mean(1)),
        "head_rmse_rad": np.sqrt((wrap(seen[..., 2] - states[..., 2]) ** 2).mean(1)),
        "states": states, "seen": seen, "ct": ct, "lat_err": lat,
    }
