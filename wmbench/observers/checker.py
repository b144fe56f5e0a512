"""The passive checker every command puts around every observer (Gymnasium's env checker habit).

``guard(obs, name)`` wraps an observer so that

* the first ``init`` and the first ``step`` are checked in full: the state is a
  non-empty dict of arrays whose leading axis is the batch, the pose is a finite
  (B, n) array of floats (n: the plant's state, the shape of the start state ``init``
  was given; the unicycle's 3);
* every later ``step`` output is checked for shape and finiteness (cheap: B x n);
* an exception raised inside the observer (any BaseException but KeyboardInterrupt:
  ``SystemExit``, ``GeneratorExit`` too) becomes one WmbenchError naming the observer,
  the call and what went wrong.

A defect stops the command with one line before anything is written for the
runs that observer was part of. ``wmbench check OBSERVER`` runs the full
conformance suite (``wmbench.observers.testing.check_observer``).
"""

from __future__ import annotations

import numpy as np

from wmbench.errors import WmbenchError


class ObserverDefect(WmbenchError):
    """An observer broke the protocol (shapes, non-finite values, exceptions)."""


def _why(e: BaseException) -> str:
    s = str(e).strip()
    return f"{type(e).__name__}: {s.splitlines()[0][:200]}" if s else type(e).__name__


def _check_state(name: str, call: str, state, B: int) -> None:
    if not isinstance(state, dict) or not state:
        raise ObserverDefect(f"observer {name!r}: {call} must return a non-empty dict of "
                             f"arrays as the state, got {type(state).__name__}")
    for k, v in state.items():
        if not isinstance(v, np.ndarray):
            raise ObserverDefect(f"observer {name!r}: {call} state[{k!r}] is a "
                                 f"{type(v).__name__}, not a numpy array")
        if v.ndim == 0 or v.shape[0] != B:
            raise ObserverDefect(f"observer {name!r}: {call} state[{k!r}] has shape "
                                 f"{v.shape}; every state array needs the batch axis first "
                                 f"(leading dimension {B})")


def _check_pose(name: str, pose, B: int, step: int, n: int = 3) -> np.ndarray:
    if not isinstance(pose, np.ndarray):
        raise ObserverDefect(f"observer {name!r}: step {step} returned a pose of type "
                             f"{type(pose).__name__}; expected a float array of shape ({B}, {n})")
    if pose.shape != (B, n):
        raise ObserverDefect(f"observer {name!r}: step {step} returned a pose of shape "
                             f"{pose.shape}; expected ({B}, {n})")
    if not np.issubdtype(pose.dtype, np.floating):
        raise ObserverDefect(f"observer {name!r}: step {step} returned a pose of dtype "
                             f"{pose.dtype}; expected floats")
    if not np.isfinite(pose).all():
        bad = int((~np.isfinite(pose).all(axis=1)).sum())
        raise ObserverDefect(f"observer {name!r}: step {step} returned non-finite poses "
                             f"(NaN or inf) for {bad} of {B} runs")
    return pose


class GuardedObserver:
    """An observer with the passive checks and error wrapping of this module."""

    def __init__(self, obs, name: str):
        self.obs = obs
        self.name = name
        self.reads_measurements = bool(getattr(obs, "reads_measurements", True))
        self._steps = 0
        self._n = 3  # the state width, from the start state init is given

    def init(self, pose0, ctx):
        try:
            state = self.obs.init(pose0, ctx)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:
            raise ObserverDefect(f"observer {self.name!r}: init raised {_why(e)}") from None
        _check_state(self.name, "init", state, pose0.shape[0])
        self._n = pose0.shape[1]
        return state

    def step(self, state, u_odo, z, mask):
        B = u_odo.shape[0]
        try:
            out = self.obs.step(state, u_odo, z, mask)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:
            raise ObserverDefect(f"observer {self.name!r}: step {self._steps} raised "
                                 f"{_why(e)}") from None
        if not (isinstance(out, tuple) and len(out) == 2):
            raise ObserverDefect(f"observer {self.name!r}: step must return (state, pose), got "
                                 f"{type(out).__name__}")
        new, pose = out
        if self._steps == 0:
            _check_state(self.name, "step", new, B)
        _check_pose(self.name, pose, B, self._steps, self._n)
        self._steps += 1
        return new, pose

    def __getattr__(self, name: str):
        """``step_nis`` of an observer that has one (an EKF), with the same error wrapping;
        any other missing attribute stays missing."""
        obs = self.__dict__.get("obs")
        if name != "step_nis" or obs is None or not hasattr(obs, "step_nis"):
            raise AttributeError(name)

        def step_nis(state, u_odo, z, mask):
            try:
                new, pose, nis, dof = obs.step_nis(state, u_odo, z, mask)
            except (WmbenchError, KeyboardInterrupt):
                raise
            except BaseException as e:
                raise ObserverDefect(f"observer {self.name!r}: step_nis {self._steps} raised "
                                     f"{_why(e)}") from None
            _check_pose(self.name, pose, u_odo.shape[0], self._steps)
            self._steps += 1
            return new, pose, nis, dof

        return step_nis


def guard(obs, name: str) -> GuardedObserver:
    """Wrap ``obs`` (idempotent)."""
    return obs if isinstance(obs, GuardedObserver) else GuardedObserver(obs, name)
