"""The passive checker around every plug-in or learned controller (the observers' habit).

``guard(ctrl, name, m)`` wraps a controller so that its first ``init`` and ``act`` are
checked in full (the state a dict of arrays with the batch axis first; ``u`` a finite
(B, m) float array) and every later ``act`` output for shape and finiteness (cheap:
B x m), and an exception raised inside it becomes one :class:`ControllerDefect` naming
the controller, the call and the step. A defect stops the command with one line before
anything of the runs it drove is written; ``wmbench check --controller NAME`` runs the
full suite (``wmbench.controllers.testing``).
"""

from __future__ import annotations

import numpy as np

from wmbench.errors import WmbenchError


class ControllerDefect(WmbenchError):
    """A controller broke the interface (shapes, non-finite commands, exceptions)."""


def _why(e: BaseException) -> str:
    s = str(e).strip()
    return f"{type(e).__name__}: {s.splitlines()[0][:200]}" if s else type(e).__name__


def check_state(name: str, call: str, state, B: int) -> None:
    if not isinstance(state, dict):
        raise ControllerDefect(f"controller {name!r}: {call} must return a dict of arrays "
                               f"as the state, got {type(state).__name__}")
    for k, v in state.items():
        if not isinstance(v, np.ndarray) or v.ndim == 0 or v.shape[0] != B:
            raise ControllerDefect(f"controller {name!r}: {call} state[{k!r}] has shape "
                                   f"{getattr(v, 'shape', type(v).__name__)}; every state "
                                   f"array needs the batch axis first (leading dimension {B})")


def check_command(name: str, u, B: int, m: int, k: int) -> None:
    if not isinstance(u, np.ndarray) or u.shape != (B, m):
        raise ControllerDefect(f"controller {name!r}: act at step {k} returned a command of "
                               f"shape {getattr(u, 'shape', type(u).__name__)}; expected "
                               f"({B}, {m}) (runs x the plant's commands)")
    if not np.issubdtype(u.dtype, np.floating):
        raise ControllerDefect(f"controller {name!r}: act at step {k} returned a command of "
                               f"dtype {u.dtype}; expected floats")
    if not np.isfinite(u).all():
        bad = int((~np.isfinite(u).all(axis=1)).sum())
        raise ControllerDefect(f"controller {name!r}: act at step {k} returned non-finite "
                               f"commands (NaN or inf) for {bad} of {B} runs")


class GuardedController:
    """A controller with the passive checks and error wrapping of this module."""

    def __init__(self, ctrl, name: str, m: int):
        self.ctrl, self.name, self.m = ctrl, name, m
        self._first = True

    def init(self, batch: int):
        try:
            state = self.ctrl.init(batch)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:
            raise ControllerDefect(f"controller {self.name!r}: init raised {_why(e)}") from None
        check_state(self.name, "init", state, batch)
        return state

    def act(self, state, pose, k):
        B = pose.shape[0]
        try:
            out = self.ctrl.act(state, pose, k)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:
            raise ControllerDefect(f"controller {self.name!r}: act at step {k} raised "
                                   f"{_why(e)}") from None
        if not (isinstance(out, tuple) and len(out) == 2):
            raise ControllerDefect(f"controller {self.name!r}: act must return (state, u), "
                                   f"got {type(out).__name__}")
        new, u = out
        if self._first:
            check_state(self.name, "act", new, B)
            self._first = False
        check_command(self.name, u, B, self.m, k)
        return new, u

    def __getattr__(self, name: str):
        """The controller's other attributes (``target_point``, a policy law) unwrapped."""
        ctrl = self.__dict__.get("ctrl")
        if ctrl is None:
            raise AttributeError(name)
        return getattr(ctrl, name)


def guard(ctrl, name: str, m: int) -> GuardedController:
    """Wrap ``ctrl`` (idempotent)."""
    return ctrl if isinstance(ctrl, GuardedController) else GuardedController(ctrl, name, m)
