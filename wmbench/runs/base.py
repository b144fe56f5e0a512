"""Units of cached work: configs -> artifact units -> batched computation -> store.

A *unit* is the smallest cached piece of work, e.g. "closed loop of EKF on
condition nominal for seeds 0..9". Its key hashes its resolved config and
upstream keys. A command resolves the units it needs, reads the cached ones,
computes all missing ones together in one batched pass, and writes one
artifact per unit, so adding one observer or condition to a study only
computes what is new.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from wmbench.errors import WmbenchError
from wmbench.protocols.episode import TIMINGS
from wmbench.sim.controllers import CONTROLLERS
from wmbench.store.store import Store, artifact_key

MAX_SEEDS = 100_000


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class EpisodeSettings:
    """How an episode is run: length, timing convention, controller."""

    n_steps: int = 220
    timing: str = "paper"
    controller: str = "pure_pursuit"

    def __post_init__(self) -> None:
        if not 20 <= self.n_steps <= 100_000:
            raise WmbenchError(f"episode length must be in 20..100000 steps, got {self.n_steps}")
        if self.timing not in TIMINGS:
            raise WmbenchError(f"unknown timing {self.timing!r}; known: {', '.join(TIMINGS)}")
        if self.controller not in CONTROLLERS:
            raise WmbenchError(f"unknown controller {self.controller!r}; "
                               f"known: {', '.join(CONTROLLERS)}")


def check_seeds(n: int) -> int:
    if not 1 <= int(n) <= MAX_SEEDS:
        raise WmbenchError(f"--seeds must be in 1..{MAX_SEEDS}, got {n}")
    return int(n)


# ---------------------------------------------------------------------------- reporting
class Reporter:
    """Where orchestration reports progress and notes. The default is silent."""

    def note(self, msg: str) -> None:  # noqa: B027 - intentionally a no-op default
        pass

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        yield lambda n=1: None


SILENT = Reporter()


# ---------------------------------------------------------------------------- units
@dataclass(frozen=True)
class Unit:
    kind: str
    config: dict[str, Any]
    inputs: dict[str, str] = field(default_factory=dict)
    label: str = ""

    @property
    def key(self) -> str:
        return artifact_key(self.kind, self.config, self.inputs)


@dataclass
class UnitStatus:
    unit: Unit
    status: str  # "cached" | "computed" | "missing" (dry run) | "forced" (dry run)
    rows: int | None = None


def plan(store: Store, units: Sequence[Unit], force: bool,
         also: Sequence[str] = ()) -> tuple[list[Unit], list[Unit]]:
    """Split units into (cached, todo). ``also``: companion kinds that must exist too."""
    cached, todo = [], []
    for u in units:
        present = all(store.exists(k, u.key) for k in (u.kind, *also))
        if present and not force:
            store.check(u.kind, u.key)
            cached.append(u)
        else:
            todo.append(u)
    return cached, todo


def dedupe(units: Sequence[Unit]) -> list[Unit]:
    seen: dict[str, Unit] = {}
    for u in units:
        seen.setdefault(u.key, u)
    return list(seen.values())




def load_needed(store: Store, specs: Sequence, units: Sequence[Unit], force: bool,
                also: Sequence[str] = ()) -> None:
    """Build (and so validate) the observers whose units must be computed, before any work.

    Observers whose units are all cached are never built: a cache hit needs no model
    (and no torch import).
    """
    names = {u.config["observer"]["name"] for u in units
             if force or not all(store.exists(k, u.key) for k in (u.kind, *also))}
    for s in specs:
        if s.name in names:
            s.make()
