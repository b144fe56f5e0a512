"""Path-tracking controllers, functional and batched (docs/study.md: Controllers).

Each controller has ``init(B) -> state`` and ``act(state, pose (B, 3), k) ->
(state, u (B, 2))``; the pose is whatever the controller is allowed to see (the
estimate in closed loop, the true pose only for the expert). Commands are
clipped by the caller, before they reach the plant.

Two conventions per controller, chosen by keyword (``make_controller(...,
**params)``); the defaults are this benchmark's, unchanged:

* pure pursuit ``end``: ``"wrap"`` (default) the progress index wraps modulo N,
  ``"stop"`` (the paper authors') it stops at the last sample and the robot then
  keeps steering toward that final point (circling it) until the episode ends.
* time-indexed pure pursuit and Kanayama ``timing``: ``"speed"`` (default) the
  reference runs along the closed lap at the commanded speed, s_k = v_cmd k dt;
  ``"path"`` (the authors') it is the path's own sample kk = min(k, N-1), moving
  at the path's speed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np

from wmbench.sim.geometry import DT, wrap
from wmbench.sim.reference import Path
from wmbench.vocabulary import CONTROLLERS, REFERENCE_TIMINGS
from wmbench.vocabulary import PATH_ENDS as ENDS

LOOKAHEAD = 0.8  # m
KANAYAMA_GAINS = (1.5, 6.0, 3.0)  # Kx, Ky, Kth



def steer(pose: np.ndarray, goal: np.ndarray, v: np.ndarray,
          lookahead: float = LOOKAHEAD) -> np.ndarray:
    """Pure-pursuit steering toward goal (B, 2) from pose (B, 3) at speed v (B,): u (B, 2)."""
    return _steer_xy(pose, goal[:, 0], goal[:, 1], v, lookahead)


def _steer_xy(pose: np.ndarray, gx: np.ndarray, gy: np.ndarray, v: np.ndarray,
              lookahead: float) -> np.ndarray:
    """``steer`` toward the goal (gx, gy), each (B,)."""
    alpha = wrap(np.arctan2(gy - pose[:, 1], gx - pose[:, 0]) - pose[:, 2])
    u = np.empty((len(alpha), 2))
    u[:, 0] = v
    np.divide(v * 2.0 * np.sin(alpha), lookahead, out=u[:, 1])
    return u


def _check(name: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")


def _check_positive(name: str, value) -> None:
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class PurePursuit:
    """Stateful pure pursuit: a progress index that only moves forward.

    The index advances while its sample is closer than ``lookahead`` to the pose;
    ``end="wrap"`` wraps it modulo N (at most one lap per step), ``end="stop"``
    pins it at N-1, where the robot keeps steering toward the final sample.
    """

    path: Path
    v_cmd: np.ndarray  # (B,)
    lookahead: float = LOOKAHEAD  # m
    end: str = "wrap"

    def __post_init__(self):
        _check_positive("lookahead", self.lookahead)
        _check("end", self.end, ENDS)

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return {"idx": np.zeros(batch, dtype=np.int64)}

    @functools.cached_property
    def _flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path's x and y, run b's sample j at b N + j, and each run's b N."""
        xy = self.path.xy
        return (np.ascontiguousarray(xy[..., 0]).ravel(),
                np.ascontiguousarray(xy[..., 1]).ravel(), np.arange(len(xy)) * self.path.n)

    def act(self, state, pose, k):
        idx = state["idx"].copy()
        n = self.path.n
        px, py, base = self._flat
        stop = self.end == "stop"
        # Advance while the indexed point is closer than Ld; at most one lap per step. Only
        # the runs that advanced are tested again (the others' index and pose are fixed).
        todo = None  # every run, on the first test
        for _ in range(n):
            if todo is None:
                i, f, x, y = idx, base + idx, pose[:, 0], pose[:, 1]
            else:
                i = idx[todo]
                f, x, y = base[todo] + i, pose[todo, 0], pose[todo, 1]
            near = np.hypot(px[f] - x, py[f] - y) < self.lookahead
            if stop:
                near &= i < n - 1
            todo = np.flatnonzero(near) if todo is None else todo[near]
            idx[todo] = idx[todo] + 1 if stop else (idx[todo] + 1) % n
            if not todo.size:
                break
        f = base + idx
        return {"idx": idx}, _steer_xy(pose, px[f], py[f], self.v_cmd, self.lookahead)

    def target_point(self, state, k) -> np.ndarray:
        """(B, 2) the goal point the last ``act`` steered toward (the progress sample)."""
        return self.path.xy[np.arange(state["idx"].shape[0]), state["idx"]]


