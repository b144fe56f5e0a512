"""The car-like robot: the kinematic bicycle at the rear axle (docs/platforms.md).

State (x m, y m, theta rad) of the rear-axle midpoint, control (v m/s, delta rad: the
front wheel's steering angle). Over a step of dt the car drives an exact arc:
omega = v tan(delta) / L and

    x' = x + v dt cos(theta + omega dt / 2) sinc(omega dt / 2)
    y' = y + v dt sin(theta + omega dt / 2) sinc(omega dt / 2),  theta' = theta + omega dt

(sinc(a) = sin(a) / a), so constant steering draws a circle of radius L / tan(delta).
Actuators: speed limits, a steering-angle limit and a steering-rate limit (the steering
moves at most ``max_steer_rate`` dt per step from the previous step's).

Proprioception: a wheel-speed encoder (v scaled by ``speed_scale``, plus noise sig_v) and
a steering-angle encoder (delta plus ``steer_offset``, plus noise sig_delta): the car's
stand-ins for the unicycle's slip and gyro bias; or (``proprio = "gyro"``) the wheel-speed
encoder and a yaw-rate gyro (the yaw rate plus ``gyro_bias``, plus noise sig_w). Exteroception: range and bearing to the
landmarks of the map (wmbench.sim.sensing.sense). Controllers: pure pursuit (progress and
time-indexed) and Stanley in their car forms (the steering angle is the command; Stanley
measures its cross-track at the front axle).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from wmbench.config import LANDMARK_AXES, Axis, AxisSet
from wmbench.errors import WmbenchError
from wmbench.sim import controllers as C
from wmbench.sim.geometry import wrap
from wmbench.sim.plants.base import Layout, Plant, Quantity, Variant, known, positive
from wmbench.sim.plants.unicycle import landmarks_in_range
from wmbench.sim.reference import Path, start_pose
from wmbench.sim.sensing import sense

LAYOUT = Layout(
    id="bicycle",
    state=(Quantity("x", "m", scale=5.0, feature="ax", cov="pxx"),
           Quantity("y", "m", scale=5.0, feature="ay", cov="pyy"),
           Quantity("theta", "rad", angle=True, feature="a", cov="ptt")),
    control=(Quantity("v", "m/s"), Quantity("delta", "rad")),
    proprio=(Quantity("v", "m_s", feature="dv"), Quantity("delta", "rad", feature="dd")),
)

# the car with a yaw-rate gyro instead of the steering encoder ([plant] proprio = "gyro")
LAYOUT_GYRO = Layout(
    id="bicycle_gyro", state=LAYOUT.state, control=LAYOUT.control,
    proprio=(Quantity("v", "m_s", feature="dv"), Quantity("omega", "rad_s", feature="dw")),
)

AXES = AxisSet("bicycle", (
    Axis("sig_v", unit="m/s", doc="wheel-speed encoder noise"),
    Axis("sig_delta", unit="rad", doc="steering-angle encoder noise"),
    Axis("speed_scale", lo=0.0, hi=2.0, lo_open=True, doc="wheel-speed scale error"),
    Axis("steer_offset", lo=-0.3, hi=0.3, unit="rad", doc="steering-angle encoder offset"),
    *LANDMARK_AXES,
), told=("sig_v", "sig_delta", "sig_r", "sig_b"), conditions_file="conditions_bicycle.toml")

AXES_GYRO = AxisSet("bicycle_gyro", (
    Axis("sig_v", unit="m/s", doc="wheel-speed encoder noise"),
    Axis("sig_w", unit="rad/s", doc="yaw-rate gyro noise"),
    Axis("speed_scale", lo=0.0, hi=2.0, lo_open=True, doc="wheel-speed scale error"),
    Axis("gyro_bias", lo=-3.0, hi=3.0, unit="rad/s", doc="yaw-rate gyro bias"),
    *LANDMARK_AXES,
), told=("sig_v", "sig_w", "sig_r", "sig_b"), conditions_file="conditions_bicycle_gyro.toml")
PROPRIO = ("encoders", "gyro")

CONTROLLER_PARAMS: dict[str, dict[str, Any]] = {
    "pure_pursuit": {"lookahead": 0.8},
    "pure_pursuit_time": {"lookahead": 0.8, "timing": "path"},
    "stanley": {"gain": 2.0, "softening": 0.5, "window": 20},
}
PROPRIO_AXES = ("speed_scale", "sig_v", "steer_offset", "sig_delta")
PROPRIO_AXES_GYRO = ("speed_scale", "sig_v", "gyro_bias", "sig_w")
SENSING_AXES = ("sig_r", "sig_b", "sensor_range")
VARIANT = Variant(LAYOUT, AXES, PROPRIO_AXES, SENSING_AXES)
VARIANT_GYRO = Variant(LAYOUT_GYRO, AXES_GYRO, PROPRIO_AXES_GYRO, SENSING_AXES)
PARAMS = ("wheelbase", "max_steer", "max_steer_rate", "speed", "proprio")


def arc_step(s: np.ndarray, v: np.ndarray, omega: np.ndarray, dt) -> np.ndarray:
    """The exact arc of speed v and yaw rate omega over dt from s (..., 3): (..., 3)."""
    half = 0.5 * omega * dt
    chord = v * dt * np.sinc(half / np.pi)  # sinc(a) = sin(a) / a, 1 at a = 0
    mid = s[..., 2] + half
    return np.stack([s[..., 0] + chord * np.cos(mid), s[..., 1] + chord * np.sin(mid),
                     wrap(s[..., 2] + 2.0 * half)], axis=-1)


@dataclass(frozen=True)
class Bicycle(Plant):
    """The kinematic bicycle with its parameters (wheelbase m, steering limit rad, steering
    rate limit rad/s, speed limits m/s) and the scenario's time step."""

    kind: ClassVar[str] = "bicycle"
    version: ClassVar[int] = 1
    controllers: ClassVar[dict[str, dict[str, Any]]] = CONTROLLER_PARAMS
    default_controller: ClassVar[str] = "pure_pursuit"
    policy_controller: ClassVar[str] = "pure_pursuit_time"

    wheelbase: float = 0.3
    max_steer: float = 0.55
    max_steer_rate: float = 3.0
    speed: tuple[float, float] = (0.0, 2.0)
    dt: float = 0.1
    proprio: str = "encoders"  # or "gyro": a yaw-rate gyro instead of the steering encoder

    @property
    def gyro(self) -> bool:
        return self.proprio == "gyro"

    @property
    def variant(self) -> Variant:
        return VARIANT_GYRO if self.gyro else VARIANT

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "version": self.version, "wheelbase": self.wheelbase,
                "max_steer": self.max_steer, "max_steer_rate": self.max_steer_rate,
                "speed": list(self.speed), "proprio": self.proprio,
                "layout": self.layout.id}

    @property
    def min_radius(self) -> float:
        """The minimum turning radius L / tan(max_steer), m."""
        return self.wheelbase / float(np.tan(self.max_steer))

    @property
    def v_limits(self) -> tuple[float, float]:
        return self.speed

    @property
    def omega_limits(self) -> tuple[float, float]:
        w = self.speed[1] / self.min_radius
        return -w, w

    def yaw_rate(self, u: np.ndarray) -> np.ndarray:
        """(...) rad/s the yaw rate v tan(delta) / L of commands u (..., 2)."""
        return u[..., 0] * np.tan(u[..., 1]) / self.wheelbase

    # -- dynamics ---------------------------------------------------------------------
    def clip(self, u, u_prev):
        step = self.max_steer_rate * self.dt
        d = np.clip(u[..., 1], u_prev[..., 1] - step, u_prev[..., 1] + step)
        return np.stack([np.clip(u[..., 0], *self.speed),
                         np.clip(d, -self.max_steer, self.max_steer)], axis=-1)

    def step(self, x, u, dt):
        return arc_step(x, u[:, 0], self.yaw_rate(u), dt)

    def start_state(self, path: Path) -> np.ndarray:
        return start_pose(path)

    # -- sensing ----------------------------------------------------------------------
    def proprioception(self, x, u, dt, params, noise, dead=None):
        v = params["speed_scale"] * u[:, 0] + params["sig_v"] * noise[:, 0]
        if self.gyro:
            w = self.yaw_rate(u) + params["gyro_bias"] + params["sig_w"] * noise[:, 1]
            return np.stack([v, w], axis=-1)
        d = u[:, 1] + params["steer_offset"] + params["sig_delta"] * noise[:, 1]
        return np.stack([v, d], axis=-1)

    def sense(self, x, params, active, in_outage, noise, landmarks, extra, step):
        return sense(x, params, active, in_outage, noise, landmarks)

    # -- the task ---------------------------------------------------------------------
    def effort(self, u_cmd, target):
        return (self.yaw_rate(u_cmd) ** 2).mean(-1)

    def make_controller(self, name, path, v_cmd, n_steps, **params):
        if name not in CONTROLLER_PARAMS:
            raise ValueError(f"controller {name!r} does not drive the bicycle; its "
                             f"controllers: {', '.join(CONTROLLER_PARAMS)}")
        if name == "stanley":
            return CarStanley(path, v_cmd, wheelbase=self.wheelbase,
                              max_steer=self.max_steer, **params)
        return CarSteering(C.make_controller(name, path, v_cmd, n_steps, **params),
                           self.wheelbase)

    def controller_kwargs(self, family, params, scenario):
        out: dict[str, Any] = dict(params)
        if family in ("pure_pursuit", "stanley"):
            out["end"] = scenario.path_end
        if family == "pure_pursuit_time":
            out["dt"] = scenario.dt
        return out

    def policy_reference(self, path, v_cmd, n_steps, kw):
        return C.TimeIndexedPurePursuit(path, v_cmd, n_steps, **kw).goals()

    def policy_law(self, ref, pose, v_cmd, kw):
        return to_steering(C.steer(pose, ref, v_cmd, kw.get("lookahead", C.LOOKAHEAD)),
                           self.wheelbase)

    def check_feasible(self, s, path: Path) -> None:
        where = s.source or s.name
        v_ref = float(path.speed.max())
        if v_ref > self.speed[1] + 1e-9:
            raise WmbenchError(f"{where}: the path's own speed reaches {v_ref:.3g} m/s, above "
                               f"the car's speed limit {self.speed[1]:g} m/s: infeasible")
        kappa = float(np.abs(path.curvature).max())
        if kappa * self.min_radius > 1.0 + 1e-9:
            raise WmbenchError(
                f"{where}: the path's tightest bend has radius {1 / kappa:.3g} m, below the "
                f"car's minimum turning radius {self.min_radius:.3g} m (wheelbase "
                f"{self.wheelbase:g} m, steering limit {self.max_steer:g} rad): infeasible")
        # the steering the bends need, and how fast it must move at the commanded speed
        # and at the path's own timing
        delta = np.arctan(self.wheelbase * path.curvature[0])
        ds = np.diff(path.arc[0])
        rate = np.abs(np.diff(delta)) / np.maximum(ds, 1e-9)  # rad per m of path
        for what, v in ((f"at {s.speed:g} m/s", s.speed),
                        ("at the path's own speed", path.speed[0, 1:])):
            need = float(np.max(rate * v))
            if need > self.max_steer_rate + 1e-9:
                raise WmbenchError(
                    f"{where}: {what} the path's bends need the steering to move "
                    f"{need:.3g} rad/s, beyond the steering-rate limit "
                    f"{self.max_steer_rate:g} rad/s: infeasible")
        landmarks_in_range(s, self.reference_xy(path))


