"""Dead reckoning and the EKF of the car (the kinematic bicycle, wmbench.sim.plants.bicycle).

Both integrate the encoders' (v, delta) with the car's own exact-arc step (yaw rate
omega = v tan(delta) / L). The EKF's motion Jacobian F = d x' / d x is the identity plus
the heading column (-dy, dx, 0) of the step's displacement (dx, dy); its process noise
is the encoders' noise mapped through G = d x' / d (v, delta), the exact arc's (its
heading row: tan(delta) dt / L and v dt / (L cos^2 delta); its position rows through
the arc's chord v dt sinc(h) at angle theta + h, h = omega dt / 2):

Q = sig_v^2 g_v g_v^T + sig_delta^2 g_d g_d^T + diag(1e-8, 1e-8, 1e-6), P0 = diag(0.05,
0.05, 0.02) as the unicycle's; the range-bearing update is the unicycle's
(wmbench.observers.rangebearing). A car with a yaw-rate gyro (``proprio = "gyro"``) integrates the gyro's omega instead (its
input Jacobian: d h / d omega = dt / 2). Reached through ``dr``/``ekf`` (wmbench.observers
.analytic) when ``ctx.plant`` is a bicycle. Batched, functional, numpy only.
"""

from __future__ import annotations

import numpy as np

from wmbench.observers.protocol import ObserverContext, State
from wmbench.observers.rangebearing import range_bearing_update
from wmbench.sim.plants.bicycle import arc_step

P0 = np.diag([0.05, 0.05, 0.02])


def _omega(state: State, u_odo: np.ndarray) -> np.ndarray:
    """The yaw rate: the gyro's (``gyro`` runs), else v tan(delta) / L of the encoders."""
    gyro = state["gyro"] > 0.5
    tan = np.tan(np.where(gyro, 0.0, u_odo[:, 1]))
    return np.where(gyro, u_odo[:, 1], u_odo[:, 0] * tan / state["L"])


class BicycleDR:
    """Integrate the encoders with the car's step; ignores measurements."""

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        B = pose0.shape[0]
        return {"pose": np.array(pose0, dtype=float), "dt": np.full(B, ctx.dt),
                "L": np.full(B, ctx.plant.wheelbase), "gyro": np.full(B, float(ctx.plant.gyro))}

    def step(self, state, u_odo, z, mask):
        pose = arc_step(state["pose"], u_odo[:, 0], _omega(state, u_odo), state["dt"])
        return {**state, "pose": pose}, pose


