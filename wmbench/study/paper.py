"""The paper study (configs/paper.toml): what `make paper` runs and the report reads.

A study names its experiments (observers, conditions, rollout grids, ranks) once, and
its *designs*: how many evaluation seeds and which training seeds each claim is tested
with (the paper's design: one training seed, 10 evaluation seeds; a robust design: five
training seeds, 100 evaluation seeds). A design's tables and figures read its first
training seed; the claims read every one, and a further training seed computes only what
they read (``claim_units``). ``stage_units`` turns a study, a design and a
stage into the typed units the planner computes (``wmbench study run``), and the report
reads exactly those units.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmbench.config import CONFIG_DIR, read_toml
from wmbench.errors import WmbenchError
from wmbench.runs.kinds import kinds_in
from wmbench.study.runner import Runner
from wmbench.study.spec import ProxySpec, RankSpec, csv_field, parse_proxies, with_training_seed

if TYPE_CHECKING:
    from wmbench.config import Condition
    from wmbench.observers.registry import ObserverSpec
    from wmbench.progress import Reporter
    from wmbench.runs.base import Episode
    from wmbench.runs.kinds.rank import RankUnit
    from wmbench.runs.scores import RankRun
    from wmbench.stats.rank import RankOptions
    from wmbench.store import Store
    from wmbench.study.runner import Executor


@dataclass(frozen=True)
class Design:
    """How a claim is tested: evaluation seeds 0..seeds-1, and the training seeds."""

    name: str
    seeds: int
    training_seeds: tuple[int, ...]
    zoo: str | None = None  # models this design needs beyond the study's zoo
    description: str = ""
    # study fields this design replaces (rollout grids, bootstrap sizes): a design may
    # test the claims on fewer rollout cells than the paper's tables show
    overrides: tuple[tuple[str, Any], ...] = ()


DESIGN_OVERRIDES = {"grid_H": int, "grid_k": str, "ksweep_k": str, "seed_bootstrap": int,
                    "seed_bootstrap_rest": int}


STAGES = ("models", "sim", "main", "rollout", "modes", "extra", "proxies")


@dataclass(frozen=True)
class Study:
    """A validated study. Observer/condition fields are comma-separated CLI specs."""

    path: str
    seeds: int
    scenario: str
    zoo: str
    timing: str
    steps: int
    obs_primary: str
    obs_lb: str
    lb_pairs: list[tuple[str, str]]
    obs_compound: str
    seed_models: list[str]
    training_seeds: list[int]
    matched_arch: list[str]
    matched_curricula: list[str]
    obs_ablations: str
    obs_example: str
    c_sweep: str
    c_main: str
    c_seedcheck: str
    c_matched: str
    c_ablations: str
    c_example: str
    grid_H: list[int]
    grid_k: list[str]
    ksweep_H: int
    ksweep_k: list[str]
    growth_H: int
    rank_selection: list[str]
    rank_compare: list[tuple[str, str]]
    boot: int
    perm: int
    boot_seed: int
    seed_bootstrap: int
    seed_bootstrap_rest: int
    modes_controller: str
    modes_metrics: list[str]
    modes_labels: list[str]
    designs: dict[str, Design] = field(default_factory=dict)
    proxies: ProxySpec | None = None

    def design(self, name: str | None = None) -> Design:
        """A design by name (default: the paper's, ``paper``)."""
        name = name or "paper"
        if name not in self.designs:
            raise WmbenchError(f"study {self.path}: unknown design {name!r}; known: "
                               f"{', '.join(self.designs)}")
        return self.designs[name]

    # -- derived observer lists ----------------------------------------------------
    def seed_observers(self) -> list[str]:
        """Each seed model at each training seed (seed 0 is the unsuffixed name)."""
        return [m if s == 0 else f"{m}@{s}" for m in self.seed_models for s in self.training_seeds]

    def matched_observers(self) -> list[str]:
        return [f"{a}+{c}" for a in self.matched_arch for c in self.matched_curricula]

    def growth_observers(self) -> str:
        lb_ekf = [b for _, b in self.lb_pairs if "ekf" in b]
        return ",".join([self.obs_primary, *lb_ekf])


def load_study(path: str | Path | None = None) -> Study:
    """Parse and validate a study TOML (default configs/paper.toml)."""
    path = Path(path) if path is not None else CONFIG_DIR / "paper.toml"
    raw = read_toml(path, "study")
    try:
        st, ob, co = raw["study"], raw["observers"], raw["conditions"]
        ro, rk, mo = raw["rollout"], raw["rank"], raw["modes"]
        pairs = [tuple(p.split(":")) for p in ob["lb_pairs"]]
        if any(len(p) != 2 for p in pairs):
            raise WmbenchError(f"{path}: observers.lb_pairs entries are 'standard:variant'")
        study = Study(
            path=str(path), seeds=int(st["seeds"]), scenario=str(st.get("scenario", "paper")),
            zoo=str(st["zoo"]),
            timing=str(st["timing"]), steps=int(st["steps"]),
            obs_primary=csv_field(ob["primary"], "observers.primary"),
            obs_lb=csv_field(ob["lb"], "observers.lb"), lb_pairs=pairs,
            obs_compound=csv_field(ob["compound"], "observers.compound"),
            seed_models=list(ob["seed_models"]),
            training_seeds=[int(s) for s in ob["training_seeds"]],
            matched_arch=list(ob["matched_arch"]),
            matched_curricula=list(ob["matched_curricula"]),
            obs_ablations=csv_field(ob["ablations"], "observers.ablations"),
            obs_example=csv_field(ob["example"], "observers.example"),
            c_sweep=csv_field(co["sweep"], "conditions.sweep"),
            c_main=csv_field(co["main"], "main"),
            c_seedcheck=csv_field(co["seedcheck"], "seedcheck"),
            c_matched=csv_field(co["matched"], "matched"),
            c_ablations=csv_field(co["ablations"], "abl"),
            c_example=csv_field(co["example"], "example"),
            grid_H=[int(h) for h in ro["grid_H"]], grid_k=[str(k) for k in ro["grid_k"]],
            ksweep_H=int(ro["ksweep_H"]), ksweep_k=[str(k) for k in ro["ksweep_k"]],
            growth_H=int(ro["growth_H"]),
            rank_selection=list(rk["selection"]),
            rank_compare=[tuple(c) for c in rk.get("compare", [])],
            boot=int(rk["boot"]), perm=int(rk["perm"]), boot_seed=int(rk["boot_seed"]),
            seed_bootstrap=int(rk.get("seed_bootstrap", 0)),
            seed_bootstrap_rest=int(rk.get("seed_bootstrap_rest", 0)),
            modes_controller=str(mo["controller"]), modes_metrics=list(mo["metrics"]),
            modes_labels=list(mo["labels"]),
        )
        designs = _designs(raw.get("designs"), int(st["seeds"]), path)
        object.__setattr__(study, "designs", designs)
        object.__setattr__(study, "proxies", parse_proxies(raw.get("proxies"), designs, path))
    except KeyError as e:
        raise WmbenchError(f"{path}: missing study field {e}") from None
    except (TypeError, ValueError) as e:
        raise WmbenchError(f"{path}: bad study value ({e})") from None
    if study.seeds < 1:
        raise WmbenchError(f"{path}: study.seeds must be >= 1")
    if len(study.modes_labels) != len(study.modes_metrics):
        raise WmbenchError(f"{path}: modes.labels and modes.metrics differ in length")
    return study


def _designs(raw: Any, seeds: int, path: Path) -> dict[str, Design]:
    """[designs.NAME] tables; without any, the paper's design (the study's seeds, seed 0)."""
    if raw is None:
        return {"paper": Design("paper", seeds, (0,), None, "one training seed")}
    if not isinstance(raw, dict) or "paper" not in raw:
        raise WmbenchError(f"{path}: [designs] must define at least designs.paper")
    out = {}
    for name, t in raw.items():
        if not isinstance(t, dict) or not re.fullmatch(r"[a-z][a-z0-9_-]*", name):
            raise WmbenchError(f"{path}: [designs.{name}] must be a table with a simple name")
        extra = set(t) - {"seeds", "training_seeds", "zoo", "description", *DESIGN_OVERRIDES}
        if extra:
            raise WmbenchError(f"{path}: [designs.{name}] has unknown field(s) {sorted(extra)}")
        n = t.get("seeds", seeds)
        ts = tuple(int(x) for x in t.get("training_seeds", [0]))
        if not isinstance(n, int) or n < 2:
            raise WmbenchError(f"{path}: designs.{name}.seeds must be an integer >= 2")
        if not ts or len(set(ts)) != len(ts) or any(x < 0 for x in ts):
            raise WmbenchError(f"{path}: designs.{name}.training_seeds must be distinct "
                               "seeds >= 0")
        over: list[tuple[str, Any]] = []
        for k, typ in DESIGN_OVERRIDES.items():
            if k not in t:
                continue
            v = t[k]
            if typ is int and k.startswith("seed_"):
                if not isinstance(v, int) or not 0 <= v <= 100_000:
                    raise WmbenchError(f"{path}: designs.{name}.{k} must be in 0..100000")
                over.append((k, v))
            else:
                if not isinstance(v, list) or not v:
                    raise WmbenchError(f"{path}: designs.{name}.{k} must be a non-empty list")
                over.append((k, [typ(x) for x in v]))
        out[name] = Design(name, n, ts, t.get("zoo"), str(t.get("description", "")),
                           tuple(over))
    return out


# ---------------------------------------------------------------------------- units
@dataclass
class StudyContext:
    """A study at one design: the scenario, episode settings and name expansion."""

    study: Study  # with the design's overrides applied
    design: Design
    seeds_override: int | None = None

    def __post_init__(self) -> None:
        import dataclasses

        from wmbench.scenario import load_scenario

        if self.design.overrides:
            self.study = dataclasses.replace(self.study, **dict(self.design.overrides))
        self.scenario = load_scenario(self.study.scenario)

    @property
    def n_seeds(self) -> int:
        return self.seeds_override or self.design.seeds

    @property
    def seed_set(self) -> tuple[int, ...]:
        from wmbench.runs.base import seed_range

        return seed_range(self.n_seeds)

    def ep(self, controller: str | None = None) -> Episode:
        from wmbench.runs.base import Episode

        return Episode(n_steps=self.study.steps, timing=self.study.timing,
                       controller=controller, scenario=self.scenario)

    def names(self, spec: str | list[str], tseed: int = 0) -> list[str]:
        """Observer names of a spec (groups expanded) at a training seed."""
        from wmbench.observers import registry

        return with_training_seed(registry.resolve(spec, self.scenario), tseed)

    def specs(self, spec: str | list[str], tseed: int = 0) -> list[ObserverSpec]:
        from wmbench.observers import registry

        return registry.resolve(self.names(spec, tseed), self.scenario)

    def conds(self, spec: str) -> list[Condition]:
        from wmbench.config import load_conditions

        return load_conditions(axes=self.scenario.axes).resolve(spec)


def stage_units(ctx: StudyContext, stage: str) -> list:
    """The target units of one stage of a study at a design (see STAGES)."""
    from wmbench.learned.zoo import load_zoo
    from wmbench.runs import requests
    from wmbench.runs.base import dedupe, seed_range
    from wmbench.runs.kinds.errorshape import ErrorShapeSettings, ErrorShapeUnit
    from wmbench.runs.kinds.learned import CheckpointUnit

    st, d = ctx.study, ctx.design
    S = ctx.seed_set
    ep, ti = ctx.ep(), ctx.ep(st.modes_controller)
    out: list = []
    if stage == "models":
        zoo = load_zoo()
        entries = zoo.resolve(st.zoo, ctx.scenario)
        if d.zoo:
            entries += zoo.resolve(d.zoo, ctx.scenario)
        return dedupe(CheckpointUnit(e) for e in entries)
    if stage == "sim":
        out += requests.trajectories(ctx.conds(st.c_main), S, ep)
        out += requests.trajectories(ctx.conds(st.c_sweep), S, ti)
        return dedupe(out)
    grid = [(int(H), None if k == "inf" else int(k)) for H in st.grid_H for k in st.grid_k]
    ksweep = [(st.ksweep_H, None if k == "inf" else int(k)) for k in st.ksweep_k]
    for ts in d.training_seeds:
        primary = ctx.specs(st.obs_primary, ts)
        if ts != d.training_seeds[0] and stage in EVAL_STAGES:
            out += claim_units(ctx, ts, stage)
        elif stage == "main":
            main = ctx.specs(f"{st.obs_primary},{st.obs_lb}", ts)
            out += requests.replays(main, ctx.conds(st.c_main), S, ep)
            out += requests.closedloops(main, ctx.conds(st.c_main), S, ep)
        elif stage == "rollout":
            sweep = ctx.conds(st.c_sweep)
            out += requests.rollouts(primary, sweep, S, ep, grid + ksweep)
            out += requests.rollouts(ctx.specs(st.growth_observers(), ts), ctx.conds("nominal"),
                                     S, ep, [(st.growth_H, None)])
        elif stage == "modes":
            sweep = ctx.conds(st.c_sweep)
            out += requests.replays(primary, sweep, S, ti)
            out += requests.rollouts(primary, sweep, S, ti, [(20, 5), (20, None)])
            out += requests.rollouts(primary, sweep, S, ti, [(20, None)], "policy")
            out += requests.closedloops(primary, sweep, S, ti)
        elif stage == "extra":
            out += requests.closedloops(ctx.specs(st.matched_observers(), ts),
                                        ctx.conds(st.c_matched), S, ep)
            if ts == d.training_seeds[0]:
                out += requests.closedloops(ctx.specs(st.seed_observers()),
                                            ctx.conds(st.c_seedcheck), S, ep)
                out += requests.closedloops(ctx.specs(st.obs_ablations),
                                            ctx.conds(st.c_ablations), S, ep)
                out += requests.closedloops(ctx.specs(st.obs_example), ctx.conds(st.c_example),
                                            seed_range(1), ep, traces=True)
                out.append(ErrorShapeUnit(ErrorShapeSettings(n_steps=st.steps), ctx.scenario))
        elif stage == "proxies":
            px = st.proxies
            if px is not None and d.name in px.designs and ts == d.training_seeds[0]:
                from wmbench.runs.kinds import metric_needs

                sweep = ctx.conds(st.c_sweep)
                for m in px.metrics():
                    out += [n.unit for n in metric_needs(m, primary, sweep, S, ep)]
        elif stage not in STAGES:
            raise WmbenchError(f"unknown study stage {stage!r}; known: {', '.join(STAGES)}")
    return dedupe(out)


def claim_units(ctx: StudyContext, ts: int, stage: str) -> list:
    """The units of ``stage`` that the claims read at training seed ``ts``
    (wmbench.report.claims): a design's tables and figures read its first training seed
    only, so a further one computes just these. The claims' rank tables (``rank_specs``
    with ``claims``: their scores and the closed-loop target over the primary observers
    and the sweep), closed loop of the primary observers at nominal and of both sides of
    every long-blackout pair at compound, and the matched-data controls."""
    from wmbench.runs import requests
    from wmbench.runs.kinds import get_metric, metric_needs

    st, S, ep = ctx.study, ctx.seed_set, ctx.ep()
    primary = ctx.specs(st.obs_primary, ts)
    out: list = []
    if stage == "main":
        out += requests.closedloops(primary, ctx.conds("nominal"), S, ep)
        out += requests.closedloops(ctx.specs([o for p in st.lb_pairs for o in p], ts),
                                    ctx.conds("compound"), S, ep)
    elif stage == "extra":
        out += requests.closedloops(ctx.specs(st.matched_observers(), ts),
                                    ctx.conds(st.c_matched), S, ep)
    for spec in rank_specs(st):
        if not spec.claims:
            continue
        for name in dict.fromkeys([*spec.metrics, "closedloop_ct",
                                   *([spec.compare] if spec.compare else [])]):
            m = get_metric(name)
            where = ("modes" if spec.controller is not None
                     else "rollout" if m.source == "rollout" else "main")
            if where == stage:
                out += [n.unit for n in metric_needs(m, primary, ctx.conds(st.c_sweep), S,
                                                     ctx.ep(spec.controller))]
    return out


# ---------------------------------------------------------------------------- ranks
def rank_specs(study: Study) -> list[RankSpec]:
    """The rank tables the report reads (and ``study run --stage rank`` makes)."""
    st = study
    out = [RankSpec("selection", tuple(st.rank_selection),
                    compare=st.rank_compare[0][1] if st.rank_compare else None,
                    seed_bootstrap=st.seed_bootstrap)]
    for a, b in st.rank_compare[1:2]:  # the significance table only (first training seed)
        out.append(RankSpec("compare2", (a,), compare=b, claims=False))
    out.append(RankSpec("ksweep", tuple(f"rollout_pos_H{st.ksweep_H}_k{k}" for k in st.ksweep_k),
                        seed_bootstrap=st.seed_bootstrap_rest))
    out.append(RankSpec("grid", tuple(f"rollout_pos_H{h}_k{k}" for h in st.grid_H
                                      for k in st.grid_k), seed_bootstrap=st.seed_bootstrap_rest))
    out.append(RankSpec("modes", tuple(st.modes_metrics), controller=st.modes_controller,
                        seed_bootstrap=st.seed_bootstrap_rest))
    return out


def rank_options(study: Study, spec: RankSpec) -> RankOptions:
    from wmbench.stats.rank import RankOptions

    return RankOptions(compare=spec.compare, boot=study.boot, perm=study.perm,
                       boot_seed=study.boot_seed, seed_bootstrap=spec.seed_bootstrap)


def rank_unit_of(store: Store, ctx: StudyContext, spec: RankSpec, tseed: int) -> RankUnit:
    """The rank table ``spec`` at one training seed, as a unit (learned weights bound)."""
    from wmbench.runs.kinds import get_metric
    from wmbench.runs.scores import rank_unit

    st = ctx.study
    return rank_unit(store, [get_metric(m) for m in spec.metrics], get_metric("closedloop_ct"),
                     ctx.specs(st.obs_primary, tseed), ctx.conds(st.c_sweep), ctx.seed_set,
                     ctx.ep(spec.controller), rank_options(st, spec))


def run_rank(store: Store, ctx: StudyContext, spec: RankSpec, tseed: int) -> RankRun:
    """One rank table at one training seed (cached by key; computed from the stored
    observations when new)."""
    from wmbench.runs.scores import rank_tables

    (run,) = rank_tables(store, [rank_unit_of(store, ctx, spec, tseed)])
    return run


# ---------------------------------------------------------------------------- running
EVAL_STAGES = ("sim", "main", "rollout", "modes", "extra", "proxies")


def rank_units(store: Store, ctx: StudyContext) -> list[RankUnit]:
    """The rank tables of a study at one design: each of ``rank_specs`` at its first
    training seed, those the claims read (``RankSpec.claims``) at every further one."""
    first = ctx.design.training_seeds[0]
    return [rank_unit_of(store, ctx, spec, ts)
            for ts in ctx.design.training_seeds for spec in rank_specs(ctx.study)
            if spec.claims or ts == first]


def check_observers(ctx: StudyContext, stages: list[str]) -> None:
    """Resolve the observer lists the requested stages name (see stage_units) before
    anything runs: a name that is no observer (``module:callable`` naming something
    without init/step) fails here, with nothing trained or computed, nothing of it called."""
    st = ctx.study
    lists = []
    if set(stages) & {"main", "rollout", "modes", "proxies"}:
        lists.append(st.obs_primary)
    if "main" in stages:
        lists.append(st.obs_lb)
    if "rollout" in stages:
        lists.append(st.growth_observers())
    if "extra" in stages:
        lists += [",".join(st.matched_observers()), ",".join(st.seed_observers()),
                  st.obs_ablations, st.obs_example]
    for spec in lists:
        ctx.specs(spec)


def run_study(store: Store, study: Study, designs: list[str], stages: list[str],
              executor: Executor | None = None, rep: Reporter | None = None,
              seeds: int | None = None, budget: int | None = None,
              say: Callable[[str], None] = lambda msg: None,
              runner: Runner | None = None) -> dict[str, float]:
    """Compute the units of ``stages`` for each design (models first, those of every design
    in one plan; then per design every evaluation stage in one plan, then the rank
    tables); ``say`` gets one line per step. Returns the wall seconds per step
    (``design:step``; ``paper,robust:models`` for the shared training). ``seeds``
    overrides the paper design's; ``runner``: one of the caller's (a dry runner plans the
    steps instead)."""
    from wmbench.progress import SILENT
    from wmbench.runs.base import dedupe

    unknown = [s for s in stages if s not in (*STAGES, "rank")]
    if unknown:
        raise WmbenchError(f"unknown study stage(s) {unknown}; known: "
                           f"{', '.join((*STAGES, 'rank'))}")
    ctxs = [StudyContext(study, study.design(d), seeds if d == "paper" else None)
            for d in designs]
    if ctxs:
        check_observers(ctxs[0], stages)
    runner = runner or Runner(store, executor, rep or SILENT, budget, say)
    if set(stages) & {"models", *EVAL_STAGES}:  # the workers import while we plan
        runner.start_workers()
    if "models" in stages and len(ctxs) > 1:  # one plan: the workers share the queue
        units = dedupe(u for c in ctxs for u in stage_units(c, "models"))
        runner.step(",".join(designs), "models", lambda: runner.compute(units, kinds_in("models")))
        stages = [s for s in stages if s != "models"]
    for ctx in ctxs:
        _run_design(runner, ctx, stages)
    return runner.times


def _run_design(runner: Runner, ctx: StudyContext, stages: list[str]) -> None:
    """The steps of one design: its models, its evaluation stages (one plan), its ranks."""
    from wmbench.runs.base import dedupe

    name = ctx.design.name
    if "models" in stages:
        models = stage_units(ctx, "models")
        runner.step(name, "models", lambda: runner.compute(models, kinds_in("models")))
    ev = [s for s in EVAL_STAGES if s in stages]
    if ev:
        units = dedupe(u for s in ev for u in stage_units(ctx, s))
        runner.step(name, "evaluation (" + ", ".join(ev) + ")",
                    lambda: runner.compute(units, kinds_in("evaluation")))
    if "rank" in stages:
        runner.step(name, "ranks", lambda: runner.ranks(rank_units(runner.store, ctx)))


def referenced_keys(store: Store, studies: Sequence[str | Path], seeds: int | None = None
                    ) -> set[str]:
    """Keys of every unit the studies name (every design, every stage) and of all their
    upstream units, learned weights bound from the store (``artifacts gc --unreferenced``
    keeps these)."""
    from wmbench.runs.plan import bind_all

    keys: set[str] = set()

    def collect(u) -> None:
        if u.key in keys:
            return
        keys.add(u.key)
        for up in u.needs():
            collect(up)

    for path in studies:
        st = load_study(path)
        for dname in st.designs:
            ctx = StudyContext(st, st.design(dname), seeds if dname == "paper" else None)
            for stage in STAGES:
                for u in bind_all(store, stage_units(ctx, stage)):
                    collect(u)
    return keys
