"""Control-oriented replay scores: what an estimate error does to the controller (offline).

Everything here reads a replay (the estimates ``est`` and the states they are scored
against, ``target``, both (B, T, 3)) and the path and controller of the logged
episode; nothing is fed back to a plant. Batched over runs; the only loop over steps
is the controller's own (a progress index is sequential), one call per step for all
runs at once. Formulas: docs/statistics.md, "Control-oriented offline scores".

* ``path_frame_errors``: the estimate error e_k - s_k in the path frame at the true
  position, lateral (path-normal, left positive) and along-track components.
* ``counterfactual_commands``: the controller applied to the estimates and, separately,
  to the true states, each with its own internal state (the progress index of pure
  pursuit evolves from the poses it is shown), step index k for both; commands clipped
  to the actuator limits, as they would reach the plant.
* ``lateral_gains`` / ``predicted_cross_track``: the first-order lateral feedback of
  each controller family and the cross-track that a command deviation sequence
  causes through the linearized tracking loop (straight path, constant speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wmbench.sim.reference import Path

# Brute-force nearest-sample search: at most this many (point, sample) pairs at once.
_PAIRS = 1 << 22
_COS_MAX_ANGLE = float(np.cos(np.pi / 4))  # heading agreement of the nearest sample


def nearest_samples(path: Path, pose: np.ndarray) -> np.ndarray:
    """(B, T) index of the path sample nearest to each true position ``pose[..., :2]``
    among the samples whose tangent points within 45 degrees of the pose's heading
    (all samples where none does).

    The heading condition keeps a pose near a self-crossing of the path on its own
    branch (the figure eight's branches cross at right angles at its centre). Exact (every
    sample is measured), chunked over steps to hold at most ``_PAIRS`` pairs. The heading
    test is needed only where the nearest sample of all fails it: where it passes, it is
    also the first nearest among the samples that pass (the same index as masking first).
    """
    B, T = pose.shape[:2]
    N = path.n
    out = np.empty((B, T), dtype=np.int64)
    step = max(1, _PAIRS // max(1, B * N))
    px, py = path.xy[:, None, :, 0], path.xy[:, None, :, 1]  # (B, 1, N)
    for t0 in range(0, T, step):
        p = pose[:, t0:t0 + step]
        d2 = (p[..., 0, None] - px) ** 2 + (p[..., 1, None] - py) ** 2  # (B, t, N)
        j = np.argmin(d2, axis=-1)  # (B, t)
        hj = np.take_along_axis(path.heading, j, axis=1)
        bad = ~(np.cos(hj - p[..., 2]) > _COS_MAX_ANGLE)
        if bad.any():  # the nearest sample points the other way: mask, then the nearest
            b, t = np.nonzero(bad)
            ok = np.cos(path.heading[b] - p[b, t, 2, None]) > _COS_MAX_ANGLE  # (m, N)
            any_ok = ok.any(-1, keepdims=True)
            j[b, t] = np.argmin(np.where(ok | ~any_ok, d2[b, t], np.inf), axis=-1)
        out[:, t0:t0 + step] = j
    return out


def path_frame_errors(path: Path, est: np.ndarray, target: np.ndarray,
                      time_indexed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Lateral and along-track error (B, T) m of est against target in the path frame.

    With j the nearest sample of the true position (``nearest_samples``; ``time_indexed``:
    the step's own reference sample, for a plant whose task is a time-parameterized
    reference, the quadrotor), tangent t = (cos h_j, sin h_j) and normal n = (-sin h_j,
    cos h_j): along = (e - s) . t, lateral = (e - s) . n (positive: the estimate is left
    of the true position). The two components are orthogonal: lateral^2 + along^2 is the
    squared position error.
    """
    if time_indexed:
        T = target.shape[1]
        j = np.broadcast_to(np.minimum(np.arange(T), path.n - 1), target.shape[:2])
    else:
        j = nearest_samples(path, target)
    h = np.take_along_axis(path.heading, j, axis=1)
    dx, dy = est[..., 0] - target[..., 0], est[..., 1] - target[..., 1]
    c, s = np.cos(h), np.sin(h)
    return -s * dx + c * dy, c * dx + s * dy


@dataclass(frozen=True)
class Counterfactual:
    """The controller on the estimates and on the true states, step by step. B runs, T steps.

    u_est, u_true (B, T, 2): clipped commands (v m/s, omega rad/s);
    goal_est, goal_true (B, T, 2): the point each steered toward (``target_point``), m.
    """

    u_est: np.ndarray
    u_true: np.ndarray
    goal_est: np.ndarray
    goal_true: np.ndarray