def _path_goal_index(path: Path, n_steps: int, lookahead: float) -> np.ndarray:
    """(B, n_steps): the first sample j with arc[j] >= arc[kk] + lookahead, kk = min(k, N-1);
    N-1 where none qualifies."""
    arc, n = path.arc, path.n
    target = arc + lookahead  # (B, N), one per kk
    first = np.empty(arc.shape, dtype=np.int64)
    chunk = max(1, 4_000_000 // max(1, arc.size))  # bounds the (B, chunk, N) comparison
    for j0 in range(0, n, chunk):
        # arc is non-decreasing, so the count of samples below the target is the first
        # index at or above it
        first[:, j0 : j0 + chunk] = (arc[:, None, :] < target[:, j0 : j0 + chunk, None]).sum(-1)
    first = np.minimum(first, n - 1)
    kk = np.minimum(np.arange(n_steps), n - 1)
    return first[:, kk]


@dataclass(frozen=True)
class TimeIndexedPurePursuit:
    """Pure pursuit on a goal that depends on the step only, not on the estimate.

    ``timing="speed"``: the goal is at arc s_k + Ld on the closed lap, s_k = v_cmd k dt.
    ``timing="path"``: the goal is the first path sample j with
    arc[j] >= arc[kk] + Ld, kk = min(k, N-1) (N-1 if none).
    """

    path: Path
    v_cmd: np.ndarray  # (B,)
    n_steps: int
    lookahead: float = LOOKAHEAD  # m
    timing: str = "speed"
    dt: float = DT  # s, the step of the speed timing s_k = v_cmd k dt

    def __post_init__(self):
        _check_positive("lookahead", self.lookahead)
        _check("timing", self.timing, REFERENCE_TIMINGS)

    def goal_index(self) -> np.ndarray:
        """(B, T) the path sample each step's goal is (``timing="path"`` only)."""
        if self.timing != "path":
            raise ValueError("goal_index is defined for timing='path' only")
        return _path_goal_index(self.path, self.n_steps, self.lookahead)

    def goals(self) -> np.ndarray:
        """(B, T, 2) goal point per step."""
        if self.timing == "path":
            b = np.arange(self.path.xy.shape[0])[:, None]
            return self.path.xy[b, self.goal_index()]
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * self.dt + self.lookahead
        return self.path.at_arc(s)[0]

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return {"goals": self.goals()}

    def act(self, state, pose, k):
        return state, steer(pose, state["goals"][:, k], self.v_cmd, self.lookahead)

    def target_point(self, state, k) -> np.ndarray:
        """(B, 2) step k's goal point (it does not depend on the pose)."""
        return state["goals"][:, k]


@dataclass(frozen=True)
class Kanayama:
    """Kanayama posture controller on a time-indexed reference pose.

    ``timing="speed"``: reference at arc s_k = v_cmd k dt, v_ref = v_cmd,
    w_ref = v_cmd * curvature. ``timing="path"``: reference (xy[kk], heading[kk]),
    v_ref = speed[kk], w_ref = omega[kk], kk = min(k, N-1).
    """

    path: Path
    v_cmd: np.ndarray  # (B,)
    n_steps: int
    gains: tuple[float, float, float] = KANAYAMA_GAINS  # Kx, Ky, Kth
    timing: str = "speed"
    dt: float = DT  # s, the step of the speed timing

    def __post_init__(self):
        _check("timing", self.timing, REFERENCE_TIMINGS)
        if len(self.gains) != 3 or not np.isfinite(self.gains).all():
            raise ValueError(f"gains must be three finite numbers (Kx, Ky, Kth), "
                             f"got {self.gains!r}")

    def init(self, batch: int) -> dict[str, np.ndarray]:
        if self.timing == "path":
            kk = np.minimum(np.arange(self.n_steps), self.path.n - 1)
            p = self.path
            ref = np.concatenate([p.xy[:, kk], p.heading[:, kk, None]], axis=-1)
            return {"ref": ref, "v_ref": p.speed[:, kk], "w_ref": p.omega[:, kk]}
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * self.dt
        xy, th, kappa = self.path.at_arc(s)
        return {"ref": np.concatenate([xy, th[..., None]], axis=-1), "kappa": kappa}

    def act(self, state, pose, k):
        kx, ky, kth = self.gains
        ref = state["ref"][:, k]
        dx, dy = ref[:, 0] - pose[:, 0], ref[:, 1] - pose[:, 1]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        eth = wrap(ref[:, 2] - pose[:, 2])
        if self.timing == "path":
            v_ref, w_ref = state["v_ref"][:, k], state["w_ref"][:, k]
        else:
            v_ref = self.v_cmd
            w_ref = v_ref * state["kappa"][:, k]
        v = v_ref * np.cos(eth) + kx * ex
        w = w_ref + v_ref * (ky * ey + kth * np.sin(eth))
        return state, np.stack([v, w], axis=-1)

    def target_point(self, state, k) -> np.ndarray:
        """(B, 2) step k's reference position (it does not depend on the pose)."""
        return state["ref"][:, k, :2]


@dataclass(frozen=True)
class Stanley:
    """Stanley tracker (Hoffmann et al. 2007) adapted to the unicycle.

    A forward-only nearest-sample index (searched over ``window`` samples from the
    previous one, ``end`` as for pure pursuit) gives the signed cross-track e
    (positive left of the path direction, measured from the sample's tangent line)
    and the heading error psi = wrap(heading[idx] - theta). The steering angle
    delta = clip(psi + atan2(-gain e, softening + v), +-max_steer) becomes
    omega = v tan(delta) / wheelbase; v = v_cmd. With ``end="stop"`` the robot,
    past the last sample, follows that sample's tangent line.

    Defaults (gain 4, softening 0.5 m/s, wheelbase 0.25 m, max_steer 1.2 rad):
    on a straight line the linearized loop is
    e'' + (v/Lw) e' + v^2 k / (Lw (ks + v)) e = 0, damping ratio
    sqrt((ks + v) / (4 k Lw)) = 0.61 and natural frequency 3.3 rad/s at 1 m/s; the
    heading pole v dt / Lw stays <= 1 per step up to the 2.5 m/s speed limit. The
    law has no curvature feed-forward, so a curve of curvature kappa costs a steady
    offset of about Lw kappa (ks + v) / k = 0.094 kappa m at 1 m/s (the paper
    lemniscate's sharpest bends, kappa 1.6/m: ~0.15 m; 0.14 m measured). A smaller
    wheelbase or a larger gain tracks tighter with the true pose but turns pose noise
    into omega chatter: with these, white pose noise of 0.1 m / 0.05 rad gives a
    cross-track RMS of 0.05-0.09 m and a mean |omega step| of 1.3-1.6 rad/s, against
    Kanayama's 0.03-0.08 m and 0.6-0.9 rad/s (on the families of
    tests/sim/test_controllers.py). max_steer 1.2 rad lets omega reach the 3 rad/s
    actuator limit at any speed above 0.3 m/s.
    """

    path: Path
    v_cmd: np.ndarray  # (B,)
    gain: float = 4.0  # k, cross-track gain (m/s per m)
    softening: float = 0.5  # ks m/s, keeps the cross-track term bounded at low speed
    wheelbase: float = 0.25  # Lw m, the virtual wheelbase turning delta into omega
    max_steer: float = 1.2  # rad
    end: str = "stop"
    window: int = 20  # samples searched ahead of the previous index

    def __post_init__(self):
        for name in ("gain", "wheelbase", "max_steer"):
            _check_positive(name, getattr(self, name))
        if not np.isfinite(self.softening) or self.softening < 0:
            raise ValueError(f"softening must be finite and >= 0, got {self.softening!r}")
        if self.max_steer >= np.pi / 2:
            raise ValueError(f"max_steer must be < pi/2, got {self.max_steer!r}")
        if isinstance(self.window, bool) or not isinstance(self.window, int | np.integer) \
                or self.window < 1:
            raise ValueError(f"window must be an integer >= 1, got {self.window!r}")
        _check("end", self.end, ENDS)

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return {"idx": np.zeros(batch, dtype=np.int64)}

    def act(self, state, pose, k):
        n = self.path.n
        b = np.arange(pose.shape[0])
        cand = state["idx"][:, None] + np.arange(min(self.window, n))[None, :]  # (B, W)
        cand = cand % n if self.end == "wrap" else np.minimum(cand, n - 1)
        d = self.path.xy[b[:, None], cand] - pose[:, None, :2]
        idx = cand[b, np.argmin(np.hypot(d[..., 0], d[..., 1]), axis=1)]
        h = self.path.heading[b, idx]
        rx, ry = pose[:, 0] - self.path.xy[b, idx, 0], pose[:, 1] - self.path.xy[b, idx, 1]
        e = -np.sin(h) * rx + np.cos(h) * ry  # > 0: the robot is left of the path
        psi = wrap(h - pose[:, 2])
        v = self.v_cmd
        delta = np.clip(psi + np.arctan2(-self.gain * e, self.softening + v),
                        -self.max_steer, self.max_steer)
        return {"idx": idx}, np.stack([v, v * np.tan(delta) / self.wheelbase], axis=-1)

    def target_point(self, state, k) -> np.ndarray:
        """(B, 2) the nearest path sample the last ``act`` measured its errors from."""
        return self.path.xy[np.arange(state["idx"].shape[0]), state["idx"]]


_CLASSES = {"pure_pursuit": PurePursuit, "pure_pursuit_time": TimeIndexedPurePursuit,
            "kanayama": Kanayama, "stanley": Stanley}


def controller_params(name: str) -> tuple[str, ...]:
    """The keyword parameters ``make_controller`` accepts for controller ``name``."""
    if name in CONTROLLERS and name not in _CLASSES:
        raise ValueError(f"controller {name!r} does not drive the unicycle; its controllers: "
                         f"{', '.join(_CLASSES)}")
    if name not in _CLASSES:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return tuple(f.name for f in fields(_CLASSES[name])
                 if f.name not in ("path", "v_cmd", "n_steps"))


def make_controller(name: str, path: Path, v_cmd: np.ndarray, n_steps: int, **params):
    """Controller by name (see CONTROLLERS); ``params`` set its convention and gains."""
    accepted = controller_params(name)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {', '.join(unknown)}; "
                         f"accepted: {', '.join(accepted)}")
    cls = _CLASSES[name]
    if any(f.name == "n_steps" for f in fields(cls)):
        return cls(path, v_cmd, n_steps, **params)
    return cls(path, v_cmd, **params)
