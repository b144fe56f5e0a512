"""The differential-drive unicycle, the study's robot (docs/study.md: World).

State (x m, y m, theta rad), control (v m/s, omega rad/s), proprioception the odometry of
the applied command (speed scaled by slip plus noise, yaw rate plus gyro bias plus
noise), exteroception range and bearing to the landmarks of the map. Every method calls
the functions the step loop always called (``wmbench.sim.geometry``,
``wmbench.sim.sensing``, ``wmbench.sim.controllers``), in the same order: a scenario
without a ``[plant]`` table computes the bits it always did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from wmbench.config import UNICYCLE_AXES
from wmbench.errors import WmbenchError
from wmbench.sim import controllers as C
from wmbench.sim.geometry import OMEGA_LIMITS, V_LIMITS, clip_controls, unicycle_step
from wmbench.sim.plants.base import Layout, Plant, Quantity, Variant, known
from wmbench.sim.reference import Path, start_pose
from wmbench.sim.sensing import odometry, sense

LAYOUT = Layout(
    id="unicycle",
    state=(Quantity("x", "m", scale=5.0, feature="ax", cov="pxx"),
           Quantity("y", "m", scale=5.0, feature="ay", cov="pyy"),
           Quantity("theta", "rad", angle=True, feature="a", cov="ptt")),
    control=(Quantity("v", "m/s"), Quantity("omega", "rad/s")),
    proprio=(Quantity("v", "m_s", feature="dv"), Quantity("omega", "rad_s", feature="dw")),
)

# Per controller family: parameter -> default (None: filled from the scenario).
CONTROLLER_PARAMS: dict[str, dict[str, Any]] = {
    "pure_pursuit": {"lookahead": 0.8},
    "pure_pursuit_time": {"lookahead": 0.8, "timing": "path"},
    "kanayama": {"gains": [1.5, 6.0, 3.0], "timing": "path"},
    "stanley": {"gain": 4.0, "softening": 0.5, "wheelbase": 0.25, "max_steer": 1.2,
                "window": 20},
}
PROPRIO_AXES = ("slip", "sig_v", "gyro_bias", "sig_w")  # what odometry reads
SENSING_AXES = ("sig_r", "sig_b", "sensor_range")  # what landmark sensing reads
VARIANT = Variant(LAYOUT, UNICYCLE_AXES, PROPRIO_AXES, SENSING_AXES)


@dataclass(frozen=True)
class Unicycle(Plant):
    """The unicycle with its actuator limits (v m/s, omega rad/s)."""

    kind: ClassVar[str] = "unicycle"
    version: ClassVar[int] = 1
    controllers: ClassVar[dict[str, dict[str, Any]]] = CONTROLLER_PARAMS
    default_controller: ClassVar[str] = "pure_pursuit"
    policy_controller: ClassVar[str] = "pure_pursuit_time"
    limits_keys: ClassVar[tuple[str, ...]] = ("v", "omega")

    v_lim: tuple[float, float] = V_LIMITS
    w_lim: tuple[float, float] = OMEGA_LIMITS

    @property
    def variant(self) -> Variant:
        return VARIANT

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "version": self.version}

    @property
    def v_limits(self) -> tuple[float, float]:
        return self.v_lim

    @property
    def omega_limits(self) -> tuple[float, float]:
        return self.w_lim

    def clip(self, u, u_prev):
        return clip_controls(u, self.v_lim, self.w_lim)

    def step(self, x, u, dt):
        return unicycle_step(x, u[:, 0], u[:, 1], dt)

    def start_state(self, path: Path) -> np.ndarray:
        return start_pose(path)

    def proprioception(self, x, u, dt, params, noise, dead=None):
        return odometry(u, params, noise)

    def sense(self, x, params, active, in_outage, noise, landmarks, extra, step):
        return sense(x, params, active, in_outage, noise, landmarks)

    def effort(self, u_cmd, target):
        return (u_cmd[..., 1] ** 2).mean(-1)

    def make_controller(self, name, path, v_cmd, n_steps, **params):
        return C.make_controller(name, path, v_cmd, n_steps, **params)

    def controller_kwargs(self, family, params, scenario):
        out: dict[str, Any] = dict(params)
        if family in ("pure_pursuit", "stanley"):
            out["end"] = scenario.path_end
        if family == "kanayama" and "gains" in out:
            out["gains"] = tuple(out["gains"])
        if family in ("pure_pursuit_time", "kanayama"):
            out["dt"] = scenario.dt
        return out

    def policy_reference(self, path, v_cmd, n_steps, kw):
        return C.TimeIndexedPurePursuit(path, v_cmd, n_steps, **kw).goals()

    def policy_law(self, ref, pose, v_cmd, kw):
        return C.steer(pose, ref, v_cmd, kw.get("lookahead", C.LOOKAHEAD))

    def check_feasible(self, s, path: Path) -> None:
        where = s.source or s.name
        v_ref = float(path.speed.max())
        if v_ref > self.v_lim[1] + 1e-9:
            raise WmbenchError(f"{where}: the path's own speed reaches {v_ref:.3g} m/s, above "
                               f"the actuator limit {self.v_lim[1]:g} m/s: infeasible")
        w_lo, w_hi = self.w_lim
        # each turning direction against its own limit: at the commanded speed (the pursuit
        # and Stanley trackers) and at the path's own timing (the time-indexed ones)
        for what, w in ((f"at {s.speed:g} m/s the path's tightest bend",
                         path.curvature * s.speed), ("the path's own yaw rate", path.omega)):
            left, right = float(max(w.max(), 0.0)), float(max(-w.min(), 0.0))
            if left > w_hi + 1e-9 or right > -w_lo + 1e-9:
                need, lim, side = (left, w_hi, "left") if left > w_hi + 1e-9 else \
                    (right, -w_lo, "right")
                raise WmbenchError(f"{where}: {what} needs {need:.3g} rad/s turning {side}, "
                                   f"beyond the turn-rate limit {lim:g} rad/s: infeasible")
        landmarks_in_range(s, self.reference_xy(path))


def landmarks_in_range(s, xy: np.ndarray) -> None:
    """Reject a map whose landmarks are all beyond the sensing range of the reference."""
    d = np.linalg.norm(xy[0][:, None, :] - s.landmark_xy[None], axis=-1)
    if not (d <= s.sensor_range).any():
        raise WmbenchError(f"{s.source or s.name}: no landmark is within the sensing range "
                           f"({s.sensor_range:g} m) of any point of the path")


def make(params: dict[str, Any], limits: dict[str, Any], where: str, pair) -> Unicycle:
    """The unicycle of a scenario: no parameters, its limits from ``[limits]``."""
    known(params, (), f"{where} [plant] (unicycle)")
    v_lim = pair(f"{where}: limits.v", limits.get("v", list(V_LIMITS)), 0.0)
    w_lim = pair(f"{where}: limits.omega", limits.get("omega", list(OMEGA_LIMITS)))
    if v_lim[1] <= 0 or not w_lim[0] < 0 < w_lim[1]:
        raise WmbenchError(f"{where}: limits must allow driving forward and turning both ways")
    return Unicycle(v_lim, w_lim)
