"""Per-run metrics of replay and closed loop (docs/study.md: Offline protocols and closed loop). Units in the names."""

from __future__ import annotations

from typing import Any

import numpy as np

from wmbench.sim.crosstrack import cross_track
from wmbench.sim.geometry import wrap
from wmbench.sim.reference import Path

RECOVERY_TUBE = 0.25  # m
DIVERGENCE_CT = 1.0  # m


def estimate_errors(est: np.ndarray, target: np.ndarray) -> dict[str, np.ndarray]:
    """Position and heading RMSE over steps. est, target (B, T, n) -> each (B,): the
    plant's first two components are its position, the third its heading (attitude)."""
    dx, dy = est[..., 0] - target[..., 0], est[..., 1] - target[..., 1]
    pos = np.sqrt(dx * dx + dy * dy)  # np.linalg.norm(..., axis=-1), bit for bit
    head = wrap(est[..., 2] - target[..., 2])
    return {"pos_rmse_m": np.sqrt((pos**2).mean(-1)),
            "head_rmse_rad": np.sqrt((head**2).mean(-1))}


def recovery_times(ct: np.ndarray, outage: np.ndarray, dt: float) -> np.ndarray:
    """Mean time (s) after each outage ends until cross-track is back within the tube.

    ct, outage: (B, T). An outage still unrecovered at the episode end counts the
    time to the end (censored). NaN for runs with no outage that ends in the episode.
    """
    B, T = ct.shape
    idx = np.arange(T)
    ok_at = np.where(ct <= RECOVERY_TUBE, idx, T)
    next_ok = np.minimum.accumulate(ok_at[:, ::-1], axis=1)[:, ::-1]  # first ok index >= k
    ends = np.zeros_like(outage)
    ends[:, 1:] = outage[:, :-1] & ~outage[:, 1:]
    wait = (next_ok - idx) * dt
    n = ends.sum(1)
    total = np.where(ends, wait, 0.0).sum(1)
    return np.where(n > 0, total / np.maximum(n, 1), np.nan)


def path_cross_track(path: Path, p: np.ndarray, kind: str) -> np.ndarray:
    """Cross-track (B, T) m of points p (B, T, 2): ``vertex`` (nearest path sample) or
    ``polyline`` (exact, closed when the path's samples close on themselves)."""
    return cross_track(path.xy, p, closed=path.closed, kind=kind)


def closedloop_metrics(path: Path, target: np.ndarray, est: np.ndarray, u_cmd: np.ndarray,
                       outage: np.ndarray, cross_track_kind: str, dt: float,
                       plant: Any = None, timing: str = "paper",
                       dead: np.ndarray | None = None
                       ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per-run closed-loop metrics and the per-step tracking error (B, T) m.

    The tracking error is the plant's (``Plant.tracking_error``: the cross-track of a
    path-following robot, the distance to the step's reference point of the quadrotor),
    measured at the scored true state of each step (target); ``effort_rad2_s2`` its
    mean squared turn rate (``Plant.effort``). A plant that can crash (``dead`` (B, T):
    crashed before the step) counts every step after its crash as diverged and adds
    ``crashed`` (1 or 0) and ``crash_s`` (when, NaN without a crash).
    """
    from wmbench.sim.plants import UNICYCLE

    plant = plant or UNICYCLE
    ct = plant.tracking_error(path, target[..., :2], cross_track_kind, timing)
    metrics = {
        "ct_rmse_m": np.sqrt((ct**2).mean(-1)),
        "ct_max_m": ct.max(-1),
        "effort_rad2_s2": plant.effort(u_cmd, target),
        "recovery_s": recovery_times(ct, outage, dt),
        "diverged_frac": plant.divergence(ct, dead, DIVERGENCE_CT).mean(-1),
        **estimate_errors(est, target),
    }
    if plant.can_crash and dead is not None:
        hit = dead.any(-1)
        metrics["crashed"] = hit.astype(float)
        metrics["crash_s"] = np.where(hit, np.argmax(dead, axis=-1) * dt, np.nan)
    return metrics, ct
