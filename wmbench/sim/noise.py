"""Per-run randomness, drawn up front (common random numbers).

Every (protocol, condition, seed) owns a generator derived from a SeedSequence
whose entropy hashes those three labels. All noise that does not depend on the
state (odometry and sensing noise, outage phase, active landmark subset, path
amplitude and speed) is drawn from it before the episode starts, so

* every observer run on a (condition, seed) sees exactly the same noise, and
* a run's numbers do not depend on which other runs share its batch.

The noise is keyed by the protocol, the condition's name and the seed, not by the
scenario: two scenarios see the same noise (common random numbers across worlds).

Each quantity draws from its own child stream, so a longer episode extends the
noise of a shorter one instead of reshuffling it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, TypedDict

import numpy as np

from wmbench.config import Condition
from wmbench.sim.seeding import PCG64State, Streams, child_states
from wmbench.vocabulary import OUTAGES


class Scenario(Protocol):
    """What the noise draw reads of a scenario (``wmbench.scenario.Scenario``, a layer
    above: the numerical core takes it as given)."""

    @property
    def K(self) -> int: ...

    @property
    def speed(self) -> float: ...

    @property
    def expert_speed(self) -> tuple[float, float]: ...

    def expert_ranges(self) -> list[tuple[str, float, float]]: ...

    def path_numbers(self) -> dict[str, float]: ...

    @property
    def plant(self) -> Any: ...


PARAMS = ("sig_v", "sig_w", "slip", "gyro_bias", "sig_r", "sig_b", "dropout_len",
          "dropout_period", "n_landmarks", "sensor_range")
N_STREAMS = 5  # child streams per run: landmarks, phase, path, odometry, measurement
# (a plant with further per-step draws has more: ``Plant.n_streams``, ``Plant.extra_draws``)


def run_entropy(protocol: str, label: str, seed: int) -> list[int]:
    """The entropy of one run's SeedSequence (four 32-bit words), from stable text labels
    (not Python's hash())."""
    digest = hashlib.sha256(f"wmbench|{protocol}|{label}|{int(seed)}".encode()).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


def run_seed_sequence(protocol: str, label: str, seed: int) -> np.random.SeedSequence:
    """The SeedSequence of one run."""
    return np.random.SeedSequence(run_entropy(protocol, label, seed))


@dataclass(frozen=True)
class World:
    """Everything random about a batch of B runs of T steps, plus their parameters."""

    params: dict[str, np.ndarray]  # each (B,): the condition axes (the unicycle's: PARAMS)
    path: dict[str, np.ndarray]  # per-run reference-path parameters, each (B,)
    v_cmd: np.ndarray  # (B,) m/s
    odo_noise: np.ndarray  # (B, T, P) standard normal, one per proprioceptive component
    meas_noise: np.ndarray  # (B, T, C, 2) standard normal, per exteroceptive channel
    phase: np.ndarray  # (B,) int, outage phase in [0, period)
    active: np.ndarray  # (B, K) bool, the run's active landmark subset
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # a plant's draws, (B, T)

    @property
    def batch(self) -> int:
        return self.v_cmd.shape[0]

    @property
    def n_steps(self) -> int:
        return self.odo_noise.shape[1]

    def take(self, idx: np.ndarray) -> World:
        """Select (or repeat) runs along the batch axis."""
        return World(
            params={k: v[idx] for k, v in self.params.items()},
            path={k: v[idx] for k, v in self.path.items()},
            extra={k: v[idx] for k, v in self.extra.items()},
            **{f.name: getattr(self, f.name)[idx] for f in fields(self)
               if f.name not in ("params", "path", "extra")},
        )

    def outage(self, convention: str) -> np.ndarray:
        """(B, T) bool: inside a periodic sensing-outage window.

        ``wrapped``: step k is dark iff (k - phase) mod period < dropout_len (a window
        wrapped around the start is dark too). ``paper`` (the authors'): windows
        [phase + j period, phase + j period + dropout_len), clipped to the episode;
        steps before the first window are sensed. period = dropout_period (conditions
        guarantee period >= dropout_len + 1).
        """
        k = np.arange(self.n_steps)[None, :]
        ln = self.params["dropout_len"][:, None].astype(int)
        per = self.params["dropout_period"][:, None].astype(int)
        dark = (np.mod(k - self.phase[:, None], per) < ln) & (ln > 0)
        if convention == "wrapped":
            return dark
        if convention == "paper":
            return dark & (k >= self.phase[:, None])
        raise ValueError(f"unknown outage convention {convention!r}; known: {OUTAGES}")


class RunDraw(TypedDict):
    """One run's draws, no batch axis (``stack_world`` stacks them into a World)."""

    path: dict[str, np.float64]  # reference-path parameters
    v_cmd: np.float64  # m/s
    odo_noise: np.ndarray  # (T, 2) standard normal
    meas_noise: np.ndarray  # (T, C, 2) standard normal
    phase: np.int64  # outage phase
    active: np.ndarray  # (K,) bool
    extra: dict[str, np.ndarray]  # a plant's further draws, (T,) each


def draw_run(params: dict[str, float], ss: np.random.SeedSequence, n_steps: int,
             scenario: Scenario, randomize_path: bool) -> RunDraw:
    """Draw one run's noise from its SeedSequence. Returns per-run arrays (no batch axis).

    The run's streams are ``default_rng(c) for c in ss.spawn(n)``, n the plant's
    ``n_streams`` (N_STREAMS for the unicycle), see ``_draw``.
    """
    children = ss.spawn(scenario.plant.n_streams)
    return _draw(params, lambda i: np.random.default_rng(children[i]), n_steps, scenario,
                 randomize_path)


def _draw(params: dict[str, float], stream: Callable[[int], np.random.Generator],
          n_steps: int, scenario: Scenario, randomize_path: bool) -> RunDraw:
    """One run's noise; ``stream(i)`` is the run's child stream i at its first draw, and
    each is used once, in order: 0 the active landmark subset, 1 the outage phase, 2 the
    path (uniforms: u[0] -> the first randomized path parameter, u[1] -> the commanded
    speed, u[2:] -> further randomized path parameters, in the family's order), 3 the
    odometry noise, 4 the measurement noise (one row per exteroceptive channel), then the
    plant's further draws (``Plant.extra_draws``: 5 the quadrotor's fix dropouts).
    """
    K = scenario.K
    plant = scenario.plant
    layout = plant.layout
    perm = stream(0).permutation(K)
    active = np.zeros(K, dtype=bool)
    active[perm[: int(params["n_landmarks"])]] = True
    phase = int(stream(1).integers(0, int(params["dropout_period"])))
    ranges = scenario.expert_ranges() if randomize_path else []
    u = stream(2).random(max(2, 1 + len(ranges)))
    path = {k: np.float64(v) for k, v in scenario.path_numbers().items()}
    if randomize_path:
        order = [0, *range(2, 1 + len(ranges))][: len(ranges)]  # none: nothing randomized
        for (name, lo, hi), i in zip(ranges, order, strict=True):
            path[name] = np.float64(lo + (hi - lo) * u[i])
        lo, hi = scenario.expert_speed
        v = lo + (hi - lo) * u[1]
    else:
        v = scenario.speed
    return RunDraw(
        path=path, v_cmd=np.float64(v),
        odo_noise=stream(3).standard_normal((n_steps, layout.n_proprio)),
        meas_noise=stream(4).standard_normal((n_steps, layout.n_channels(K), 2)),
        phase=np.int64(phase), active=active, extra=plant.extra_draws(stream, n_steps),
    )


def stack_world(param_rows: list[dict[str, float]], runs: list[RunDraw]) -> World:
    """Stack per-run draws into one World with a leading batch axis (the parameters of
    the first row's axes, in its order: the unicycle's are PARAMS)."""
    params = {p: np.array([row[p] for row in param_rows], dtype=float) for p in param_rows[0]}
    path = {k: np.array([r["path"][k] for r in runs], dtype=float) for k in runs[0]["path"]}
    return World(params=params, path=path, v_cmd=np.stack([r["v_cmd"] for r in runs]),
                 odo_noise=np.stack([r["odo_noise"] for r in runs]),
                 meas_noise=np.stack([r["meas_noise"] for r in runs]),
                 phase=np.stack([r["phase"] for r in runs]),
                 active=np.stack([r["active"] for r in runs]),
                 extra={k: np.stack([r["extra"][k] for r in runs]) for k in runs[0]["extra"]})


def draw_world(conditions: list[Condition], seeds: list[int], protocol: str, n_steps: int,
               randomize_path: bool, scenario: Scenario) -> World:
    """One run per (conditions[i], seeds[i]); noise from (protocol, condition name, seed).

    The same numbers as ``draw_run`` run by run; the child streams of every run are
    seeded at once (``wmbench.sim.seeding``) and drawn through one reusable generator.
    """
    rows = [c.params() for c in conditions]
    states = child_states([run_entropy(protocol, c.name, s)
                           for c, s in zip(conditions, seeds, strict=True)],
                          scenario.plant.n_streams)
    gen = Streams()
    runs = [_draw(row, _child_streams(gen, st), n_steps, scenario, randomize_path)
            for row, st in zip(rows, states, strict=True)]
    return stack_world(rows, runs)


def _child_streams(gen: Streams, states: list[PCG64State]) -> Callable[[int], np.random.Generator]:
    """``stream(i)`` of ``_draw`` for one run: ``gen`` set to the run's child stream i."""
    return lambda i: gen(states[i])
