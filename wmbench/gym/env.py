"""``wmbench/Track-v0``: one closed-loop run as a Gymnasium environment, and its native
vector environment (docs/integrations.md: "A Gymnasium environment").

Both drive wmbench's own step loop (``wmbench.protocols.episode.ClosedLoop``) with the
policy's commands instead of the scenario's controller: the plant clips them, steps,
emits its proprioception and senses, the observer steps, and its estimate is the next
observation. The world of (condition, seed) is the one ``wmbench closedloop`` draws
(``wmbench.sim.noise.draw_world``, protocol ``closedloop``), so driving the environment
with :meth:`TrackEnv.expert_action` (the scenario's controller on the estimate) with
``terminate_at_end=False, terminate_on_crash=False, divergence_m=None`` (nothing ends an
episode before the scenario's steps) is ``wmbench closedloop``, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from wmbench.errors import WmbenchError
from wmbench.protocols.episode import ClosedLoop
from wmbench.sim.geometry import wrap

if TYPE_CHECKING:
    from wmbench.config import Condition
    from wmbench.observers.registry import ObserverSpec
    from wmbench.runs.base import Episode
    from wmbench.scenario import Scenario

PROTOCOL = "closedloop"  # the noise streams of wmbench closedloop
OBS_EXTRA = ("proprio", "measurements")  # what obs_extra may add to the estimate
EFFORT_WEIGHT = 0.01  # default effort weight of the reward, per (control unit)^2
EFFORT_MAX = 1e6  # the largest effort weight accepted
DIVERGENCE_M = 3.0  # default: terminated once the tracking error passes 3 m
END_RADIUS_M = 0.25  # the path's end is reached within this distance of its last sample
END_WINDOW = 10  # path samples ahead the progress along the path may move per step
OBS_BOUND = 100.0  # default bound of every observation component but angles and masks
SEED_MAX = 2**31 - 1  # seeds drawn for episodes after the first: 0..SEED_MAX-1


@dataclass(frozen=True)
class TrackConfig:
    """The validated keyword arguments of ``wmbench/Track-v0`` (:func:`track_config`)."""

    scenario: Scenario
    condition: Condition
    observer: ObserverSpec
    params: Any  # a learned observer's tensors (None for the others)
    episode: Episode  # the scenario's steps, timing "paper", its default controller
    effort_weight: float
    progress_weight: float
    obs_extra: tuple[str, ...]
    terminate_at_end: bool
    terminate_on_crash: bool
    divergence_m: float | None
    obs_bound: float
    seed: int

    @property
    def has_end(self) -> bool:
        """The path ends (the scenario's progress stops at its last sample)."""
        return self.terminate_at_end and self.scenario.path_end == "stop"

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of one observation: the estimate (angles in [-pi, pi], the rest
        within +-obs_bound), then the proprioception (+-obs_bound), then per channel its
        two values (+-obs_bound) and, after all channels, the mask (0 or 1)."""
        lay, b = self.scenario.plant.layout, self.obs_bound
        hi = [math.pi if q.angle else b for q in lay.state]
        lo = [-h for h in hi]
        if "proprio" in self.obs_extra:
            lo += [-b] * lay.n_proprio
            hi += [b] * lay.n_proprio
        if "measurements" in self.obs_extra:
            C = self.scenario.n_channels
            lo += [-b] * (2 * C) + [0.0] * C
            hi += [b] * (2 * C) + [1.0] * C
        return np.array(lo), np.array(hi)

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of one command: the plant's actuator limits (``control_limits``)."""
        return control_limits(self.scenario.plant)


def control_limits(plant) -> tuple[np.ndarray, np.ndarray]:
    """The actuator limits of a plant's controls (its layout's order), as its ``clip``
    applies them: the unicycle's (v, omega), the car's (speed, steering angle), the
    quadrotor's two thrusts. A plant with its own ``control_limits()`` gives them."""
    own = getattr(plant, "control_limits", None)
    if callable(own):
        lo, hi = own()
    elif plant.kind == "unicycle":
        lo, hi = (plant.v_lim[0], plant.w_lim[0]), (plant.v_lim[1], plant.w_lim[1])
    elif plant.kind == "bicycle":
        lo, hi = (plant.speed[0], -plant.max_steer), (plant.speed[1], plant.max_steer)
    elif plant.kind == "quadrotor2d":
        lo, hi = (0.0, 0.0), (plant.t_max, plant.t_max)
    else:
        raise WmbenchError(f"the {plant.kind} plant does not say its actuator limits "
                           "(give it a control_limits() method)")
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


def track_config(scenario: Any = None, condition: Any = "nominal", observer: Any = "ekf", *,
                 seed: int = 0, effort_weight: float = EFFORT_WEIGHT,
                 progress_weight: float = 0.0, obs_extra: Any = (),
                 terminate_at_end: bool = True, terminate_on_crash: bool = True,
                 divergence_m: float | None = DIVERGENCE_M, obs_bound: float = OBS_BOUND,
                 store: Any = None, conditions_file: Any = None) -> TrackConfig:
    """Validate the keyword arguments (one ``WmbenchError`` naming the value and the
    choices for a bad one) and build what the environment needs.

    ``scenario``: a name, a TOML path or a Scenario (default: the paper's);
    ``condition``: one condition of the scenario's plant (``conditions_file``: another
    conditions file); ``observer``: one observer name (a learned one reads its
    checkpoint from ``store``, default ./artifacts or $WMBENCH_STORE).
    """
    from wmbench import api
    from wmbench.observers.registry import resolve
    from wmbench.runs.base import Episode
    from wmbench.runs.kinds.learned import observer_params

    sc = scenario if hasattr(scenario, "plant") else api.load(scenario)
    if hasattr(condition, "params") and hasattr(condition, "name"):
        conds = [condition]
    else:
        if not isinstance(condition, str) or not condition.strip() or "," in condition:
            raise WmbenchError(f"condition must be one condition name, got {condition!r}")
        try:
            conds = api.conditions(condition, conditions_file, sc)
        except WmbenchError as e:  # name the conditions themselves, not only the groups
            from wmbench.config import load_conditions

            names = load_conditions(conditions_file, sc.axes).conditions
            raise WmbenchError(f"{e}; conditions: {', '.join(names)}") from None
        if len(conds) != 1:
            raise WmbenchError(f"condition {condition!r} is a group of {len(conds)} "
                               f"conditions ({', '.join(c.name for c in conds)}); give one")
    if hasattr(observer, "make") and hasattr(observer, "identity"):
        specs = [observer]
    else:
        if not isinstance(observer, str) or not observer.strip():
            raise WmbenchError(f"observer must be one observer name, got {observer!r}")
        specs = resolve([observer], sc)
        if len(specs) != 1:
            raise WmbenchError(f"observer {observer!r} is a group of {len(specs)} observers "
                               f"({', '.join(s.name for s in specs)}); give one")
    ep = Episode(scenario=sc)
    cond = conds[0]
    from wmbench.runs.base import check_condition

    check_condition(cond, ep)
    extra = (obs_extra,) if isinstance(obs_extra, str) else tuple(obs_extra)
    bad = [x for x in extra if x not in OBS_EXTRA]
    if bad or len(set(extra)) != len(extra):
        raise WmbenchError(f"obs_extra {extra!r}: each of {', '.join(OBS_EXTRA)} at most "
                           f"once, got {', '.join(map(repr, bad)) or 'a repeat'}")
    w = _number("effort_weight", effort_weight, 0.0, EFFORT_MAX)
    wp = _number("progress_weight", progress_weight, 0.0, EFFORT_MAX)
    div = None if divergence_m is None else _number("divergence_m", divergence_m, 0.0, 1e6,
                                                    strict=True)
    bound = _number("obs_bound", obs_bound, 0.0, 1e12, strict=True)
    for name, flag in (("terminate_at_end", terminate_at_end),
                       ("terminate_on_crash", terminate_on_crash)):
        if not isinstance(flag, bool):
            raise WmbenchError(f"{name} must be True or False, got {flag!r}")
    seed = _seed(seed)
    spec = specs[0]
    params = None
    if spec.model is not None:
        st = api.open_store(store)
        try:
            params = observer_params(st, spec)
        except WmbenchError as e:
            import shlex

            from wmbench.runs.kinds.learned import CheckpointUnit

            how = f"{CheckpointUnit(spec.model).command()} --store {shlex.quote(str(st.root))}"
            raise WmbenchError(f"observer {spec.name!r} needs its trained checkpoint in the "
                               f"store {st.root} ({e}); make it with: {how}") from None
    return TrackConfig(sc, cond, spec, params, ep, w, wp, tuple(x for x in OBS_EXTRA if x in extra),
                       terminate_at_end, terminate_on_crash, div, bound, seed)


def _number(name: str, v: Any, lo: float, hi: float, strict: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer) \
            or not math.isfinite(float(v)) or (float(v) <= lo if strict else float(v) < lo) \
            or float(v) > hi:
        rel = ">" if strict else ">="
        raise WmbenchError(f"{name} must be a finite number {rel} {lo:g} and <= {hi:g}, "
                           f"got {v!r}")
    return float(v)


def _seed(s: Any) -> int:
    if isinstance(s, bool) or not isinstance(s, int | np.integer) or not 0 <= int(s) < 2**63:
        raise WmbenchError(f"seed must be an integer in 0..2**63-1, got {s!r}")
    return int(s)


# ---------------------------------------------------------------------------- runs
class _Runs:
    """B closed-loop runs of one config stepped together (one ``ClosedLoop``): the
    environment's side of them (observation, reward, termination, the expert)."""

    def __init__(self, cfg: TrackConfig, seeds: list[int]) -> None:
        from wmbench.runs.base import make_observer
        from wmbench.sim.noise import draw_world

        sc, ep = cfg.scenario, cfg.episode
        T = int(ep.n_steps or sc.steps)
        world = draw_world([cfg.condition] * len(seeds), seeds, PROTOCOL, T, False, sc)
        self.cfg = cfg
        self.loop = ClosedLoop(world, sc, ep.timing, [make_observer(cfg.observer, cfg.params)],
                               record_sensing="measurements" in cfg.obs_extra)
        self.B = len(seeds)
        self._ctrl: Any = None
        self._expert: tuple[int, Any, np.ndarray] | None = None  # (k, state, command)
        self.progress = np.zeros(self.B, dtype=np.int64)  # nearest path sample so far
        self.ct = np.zeros(self.B)

    # -- the expert ---------------------------------------------------------------------
    def expert_action(self) -> np.ndarray:
        """(B, n_u) the scenario's controller on the current estimate (unclipped, as the
        closed loop hands it to the plant); its state moves on when the step is taken."""
        loop = self.loop
        if self._ctrl is None:
            ep = self.cfg.episode
            self._ctrl = self.cfg.scenario.make_controller(ep.controller, loop.path,
                                                           loop.v_cmd, loop.n_steps)
            self._cstate = self._ctrl.init(self.B)
        if self._expert is None or self._expert[0] != loop.k:
            cstate, u = self._ctrl.act(self._cstate, loop.pose_seen, loop.k)
            self._expert = (loop.k, cstate, u)
        return self._expert[2].copy()

    # -- a step -------------------------------------------------------------------------
    def step(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply commands u (B, n_u); returns reward (B,), terminated (B,), truncated (B,)."""
        loop, cfg = self.loop, self.cfg
        if self._expert is not None and self._expert[0] == loop.k:
            self._cstate = self._expert[1]  # the controller acted at this step
        k = loop.k
        loop.step(np.asarray(u, dtype=float).reshape(self.B, -1))
        target = loop.target[k]  # the true state step k is scored against
        self.ct = ct = self.tracking_error(target, k)
        ua = loop.u  # the command as it reached the plant
        reward = -(ct * ct + cfg.effort_weight * (ua * ua).sum(-1))
        gained = self._advance(loop.s)
        if cfg.progress_weight:
            reward = reward + cfg.progress_weight * gained
        term = np.zeros(self.B, dtype=bool)
        if loop.dead is not None and cfg.terminate_on_crash:
            term |= loop.dead
        if cfg.divergence_m is not None:
            term |= ~(ct <= cfg.divergence_m)  # NaN (a lost plant) diverges too
        if cfg.has_end:
            xy = loop.path.xy
            last = np.hypot(*(xy[:, -1] - loop.s[:, :2]).T)
            term |= (self.progress == xy.shape[1] - 1) & (last <= END_RADIUS_M)
        trunc = np.full(self.B, loop.k >= loop.n_steps) & ~term
        return reward, term, trunc

    def tracking_error(self, target: np.ndarray, k: int) -> np.ndarray:
        """(B,) m the plant's tracking error of the scored true states at step k, as
        ``closedloop_metrics`` measures it (``Plant.tracking_error``)."""
        plant, sc, loop = self.cfg.scenario.plant, self.cfg.scenario, self.loop
        pos = target[:, None, :2]
        if not plant.path_tracking:  # a time-indexed error: measured at step k's index
            pos = np.broadcast_to(pos, (self.B, k + 1, 2))
        return plant.tracking_error(loop.path, pos, sc.cross_track, loop.timing)[:, -1]

    def _advance(self, s: np.ndarray) -> np.ndarray:
        """(B,) m the arc length gained along the path: the progress (a path sample index,
        never decreasing) moves to the sample nearest the true position s among itself
        and the next END_WINDOW samples (so a path that crosses itself is followed, not
        jumped along)."""
        path = self.loop.path
        n = path.n
        idx = np.minimum(self.progress[:, None] + np.arange(END_WINDOW + 1)[None], n - 1)
        b = np.arange(self.B)[:, None]
        d = np.hypot(*(path.xy[b, idx] - s[:, None, :2]).transpose(2, 0, 1))
        new = idx[np.arange(self.B), np.argmin(np.nan_to_num(d, nan=np.inf), axis=1)]
        rows = np.arange(self.B)
        gained = path.arc[rows, new] - path.arc[rows, self.progress]
        self.progress = new
        return gained

    # -- what the policy sees -----------------------------------------------------------
    def observation(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(B, obs) the estimate (angles wrapped), then what obs_extra asks for, clipped to
        the observation box."""
        loop, cfg = self.loop, self.cfg
        lay = cfg.scenario.plant.layout
        est = np.array(loop.pose_seen, dtype=float)
        est[:, lay.angles] = wrap(est[:, lay.angles])
        parts = [est]
        if "proprio" in cfg.obs_extra:
            parts.append(np.zeros((self.B, lay.n_proprio)) if loop.uo is None else loop.uo)
        if "measurements" in cfg.obs_extra:
            C = cfg.scenario.n_channels
            if loop.z:
                z, m = loop.z[0]
            else:
                z, m = np.zeros((self.B, C, 2)), np.zeros((self.B, C), dtype=bool)
            parts += [z.reshape(self.B, -1), m.astype(float)]
        obs = np.concatenate(parts, axis=1)
        return np.clip(np.nan_to_num(obs, nan=0.0), lo, hi)

    def info(self) -> dict[str, np.ndarray]:
        """Per run: the true state now, the true state the step was scored against, its
        tracking error (m), the arc length (m) of the progress along the path and the
        step count."""
        loop = self.loop
        k = loop.k
        scored = loop.target[k - 1] if k else loop.s
        return {"state": loop.s.copy(), "scored_state": scored.copy(),
                "cross_track_m": self.ct.copy(),
                "progress_m": loop.path.arc[np.arange(self.B), self.progress],
                "step": np.full(self.B, k)}


# ---------------------------------------------------------------------------- single env
class TrackEnv(gym.Env):
    """One closed-loop run of a wmbench scenario (``gym.make("wmbench/Track-v0", ...)``).

    observation: the observer's estimate (the plant's state layout, angles wrapped to
    [-pi, pi]), with ``obs_extra`` also the proprioception and the current measurements
    (values per channel, then the mask); a float64 Box clipped to +-``obs_bound``.
    action: the plant's controls (``scenario.plant.layout.control``), a Box with its
    actuator limits; the plant's own ``clip`` applies them (and any rate limit).
    reward: -(e^2 + effort_weight |u|^2) + progress_weight p, e the plant's tracking error
    (m) of the scored true state, u the applied command, p the arc length (m) the run
    gained along the path this step (``progress_weight`` 0 by default). terminated: the path's end reached (a path whose
    progress stops there, unless ``terminate_at_end=False``), e > ``divergence_m``
    (None: never) or the plant crashed (unless ``terminate_on_crash=False``); truncated
    at the scenario's steps.
    ``reset(seed=s)``: the world of (condition, s) of ``wmbench closedloop``; a reset
    without a seed draws the next episode's seed from the environment's generator (the
    first one: the ``seed`` keyword argument).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: Any = None, condition: Any = "nominal", observer: Any = "ekf",
                 **kwargs: Any) -> None:
        self.config = cfg = track_config(scenario, condition, observer, **kwargs)
        self._lo, self._hi = cfg.observation_bounds()
        self.observation_space = spaces.Box(self._lo, self._hi, dtype=np.float64)
        alo, ahi = cfg.action_bounds()
        self.action_space = spaces.Box(alo, ahi, dtype=np.float64)
        self.runs: _Runs | None = None
        self.episode_seed: int | None = None
        self._done = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = _seed(seed)
        elif self.runs is None:
            seed = self.config.seed  # the first episode: the seed keyword argument
        if seed is not None:
            super().reset(seed=seed)
            self.episode_seed = seed
        else:
            self.episode_seed = int(self.np_random.integers(0, SEED_MAX))
        self.runs = _Runs(self.config, [self.episode_seed])
        self._done = False
        return self.runs.observation(self._lo, self._hi)[0], _row(self.runs.info(), 0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        runs = self._need()
        if self._done:
            raise WmbenchError("the episode is over: call reset()")
        u = np.asarray(action, dtype=float)
        if u.shape != self.action_space.shape:
            raise WmbenchError(f"action must have shape {self.action_space.shape}, "
                               f"got {u.shape}")
        r, term, trunc = runs.step(u[None])
        self._done = bool(term[0] or trunc[0])
        return (runs.observation(self._lo, self._hi)[0], float(r[0]), bool(term[0]),
                bool(trunc[0]), _row(runs.info(), 0))

    def expert_action(self) -> np.ndarray:
        """The scenario's controller acting on the current estimate: stepping with it is
        ``wmbench closedloop``'s step."""
        return self._need().expert_action()[0]

    def _need(self) -> _Runs:
        if self.runs is None:
            raise WmbenchError("call reset() first")
        return self.runs


def _row(info: dict[str, np.ndarray], i: int) -> dict[str, Any]:
    return {k: (v[i].copy() if v.ndim > 1 else v[i].item()) for k, v in info.items()}


# ---------------------------------------------------------------------------- vector env
class TrackVectorEnv(VectorEnv):
    """``num_envs`` runs of ``wmbench/Track-v0`` stepped on the batch axis
    (``gym.make_vec("wmbench/Track-v0", num_envs=N, vectorization_mode=
    "vector_entry_point", ...)``): env i's first episode has seed (seed + i), or
    ``seeds[i]`` of a list given to ``reset``; a later episode of env i draws its seed
    from env i's own generator, as a single env does (so it equals a ``SyncVectorEnv``
    of single envs).

    Autoreset: ``AutoresetMode.NEXT_STEP``. The step after env i ended returns env i's
    first observation of its next episode (reward 0, not terminated, not truncated) and
    ignores its action. Runs that start together step in one ``ClosedLoop``; envs reset
    at the same step start a new one, so there are as many as distinct start steps
    alive (one while no episode ends early).
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: Any = None, condition: Any = "nominal",
                 observer: Any = "ekf", **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise WmbenchError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.config = cfg = track_config(scenario, condition, observer, **kwargs)
        self.num_envs = num_envs
        self._lo, self._hi = cfg.observation_bounds()
        self.single_observation_space = spaces.Box(self._lo, self._hi, dtype=np.float64)
        alo, ahi = cfg.action_bounds()
        self.single_action_space = spaces.Box(alo, ahi, dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._groups: list[tuple[_Runs, np.ndarray]] = []  # (runs, env of each row)
        self._where = np.zeros((num_envs, 2), dtype=np.int64)  # env -> (group, row)
        self._rngs: list[np.random.Generator] = []
        self._ended = np.zeros(num_envs, dtype=bool)
        self.episode_seeds = np.zeros(num_envs, dtype=np.int64)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        N = self.num_envs
        if seed is None and not self._rngs:
            seed = self.config.seed
        if seed is None:
            seeds = [int(g.integers(0, SEED_MAX)) for g in self._rngs]
        else:
            seeds = [_seed(seed) + i for i in range(N)] if not isinstance(seed, list | tuple) \
                else [_seed(s) for s in seed]
            if len(seeds) != N:
                raise WmbenchError(f"reset(seed=...) needs {N} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        envs = np.arange(N)
        self._groups = []
        self._start(envs, seeds)
        self._ended[:] = False
        runs = self._groups[0][0]
        info: dict[str, np.ndarray] = {}
        _put(info, runs.info(), envs, np.ones(N, dtype=bool), N)
        return runs.observation(self._lo, self._hi), info

    def _start(self, envs: np.ndarray, seeds: list[int]) -> _Runs:
        runs = _Runs(self.config, seeds)
        self._where[envs] = np.stack([np.full(len(envs), len(self._groups)),
                                      np.arange(len(envs))], axis=1)
        self._groups.append((runs, envs))
        self.episode_seeds[envs] = seeds
        return runs

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        if not self._groups:
            raise WmbenchError("call reset() first")
        N = self.num_envs
        a = np.asarray(actions, dtype=float)
        if a.shape != self.action_space.shape:
            raise WmbenchError(f"actions must have shape {self.action_space.shape}, "
                               f"got {a.shape}")
        obs = np.empty((N, self._lo.shape[0]))
        rew, term, trunc = np.zeros(N), np.zeros(N, dtype=bool), np.zeros(N, dtype=bool)
        info: dict[str, np.ndarray] = {}
        restart = np.flatnonzero(self._ended)
        live = []
        for gi, (runs, envs) in enumerate(self._groups):
            mine = (self._where[envs, 0] == gi) & ~self._ended[envs]
            if not mine.any():
                continue
            u = runs.loop.u_prev.copy()  # rows no env reads any more: their last command
            u[mine] = a[envs[mine]]
            r, te, tr = runs.step(u)
            e = envs[mine]
            obs[e] = runs.observation(self._lo, self._hi)[mine]
            rew[e], term[e], trunc[e] = r[mine], te[mine], tr[mine]
            _put(info, runs.info(), e, mine, N)
            live.append((runs, envs))
        self._groups = live
        self._where[:, 0] = -1
        for gi, (_, envs) in enumerate(self._groups):
            self._where[envs, 0] = gi
        if restart.size:  # NEXT_STEP autoreset: their next episode's first observation
            runs = self._start(restart, [int(self._rngs[i].integers(0, SEED_MAX))
                                         for i in restart])
            every = np.ones(len(restart), dtype=bool)
            obs[restart] = runs.observation(self._lo, self._hi)
            _put(info, runs.info(), restart, every, N)
        self._ended = term | trunc
        return obs, rew, term, trunc, info

    def expert_action(self) -> np.ndarray:
        """(num_envs, n_u) the scenario's controller on each env's current estimate (an
        env about to be reset gets zeros: its action is ignored)."""
        out = np.zeros((self.num_envs, self.config.scenario.plant.layout.n_control))
        for gi, (runs, envs) in enumerate(self._groups):
            mine = (self._where[envs, 0] == gi) & ~self._ended[envs]
            if mine.any():
                out[envs[mine]] = runs.expert_action()[mine]
        return out


def _put(info: dict[str, np.ndarray], part: dict[str, np.ndarray], envs: np.ndarray,
         rows: np.ndarray, N: int) -> None:
    """Vector info: each key's values at ``envs`` (from ``part``'s ``rows``), and the
    Gymnasium mask ``_key`` of the envs that have it."""
    for k, v in part.items():
        if k not in info:
            info[k] = np.zeros((N, *v.shape[1:]), dtype=v.dtype)
            info[f"_{k}"] = np.zeros(N, dtype=bool)
        info[k][envs] = v[rows]
        info[f"_{k}"][envs] = True
