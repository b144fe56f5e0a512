"""Trajectories out of the store for other tools: ground truth and estimates of replay,
closed loop and rollouts, one :class:`Track` per run (per fork for rollouts).

Replay and closed loop are read from their artifacts (``replay_steps`` with the logs'
``trajectories``; ``closedloop_steps``, the ``--traces`` companion); rollouts are not
stored pose by pose, so their forks are rolled out again from the stored logs
(``wmbench.protocols.rollout.measured_rollouts`` with ``keep_traces``: the same
computation the rollout artifacts' errors come from). Nothing is written here:
``wmbench.api.export`` writes the files (``wmbench.poses``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError

PROTOCOLS = ("replay", "closedloop", "rollout")


@dataclass(frozen=True)
class Track:
    """One run's ground truth and estimate. N poses (x, y, yaw) at times t (N,) s;
    ``fork`` and ``h0``: for a rollout, its fork step and first rollout step (else None)."""

    protocol: str
    observer: str
    condition: str
    seed: int
    t: np.ndarray
    truth: np.ndarray  # (N, 3)
    est: np.ndarray  # (N, 3)
    steps: np.ndarray  # (N,) episode steps
    fork: int | None = None
    label: str = ""  # the rollout's "H20_kinf"

    @property
    def name(self) -> str:
        """A file name stem saying protocol, observer, condition, seed (and fork)."""
        head = self.protocol + (f"_{self.label}" if self.label else "")
        tail = f"_t{self.fork}" if self.fork is not None else ""
        return "_".join(_safe(p) for p in (head, self.observer, self.condition,
                                           f"s{self.seed}")) + tail


def _safe(s: str) -> str:
    return "".join(c if c.isalnum() or c in "._=-" else "-" for c in str(s))


def _pose(t: pa.Table, prefix: str, layout=None) -> np.ndarray:
    """(N, 3) the planar pose of a per-step table: the plant's first three state columns
    (the unicycle's and the car's x, y, theta; the quadrotor's x, z, pitch)."""
    if layout is None:
        names = [f"x_{prefix}m", f"y_{prefix}m", f"theta_{prefix}rad"]
    else:
        names = layout.state_columns("_" + prefix.rstrip("_"))[:3]
    return np.column_stack([t.column(n).to_numpy() for n in names])


def _runs(t: pa.Table) -> list[tuple[int, np.ndarray]]:
    """(seed, row indices in step order) of a per-step table."""
    seeds = t.column("seed").to_numpy()
    steps = t.column("step").to_numpy()
    out = []
    for s in np.unique(seeds):
        idx = np.flatnonzero(seeds == s)
        out.append((int(s), idx[np.argsort(steps[idx], kind="stable")]))
    return out


def replay_tracks(store, units: Sequence) -> list[Track]:
    """Replay units (with their trajectories in the store) as tracks."""
    out = []
    for u in units:
        dt, lay = u.episode.scenario.dt, u.episode.scenario.layout
        est_t = store.read("replay_steps", u.key)
        log = store.read("trajectories", u.trajectories.key)
        truth_by = {s: _pose(log.take(idx), "true_", lay) for s, idx in _runs(log)}
        for s, idx in _runs(est_t):
            steps = est_t.column("step").to_numpy()[idx]
            out.append(Track("replay", u.observer.name, u.condition.name, s, steps * dt,
                             truth_by[s][steps], _pose(est_t.take(idx), "est_", lay), steps))
    return out


def closedloop_tracks(store, units: Sequence) -> list[Track]:
    """Closed-loop units computed with their traces as tracks."""
    out = []
    for u in units:
        dt, lay = u.episode.scenario.dt, u.episode.scenario.layout
        t = store.read("closedloop_steps", u.key)
        for s, idx in _runs(t):
            rows = t.take(idx)
            steps = rows.column("step").to_numpy()
            out.append(Track("closedloop", u.observer.name, u.condition.name, s, steps * dt,
                             _pose(rows, "true_", lay), _pose(rows, "est_", lay), steps))
    return out


def rollout_tracks(store, units: Sequence, H: int, k: int | None, warmup: int = 10,
                   stride: int = 10) -> list[Track]:
    """Every fork of the H-step rollouts with update interval k (None: inf) of replay
    units' observers on their logs, each fork a track of rollout steps 1..H."""
    from wmbench.protocols.rollout import measured_rollouts
    from wmbench.runs.base import Part, make_observer
    from wmbench.runs.kinds.learned import observer_params
    from wmbench.runs.kinds.trajectories import load_logs
    from wmbench.vocabulary import k_label

    out = []
    for u in units:
        dt = u.episode.scenario.dt
        lg = load_logs(store, [Part(u.trajectories, 0, len(u.seeds))])
        obs = make_observer(u.observer, observer_params(store, u.observer))
        try:
            res = measured_rollouts(obs, lg.pose0, lg.context(), lg.u_odo, lg.z, lg.mask,
                                    lg.target, [(H, k)], warmup, stride, keep_traces=True)
        except ValueError as e:
            raise WmbenchError(str(e)) from None
        err = res.errors[(H, None if k is None or k > H else k)]
        label = f"H{H}_k{k_label(err.k)}"
        h = np.arange(1, H + 1)
        for b, seed in enumerate(lg.seeds):
            for f, t0 in enumerate(err.forks):
                steps = t0 + h
                out.append(Track("rollout", u.observer.name, u.condition.name, int(seed),
                                 steps * dt, err.truth[b, f, :, :3], err.est[b, f, :, :3], steps,
                                 int(t0), label))
    return out


def tidy(tracks: Sequence[Track]) -> pa.Table:
    """Every pose of every track in one long table (docs/integrations.md lists the
    columns)."""
    cols: dict[str, list] = {k: [] for k in (
        "protocol", "rollout", "observer", "condition", "seed", "fork", "step", "t_s",
        "x_true_m", "y_true_m", "theta_true_rad", "x_est_m", "y_est_m", "theta_est_rad")}
    for tr in tracks:
        n = tr.t.size
        cols["protocol"] += [tr.protocol] * n
        cols["rollout"] += [tr.label or None] * n
        cols["observer"] += [tr.observer] * n
        cols["condition"] += [tr.condition] * n
        cols["seed"] += [tr.seed] * n
        cols["fork"] += [tr.fork] * n
        cols["step"] += tr.steps.tolist()
        cols["t_s"] += tr.t.tolist()
        for i, a in enumerate(("x", "y", "theta")):
            unit = "rad" if a == "theta" else "m"
            cols[f"{a}_true_{unit}"] += tr.truth[:, i].tolist()
            cols[f"{a}_est_{unit}"] += tr.est[:, i].tolist()
    types = {"seed": pa.int64(), "fork": pa.int64(), "step": pa.int64(),
             "rollout": pa.string()}
    return pa.table({k: pa.array(v, type=types.get(k)) for k, v in cols.items()})