class BicycleEKF:
    """The car's EKF (module docstring). State: pose (B, 3), P (B, 3, 3), sv2 and sd2
    (B,) the nominal variances of its two inputs (the gyro's sig_w^2 in sd2 for a car with
    a gyro), R (B, 2), landmarks (B, K, 2), dt, L, gyro (B,)."""

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        b = pose0.shape[0]
        return {
            "pose": np.array(pose0, dtype=float),
            "P": np.broadcast_to(P0, (b, 3, 3)).copy(),
            "sv2": ctx.told("sig_v") ** 2,
            "sd2": ctx.told("sig_w" if ctx.plant.gyro else "sig_delta") ** 2,
            "R": np.stack([ctx.sig_r**2, ctx.sig_b**2], axis=-1),
            "landmarks": np.broadcast_to(ctx.landmarks, (b, *ctx.landmarks.shape)).copy(),
            "dt": np.full(b, ctx.dt), "L": np.full(b, ctx.plant.wheelbase),
            "gyro": np.full(b, float(ctx.plant.gyro)),
        }

    @staticmethod
    def jacobians(state: State, u_odo: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray]:
        """(x' (B, 3), F (B, 3, 3), G (B, 3, 2)) of the motion model at the state's pose."""
        pose, dt, L = state["pose"], state["dt"], state["L"]
        v, d = u_odo[:, 0], u_odo[:, 1]
        gyro = state["gyro"] > 0.5
        omega = _omega(state, u_odo)
        d = np.where(gyro, 0.0, d)  # the steering angle (none on a gyro car)
        new = arc_step(pose, v, omega, dt)
        dx, dy = new[:, 0] - pose[:, 0], new[:, 1] - pose[:, 1]
        B = pose.shape[0]
        F = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
        F[:, 0, 2], F[:, 1, 2] = -dy, dx
        G = np.zeros((B, 3, 2))
        # x' = x + v dt (cos, sin)(theta + h) sinc(h), h = omega dt / 2
        h = 0.5 * omega * dt
        sinc = np.sinc(h / np.pi)
        small = np.abs(h) < 1e-4
        hs = np.where(small, 1.0, h)
        dsinc = np.where(small, -h / 3.0, (hs * np.cos(hs) - np.sin(hs)) / (hs * hs))
        c, s = np.cos(pose[:, 2] + h), np.sin(pose[:, 2] + h)
        dxh, dyh = v * dt * (c * dsinc - s * sinc), v * dt * (s * dsinc + c * sinc)
        # dh/dv and dh/d(second input): the encoders' delta, or the gyro's omega
        h_v = np.where(gyro, 0.0, 0.5 * np.tan(d) / L * dt)
        h_d = np.where(gyro, 0.5 * dt, 0.5 * v * dt / (L * np.cos(d) ** 2))
        G[:, 0, 0] = dt * c * sinc + dxh * h_v
        G[:, 1, 0] = dt * s * sinc + dyh * h_v
        G[:, 2, 0] = 2.0 * h_v
        G[:, 0, 1], G[:, 1, 1], G[:, 2, 1] = dxh * h_d, dyh * h_d, 2.0 * h_d
        return new, F, G

    @classmethod
    def predict(cls, state: State, u_odo: np.ndarray) -> State:
        """P' = F P F^T + G diag(sig_v^2, sig_delta^2) G^T + diag(1e-8, 1e-8, 1e-6),
        written out element by element (P stays exactly symmetric)."""
        new, F, G = cls.jacobians(state, u_odo)
        P = state["P"]
        a, b = F[:, 0, 2], F[:, 1, 2]
        p02, p12, p22 = P[:, 0, 2], P[:, 1, 2], P[:, 2, 2]
        sv2, sd2 = state["sv2"], state["sd2"]
        gv, gd = G[..., 0], G[..., 1]
        Q = sv2[:, None, None] * (gv[:, :, None] * gv[:, None, :]) + \
            sd2[:, None, None] * (gd[:, :, None] * gd[:, None, :])
        Pn = np.empty_like(P)
        Pn[:, 0, 0] = P[:, 0, 0] + a * (2.0 * p02 + a * p22) + Q[:, 0, 0] + 1e-8
        Pn[:, 1, 1] = P[:, 1, 1] + b * (2.0 * p12 + b * p22) + Q[:, 1, 1] + 1e-8
        Pn[:, 0, 1] = Pn[:, 1, 0] = P[:, 0, 1] + a * p12 + b * (p02 + a * p22) + Q[:, 0, 1]
        Pn[:, 0, 2] = Pn[:, 2, 0] = p02 + a * p22 + Q[:, 0, 2]
        Pn[:, 1, 2] = Pn[:, 2, 1] = p12 + b * p22 + Q[:, 1, 2]
        Pn[:, 2, 2] = p22 + Q[:, 2, 2] + 1e-6
        return {**state, "pose": new, "P": Pn}

    update = staticmethod(range_bearing_update)

    def step(self, state, u_odo, z, mask):
        state = self.update(self.predict(state, u_odo), z, mask)
        return state, state["pose"]

    def step_nis(self, state, u_odo, z, mask):
        """``step`` and, per run, the NIS of its measurements (B,) with its degrees of
        freedom (B,): 2 per observed landmark."""
        nis = np.zeros(state["pose"].shape[0])
        state = self.update(self.predict(state, u_odo), z, mask, nis)
        return state, state["pose"], nis, 2 * np.count_nonzero(mask, axis=1)
