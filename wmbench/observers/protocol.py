"""The observer protocol: the public API through which any predictive model plugs in.

An observer is a pair of pure functions on arrays with a leading batch axis B::

    state = obs.init(pose0, ctx)                     # pose0 (B, n), ctx per-run constants
    state, pose = obs.step(state, u_odo, z, mask)    # u_odo (B, p), z (B, C, 2), mask (B, C)

``state`` is a flat ``dict[str, np.ndarray]`` whose every value has the batch
axis first; ``step`` never mutates it. Forking for rollouts is therefore
indexing (``take_state(state, idx)``), and thousands of runs step in lockstep.
Per-run constants an observer needs later (its noise model, say) belong in the
state, so that a forked state carries them along.

The shapes are the plant's (``ctx.plant.layout``, wmbench.sim.plants): n state
components (the unicycle's x, y in m and heading in rad, n = 3; the quadrotor's six),
p proprioceptive ones (the unicycle's odometry (v m/s, omega rad/s), p = 2; the
quadrotor's IMU, p = 3) and C exteroceptive channels (one per landmark: range m,
bearing rad; the quadrotor's position fix first), zeros where mask is False. Angles
are wrapped to (-pi, pi]. An observer says which plants it supports with a ``plants``
attribute (a tuple of plant kinds; without one: the unicycle only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

State = dict[str, np.ndarray]


_UNICYCLE_TOLD = ("sig_v", "sig_w", "sig_r", "sig_b")


@dataclass(frozen=True)
class ObserverContext:
    """What an observer may know about the world: the plant (``plant``, a
    wmbench.sim.plants.Plant: its layout, parameters and dynamics), the condition's
    nominal noise levels the plant tells observers (``noise``: name -> (B,); the
    unicycle's sig_v, sig_w, sig_r, sig_b are also fields), the landmark map (K, 2) m
    and the time step dt s of the scenario. Observers are not told biases, scale errors
    or slip.
    """

    sig_v: np.ndarray
    sig_w: np.ndarray
    sig_r: np.ndarray
    sig_b: np.ndarray
    landmarks: np.ndarray  # (K, 2) m
    dt: float
    plant: Any = None  # None: the unicycle
    noise: dict[str, np.ndarray] | None = None  # None: the four sigmas above

    def __post_init__(self) -> None:
        if self.plant is None:
            from wmbench.sim.plants import UNICYCLE

            object.__setattr__(self, "plant", UNICYCLE)
        if self.noise is None:
            object.__setattr__(self, "noise", {k: getattr(self, k) for k in _UNICYCLE_TOLD})

    @classmethod
    def from_params(cls, params: dict[str, np.ndarray], landmarks: np.ndarray,
                    dt: float, plant: Any = None) -> ObserverContext:
        """The context of runs with condition values ``params`` (name -> (B,))."""
        told = _UNICYCLE_TOLD if plant is None else plant.axes.told
        noise = {k: np.asarray(params[k], dtype=float) for k in told}
        B = len(next(iter(params.values())))
        sig = {k: noise[k] if k in noise else np.zeros(B) for k in _UNICYCLE_TOLD}
        return cls(**sig, landmarks=landmarks, dt=dt, plant=plant, noise=noise)

    def take(self, idx) -> ObserverContext:
        """The context of a subset of runs (idx: slice or index array)."""
        assert self.noise is not None
        return ObserverContext(self.sig_v[idx], self.sig_w[idx], self.sig_r[idx],
                               self.sig_b[idx], self.landmarks, self.dt, self.plant,
                               {k: v[idx] for k, v in self.noise.items()})

    def told(self, name: str) -> np.ndarray:
        """The nominal noise level ``name`` (B,) (WmbenchError-free KeyError if untold)."""
        assert self.noise is not None
        return self.noise[name]


@runtime_checkable
class Observer(Protocol):
    """What wmbench needs from a predictive state model."""

    name: str

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State: ...

    def step(self, state: State, u_odo: np.ndarray, z: np.ndarray,
             mask: np.ndarray) -> tuple[State, np.ndarray]: ...


def take_state(state: State, idx: np.ndarray) -> State:
    """Fork/select runs: index every leaf along the batch axis (copies, never views)."""
    return {k: v[idx] for k, v in state.items()}


def concat_states(states: list[State]) -> State:
    """Concatenate states of the same observer along the batch axis."""
    return {k: np.concatenate([s[k] for s in states], axis=0) for k in states[0]}
