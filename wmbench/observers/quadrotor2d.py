"""Dead reckoning and the EKF of the planar quadrotor (wmbench.sim.plants.quadrotor2d).

Both are strapdown integrations of the IMU (fx, fz) m/s^2 body-frame specific force and
omega_m rad/s: with theta_m = theta + omega_m dt / 2 and the world acceleration

    a = (fx cos theta_m - fz sin theta_m, fx sin theta_m + fz cos theta_m - g),

p' = p + v dt + a dt^2 / 2, v' = v + a dt, theta' = theta + omega_m dt, omega' = omega_m.
The EKF propagates P' = F P F^T + G diag(sig_acc^2, sig_acc^2, sig_gyro^2) G^T (+ 1e-9 I)
with F = d x' / d x and G = d x' / d (fx, fz, omega_m) of that step, and updates with each
position fix (H = [I_2 0], R = sig_fix^2 I_2; the landmark channels are not used).
Reached through ``dr``/``ekf`` (wmbench.observers.analytic) when ``ctx.plant`` is a
quadrotor2d. Batched, functional, numpy only.
"""

from __future__ import annotations

import numpy as np

from wmbench.observers.protocol import ObserverContext, State
from wmbench.sim.geometry import wrap

G_ACC = 9.81
P0 = np.diag([0.05, 0.05, 0.02, 0.05, 0.05, 0.05])


def strapdown(pose: np.ndarray, imu: np.ndarray, dt: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x' (B, 6), a (B, 2) the world acceleration, da/dtheta (B, 2)) of one IMU step."""
    fx, fz, w = imu[:, 0], imu[:, 1], imu[:, 2]
    th = pose[:, 2] + 0.5 * w * dt
    c, s = np.cos(th), np.sin(th)
    a = np.stack([fx * c - fz * s, fx * s + fz * c - G_ACC], axis=-1)
    da = np.stack([-fx * s - fz * c, fx * c - fz * s], axis=-1)
    new = np.empty_like(pose)
    dt2 = dt[:, None]
    new[:, :2] = pose[:, :2] + pose[:, 3:5] * dt2 + 0.5 * a * dt2 * dt2
    new[:, 3:5] = pose[:, 3:5] + a * dt2
    new[:, 2] = wrap(pose[:, 2] + w * dt)
    new[:, 5] = w
    return new, a, da


class QuadrotorDR:
    """Strapdown integration of the IMU; ignores the fixes."""

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        return {"pose": np.array(pose0, dtype=float), "dt": np.full(pose0.shape[0], ctx.dt)}

    def step(self, state, u_odo, z, mask):
        pose = strapdown(state["pose"], u_odo, state["dt"])[0]
        return {**state, "pose": pose}, pose


class QuadrotorEKF:
    """The quadrotor's IMU-driven EKF with position-fix updates (module docstring)."""

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        b = pose0.shape[0]
        return {"pose": np.array(pose0, dtype=float),
                "P": np.broadcast_to(P0, (b, 6, 6)).copy(),
                "sa2": ctx.told("sig_acc") ** 2, "sg2": ctx.told("sig_gyro") ** 2,
                "rf": ctx.told("sig_fix") ** 2, "dt": np.full(b, ctx.dt)}

    @staticmethod
    def jacobians(state: State, imu: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                           np.ndarray]:
        """(x' (B, 6), F (B, 6, 6), G (B, 6, 3)) of the strapdown step."""
        pose, dt = state["pose"], state["dt"]
        new, a, da = strapdown(pose, imu, dt)
        B = pose.shape[0]
        d1, d2 = dt, 0.5 * dt * dt
        F = np.zeros((B, 6, 6))
        for i in range(5):
            F[:, i, i] = 1.0
        F[:, 0, 3] = F[:, 1, 4] = d1
        F[:, 0, 2], F[:, 1, 2] = d2 * da[:, 0], d2 * da[:, 1]
        F[:, 3, 2], F[:, 4, 2] = d1 * da[:, 0], d1 * da[:, 1]
        th = pose[:, 2] + 0.5 * imu[:, 2] * dt
        c, s = np.cos(th), np.sin(th)
        Gm = np.zeros((B, 6, 3))
        dfx, dfz, dw = np.stack([c, s], -1), np.stack([-s, c], -1), 0.5 * dt[:, None] * da
        for j, dd in enumerate((dfx, dfz, dw)):
            Gm[:, 0:2, j] = d2[:, None] * dd
            Gm[:, 3:5, j] = d1[:, None] * dd
        Gm[:, 2, 2], Gm[:, 5, 2] = dt, 1.0
        return new, F, Gm

    @classmethod
    def predict(cls, state: State, imu: np.ndarray) -> State:
        new, F, Gm = cls.jacobians(state, imu)
        S = np.stack([state["sa2"], state["sa2"], state["sg2"]], -1)  # (B, 3)
        P = F @ state["P"] @ F.transpose(0, 2, 1) + (Gm * S[:, None, :]) @ Gm.transpose(0, 2, 1)
        P = 0.5 * (P + P.transpose(0, 2, 1)) + 1e-9 * np.eye(6)
        return {**state, "pose": new, "P": P}

    @staticmethod
    def update(state: State, z: np.ndarray, mask: np.ndarray,
               nis: np.ndarray | None = None) -> State:
        """The position-fix update of the runs whose fix channel (0) is observed."""
        pose, P = state["pose"].copy(), state["P"].copy()
        r = np.flatnonzero(mask[:, 0])
        if r.size:
            Pr = P[r]
            s00 = Pr[:, 0, 0] + state["rf"][r]
            s11 = Pr[:, 1, 1] + state["rf"][r]
            s01 = Pr[:, 0, 1]
            det = s00 * s11 - s01 * s01
            inv = np.stack([np.stack([s11, -s01], -1), np.stack([-s01, s00], -1)], -2) \
                / det[:, None, None]
            K = Pr[:, :, :2] @ inv  # (n, 6, 2)
            e = z[r, 0] - pose[r, :2]
            pose[r] += np.einsum("nij,nj->ni", K, e)
            pose[r, 2] = wrap(pose[r, 2])
            Pn = Pr - K @ Pr[:, :2, :]
            P[r] = 0.5 * (Pn + Pn.transpose(0, 2, 1))
            if nis is not None:
                nis[r] += np.einsum("ni,nij,nj->n", e, inv, e)
        return {**state, "pose": pose, "P": P}

    def step(self, state, u_odo, z, mask):
        state = self.update(self.predict(state, u_odo), z, mask)
        return state, state["pose"]

    def step_nis(self, state, u_odo, z, mask):
        """``step`` and, per run, the NIS of its fix (B,) with its degrees of freedom
        (B,): 2 with a fix, else 0."""
        nis = np.zeros(state["pose"].shape[0])
        state = self.update(self.predict(state, u_odo), z, mask, nis)
        return state, state["pose"], nis, 2 * mask[:, 0].astype(np.int64)
