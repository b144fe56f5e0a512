"""The generalization study (configs/generalization.toml): the paper's question asked in
several worlds.

For each scenario (the paper's figure-eight with pure pursuit, the same path with
Kanayama's controller, a racetrack, a faster figure-eight, ...) the study trains the
zoo's learned primary observers *in that scenario* (training seed 0), evaluates the six
primary observers over the sweep conditions, and ranks the paper's selection scores
(replay position and heading RMSE, the measurement-free H = 20 rollout) and the k sweep
at H = 20 against closed loop, with seed-bootstrap intervals. The claims of
``wmbench.report.claims`` that concern offline evaluation are then judged per scenario.

``wmbench study run configs/generalization.toml`` computes it; ``wmbench report --study
configs/generalization.toml`` writes its report (``make generalization`` runs both).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from wmbench.config import CONFIG_DIR, read_toml
from wmbench.errors import WmbenchError
from wmbench.runs.kinds import kinds_in
from wmbench.study.runner import Runner
from wmbench.study.spec import ProxySpec, RankSpec, csv_field, parse_proxies, with_training_seed

if TYPE_CHECKING:
    from wmbench.config import Condition
    from wmbench.observers.registry import ObserverSpec
    from wmbench.progress import Reporter
    from wmbench.runs.base import Episode, Seeds
    from wmbench.runs.kinds.rank import RankUnit
    from wmbench.runs.scores import ProxyRun, RankRun
    from wmbench.store import Store
    from wmbench.study.runner import Executor

STAGES = ("models", "eval", "proxies", "rank")
FIELDS = {"description", "scenarios", "seeds", "training_seed", "timing", "observers",
          "conditions", "selection", "compare", "ksweep_H", "ksweep_k", "boot", "perm",
          "boot_seed", "seed_bootstrap", "seed_bootstrap_rest", "policy_selection"}


@dataclass(frozen=True)
class Generalization:
    """A validated generalization study: the scenarios, and the question asked in each."""

    path: str
    description: str
    scenarios: tuple[str, ...]
    seeds: int
    training_seed: int
    timing: str
    observers: str
    conditions: str
    selection: tuple[str, ...]
    compare: str  # the score the first selection score is compared with (regret)
    ksweep_H: int
    ksweep_k: tuple[str, ...]
    boot: int
    perm: int
    boot_seed: int
    seed_bootstrap: int
    seed_bootstrap_rest: int
    proxies: ProxySpec | None = None  # [proxies]: the leaderboard in every scenario
    # replay vs measured vs policy-coupled rollouts (driven by the scenario's own controller,
    # paper-bc's learned policy included): a rank table of its own, none when empty
    policy_selection: tuple[str, ...] = ()

    def rank_specs(self) -> list[RankSpec]:
        """The rank tables of each scenario: the selection scores, the k sweep and, when
        the study lists them, the policy-coupled comparison."""
        out = [RankSpec("selection", self.selection, compare=self.compare,
                        seed_bootstrap=self.seed_bootstrap),
               RankSpec("ksweep", tuple(f"rollout_pos_H{self.ksweep_H}_k{k}"
                                        for k in self.ksweep_k),
                        seed_bootstrap=self.seed_bootstrap_rest)]
        if self.policy_selection:
            out.append(RankSpec("policy", self.policy_selection,
                                seed_bootstrap=self.seed_bootstrap_rest, claims=False))
        return out


def is_generalization(path: str | Path) -> bool:
    """Whether the study TOML at ``path`` is a generalization study (has [generalization])."""
    return "generalization" in read_toml(path, "study")


def load_generalization(path: str | Path | None = None) -> Generalization:
    """Parse and validate a generalization TOML (default configs/generalization.toml)."""
    from wmbench.scenario import load_scenario

    path = Path(path) if path is not None else CONFIG_DIR / "generalization.toml"
    raw = read_toml(path, "generalization study")
    t = raw.get("generalization")
    if not isinstance(t, dict):
        raise WmbenchError(f"{path}: missing [generalization] table")
    extra = set(t) - FIELDS
    if extra:
        raise WmbenchError(f"{path}: [generalization] has unknown field(s) {sorted(extra)}")
    unknown = sorted(set(raw) - {"schema", "generalization", "proxies"})
    if unknown:
        raise WmbenchError(f"{path}: unknown table(s) {unknown}")
    try:
        g = Generalization(
            path=str(path), description=str(t.get("description", "")),
            scenarios=tuple(str(s) for s in t["scenarios"]), seeds=int(t["seeds"]),
            training_seed=int(t.get("training_seed", 0)), timing=str(t.get("timing", "paper")),
            observers=csv_field(t.get("observers", "core"), "observers"),
            conditions=csv_field(t.get("conditions", "sweep24"), "conditions"),
            selection=tuple(t.get("selection", ["replay_pos", "replay_head",
                                                "rollout_pos_H20_kinf"])),
            compare=str(t.get("compare", "rollout_pos_H20_kinf")),
            ksweep_H=int(t.get("ksweep_H", 20)),
            ksweep_k=tuple(str(k) for k in t.get("ksweep_k", ["1", "2", "5", "10", "20",
                                                               "inf"])),
            boot=int(t.get("boot", 10000)), perm=int(t.get("perm", 10000)),
            boot_seed=int(t.get("boot_seed", 0)),
            seed_bootstrap=int(t.get("seed_bootstrap", 1000)),
            seed_bootstrap_rest=int(t.get("seed_bootstrap_rest", 200)),
            policy_selection=tuple(str(m) for m in t.get("policy_selection", [])))
    except KeyError as e:
        raise WmbenchError(f"{path}: [generalization] lacks {e}") from None
    except (TypeError, ValueError) as e:
        raise WmbenchError(f"{path}: bad [generalization] value ({e})") from None
    if len(g.scenarios) < 1 or len(set(g.scenarios)) != len(g.scenarios):
        raise WmbenchError(f"{path}: scenarios must be a non-empty list of distinct names")
    if not 2 <= g.seeds <= 100_000:
        raise WmbenchError(f"{path}: seeds must be in 2..100000")
    if g.compare not in g.selection:
        raise WmbenchError(f"{path}: compare ({g.compare}) must be one of the selection scores")
    px = raw.get("proxies")
    if px is not None:  # in every scenario: [proxies] takes no `designs`
        if isinstance(px, dict) and "designs" in px:
            raise WmbenchError(f"{path}: [proxies] of a generalization study runs in every "
                               "scenario; it has no `designs` field")
        px = {**px, "designs": list(g.scenarios)} if isinstance(px, dict) else px
        g = replace(g, proxies=parse_proxies(px, dict.fromkeys(g.scenarios), path))
    for s in g.scenarios:  # unknown names or bad files fail here, before anything runs
        load_scenario(s)
    return g


@dataclass
class ScenarioContext:
    """One scenario of a generalization study: names, conditions, episodes."""

    g: Generalization
    name: str
    store: Store | None = None  # where a learned controller's weights are read from
    lenient: bool = False  # a dry run: a learned controller not trained yet stays unbound

    def __post_init__(self) -> None:
        from wmbench.scenario import load_scenario

        self.scenario = load_scenario(self.name)

    @property
    def seed_set(self) -> Seeds:
        from wmbench.runs.base import seed_range

        return seed_range(self.g.seeds)

    def ep(self) -> Episode:
        """The scenario's episode; a learned controller (paper-bc's ``bc``) with its
        weights bound from the store (one error naming `wmbench train --policy` when it is
        not trained there: the study's models step trains it)."""
        from wmbench.runs.base import Episode

        ep = Episode(timing=self.g.timing, scenario=self.scenario)
        if ep.builtin_controller or self.store is None:
            return ep
        from wmbench.runs.kinds.policy import bind_controller

        try:
            return bind_controller(self.store, ep)
        except WmbenchError:
            if self.lenient:  # planned before its models step trained it: keys unknown yet
                return ep
            raise

    def policy_units(self) -> list:
        """The scenario's learned controller, a unit of its models step (none for a
        built-in or plug-in controller)."""
        from wmbench.runs.base import Episode
        from wmbench.runs.kinds.policy import PolicyUnit

        ep = Episode(timing=self.g.timing, scenario=self.scenario)
        spec = ep.controller
        return [] if isinstance(spec, str) or spec is None or spec.policy is None \
            else [PolicyUnit(spec.policy)]

    def specs(self, spec: str | None = None) -> list[ObserverSpec]:
        """The observers of the study (or ``spec``) at its training seed, in this scenario."""
        from wmbench.observers import registry

        specs = registry.resolve(spec or self.g.observers, self.scenario)
        return registry.resolve(with_training_seed(specs, self.g.training_seed),
                                self.scenario)

    def conds(self) -> list[Condition]:
        from wmbench.config import load_conditions

        # the scenario's plant reads its own conditions file (the unicycle's: conditions.toml)
        return load_conditions(axes=self.scenario.axes).resolve(self.g.conditions)

    def units(self, stage: str) -> list:
        """The target units of one stage (models, eval, proxies) in this scenario."""
        from wmbench.runs import requests
        from wmbench.runs.base import dedupe
        from wmbench.runs.kinds.learned import CheckpointUnit

        if stage == "models":
            return dedupe([*self.policy_units(), *(CheckpointUnit(s.model) for s in self.specs()
                                                   if s.model is not None)])
        specs, cs, S, ep = self.specs(), self.conds(), self.seed_set, self.ep()
        if stage == "proxies":
            from wmbench.runs.kinds import metric_needs

            if self.g.proxies is None:
                return []
            return dedupe(n.unit for m in self.g.proxies.metrics()
                          for n in metric_needs(m, specs, cs, S, ep))
        if stage != "eval":
            raise WmbenchError(f"unknown generalization stage {stage!r}; known: models, eval, "
                               "proxies")
        grid = [(self.g.ksweep_H, None if k == "inf" else int(k)) for k in self.g.ksweep_k]
        out = [*requests.replays(specs, cs, S, ep), *requests.closedloops(specs, cs, S, ep),
               *requests.rollouts(specs, cs, S, ep, grid)]
        if self.g.policy_selection:  # its policy-coupled rollouts (and anything else it reads)
            from wmbench.runs.kinds import get_metric, metric_needs

            out += [n.unit for m in self.g.policy_selection
                    for n in metric_needs(get_metric(m), specs, cs, S, ep)]
        return dedupe(out)

    def proxies(self, store: Store) -> ProxyRun:
        """The proxy leaderboard in this scenario (a ProxyRun; statistics only, from the
        stored per-seed rows; MissingInputs when they are not all there)."""
        from wmbench.runs.kinds import get_metric
        from wmbench.runs.scores import ProxyRequest, proxies_from_store
        from wmbench.stats.proxies import ProxyOptions

        px, g = self.g.proxies, self.g
        if px is None:
            raise WmbenchError(f"{g.path}: the study has no [proxies] table")
        req = ProxyRequest(tuple(px.metrics()), get_metric("closedloop_ct"), tuple(self.specs()),
                           tuple(self.conds()), self.seed_set, self.ep(),
                           ProxyOptions(px.seed_bootstrap, px.splits, px.criterion,
                                        px.baseline), g.boot_seed, px.split_seed)
        return proxies_from_store(store, req)

    def rank_unit(self, store: Store, spec: RankSpec) -> RankUnit:
        """One rank table in this scenario, as a unit (learned weights bound)."""
        from wmbench.runs.kinds import get_metric
        from wmbench.runs.scores import rank_unit
        from wmbench.stats.rank import RankOptions

        g = self.g
        opts = RankOptions(compare=spec.compare, boot=g.boot, perm=g.perm,
                           boot_seed=g.boot_seed, seed_bootstrap=spec.seed_bootstrap)
        return rank_unit(store, [get_metric(m) for m in spec.metrics],
                         get_metric("closedloop_ct"), self.specs(), self.conds(),
                         self.seed_set, self.ep(), opts)

    def rank(self, store: Store, spec: RankSpec) -> RankRun:
        """One rank table in this scenario (cached by key; computed from the stored
        observations when new)."""
        from wmbench.runs.scores import rank_tables

        (run,) = rank_tables(store, [self.rank_unit(store, spec)])
        return run


def run_generalization(store: Store, g: Generalization, stages: list[str],
                       executor: Executor | None = None, rep: Reporter | None = None,
                       budget: int | None = None, say: Callable[[str], None] = lambda msg: None,
                       runner: Runner | None = None) -> dict[str, float]:
    """Train (models), evaluate (eval: the protocols; proxies: the leaderboard's inputs)
    and rank (rank) every scenario; returns wall seconds per step. Models of every scenario
    train in one plan, as do evaluations."""
    from wmbench.progress import SILENT
    from wmbench.runs.base import dedupe

    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise WmbenchError(f"unknown stage(s) {unknown}; known: {', '.join(STAGES)}")
    runner = runner or Runner(store, executor, rep or SILENT, budget, say)
    ctxs = [ScenarioContext(g, s, store, lenient=runner.dry_run) for s in g.scenarios]
    name = "generalization"
    if "models" in stages:
        models = [u for c in ctxs for u in c.units("models")]
        # a learned controller's training trajectories are made in this step too
        kinds = (*kinds_in("models"), "trajectories") if any(
            u.kind == "policy" for u in models) else kinds_in("models")
        runner.step(name, "models", lambda: runner.compute(models, kinds), key="models")
    evals = [s for s in ("eval", "proxies") if s in stages]
    if evals:  # one plan: the leaderboard's inputs mostly are the protocols' units
        units = dedupe(u for c in ctxs for s in evals for u in c.units(s))
        runner.step(name, "evaluation", lambda: runner.compute(units, kinds_in("evaluation", scores_only=True)),
                    key="evaluation")
    if "rank" in stages:
        units = [c.rank_unit(store, spec) for c in ctxs for spec in g.rank_specs()]
        runner.step(name, "ranks", lambda: runner.ranks(units), key="ranks")
    return runner.times
