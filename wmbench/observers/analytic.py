"""Dead reckoning and the EKF (docs/study.md: Observers), batched and functional.

``dr`` and ``ekf`` run on every plant: on the unicycle they are the code below; on
another plant (``ctx.plant``) ``init`` picks that plant's own (wmbench.observers.bicycle,
wmbench.observers.quadrotor2d), and ``step`` runs it. The plant's ``version`` (in every
key of its scenario) covers those.
"""

from __future__ import annotations

import numpy as np

from wmbench.observers.protocol import ObserverContext, State
from wmbench.observers.rangebearing import range_bearing_update
from wmbench.sim.geometry import unicycle_step
from wmbench.vocabulary import PLANTS

P0 = np.diag([0.05, 0.05, 0.02])


def plant_observer(kind: str, which: str):
    """The DR (``which="dr"``) or EKF of a plant other than the unicycle (None for it)."""
    if kind == "bicycle":
        from wmbench.observers.bicycle import BicycleDR, BicycleEKF

        return BicycleDR() if which == "dr" else BicycleEKF()
    if kind == "quadrotor2d":
        from wmbench.observers.quadrotor2d import QuadrotorDR, QuadrotorEKF

        return QuadrotorDR() if which == "dr" else QuadrotorEKF()
    return None


class DeadReckoning:
    """Integrate odometry with the unicycle step (another plant's proprioception with
    its own step); ignores measurements."""

    name = "dr"
    version = 1  # bump when the numbers could change
    reads_measurements = False  # a closed loop need not sense for it
    plants = PLANTS

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        self._impl = plant_observer(ctx.plant.kind, "dr")
        if self._impl is not None:
            return self._impl.init(pose0, ctx)
        return {"pose": np.array(pose0, dtype=float), "dt": np.full(pose0.shape[0], ctx.dt)}

    def step(self, state, u_odo, z, mask):
        if getattr(self, "_impl", None) is not None:
            return self._impl.step(state, u_odo, z, mask)
        pose = unicycle_step(state["pose"], u_odo[:, 0], u_odo[:, 1], state["dt"])
        return {**state, "pose": pose}, pose


class EKF:
    """Unicycle EKF with sequential range-bearing updates, one per observed landmark.

    Q = diag((sig_v dt)^2, (sig_v dt)^2, (sig_w dt)^2 + 1e-6), R = diag(sig_r^2, sig_b^2)
    from the condition's nominal sigmas; P0 = diag(0.05, 0.05, 0.02).
    State: pose (B, 3), P (B, 3, 3), Q (B, 3), R (B, 2), landmarks (B, K, 2).
    """

    name = "ekf"
    version = 2  # bump when the numbers could change (2: closed-form, all-runs update)
    plants = PLANTS

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        self._impl = plant_observer(ctx.plant.kind, "ekf")
        if self._impl is not None:
            return self._impl.init(pose0, ctx)
        b = pose0.shape[0]
        qv, qw = (ctx.sig_v * ctx.dt) ** 2, (ctx.sig_w * ctx.dt) ** 2 + 1e-6
        return {
            "pose": np.array(pose0, dtype=float),
            "P": np.broadcast_to(P0, (b, 3, 3)).copy(),
            "Q": np.stack([qv, qv, qw], axis=-1),
            "R": np.stack([ctx.sig_r**2, ctx.sig_b**2], axis=-1),
            "landmarks": np.broadcast_to(ctx.landmarks, (b, *ctx.landmarks.shape)).copy(),
            "dt": np.full(b, ctx.dt),
        }

    @staticmethod
    def predict(state: State, u_odo: np.ndarray) -> State:
        """Motion update: P' = F P F^T + Q with F = I + u e_theta^T, u = (-v sin, v cos, 0) dt,
        written out element by element (P stays exactly symmetric)."""
        pose, P = state["pose"], state["P"]
        dt = state["dt"]
        v, th = u_odo[:, 0], pose[:, 2]
        new_pose = unicycle_step(pose, v, u_odo[:, 1], dt)
        a, b = -v * np.sin(th) * dt, v * np.cos(th) * dt
        p02, p12, p22 = P[:, 0, 2], P[:, 1, 2], P[:, 2, 2]
        Q = state["Q"]
        Pn = np.empty_like(P)
        Pn[:, 0, 0] = P[:, 0, 0] + a * (2.0 * p02 + a * p22) + Q[:, 0]
        Pn[:, 1, 1] = P[:, 1, 1] + b * (2.0 * p12 + b * p22) + Q[:, 1]
        Pn[:, 0, 1] = Pn[:, 1, 0] = P[:, 0, 1] + a * p12 + b * (p02 + a * p22)
        Pn[:, 0, 2] = Pn[:, 2, 0] = p02 + a * p22
        Pn[:, 1, 2] = Pn[:, 2, 1] = p12 + b * p22
        Pn[:, 2, 2] = p22 + Q[:, 2]
        return {**state, "pose": new_pose, "P": Pn}

    update = staticmethod(range_bearing_update)

    def step(self, state, u_odo, z, mask):
        if getattr(self, "_impl", None) is not None:
            return self._impl.step(state, u_odo, z, mask)
        state = self.update(self.predict(state, u_odo), z, mask)
        return state, state["pose"]

    def step_nis(self, state, u_odo, z, mask):
        """``step`` and, per run, the NIS of its measurements (B,) with its degrees of
        freedom (B,): 2 per observed landmark (0 and NIS 0 without any)."""
        if getattr(self, "_impl", None) is not None:
            return self._impl.step_nis(state, u_odo, z, mask)
        nis = np.zeros(state["pose"].shape[0])
        state = self.update(self.predict(state, u_odo), z, mask, nis)
        return state, state["pose"], nis, 2 * np.count_nonzero(mask, axis=1)
