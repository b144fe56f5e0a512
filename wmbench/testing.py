"""Conformance checks for observers: run them on any model before trusting its numbers.

``check_observer(obs)`` steps the observer on a small synthetic batch and checks
the protocol's promises: shapes and dtypes, finite wrapped output, determinism,
that ``step`` does not mutate its input state, batch-composition invariance,
and that a forked state runs on without disturbing its parent.
"""

from __future__ import annotations

import numpy as np

from wmbench.config import load_conditions
from wmbench.observers.protocol import Observer, ObserverContext, take_state
from wmbench.protocols.episode import run_episodes
from wmbench.sim.noise import draw_world


def _log(n_runs: int = 4, n_steps: int = 40):
    conds = load_conditions().resolve("nominal,compound")
    cs = [conds[i % len(conds)] for i in range(n_runs)]
    world = draw_world(cs, list(range(n_runs)), "conformance", n_steps, randomize_path=True)
    log, _ = run_episodes(world, "pure_pursuit", "paper")
    return log, ObserverContext.from_params(world.params)


def _run(obs: Observer, state, log, idx, k0, k1):
    out = []
    for k in range(k0, k1):
        state, e = obs.step(state, log.u_odo[idx, k], log.z[idx, k], log.mask[idx, k])
        out.append(e)
    return state, np.stack(out, axis=1)


def check_observer(obs: Observer, atol: float = 1e-9) -> None:
    """Raise AssertionError with a reason if ``obs`` breaks the observer protocol."""
    log, ctx = _log()
    B, T = log.u_odo.shape[:2]
    idx = np.arange(B)
    s0 = obs.init(log.states[:, 0].copy(), ctx)
    assert isinstance(s0, dict) and s0, "init must return a non-empty dict of arrays"
    for k, v in s0.items():
        assert isinstance(v, np.ndarray) and v.shape[:1] == (B,), \
            f"state[{k!r}] must be an array with leading batch axis {B}"
    frozen = {k: v.copy() for k, v in s0.items()}
    _, est = _run(obs, s0, log, idx, 0, T)
    for k, v in s0.items():
        assert np.array_equal(v, frozen[k]), f"step mutated its input state[{k!r}]"
    assert est.shape == (B, T, 3), f"pose must be (B, 3) per step, got {est.shape[::2]}"
    assert np.isfinite(est).all(), "non-finite pose estimate"
    assert (np.abs(est[..., 2]) <= np.pi + 1e-12).all(), "heading not wrapped to (-pi, pi]"

    _, est2 = _run(obs, obs.init(log.states[:, 0].copy(), ctx), log, idx, 0, T)
    assert np.array_equal(est, est2), "same inputs gave different outputs (not deterministic)"

    # Batch composition: runs 1 and 3 alone, in reverse order, must give the same numbers.
    sub = np.array([3, 1])
    sub_ctx = ObserverContext(ctx.sig_v[sub], ctx.sig_w[sub], ctx.sig_r[sub], ctx.sig_b[sub])
    _, est_sub = _run(obs, obs.init(log.states[sub, 0].copy(), sub_ctx), log, sub, 0, T)
    assert np.allclose(est_sub, est[sub], atol=atol, rtol=0), \
        "a run's output depends on the other runs in its batch"

    # Fork at T/2: the fork and the parent continue identically and independently.
    half = T // 2
    parent, _ = _run(obs, obs.init(log.states[:, 0].copy(), ctx), log, idx, 0, half)
    fork = take_state(parent, idx)
    before = {k: v.copy() for k, v in parent.items()}
    _, est_fork = _run(obs, fork, log, idx, half, T)
    for k, v in parent.items():
        assert np.array_equal(v, before[k]), f"running a fork changed the parent's {k!r}"
    _, est_parent = _run(obs, parent, log, idx, half, T)
    assert np.allclose(est_fork, est[:, half:], atol=atol, rtol=0) and np.array_equal(
        est_fork, est_parent), "a forked state does not continue like its parent"
