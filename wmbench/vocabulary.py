"""The shared vocabulary: every name a config, a command or a column can hold, once.

Each tuple is the set of values one setting accepts; every module that checks,
completes or lists such a value imports it from here, so a new controller or
rollout mode is added in one place. Nothing here imports anything from wmbench.
"""

from __future__ import annotations

# Episode timing conventions (docs/study.md, "Timing"): when the state a controller and an
# observer see is taken relative to the plant's step.
TIMINGS = ("paper", "causal")

# The robots a scenario's [plant] table may name (wmbench.sim.plants), the default first.
PLANTS = ("unicycle", "bicycle", "quadrotor2d")

# Controllers a scenario or --controller may name (wmbench.sim.controllers and each
# plant's own).
CONTROLLERS = ("pure_pursuit", "pure_pursuit_time", "kanayama", "stanley", "cascade")
# The controller of policy-coupled rollouts (its reference point advances with time).
POLICY_CONTROLLER = "pure_pursuit_time"
# How a time-parameterized controller's reference point advances: at the commanded speed
# along the path ("speed") or by the path's own parameter ("path"). Not an episode timing.
REFERENCE_TIMINGS = ("speed", "path")
# What a controller does at the end of its path: come around again or stop.
PATH_ENDS = ("wrap", "stop")

# Rollout modes (docs/rollouts.md): forks fed the logged odometry, or coupled to a policy.
MODES = ("measured", "policy")

# Reference path families of a scenario's [path] table (wmbench.sim.reference).
PATH_FAMILIES = ("figure8", "circle", "ellipse", "racetrack", "waypoints")
# Cross-track distance conventions: to the polyline, or to the nearest vertex.
CROSS_TRACK = ("polyline", "vertex")
# Outage phase conventions of the sensing schedule (wmbench.sim.noise).
OUTAGES = ("paper", "wrapped")

# Learned residual models (configs/models.toml): architectures and their anchors.
ARCHS = ("gru", "ssm")
ANCHORS = ("dr", "ekf")


def k_label(k: int | None) -> str:
    """The text of a measurement-update interval: 'inf' for None (no measurements)."""
    return "inf" if k is None else str(int(k))


def k_sort_key(label: str) -> float:
    """Order update-interval labels numerically ('1' < '5' < '20' < 'inf')."""
    return float("inf") if label == "inf" else float(label)
