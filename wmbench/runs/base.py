"""What every artifact kind shares: episode settings, seed sets, the unit base, parts and
chunks of seed ranges, task outputs and how they are assembled and encoded.

A *unit* (one module per kind in ``wmbench.runs.kinds``) is a frozen dataclass holding the
real objects that define it (observer spec, condition, episode settings, seeds, upstream
units) and derives everything else from them:

* ``config``: the canonical JSON-able description that, with ``inputs`` (the
  keys of the upstream units) and the store's schema version, the ``key`` hashes;
* ``cell_key``: the same without the seed set (two units that differ only in
  their seeds give identical rows for the seeds they share); every per-run row
  carries it as ``config_key``, so views can deduplicate;
* ``slot``: what the user would call "the same unit" (kind, names, settings,
  not codes or parameters); a cached artifact in the same slot but with another
  key is how the planner says *stale, and why*;
* ``needs()``: the upstream units, ``companions``: extra kinds written under the
  same key (``replay_steps``), ``label`` for humans and ``command()``, the CLI
  command that makes it.

A *task* (also in the kind's module) is a frozen, picklable object whose ``run(tick)``
does no I/O: everything it needs from the store (trajectory logs, a model's tensors,
training sets) was loaded into it when it was built, on the client. Its outputs are
Arrow tables per (unit, seed chunk); the client assembles the chunks of a unit in seed
order (``combine``) and writes one artifact per unit. So a task can run in this
process, in a worker process (``--jobs``) or on a Dask worker that has no access to the
store, and a unit computed in chunks is byte-identical to one computed whole (every
computation is batch-invariant: a run's numbers never depend on the other runs in its
batch). Chunks keep memory bounded: a task holds at most the runs its kind's working set
lets the memory budget hold (``runs_for_budget``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.errors import WmbenchError
from wmbench.store.store import artifact_key
from wmbench.vocabulary import CONTROLLERS, TIMINGS

if TYPE_CHECKING:
    from wmbench.controllers.registry import ControllerSpec
    from wmbench.observers.protocol import Observer
    from wmbench.observers.registry import ObserverSpec
    from wmbench.scenario import Scenario

MAX_SEEDS = 100_000


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Episode:
    """How an episode runs: the scenario (world and task), its length, the timing
    convention, the controller (default: the scenario's).

    ``controller``: a built-in family (a plain string, in every key as it always was) or
    a plug-in / learned :class:`~wmbench.controllers.registry.ControllerSpec` (a name
    other than a built-in one is resolved to its spec here; a learned policy's weights
    are bound from the store by ``wmbench.runs.kinds.policy.bind_controller``)."""

    n_steps: int | None = None  # None: the scenario's
    timing: str = "paper"
    controller: str | ControllerSpec | None = None  # None: the scenario's default
    scenario: Scenario = None  # type: ignore[assignment]  # None: the default scenario

    def __post_init__(self) -> None:
        if self.scenario is None:
            from wmbench.scenario import load_scenario

            object.__setattr__(self, "scenario", load_scenario())
        if self.n_steps is None:
            object.__setattr__(self, "n_steps", self.scenario.steps)
        if self.controller is None:
            object.__setattr__(self, "controller", self.scenario.controller)
        if not 20 <= self.n_steps <= 100_000:
            raise WmbenchError(f"episode length must be in 20..100000 steps, got {self.n_steps}")
        if self.timing not in TIMINGS:
            raise WmbenchError(f"unknown timing {self.timing!r}; known: {', '.join(TIMINGS)}")
        plant = self.scenario.plant
        if isinstance(self.controller, str) and self.controller not in CONTROLLERS:
            from wmbench.controllers.registry import resolve

            object.__setattr__(self, "controller", resolve(self.controller, self.scenario))
        if not isinstance(self.controller, str):
            from wmbench.controllers.registry import check_supports

            check_supports(self.controller, self.scenario)
        elif self.controller not in plant.controllers:
            raise WmbenchError(f"controller {self.controller!r} does not drive the "
                               f"{plant.kind} plant of scenario {self.scenario.name!r}; its "
                               f"controllers: {', '.join(plant.controllers)}")

    @property
    def controller_name(self) -> str:
        """The controller's name (a built-in family, a plug-in's or a policy's name)."""
        from wmbench.controllers.registry import controller_name

        return controller_name(self.controller)  # type: ignore[arg-type]

    @property
    def builtin_controller(self) -> bool:
        return isinstance(self.controller, str)

    def to_json(self) -> dict[str, Any]:
        from wmbench.controllers.registry import controller_json

        return {"n_steps": self.n_steps, "timing": self.timing,
                "controller": controller_json(self.controller),  # type: ignore[arg-type]
                "scenario": self.scenario.to_json()}

    def label(self) -> str:
        """Short settings label (slots, messages)."""
        return f"{self.scenario.name}|{self.controller_name}|{self.timing}|{self.n_steps}"

    def columns(self) -> dict[str, Any]:
        """The settings every per-run row carries (view columns); a plant other than the
        unicycle adds ``plant`` (a unicycle's rows are as they always were: the views
        give a table without the column the plant ``unicycle``)."""
        out = {"scenario": self.scenario.name, "controller": self.controller_name,
               "timing": self.timing, "steps": self.n_steps}
        return out | plant_column(self.scenario)

    def options(self) -> list[str]:
        """CLI options that reproduce these settings (defaults left out)."""
        from wmbench.scenario import DEFAULT, is_named

        sc = self.scenario
        out = []
        if sc.name != DEFAULT:
            out += ["--scenario", sc.source if sc.source and not is_named(sc) else sc.name]
        if self.n_steps != sc.steps:
            out += ["--steps", str(self.n_steps)]
        if self.timing != "paper":
            out += ["--timing", self.timing]
        if self.controller_name != sc.controller:
            out += ["--controller", self.controller_name]
        return out


Seeds = tuple[int, ...]


def seed_range(n: int) -> Seeds:
    """Seeds 0..n-1, validated (``n`` may be the text of a count)."""
    try:
        count = int(n)
    except (TypeError, ValueError):
        raise WmbenchError(f"--seeds: expected a count N (seeds 0..N-1), got {n!r}") from None
    if isinstance(n, bool) or not 1 <= count <= MAX_SEEDS:
        raise WmbenchError(f"--seeds must be in 1..{MAX_SEEDS}, got {n}")
    return tuple(range(count))


def parse_seeds(text: str | int) -> Seeds:
    """'10' -> 0..9; '0-9,20' -> 0..9 and 20; '3,1,2' -> 1, 2, 3 (sorted, each once).

    ``N`` and the list ``0-(N-1)`` are the same seed set, and the same artifact keys
    (:func:`seeds_json` stores both as N)."""
    t = str(text).strip()
    if isinstance(text, int) or t.isdigit():
        return seed_range(text if isinstance(text, int) else int(t))
    out: set[int] = set()
    for tok in t.split(","):
        tok = tok.strip()
        lo, dash, hi = tok.partition("-")
        if not (lo.isdigit() and (not dash or hi.isdigit())):
            raise WmbenchError(f"--seeds: expected a count N (seeds 0..N-1) or a list of "
                               f"seeds and ranges such as 0-9,20; got {str(text)!r}")
        a, b = int(lo), int(hi) if dash else int(lo)
        if b < a:
            raise WmbenchError(f"--seeds: range {tok!r} runs backwards")
        if b - a + len(out) >= MAX_SEEDS:
            raise WmbenchError(f"--seeds: at most {MAX_SEEDS} seeds")
        out.update(range(a, b + 1))
    return tuple(sorted(out))


def seeds_json(seeds: Seeds) -> int | list[int]:
    """A seed set as the config stores it: n for 0..n-1, else the sorted list."""
    return len(seeds) if seeds == tuple(range(len(seeds))) else list(seeds)


def seeds_label(seeds: Seeds) -> str:
    """'0-9', '0-9,20': compact ranges."""
    out, i, s = [], 0, list(seeds)
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        out.append(f"{s[i]}-{s[j]}" if j > i else str(s[i]))
        i = j + 1
    return ",".join(out)


def seed_option(seeds: Seeds) -> list[str]:
    return ["--seeds", str(len(seeds)) if seeds == tuple(range(len(seeds)))
            else seeds_label(seeds)]


def q(s: str) -> str:
    """A shell-quoted word of a printed command."""
    import shlex

    return shlex.quote(s)


@dataclass(frozen=True)
class Command:
    """The CLI command that makes a unit, in parts that merge: ``lists`` are options whose
    values are comma lists (``-o``, ``-c``, ``--H``, ``--k``), ``options`` the other words.
    Commands of several units that differ only in their lists merge into one (the union
    of each list, order kept): ``merge_commands``."""

    sub: str
    lists: tuple[tuple[str, tuple[str, ...]], ...] = ()
    options: tuple[str, ...] = ()

    def words(self) -> list[str]:
        out = [self.sub]
        for opt, values in self.lists:
            out += [opt, ",".join(values)]
        return out + list(self.options)

    def text(self, store_hint: str = "") -> str:
        """``wmbench [--store PATH] SUB ...`` (``store_hint``: '--store PATH ' or '')."""
        return "wmbench " + store_hint + " ".join(q(w) for w in self.words())


def merge_commands(commands, store_hint: str = "") -> list[str]:
    """The fewest command lines that make every unit of ``commands`` (Command objects, or
    text for units without a CLI of their own): those equal but for their lists merge."""
    groups: dict[Any, list] = {}
    for c in commands:
        sig = c if isinstance(c, str) else (c.sub, tuple(o for o, _ in c.lists), c.options)
        groups.setdefault(sig, []).append(c)
    out = []
    for sig, cs in groups.items():
        if isinstance(sig, str):
            out.append(sig)
            continue
        lists = tuple((opt, tuple(dict.fromkeys(v for c in cs for v in c.lists[i][1])))
                      for i, (opt, _) in enumerate(cs[0].lists))
        out.append(Command(cs[0].sub, lists, cs[0].options).text(store_hint))
    return out


# ---------------------------------------------------------------------------- base
class UnitBase:
    """Derived identity of a unit (``config``/``inputs`` are defined by each kind)."""

    kind: ClassVar[str]
    companions: ClassVar[tuple[str, ...]] = ()

    @property
    def config(self) -> dict[str, Any]:  # pragma: no cover - every kind overrides
        raise NotImplementedError

    @property
    def inputs(self) -> dict[str, str]:
        return {name: u.key for name, u in self.upstream().items()}

    def upstream(self) -> dict[str, Any]:
        """Named upstream units whose keys this unit's key hashes."""
        return {}

    def needs(self) -> tuple[Any, ...]:
        return tuple(self.upstream().values())

    @functools.cached_property
    def key(self) -> str:
        return artifact_key(self.kind, self.config, self.inputs)

    @functools.cached_property
    def cell_key(self) -> str:
        """The key without the seed set (rows of a seed are the same in every such unit)."""
        cfg = {k: v for k, v in self.config.items() if k != "seeds"}
        ups = {n: u.cell_key for n, u in self.upstream().items()}
        return artifact_key(self.kind, cfg, ups)

    @property
    def kinds(self) -> tuple[str, ...]:
        """Every kind written under this unit's key (companions first, the main kind last)."""
        return (*self.companions, self.kind)

    def cli(self) -> Command | None:
        """The command that makes this unit, in parts (None: a unit made only as another
        command's input, whose ``command()`` says which)."""
        return None

    def command(self) -> str:
        """The CLI command that makes this unit."""
        c = self.cli()
        if c is None:
            raise NotImplementedError(f"{type(self).__name__} names no command")
        return c.text()

    def manifest_extra(self) -> dict[str, Any]:
        return {"label": self.label, "slot": self.slot, "command": self.command()}


def plant_column(scenario) -> dict[str, str]:
    """``{"plant": kind}`` for a scenario whose plant is not the unicycle, else {} (a
    unicycle's tables stay byte for byte as before the plant seam; the store's views
    give a table without the column the plant ``unicycle``)."""
    kind = scenario.plant.kind
    return {} if kind == "unicycle" else {"plant": kind}


def check_condition(cond: Condition, ep: Episode) -> None:
    want = ep.scenario.axes.plant
    if cond.plant != want:
        raise WmbenchError(f"condition {cond.name!r} is a {cond.plant} condition; scenario "
                           f"{ep.scenario.name!r} has the {want} plant (its conditions file: "
                           f"{ep.scenario.axes.conditions_file})")
    cond.check_episode(ep.n_steps)
    if cond.n_landmarks > ep.scenario.K:
        raise WmbenchError(f"condition {cond.name!r}: n_landmarks {cond.n_landmarks} exceeds "
                           f"the {ep.scenario.K} landmarks of scenario {ep.scenario.name!r}")


def older(have: Any, now: int, what: str) -> str | None:
    """'WHAT HAVE (now NOW)' when a stored version is not an integer at least ``now``
    (None: current)."""
    if isinstance(have, int) and not isinstance(have, bool) and have >= now:
        return None
    return f"{what} {have} (now {now})"


@functools.lru_cache(maxsize=4096)
def shared_key(unit) -> str:
    """The key of a unit that many others name as upstream and each build anew (a learned
    observer's checkpoint, the trajectories of a replay or rollout): equal units share one
    computation of it (a study plans thousands of units over a few dozen of these)."""
    return artifact_key(unit.kind, unit.config, unit.inputs)


def dedupe(units) -> list:
    """Units in order, each key once."""
    seen: dict[str, Any] = {}
    for u in units:
        seen.setdefault(u.key, u)
    return list(seen.values())


# ---------------------------------------------------------------------------- tasks
Tick = Callable[[int], None]
_NOTICK: Tick = lambda n=1: None  # noqa: E731

DEFAULT_BYTES_PER_RUN_STEP = 1500  # a kind that declares no working set


def runs_for_budget(bytes_per_run_step: int | None, n_steps: int, budget_bytes: int) -> int:
    """How many runs fit the memory budget (at least 1), at ``bytes_per_run_step`` (a
    kind's ``Kind.bytes_per_run_step``: measured with tracemalloc on the paper's settings,
    rounded up) per run and step."""
    per = bytes_per_run_step or DEFAULT_BYTES_PER_RUN_STEP
    return max(1, int(budget_bytes // (per * max(n_steps, 1))))


@dataclass
class Output:
    """One unit's rows for seeds [lo, hi) of its seed set: a table per kind it writes."""

    unit_key: str
    lo: int
    n: int
    tables: dict[str, pa.Table]  # or, once encoded (a whole unit, on a worker), Encoded
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)  # written into the manifest
    memo: Any = None  # handed back to the command that computed it, never stored


@dataclass(frozen=True)
class Part:
    """Seeds [lo, hi) (positions in ``unit.seeds``) of one unit."""

    unit: Any
    lo: int
    hi: int

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.unit.seeds[self.lo: self.hi]

    @property
    def n(self) -> int:
        return self.hi - self.lo


def settings_columns(unit, n_rows: int, seeds_unit=None) -> dict[str, Any]:
    """The constant setting columns every per-run row carries (see docs/architecture.md)."""
    su = seeds_unit or unit
    ep = su.episode
    cols = {k: [v] * n_rows for k, v in ep.columns().items()}
    cols["n_seeds"] = np.full(n_rows, len(su.seeds), dtype=np.int64)
    cols["config_key"] = [unit.cell_key] * n_rows
    return cols


def chunks(parts: list[Part], max_runs: int, weight: int = 1, n_min: int = 1
            ) -> list[list[Part]]:
    """Split parts (whole units or seed ranges) into lists of at most max_runs x weight runs.

    The lists are as equal as possible (their run counts differ by at most one), and there
    are at least ``n_min`` of them when there are that many runs (``--jobs``/Dask: enough
    tasks to keep every worker busy). Where the splits fall changes no computed byte.
    """
    total = sum(p.n for p in parts)
    if total == 0:
        return []
    cap = max(1, max_runs // max(weight, 1))
    n = min(total, max(-(-total // cap), n_min))
    sizes = [total // n + (1 if i < total % n else 0) for i in range(n)]
    out: list[list[Part]] = [[]]
    room = sizes[0]
    for p in parts:
        lo = p.lo
        while lo < p.hi:
            if room == 0:
                out.append([])
                room = sizes[len(out) - 1]
            take = min(room, p.hi - lo)
            out[-1].append(Part(p.unit, lo, lo + take))
            lo += take
            room -= take
    return [c for c in out if c]


def units_of(parts) -> list:
    return list({p.unit.key: p.unit for p in parts}.values())


def whole(units) -> list[Part]:
    return [Part(u, 0, len(u.seeds)) for u in units]


def world_of(parts: Sequence[Part], protocol: str, randomize_path: bool):
    from wmbench.sim.noise import draw_world

    ep = parts[0].unit.episode
    conds: list[Condition] = []
    seeds: list[int] = []
    for p in parts:
        conds += [p.unit.condition] * p.n
        seeds += list(p.seeds)
    return draw_world(conds, seeds, protocol, ep.n_steps, randomize_path, ep.scenario)




@dataclass
class BuildContext:
    """What a kind's task builder gets besides its units: the store (inputs are loaded on
    the client), the level's shared trajectory tables, the worker count and what other
    kinds' ``absorb`` hooks took out of the level."""

    store: Any
    tables: Any  # wmbench.runs.kinds.trajectories.TrajectoryTables over ``store``
    workers: int = 1
    absorbed: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------- observers
def make_observer(spec: ObserverSpec, params) -> Observer:
    """Build an observer for a task, wrapped in the passive checker."""
    from wmbench.observers.checker import guard

    return guard(spec.make(params), spec.name)


def observer_columns(spec: ObserverSpec, n: int) -> dict[str, Any]:
    return {"observer_id": [spec.id] * n}


def run_columns(observer: str, conds: Sequence[Condition], seeds: np.ndarray) -> dict[str, Any]:
    return {"observer": [observer] * len(seeds), "condition": [c.name for c in conds],
            "seed": np.asarray(seeds, dtype=np.int64)}


LEARNED_STEP_COST = 3  # a learned observer's step, in analytic observer steps (about)


def step_cost(spec: ObserverSpec) -> int:
    """An observer's step in analytic observer steps, for a task's work estimate."""
    return LEARNED_STEP_COST if spec.model is not None else 1





# ---------------------------------------------------------------------------- sizing
# Tasks per worker each kind of a level is split into when there are several workers.
# One: a level holds tasks of several kinds and observers, handed out largest first
# (_work_estimate), which evens out their unequal costs; more tasks would add each task's
# fixed cost (a Python loop over the steps for every observer, pickling) once more. The
# paper's cold evaluation with --jobs 2: 29.4 s with one, 30.2 s with two
# (docs/performance.md, "Executors").
TASKS_PER_WORKER = 1
# A task is not split below this many runs for the workers' sake: below it the per-step
# fixed cost of every observer outweighs its batch (30 runs of the six primary observers
# cost three times their share of a 240-run batch).
MIN_SPLIT_RUNS = 100


@dataclass(frozen=True)
class Sizing:
    """How many runs a task of one kind holds: the memory budget, and the worker count."""

    bytes_per_run_step: int | None
    budget_bytes: int
    max_runs: int | None
    workers: int
    total: int  # runs x observers of this kind in the level

    def chunks(self, parts: list[Part], n_steps: int, weight: int = 1) -> list[list[Part]]:
        cap = self.max_runs or runs_for_budget(self.bytes_per_run_step, n_steps,
                                              self.budget_bytes)
        n_min = 1
        if self.workers > 1:  # this group's share of workers x TASKS_PER_WORKER tasks
            runs = sum(p.n for p in parts)
            n_min = -(-self.workers * TASKS_PER_WORKER * runs * weight // max(self.total, 1))
            n_min = max(1, min(n_min, runs // MIN_SPLIT_RUNS))
        return chunks(parts, cap, weight, n_min)


def unit_size(u) -> int:
    """Seeds of a unit (1 for a unit without seeds: a dataset, a checkpoint, ...)."""
    seeds = getattr(u, "seeds", None)
    return len(seeds) if seeds is not None else 1


def group_by(units, key) -> dict:
    out: dict = {}
    for u in units:
        out.setdefault(repr(key(u)), []).append(u)
    return out


def encode_whole(units, outputs: list[Output]) -> None:
    """Encode, in place, the tables of every output that is a whole unit of ``units`` to
    the Parquet bytes the store writes (``store.encode``), exactly as ``combine`` and
    ``Store.write`` would: a worker then hands the writing process bytes, not tables."""
    from wmbench.store.store import encode

    size = {u.key: unit_size(u) for u in units}
    for o in outputs:
        if isinstance(o, Output) and o.lo == 0 and size.get(o.unit_key) == o.n:
            o.tables = {k: encode(t.combine_chunks(), o.unit_key) for k, t in o.tables.items()}


def combine(unit, outputs: list[Output]) -> tuple[dict[str, Any], float, dict]:
    """One unit's tables from its chunk outputs (seed order), its wall time and extras.
    A whole unit already encoded on a worker (``encode_whole``) passes through."""
    if len(outputs) == 1 and not any(isinstance(t, pa.Table) for t in outputs[0].tables.values()):
        o = outputs[0]
        return dict(o.tables), o.wall_s, dict(o.extra)
    outputs = sorted(outputs, key=lambda o: o.lo)
    kinds = list(outputs[0].tables)
    tables = {k: pa.concat_tables([o.tables[k] for o in outputs]).combine_chunks()
              for k in kinds}
    extra: dict = {}
    for o in outputs:
        extra.update(o.extra)
    return tables, sum(o.wall_s for o in outputs), extra
