"""Orchestration: configs -> artifact units -> batched computation -> store.

``base`` defines units, settings and the reporter; ``logs`` the expert
trajectory logs; ``evals`` replay and closed loop. Each ``ensure_*`` reads the
cached units, computes all missing ones together in one batched pass and
writes one artifact per unit.
"""

from wmbench.runs.base import (
    SILENT,
    EpisodeSettings,
    Reporter,
    Unit,
    UnitStatus,
    check_seeds,
    dedupe,
    plan,
)
from wmbench.runs.evals import closedloop_unit, ensure_closedloop, ensure_replay, replay_unit
from wmbench.runs.logs import LogArrays, ensure_trajectories, load_logs, trajectory_unit

__all__ = [
    "SILENT", "EpisodeSettings", "LogArrays", "Reporter", "Unit", "UnitStatus", "check_seeds",
    "closedloop_unit", "dedupe", "ensure_closedloop", "ensure_replay", "ensure_trajectories",
    "load_logs", "plan", "replay_unit", "trajectory_unit",
]
