"""Multi-step rollouts from forks of a replay (docs/study.md: Offline protocols and closed loop), batched over forks and runs.

Fork rule. The observer replays the whole log; after it has processed step ``t``
(its output ``e_t``) for ``t = warmup, warmup + stride, ...`` its state is kept.
A fork at ``t`` is used for horizon ``H`` iff ``t + H <= T - 1``: the last
rollout step, log step ``t + H``, must be inside the log (steps ``0 .. T-1``).

Measured rollout (``measured_rollouts``). Rollout step ``h = 1 .. H`` feeds
the logged odometry of log step ``t + h``; the logged measurement of that step
is delivered iff ``h % k == 0`` (``k = None`` means infinity: none is
delivered), otherwise the observer sees an all-zero ``z`` and an all-False
mask. The step-``h`` output is scored against the log's ``target[t + h]`` (the
scored true state of the timing convention). With ``k = 1`` a fork reproduces
the replay exactly.

Policy-coupled rollout (``policy_rollouts``). A copy of the true plant starts
from ``s_{t+1}`` (where the logged plant is after step ``t``). At rollout step
``h`` (log step ``k = t + h``) the time-indexed pure pursuit acts on the
observer's previous output (``e_t`` from the replay at ``h = 1``) with step
index ``k``; the command is clipped and advances the plant copy; the observer
gets the odometry of that command with the run's own odometry noise of step
``k`` and no measurement. This is the closed loop of ``protocols.episode``
restarted from the fork with measurements withheld, in either timing
convention: ``paper`` scores ``e_k`` against the plant before the move
(``s_k``), ``causal`` against the plant after it (``s_{k+1}``).

Batching. All forks of all runs are stacked fork-major (row ``f * B + b``) and
stepped in lockstep; forks are sorted by ``t``, so the forks a longer horizon
may use are a prefix of the rows, and the batch shrinks to that prefix once
the shorter horizons are done. No per-fork Python loop and no deepcopy: a fork
is ``take_state`` of the state the replay kept.

Numerical core: numpy only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wmbench.errors import WmbenchError
from wmbench.observers.protocol import Observer, ObserverContext, State, concat_states, take_state
from wmbench.protocols.replay import run_observer
from wmbench.sim.geometry import wrap
from wmbench.sim.plants.unicycle import Unicycle
from wmbench.vocabulary import TIMINGS

if TYPE_CHECKING:
    from wmbench.scenario import Scenario
    from wmbench.sim.noise import World

ODOMETRY_PARAMS = ("slip", "sig_v", "gyro_bias", "sig_w")  # the unicycle's (Plant.proprio_axes)
SENSING_PARAMS = ("sig_r", "sig_b", "sensor_range")  # the unicycle's (Plant.sensing_axes)

Grid = Sequence[tuple[int, int | None]]


def fork_steps(n_steps: int, H: int, warmup: int = 10, stride: int = 10) -> np.ndarray:
    """Fork steps t = warmup, warmup + stride, ... with t + H <= n_steps - 1: (F,) int."""
    return np.arange(warmup, n_steps - H, stride, dtype=np.int64)


def check_grid(n_steps: int, grid: Grid, warmup: int, stride: int) -> None:
    """Raise ValueError for a horizon without forks, k < 1, warmup < 0 or stride < 1."""
    if warmup < 0:
        raise ValueError(f"warm-up must be >= 0, got {warmup}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    for H, k in grid:
        if H < 1:
            raise ValueError(f"horizon H must be >= 1, got {H}")
        if k is not None and k < 1:
            raise ValueError(f"update interval k must be >= 1 or inf, got {k}")
        if fork_steps(n_steps, H, warmup, stride).size == 0:
            raise ValueError(f"horizon H={H} does not fit the episode: with {n_steps} steps "
                             f"and warm-up {warmup}, H must be <= {n_steps - 1 - warmup}")


@dataclass(frozen=True)
class RolloutErrors:
    """Errors of every fork of every run for one (H, k, mode). B runs, F forks.

    pos_err_m (B, F, H): position error at rollout step h = 1..H (index h - 1), m.
    head_err_rad (B, F, H): wrapped heading error (estimate - truth), rad.
    est, truth (B, F, H, n): the rollout outputs and the states they are scored
    against, only with ``keep_traces``.
    """

    H: int
    k: int | None
    mode: str
    forks: np.ndarray  # (F,) fork steps t
    pos_err_m: np.ndarray
    head_err_rad: np.ndarray
    est: np.ndarray | None = None
    truth: np.ndarray | None = None

    @property
    def n_forks(self) -> int:
        return int(self.forks.size)

    def pos_mse(self) -> np.ndarray:
        """(B, H) mean over forks of the squared position error, m^2."""
        return (self.pos_err_m**2).mean(axis=1)

    def head_mse(self) -> np.ndarray:
        """(B, H) mean over forks of the squared heading error, rad^2."""
        return (self.head_err_rad**2).mean(axis=1)


@dataclass(frozen=True)
class RolloutResult:
    """The replay the forks came from and the errors per (H, k) (k None = inf)."""

    replay_est: np.ndarray  # (B, T, n)
    errors: dict[tuple[int, int | None], RolloutErrors]


@dataclass(frozen=True)
class Sensing:
    """What sensing a policy-coupled rollout with measurements needs. B runs, T steps,
    K landmarks, C channels: the run's standard-normal sensing noise (B, T, C, 2), its
    active landmark subset (B, K), its outage windows (B, T), the plant's sensing
    parameters (sig_r, sig_b, sensor_range, ...: each (B,)), its further per-step draws
    (B, T) each, the landmark map (K, 2) m and the plant, all as the episode used them."""

    meas_noise: np.ndarray
    active: np.ndarray
    outage: np.ndarray
    params: dict[str, np.ndarray]
    landmarks: np.ndarray
    plant: Any = None  # None: the unicycle
    extra: dict[str, np.ndarray] | None = None

    @classmethod
    def from_world(cls, world: World, scenario: Scenario) -> Sensing:
        """A World's sensing (wmbench.sim.noise) under the scenario's outage convention."""
        plant = scenario.plant
        return cls(meas_noise=world.meas_noise, active=world.active,
                   outage=world.outage(scenario.outage),
                   params={p: np.asarray(world.params[p], dtype=float)
                           for p in plant.sensing_axes},
                   landmarks=scenario.landmark_xy, plant=plant, extra=world.extra)

    def sense(self, s: np.ndarray, run: np.ndarray, step: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """z, mask of rows ``run`` (n,) at log steps ``step`` (n,) from true states s (n, n_x)."""
        plant = self.plant or Unicycle()
        extra = {k: v[run, step] for k, v in (self.extra or {}).items()}
        return plant.sense(s, {p: v[run] for p, v in self.params.items()}, self.active[run],
                           self.outage[run, step], self.meas_noise[run, step],
                           self.landmarks, extra, step)


@dataclass(frozen=True)
class PolicyPlant:
    """What a policy-coupled rollout needs beyond the log. B runs, T steps.

    states (B, T, n): the logged plant states s_0 .. s_{T-1}.
    goals (B, T, r): what the plant's policy law reads per step (the unicycle's and the
    car's time-indexed pure pursuit: its goal point, r = 2; the quadrotor's cascade: its
    reference position, velocity and acceleration, r = 6).
    v_cmd (B,): the run's commanded speed, m/s.
    params: the run's proprioception parameters (the unicycle's slip, sig_v, gyro_bias,
    sig_w), each (B,).
    odo_noise (B, T, p): the run's standard-normal proprioception noise.
    timing: ``paper`` or ``causal`` (see the module docstring).
    sensing: the run's sensing (needed for update intervals other than inf).
    plant: the plant (None: the unicycle); law: the policy law's keyword arguments;
    u_cmd (B, T, u): the logged commands (a rate-limited plant's rollout starts from the
    fork step's); dead (B, T): the logged plant had crashed before the step.
    policy: the episode's own time-indexed law when its controller is a plug-in or
    learned one (``policy(rows (n, r), pose (n, n_x)) -> u (n, n_u)``, its reference rows
    in ``goals``); None: the plant's law.
    """

    states: np.ndarray
    goals: np.ndarray
    v_cmd: np.ndarray
    params: dict[str, np.ndarray]
    odo_noise: np.ndarray
    timing: str = "paper"
    lookahead: float = 0.8  # m, of the time-indexed pure pursuit
    dt: float = 0.1  # s
    v_limits: tuple[float, float] = (0.0, 2.5)
    omega_limits: tuple[float, float] = (-3.0, 3.0)
    sensing: Sensing | None = None
    plant: Any = None
    law: dict[str, Any] | None = None
    u_cmd: np.ndarray | None = None
    dead: np.ndarray | None = None
    policy: Any = None

    @classmethod
    def build(cls, states: np.ndarray, path: dict[str, np.ndarray], v_cmd: np.ndarray,
              params: dict[str, np.ndarray], odo_noise: np.ndarray, scenario,
              timing: str = "paper", sensing: Sensing | None = None,
              u_cmd: np.ndarray | None = None, dead: np.ndarray | None = None,
              controller: Any = None) -> PolicyPlant:
        """From the logged states (B, >= T, n), the runs' path parameters (each (B,)) and
        speed (B,) m/s under ``scenario``; T is the episode length, that of ``odo_noise``.

        ``controller``: the episode's controller when it is a plug-in or learned one (a
        ControllerSpec): the forks are then driven by its own time-indexed law
        (``policy_reference()`` (B, T, r) and ``policy_law(rows, pose)``), which it must
        offer; a built-in name (or None) keeps the plant's law."""
        if timing not in TIMINGS:
            raise ValueError(f"unknown timing {timing!r}")
        T = odo_noise.shape[1]
        if states.shape[1] < T:
            raise ValueError(f"need the states s_0 .. s_{T - 1}, got {states.shape[1]}")
        v_cmd = np.asarray(v_cmd, dtype=float)
        plant = scenario.plant
        kw = scenario.controller_kwargs(plant.policy_controller)
        policy = None
        if controller is not None and not isinstance(controller, str):
            ctrl = scenario.make_controller(controller, scenario.make_path(T, overrides=path),
                                            v_cmd, T)
            if not (callable(getattr(ctrl, "policy_reference", None))
                    and callable(getattr(ctrl, "policy_law", None))):
                raise WmbenchError(
                    f"controller {controller.name!r} has no time-indexed law "
                    "(policy_reference() and policy_law(rows, pose)): policy-coupled "
                    "rollouts need one (docs/controllers.md)")
            goals, policy = ctrl.policy_reference(), ctrl.policy_law
        else:
            goals = plant.policy_reference(scenario.make_path(T, overrides=path), v_cmd, T, kw)
        return cls(states=states, goals=goals, v_cmd=v_cmd,
                   params={p: np.asarray(params[p], dtype=float) for p in plant.proprio_axes},
                   odo_noise=odo_noise, timing=timing,
                   lookahead=float(kw.get("lookahead", 0.8)),
                   dt=scenario.dt, v_limits=scenario.v_limits,
                   omega_limits=scenario.omega_limits, sensing=sensing, plant=plant, law=kw,
                   u_cmd=u_cmd, dead=dead, policy=policy)


