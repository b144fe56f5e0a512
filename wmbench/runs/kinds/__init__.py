"""The artifact kinds: one module each, and ``KINDS``, the only list of them.

A kind's module (``trajectories``, ``replay``, ``closedloop``, ``rollout``,
``errorshape``, ``learned``, ``rank``) holds its unit, its task, the Parquet tables it
writes, its task builder, its working-set estimate and, for a kind that supplies
scores, the scores it supplies and the SQL that reads their per-seed values. ``KINDS``
names each one with a :class:`Kind` record; everything that used to list kinds by hand
derives from it: the planner's and the study's computable kinds (``kinds_in``), the
store's table names and shell completion (``table_names``), task dispatch and sizing
(``wmbench.runs.tasks.build_tasks``), the metric catalogue (``get_metric``,
``list_metrics``, ``metric_needs``) and the kinds a worker warms up for.

A kind that is not wmbench's own is added with :func:`register_kind` (docs/architecture.md,
"Adding a protocol").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from wmbench.errors import WmbenchError
from wmbench.runs.base import older
from wmbench.runs.kinds import (
    closedloop,
    errorshape,
    learned,
    logs,
    policy,
    rank,
    replay,
    rollout,
    trajectories,
)

if TYPE_CHECKING:
    from wmbench.runs.base import BuildContext, Sizing
    from wmbench.stats.catalog import Metric

STAGES = ("models", "evaluation", "statistics")


@dataclass(frozen=True)
class Kind:
    """One artifact kind: its unit class, the tables it writes, how its tasks are built.

    ``tables``: every table the kind may write under one key, companions first and the
    main table (the kind's name, what makes an artifact "exist") last. ``stage``: when a
    study computes it (models, then evaluation, then statistics). ``version``: the
    version of its computation (bumped when its numbers could change; None where the
    config carries its own). ``bytes_per_run_step``: the working set per run and step
    (measured with tracemalloc on the paper's settings, rounded up; None: the default),
    which sizes its tasks under ``--max-memory``. ``work(units)``: runs x observers the
    units compute (default: their seeds), for splitting a level over the workers.
    ``absorb(by_kind)``: takes out of a level the units of other kinds this kind's tasks
    compute anyway (a measured rollout's first pass is the replay); what it returns
    reaches ``build`` as ``ctx.absorbed[name]``. ``inputs``: the kinds its units name as
    upstream. ``read_when_built``: the next level's tasks read this kind's artifacts
    when they are built (so that level cannot be built while this one runs).
    ``local``: its tasks read the store by path and run where it is (in threads of this
    process), never on a worker. ``torch``: its tasks run torch whatever the observer.
    ``warm``: modules a worker imports before the first task. ``outdated(config)``: why a
    stored artifact's config is of an older computation than this wmbench makes (None:
    current; default: its ``version`` against ``version``).

    A kind that supplies scores sets ``seed_values`` (the SQL file reading a score's
    per-seed values from its artifacts), ``scores`` (its fixed score names),
    ``metric(name)`` (a name that follows one of its patterns, else None), ``listed()``
    (the pattern examples --list-metrics shows), ``unit_for(metric, spec, condition,
    seeds, episode, warmup, stride)`` (the unit holding a score of one observer and
    condition) and ``hint`` (its patterns, for the unknown-metric message).
    """

    name: str
    unit: type
    tables: tuple[str, ...]
    stage: str
    build: Callable[[BuildContext, list, Sizing], list]
    version: int | None = None  # the computation's version (in every unit's config)
    bytes_per_run_step: int | None = None
    work: Callable[[Sequence], int] | None = None
    absorb: Callable[[dict[str, list]], Any] | None = None
    inputs: tuple[str, ...] = ()
    read_when_built: bool = False
    local: bool = False
    torch: bool = False
    warm: tuple[str, ...] = ()
    outdated: Callable[[dict[str, Any]], str | None] | None = None
    seed_values: str | None = None
    scores: dict[str, Metric] = field(default_factory=dict)
    metric: Callable[[str], Metric | None] | None = None
    listed: Callable[[], list[Metric]] | None = None
    unit_for: Callable[..., Any] | None = None
    hint: str = ""

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(f"kind {self.name!r}: stage must be one of {STAGES}")
        if not self.tables or self.tables[-1] != self.name:
            raise ValueError(f"kind {self.name!r}: its own table must come last in tables")

    @property
    def supplies_scores(self) -> bool:
        return self.unit_for is not None

    def find_metric(self, name: str) -> Metric | None:
        if name in self.scores:
            return self.scores[name]
        return self.metric(name) if self.metric is not None else None


_PROTOCOLS = ("wmbench.protocols.episode", "wmbench.protocols.metrics")

KINDS: dict[str, Kind] = {k.name: k for k in [
    Kind("trajectories", trajectories.TrajectoriesUnit, ("trajectories",), "evaluation",
         trajectories.build, version=trajectories.VERSION, bytes_per_run_step=700,
         warm=_PROTOCOLS),
    Kind("replay", replay.ReplayUnit, ("replay_steps", "replay"), "evaluation", replay.build,
         version=replay.VERSION, bytes_per_run_step=900,
         inputs=("trajectories", "checkpoint"), warm=("wmbench.protocols.replay",),
         seed_values=replay.SEED_VALUES, scores=replay.SCORES, unit_for=replay.unit_for),
    Kind("closedloop", closedloop.ClosedLoopUnit, ("closedloop_steps", "closedloop"),
         "evaluation", closedloop.build, version=closedloop.VERSION, bytes_per_run_step=1200,
         inputs=("checkpoint",), warm=_PROTOCOLS, seed_values=closedloop.SEED_VALUES,
         scores=closedloop.SCORES, unit_for=closedloop.unit_for),
    Kind("rollout", rollout.RolloutUnit, ("rollout",), "evaluation", rollout.build,
         version=rollout.VERSION, bytes_per_run_step=2500, work=rollout.work,
         absorb=rollout.absorb, inputs=("trajectories", "checkpoint"),
         warm=("wmbench.protocols.rollout",), seed_values=rollout.SEED_VALUES,
         metric=rollout.metric, listed=rollout.listed, unit_for=rollout.unit_for,
         hint=rollout.UNKNOWN_HINT),
    Kind("errorshape", errorshape.ErrorShapeUnit, ("errorshape_steps", "errorshape"),
         "evaluation", errorshape.build, version=errorshape.VERSION,
         bytes_per_run_step=1000),
    Kind("dataset", learned.DatasetUnit, ("dataset",), "models", learned.build_datasets,
         read_when_built=True, torch=True, outdated=learned.dataset_outdated),
    Kind("checkpoint", learned.CheckpointUnit, ("train_history", "checkpoint"), "models",
         learned.build_checkpoints, inputs=("dataset",), read_when_built=True, torch=True,
         outdated=learned.checkpoint_outdated),
    Kind("policy", policy.PolicyUnit, ("policy_history", "policy"), "models", policy.build,
         inputs=("trajectories",), read_when_built=True, torch=True),
    Kind("log", logs.LogUnit, ("log",), "evaluation", logs.build_logs,
         version=logs.LOG_VERSION),
    Kind("logreplay", logs.LogReplayUnit, ("logreplay_steps", "logreplay"), "evaluation",
         logs.build_replays, version=logs.REPLAY_VERSION, inputs=("log", "checkpoint"),
         warm=("wmbench.protocols.replay",)),
    Kind("rank", rank.RankUnit, rank.TABLES, "statistics", rank.build,
         inputs=("trajectories", "replay", "closedloop", "rollout"), local=True,
         outdated=rank.outdated),
]}


def register_kind(kind: Kind) -> None:
    """Add a kind (a plug-in protocol, or a test's): it then plans, computes, completes and
    supplies its scores like wmbench's own. Its name must be new."""
    if kind.name in KINDS:
        raise WmbenchError(f"artifact kind {kind.name!r} exists already")
    KINDS[kind.name] = kind


def unregister_kind(name: str) -> None:
    """Remove a kind added with :func:`register_kind` (tests)."""
    KINDS.pop(name, None)


def get_kind(name: str) -> Kind:
    try:
        return KINDS[name]
    except KeyError:
        raise WmbenchError(f"no computation for artifact kind {name!r}") from None


def kinds_in(*stages: str, scores_only: bool = False) -> tuple[str, ...]:
    """The kinds a command may compute: those of ``stages``; with ``scores_only``, the
    kinds that supply scores and the kinds of their stage they read (trajectories)."""
    ks = [k for k in KINDS.values() if k.stage in stages]
    if scores_only:
        scored = [k for k in ks if k.supplies_scores]
        ks = [k for k in ks if k.supplies_scores or any(k.name in s.inputs for s in scored)]
    return tuple(k.name for k in ks)


def computable_for(name: str) -> tuple[str, ...]:
    """The kinds a command that makes units of ``name`` may compute: that kind and the
    kinds of its stage it reads (a replay its trajectories; a checkpoint its datasets)."""
    kind = get_kind(name)
    return (kind.name, *(i for i in kind.inputs if i in KINDS and KINDS[i].stage == kind.stage))


def versions() -> dict[str, int]:
    """The computation version of every kind that declares one."""
    return {k.name: k.version for k in KINDS.values() if k.version is not None}


def outdated(manifest: dict[str, Any]) -> str | None:
    """Why a stored artifact is of an older computation than this wmbench makes (None:
    current, or a kind wmbench does not know)."""
    name = main_of().get(str(manifest.get("kind")), str(manifest.get("kind")))
    kind = KINDS.get(name)
    cfg = manifest.get("config") if isinstance(manifest.get("config"), dict) else {}
    if kind is None:
        return None
    if kind.outdated is not None:
        return kind.outdated(cfg)
    if kind.version is not None:
        return older(cfg.get("version"), kind.version, f"{name} version")
    return None


def main_of() -> dict[str, str]:
    """Every table -> the kind whose units write it (companions and the kind's own)."""
    return {t: k.name for k in KINDS.values() for t in k.tables}


def kind_info():
    """What the store's housekeeping needs of the kinds (``wmbench.store.cleanup``)."""
    from wmbench.store.cleanup import KindInfo

    return KindInfo(main_of(), outdated)


def table_names() -> tuple[str, ...]:
    """Every table name the store may hold, kind by kind (shell completion, listings)."""
    return tuple(t for k in KINDS.values() for t in k.tables)


def needs_torch(units: Sequence) -> bool:
    """Whether computing ``units`` runs torch (training, a learned observer)."""
    return not units or any(
        (u.kind in KINDS and KINDS[u.kind].torch)
        or getattr(getattr(u, "observer", None), "model", None) is not None for u in units)


def warm_modules() -> tuple[str, ...]:
    return tuple(dict.fromkeys(m for k in KINDS.values() for m in k.warm))


# ---------------------------------------------------------------------------- scores
def get_metric(name: str) -> Metric:
    """Resolve a score name (a kind's fixed name or pattern); unknown -> WmbenchError."""
    name = name.strip()
    for k in KINDS.values():
        m = k.find_metric(name)
        if m is not None:
            return m
    from wmbench.errors import did_you_mean

    fixed = [n for k in KINDS.values() for n in k.scores]
    hints = [k.hint for k in KINDS.values() if k.hint]
    examples = [m.name for m in list_metrics()]
    hint = did_you_mean(name, [*fixed, *examples])
    if hint:  # the closest names say enough; the catalogue is one command away
        raise WmbenchError(f"unknown metric {name!r}{hint}; wmbench rank --list-metrics "
                           "lists them")
    raise WmbenchError(f"unknown metric {name!r}; known: {', '.join(fixed)}"
                       + "".join(f", and {h}" for h in hints)
                       + " (wmbench rank --list-metrics)")


def list_metrics() -> list[Metric]:
    """Every kind's fixed scores, then examples of its patterns, for --list-metrics."""
    fixed = [m for k in KINDS.values() for m in k.scores.values()]
    return fixed + [m for k in KINDS.values() if k.listed is not None for m in k.listed()]


def metric_names() -> list[str]:
    """Fixed score names (did-you-mean, completion)."""
    return [n for k in KINDS.values() for n in k.scores]


@dataclass(frozen=True)
class Need:
    """One artifact unit a metric needs: which observer and condition it holds."""

    observer: str
    condition: str
    unit: Any  # a unit of the metric's kind


def metric_needs(m: Metric, specs: Sequence, conds: Sequence, seeds, ep,
                 warmup: int = 10, stride: int = 10) -> list[Need]:
    """The units supplying ``m`` for every (observer spec, condition), observer-major."""
    kind = get_kind(m.source)
    if kind.unit_for is None:
        raise WmbenchError(f"artifact kind {m.source!r} supplies no scores")
    return [Need(s.name, c.name, kind.unit_for(m, s, c, tuple(seeds), ep, warmup, stride))
            for s in specs for c in conds]
