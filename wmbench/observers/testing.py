"""Conformance checks for observers: run them on any model before trusting its numbers.

``run_checks(obs)`` steps the observer on a small synthetic batch and runs small
named checks, each with an actionable message (Gymnasium's env checker habit):

* ``state``: ``init`` returns a non-empty dict of arrays, batch axis first;
* ``shapes``: ``step`` returns (state, pose) with pose (B, n) floats (n: the plant's
  state, the unicycle's 3);
* ``finite``: every pose is finite and its heading wrapped to (-pi, pi];
* ``no_mutation``: ``step`` leaves its inputs untouched: the state and the arrays
  ``u_odo``, ``z`` and ``mask``;
* ``deterministic``: the same inputs give the same outputs;
* ``batch_invariance``: a run's outputs do not depend on the other runs in its batch;
* ``fork``: a forked state (``take_state``) runs on like its parent without disturbing it.

``check_observer(obs)`` raises AssertionError naming the first failed check (for
tests); ``wmbench check OBSERVER`` prints them all. Every command also runs the
cheap passive part of these checks on every observer it uses
(``wmbench.observers.checker``). Plug-in authors import these names as
``wmbench.testing``, which re-exports them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wmbench.config import load_conditions
from wmbench.observers.protocol import Observer, ObserverContext, take_state
from wmbench.protocols.episode import run_episodes
from wmbench.sim.noise import draw_world

if TYPE_CHECKING:
    from wmbench.protocols.episode import Log
    from wmbench.scenario import Scenario

__all__ = ["CHECKS", "CheckResult", "check_observer", "run_checks"]

CHECKS = ("state", "shapes", "finite", "no_mutation", "deterministic", "batch_invariance",
          "fork")


@dataclass(frozen=True)
class CheckResult:
    """One check: ``ok`` (passed), else failed or, with ``skipped``, not run (an earlier
    check failed, so this one could not be judged; it is not a failure of its own)."""

    name: str
    ok: bool
    message: str = ""
    skipped: bool = False

    @property
    def status(self) -> str:
        """'ok', 'FAIL' or 'skipped'."""
        return "ok" if self.ok else "skipped" if self.skipped else "FAIL"


def _log(n_runs: int = 4, n_steps: int = 40, scenario: Scenario | None = None
         ) -> tuple[Log, ObserverContext]:
    """An expert log of n_runs runs (nominal and compound) and its observer context."""
    from wmbench.scenario import load_scenario

    sc = scenario or load_scenario()
    conds = load_conditions(axes=sc.axes).resolve("nominal,compound")
    cs = [conds[i % len(conds)] for i in range(n_runs)]
    world = draw_world(cs, list(range(n_runs)), "conformance", n_steps, True, sc)
    log, _ = run_episodes(world, sc, sc.plant.default_controller, "paper")
    return log, ObserverContext.from_params(world.params, sc.landmark_xy, sc.dt, sc.plant)


def _run(obs: Observer, state, log, idx, k0, k1):
    out = []
    for k in range(k0, k1):
        state, e = obs.step(state, log.u_odo[idx, k], log.z[idx, k], log.mask[idx, k])
        out.append(e)
    return state, np.stack(out, axis=1)


def run_checks(obs: Observer, atol: float = 1e-9, scenario: Scenario | None = None
               ) -> list[CheckResult]:
    """Every named check; a check that cannot run because an earlier one failed is skipped."""
    log, ctx = _log(scenario=scenario)
    B, T = log.u_odo.shape[:2]
    idx = np.arange(B)

    s0: dict = {}
    est: list = []

    def state():
        st = obs.init(log.states[:, 0].copy(), ctx)
        why = batch_state_problem(st, B, "init", "observer", allow_empty=False)
        if why is None:
            s0.update(st)
        return why

    def shapes():
        out = obs.step(dict(s0), log.u_odo[:, 0], log.z[:, 0], log.mask[:, 0])
        if not (isinstance(out, tuple) and len(out) == 2):
            return "step must return a tuple (state, pose)"
        _, pose = out
        n = log.states.shape[2]
        if not isinstance(pose, np.ndarray) or pose.shape != (B, n):
            return (f"pose must be a ({B}, {n}) float array (the plant's state), got "
                    f"{getattr(pose, 'shape', pose)}")
        if not np.issubdtype(pose.dtype, np.floating):
            return f"pose must be floats, got dtype {pose.dtype}"
        return None

    def finite():
        _, e = _run(obs, obs.init(log.states[:, 0].copy(), ctx), log, idx, 0, T)
        est.append(e)
        if not np.isfinite(e).all():
            return "non-finite pose estimate (NaN or inf)"
        angles = np.flatnonzero(ctx.plant.layout.angles)
        if not (np.abs(e[..., angles]) <= np.pi + 1e-12).all():
            return "heading not wrapped to (-pi, pi] (use wmbench.sim.geometry.wrap)"
        return None

    def no_mutation():
        st = obs.init(log.states[:, 0].copy(), ctx)
        frozen = {k: v.copy() for k, v in st.items()}
        cur = st
        for k in range(5):
            inputs = {"u_odo": log.u_odo[:, k].copy(), "z": log.z[:, k].copy(),
                      "mask": log.mask[:, k].copy()}
            before = {n: a.copy() for n, a in inputs.items()}
            cur, _ = obs.step(cur, inputs["u_odo"], inputs["z"], inputs["mask"])
            for n, a in inputs.items():
                if not np.array_equal(a, before[n]):
                    return (f"step mutated its input {n} at step {k}: copy it before "
                            "writing to it")
        for k, v in st.items():
            if not np.array_equal(v, frozen[k]):
                return f"step mutated its input state[{k!r}]: return a new dict, copy arrays"
        return None

    def deterministic():
        _, e2 = _run(obs, obs.init(log.states[:, 0].copy(), ctx), log, idx, 0, T)
        return None if np.array_equal(est[0], e2) else \
            "same inputs gave different outputs (seed any randomness from the inputs)"

    def batch_invariance():
        sub = np.array([3, 1])
        sub_ctx = ctx.take(sub)
        _, e = _run(obs, obs.init(log.states[sub, 0].copy(), sub_ctx), log, sub, 0, T)
        return None if np.allclose(e, est[0][sub], atol=atol, rtol=0) else \
            "a run's output depends on the other runs in its batch (no batch statistics)"

    def fork():
        half = T // 2
        parent, _ = _run(obs, obs.init(log.states[:, 0].copy(), ctx), log, idx, 0, half)
        child = take_state(parent, idx)
        before = {k: v.copy() for k, v in parent.items()}
        _, e_fork = _run(obs, child, log, idx, half, T)
        for k, v in parent.items():
            if not np.array_equal(v, before[k]):
                return f"running a fork changed the parent's {k!r} (share no mutable buffers)"
        _, e_parent = _run(obs, parent, log, idx, half, T)
        if not (np.allclose(e_fork, est[0][:, half:], atol=atol, rtol=0)
                and np.array_equal(e_fork, e_parent)):
            return ("a forked state does not continue like its parent (keep every piece of "
                    "run state in the state dict)")
        return None

    steps = [("state", state), ("shapes", shapes), ("finite", finite),
             ("no_mutation", no_mutation), ("deterministic", deterministic),
             ("batch_invariance", batch_invariance), ("fork", fork)]
    return run_named_checks(steps)


GATES = ("state", "shapes", "finite")  # a failure here skips every check after it


def batch_state_problem(st: Any, B: int, call: str, owner: str, allow_empty: bool
                        ) -> str | None:
    """What is wrong with a state ``call`` returned (a dict of numpy arrays, each with the
    batch axis first), or None. Shared by the observer and the controller checks."""
    if not isinstance(st, dict) or not (st or allow_empty):
        kind = "a dict" if allow_empty else "a non-empty dict"
        return f"{call} must return {kind} of numpy arrays (the {owner} state)"
    for k, v in st.items():
        if not isinstance(v, np.ndarray) or v.ndim == 0 or v.shape[0] != B:
            return (f"state[{k!r}] must be a numpy array with the batch axis first "
                    f"(leading dimension {B}); got {getattr(v, 'shape', type(v).__name__)}")
    return None


def run_named_checks(steps: Sequence[tuple[str, Callable[[], str | None]]]
                     ) -> list[CheckResult]:
    """Run checks in order: each returns None (ok) or what is wrong; one that raises fails
    with its exception (the code under test raised: that is the finding). After a failed
    gate (``GATES``) the rest are reported as skipped, naming the gate. Shared by the
    observer and the controller checkers."""
    results: list[CheckResult] = []
    failed = ""
    for name, fn in steps:
        if failed in GATES:
            results.append(CheckResult(name, False, f"not run: {failed} failed first",
                                       skipped=True))
            continue
        try:
            why = fn()
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # GeneratorExit too
            why = f"raised {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        results.append(CheckResult(name, why is None, why or ""))
        if why is not None and not failed:
            failed = name
    return results


def check_observer(obs: Observer, atol: float = 1e-9, scenario: Scenario | None = None
                   ) -> None:
    """Raise AssertionError with the first failed check's name and message."""
    for r in run_checks(obs, atol, scenario):
        if not r.ok and not r.skipped:
            raise AssertionError(f"{r.name}: {r.message}")