# ---------------------------------------------------------------------------- forks
@dataclass
class _Forks:
    """Fork-major rows: row f * B + b is run b forked after step forks[f]."""

    forks: np.ndarray  # (F,)
    B: int
    run: np.ndarray  # (F * B,) run index
    t: np.ndarray  # (F * B,) fork step

    @classmethod
    def make(cls, forks: np.ndarray, B: int) -> _Forks:
        return cls(forks, B, np.tile(np.arange(B), forks.size), np.repeat(forks, B))

    def rows(self, H: int, T: int) -> int:
        """Rows usable for horizon H (a prefix, forks being sorted)."""
        return int((self.forks + H <= T - 1).sum()) * self.B


def _replay_forks(obs: Observer, pose0, ctx, u_odo, z, mask, forks: np.ndarray,
                  progress) -> tuple[np.ndarray, State]:
    est, saved = run_observer(obs, pose0, ctx, u_odo, z, mask, keep_after=forks,
                              progress=lambda k: progress())
    return est, concat_states([saved[int(t)] for t in forks])


def _horizon_plan(Hs: list[int], fk: _Forks, T: int) -> tuple[int, list[int]]:
    """Max horizon and, per rollout step h = 1..Hmax, how many rows are still needed."""
    Hs = sorted(Hs)
    need = [fk.rows(min(H for H in Hs if H >= h), T) for h in range(1, Hs[-1] + 1)]
    return Hs[-1], need