def counterfactual_commands(make_controller, est: np.ndarray, target: np.ndarray,
                            v_limits: tuple[float, float],
                            omega_limits: tuple[float, float], plant: Any = None
                            ) -> Counterfactual:
    """Apply a controller to the estimate sequence and to the true one (nothing fed back).

    ``make_controller(rows)`` returns the episode's controller for the runs ``rows``
    (an index array into the B runs): the two sequences run as one batch of 2B rows
    (rows b and B + b are run b), each with its own controller state, so pure pursuit's
    progress index follows the poses it is shown. Step k acts with step index k on
    est[:, k] and target[:, k]; commands are clipped by the plant (``plant``, default a
    unicycle with these limits; a rate limit counts from each sequence's own previous
    command).
    """
    from wmbench.sim.plants.unicycle import Unicycle

    plant = plant if plant is not None else Unicycle(v_limits, omega_limits)
    B, T = est.shape[:2]
    rows = np.tile(np.arange(B), 2)
    ctrl = make_controller(rows)
    poses = np.concatenate([est, target], axis=0)
    state = ctrl.init(2 * B)
    n_u = plant.layout.n_control
    u = np.empty((2 * B, T, n_u))
    goal = np.empty((2 * B, T, 2))
    prev = plant.initial_command(2 * B)
    target_point = getattr(ctrl, "target_point", None)  # a plug-in may have none: NaN
    if target_point is None:
        goal[:] = np.nan
    for k in range(T):
        state, uk = ctrl.act(state, poses[:, k], k)
        u[:, k] = prev = plant.clip(uk, prev)
        if target_point is not None:
            goal[:, k] = target_point(state, k)
    return Counterfactual(u[:B], u[B:], goal[:B], goal[B:])


def command_channels(plant: Any, u: np.ndarray) -> np.ndarray:
    """(..., 2): a plant's commands as (speed-like, turn-like) channels. The unicycle's:
    (v m/s, omega rad/s) themselves; the car's: (v, its yaw rate v tan(delta) / L rad/s);
    the quadrotor's: (collective acceleration (t1 + t2) / m m/s^2, angular acceleration
    arm (t2 - t1) / inertia rad/s^2)."""
    if plant is None or plant.kind == "unicycle":
        return u
    if plant.kind == "bicycle":
        return np.stack([u[..., 0], plant.yaw_rate(u)], axis=-1)
    return np.stack([(u[..., 0] + u[..., 1]) / plant.mass,
                     plant.arm * (u[..., 1] - u[..., 0]) / plant.inertia], axis=-1)


def channel_spans(plant: Any, v_limits, omega_limits) -> tuple[float, float]:
    """The ranges of the two command channels (``command_channels``) a command deviation
    is measured against (``cmd_dev``)."""
    if plant is not None and plant.kind == "quadrotor2d":
        return 2 * plant.t_max / plant.mass, omega_limits[1] - omega_limits[0]
    return v_limits[1] - v_limits[0], omega_limits[1] - omega_limits[0]


def lateral_gains(controller: str, speed: float, params: dict, plant: Any = None
                  ) -> tuple[float, float]:
    """(a_y, a_psi): the controller's first-order yaw-rate response omega = -(a_y y +
    a_psi psi) to a lateral offset y (m, left of the path) and heading error psi (rad),
    on a straight path at ``speed`` m/s, with the family's parameters ``params``.

    pure pursuit (both, the car's too): 2v/Ld^2, 2v/Ld; Kanayama: v Ky, v Kth; Stanley:
    (v/Lw) k/(ks + v), v/Lw; the car's Stanley (front-axle cross-track y + L psi,
    omega = v delta / L): (v/L) k/(ks + v), v/L + v k/(ks + v). The quadrotor's cascade:
    its vertical position loop, a_y = kp, a_psi = kd (``tracking_loop`` at speed 1: the
    position error integrates the velocity error, which integrates the acceleration).
    """
    v = float(speed)
    if plant is not None and plant.kind == "quadrotor2d":
        return float(params["kp"]), float(params["kd"])
    if plant is not None and plant.kind == "bicycle" and controller == "stanley":
        L, k, ks = plant.wheelbase, float(params["gain"]), float(params["softening"])
        return v / L * k / (ks + v), v / L + v * k / (ks + v)
    if controller in ("pure_pursuit", "pure_pursuit_time"):
        ld = float(params["lookahead"])
        return 2 * v / ld**2, 2 * v / ld
    if controller == "kanayama":
        _, ky, kth = (float(g) for g in params["gains"])
        return v * ky, v * kth
    if controller == "stanley":
        lw = float(params["wheelbase"])
        return v / lw * float(params["gain"]) / (float(params["softening"]) + v), v / lw
    raise ValueError(f"no lateral linearization for controller {controller!r}")


