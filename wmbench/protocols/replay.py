"""Replay: run an observer over logged odometry and measurements (docs/study.md: Offline protocols and closed loop)."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from wmbench.observers.protocol import Observer, ObserverContext, State, take_state


def run_observer(obs: Observer, pose0: np.ndarray, ctx: ObserverContext, u_odo: np.ndarray,
                 z: np.ndarray, mask: np.ndarray, keep_after: Iterable[int] = (),
                 progress: Callable[[int], None] | None = None
                 ) -> tuple[np.ndarray, dict[int, State]]:
    """Step ``obs`` over a log. pose0 (B, n); u_odo (B, T, p); z (B, T, C, 2); mask (B, T, C)
    (the plant's layout: the unicycle's n = 3, p = 2, C = K landmarks).

    Returns the estimates (B, T, n) and the observer state right after each step in
    ``keep_after`` (a fork point: the state that has processed step t).
    """
    B, T = u_odo.shape[:2]
    state = obs.init(pose0, ctx)
    est = np.empty((B, T, pose0.shape[1]))
    keep = set(int(t) for t in keep_after)
    saved: dict[int, State] = {}
    all_runs = np.arange(B)
    for k in range(T):
        state, est[:, k] = obs.step(state, u_odo[:, k], z[:, k], mask[:, k])
        if k in keep:
            saved[k] = take_state(state, all_runs)
        if progress is not None:
            progress(k)
    return est, saved


def run_observer_nis(obs: Observer, pose0: np.ndarray, ctx: ObserverContext,
                     u_odo: np.ndarray, z: np.ndarray, mask: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """``run_observer`` and, for an observer with ``step_nis`` (an EKF: its normalized
    innovation squared per step), NIS and its degrees of freedom (B, T) each; None, None
    for an observer without it."""
    step_nis = getattr(obs, "step_nis", None)
    if step_nis is None:
        est, _ = run_observer(obs, pose0, ctx, u_odo, z, mask)
        return est, None, None
    B, T = u_odo.shape[:2]
    state = obs.init(pose0, ctx)
    est, nis, dof = np.empty((B, T, 3)), np.empty((B, T)), np.empty((B, T), dtype=np.int64)
    for k in range(T):
        state, est[:, k], nis[:, k], dof[:, k] = step_nis(state, u_odo[:, k], z[:, k],
                                                          mask[:, k])
    return est, nis, dof
