"""Observer specs by name, groups of names, and plug-in resolution.

Names resolve in this order: a group (``core``, ``analytic``), a built-in or
registered spec (``dr``, ``ekf``, ...), a name offered by a registered provider
(the learned models of ``configs/models.toml``), then a ``module:attr`` string
naming a user's own observer class or factory (the way to plug in your own
model without touching wmbench).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from wmbench.errors import WmbenchError
from wmbench.observers.protocol import Observer


@dataclass(frozen=True)
class ObserverSpec:
    """How to build one observer, and what identifies its numbers in artifact keys.

    ``fingerprint`` must change whenever the observer's outputs could change
    (a checkpoint key, a hyperparameter); it is hashed into every artifact key.
    """

    name: str
    entry: str  # "package.module:attr", attr a class or factory taking **kwargs
    kwargs: dict[str, Any] = field(default_factory=dict)
    fingerprint: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    loader: Callable[[], Observer] | None = field(default=None, compare=False, repr=False)

    def make(self) -> Observer:
        if self.loader is not None:
            obs = self.loader()
        else:
            obs = _load_entry(self.entry)(**self.kwargs)
        if not isinstance(obs, Observer):
            raise WmbenchError(f"observer {self.name!r}: {self.entry} does not provide "
                               "init(pose0, ctx) and step(state, u_odo, z, mask)")
        return obs

    def identity(self) -> dict[str, Any]:
        return {"name": self.name, "entry": self.entry, "kwargs": self.kwargs,
                "fingerprint": self.fingerprint}


def _load_entry(entry: str):
    mod, _, attr = entry.partition(":")
    try:
        obj = importlib.import_module(mod)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise WmbenchError(f"cannot load observer {entry!r}: {e}") from None
    return obj


_SPECS: dict[str, ObserverSpec] = {}
_GROUPS: dict[str, list[str]] = {}
# A provider maps (name, context) -> ObserverSpec | None; it also lists its names.
_PROVIDERS: list[tuple[Callable[[str, Any], ObserverSpec | None], Callable[[], list[str]]]] = []


def register(spec: ObserverSpec) -> None:
    _SPECS[spec.name] = spec


def register_group(name: str, members: list[str]) -> None:
    _GROUPS[name] = list(members)


def register_provider(resolve: Callable[[str, Any], ObserverSpec | None],
                      names: Callable[[], list[str]]) -> None:
    _PROVIDERS.append((resolve, names))


def known_names() -> list[str]:
    names = list(_SPECS)
    for _, listing in _PROVIDERS:
        names += [n for n in listing() if n not in names]
    return names


def groups() -> dict[str, list[str]]:
    return dict(_GROUPS)


def resolve(spec: str | list[str], context: Any = None) -> list[ObserverSpec]:
    """'core,ekf' -> specs (groups expanded, duplicates dropped, order kept)."""
    items = spec if isinstance(spec, list) else spec.split(",")
    items = [s.strip() for s in items if s.strip()]
    if not items:
        raise WmbenchError("no observers given")
    out: dict[str, ObserverSpec] = {}
    for item in items:
        for name in _GROUPS.get(item, [item]):
            if name not in out:
                out[name] = _resolve_one(name, context)
    return list(out.values())


def _resolve_one(name: str, context: Any) -> ObserverSpec:
    if name in _SPECS:
        return _SPECS[name]
    for provider, _ in _PROVIDERS:
        found = provider(name, context)
        if found is not None:
            return found
    if ":" in name:
        _load_entry(name)  # fail now, before any work is done
        return ObserverSpec(name=name, entry=name, fingerprint={"user_entry": name})
    raise WmbenchError(
        f"unknown observer {name!r}; known: {', '.join(known_names())}; "
        f"groups: {', '.join(_GROUPS)}; or give module:Class for your own"
    )


register(ObserverSpec("dr", "wmbench.observers.analytic:DeadReckoning",
                      description="dead reckoning: integrate odometry"))
register(ObserverSpec("ekf", "wmbench.observers.analytic:EKF",
                      description="EKF with sequential range-bearing updates"))
register_group("analytic", ["dr", "ekf"])
register_group("core", ["dr", "ekf", "gru_dr", "ssm_dr", "gru_ekf", "ssm_ekf"])
# Learned residual observers of configs/models.toml (names and groups; torch loads lazily).
register_provider(*importlib.import_module("wmbench.learned.zoo").registry_provider())
