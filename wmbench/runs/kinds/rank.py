"""Rank tables: offline scores against a closed-loop target (``wmbench rank``), planned and
written like every other unit.

A :class:`RankUnit` names the scores, the target, the observers x conditions x seeds of
one episode setting and the statistic options; its upstream units are the artifacts
that hold every score's per-seed values (``metric:observer@condition`` -> unit), so
its key is the hash the rank tables always had (``wmbench.stats.rank.rank_key``). Its
task runs the rank SQL (``wmbench.stats.rank.compute_rank``) over those artifacts'
files and runs where the store is (``Kind.local``): DuckDB reads the Parquet files by
path. It writes ``rank`` (one row per score), ``rank_conditions`` and, with a seed
bootstrap or a comparison, ``rank_replicates`` and ``rank_resamples``.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.runs.base import (
    _NOTICK,
    BuildContext,
    Command,
    Episode,
    Output,
    Sizing,
    Tick,
    UnitBase,
    plant_column,
    seed_option,
)
from wmbench.stats.catalog import Metric

if TYPE_CHECKING:  # wmbench.stats.rank imports DuckDB: a closed loop never needs it
    from wmbench.config import Condition
    from wmbench.observers.registry import ObserverSpec
    from wmbench.stats.rank import RankOptions, RankResult, ScoreInput

TABLES = ("rank_resamples", "rank_replicates", "rank_conditions", "rank")


@dataclass(frozen=True)
class RankUnit(UnitBase):
    """Ranking statistics of ``metrics`` against ``target`` over observers x conditions x
    seeds 0..n_seeds-1 (``warmup``/``stride``: the rollout scores' forks).

    ``needs``: per score read (``scored``: the ranked ones, the target, the --compare one,
    each once), its Needs (observer, condition, unit), observer-major: the upstream units,
    made by ``wmbench.runs.scores.rank_unit`` from the kinds table with the observers'
    learned weights bound (the keys of the upstream units hash them)."""

    kind: ClassVar[str] = "rank"
    metrics: tuple[Metric, ...]
    target: Metric
    observers: tuple[ObserverSpec, ...]
    conditions: tuple[Condition, ...]
    n_seeds: int
    episode: Episode
    options: RankOptions
    warmup: int
    stride: int
    compare: Metric | None
    needs_by_score: tuple[tuple[Metric, tuple[Any, ...]], ...]

    def __post_init__(self) -> None:
        names = [m.name for m in self.metrics]
        if not names:
            raise WmbenchError("no metric given")
        if len(set(names)) != len(names):
            raise WmbenchError("a metric is listed twice")
        if len(self.observers) < 2:
            raise WmbenchError("ranking needs at least two observers")
        if self.n_seeds < 1:
            raise WmbenchError("rank needs at least one seed")
        if self.warmup < 0 or self.stride < 1:
            raise WmbenchError("--warmup must be >= 0 and --stride >= 1")
        if (self.compare.name if self.compare else None) != self.options.compare:
            raise WmbenchError("rank: the --compare score and the options disagree")
        if [m.name for m, _ in self.needs_by_score] != [m.name for m in self.scored]:
            raise WmbenchError("rank: the input units do not follow the scores read")

    # -- the scores and the units that hold them ------------------------------------
    @property
    def scored(self) -> list[Metric]:
        """Every score read: the ranked ones, the target, the --compare one (once each)."""
        cmp = self.compare
        return list(dict.fromkeys([*self.metrics, self.target, *([cmp] if cmp else [])]))

    @functools.cached_property
    def needs_by_metric(self) -> dict[str, tuple]:
        """Per score, its Needs (observer, condition, unit), observer-major."""
        return {m.name: needs for m, needs in self.needs_by_score}

    def upstream(self) -> dict[str, Any]:
        return {f"{m.name}:{n.observer}@{n.condition}": n.unit
                for m in self.scored for n in self.needs_by_metric[m.name]}

    def needs(self) -> tuple[Any, ...]:
        return tuple({u.key: u for u in self.upstream().values()}.values())

    # -- identity ----------------------------------------------------------------------
    @property
    def config(self) -> dict[str, Any]:
        return {"protocol": "rank", "metrics": [m.identity() for m in self.metrics],
                "target": self.target.identity(),
                "observers": [s.name for s in self.observers],
                "conditions": [c.name for c in self.conditions], "seeds": int(self.n_seeds),
                "options": _options_identity(self.options)}

    @property
    def companions(self) -> tuple[str, ...]:  # type: ignore[override]
        o = self.options
        out = ["rank_resamples"] if (o.compare or o.seed_bootstrap) else []
        if o.seed_bootstrap:
            out.append("rank_replicates")
        return (*out, "rank_conditions")

    @property
    def label(self) -> str:
        return f"{', '.join(m.name for m in self.metrics)} vs {self.target.name}"

    @property
    def slot(self) -> str:
        return (f"rank|{self.label}|{','.join(s.name for s in self.observers)}|"
                f"{','.join(c.name for c in self.conditions)}|{self.n_seeds}")

    def cli(self) -> Command:
        from wmbench.stats.rank import RankOptions

        o, d = self.options, RankOptions()
        opts = ["-m", ",".join(m.name for m in self.metrics)]
        if self.target.name != "closedloop_ct":
            opts += ["--target", self.target.name]
        opts += seed_option(tuple(range(self.n_seeds)))
        for name, flag in (("compare", "--compare"), ("boot", "--boot"), ("perm", "--perm"),
                           ("boot_seed", "--boot-seed"), ("seed_bootstrap", "--seed-bootstrap")):
            v = getattr(o, name)
            if v != getattr(d, name):
                opts += [flag, str(v)]
        if self.warmup != 10:
            opts += ["--warmup", str(self.warmup)]
        if self.stride != 10:
            opts += ["--stride", str(self.stride)]
        return Command("rank", (("--observers", tuple(s.name for s in self.observers)),
                                ("--conditions", tuple(c.name for c in self.conditions))),
                       (*opts, *self.episode.options()))


def _options_identity(opts: RankOptions) -> dict[str, Any]:
    from wmbench.stats.rank import options_identity

    return options_identity(opts)


@dataclass(frozen=True)
class RankTask:
    """One rank table, computed where the store is (its SQL reads the input files)."""

    unit: RankUnit
    inputs: tuple[ScoreInput, ...]  # the ranked scores, in order
    target: ScoreInput
    extra: tuple[ScoreInput, ...]  # the --compare score when it is not ranked
    resample_path: str

    label: ClassVar[str] = "rank"
    ticks: ClassVar[int] = 1

    @property
    def produces(self) -> list:
        return [self.unit]

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.stats.rank import compute_rank, stored_notes

        t0 = time.perf_counter()
        u = self.unit
        res = compute_rank(list(self.inputs), self.target, [s.name for s in u.observers],
                           [c.name for c in u.conditions], u.n_seeds, u.options,
                           extra=list(self.extra), resample_path=self.resample_path)
        tables = {"rank_conditions": res.per_condition, "rank": res.summary}
        if res.resamples is not None:
            tables["rank_resamples"] = res.resamples
        if res.replicates is not None:
            tables["rank_replicates"] = res.replicates
        for name, value in plant_column(u.episode.scenario).items():  # not the unicycle's
            tables = {k: t.append_column(name, pa.array([value] * t.num_rows, pa.string()))
                      if isinstance(t, pa.Table) else t for k, t in tables.items()}
        tick()
        # the notes the stored tables cannot give back (seeds left out) go in the manifest;
        # the result itself (its SQL script) is this command's only
        extra = {"notes": [n for n in res.notes if n not in stored_notes(res.summary)]}
        return [Output(u.key, 0, 1, tables, time.perf_counter() - t0, extra, memo=res)]


def build(ctx: BuildContext, units: list[RankUnit], size: Sizing) -> list:
    """One task per rank table, its input files named by path (the store's own files)."""
    from wmbench.stats.rank import ScoreInput

    def score_input(u: RankUnit, m: Metric) -> ScoreInput:
        return ScoreInput(m, tuple(str(ctx.store.ref(n.unit.kind, n.unit.key).path)
                                   for n in u.needs_by_metric[m.name]))

    tasks = []
    for u in units:
        cmp = u.compare
        extra = (score_input(u, cmp),) if cmp is not None and cmp not in u.metrics else ()
        tasks.append(RankTask(u, tuple(score_input(u, m) for m in u.metrics),
                              score_input(u, u.target), extra,
                              str(ctx.store.ref("rank_resamples", u.key).path)))
    return tasks


def read_result(store, unit: RankUnit) -> RankResult:
    """A stored rank table back as a RankResult (no SQL script: it was not run now)."""
    from wmbench.stats.rank import RankResult, stored_notes

    def table(kind):
        return store.read(kind, unit.key).drop_columns(["artifact"])

    summary = table("rank")
    reps = table("rank_replicates") if unit.options.seed_bootstrap else None
    man = store.manifest("rank", unit.key)
    notes = stored_notes(summary) + [n for n in (man.get("notes") or []) if isinstance(n, str)]
    return RankResult(summary, table("rank_conditions"), None, "", notes, reps)


def outdated(cfg: dict[str, Any]) -> str | None:
    """A rank table of an older rank version or of other rank SQL."""
    from wmbench.runs.base import older
    from wmbench.stats.rank import VERSION, sql_fingerprint

    opts = cfg.get("options") if isinstance(cfg.get("options"), dict) else {}
    why = older(opts.get("version"), VERSION, "rank version")
    if why is None and opts.get("sql") != sql_fingerprint():
        why = "rank SQL changed since"
    return why
