"""Conformance checks for controllers: run them on a plug-in before trusting its numbers.

``run_checks(spec, scenario)`` builds the controller on a small batch of the scenario's
paths and feeds it the poses of an expert log (open loop: the same pose sequence every
time, so the checks compare like with like). Small named checks, each with an
actionable message:

* ``state``: ``init(B)`` returns a dict of arrays, batch axis first;
* ``shapes``: ``act`` returns (state, u) with u a (B, m) float array (m: the plant's
  commands, the unicycle's 2);
* ``finite``: every command of an episode is finite;
* ``no_mutation``: ``act`` leaves its inputs untouched (the state and the pose);
* ``deterministic``: the same inputs give the same commands;
* ``batch_invariance``: a run's commands do not depend on the other runs in its batch.

``check_controller(spec, scenario)`` raises AssertionError naming the first failed check
(for tests); ``wmbench check --controller NAME`` prints them all.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wmbench.config import load_conditions
from wmbench.observers.testing import CheckResult, batch_state_problem, run_named_checks
from wmbench.protocols.episode import run_episodes
from wmbench.sim.noise import draw_world

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

__all__ = ["CHECKS", "check_controller", "run_checks"]

CHECKS = ("state", "shapes", "finite", "no_mutation", "deterministic", "batch_invariance")


def run_checks(spec, scenario: Scenario | None = None, n_runs: int = 4, n_steps: int = 40,
               atol: float = 1e-9) -> list[CheckResult]:
    """Every named check of controller ``spec`` (a ControllerSpec or a built-in name)."""
    from wmbench.scenario import load_scenario

    sc = scenario or load_scenario()
    conds = load_conditions(axes=sc.axes).resolve("nominal,compound")
    cs = [conds[i % len(conds)] for i in range(n_runs)]
    world = draw_world(cs, list(range(n_runs)), "conformance", n_steps, True, sc)
    log, path = run_episodes(world, sc, sc.plant.default_controller, "paper")
    poses = log.states  # (B, T+1, n): what the controller is shown, step by step
    v_cmd = world.v_cmd
    m = sc.plant.layout.n_control
    B, T = n_runs, n_steps

    def build(rows: np.ndarray):
        if isinstance(spec, str):
            return sc.make_controller(spec, path.take(rows), v_cmd[rows], T)
        return spec.make(sc, path.take(rows), v_cmd[rows], T)

    def unwrap(c):
        return getattr(c, "ctrl", c)  # the checks judge the controller, not the guard

    def episode(rows: np.ndarray) -> np.ndarray:
        c = unwrap(build(rows))
        st = c.init(len(rows))
        out = []
        for k in range(T):
            st, u = c.act(st, poses[rows, k].copy(), k)
            out.append(np.array(u, dtype=float, copy=True))
        return np.stack(out, axis=1)

    idx = np.arange(B)
    us: list[np.ndarray] = []
    s0: dict = {}

    def state():
        st = unwrap(build(idx)).init(B)
        why = batch_state_problem(st, B, "init(B)", "controller", allow_empty=True)
        if why is None:
            s0.update(st)
        return why

    def shapes():
        c = unwrap(build(idx))
        out = c.act(c.init(B), poses[:, 0].copy(), 0)
        if not (isinstance(out, tuple) and len(out) == 2):
            return "act must return a tuple (state, u)"
        u = out[1]
        if not isinstance(u, np.ndarray) or u.shape != (B, m):
            return (f"u must be a ({B}, {m}) float array (runs x the plant's commands), got "
                    f"{getattr(u, 'shape', type(u).__name__)}")
        if not np.issubdtype(u.dtype, np.floating):
            return f"u must be floats, got dtype {u.dtype}"
        return None

    def finite():
        u = episode(idx)
        us.append(u)
        return None if np.isfinite(u).all() else "non-finite command (NaN or inf)"

    def no_mutation():
        c = unwrap(build(idx))
        st = c.init(B)
        for k in range(5):
            frozen = {n: np.array(v, copy=True) for n, v in st.items()}
            pose = poses[:, k].copy()
            before = pose.copy()
            new, _ = c.act(st, pose, k)
            if not np.array_equal(pose, before):
                return (f"act mutated its input pose at step {k}: copy it before writing "
                        "to it")
            for n, v in st.items():
                if not np.array_equal(v, frozen[n]):
                    return (f"act mutated its input state[{n!r}] at step {k}: return a new "
                            "dict, copy arrays")
            st = new
        return None

    def deterministic():
        return None if np.array_equal(episode(idx), us[0]) else \
            "same inputs gave different commands (seed any randomness from the inputs)"

    def batch_invariance():
        sub = np.array([3, 1]) % B
        u = episode(sub)
        return None if np.allclose(u, us[0][sub], atol=atol, rtol=0) else \
            "a run's commands depend on the other runs in its batch (no batch statistics)"

    steps = [("state", state), ("shapes", shapes), ("finite", finite),
             ("no_mutation", no_mutation), ("deterministic", deterministic),
             ("batch_invariance", batch_invariance)]
    return run_named_checks(steps)


def check_controller(spec, scenario: Scenario | None = None) -> None:
    """Raise AssertionError with the first failed check's name and message."""
    for r in run_checks(spec, scenario):
        if not r.ok and not r.skipped:
            raise AssertionError(f"{r.name}: {r.message}")
