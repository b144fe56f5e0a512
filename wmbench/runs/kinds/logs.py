"""Logs: a user's own logged run (``log``, keyed by the sha256 of its files and the
alignment settings) and observers replayed over it (``logreplay``, per run, with the
``logreplay_steps`` companion).

A ``log`` artifact is the run aligned to a fixed step (``wmbench.logs.align``), one row
per step; its task carries the files' parsed tables (read on the client), so a worker
needs no access to them. A ``logreplay`` unit scores an observer on a log: position and
heading RMSE against the log's ground truth where it has one, and, for an observer that
reports its innovations (``step_nis``: the EKF), the normalized innovation squared: its
mean over steps with measurements divided by the degrees of freedom (1 for a consistent
filter) and the share of those steps inside the two-sided 95% chi-square interval.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.runs.base import _NOTICK, BuildContext, Command, Output, Sizing, Tick, UnitBase
from wmbench.runs.kinds.learned import observer_params, observer_upstream

if TYPE_CHECKING:
    from wmbench.logs import AlignedLog, RawLog
    from wmbench.observers.registry import ObserverSpec

LOG_VERSION = 1
REPLAY_VERSION = 1


@dataclass(frozen=True)
class LogUnit(UnitBase):
    """A logged run on a fixed step. ``raw`` (the files' tables, read when the unit was
    made) and ``path`` are not its identity: the files' sha256 and the settings are."""

    kind: ClassVar[str] = "log"
    name: str
    layout: str
    files: tuple[tuple[str, str], ...]  # (file name, sha256), sorted
    robot: int
    dt: float | None
    path: str = field(compare=False)
    raw: RawLog = field(compare=False, repr=False)

    @classmethod
    def read(cls, path, robot: int = 1, dt: float | None = None) -> LogUnit:
        """The log in folder ``path`` (every defect one WmbenchError)."""
        from wmbench.logs import align, read_log

        raw = read_log(path, robot)
        unit = cls(raw.name, raw.layout, tuple(sorted(raw.files.items())),
                   robot if raw.layout == "mrclam" else 0, dt, str(path), raw)
        align(raw, dt)  # a log that cannot be aligned fails here, before any planning
        return unit

    @property
    def seeds(self) -> tuple[int, ...]:
        return (0,)  # one run

    @functools.cached_property
    def aligned(self) -> AlignedLog:
        from wmbench.logs import align

        return align(self.raw, self.dt)

    @property
    def config(self) -> dict[str, Any]:
        return {"protocol": "log", "version": LOG_VERSION, "name": self.name,
                "layout": self.layout, "files": dict(self.files), "robot": self.robot,
                "dt": self.dt}

    @property
    def label(self) -> str:
        return f"log {self.name}"

    @property
    def slot(self) -> str:
        return f"log|{self.name}|{self.robot}|{self.dt}"

    def cli(self) -> Command:
        return Command("replay", (), ("--log", self.path, *_log_options(self)))


def _log_options(u: LogUnit) -> list[str]:
    out = ["--robot", str(u.robot)] if u.layout == "mrclam" and u.robot != 1 else []
    return out + (["--dt", repr(u.dt)] if u.dt is not None else [])


@dataclass(frozen=True)
class LogReplayUnit(UnitBase):
    """One observer replayed over one log."""

    kind: ClassVar[str] = "logreplay"
    companions: ClassVar[tuple[str, ...]] = ("logreplay_steps",)
    observer: ObserverSpec
    log: LogUnit

    seeds = property(lambda self: (0,))

    def upstream(self) -> dict[str, Any]:
        return {"log": self.log, **observer_upstream(self.observer)}

    def observer_world(self) -> tuple[dict[str, float], np.ndarray, float]:
        """(nominal sigmas, landmark map, dt) the observer runs with (the preflight's)."""
        a = self.log.aligned
        return dict(a.noise), a.landmarks, a.dt

    @property
    def config(self) -> dict[str, Any]:
        return {"protocol": "logreplay", "version": REPLAY_VERSION,
                "observer": self.observer.identity()}

    @property
    def label(self) -> str:
        return f"{self.observer.name} @ log {self.log.name}"

    @property
    def slot(self) -> str:
        return f"logreplay|{self.observer.name}|{self.log.slot}"

    def cli(self) -> Command:
        return Command("replay", (("--observers", (self.observer.name,)),),
                       ("--log", self.log.path, *_log_options(self.log)))