class _Collector:
    """Scatter per-step errors of the lockstep batch into (B, F_H, H) arrays per horizon."""

    def __init__(self, Hs: list[int], fk: _Forks, T: int, keep_traces: bool, n_x: int = 3):
        self.fk, self.keep = fk, keep_traces
        self.n_rows = {H: fk.rows(H, T) for H in Hs}
        B = fk.B
        self.pos = {H: np.empty((B, n // B, H)) for H, n in self.n_rows.items()}
        self.head = {H: np.empty((B, n // B, H)) for H, n in self.n_rows.items()}
        self.est = {H: np.empty((B, n // B, H, n_x)) for H, n in self.n_rows.items()} \
            if keep_traces else {}
        self.truth = {H: np.empty((B, n // B, H, n_x)) for H, n in self.n_rows.items()} \
            if keep_traces else {}

    def add(self, h: int, est: np.ndarray, truth: np.ndarray) -> None:
        pos = np.hypot(est[:, 0] - truth[:, 0], est[:, 1] - truth[:, 1])
        head = wrap(est[:, 2] - truth[:, 2])
        B = self.fk.B
        for H, n in self.n_rows.items():
            if h > H:
                continue
            self.pos[H][:, :, h - 1] = pos[:n].reshape(-1, B).T
            self.head[H][:, :, h - 1] = head[:n].reshape(-1, B).T
            if self.keep:
                nx = est.shape[1]
                self.est[H][:, :, h - 1] = est[:n].reshape(-1, B, nx).transpose(1, 0, 2)
                self.truth[H][:, :, h - 1] = truth[:n].reshape(-1, B, nx).transpose(1, 0, 2)

    def result(self, H: int, k: int | None, mode: str) -> RolloutErrors:
        F = self.n_rows[H] // self.fk.B
        return RolloutErrors(H=H, k=k, mode=mode, forks=self.fk.forks[:F].copy(),
                             pos_err_m=self.pos[H], head_err_rad=self.head[H],
                             est=self.est.get(H), truth=self.truth.get(H))


# ---------------------------------------------------------------------------- measured
def _need(Hs: list[int], fk: _Forks, T: int, h: int) -> int:
    """Rows still needed at rollout step h by a k whose horizons are Hs (0 past them)."""
    later = [H for H in Hs if H >= h]
    return fk.rows(min(later), T) if later else 0


def measured_rollouts(obs: Observer, pose0: np.ndarray, ctx: ObserverContext,
                      u_odo: np.ndarray, z: np.ndarray, mask: np.ndarray, target: np.ndarray,
                      grid: Grid, warmup: int = 10, stride: int = 10,
                      keep_traces: bool = False,
                      progress: Callable[[], None] | None = None) -> RolloutResult:
    """Rollouts with logged odometry and measurements every k-th step, for every (H, k).

    pose0 (B, n); u_odo (B, T, p); z (B, T, C, 2); mask (B, T, C); target (B, T, n).
    grid: (H, k) pairs, k None for inf. One replay; then every fork of every run rolls
    forward in lockstep. Work that is the same for several k is done once:

    * k = 1 delivers every measurement, so its rollouts are the replay itself: their
      errors are read off the replay (bit for bit what stepping would give);
    * until its first delivery (h < k) a rollout with interval k sees no measurement,
      exactly as k = inf does: one measurement-free *trunk* runs to the longest horizon
      needed, and each k branches off it after step k - 1 (its errors for h < k are
      the trunk's).

    ``progress()`` is called (no arguments) once per replay step and per rollout step.
    """
    B, T = u_odo.shape[:2]
    grid = list(dict.fromkeys((int(H), None if k is None else int(k)) for H, k in grid))
    check_grid(T, grid, warmup, stride)
    tick = progress or (lambda: None)
    fk = _Forks.make(fork_steps(T, min(H for H, _ in grid), warmup, stride), B)
    est, state0 = _replay_forks(obs, pose0, ctx, u_odo, z, mask, fk.forks, tick)

    ks = list(dict.fromkeys(k for _, k in grid))
    Hs_of = {k: sorted(H for H, kk in grid if kk == k) for k in ks}
    cols = {k: _Collector(Hs_of[k], fk, T, keep_traces, pose0.shape[1]) for k in ks}
    z_none = np.zeros((fk.run.size, *z.shape[2:]))
    m_none = np.zeros((fk.run.size, mask.shape[2]), dtype=bool)

    def step(state, n: int, h: int, deliver: bool):
        run, idx = fk.run[:n], fk.t[:n] + h
        zz, mm = (z[run, idx], mask[run, idx]) if deliver else (z_none[:n], m_none[:n])
        state, pose = obs.step(state, u_odo[run, idx], zz, mm)
        tick()
        return state, pose, target[run, idx]

    if 1 in ks:  # the replay is the k = 1 rollout
        for h in range(1, Hs_of[1][-1] + 1):
            n = _need(Hs_of[1], fk, T, h)
            run, idx = fk.run[:n], fk.t[:n] + h
            cols[1].add(h, est[run, idx], target[run, idx])

    branches = sorted(k for k in ks if k not in (None, 1))
    trunk_H = max([Hs_of[None][-1]] if None in ks else [], default=0)
    trunk_H = max([trunk_H, *(k - 1 for k in branches)])
    saved: dict[int, State] = {}
    if trunk_H:
        def trunk_need(h: int) -> int:
            n = _need(Hs_of[None], fk, T, h) if None in ks else 0
            return max([n, *(_need(Hs_of[k], fk, T, h) for k in branches if h <= k - 1)])

        n = trunk_need(1)
        state = take_state(state0, np.arange(n))  # a private copy
        for h in range(1, trunk_H + 1):
            if trunk_need(h) < n:
                n = trunk_need(h)
                state = take_state(state, np.arange(n))
            state, pose, truth = step(state, n, h, False)
            if None in ks and h <= Hs_of[None][-1]:
                cols[None].add(h, pose, truth)
            for k in branches:
                if h <= k - 1:
                    cols[k].add(h, pose, truth)
                if h == k - 1:
                    saved[k] = take_state(state, np.arange(_need(Hs_of[k], fk, T, k)))
    for k in branches:
        state = saved.pop(k)
        n = _need(Hs_of[k], fk, T, k)
        for h in range(k, Hs_of[k][-1] + 1):
            if _need(Hs_of[k], fk, T, h) < n:
                n = _need(Hs_of[k], fk, T, h)
                state = take_state(state, np.arange(n))
            state, pose, truth = step(state, n, h, h % k == 0)
            cols[k].add(h, pose, truth)
    errors = {(H, k): cols[k].result(H, k, "measured") for H, k in grid}
    return RolloutResult(replay_est=est, errors=errors)


def rollout_steps(grid: Grid) -> int:
    """Lockstep rollout steps ``measured_rollouts`` takes for a grid (progress totals)."""
    ks: dict[int | None, int] = {}  # update interval -> longest horizon
    for H, k in grid:
        ks[k] = max(ks.get(k, 0), int(H))
    branches = [k for k in ks if k not in (None, 1)]
    trunk = max([ks.get(None, 0), *(k - 1 for k in branches)])
    return trunk + sum(ks[k] - k + 1 for k in branches)


# ---------------------------------------------------------------------------- policy
def policy_rollouts(obs: Observer, pose0: np.ndarray, ctx: ObserverContext,
                    u_odo: np.ndarray, z: np.ndarray, mask: np.ndarray, plant: PolicyPlant,
                    horizons: Sequence[int], warmup: int = 10, stride: int = 10,
                    keep_traces: bool = False,
                    progress: Callable[[], None] | None = None,
                    intervals: Sequence[int | None] = (None,)) -> RolloutResult:
    """Policy-coupled rollouts for every horizon x update interval; errors keyed (H, k).

    Log arrays as in ``measured_rollouts``; ``plant`` carries the true states, the
    controller's goals and the odometry noise (and, for an interval other than inf, the
    sensing). The predicted pose drives the time-indexed pure pursuit, the clipped
    command moves a copy of the true plant, and the observer gets that command's
    odometry; with interval k it also gets, at rollout steps h with h % k == 0, what the
    deployed sensor measures from the plant copy at that log step (the run's own noise,
    landmark subset, range and outage windows). k = None (inf): no measurement.

    Every interval rolls the same forks in one lockstep batch (row (f, j, b): fork f,
    interval j, run b); with the single interval inf the batch is the one without
    intervals, row f * B + b.
    """
    B, T = u_odo.shape[:2]
    Hs = sorted(dict.fromkeys(int(H) for H in horizons))
    ks = list(dict.fromkeys(None if k is None else int(k) for k in intervals))
    if not ks:
        raise ValueError("no update interval given")
    check_grid(T, [(H, k) for H in Hs for k in ks], warmup, stride)
    if plant.timing not in TIMINGS:
        raise ValueError(f"unknown timing {plant.timing!r}")
    if plant.sensing is None and any(k is not None for k in ks):
        raise ValueError("policy rollouts with measurements need the plant's sensing")
    tick = progress or (lambda: None)
    nK = len(ks)
    R = nK * B  # pseudo-run j * B + b: run b with interval ks[j]
    fk = _Forks.make(fork_steps(T, Hs[0], warmup, stride), R)
    est, state0 = _replay_forks(obs, pose0, ctx, u_odo, z, mask, fk.forks, tick)

    H_max, need = _horizon_plan(Hs, fk, T)
    col = _Collector(Hs, fk, T, keep_traces, pose0.shape[1])
    robot = plant.plant if plant.plant is not None else \
        Unicycle(plant.v_limits, plant.omega_limits)
    law = plant.law if plant.law is not None else {"lookahead": plant.lookahead}
    n = need[0]
    rows = np.arange(n)
    run, t, kj = fk.run[:n] % B, fk.t[:n], fk.run[:n] // B
    state = take_state(state0, (rows // R) * B + run)  # the fork's kept state, per interval
    s = plant.states[run, t + 1]  # where the logged plant is after step t
    seen = est[run, t]  # the observer's output e_t, what the controller sees first
    # goals[r, h] = goal of log step t_r + h (clamped past the log end; never used there)
    steps = np.minimum(t[:, None] + np.arange(H_max + 1)[None, :], T - 1)
    goals = plant.goals[run[:, None], steps]
    params = {p: v[run] for p, v in plant.params.items()}
    v_cmd = plant.v_cmd[run]
    k_of = np.array([0 if k is None else k for k in ks], dtype=np.int64)[kj]  # 0: inf
    z_none = np.zeros((n, *z.shape[2:]))
    m_none = np.zeros((n, mask.shape[2]), dtype=bool)
    # the command held before the fork's first rollout step (a rate limit starts from it)
    u_prev = plant.u_cmd[run, t] if plant.u_cmd is not None else robot.initial_command(n)
    dead = None
    if robot.can_crash:  # a copy of a crashed plant stays crashed
        dead = plant.dead[run, t + 1].copy() if plant.dead is not None else \
            np.zeros(n, dtype=bool)
    for h in range(1, H_max + 1):
        if need[h - 1] < n:
            n = need[h - 1]
            state = take_state(state, np.arange(n))
            run, t, s, seen, goals, v_cmd = run[:n], t[:n], s[:n], seen[:n], goals[:n], v_cmd[:n]
            k_of, u_prev = k_of[:n], u_prev[:n]
            dead = None if dead is None else dead[:n]
            params = {p: v[:n] for p, v in params.items()}
        # The plant's time-indexed policy law on its reference for log step t + h (the
        # unicycle's: the time-indexed pure pursuit's steering law on its goal).
        u = robot.clip(robot.policy_law(goals[:, h], seen, v_cmd, law) if plant.policy is None
                       else plant.policy(goals[:, h], seen), u_prev)
        uo = robot.proprioception(s, u, plant.dt, params, plant.odo_noise[run, t + h], dead)
        s_next = robot.step(s, u, plant.dt)
        if dead is not None:
            if dead.any():
                s_next[dead] = s[dead]
            dead = dead | robot.crashed(s_next)
        zz, mm = z_none[:n], m_none[:n]
        deliver = (k_of > 0) & (h % np.maximum(k_of, 1) == 0)
        if deliver.any():
            assert plant.sensing is not None  # checked above: finite intervals need it
            d = np.flatnonzero(deliver)
            s_meas = s if plant.timing == "paper" else s_next
            zd, md = plant.sensing.sense(s_meas[d], run[d], t[d] + h)
            zz, mm = zz.copy(), mm.copy()
            zz[d], mm[d] = zd, md
        state, seen = obs.step(state, uo, zz, mm)
        col.add(h, seen, s if plant.timing == "paper" else s_next)
        s, u_prev = s_next, u
        tick()
    errors = {}
    for j, k in enumerate(ks):
        for H in Hs:
            e = col.result(H, k, "policy")
            if nK > 1:
                e = _rows(e, slice(j * B, (j + 1) * B))
            errors[(H, k)] = e
    return RolloutResult(replay_est=est, errors=errors)


def _rows(e: RolloutErrors, sl: slice) -> RolloutErrors:
    """The errors of runs ``sl`` (a block of pseudo-runs) as a RolloutErrors of B runs."""
    import dataclasses

    return dataclasses.replace(
        e, pos_err_m=e.pos_err_m[sl], head_err_rad=e.head_err_rad[sl],
        est=None if e.est is None else e.est[sl], truth=None if e.truth is None else e.truth[sl])
