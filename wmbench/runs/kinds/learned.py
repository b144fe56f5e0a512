"""Learned models: training and validation sets (``dataset``) and trained residual models
(``checkpoint``, with its ``train_history``), made by ``wmbench train``."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from wmbench.runs.base import _NOTICK, BuildContext, Output, Sizing, Tick, UnitBase, shared_key

if TYPE_CHECKING:
    from wmbench.learned.datasets import DatasetSpec
    from wmbench.learned.zoo import ModelEntry
    from wmbench.observers.registry import ObserverSpec


def observer_params(store, spec: ObserverSpec):
    """A learned observer's tensors from its checkpoint (None for observers without)."""
    if spec.model is None:
        return None
    from wmbench.learned.checkpoints import read_params

    return read_params(store, CheckpointUnit(spec.model).key, spec.name)


def observer_upstream(obs: ObserverSpec) -> dict[str, Any]:
    """A learned observer's checkpoint, the upstream unit of everything it computes."""
    return {"checkpoint": CheckpointUnit(obs.model)} if obs.model is not None else {}


@dataclass(frozen=True)
class DatasetUnit(UnitBase):
    """A training or validation set of the learned models (wmbench.learned.datasets)."""

    kind: ClassVar[str] = "dataset"
    spec: DatasetSpec

    @property
    def config(self):
        return self.spec.config()

    @property
    def label(self) -> str:
        return self.spec.label()

    @property
    def slot(self) -> str:
        return f"dataset|{self.spec.label()}"

    def command(self) -> str:
        return "wmbench train (makes it for the models that need it)"


@dataclass(frozen=True)
class CheckpointUnit(UnitBase):
    """A trained residual model (``checkpoint`` tensors + ``train_history``)."""

    kind: ClassVar[str] = "checkpoint"
    companions: ClassVar[tuple[str, ...]] = ("train_history",)
    entry: ModelEntry

    def upstream(self):
        from wmbench.learned.datasets import dataset_spec

        return {"train": DatasetUnit(dataset_spec(self.entry, "train")),
                "val": DatasetUnit(dataset_spec(self.entry, "val"))}

    @property
    def config(self):
        from wmbench.learned.zoo import checkpoint_config

        return checkpoint_config(self.entry)

    @functools.cached_property
    def key(self) -> str:
        return shared_key(self)

    @property
    def label(self) -> str:
        return self.entry.name

    @property
    def slot(self) -> str:
        return f"checkpoint|{self.entry.name}|{self.entry.scenario.name}"

    def command(self) -> str:
        return self.entry.train_command()


@dataclass(frozen=True)
class DatasetTask:
    unit: DatasetUnit

    @property
    def label(self) -> str:
        return f"dataset {self.unit.label}"

    @property
    def produces(self) -> list:
        return [self.unit]

    @property
    def ticks(self) -> int:
        return 3 * self.unit.spec.steps

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.learned.datasets import simulate, to_table

        t0 = time.perf_counter()
        ds = simulate(self.unit.spec, tick)
        return [Output(self.unit.key, 0, 1, {"dataset": to_table(ds)}, time.perf_counter() - t0,
                       {"extra_outage_trajectories": int(ds.extra.any(1).sum())})]


@dataclass(frozen=True)
class TrainTask:
    """A stack of compatible models trained together (wmbench.learned.train)."""

    units: tuple[CheckpointUnit, ...]
    data: dict  # dataset key -> Dataset

    @property
    def label(self) -> str:
        return f"train {', '.join(u.entry.name for u in self.units)}"

    @property
    def produces(self) -> list:
        return list(self.units)

    @property
    def ticks(self) -> int:
        return self.units[0].entry.train.epochs

    def run(self, tick: Tick = _NOTICK, epoch=None) -> list[Output]:
        import torch

        from wmbench.learned.train import Job, train_stack, training_tables

        jobs = [Job(u.entry, u.key, u.upstream()["train"].key, u.upstream()["val"].key)
                for u in self.units]
        first = jobs[0].name

        def on_epoch(name, e, epochs, tr, va, best):
            if name == first:
                tick()
            if epoch is not None:
                epoch(name, e, epochs, tr, va, best)

        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # one thread everywhere: bit-identical on any executor
        try:
            results = train_stack(jobs, self.data, on_epoch)
        finally:
            torch.set_num_threads(threads)
        out = []
        for job, res in zip(jobs, results, strict=True):
            tables, extra = training_tables(job, res)
            out.append(Output(job.key, 0, 1, tables, res["wall_s"], extra))
        return out