# ---------------------------------------------------------------------------- tables
def log_table(a: AlignedLog, unit: LogUnit) -> pa.Table:
    """The aligned log, one row per step (``t_s``: the end of the step)."""
    T, K = a.z.shape[:2]
    cols: dict[str, Any] = {"log": [a.name] * T, "step": np.arange(T, dtype=np.int64),
                            "t_s": a.t0 + a.dt * np.arange(1, T + 1),
                            "v_odo": a.u_odo[:, 0], "omega_odo": a.u_odo[:, 1]}
    for i, lid in enumerate(a.landmark_ids):
        cols[f"r{lid}_m"], cols[f"b{lid}_rad"], cols[f"m{lid}"] = a.z[:, i, 0], a.z[:, i, 1], \
            a.mask[:, i]
    if a.truth is not None:
        cols |= {"x_true_m": a.truth[:, 0], "y_true_m": a.truth[:, 1],
                 "theta_true_rad": a.truth[:, 2]}
    return pa.table(cols | {"config_key": [unit.cell_key] * T})


@dataclass(frozen=True)
class LogTask:
    unit: LogUnit
    label: ClassVar[str] = "align a log"
    ticks: ClassVar[int] = 1

    @property
    def produces(self) -> list:
        return [self.unit]

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        t0 = time.perf_counter()
        a = self.unit.aligned
        tick()
        return [Output(self.unit.key, 0, 1, {"log": log_table(a, self.unit)},
                       time.perf_counter() - t0,
                       {"steps": a.n_steps, "landmarks": int(a.landmark_ids.size),
                        "dropped_measurements": a.dropped, "ignored_measurements": a.ignored})]


def _nis_scores(nis: np.ndarray | None, dof: np.ndarray | None) -> dict[str, float]:
    if nis is None or dof is None or not (dof > 0).any():
        return {"nis_per_dof": float("nan"), "nis_in_95": float("nan"), "n_updates": 0}
    from scipy.stats import chi2

    on = dof > 0
    lo, hi = chi2.ppf(0.025, dof[on]), chi2.ppf(0.975, dof[on])
    inside = (nis[on] >= lo) & (nis[on] <= hi)
    return {"nis_per_dof": float((nis[on] / dof[on]).mean()),
            "nis_in_95": float(inside.mean()), "n_updates": int(on.sum())}


@dataclass(frozen=True)
class LogReplayTask:
    unit: LogReplayUnit
    params: Any

    label: ClassVar[str] = "replay a log"

    @property
    def produces(self) -> list:
        return [self.unit]

    @property
    def ticks(self) -> int:
        return 1

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.observers.protocol import ObserverContext
        from wmbench.protocols.metrics import estimate_errors
        from wmbench.protocols.replay import run_observer_nis
        from wmbench.runs.base import make_observer

        t0 = time.perf_counter()
        u, a = self.unit, self.unit.log.aligned
        obs = make_observer(u.observer, self.params)
        ctx = ObserverContext(**{k: np.array([v]) for k, v in a.noise.items()},
                              landmarks=a.landmarks, dt=a.dt)
        est, nis, dof = run_observer_nis(obs, a.start[None], ctx, a.u_odo[None], a.z[None],
                                         a.mask[None])
        T = a.n_steps
        scores: dict[str, Any] = {"observer": [u.observer.name], "log": [a.name],
                                  "observer_id": [u.observer.id]}
        if a.truth is not None:
            errs = estimate_errors(est, a.truth[None])
            scores |= {k: v.astype(float) for k, v in errs.items()}
        else:
            scores |= {"pos_rmse_m": [float("nan")], "head_rmse_rad": [float("nan")]}
        scores |= {k: [v] for k, v in _nis_scores(
            None if nis is None else nis[0], None if dof is None else dof[0]).items()}
        scores |= {"n_steps": [T], "config_key": [u.cell_key]}
        steps: dict[str, Any] = {
            "observer": [u.observer.name] * T, "log": [a.name] * T,
            "step": np.arange(T, dtype=np.int64), "t_s": a.t0 + a.dt * np.arange(1, T + 1),
            "x_est_m": est[0, :, 0], "y_est_m": est[0, :, 1], "theta_est_rad": est[0, :, 2],
            "nis": nis[0] if nis is not None else np.full(T, np.nan),
            "nis_dof": dof[0] if dof is not None else np.zeros(T, dtype=np.int64)}
        tick()
        return [Output(u.key, 0, 1, {"logreplay_steps": pa.table(steps),
                                     "logreplay": pa.table(scores)},
                       time.perf_counter() - t0)]


def build_logs(ctx: BuildContext, units: list[LogUnit], size: Sizing) -> list:
    return [LogTask(u) for u in units]


def build_replays(ctx: BuildContext, units: list[LogReplayUnit], size: Sizing) -> list:
    return [LogReplayTask(u, observer_params(ctx.store, u.observer)) for u in units]
