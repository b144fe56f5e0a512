"""The one step loop: the expert (simulate, training data) and closed-loop tracking.

It drives any plant (``scenario.plant``, wmbench.sim.plants): the controller acts on
what it may see, the plant clips the command, steps, reports its proprioception and
senses; the rollouts (``wmbench.protocols.rollout``) and the error-shape shadow plant
(``wmbench.protocols.errorshape``) call the same plant methods.

Timing conventions (docs/study.md: World):

* ``paper`` (default, the authors' order): at step k the plant is at s_k; the
  controller computes u_k from the previous estimate; u_k is clipped; the
  odometry of u_k and the measurement taken at s_k go to the observer
  together; its output e_k is scored against s_k; the plant moves to s_{k+1}.
* ``causal``: the plant moves first and the measurement is taken at s_{k+1};
  e_k is scored against s_{k+1}, the state it actually describes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from wmbench.observers.protocol import Observer, ObserverContext, State
from wmbench.sim.noise import World
from wmbench.sim.reference import Path
from wmbench.vocabulary import TIMINGS

if TYPE_CHECKING:
    from wmbench.scenario import Scenario


class _RunMajor:
    """A Log field: its time-major record (T, B, ...) as a C-contiguous (B, T, ...) copy,
    made on first read and kept."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, log, owner=None):
        if log is None:
            return self
        a = log._steps[self.name]
        a = None if a is None else np.ascontiguousarray(np.swapaxes(a, 0, 1))
        log.__dict__[self.name] = a  # later reads find the copy first
        return a


class Log:
    """Per-step record of a batch of episodes. B runs, T steps, n state components, u
    command components, p proprioceptive components, C exteroceptive channels (the
    plant's layout; the unicycle's n = 3, u = p = 2, C = K landmarks).

    Recorded time-major (each step writes one block); every field reads run-major, a copy
    made when first read, so a closed loop never pays for the sensing record it ignores.
    """

    states = _RunMajor()  # (B, T+1, n) s_0 .. s_T
    target = _RunMajor()  # (B, T, n) the true state step k's estimate is scored against
    u_cmd = _RunMajor()  # (B, T, u) clipped command applied to the plant
    u_odo = _RunMajor()  # (B, T, p) proprioception handed to the observer
    z = _RunMajor()  # (B, T, C, 2) range m, bearing rad, ... (zeros where unobserved)
    mask = _RunMajor()  # (B, T, C) bool; z and mask are None unless record_sensing
    est = _RunMajor()  # (B, T, n) observer output e_k (closed loop), else None
    dead = _RunMajor()  # (B, T) bool: the plant had crashed before step k (None: cannot)

    def __init__(self, steps: dict[str, np.ndarray | None], outage: np.ndarray):
        self._steps = steps  # field -> (T, B, ...)
        self.outage = outage  # (B, T) bool, inside a sensing-outage window


def run_episodes(world: World, scenario: Scenario, controller: str, timing: str,
                 observers: Sequence[Observer] | None = None,
                 progress: Callable[[int], None] | None = None,
                 record_sensing: bool = True) -> tuple[Log, Path]:
    """Run B episodes (expert if ``observers`` is None, else closed loop per observer).

    ``scenario`` (wmbench.scenario.Scenario) gives the plant, the path, the controller's
    parameters, dt, the landmark map and the outage convention. With observers,
    the world is tiled: run ``j * B + b`` is observer j on world run b, so every observer
    sees the same noise (common random numbers).

    ``record_sensing=False`` (a closed loop that keeps only its metrics): the log's ``z``
    and ``mask`` are None, and only the runs of observers that read measurements
    (``reads_measurements``, default True) are sensed; the others are handed zeros and an
    all-False mask. Nothing else changes, bit for bit.

    The step itself is :class:`ClosedLoop`'s; this is its one driver with the scenario's
    controller (wmbench.gym drives it with a policy's commands instead).
    """
    loop = ClosedLoop(world, scenario, timing, observers, record_sensing)
    ctrl = scenario.make_controller(controller, loop.path, loop.v_cmd, loop.n_steps)
    cstate = ctrl.init(loop.batch)
    for k in range(loop.n_steps):
        cstate, u = ctrl.act(cstate, loop.pose_seen, k)
        loop.step(u)
        if progress is not None:
            progress(k)
    return loop.log(), loop.path