@dataclass(frozen=True)
class TrainHistory:
    """A checkpoint's validation curve from its ``train_history`` table: ``val_loss``
    (epochs + 1,), epoch 0 the untrained model's; ``best_epoch`` (1..epochs), the epoch
    whose parameters the checkpoint holds (the least validation loss)."""

    model: str
    epochs: int
    best_epoch: int
    val_loss: tuple[float, ...]
    train_loss: tuple[float | None, ...]
    arch: str = ""  # gru | ssm
    anchor: str = ""  # dr | ekf

    @property
    def best_is_last(self) -> bool:
        """The best validation loss came at the last epoch: the model may still be
        improving when training stops."""
        return self.best_epoch == self.epochs

    @property
    def best_val_loss(self) -> float:
        return self.val_loss[self.best_epoch]


def read_history(store, unit: CheckpointUnit) -> TrainHistory:
    """The stored ``train_history`` of a trained checkpoint unit."""
    rows = sorted(store.read("train_history", unit.key).to_pylist(), key=lambda r: r["epoch"])
    val = tuple(float(r["val_loss"]) for r in rows)
    best = min(range(1, len(val)), key=lambda e: (val[e], e)) if len(val) > 1 else 0
    man = store.manifest("checkpoint", unit.key)
    best = int(man.get("best_epoch", best))
    return TrainHistory(unit.entry.name, len(val) - 1, best, val,
                        tuple(None if r["train_loss"] is None else float(r["train_loss"])
                              for r in rows), unit.entry.arch.arch, unit.entry.arch.anchor)


def build_datasets(ctx: BuildContext, units: list[DatasetUnit], size: Sizing) -> list:
    """One task per dataset."""
    return [DatasetTask(u) for u in units]


def build_checkpoints(ctx: BuildContext, units: list[CheckpointUnit], size: Sizing) -> list:
    """Training stacks of one level's checkpoints, balanced over the workers
    (``wmbench.learned.train.make_groups``), each carrying its training sets."""
    from wmbench.learned.datasets import load_dataset
    from wmbench.learned.train import Job, make_groups

    jobs = {u.key: u for u in units}
    groups = make_groups([Job(u.entry, u.key, u.upstream()["train"].key,
                              u.upstream()["val"].key) for u in units], ctx.workers)
    tasks = []
    for g in groups:
        us = tuple(jobs[j.key] for j in g)
        data = {}
        for u in us:
            for d in u.upstream().values():
                if d.key not in data:
                    data[d.key] = load_dataset(ctx.store, d)
        tasks.append(TrainTask(us, data))
    return tasks


def checkpoint_outdated(cfg: dict[str, Any]) -> str | None:
    """A checkpoint of an older learned schema (features, cells or training changed)."""
    from wmbench.learned.zoo import LEARNED_SCHEMA
    from wmbench.runs.base import older

    return older(cfg.get("learned_schema"), LEARNED_SCHEMA, "learned schema")


def dataset_outdated(cfg: dict[str, Any]) -> str | None:
    """A dataset of an older data schema, or made with other anchor observer versions."""
    from wmbench.learned.datasets import DATA_SCHEMA, anchor_versions
    from wmbench.runs.base import older

    why = older(cfg.get("data_schema"), DATA_SCHEMA, "data schema")
    if why is None and cfg.get("anchors") != anchor_versions():
        why = f"anchor versions {cfg.get('anchors')} (now {anchor_versions()})"
    return why
