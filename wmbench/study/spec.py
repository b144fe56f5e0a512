"""What both study kinds (the paper study, the generalization study) are made of: rank
tables, the proxy leaderboard, comma-separated observer fields, training-seed names."""

from __future__ import annotations

from collections.abc import Collection, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmbench.errors import WmbenchError

if TYPE_CHECKING:
    from wmbench.observers.registry import ObserverSpec
    from wmbench.stats.catalog import Metric


def csv_field(v: Any, what: str) -> str:
    """A study field that names observers or conditions: a list or a comma-separated
    string -> the comma-separated string (WmbenchError naming ``what`` when empty)."""
    if isinstance(v, list):
        v = ",".join(str(x) for x in v)
    if not isinstance(v, str) or not v.strip():
        raise WmbenchError(f"study: {what} must be a non-empty string or list")
    return v


@dataclass(frozen=True)
class RankSpec:
    """One rank table of the study: offline scores against closed loop."""

    tag: str
    metrics: tuple[str, ...]
    controller: str | None = None  # None: the scenario's default
    compare: str | None = None
    seed_bootstrap: int = 0
    claims: bool = True  # read by the claims, at every training seed (else: the first only)


@dataclass(frozen=True)
class ProxySpec:
    """The proxy leaderboard of the study: every score against closed loop, held out."""

    scores: tuple[str, ...]  # empty: wmbench.runs.scores.DEFAULT_SCORES
    designs: tuple[str, ...]  # the designs whose report has the leaderboard
    seed_bootstrap: int = 1000
    splits: int = 200
    split_seed: int = 0
    criterion: str = "rho"
    baseline: str = "replay_pos"

    def metrics(self) -> list[Metric]:
        from wmbench.runs.scores import resolve_metrics

        return resolve_metrics(list(self.scores))


def parse_proxies(raw: Any, designs: Collection[str], path: str | Path) -> ProxySpec | None:
    """[proxies]: scores (default: the leaderboard's), designs (default: paper), splits,
    seed_bootstrap, split_seed, criterion, baseline. ``designs``: the names it may list."""
    if raw is None:
        return None
    known = {"scores", "designs", "seed_bootstrap", "splits", "split_seed", "criterion",
             "baseline"}
    if not isinstance(raw, dict) or set(raw) - known:
        raise WmbenchError(f"{path}: [proxies] fields are {', '.join(sorted(known))}")
    ds = tuple(raw.get("designs", ["paper"]))
    for d in ds:
        if d not in designs:
            raise WmbenchError(f"{path}: proxies.designs names an unknown design {d!r}")
    spec = ProxySpec(tuple(raw.get("scores", ())), ds, int(raw.get("seed_bootstrap", 1000)),
                     int(raw.get("splits", 200)), int(raw.get("split_seed", 0)),
                     str(raw.get("criterion", "rho")), str(raw.get("baseline", "replay_pos")))
    names = [m.name for m in spec.metrics()]  # unknown score names fail here
    if spec.baseline not in names:
        raise WmbenchError(f"{path}: proxies.baseline {spec.baseline!r} is not one of the scores")
    return spec


def with_training_seed(specs: Iterable[ObserverSpec], seed: int) -> list[str]:
    """Names of observer specs at training seed ``seed``: a learned model without a seed
    gets @seed (gru_ekf -> gru_ekf@1, gru_ekf+lb~x -> gru_ekf+lb@1~x); others unchanged."""
    out = []
    for spec in specs:
        n = spec.name
        if spec.model is None or seed == 0 or "@" in n:
            out.append(n)
        else:
            head, tilde, scn = n.partition("~")
            out.append(f"{head}@{seed}{tilde}{scn}")
    return out
