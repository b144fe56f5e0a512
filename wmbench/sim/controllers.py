"""Path-tracking controllers, functional and batched (SPEC section 2).

Each controller has ``init(B) -> state`` and ``act(state, pose (B, 3), k) ->
(state, u (B, 2))``; the pose is whatever the controller is allowed to see (the
estimate in closed loop, the true pose only for the expert). Commands are
clipped by the caller, before they reach the plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmbench.sim.geometry import DT, wrap
from wmbench.sim.reference import Path

LOOKAHEAD = 0.8  # m
KANAYAMA_GAINS = (1.5, 6.0, 3.0)  # Kx, Ky, Kth

CONTROLLERS = ("pure_pursuit", "pure_pursuit_time", "kanayama")


def steer(pose: np.ndarray, goal: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pure-pursuit steering toward goal (B, 2) from pose (B, 3) at speed v (B,): u (B, 2)."""
    alpha = wrap(np.arctan2(goal[:, 1] - pose[:, 1], goal[:, 0] - pose[:, 0]) - pose[:, 2])
    return np.stack([v, v * 2.0 * np.sin(alpha) / LOOKAHEAD], axis=-1)


@dataclass(frozen=True)
class PurePursuit:
    """Stateful pure pursuit: a progress index that only moves forward (wrapping on the lap)."""

    path: Path
    v_cmd: np.ndarray  # (B,)

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return {"idx": np.zeros(batch, dtype=np.int64)}

    def act(self, state, pose, k):
        idx = state["idx"].copy()
        b = np.arange(idx.shape[0])
        # Advance while the indexed point is closer than Ld; at most one lap per step.
        for _ in range(self.path.n):
            near = np.hypot(*(self.path.xy[b, idx] - pose[:, :2]).T) < LOOKAHEAD
            if not near.any():
                break
            idx = np.where(near, (idx + 1) % self.path.n, idx)
        return {"idx": idx}, steer(pose, self.path.xy[b, idx], self.v_cmd)


@dataclass(frozen=True)
class TimeIndexedPurePursuit:
    """Goal at arc length s_k + Ld with s_k = v_cmd k dt: independent of the estimate."""

    path: Path
    v_cmd: np.ndarray  # (B,)
    n_steps: int

    def goals(self) -> np.ndarray:
        """(B, T, 2) goal point per step."""
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * DT + LOOKAHEAD
        return self.path.at_arc(s)[0]

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return {"goals": self.goals()}

    def act(self, state, pose, k):
        return state, steer(pose, state["goals"][:, k], self.v_cmd)


@dataclass(frozen=True)
class Kanayama:
    """Kanayama posture controller on the time-indexed reference pose s_k = v_cmd k dt."""

    path: Path
    v_cmd: np.ndarray  # (B,)
    n_steps: int

    def init(self, batch: int) -> dict[str, np.ndarray]:
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * DT
        p, th, kappa = self.path.at_arc(s)
        return {"ref": np.concatenate([p, th[..., None]], axis=-1), "kappa": kappa}

    def act(self, state, pose, k):
        kx, ky, kth = KANAYAMA_GAINS
        ref = state["ref"][:, k]
        dx, dy = ref[:, 0] - pose[:, 0], ref[:, 1] - pose[:, 1]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        eth = wrap(ref[:, 2] - pose[:, 2])
        v_ref = self.v_cmd
        w_ref = v_ref * state["kappa"][:, k]
        v = v_ref * np.cos(eth) + kx * ex
        w = w_ref + v_ref * (ky * ey + kth * np.sin(eth))
        return state, np.stack([v, w], axis=-1)


def make_controller(name: str, path: Path, v_cmd: np.ndarray, n_steps: int):
    """Controller by name (see CONTROLLERS)."""
    if name == "pure_pursuit":
        return PurePursuit(path, v_cmd)
    if name == "pure_pursuit_time":
        return TimeIndexedPurePursuit(path, v_cmd, n_steps)
    if name == "kanayama":
        return Kanayama(path, v_cmd, n_steps)
    raise ValueError(f"unknown controller {name!r}")
