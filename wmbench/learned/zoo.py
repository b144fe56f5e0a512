"""The model zoo of ``configs/models.toml``: names, curricula, groups, artifact units.

Light on purpose (tomllib only at import time): the observer registry imports this
module to list and resolve learned names without importing torch. A name is
``BASE[+CURRICULUM][@SEED]`` (see configs/models.toml and docs/learned.md).
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmbench.config import find_config, read_toml
from wmbench.errors import WmbenchError
from wmbench.vocabulary import ANCHORS, ARCHS, TIMINGS

if TYPE_CHECKING:
    from wmbench.observers.registry import ObserverSpec
    from wmbench.scenario import Scenario

LEARNED_SCHEMA = 1  # bump when features, cells or the training loop change meaning
# bump when the online step's arithmetic changes (observer keys only); 3: the readout's
# GEMM padded to whole column tiles, so a run's bits no longer depend on its batch
INFERENCE_VERSION = 3


def default_models_path() -> Path:
    """$WMBENCH_MODELS if set, else models.toml of ./configs or the package's defaults
    (wmbench.config.find_config; read at call time)."""
    return models_config().path


def models_config(path: str | Path | None = None):
    """The models file used (a wmbench.config.ConfigFile: path and where it came from)."""
    return find_config("models.toml", path, "--models-file", env="WMBENCH_MODELS")


# ---------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ArchSpec:
    """The network: recurrent cell, anchor observer, width, ablation flags."""

    arch: str  # gru | ssm
    anchor: str  # dr | ekf
    hidden: int = 32
    selective: bool = True  # ssm only: False = delta, B, C are their biases only
    mask_features: bool = True  # False = drop the per-landmark mask and any-landmark flag
    readout_std: float = 1e-3
    landmarks: int = 8  # K of the map the model was built for (feature width 4 K + 10)
    plant: str = "unicycle"  # the plant layout it reads and estimates (wmbench.sim.plants)

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        if self.plant == "unicycle":  # a unicycle model's JSON (in its keys) as it was
            del out["plant"]
        return out

    def feature_names(self) -> list[str]:
        from wmbench.learned.features import feature_names

        return feature_names(self.anchor, self.mask_features, self.landmarks, self.plant)

    @property
    def n_out(self) -> int:
        """The readout's width: the plant's state components."""
        from wmbench.sim.plants import layout

        return layout(self.plant).n_state


@dataclass(frozen=True)
class TrainSettings:
    """Optimizer and loss (docs/study.md: Observers); identical for every model but the lr."""

    epochs: int = 32
    batch: int = 24
    lr: float = 3e-3
    grad_clip: float = 5.0
    heading_weight: float = 0.5
    optimizer: str = "adam"  # torch.optim.Adam defaults: betas (0.9, 0.999), eps 1e-8
    dtype: str = "float64"  # training and inference arithmetic (the authors': float64)
    init: str = "normal"  # GRU weights: normal N(0, 1/(H+F)) (the authors') | uniform

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Curriculum:
    """A training distribution: trajectory counts and the extra outage carved in."""

    name: str
    suffix: str
    n_train: int
    n_val: int
    extra_fraction: float = 0.0
    extra_len: tuple[int, int] | None = None  # inclusive integer range
    extra_choices: tuple[int, ...] | None = None
    description: str = ""
    draw: str = "shared"  # shared: the standard trajectories 0..n-1 | own: its own stream
    carve: str = "exact"  # exact: round(fraction N) trajectories | bernoulli: each w.p. fraction

    def carving(self) -> dict[str, Any] | None:
        """What the curriculum does to its trajectories (None: nothing)."""
        if self.extra_fraction <= 0:
            return None
        out = {"extra_fraction": self.extra_fraction,
               "extra_len": list(self.extra_len) if self.extra_len else None,
               "extra_choices": list(self.extra_choices) if self.extra_choices else None}
        if self.carve != "exact":
            out["carve"] = self.carve
        return out


@dataclass(frozen=True)
class DataSettings:
    steps: int | None = None  # expert trajectory length (None: the scenario's)
    timing: str = "paper"


@dataclass(frozen=True)
class ModelEntry:
    """One trainable model: canonical name, network, curriculum, seed, optimizer, and the
    scenario it is trained in (its world, expert and training-data distribution)."""

    name: str
    base: str
    arch: ArchSpec
    curriculum: Curriculum
    seed: int
    train: TrainSettings
    data: DataSettings
    description: str = ""
    scenario: Scenario | None = None

    def train_command(self) -> str:
        extra = "" if self.scenario is None or self.scenario.name == "paper" or \
            "~" in self.name else f" --scenario {self.scenario.name}"
        return f"wmbench train --model {self.name}{extra}"


# ---------------------------------------------------------------------------- the zoo
# BASE[+CURRICULUM][@SEED][~SCENARIO]: ~SCENARIO names the scenario it was trained in when
# that is not the one it is evaluated in.
_NAME = re.compile(r"^(?P<base>[A-Za-z0-9_\-]+?)(?:\+(?P<cur>[A-Za-z0-9_\-]+))?"
                   r"(?:@(?P<seed>\d+))?(?:~(?P<scn>[A-Za-z0-9_.\-]+))?$")


@dataclass(frozen=True)
class Zoo:
    bases: dict[str, tuple[ArchSpec, str]]  # name -> (spec, description)
    curricula: dict[str, Curriculum]
    groups: dict[str, list[str]]
    defaults: dict[str, Any]
    source: str

    @property
    def default_curriculum(self) -> Curriculum:
        return self.curricula[self.defaults["curriculum"]]

    def curriculum(self, name: str) -> Curriculum:
        for c in self.curricula.values():
            if name in (c.name, c.suffix) and name:
                return c
        raise WmbenchError(f"unknown curriculum {name!r}; known: "
                           + ", ".join(f"{c.name} (+{c.suffix})" if c.suffix else c.name
                                       for c in self.curricula.values()))

    def parse(self, name: str) -> tuple[str, str | None, int | None, str | None] | None:
        """'gru_ekf+lb@1~racetrack' -> ('gru_ekf', 'lb', 1, 'racetrack'); None if BASE is not
        a model here."""
        m = _NAME.match(name.strip())
        if m is None or m.group("base") not in self.bases:
            return None
        seed = m.group("seed")
        return (m.group("base"), m.group("cur"), None if seed is None else int(seed),
                m.group("scn"))

    def entry(self, name: str, curriculum: str | None = None, seed: int | None = None,
              scenario: Scenario | None = None) -> ModelEntry:
        """Resolve one model name (plus optional overrides) to its entry.

        ``scenario``: the scenario the name is read in (default: the default one); a
        model trained there needs no ~SCENARIO, one trained elsewhere keeps it in its name.
        """
        from wmbench.scenario import load_scenario

        parsed = self.parse(name)
        if parsed is None:
            raise WmbenchError(f"unknown model {name!r}; known: {', '.join(self.bases)} "
                               f"(+curriculum, @seed, ~scenario); groups: "
                               f"{', '.join(self.groups)}")
        base, cur_name, name_seed, scn = parsed
        context = scenario if scenario is not None else load_scenario()
        trained_in = load_scenario(scn) if scn is not None else context
        if trained_in.layout.id != context.layout.id:
            raise WmbenchError(f"model {name!r} was trained in scenario {trained_in.name!r} "
                               f"on the {trained_in.layout.id} plant; scenario "
                               f"{context.name!r} has the {context.layout.id} plant: a "
                               "learned model reads and estimates its plant's layout, so it "
                               "runs only on that plant")
        if trained_in.K != context.K:
            raise WmbenchError(f"model {name!r} was trained in scenario {trained_in.name!r} "
                               f"with {trained_in.K} landmarks; scenario {context.name!r} has "
                               f"{context.K}: a learned model reads one input per landmark, "
                               "so it runs only in worlds with as many")
        if cur_name is not None and curriculum is not None and \
                self.curriculum(cur_name) != self.curriculum(curriculum):
            raise WmbenchError(f"model {name!r} names curriculum {cur_name!r} but "
                               f"--curriculum says {curriculum!r}")
        if name_seed is not None and seed is not None and name_seed != seed:
            raise WmbenchError(f"model {name!r} names seed {name_seed} but --seed says {seed}")
        cur = self.curriculum(cur_name or curriculum) if (cur_name or curriculum) \
            else self.default_curriculum
        s = name_seed if name_seed is not None else (seed if seed is not None else 0)
        if not 0 <= s < 2**31:
            raise WmbenchError(f"seed must be in 0..2^31-1, got {s}")
        arch, desc = self.bases[base]
        arch = dataclasses.replace(arch, landmarks=trained_in.K, plant=trained_in.layout.id)
        canon = base + (f"+{cur.suffix}" if cur.name != self.default_curriculum.name else "") \
            + (f"@{s}" if s else "") \
            + (f"~{trained_in.name}" if trained_in.name != context.name else "")
        d = self.defaults
        train = TrainSettings(epochs=d["epochs"], batch=d["batch"], grad_clip=d["grad_clip"],
                              heading_weight=d["heading_weight"],
                              lr=d["lr_dr"] if arch.anchor == "dr" else d["lr_ekf"],
                              dtype=d["dtype"], init=d["init"])
        return ModelEntry(canon, base, arch, cur, s, train,
                          DataSettings(steps=d["steps"] or trained_in.expert_steps,
                                       timing=d["timing"]), desc, trained_in)

    def resolve(self, spec: str | list[str], scenario: Scenario | None = None
                ) -> list[ModelEntry]:
        """Names and groups, comma-separated -> entries (duplicates dropped, order kept)."""
        items = spec if isinstance(spec, list) else spec.split(",")
        items = [s.strip() for s in items if s.strip()]
        if not items:
            raise WmbenchError("no models given")
        out: dict[str, ModelEntry] = {}
        for item in items:
            for n in self.expand(item):
                e = self.entry(n, scenario=scenario)
                out.setdefault(e.name, e)
        return list(out.values())

    def expand_names(self, group: str) -> list[str]:
        """The canonical names a group lists (no scenario needed)."""
        out = []
        for n in self.expand(group):
            base, cur, seed, scn = self.parse(n) or (n, None, None, None)
            c = self.curriculum(cur) if cur else self.default_curriculum
            name = base + (f"+{c.suffix}" if c.name != self.default_curriculum.name else "") \
                + (f"@{seed}" if seed else "") + (f"~{scn}" if scn else "")
            if name not in out:
                out.append(name)
        return out

    def expand(self, item: str, depth: int = 0) -> list[str]:
        if depth > 8:
            raise WmbenchError(f"model group {item!r} nests too deeply (cycle?)")
        if item in self.groups:
            return [n for sub in self.groups[item] for n in self.expand(sub, depth + 1)]
        return [item]

    def names(self) -> list[str]:
        """Base names plus every name some group lists (canonical), in file order."""
        out = list(self.bases)
        for g in self.groups:
            out += [n for n in self.expand_names(g) if n not in out]
        return out


def _arch(name: str, raw: dict[str, Any], defaults: dict[str, Any], source: str) -> ArchSpec:
    known = {"arch", "anchor", "selective", "mask_features", "description", "hidden"}
    unknown = set(raw) - known
    if unknown:
        raise WmbenchError(f"{source}: [model.{name}] has unknown field(s) {sorted(unknown)}")
    arch, anchor = raw.get("arch"), raw.get("anchor")
    if arch not in ARCHS:
        raise WmbenchError(f"{source}: [model.{name}] arch must be one of {ARCHS}, got {arch!r}")
    if anchor not in ANCHORS:
        raise WmbenchError(f"{source}: [model.{name}] anchor must be one of {ANCHORS}, "
                           f"got {anchor!r}")
    sel = raw.get("selective", True)
    if not isinstance(sel, bool) or (arch == "gru" and not sel):
        raise WmbenchError(f"{source}: [model.{name}] selective=false applies to ssm only")
    mf = raw.get("mask_features", True)
    if not isinstance(mf, bool):
        raise WmbenchError(f"{source}: [model.{name}] mask_features must be true or false")
    hidden = raw.get("hidden", defaults["hidden"])
    if not isinstance(hidden, int) or not 1 <= hidden <= 1024:
        raise WmbenchError(f"{source}: [model.{name}] hidden must be in 1..1024")
    return ArchSpec(arch=arch, anchor=anchor, hidden=hidden, selective=sel, mask_features=mf,
                    readout_std=float(defaults["readout_std"]))


def _curriculum(name: str, raw: dict[str, Any], source: str) -> Curriculum:
    where = f"{source}: [curriculum.{name}]"
    known = {"suffix", "train", "val", "extra_fraction", "extra_len", "extra_choices",
             "description", "draw", "carve"}
    if set(raw) - known:
        raise WmbenchError(f"{where} has unknown field(s) {sorted(set(raw) - known)}")
    n_train, n_val = raw.get("train"), raw.get("val")
    for f, v in (("train", n_train), ("val", n_val)):
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 100_000:
            raise WmbenchError(f"{where} {f} must be a trajectory count in 1..100000")
    frac = raw.get("extra_fraction", 0.0)
    if not isinstance(frac, (int, float)) or not 0 <= frac <= 1:
        raise WmbenchError(f"{where} extra_fraction must be in [0, 1]")
    ln, ch = raw.get("extra_len"), raw.get("extra_choices")
    if frac > 0 and (ln is None) == (ch is None):
        raise WmbenchError(f"{where} needs exactly one of extra_len or extra_choices")
    if ln is not None and (not isinstance(ln, list) or len(ln) != 2
                           or not all(isinstance(v, int) and v >= 1 for v in ln) or ln[0] > ln[1]):
        raise WmbenchError(f"{where} extra_len must be [lo, hi] with 1 <= lo <= hi")
    if ch is not None and (not isinstance(ch, list) or not ch
                           or not all(isinstance(v, int) and v >= 1 for v in ch)):
        raise WmbenchError(f"{where} extra_choices must be a list of positive integers")
    suffix = raw.get("suffix", name)
    if not isinstance(suffix, str) or not re.fullmatch(r"[A-Za-z0-9_\-]*", suffix):
        raise WmbenchError(f"{where} suffix must be letters, digits, _ or -")
    draw, carve_rule = raw.get("draw", "shared"), raw.get("carve", "exact")
    if draw not in ("shared", "own"):
        raise WmbenchError(f"{where} draw must be shared or own")
    if carve_rule not in ("exact", "bernoulli"):
        raise WmbenchError(f"{where} carve must be exact or bernoulli")
    return Curriculum(name=name, suffix=suffix, n_train=n_train, n_val=n_val,
                      extra_fraction=float(frac) if ln or ch else 0.0,
                      extra_len=tuple(ln) if ln else None,
                      extra_choices=tuple(ch) if ch else None,
                      description=str(raw.get("description", "")), draw=draw,
                      carve=carve_rule)


_DEFAULTS = {"curriculum": "standard-200", "hidden": 32, "readout_std": 1e-3, "epochs": 32,
             "batch": 24, "grad_clip": 5.0, "lr_dr": 4e-3, "lr_ekf": 3e-3,
             "heading_weight": 0.5, "steps": None, "timing": "paper", "dtype": "float64",
             "init": "normal"}


def parse_zoo(raw: dict[str, Any], source: str = "<models>") -> Zoo:
    """Validate the parsed models TOML."""
    d = dict(_DEFAULTS)
    given = raw.get("defaults") or {}
    if set(given) - set(_DEFAULTS):
        raise WmbenchError(f"{source}: [defaults] has unknown field(s) "
                           f"{sorted(set(given) - set(_DEFAULTS))}")
    d.update(given)
    for f in ("epochs", "batch", "steps", "hidden"):
        if f == "steps" and d[f] is None:
            continue
        if not isinstance(d[f], int) or isinstance(d[f], bool) or d[f] < 1:
            raise WmbenchError(f"{source}: [defaults] {f} must be a positive integer")
    if d["steps"] is not None and d["steps"] < 20:
        raise WmbenchError(f"{source}: [defaults] steps must be >= 20")
    for f in ("lr_dr", "lr_ekf", "grad_clip", "readout_std", "heading_weight"):
        if not isinstance(d[f], (int, float)) or not d[f] >= 0:
            raise WmbenchError(f"{source}: [defaults] {f} must be a number >= 0")
    if d["timing"] not in TIMINGS:
        raise WmbenchError(f"{source}: [defaults] timing must be one of {TIMINGS}")
    if d["dtype"] not in ("float32", "float64"):
        raise WmbenchError(f"{source}: [defaults] dtype must be float32 or float64")
    if d["init"] not in ("normal", "uniform"):
        raise WmbenchError(f"{source}: [defaults] init must be normal or uniform")
    curricula = {n: _curriculum(n, t, source) for n, t in (raw.get("curriculum") or {}).items()}
    if d["curriculum"] not in curricula:
        raise WmbenchError(f"{source}: default curriculum {d['curriculum']!r} is not defined")
    suffixes = [c.suffix for c in curricula.values()]
    if len(set(suffixes)) != len(suffixes):
        raise WmbenchError(f"{source}: curriculum suffixes must be unique")
    bases = {}
    for n, t in (raw.get("model") or {}).items():
        if not re.fullmatch(r"[A-Za-z0-9_\-]+", n):
            raise WmbenchError(f"{source}: model name {n!r} may use letters, digits, _ and -")
        bases[n] = (_arch(n, t, d, source), str(t.get("description", "")))
    if not bases:
        raise WmbenchError(f"{source}: no [model.*] tables")
    groups = raw.get("group") or {}
    for g, members in groups.items():
        if not isinstance(members, list) or not all(isinstance(m, str) for m in members):
            raise WmbenchError(f"{source}: group {g!r} must be a list of names")
        if g in bases:
            raise WmbenchError(f"{source}: group {g!r} clashes with a model name")
    zoo = Zoo(bases=bases, curricula=curricula, groups={k: list(v) for k, v in groups.items()},
              defaults=d, source=source)
    for g in groups:  # fail at load time, not at first use
        zoo.resolve(g)
    return zoo


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, mtime_ns: int) -> Zoo:
    return parse_zoo(read_toml(path, "models"), source=path)


def load_zoo(path: str | Path | None = None) -> Zoo:
    """Parse and validate a models TOML (default: $WMBENCH_MODELS or configs/models.toml)."""
    p = Path(path) if path is not None else default_models_path()
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        raise WmbenchError(f"models file not found: {p}") from None
    return _load_cached(str(p), mtime)


# ---------------------------------------------------------------------------- the doc
# What each ``init`` and ``dtype`` means (wmbench.learned.model.init_params follows these).
INIT_RULES = {
    "normal": "GRU: every weight N(0, 1/(H + F)) (H hidden units, F the model's feature "
              "width), biases zero (the authors')",
    "uniform": "GRU: every weight and bias U(-1/sqrt(H), 1/sqrt(H)) (PyTorch's GRU default)",
}
DTYPE_RULES = {
    "float64": "float64 (the authors'): training, checkpoints and the online step",
    "float32": "float32: training, checkpoints and the online step",
}
DOC_BEGIN = "<!-- BEGIN generated from configs/models.toml by scripts/models_doc.py -->"
DOC_END = "<!-- END generated -->"


def zoo_markdown(zoo: Zoo, source: str = "configs/models.toml") -> str:
    """The settings, curricula and groups of a models file as Markdown (docs/learned.md's
    generated block, between DOC_BEGIN and DOC_END)."""
    d = zoo.defaults
    out = [DOC_BEGIN, "", f"Training settings (`{source}`, `[defaults]`; every model "
           "unless its `[model.*]` table says otherwise):", "",
           "| setting | value |", "|---|---|",
           f"| hidden units | {d['hidden']} |",
           f"| readout init std | {d['readout_std']:g} |",
           f"| epochs | {d['epochs']} (checkpoint: the best validation epoch of 1..{d['epochs']}) |",
           f"| batch | {d['batch']} trajectories |",
           f"| gradient-norm clip | {d['grad_clip']:g}, per model |",
           f"| Adam learning rate | {d['lr_dr']:g} DR-anchored, {d['lr_ekf']:g} EKF-anchored |",
           f"| loss | mean of \\|dp\\|^2 + {d['heading_weight']:g} (1 - cos dtheta) |",
           f"| expert-log timing | {d['timing']} |",
           f"| arithmetic (`dtype`) | {DTYPE_RULES[d['dtype']]} |",
           f"| initialization (`init`) | {INIT_RULES[d['init']]}; SSM: as below, whatever "
           "`init` says |",
           f"| default curriculum | {d['curriculum']} |", "",
           "Curricula (`[curriculum.*]`):", "",
           "| curriculum | suffix | train | val | extra outage | draw | description |",
           "|---|---|---:|---:|---|---|---|"]
    for c in zoo.curricula.values():
        if c.extra_fraction > 0:
            ln = (f"length {c.extra_len[0]}-{c.extra_len[1]}" if c.extra_len
                  else "length from {" + ", ".join(map(str, c.extra_choices or ())) + "}")
            rule = (f"each trajectory w.p. {c.extra_fraction:g}" if c.carve == "bernoulli"
                    else f"round({c.extra_fraction:g} N) trajectories")
            extra = f"{rule}, {ln}"
        else:
            extra = "none"
        out.append(f"| {c.name} | {'+' + c.suffix if c.suffix else '(none)'} | {c.n_train} | "
                   f"{c.n_val} | {extra} | {c.draw} | {c.description} |")
    out += ["", "Groups (`[group]`; usable in `train --zoo` and, for the default models file, "
            "in `--observers`):", "", "| group | models | members |", "|---|---:|---|"]
    for g, members in zoo.groups.items():
        out.append(f"| `{g}` | {len(zoo.resolve(g))} | {', '.join(members)} |")
    return "\n".join([*out, "", DOC_END])


# ---------------------------------------------------------------------------- identity
def checkpoint_config(entry: ModelEntry) -> dict[str, Any]:
    """What a checkpoint's key hashes (with its datasets' keys): network, optimizer, seed,
    features, learned schema. Never the name."""
    return {"protocol": "train", "arch": entry.arch.to_json(), "train": entry.train.to_json(),
            "seed": entry.seed, "features": entry.arch.feature_names(),
            "learned_schema": LEARNED_SCHEMA}


def observer_spec(entry: ModelEntry):
    """The observer spec of a zoo entry (its weights are bound later by the planner)."""
    from wmbench.observers.registry import ObserverSpec

    return ObserverSpec(
        name=entry.name, entry="wmbench.learned.observer:ResidualObserver",
        kwargs={"name": entry.name, "arch": entry.arch.to_json(),
                "dtype": entry.train.dtype},
        version={"learned_schema": LEARNED_SCHEMA, "inference": INFERENCE_VERSION,
                 "anchor": _anchor_version(entry.arch.anchor)},
        description=entry.description or f"{entry.arch.arch} residual on {entry.arch.anchor}",
        model=entry)


def _anchor_version(anchor: str) -> int:
    from wmbench.observers.analytic import EKF, DeadReckoning

    return (EKF if anchor == "ekf" else DeadReckoning).version


# ---------------------------------------------------------------------------- provider
# Observer groups the provider offers beyond the models file's own: ``core``, the paper's
# six, is the registry's ``analytic`` (dr, ekf) and the models file's ``primary`` (gru_dr,
# ssm_dr, gru_ekf, ssm_ekf in configs/models.toml). An observer group, not a model group:
# ``wmbench train --zoo`` does not know it.
OBSERVER_GROUPS = {"core": ["analytic", "primary"]}


class ZooProvider:
    """The learned models of the models file as an observer provider (entry point
    ``wmbench.observers: zoo``). Reads $WMBENCH_MODELS or configs/models.toml at call time;
    never touches the store and never imports torch."""

    def names(self) -> list[str]:
        try:
            return load_zoo().names()
        except WmbenchError:
            return []

    def groups(self) -> dict[str, list[str]]:
        """``OBSERVER_GROUPS`` first, then the models file's groups (canonical names). A
        models file that cannot be read still offers ``core``: resolving its learned names
        then says what is wrong with the file."""
        out = {g: list(m) for g, m in OBSERVER_GROUPS.items()}
        try:
            zoo = load_zoo()
        except WmbenchError:
            return out
        for g in zoo.groups:
            out.setdefault(g, zoo.expand_names(g))
        return out

    def resolve(self, name: str, scenario: Scenario | None = None) -> ObserverSpec | None:
        """The spec of a learned name read in ``scenario`` (None: the default scenario)."""
        if ":" in name:
            return None
        zoo = load_zoo()
        if zoo.parse(name) is None:
            return None
        return observer_spec(zoo.entry(name, scenario=scenario))


provider = ZooProvider()
