"""The planar quadrotor (docs/platforms.md): the standard 2-D quadrotor in the vertical
x-z plane with Crazyflie-class parameters (mass 0.027 kg, inertia 1.4e-5 kg m^2, arm
0.0397 m, thrust-to-weight 2.25, as in published 2-D quadrotor benchmarks).

State (x m, z m, theta rad (pitch), vx m/s, vz m/s, omega rad/s); control the two rotor
thrusts (t1, t2) N, each in [0, t_max], t_max = thrust_to_weight m g / 2. With F = t1 +
t2 the total thrust along the body axis (-sin theta, cos theta):

    m ax = -F sin theta,   m az = F cos theta - m g,   I omega' = arm (t2 - t1)

integrated over a control step in ``substeps`` semi-implicit Euler substeps (thrusts
held). Proprioception: an IMU, the accelerometer's specific force in the body frame
(0, F / m) plus its bias and noise (acc_bias, sig_acc) and the gyro's mean rate over the
step plus its bias and noise (gyro_bias, sig_gyro). Exteroception: intermittent position
fixes (every ``fix_period`` steps, each lost with probability ``fix_dropout``, none
during the outage windows; noise sig_fix) in the first channel, then (optionally)
range and bearing to the landmarks of the map in the x-z plane.

The task: a time-parameterized figure-eight in x-z (the scenario's path, its y as the
height about ``altitude``), tracked by a cascaded position-then-attitude controller; the
tracking error is the distance to the step's reference point. A crash (the ground, z <=
0, or a pitch beyond ``crash_tilt``) is a recorded outcome: the plant stops where it
crashed, and every later step counts as diverged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from wmbench.config import LANDMARK_AXES, Axis, AxisSet
from wmbench.errors import WmbenchError
from wmbench.sim.geometry import wrap
from wmbench.sim.plants.base import Layout, Plant, Quantity, Variant, known, positive
from wmbench.sim.plants.unicycle import landmarks_in_range
from wmbench.sim.reference import Path
from wmbench.sim.sensing import sense

G = 9.81  # m/s^2

LAYOUT = Layout(
    id="quadrotor2d",
    state=(Quantity("x", "m", scale=5.0, feature="ax", cov="pxx"),
           Quantity("z", "m", scale=5.0, feature="az", cov="pzz"),
           Quantity("theta", "rad", angle=True, feature="a", cov="ptt"),
           Quantity("vx", "m_s", scale=2.0, feature="avx", cov="pvx"),
           Quantity("vz", "m_s", scale=2.0, feature="avz", cov="pvz"),
           Quantity("omega", "rad_s", scale=5.0, feature="aw", cov="pww")),
    control=(Quantity("t1", "N"), Quantity("t2", "N")),
    proprio=(Quantity("fx", "m_s2", feature="dfx"), Quantity("fz", "m_s2", feature="dfz"),
             Quantity("omega", "rad_s", feature="dw")),
    proprio_suffix="imu", fix=True,
)

AXES = AxisSet("quadrotor2d", (
    Axis("sig_acc", unit="m/s^2", doc="accelerometer noise"),
    Axis("acc_bias", lo=-3.0, hi=3.0, unit="m/s^2", doc="accelerometer bias (both axes)"),
    Axis("sig_gyro", unit="rad/s", doc="gyro noise"),
    Axis("gyro_bias", lo=-3.0, hi=3.0, unit="rad/s", doc="gyro bias"),
    Axis("sig_fix", unit="m", doc="position-fix noise"),
    Axis("fix_period", integer=True, lo=1, doc="steps between position fixes"),
    Axis("fix_dropout", lo=0.0, hi=1.0, hi_open=True, doc="probability a fix is lost"),
    *LANDMARK_AXES,
), told=("sig_acc", "sig_gyro", "sig_fix", "sig_r", "sig_b"),
    conditions_file="conditions_quadrotor2d.toml")

CONTROLLER_PARAMS: dict[str, dict[str, Any]] = {
    "cascade": {"kp": 4.0, "kd": 3.0, "k_att": 150.0, "k_rate": 20.0, "max_tilt": 0.5},
}
PROPRIO_AXES = ("sig_acc", "acc_bias", "sig_gyro", "gyro_bias")
SENSING_AXES = ("sig_fix", "fix_period", "fix_dropout", "sig_r", "sig_b", "sensor_range")
VARIANT = Variant(LAYOUT, AXES, PROPRIO_AXES, SENSING_AXES)
PARAMS = ("mass", "inertia", "arm", "thrust_to_weight", "altitude", "crash_tilt",
          "substeps")


@dataclass(frozen=True)
class Quadrotor2D(Plant):
    """The planar quadrotor with its parameters (SI units)."""

    kind: ClassVar[str] = "quadrotor2d"
    version: ClassVar[int] = 1
    can_crash: ClassVar[bool] = True
    path_tracking: ClassVar[bool] = False
    controllers: ClassVar[dict[str, dict[str, Any]]] = CONTROLLER_PARAMS
    default_controller: ClassVar[str] = "cascade"
    policy_controller: ClassVar[str] = "cascade"
    n_streams: ClassVar[int] = 6  # stream 5: the fixes' dropouts

    mass: float = 0.027
    inertia: float = 1.4e-5
    arm: float = 0.0397
    thrust_to_weight: float = 2.25
    altitude: float = 1.5
    crash_tilt: float = 1.2
    substeps: int = 10

    @property
    def variant(self) -> Variant:
        return VARIANT

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "version": self.version, "mass": self.mass,
                "inertia": self.inertia, "arm": self.arm,
                "thrust_to_weight": self.thrust_to_weight, "altitude": self.altitude,
                "crash_tilt": self.crash_tilt, "substeps": self.substeps}

    @property
    def t_max(self) -> float:
        """Each rotor's thrust limit, N."""
        return self.thrust_to_weight * self.mass * G / 2

    @property
    def hover(self) -> float:
        """Each rotor's hover thrust, N."""
        return self.mass * G / 2

    @property
    def v_limits(self) -> tuple[float, float]:
        return (0.0, 5.0)

    @property
    def omega_limits(self) -> tuple[float, float]:
        return (-10.0, 10.0)

    # -- dynamics ---------------------------------------------------------------------
    def initial_command(self, B: int) -> np.ndarray:
        return np.full((B, 2), self.hover)

    def clip(self, u, u_prev):
        return np.clip(u, 0.0, self.t_max)

    def accelerations(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(B, 3) ax, az m/s^2, omega' rad/s^2 at states x under thrusts u."""
        F = u[:, 0] + u[:, 1]
        return np.stack([-F * np.sin(x[:, 2]) / self.mass, F * np.cos(x[:, 2]) / self.mass - G,
                         self.arm * (u[:, 1] - u[:, 0]) / self.inertia], axis=-1)

    def step(self, x, u, dt):
        h = dt / self.substeps
        s = x.copy()
        for _ in range(self.substeps):  # a fixed few substeps, batched over runs
            a = self.accelerations(s, u)
            s[:, 3:6] += a * h
            s[:, 0] += s[:, 3] * h
            s[:, 1] += s[:, 4] * h
            s[:, 2] += s[:, 5] * h
        s[:, 2] = wrap(s[:, 2])
        return s

    def crashed(self, x):
        return (x[:, 1] <= 0.0) | (np.abs(x[:, 2]) > self.crash_tilt)

    def reference(self, path: Path, dt: float) -> np.ndarray:
        """(B, N, 6) the reference position (x, z), velocity and acceleration per sample."""
        p = self.reference_xy(path)
        v = np.gradient(p, dt, axis=1)
        a = np.gradient(v, dt, axis=1)
        return np.concatenate([p, v, a], axis=-1)

    def start_state(self, path: Path) -> np.ndarray:
        p = self.reference_xy(path)
        B = p.shape[0]
        s = np.zeros((B, 6))
        s[:, :2] = p[:, 0]
        h = path.heading[:, 0]  # the reference's own velocity at its start
        s[:, 3], s[:, 4] = path.speed[:, 0] * np.cos(h), path.speed[:, 0] * np.sin(h)
        return s

    # -- sensing ----------------------------------------------------------------------
    def proprioception(self, x, u, dt, params, noise, dead=None):
        F = u[:, 0] + u[:, 1]
        alpha = self.arm * (u[:, 1] - u[:, 0]) / self.inertia
        fx = params["acc_bias"] + params["sig_acc"] * noise[:, 0]
        fz = F / self.mass + params["acc_bias"] + params["sig_acc"] * noise[:, 1]
        w = x[:, 5] + 0.5 * alpha * dt
        if dead is not None and dead.any():  # a crashed plant rests on the ground
            fz = np.where(dead, G + params["acc_bias"] + params["sig_acc"] * noise[:, 1], fz)
            w = np.where(dead, 0.0, w)
        w = w + params["gyro_bias"] + params["sig_gyro"] * noise[:, 2]
        return np.stack([fx, fz, w], axis=-1)

    def extra_draws(self, rng_for, n_steps):
        return {"fix_u": rng_for(5).random(n_steps)}

    def sense(self, x, params, active, in_outage, noise, landmarks, extra, step):
        B = x.shape[0]
        z = np.zeros((B, 1 + landmarks.shape[0], 2))
        mask = np.zeros((B, 1 + landmarks.shape[0]), dtype=bool)
        period = params["fix_period"].astype(np.int64)
        fix = (np.asarray(step) % period == 0) & (extra["fix_u"] >= params["fix_dropout"]) \
            & ~in_outage
        z[:, 0] = np.where(fix[:, None], x[:, :2] + params["sig_fix"][:, None] * noise[:, 0],
                           0.0)
        mask[:, 0] = fix
        if landmarks.shape[0]:
            z[:, 1:], mask[:, 1:] = sense(x, params, active, in_outage, noise[:, 1:], landmarks)
        return z, mask

    # -- the task ---------------------------------------------------------------------
    def reference_xy(self, path: Path) -> np.ndarray:
        return path.xy + np.array([0.0, self.altitude])

    def tracking_error(self, path, pos, kind, timing):
        ref = self.reference_xy(path)
        T = pos.shape[1]
        j = np.minimum(np.arange(T), path.n - 1)
        return np.hypot(*(pos - ref[:, j]).transpose(2, 0, 1))

    def effort(self, u_cmd, target):
        return (target[..., 5] ** 2).mean(-1)

    def make_controller(self, name, path, v_cmd, n_steps, **params):
        if name not in CONTROLLER_PARAMS:
            raise ValueError(f"controller {name!r} does not drive the quadrotor2d; its "
                             f"controllers: {', '.join(CONTROLLER_PARAMS)}")
        return Cascade(self, self.reference(path, params.pop("dt")), n_steps, params)

    def controller_kwargs(self, family, params, scenario):
        return {**params, "dt": scenario.dt}

    def policy_reference(self, path, v_cmd, n_steps, kw):
        ref = self.reference(path, kw["dt"])
        return ref[:, np.minimum(np.arange(n_steps), path.n - 1)]

    def policy_law(self, ref, pose, v_cmd, kw):
        return cascade_law(self, ref, pose, kw)

    def check_feasible(self, s, path: Path) -> None:
        where = s.source or s.name
        ref = self.reference(path, s.dt)
        if float(ref[0, :, 1].min()) <= 0.2:
            raise WmbenchError(f"{where}: the reference comes within 0.2 m of the ground "
                               f"(lowest z {ref[0, :, 1].min():.3g} m; raise [plant] altitude)")
        acc = np.hypot(ref[0, :, 4], ref[0, :, 5] + G)
        need = float(acc.max()) * self.mass / (2 * self.t_max)
        if need > 0.8:
            raise WmbenchError(f"{where}: the reference needs {need:.0%} of the total thrust "
                               "(more than 80%, no margin to correct errors): infeasible")
        if s.K and (s.landmark_xy[:, 1] < 0).all():
            raise WmbenchError(f"{where}: every landmark is below the ground (z < 0)")
        if s.K:
            landmarks_in_range(s, self.reference_xy(path))


def cascade_law(plant: Quadrotor2D, ref: np.ndarray, x: np.ndarray, kw: dict) -> np.ndarray:
    """The cascade's thrusts (n, 2) from the reference rows (n, 6: position, velocity,
    acceleration) and the states it sees (n, 6), unclipped: a_des = a_ref + kp (p_ref -
    p) + kd (v_ref - v); the thrust vector m (a_des + g e_z) gives the pitch set point
    (within +-max_tilt) and the collective (its projection on the body axis); the attitude
    loop's torque I (k_att (theta_des - theta) - k_rate omega) splits it."""
    kp, kd = float(kw.get("kp", 4.0)), float(kw.get("kd", 3.0))
    ax = ref[:, 4] + kp * (ref[:, 0] - x[:, 0]) + kd * (ref[:, 2] - x[:, 3])
    az = ref[:, 5] + kp * (ref[:, 1] - x[:, 1]) + kd * (ref[:, 3] - x[:, 4]) + G
    tilt = float(kw.get("max_tilt", 0.5))
    th_des = np.clip(np.arctan2(-ax, np.maximum(az, 0.1)), -tilt, tilt)
    F = plant.mass * (-ax * np.sin(x[:, 2]) + az * np.cos(x[:, 2]))
    tau = plant.inertia * (float(kw.get("k_att", 150.0)) * wrap(th_des - x[:, 2])
                           - float(kw.get("k_rate", 20.0)) * x[:, 5])
    d = tau / plant.arm
    return np.stack([0.5 * (F - d), 0.5 * (F + d)], axis=-1)


@dataclass(frozen=True)
class Cascade:
    """The cascaded position-attitude controller on the time-parameterized reference."""

    plant: Quadrotor2D
    ref: np.ndarray  # (B, N, 6)
    n_steps: int
    params: dict

    def _row(self, k: int) -> np.ndarray:
        return self.ref[:, min(k, self.ref.shape[1] - 1)]

    def init(self, batch: int):
        return {}

    def act(self, state, pose, k):
        return state, cascade_law(self.plant, self._row(k), pose, self.params)

    def target_point(self, state, k) -> np.ndarray:
        return self._row(k)[:, :2]


def make(params: dict[str, Any], limits: dict[str, Any], where: str, pair, dt: float
         ) -> Quadrotor2D:
    """The quadrotor of a scenario's [plant] table; [limits] must be empty."""
    w = f"{where} [plant] (quadrotor2d)"
    known(params, PARAMS, w)
    if limits:
        raise WmbenchError(f"{where}: [limits] is the unicycle's; the quadrotor's thrust "
                           "limit is [plant] thrust_to_weight")
    d = Quadrotor2D()
    vals = {k: positive(f"{w}: {k}", params.get(k, getattr(d, k)), 0.0, hi)
            for k, hi in (("mass", 100.0), ("inertia", 10.0), ("arm", 10.0),
                          ("altitude", 1000.0), ("crash_tilt", 1.5))}
    tw = positive(f"{w}: thrust_to_weight", params.get("thrust_to_weight", d.thrust_to_weight),
                  1.0, 20.0)
    sub = params.get("substeps", d.substeps)
    if isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= 100:
        raise WmbenchError(f"{w}: substeps must be an integer in 1..100, got {sub!r}")
    return Quadrotor2D(vals["mass"], vals["inertia"], vals["arm"], tw, vals["altitude"],
                       vals["crash_tilt"], sub)
