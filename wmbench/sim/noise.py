"""Per-run randomness, drawn up front (common random numbers).

Every (protocol, condition, seed) owns a generator derived from a SeedSequence
whose entropy hashes those three labels. All noise that does not depend on the
state (odometry and sensing noise, outage phase, active landmark subset, path
amplitude and speed) is drawn from it before the episode starts, so

* every observer run on a (condition, seed) sees exactly the same noise, and
* a run's numbers do not depend on which other runs share its batch.

Each quantity draws from its own child stream, so a longer episode extends the
noise of a shorter one instead of reshuffling it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, fields

import numpy as np

from wmbench.config import Condition
from wmbench.sim.landmarks import K

PARAMS = ("sig_v", "sig_w", "slip", "gyro_bias", "sig_r", "sig_b", "dropout_len",
          "dropout_period", "n_landmarks", "sensor_range")

# Path family: the closed-loop task is fixed, the expert's is randomized (SPEC 4, 6).
EVAL_AMPLITUDE = 3.0  # m
EVAL_SPEED = 1.0  # m/s
EXPERT_AMPLITUDE = (2.5, 3.5)
EXPERT_SPEED = (0.9, 1.2)


def run_seed_sequence(protocol: str, label: str, seed: int) -> np.random.SeedSequence:
    """The SeedSequence of one run, from stable text labels (not Python's hash())."""
    digest = hashlib.sha256(f"wmbench|{protocol}|{label}|{int(seed)}".encode()).digest()
    return np.random.SeedSequence([int.from_bytes(digest[i : i + 4], "little")
                                   for i in range(0, 16, 4)])


@dataclass(frozen=True)
class World:
    """Everything random about a batch of B runs of T steps, plus their parameters."""

    params: dict[str, np.ndarray]  # each (B,), see PARAMS
    amplitude: np.ndarray  # (B,) m
    v_cmd: np.ndarray  # (B,) m/s
    odo_noise: np.ndarray  # (B, T, 2) standard normal (v, omega)
    meas_noise: np.ndarray  # (B, T, K, 2) standard normal (range, bearing)
    phase: np.ndarray  # (B,) int, outage phase in [0, period)
    active: np.ndarray  # (B, K) bool, the run's active landmark subset

    @property
    def batch(self) -> int:
        return self.amplitude.shape[0]

    @property
    def n_steps(self) -> int:
        return self.odo_noise.shape[1]

    def take(self, idx: np.ndarray) -> World:
        """Select (or repeat) runs along the batch axis."""
        return World(
            params={k: v[idx] for k, v in self.params.items()},
            **{f.name: getattr(self, f.name)[idx] for f in fields(self) if f.name != "params"},
        )

    def outage(self) -> np.ndarray:
        """(B, T) bool: inside a periodic sensing-outage window."""
        k = np.arange(self.n_steps)[None, :]
        ln = self.params["dropout_len"][:, None].astype(int)
        per = self.params["dropout_period"][:, None].astype(int)
        return (np.mod(k - self.phase[:, None], per) < ln) & (ln > 0)


def draw_run(params: dict[str, float], ss: np.random.SeedSequence, n_steps: int,
             randomize_path: bool) -> dict[str, np.ndarray]:
    """Draw one run's noise from its SeedSequence. Returns per-run arrays (no batch axis)."""
    s_perm, s_phase, s_path, s_odo, s_meas = (np.random.default_rng(c) for c in ss.spawn(5))
    perm = s_perm.permutation(K)
    active = np.zeros(K, dtype=bool)
    active[perm[: int(params["n_landmarks"])]] = True
    phase = int(s_phase.integers(0, int(params["dropout_period"])))
    amp_u, v_u = s_path.random(2)
    if randomize_path:
        amp = EXPERT_AMPLITUDE[0] + (EXPERT_AMPLITUDE[1] - EXPERT_AMPLITUDE[0]) * amp_u
        v = EXPERT_SPEED[0] + (EXPERT_SPEED[1] - EXPERT_SPEED[0]) * v_u
    else:
        amp, v = EVAL_AMPLITUDE, EVAL_SPEED
    return dict(
        amplitude=np.float64(amp), v_cmd=np.float64(v),
        odo_noise=s_odo.standard_normal((n_steps, 2)),
        meas_noise=s_meas.standard_normal((n_steps, K, 2)),
        phase=np.int64(phase), active=active,
    )


def stack_world(param_rows: list[dict[str, float]], runs: list[dict[str, np.ndarray]]) -> World:
    """Stack per-run draws into one World with a leading batch axis."""
    params = {p: np.array([row[p] for row in param_rows], dtype=float) for p in PARAMS}
    return World(params=params, **{k: np.stack([r[k] for r in runs]) for k in runs[0]})


def draw_world(conditions: list[Condition], seeds: list[int], protocol: str, n_steps: int,
               randomize_path: bool) -> World:
    """One run per (conditions[i], seeds[i]); noise from (protocol, condition name, seed)."""
    rows = [c.params() for c in conditions]
    runs = [draw_run(row, run_seed_sequence(protocol, c.name, s), n_steps, randomize_path)
            for c, s, row in zip(conditions, seeds, rows, strict=True)]
    return stack_world(rows, runs)
