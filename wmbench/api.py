"""The Python API: every command's job as a function that returns data (no printing).

evo's habit: ``ape(traj_ref, traj_est) -> Result``; here ``closedloop(...)``
returns a ``Result`` holding the units, what the planner and executor did with
them, and the per-run rows and seed summaries as Arrow tables. The CLI is a
thin layer over these functions; a notebook can use them directly::

    from wmbench import api
    res = api.closedloop("dr,ekf", "nominal", seeds=10)
    res.summary.to_pylist()

Every function takes ``store`` (a path or Store; default ``$WMBENCH_STORE`` or
``./artifacts``), ``force``, ``dry_run`` (returns the plan, computes nothing),
``executor`` and ``reporter``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa

from wmbench.config import Condition, load_conditions
from wmbench.errors import WmbenchError
from wmbench.observers import registry
from wmbench.progress import SILENT, Reporter
from wmbench.runs import requests
from wmbench.runs.base import Episode, Seeds, parse_seeds
from wmbench.runs.execute import DEFAULT_BUDGET, Run, execute
from wmbench.runs.kinds import computable_for
from wmbench.runs.plan import Plan, bind_all, plan
from wmbench.store import Store
from wmbench.store.diff import StoreDiff


@dataclass
class Result:
    """What a command did: its target units with their status, and its numbers."""

    units: list  # the target units (learned weights bound)
    status: list[str]  # per unit: cached | computed
    plan: Plan
    store: Store
    table: pa.Table | None = None  # per-run rows of the targets
    wall_s: float = 0.0
    # ``summary`` (seed summaries: observer, condition, metric, ...) and ``rows``
    # (kind-specific extra rows) are read from the store when first asked for, so a
    # command that shows neither (--quiet) reads nothing back; or set them
    summarize: Callable[[], pa.Table | None] | None = field(default=None, repr=False)
    load_rows: Callable[[], list[dict[str, Any]]] | None = field(default=None, repr=False)
    _summary: pa.Table | None = field(default=None, repr=False)
    _rows: list[dict[str, Any]] | None = field(default=None, repr=False)

    @property
    def summary(self) -> pa.Table | None:
        if self._summary is None and self.summarize is not None:
            self._summary, self.summarize = self.summarize(), None
        return self._summary

    @summary.setter
    def summary(self, value: pa.Table | None) -> None:
        self._summary, self.summarize = value, None

    @property
    def rows(self) -> list[dict[str, Any]]:
        if self._rows is None:
            self._rows = self.load_rows() if self.load_rows is not None else []
            self.load_rows = None
        return self._rows

    @rows.setter
    def rows(self, value: list[dict[str, Any]]) -> None:
        self._rows, self.load_rows = value, None

    @property
    def n_cached(self) -> int:
        return sum(s == "cached" for s in self.status)

    @property
    def n_computed(self) -> int:
        return sum(s == "computed" for s in self.status)

    def files(self) -> list[str]:
        return [str(self.store.ref(u.kind, u.key).path) for u in self.units]


def load(scenario=None):
    """A scenario by name, path or object (None: the default, ``paper``)."""
    from wmbench.scenario import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def episode(scenario=None, n_steps: int | None = None, timing: str = "paper",
            controller: str | None = None, store=None) -> Episode:
    """Episode settings in a scenario (length and controller default to the scenario's).

    ``controller``: a built-in family, a learned policy's name (``bc``), a plug-in's or
    ``module:Class(key=value)`` (wmbench.controllers.registry). A learned policy's weights
    are read from ``store`` (default ./artifacts): it must have been trained there."""
    ep = Episode(n_steps=n_steps, timing=timing, controller=controller,
                 scenario=load(scenario))
    if not ep.builtin_controller:
        from wmbench.runs.kinds.policy import bind_controller

        ep = bind_controller(open_store(store), ep)
    return ep


def open_store(store: str | Path | Store | None) -> Store:
    return store if isinstance(store, Store) else Store(store)


def store_hint(store: Store) -> str:
    """'--store PATH ' when the store is not the default one (for printed commands)."""
    from wmbench.store.store import default_root

    return "" if Path(store.root) == default_root() else f"--store {store.root} "


def conditions(spec: str | Sequence[str], conditions_file: str | Path | None = None,
               scenario=None) -> list[Condition]:
    """Condition names and groups, read in the conditions file of the scenario's plant
    (``conditions_file``: another file of that plant's conditions)."""
    axes = None if scenario is None else load(scenario).axes
    return load_conditions(conditions_file, axes).resolve(spec if isinstance(spec, str)
                                                          else list(spec))


def seeds_of(seeds: int | str | Sequence[int]) -> Seeds:
    """A count N (0..N-1), the text of --seeds ('10', '0-9,20'), or the seeds themselves."""
    if isinstance(seeds, int | str):
        return parse_seeds(seeds)
    out = tuple(int(s) for s in seeds)
    if not out:
        raise WmbenchError("no seeds given")
    return out


def _run(store: Store, targets: list, force: bool, computable, dry_run: bool, executor,
         rep: Reporter, budget: int) -> tuple[list, Run | None, Plan]:
    targets = bind_all(store, targets)
    if dry_run:
        return targets, None, plan(store, targets, force, computable, store_hint(store))
    run = execute(store, targets, force=force, computable=computable, executor=executor,
                  rep=rep, budget_bytes=budget, store_hint=store_hint(store))
    return targets, run, run.plan


def _result(store, targets, run, pl, summary_metrics=None) -> Result:
    status = [run.status.get(u.key, "cached") if run else pl.by_key()[u.key].status
              for u in targets]
    res = Result(targets, status, pl, store, wall_s=run.wall_s if run else 0.0)
    if run is not None and summary_metrics is not None and targets:
        def summarize_targets() -> pa.Table:
            from wmbench.stats.summary import summarize

            return summarize(res.files(), list(dict.fromkeys(
                u.observer.name for u in targets)), list(dict.fromkeys(
                    u.condition.name for u in targets)), summary_metrics)

        res.summarize = summarize_targets
    return res


def compute(targets: Sequence, *, computable: Sequence[str] | None = None, store=None,
            force: bool = False, dry_run: bool = False, executor=None,
            reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Result:
    """Plan and compute any units (a plug-in kind's, or a mix): ``computable`` defaults to
    the targets' kinds and the kinds of their stage they read (``computable_for``)."""
    st = open_store(store)
    targets = list(targets)
    if not targets:
        raise WmbenchError("nothing to compute")
    if computable is None:
        computable = tuple(dict.fromkeys(k for u in targets for k in computable_for(u.kind)))
    t, run, pl = _run(st, targets, force, tuple(computable), dry_run, executor, reporter,
                      budget)
    return _result(st, t, run, pl)


def simulate(conds: str | Sequence[str], seeds: int | Sequence[int] = 10, *,
             episode: Episode | None = None, conditions_file=None, store=None,
             force: bool = False, dry_run: bool = False, executor=None,
             reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Result:
    """Expert trajectory logs per condition and seed (the replay protocol's input)."""
    st = open_store(store)
    episode = episode or Episode()
    targets = requests.trajectories(conditions(conds, conditions_file, episode.scenario), seeds_of(seeds), episode)
    t, run, pl = _run(st, targets, force, computable_for("trajectories"), dry_run, executor,
                      reporter, budget)
    return _result(st, t, run, pl)


def replay(observers: str | Sequence[str], conds: str | Sequence[str],
           seeds: int | Sequence[int] = 10, *, episode: Episode | None = None,
           conditions_file=None, store=None, force: bool = False, dry_run: bool = False,
           executor=None, reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Result:
    """Every observer over the logged expert trajectories: position/heading RMSE per run."""
    from wmbench.stats.summary import REPLAY_METRICS

    st = open_store(store)
    episode = episode or Episode()
    targets = requests.replays(registry.resolve(observers, episode.scenario), conditions(conds, conditions_file, episode.scenario),
                               seeds_of(seeds), episode)
    t, run, pl = _run(st, targets, force, computable_for("replay"), dry_run, executor,
                      reporter, budget)
    return _result(st, t, run, pl, REPLAY_METRICS)


def replay_log(observers: str | Sequence[str], log: str | Path, *, robot: int = 1,
               dt: float | None = None, scenario=None, store=None, force: bool = False,
               dry_run: bool = False, executor=None, reporter: Reporter = SILENT,
               budget: int = DEFAULT_BUDGET) -> Result:
    """Observers over a logged run wmbench did not simulate (``wmbench replay --log``): a
    folder in wmbench's log layout or UTIAS MRCLAM's (``robot``: which robot), aligned to
    the step ``dt`` (default: the log's own, else 0.1 s; MRCLAM 0.02 s). The log is an
    artifact keyed by its files' sha256. ``rows``: per observer, position/heading RMSE
    against the log's ground truth (NaN without one) and the NIS of an observer that
    reports its innovations (the EKF): mean NIS per degree of freedom and the share of
    updates inside the 95% chi-square interval. Learned observers are those trained in
    ``scenario`` (default: the paper's)."""
    from wmbench.runs.kinds.logs import LogReplayUnit, LogUnit

    st = open_store(store)
    unit = LogUnit.read(log, robot, dt)
    targets = [LogReplayUnit(s, unit) for s in registry.resolve(observers, load(scenario))]
    t, run, pl = _run(st, targets, force, computable_for("logreplay"), dry_run, executor,
                      reporter, budget)
    res = _result(st, t, run, pl)
    if run is not None:
        res.load_rows = lambda: [r for u in t for r in st.read("logreplay", u.key).to_pylist()]
    return res


def closedloop(observers: str | Sequence[str], conds: str | Sequence[str],
               seeds: int | Sequence[int] = 10, *, episode: Episode | None = None,
               traces: bool = False, conditions_file=None, store=None, force: bool = False,
               dry_run: bool = False, executor=None, reporter: Reporter = SILENT,
               budget: int = DEFAULT_BUDGET) -> Result:
    """Each observer's estimate drives the controller: tracking metrics per run."""
    from wmbench.stats.summary import CLOSEDLOOP_METRICS

    st = open_store(store)
    episode = episode or Episode()
    targets = requests.closedloops(registry.resolve(observers, episode.scenario),
                                   conditions(conds, conditions_file, episode.scenario), seeds_of(seeds), episode,
                                   traces)
    t, run, pl = _run(st, targets, force, computable_for("closedloop"), dry_run, executor,
                      reporter, budget)
    return _result(st, t, run, pl, CLOSEDLOOP_METRICS)


def rollout(observers: str | Sequence[str], conds: str | Sequence[str],
            seeds: int | Sequence[int] = 10, *, grid: Sequence[tuple[int, int | None]] = (
                (20, None),), mode: str = "measured", warmup: int = 10, stride: int = 10,
            episode: Episode | None = None, conditions_file=None, store=None,
            force: bool = False, dry_run: bool = False, executor=None,
            reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Result:
    """H-step rollouts from forks of the replay; ``rows``: per-unit scores and growth curves."""
    from wmbench.runs.kinds.rollout import rollout_scores

    st = open_store(store)
    episode = episode or Episode()
    if stride < 1:
        raise WmbenchError(f"--stride must be >= 1, got {stride}")
    targets = requests.rollouts(registry.resolve(observers, episode.scenario), conditions(conds, conditions_file, episode.scenario),
                                seeds_of(seeds), episode, grid, mode, warmup, stride)
    t, run, pl = _run(st, targets, force, computable_for("rollout"), dry_run, executor,
                      reporter, budget)
    res = _result(st, t, run, pl)
    if run is not None:
        res.load_rows = lambda: rollout_scores(st, t)
    return res


def errorshape(settings=None, *, scenario=None, store=None, force: bool = False,
               dry_run: bool = False, reporter: Reporter = SILENT) -> Result:
    """The error-shape experiment: equal position RMSE, unequal tracking."""
    from wmbench.runs.kinds.errorshape import ErrorShapeSettings, ErrorShapeUnit

    st = open_store(store)
    targets = [ErrorShapeUnit(settings or ErrorShapeSettings(), load(scenario))]
    t, run, pl = _run(st, targets, force, computable_for("errorshape"), dry_run, None, reporter,
                      DEFAULT_BUDGET)
    res = _result(st, t, run, pl)
    if run is not None:
        res.table = st.read("errorshape", t[0].key)
    return res


def train(entries: Sequence, *, store=None, force: bool = False, dry_run: bool = False,
          executor=None, reporter: Reporter = SILENT) -> Result:
    """Train learned models (zoo entries); checkpoints are cached by key."""
    from wmbench.runs.base import dedupe
    from wmbench.runs.kinds.learned import CheckpointUnit

    st = open_store(store)
    targets = dedupe(CheckpointUnit(e) for e in entries)
    t, run, pl = _run(st, targets, force, computable_for("checkpoint"), dry_run, executor,
                      reporter, DEFAULT_BUDGET)
    return _result(st, t, run, pl)


def train_policy(names: str | Sequence[str], *, scenario=None, models_file=None,
                 store=None, force: bool = False, dry_run: bool = False, executor=None,
                 reporter: Reporter = SILENT) -> Result:
    """Train behaviour-cloned policies (``[policy.NAME]`` of configs/models.toml, or of
    ``models_file``) in a scenario, with the expert trajectories they need; cached by key.
    (``--controller NAME`` reads the default models file: a policy of another file drives
    only through the API, ``Episode(controller=ControllerSpec(...))``.)"""
    from wmbench.learned.policy import load_policies, policy_entry
    from wmbench.runs.base import dedupe
    from wmbench.runs.kinds.policy import PolicyUnit

    st = open_store(store)
    sc = load(scenario)
    tables = load_policies(models_file)
    for n in _names(names):
        if n not in tables:
            raise WmbenchError(f"unknown policy {n!r}; known: {', '.join(tables) or 'none'}")
    targets = dedupe(PolicyUnit(policy_entry(n, sc, tables[n])) for n in _names(names))
    t, run, pl = _run(st, targets, force, ("policy", "trajectories"), dry_run, executor,
                      reporter, DEFAULT_BUDGET)
    return _result(st, t, run, pl)


def check_controller(name: str, *, scenario=None, store=None) -> list:
    """The controller conformance checks (wmbench.controllers.testing) of one controller
    in a scenario: a list of CheckResult."""
    from wmbench.controllers.testing import run_checks

    ep = episode(scenario, controller=name, store=store)
    return run_checks(ep.controller, ep.scenario)


def train_histories(units: Sequence, *, store=None) -> dict[str, Any]:
    """checkpoint key -> its ``TrainHistory`` (validation curve, best epoch, whether the
    best is the last epoch) for every trained checkpoint unit of ``units``; untrained
    ones are left out."""
    from wmbench.runs.kinds.learned import read_history

    st = open_store(store)
    return {u.key: read_history(st, u) for u in units
            if st.exists("checkpoint", u.key) and st.exists("train_history", u.key)}


def query(sql: str, *, store=None) -> pa.Table:
    """Run SQL over the store's views (read-only) and return Arrow."""
    from wmbench.store.views import query as run_query

    return run_query(open_store(store), sql)


def _how(st: Store, executor, reporter: Reporter, budget: int):
    from wmbench.runs.execute import ExecOptions

    return ExecOptions(executor, reporter, budget, store_hint(st))


def _names(values: str | Sequence[str] | None) -> list[str]:
    from wmbench.stats.catalog import split_names

    if values is None:
        return []
    return split_names([values] if isinstance(values, str) else list(values))


def rank(metrics: str | Sequence[str], observers: str | Sequence[str],
         conds: str | Sequence[str], seeds: int | str = 10, *, target: str = "closedloop_ct",
         compare: str | None = None, boot: int = 10_000, perm: int = 10_000,
         boot_seed: int = 0, seed_bootstrap: int = 0, episode: Episode | None = None,
         warmup: int = 10, stride: int = 10, compute: bool = False, force: bool = False,
         dry_run: bool = False, conditions_file=None, store=None, executor=None,
         reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET):
    """Offline scores against a closed-loop target (``wmbench rank``): a RankRun whose
    ``result.summary`` has one row per score (rho, top-1 failures, regret, intervals).
    Missing inputs raise MissingInputs (naming the commands that make them) unless
    ``compute``; ``force`` recomputes the table (its SQL script is then in
    ``result.script``); ``dry_run`` returns the plan (a Plan), computing nothing."""
    from wmbench.runs.kinds import get_metric
    from wmbench.runs.scores import input_kinds, rank_tables, rank_unit
    from wmbench.stats.rank import RankOptions

    st = open_store(store)
    episode = episode or Episode()
    names = _names(metrics) or ["replay_pos"]
    cmp = get_metric(compare).name if compare else None
    opts = RankOptions(compare=cmp, boot=boot, perm=perm, boot_seed=boot_seed,
                       seed_bootstrap=seed_bootstrap)
    unit = rank_unit(st, [get_metric(n) for n in names], get_metric(target),
                     registry.resolve(observers, episode.scenario),
                     conditions(conds, conditions_file, episode.scenario), seeds_of(seeds), episode, opts,
                     warmup, stride)
    if dry_run:
        return plan(st, [unit], force, ("rank", *input_kinds(compute)), store_hint(st))
    (run,) = rank_tables(st, [unit], compute_inputs=compute, force=force,
                         how=_how(st, executor, reporter, budget))
    return run


@dataclass
class Compared:
    """``wmbench compare``: two observers on one score (``kind`` "observers"), or two
    offline scores by their selection regret against ``target`` ("scores"); per condition
    the values (and, for scores, each score's pick and the closed-loop oracle)."""

    a: str
    b: str
    kind: str  # "observers" | "scores"
    compared: str  # what the values are ("closedloop_ct", "selection regret in ...")
    unit: str
    comparison: Any  # wmbench.stats.compare.Comparison
    observers: list[str]
    conditions: list[str]
    seeds: tuple[int, ...]
    episode: Episode
    picks: dict[str, tuple[str, str, str]] | None = None  # condition -> (a's, b's, oracle)

    def per_condition(self) -> list[dict[str, Any]]:
        rows = self.comparison.per_condition()
        if self.picks is not None:
            for r in rows:
                r["a_pick"], r["b_pick"], r["oracle"] = self.picks[r["condition"]]
        return rows


def is_score(name: str) -> bool:
    """Whether ``name`` is a score's name (fixed, or following a kind's pattern)."""
    from wmbench.runs.kinds import get_metric

    try:
        get_metric(name)
    except WmbenchError:
        return False
    return True


def compare(a: str, b: str, *, metric: str | None = None, target: str = "closedloop_ct",
            observers: str | Sequence[str] = "core", conds: str | Sequence[str] = "sweep24",
            seeds: int | str = 10, episode: Episode | None = None, warmup: int = 10,
            stride: int = 10, boot: int = 10_000, perm: int = 10_000, boot_seed: int = 0,
            compute: bool = False, conditions_file=None, store=None, executor=None,
            reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Compared:
    """Paired per-condition differences ``a - b`` (``wmbench compare``): two observers on
    ``metric`` (default closedloop_ct), or two offline scores by their selection regret
    among ``observers``; a paired bootstrap interval and a sign-flip p over conditions."""
    from wmbench.runs.kinds import get_metric
    from wmbench.runs.scores import metric_scores, rank_tables, rank_unit
    from wmbench.stats.compare import paired_compare
    from wmbench.stats.rank import RankOptions

    scores = is_score(a) and is_score(b)
    if is_score(a) != is_score(b):
        raise WmbenchError(f"compare two observers or two scores, not one of each ({a!r} is "
                           f"{'a score' if is_score(a) else 'not a score'}, {b!r} is "
                           f"{'a score' if is_score(b) else 'not a score'})")
    if a == b:
        raise WmbenchError(f"A and B are the same ({a!r})")
    if scores and metric is not None:
        raise WmbenchError("--metric goes with two observers; two scores are compared by "
                           "their selection regret against --target")
    if warmup < 0 or stride < 1:
        raise WmbenchError("--warmup must be >= 0 and --stride >= 1")
    RankOptions(boot=max(boot, 1), perm=max(perm, 1), boot_seed=boot_seed)  # validates
    st = open_store(store)
    episode = episode or Episode()
    conds_ = conditions(conds, conditions_file, episode.scenario)
    seed_set = seeds_of(seeds)
    cond_names = [c.name for c in conds_]
    how = _how(st, executor, reporter, budget)
    picks = None
    if scores:
        specs = registry.resolve(observers, episode.scenario)
        if len(specs) < 2:
            raise WmbenchError("comparing scores needs at least two --observers to pick from")
        tgt = get_metric(target)
        opts = RankOptions(compare=b, boot=max(boot, 1), perm=max(perm, 1),
                           boot_seed=boot_seed)
        unit = rank_unit(st, [get_metric(a), get_metric(b)], tgt, specs, conds_, seed_set,
                         episode, opts, warmup, stride)
        (run,) = rank_tables(st, [unit], compute_inputs=compute, how=how)
        by = {(r["metric"], r["condition"]): r for r in run.result.per_condition.to_pylist()}
        va = [by[(a, c)]["regret"] for c in cond_names]
        vb = [by[(b, c)]["regret"] for c in cond_names]
        picks = {c: (by[(a, c)]["chosen"], by[(b, c)]["chosen"], by[(a, c)]["oracle"])
                 for c in cond_names}
        what, unit_of = f"selection regret in {tgt.name}", tgt.unit
    else:
        m = get_metric(metric or "closedloop_ct")
        specs = registry.resolve(f"{a},{b}", episode.scenario)
        if len(specs) != 2:
            raise WmbenchError(f"A and B must be one observer each ({a!r} and {b!r} give "
                               f"{len(specs)}: {', '.join(s.name for s in specs)})")
        got = metric_scores(st, m, specs, conds_, seed_set, episode, warmup, stride,
                            compute_inputs=compute, how=how)
        na, nb = specs[0].name, specs[1].name
        va = [got.get((na, c), (None, 0))[0] for c in cond_names]
        vb = [got.get((nb, c), (None, 0))[0] for c in cond_names]
        what, unit_of = m.name, m.unit
    res = paired_compare([float("nan") if v is None else v for v in va],
                         [float("nan") if v is None else v for v in vb], cond_names,
                         a=a, b=b, boot=boot, perm=perm, boot_seed=boot_seed)
    return Compared(a, b, "scores" if scores else "observers", what, unit_of, res,
                    [s.name for s in specs], cond_names, seed_set, episode, picks)


def proxies(metrics: str | Sequence[str] | None = None, observers: str | Sequence[str] = "core",
            conds: str | Sequence[str] = "sweep24", seeds: int = 10, *,
            target: str = "closedloop_ct", seed_bootstrap: int = 1000, splits: int = 200,
            criterion: str = "rho", baseline: str | None = "default", boot_seed: int = 0,
            split_seed: int = 0, episode: Episode | None = None, warmup: int = 10,
            stride: int = 10, compute: bool = False, threads: int = 1, conditions_file=None,
            store=None, executor=None, reporter: Reporter = SILENT,
            budget: int = DEFAULT_BUDGET):
    """The proxy leaderboard (``wmbench proxies``): every offline score (default: the
    catalogue's families) against a closed-loop target, with seed-bootstrap intervals and
    held-out selection. ``baseline``: "default" (replay_pos when it is compared), None
    (none) or a score's name. Returns a ProxyRun (``result``: the leaderboard)."""
    from wmbench.runs.base import seed_range
    from wmbench.runs.kinds import get_metric
    from wmbench.runs.scores import (
        DEFAULT_BASELINE,
        ProxyRequest,
        check_offline,
        proxies_from_store,
        resolve_metrics,
    )
    from wmbench.stats.proxies import ProxyOptions

    ms = resolve_metrics(_names(metrics))
    check_offline(ms)
    names = [m.name for m in ms]
    if baseline == "default":
        base = DEFAULT_BASELINE if DEFAULT_BASELINE in names else None
    elif baseline is None or baseline.strip().lower() == "none":
        base = None
    else:
        base = get_metric(baseline).name
        if base not in names:
            raise WmbenchError(f"--baseline {base}: not one of the scores compared (add it "
                               "with -m, or --baseline none)")
    opts = ProxyOptions(seed_bootstrap=seed_bootstrap, splits=splits, criterion=criterion,
                        baseline=base)
    st = open_store(store)
    episode = episode or Episode()
    conds_ = conditions(conds, conditions_file, episode.scenario)
    if splits and len(conds_) < 2:
        raise WmbenchError("held-out selection needs at least 2 conditions (or --splits 0)")
    specs = registry.resolve(observers, episode.scenario)
    req = ProxyRequest(tuple(ms), get_metric(target), tuple(specs), tuple(conds_),
                       seed_range(seeds), episode, opts, boot_seed, split_seed, warmup, stride)
    return proxies_from_store(st, req, compute_inputs=compute,
                              how=_how(st, executor, reporter, budget), threads=threads)


@dataclass
class Exported:
    """What ``wmbench export`` wrote: the folder, every file, and the tracks (per run, or
    per fork of a rollout) they hold."""

    out: Path
    files: list[Path]
    tracks: list


def export(observers: str | Sequence[str], conds: str | Sequence[str],
           seeds: int | str | Sequence[int] = 3, *, out: str | Path,
           protocols: Sequence[str] = ("replay",), formats: Sequence[str] = ("tum",),
           H: int = 20, k: int | None = None, warmup: int = 10, stride: int = 10,
           episode: Episode | None = None, conditions_file=None, store=None, executor=None,
           reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET) -> Exported:
    """Ground truth and every observer's estimate, per run, as files evo and other tools
    read (``formats``: tum, kitti, euroc, and tidy: one Parquet + CSV table of every
    pose), for replay, closed loop and H-step rollouts (interval ``k``; None: inf).
    Files: ``OUT/FORMAT/PROTOCOL[_H.._k..]_OBSERVER_CONDITION_sSEED[_tFORK]_{gt,est}.EXT``;
    missing artifacts are computed (closed loop with its per-step traces)."""
    from wmbench.poses import FORMATS, SUFFIX, write
    from wmbench.runs import export as ex
    from wmbench.runs.execute import ensure

    protocols, formats = list(dict.fromkeys(protocols)), list(dict.fromkeys(formats))
    bad = [p for p in protocols if p not in ex.PROTOCOLS]
    if bad or not protocols:
        raise WmbenchError(f"--protocol: unknown {', '.join(bad) or '(none given)'}; known: "
                           f"{', '.join(ex.PROTOCOLS)}")
    bad = [f for f in formats if f not in (*FORMATS, "tidy")]
    if bad or not formats:
        raise WmbenchError(f"--format: unknown {', '.join(bad) or '(none given)'}; known: "
                           f"{', '.join((*FORMATS, 'tidy'))}")
    st = open_store(store)
    episode = episode or Episode()
    specs = registry.resolve(observers, episode.scenario)
    cs, seed_set = conditions(conds, conditions_file, episode.scenario), seeds_of(seeds)
    how = _how(st, executor, reporter, budget)
    tracks: list = []
    replays = requests.replays(specs, cs, seed_set, episode)
    if "replay" in protocols:
        ensure(st, replays, computable=computable_for("replay"), how=how)
        tracks += ex.replay_tracks(st, replays)
    if "closedloop" in protocols:
        loops = requests.closedloops(specs, cs, seed_set, episode, traces=True)
        ensure(st, loops, computable=computable_for("closedloop"), how=how)
        tracks += ex.closedloop_tracks(st, loops)
    if "rollout" in protocols:
        ensure(st, [u.trajectories for u in replays], computable=("trajectories",), how=how)
        tracks += ex.rollout_tracks(st, replays, H, k, warmup, stride)
    root = Path(out)
    files: list[Path] = []
    for fmt in formats:
        if fmt == "tidy":
            continue
        folder = _folder(root / fmt)
        for tr in tracks:
            for what, pose in (("gt", tr.truth), ("est", tr.est)):
                files.append(_write_text(folder / f"{tr.name}_{what}{SUFFIX[fmt]}",
                                         write(fmt, tr.t, pose)))
    if "tidy" in formats:
        import pyarrow.csv as pcsv
        import pyarrow.parquet as pq

        _folder(root)
        table = ex.tidy(tracks)
        files.append(_atomic(root / "tracks.parquet", lambda p: pq.write_table(table, p)))
        files.append(_atomic(root / "tracks.csv", lambda p: pcsv.write_csv(table, p)))
    return Exported(root, files, tracks)


def _atomic(path: Path, write) -> Path:
    """``write(tmp)`` then rename onto ``path``: a killed export leaves no half file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise WmbenchError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def _folder(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise WmbenchError(f"cannot create {path}: {e.strerror or e}") from None
    return path


def _write_text(path: Path, text: str) -> Path:
    return _atomic(path, lambda p: p.write_text(text))


@dataclass
class StudyRun:
    """What ``wmbench study run`` did: the study file, its designs (or scenarios), the
    stages and the wall seconds of each step."""

    path: Path
    designs: list[str]  # a generalization study's scenarios
    stages: list[str]
    wall_s: dict[str, float]
    generalization: bool = False


@dataclass
class StudyStatus:
    """``wmbench study run --dry-run``: the steps a study run would take and, per step, the
    status of each of its units (``wmbench.runs.plan.Step``: cached, missing, stale with
    the reason, damaged); nothing is computed."""

    path: Path
    designs: list[str]  # a generalization study's scenarios
    stages: list[str]
    steps: list[tuple[str, list]]
    generalization: bool = False

    def counts(self) -> dict[str, int]:
        """Units by status over every step (each unit once)."""
        seen: dict[str, str] = {}
        for _, steps in self.steps:
            for s in steps:
                seen.setdefault(s.unit.key, s.shown)
        out: dict[str, int] = {}
        for v in seen.values():
            out[v] = out.get(v, 0) + 1
        return out


def _study_path(path: str | Path | None) -> Path:
    from wmbench.config import find_config

    return find_config("paper.toml", path, "argument").path


def _designs(st, designs: Sequence[str] | None) -> list[str]:
    names = list(designs) if designs else list(st.designs)
    for d in names:
        st.design(d)  # an unknown name fails here
    return names


def study(path: str | Path | None = None, designs: Sequence[str] | None = None,
          stages: Sequence[str] | None = None, *, seeds: int | None = None, store=None,
          executor=None, reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET,
          say=lambda msg: None, dry_run: bool = False):
    """``wmbench study run``: compute a study's (or a generalization study's) units, design
    by design (scenario by scenario); ``say`` gets a line before and after each step.
    ``path``: the study TOML (default: paper.toml of $WMBENCH_CONFIGS, ./configs or the
    package's); ``seeds`` overrides the paper design's evaluation seeds. A StudyRun, or
    with ``dry_run`` a StudyStatus (every step's units and their status; nothing run)."""
    from wmbench.study import (
        STAGES,
        is_generalization,
        load_generalization,
        load_study,
        run_generalization,
        run_study,
    )
    from wmbench.study.generalization import STAGES as GEN_STAGES
    from wmbench.study.runner import Runner

    path = _study_path(path)
    st = open_store(store)
    dry = Runner(st, dry_run=True) if dry_run else None
    if is_generalization(path):
        if designs or seeds is not None:
            raise WmbenchError("--design and --seeds do not apply to a generalization study")
        g = load_generalization(path)
        stage_list = list(stages or GEN_STAGES)
        times = run_generalization(st, g, stage_list, executor, reporter, budget, say, dry)
        if dry is not None:
            return StudyStatus(path, list(g.scenarios), stage_list, dry.planned, True)
        return StudyRun(path, list(g.scenarios), stage_list, times, True)
    s = load_study(path)
    names = _designs(s, designs)
    stage_list = list(stages or [*STAGES, "rank"])
    times = run_study(st, s, names, stage_list, executor, reporter, seeds, budget, say, dry)
    if dry is not None:
        return StudyStatus(path, names, stage_list, dry.planned)
    return StudyRun(path, names, stage_list, times)


def report(path: str | Path | None = None, designs: Sequence[str] | None = None, *,
           seeds: int | None = None, store=None, threads: int = 1):
    """``wmbench report`` without writing files: the built Report (sections with tables
    and matplotlib figures, and the claims with their estimates and verdicts). It
    computes no observations; a missing one is an error naming `wmbench study run`."""
    from wmbench.report.build import build
    from wmbench.report.generalization import build_generalization
    from wmbench.study import is_generalization, load_generalization, load_study

    path = _study_path(path)
    st = open_store(store)
    if is_generalization(path):
        if designs or seeds is not None:
            raise WmbenchError("--design and --seeds do not apply to a generalization study")
        return build_generalization(st, load_generalization(path))
    s = load_study(path)
    return build(st, s, _designs(s, designs), seeds, threads=threads)


def diff(store_a: str | Path, store_b: str | Path, *, tolerance: float = 0.0
         ) -> StoreDiff:
    """What differs between two stores (``wmbench diff``): artifacts in one and not the
    other (kind, key), and for units in both whose bytes differ, the summary numbers that
    changed by more than ``tolerance`` (``wmbench.store.diff``). Reads both stores through
    their verified reads; writes nothing. A missing store or a folder that is not a store
    is a WmbenchError."""
    from wmbench.store import diff as store_diff

    a = store_diff.open_store(store_a, "STORE_A")
    b = store_diff.open_store(store_b, "STORE_B")
    return store_diff.diff(a, b, tolerance)