def to_steering(u: np.ndarray, wheelbase: float) -> np.ndarray:
    """Unicycle commands (v, omega) (B, 2) as the car's (v, delta): the steering angle of
    the same path curvature, delta = atan(L omega / v) (v > 0: the car drives forward)."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 0]
    out[:, 1] = np.arctan2(wheelbase * u[:, 1], np.maximum(u[:, 0], 1e-9))
    return out


@dataclass(frozen=True)
class CarSteering:
    """A curvature law of the unicycle's (pure pursuit, time-indexed pure pursuit) in its
    car form: the same goal and curvature 2 sin(alpha) / Ld, commanded as the steering
    angle atan(L curvature)."""

    inner: Any
    wheelbase: float

    def init(self, batch: int):
        return self.inner.init(batch)

    def act(self, state, pose, k):
        state, u = self.inner.act(state, pose, k)
        return state, to_steering(u, self.wheelbase)

    def target_point(self, state, k) -> np.ndarray:
        return self.inner.target_point(state, k)


@dataclass(frozen=True)
class CarStanley(C.Stanley):
    """Stanley's car form (Hoffmann et al. 2007): the cross-track e is measured at the
    front axle (the rear-axle pose moved L along the heading), delta = clip(psi +
    atan2(-gain e, softening + v), +-max_steer) is the command itself."""

    def act(self, state, pose, k):
        front = pose.copy()
        front[:, 0] += self.wheelbase * np.cos(pose[:, 2])
        front[:, 1] += self.wheelbase * np.sin(pose[:, 2])
        n = self.path.n
        b = np.arange(pose.shape[0])
        cand = state["idx"][:, None] + np.arange(min(self.window, n))[None, :]
        cand = cand % n if self.end == "wrap" else np.minimum(cand, n - 1)
        d = self.path.xy[b[:, None], cand] - front[:, None, :2]
        idx = cand[b, np.argmin(np.hypot(d[..., 0], d[..., 1]), axis=1)]
        h = self.path.heading[b, idx]
        rx, ry = front[:, 0] - self.path.xy[b, idx, 0], front[:, 1] - self.path.xy[b, idx, 1]
        e = -np.sin(h) * rx + np.cos(h) * ry  # > 0: the front axle is left of the path
        v = self.v_cmd
        delta = np.clip(wrap(h - pose[:, 2]) + np.arctan2(-self.gain * e, self.softening + v),
                        -self.max_steer, self.max_steer)
        return {"idx": idx}, np.stack([v, delta], axis=-1)


def make(params: dict[str, Any], limits: dict[str, Any], where: str, pair, dt: float
         ) -> Bicycle:
    """The car of a scenario's [plant] table (wheelbase, max_steer, max_steer_rate, speed);
    its limits live there, so [limits] must be empty."""
    w = f"{where} [plant] (bicycle)"
    known(params, PARAMS, w)
    if limits:
        raise WmbenchError(f"{where}: [limits] is the unicycle's; the bicycle's limits are "
                           "[plant] max_steer, max_steer_rate and speed")
    d = Bicycle()
    L = positive(f"{w}: wheelbase", params.get("wheelbase", d.wheelbase), 0.0, 10.0)
    steer = positive(f"{w}: max_steer", params.get("max_steer", d.max_steer), 0.0, 1.5)
    rate = positive(f"{w}: max_steer_rate", params.get("max_steer_rate", d.max_steer_rate),
                    0.0, 100.0)
    speed = pair(f"{w}: speed", params.get("speed", list(d.speed)), 0.0)
    if speed[1] <= 0:
        raise WmbenchError(f"{w}: speed must allow driving forward, got {list(speed)}")
    proprio = params.get("proprio", d.proprio)
    if proprio not in PROPRIO:
        raise WmbenchError(f"{w}: proprio must be one of {', '.join(PROPRIO)}, got {proprio!r}")
    return Bicycle(L, steer, rate, (float(speed[0]), float(speed[1])), float(dt), proprio)
