"""Behaviour-cloned policies (``policy``, with its ``policy_history``), made by
``wmbench train --policy NAME`` from the expert's ``trajectories`` (wmbench.learned.policy).

The checkpoint key hashes the policy's training config (``PolicyEntry.config()``: the
network, the training settings, the expert, the features and POLICY_VERSION) and the keys
of its training trajectories (their condition, seeds, scenario and the expert's
episode); the manifest carries ``weights_sha256``, which
:func:`bind_controller` puts into the identity of every episode the policy drives, so
every unit run under it has it in its key.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.runs.base import (
    _NOTICK,
    BuildContext,
    Episode,
    Output,
    Sizing,
    Tick,
    UnitBase,
    shared_key,
    whole,
)

if TYPE_CHECKING:
    from wmbench.learned.policy import PolicyEntry
    from wmbench.runs.kinds.trajectories import TrajectoriesUnit


def training_units(entry: PolicyEntry) -> list[TrajectoriesUnit]:
    """The expert's trajectories a policy is trained on: one unit per condition, the
    entry's seeds, the expert controller on the true pose in the entry's scenario."""
    from wmbench.config import load_conditions
    from wmbench.runs.kinds.trajectories import TrajectoriesUnit

    sc = entry.scenario
    conds = load_conditions(axes=sc.axes).resolve(list(entry.conditions))
    ep = Episode(controller=entry.expert, scenario=sc)
    return [TrajectoriesUnit(c, tuple(range(entry.seeds)), ep) for c in conds]


@dataclass(frozen=True)
class PolicyUnit(UnitBase):
    """A trained behaviour-cloned policy (``policy`` tensors + ``policy_history``)."""

    kind: ClassVar[str] = "policy"
    companions: ClassVar[tuple[str, ...]] = ("policy_history",)
    entry: PolicyEntry

    def upstream(self):
        return {f"data_{i}": u for i, u in enumerate(training_units(self.entry))}

    @property
    def config(self):
        return self.entry.config()

    @functools.cached_property
    def key(self) -> str:
        return shared_key(self)

    @property
    def label(self) -> str:
        return f"policy {self.entry.name}"

    @property
    def slot(self) -> str:
        return f"policy|{self.entry.name}|{self.entry.scenario.name}"

    def command(self) -> str:
        return self.entry.train_command()


@dataclass(frozen=True)
class PolicyTask:
    unit: PolicyUnit
    logs: Any  # LazyLogs of its training trajectories (read when it runs or is sent)

    @property
    def label(self) -> str:
        return f"train {self.unit.label}"

    @property
    def produces(self) -> list:
        return [self.unit]

    @property
    def ticks(self) -> int:
        return self.unit.entry.epochs

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.learned.checkpoints import weights_sha256
        from wmbench.learned.policy import train, training_set

        t0 = time.perf_counter()
        X, Y = training_set(self.unit.entry, self.logs.load())
        params, losses = train(self.unit.entry, X, Y, tick)
        names = sorted(params)
        table = pa.table({
            "tensor": names,
            "shape": [list(params[n].shape) for n in names],
            "values": [params[n].ravel().tolist() for n in names]})
        history = pa.table({"epoch": np.arange(len(losses), dtype=np.int64),
                            "train_loss": np.asarray(losses, dtype=np.float64)})
        return [Output(self.unit.key, 0, 1, {"policy": table, "policy_history": history},
                       time.perf_counter() - t0,
                       {"weights_sha256": weights_sha256(params), "samples": int(len(X)),
                        "final_loss": losses[-1]})]


def build(ctx: BuildContext, units: list[PolicyUnit], size: Sizing) -> list:
    """One task per policy, carrying its training trajectories."""
    from wmbench.runs.kinds.trajectories import LazyLogs

    return [PolicyTask(u, LazyLogs(ctx.store, whole(list(u.upstream().values()))))
            for u in units]


def read_params(store, key: str, name: str) -> dict[str, np.ndarray]:
    """A stored policy's tensors (float64)."""
    t = store.read("policy", key).to_pylist()
    try:
        return {r["tensor"]: np.asarray(r["values"], dtype=np.float64).reshape(r["shape"])
                for r in t}
    except (KeyError, ValueError, TypeError) as e:
        raise WmbenchError(f"policy {name!r}: artifact policy/{key} is unreadable ({e}); "
                           "retrain it with --force") from None


def bind_controller(store, episode: Episode) -> Episode:
    """``episode`` with its learned policy's weights hash and tensors bound from ``store``
    (unchanged for a built-in or plug-in controller). A policy not trained in the store is
    one error naming the command that trains it."""
    import dataclasses

    spec = episode.controller
    if isinstance(spec, str) or spec is None or spec.policy is None or spec.params is not None:
        return episode
    unit = PolicyUnit(spec.policy)
    if not (store.exists("policy", unit.key) and store.exists("policy_history", unit.key)):
        raise WmbenchError(f"no trained policy {spec.name!r} for scenario "
                           f"{spec.policy.scenario.name!r} in the store; run "
                           f"`{unit.command()}` first")
    man = store.manifest("policy", unit.key)
    w = man.get("weights_sha256")
    if not isinstance(w, str):
        raise WmbenchError(f"artifact policy/{unit.key} has no weights hash; retrain it with "
                           f"`{unit.command()} --force`")
    return dataclasses.replace(episode, controller=spec.bound(w, read_params(store, unit.key,
                                                                              spec.name)))