def tracking_loop(a_y: float, a_psi: float, speed: float, dt: float, delayed: bool
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Transfer function (numerator, denominator in z^-1) from a yaw-rate disturbance
    d_k (rad/s, added to step k's command) to the cross-track y_k of the linearized
    tracking loop:

        y_{k+1} = y_k + v dt psi_k,   psi_{k+1} = psi_k + dt (omega_k + d_k),
        omega_k = -(a_y y_{k-l} + a_psi psi_{k-l}),

    l = 1 when ``delayed`` (paper timing: the controller acts on the previous step's
    estimate, of the previous state) and 0 otherwise (causal timing).
    """
    v = float(speed)
    if delayed:  # x = (y_k, psi_k, y_{k-1}, psi_{k-1})
        A = np.array([[1.0, v * dt, 0.0, 0.0],
                      [0.0, 1.0, -dt * a_y, -dt * a_psi],
                      [1.0, 0.0, 0.0, 0.0],
                      [0.0, 1.0, 0.0, 0.0]])
        Bm = np.array([[0.0], [dt], [0.0], [0.0]])
        C = np.array([[1.0, 0.0, 0.0, 0.0]])
    else:  # x = (y_k, psi_k)
        A = np.array([[1.0, v * dt], [-dt * a_y, 1.0 - dt * a_psi]])
        Bm = np.array([[0.0], [dt]])
        C = np.array([[1.0, 0.0]])
    from scipy.signal import ss2tf

    num, den = ss2tf(A, Bm, C, np.zeros((1, 1)))
    return np.asarray(num[0], dtype=float), np.asarray(den, dtype=float)


def predicted_cross_track(d_omega: np.ndarray, num: np.ndarray, den: np.ndarray
                          ) -> np.ndarray:
    """(B, T) m: the cross-track the yaw-rate deviations d_omega (B, T) rad/s cause
    through the loop ``tracking_loop`` gives (zero initial state), one filter call for
    every run."""
    from scipy.signal import lfilter

    return lfilter(num, den, d_omega, axis=-1)


@dataclass(frozen=True)
class ReplayControlScores:
    """Per-run scores (B,) and per-step traces (B, T) of one replay."""

    lat_rmse_m: np.ndarray
    along_rmse_m: np.ndarray
    goal_rmse_m: np.ndarray
    cmd_v_rmse_m_s: np.ndarray
    cmd_omega_rmse_rad_s: np.ndarray
    cmd_dev: np.ndarray  # dimensionless: deviations as fractions of the actuator ranges
    ctpred_rmse_m: np.ndarray
    lat_err_m: np.ndarray  # (B, T)
    along_err_m: np.ndarray
    goal_err_m: np.ndarray
    v_dev_m_s: np.ndarray
    omega_dev_rad_s: np.ndarray
    ctpred_m: np.ndarray

    def per_run(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in PER_RUN}

    def per_step(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in PER_STEP}


PER_RUN = ("lat_rmse_m", "along_rmse_m", "goal_rmse_m", "cmd_v_rmse_m_s",
           "cmd_omega_rmse_rad_s", "cmd_dev", "ctpred_rmse_m")
PER_STEP = ("lat_err_m", "along_err_m", "goal_err_m", "v_dev_m_s", "omega_dev_rad_s",
            "ctpred_m")


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt((a**2).mean(-1))


def replay_control_scores(path: Path, make_controller, est: np.ndarray, target: np.ndarray,
                          scenario, controller: str | None, timing: str
                          ) -> ReplayControlScores:
    """Every control-oriented score of one replay (see the module docstring).

    ``controller``: the built-in family whose lateral linearization predicts the
    cross-track (``ctpred``); None (a plug-in controller that names none): NaN.

    path: the runs' reference path (B runs); make_controller(rows): the logged episode's
    controller for those runs; scenario: limits, dt, speed and the controller's
    parameters; timing: the episode's (``paper`` delays the tracking loop one step).
    """
    plant = getattr(scenario, "plant", None)
    quad = plant is not None and not plant.path_tracking
    lat, along = path_frame_errors(path, est, target, time_indexed=quad)
    cf = counterfactual_commands(make_controller, est, target, scenario.v_limits,
                                 scenario.omega_limits, plant)
    if plant is None or plant.kind == "unicycle":
        du = cf.u_est - cf.u_true
    else:
        du = command_channels(plant, cf.u_est) - command_channels(plant, cf.u_true)
    goal = np.hypot(*(cf.goal_est - cf.goal_true).transpose(2, 0, 1))
    v_span, w_span = channel_spans(plant, scenario.v_limits, scenario.omega_limits)
    # the quadrotor's predicted error: the collective channel through its vertical loop
    speed, drive = (1.0, du[..., 0]) if quad else (scenario.speed, du[..., 1])
    if controller is None:  # a plug-in controller without a linearization: not predicted
        ct = np.full(drive.shape, np.nan)
    else:
        a_y, a_psi = lateral_gains(controller, scenario.speed,
                                   scenario.controller_kwargs(controller), plant)
        num, den = tracking_loop(a_y, a_psi, speed, scenario.dt, timing == "paper")
        ct = predicted_cross_track(drive, num, den)
    return ReplayControlScores(
        lat_rmse_m=_rms(lat), along_rmse_m=_rms(along), goal_rmse_m=_rms(goal),
        cmd_v_rmse_m_s=_rms(du[..., 0]), cmd_omega_rmse_rad_s=_rms(du[..., 1]),
        cmd_dev=np.sqrt(((du[..., 0] / v_span) ** 2 + (du[..., 1] / w_span) ** 2).mean(-1)),
        ctpred_rmse_m=_rms(ct),
        lat_err_m=lat, along_err_m=along, goal_err_m=goal, v_dev_m_s=du[..., 0],
        omega_dev_rad_s=du[..., 1], ctpred_m=ct)