class ClosedLoop:
    """B runs of one world stepped together: the plant, its sensing and the observers.

    Built at the start of the episodes (the tiled world's per-run arrays, the path, the
    start state, the observers' first states); each :meth:`step` applies one command
    per run (clipped by the plant), steps the plant, emits proprioception, senses and
    steps the observers, and records the step. ``pose_seen`` is what a controller may
    see before the next step (the true state of an expert, else the last estimate).
    ``run_episodes`` drives it with the scenario's controller; ``wmbench.gym`` with a
    policy's commands. Arguments as for :func:`run_episodes`.
    """

    def __init__(self, world: World, scenario: Scenario, timing: str,
                 observers: Sequence[Observer] | None = None,
                 record_sensing: bool = True) -> None:
        if timing not in TIMINGS:
            raise ValueError(f"unknown timing {timing!r}")
        plant = scenario.plant
        n_obs = 1 if observers is None else len(observers)
        B0, T = world.batch, world.n_steps
        rows = np.tile(np.arange(B0), n_obs)  # the world run of each run
        params = {k: v[rows] for k, v in world.params.items()}
        active = world.active[rows]
        outage = world.outage(scenario.outage)[rows]
        extra = {k: v[rows] for k, v in world.extra.items()}
        path = scenario.make_path(T, overrides={k: v[rows] for k, v in world.path.items()})
        B = len(rows)
        s = plant.start_state(path)
        landmarks, dt = scenario.landmark_xy, scenario.dt
        ctx = ObserverContext.from_params(params, landmarks, dt, plant)
        slices = [slice(j * B0, (j + 1) * B0) for j in range(n_obs)]
        obs_states: list[State] = []
        if observers is not None:
            obs_states = [o.init(s[sl], _ctx_slice(ctx, sl))
                          for o, sl in zip(observers, slices, strict=True)]
        self.est_prev = s.copy()  # at step 0 the controller sees the start pose

        layout = plant.layout
        n_x, n_u, n_p = layout.n_state, layout.n_control, layout.n_proprio
        C = world.meas_noise.shape[2]
        self.states = np.empty((T + 1, B, n_x))
        self.states[0] = s
        self.target = np.empty((T, B, n_x))
        self.u_cmd = np.empty((T, B, n_u))
        self.u_odo = np.empty((T, B, n_p))
        record = record_sensing or observers is None
        self.z_log = np.empty((T, B, C, 2)) if record else None
        self.m_log = np.empty((T, B, C), dtype=bool) if record else None
        self.est = np.empty((T, B, n_x)) if observers is not None else None
        self.dead = np.zeros(B, dtype=bool) if plant.can_crash else None
        self.dead_log = np.empty((T, B), dtype=bool) if self.dead is not None else None
        self.u_prev = plant.initial_command(B)
        reads = [True] * n_obs if record or observers is None else \
            [bool(getattr(o, "reads_measurements", True)) for o in observers]
        sel = None if all(reads) else np.concatenate(
            [np.arange(sl.start, sl.stop) for sl, r in zip(slices, reads, strict=True) if r]
            or [np.zeros(0, dtype=np.int64)])
        if sel is not None:  # the sensed runs' rows, and where each sensing observer's lie
            self.s_params = {k: v[sel] for k, v in params.items()}
            self.s_active, self.s_outage, self.s_rows = active[sel], outage[sel], rows[sel]
            self.s_extra = {k: v[sel] for k, v in extra.items()}
            at, n_at = {}, 0
            for j, r in enumerate(reads):
                if r:
                    at[j] = slice(n_at, n_at + B0)
                    n_at += B0
            self.at = at
            self.z_none = np.zeros((B0, C, 2))
            self.m_none = np.zeros((B0, C), dtype=bool)
        self.world, self.scenario, self.plant, self.timing = world, scenario, plant, timing
        self.observers, self.n_obs, self.rows, self.sel = observers, n_obs, rows, sel
        self.params, self.active, self.outage, self.extra = params, active, outage, extra
        self.path, self.s, self.ctx, self.slices = path, s, ctx, slices
        self.obs_states, self.landmarks, self.dt = obs_states, landmarks, dt
        self.batch, self.n_steps = B, T
        self.v_cmd = world.v_cmd[rows]  # (B,) the commanded speed of each run
        self.k = 0  # the next step
        self.u = self.u_prev  # the last applied (clipped) command
        self.uo: np.ndarray | None = None  # the last step's proprioception (B, n_p)
        self.z: list[tuple[np.ndarray, np.ndarray]] = []  # per observer: its z, mask

    @property
    def pose_seen(self) -> np.ndarray:
        """(B, n_x) what the controller acts on at the next step."""
        return self.s if self.observers is None else self.est_prev

    def step(self, u: np.ndarray) -> None:
        """Step k (``self.k``) of every run under the commands u (B, n_u), unclipped."""
        k, plant, world, rows, dt = self.k, self.plant, self.world, self.rows, self.dt
        if k >= self.n_steps:
            raise ValueError(f"the episodes are over ({self.n_steps} steps)")
        s, dead, observers, sel, est = self.s, self.dead, self.observers, self.sel, self.est
        u = plant.clip(u, self.u_prev)
        uo = plant.proprioception(s, u, dt, self.params, world.odo_noise[:, k][rows], dead)
        s_next = plant.step(s, u, dt)
        if dead is not None and self.dead_log is not None:  # a crashed plant stays put
            self.dead_log[k] = dead
            if dead.any():
                s_next[dead] = s[dead]
            dead = self.dead = dead | plant.crashed(s_next)
        s_meas = s if self.timing == "paper" else s_next
        if sel is None:
            z, m = plant.sense(s_meas, self.params, self.active, self.outage[:, k],
                               world.meas_noise[:, k][rows], self.landmarks,
                               {n: v[:, k] for n, v in self.extra.items()}, k)
            zs = [(z[sl], m[sl]) for sl in self.slices]
        else:
            z, m = plant.sense(s_meas[sel], self.s_params, self.s_active, self.s_outage[:, k],
                               world.meas_noise[:, k][self.s_rows], self.landmarks,
                               {n: v[:, k] for n, v in self.s_extra.items()}, k)
            zs = [(z[self.at[j]], m[self.at[j]]) if j in self.at else (self.z_none, self.m_none)
                  for j in range(self.n_obs)]
        if observers is not None and est is not None:  # est: one row per observer run
            for j, (o, sl) in enumerate(zip(observers, self.slices, strict=True)):
                self.obs_states[j], e = o.step(self.obs_states[j], uo[sl], *zs[j])
                est[k, sl] = e
            self.est_prev = est[k]
        self.states[k + 1] = s_next
        self.target[k] = s_meas
        self.u_cmd[k], self.u_odo[k] = u, uo
        if self.z_log is not None and self.m_log is not None:  # record
            self.z_log[k], self.m_log[k] = z, m
        self.s, self.u_prev = s_next, u
        self.u, self.uo, self.z = u, uo, zs
        self.k = k + 1

    def log(self) -> Log:
        """The record of the steps taken so far (all of them once the episodes are over)."""
        k, whole = self.k, self.k == self.n_steps

        def upto(a):
            return a if a is None or whole else a[:k]

        return Log({"states": self.states[: k + 1], "target": upto(self.target),
                    "u_cmd": upto(self.u_cmd), "u_odo": upto(self.u_odo),
                    "z": upto(self.z_log), "mask": upto(self.m_log), "est": upto(self.est),
                    "dead": upto(self.dead_log)},
                   self.outage if whole else self.outage[:, :k])


def _ctx_slice(ctx: ObserverContext, sl: slice) -> ObserverContext:
    return ctx.take(sl)
