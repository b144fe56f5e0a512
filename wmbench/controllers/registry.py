"""Controller specs: built-in names, learned policies, entry points and ``module:Class``.

A controller name resolves, in this order, to

1. a built-in family (``wmbench.vocabulary.CONTROLLERS``: ``pure_pursuit``, ``kanayama``,
   ...): the plain name, built by the plant's ``make_controller`` as it always was (its
   keys are unchanged: an episode stores the bare string);
2. a name offered by a *provider* or an *entry point* of the group
   ``wmbench.controllers``: wmbench's own (its pyproject.toml: the behaviour-cloned
   policies of ``configs/models.toml`` ``[policy.*]``) first, then any installed
   package's;
3. ``module:Class`` or ``module:Class(key=value, ...)``, a user's class or factory (the
   current directory is importable, as with ``python -m``).

Everything but the built-ins is a :class:`ControllerSpec`, whose ``identity()`` (entry,
keyword arguments, code fingerprint as for observers:
``wmbench.observers.registry.code_version``; for a learned policy the sha256 of its
weights, bound from the store) enters the key of every unit run under it.

The interface (docs/controllers.md): the entry is called as
``factory(path, v_cmd, n_steps, **kwargs)`` (plus ``scenario=`` when it accepts that
keyword, and ``params=`` for a learned policy's tensors) once per batch and returns an
object with ``init(B) -> state`` (a dict of arrays, batch axis first) and
``act(state, pose_seen (B, n), k) -> (state, u (B, m))``; ``m`` the plant's commands.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import inspect
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from wmbench.errors import WmbenchError
from wmbench.observers.registry import (
    PluginIdentity,
    _first_line,
    canonical_name,
    code_version,
    load_entry,
    parse_call,
)
from wmbench.vocabulary import CONTROLLERS

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

ENTRY_POINT_GROUP = "wmbench.controllers"


@dataclass(frozen=True)
class ControllerSpec(PluginIdentity):
    """How to build a plug-in or learned controller, and what identifies its numbers.

    ``version``: the code fingerprint; ``policy``: a learned policy's entry (its checkpoint
    unit is ``wmbench.runs.kinds.policy.PolicyUnit(policy)``); ``weights``: that
    checkpoint's tensor hash and ``params`` its tensors, both bound from the store
    (``wmbench.runs.kinds.policy.bind_controller``); ``params`` is no part of equality or
    of the identity (the weights hash is)."""

    name: str
    entry: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    version: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    policy: Any = None
    weights: str | None = None
    params: Any = field(default=None, compare=False, repr=False)

    @property
    def learned_part(self) -> Any:
        return self.policy

    def __hash__(self) -> int:  # kwargs is a dict: hash what the keys hash
        return hash(self.id)

    def bound(self, weights: str, params: Any) -> ControllerSpec:
        return dataclasses.replace(self, weights=weights, params=params)

    def make(self, scenario: Scenario, path, v_cmd, n_steps: int):
        """The controller of a batch on ``path`` (guarded: wmbench.controllers.checker)."""
        from wmbench.controllers.checker import guard

        if self.policy is not None and self.params is None:
            raise WmbenchError(f"controller {self.name!r}: no weights bound (train it with "
                               f"`{self.policy.train_command()}`, and build the episode with "
                               "wmbench.api.episode(..., store=STORE))")
        factory = check_controller_entry(load_entry(self.entry), self.entry, self.name)
        kwargs = dict(self.kwargs)
        if self.params is not None:
            kwargs["params"] = self.params
        if _accepts(factory, "scenario"):
            kwargs["scenario"] = scenario
        try:
            ctrl = factory(path, v_cmd, n_steps, **kwargs)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:
            raise WmbenchError(f"controller {self.name!r}: building it raised "
                               f"{type(e).__name__}: {_first_line(e)}") from None
        if not (callable(getattr(ctrl, "init", None)) and callable(getattr(ctrl, "act", None))):
            raise WmbenchError(f"controller {self.name!r}: {self.entry} does not provide "
                               "init(B) and act(state, pose, k)")
        return guard(ctrl, self.name, scenario.plant.layout.n_control)


def _accepts(fn, name: str) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    return name in sig.parameters or any(p.kind is p.VAR_KEYWORD
                                         for p in sig.parameters.values())


def controller_factory(fn):
    """Mark a function as a controller factory (``module:fn(key=value)`` may name it)."""
    fn.wmbench_controller_factory = True
    return fn


def check_controller_entry(obj: Any, entry: str, name: str | None = None):
    """``obj`` if it may be called to build a controller: a class whose ``init`` and ``act``
    are callable, or a function marked with :func:`controller_factory`. Nothing is called
    here."""
    who = f"controller {name!r}: " if name else ""
    if inspect.isclass(obj):
        if callable(getattr(obj, "init", None)) and callable(getattr(obj, "act", None)):
            return obj
        raise WmbenchError(f"{who}{entry} does not provide init(B) and act(state, pose, k)")
    if getattr(obj, "wmbench_controller_factory", False) is True and callable(obj):
        return obj
    raise WmbenchError(f"{who}{entry} is not a controller class (a class with init and act) "
                       "nor a function marked @wmbench.controllers.registry."
                       "controller_factory; nothing was called")


class Provider(Protocol):
    """A source of controller names (the learned policies)."""

    def names(self) -> list[str]: ...

    def resolve(self, name: str, scenario: Scenario | None = None
                ) -> ControllerSpec | None: ...


# ---------------------------------------------------------------------------- registry
_PROVIDERS: dict[str, Provider] = {}
_ENTRY: dict[str, str] = {}
_LOADED = False
_LOCK = threading.RLock()
PLUGIN_WARNINGS: list[str] = []


def _own_entry_points() -> dict[str, str]:
    """wmbench's own entry points of ``wmbench.controllers`` (installed metadata, else the
    pyproject.toml beside the package)."""
    try:
        eps = importlib.metadata.distribution("wmbench").entry_points
        own = {ep.name: ep.value for ep in eps if ep.group == ENTRY_POINT_GROUP}
    except Exception:
        own = {}
    if own:
        return own
    import tomllib
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "pyproject.toml"
    try:
        project = tomllib.loads(path.read_text())["project"]
    except (OSError, ValueError, KeyError):
        return {}
    if project.get("name") != "wmbench":
        return {}
    return {str(k): str(v) for k, v in
            project.get("entry-points", {}).get(ENTRY_POINT_GROUP, {}).items()}


def _discover() -> None:
    global _LOADED
    with _LOCK:
        if _LOADED:
            return
        _LOADED = True
        found = dict(_own_entry_points())
        try:
            for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
                if ep.value not in found.values():
                    found.setdefault(ep.name, ep.value)
        except Exception as e:
            PLUGIN_WARNINGS.append(f"cannot read entry points of {ENTRY_POINT_GROUP}: {e}")
        for name, value in found.items():
            try:
                obj = load_entry(value)
            except WmbenchError as e:
                PLUGIN_WARNINGS.append(f"controller plug-in {name!r} ({value}) skipped: {e}")
                continue
            if callable(getattr(obj, "resolve", None)) and callable(getattr(obj, "names", None)):
                _PROVIDERS[name] = obj() if isinstance(obj, type) else obj
            else:
                _ENTRY[name] = value


def rediscover() -> None:
    """Forget the entry points read (tests that install a plug-in's metadata)."""
    global _LOADED
    with _LOCK:
        _LOADED = False
        _PROVIDERS.clear()
        _ENTRY.clear()


def known_names() -> list[str]:
    """Built-in families, then plug-in and learned names."""
    _discover()
    names = list(CONTROLLERS) + [n for n in _ENTRY if n not in CONTROLLERS]
    for p in _PROVIDERS.values():
        try:
            names += [n for n in p.names() if n not in names]
        except WmbenchError:
            pass
    return names


def resolve(name: str, scenario: Scenario | None = None) -> str | ControllerSpec:
    """A controller name -> the built-in name itself, or a plug-in / learned spec."""
    try:
        return _resolve(name, scenario)
    except WmbenchError as e:  # the observers' parser and loader name an "observer"
        msg = str(e)
        for a, b in (("cannot load observer", "cannot load controller"),
                     ("observer ", "controller ")):
            if msg.startswith(a):
                raise WmbenchError(b + msg[len(a):] if a.endswith(" ") else
                                   msg.replace(a, b, 1)) from None
        raise


def _resolve(name: str, scenario: Scenario | None) -> str | ControllerSpec:
    name = name.strip()
    if name in CONTROLLERS:
        return name
    if not name:
        raise WmbenchError("empty controller name")
    head, kwargs = parse_call(name)
    _discover()
    if head in _ENTRY:
        return _class_spec(canonical_name(head, kwargs), _ENTRY[head], kwargs)
    if not kwargs:
        for p in _PROVIDERS.values():
            found = p.resolve(name, scenario)
            if found is not None:
                return found
    if ":" in head:
        return _class_spec(canonical_name(head, kwargs), head, kwargs)
    from wmbench.errors import did_you_mean

    known = known_names()
    raise WmbenchError(f"unknown controller {name!r}{did_you_mean(head, known)}; known: "
                       f"{', '.join(known)}; or give module:Class for your own")


def _class_spec(name: str, entry: str, kwargs: dict[str, Any]) -> ControllerSpec:
    obj = load_entry(entry)
    check_controller_entry(obj, entry, name)
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        try:
            sig.bind(None, None, 20, **kwargs)
        except TypeError as e:
            raise WmbenchError(f"controller {name!r}: {e} (it is called as "
                               "factory(path, v_cmd, n_steps, **kwargs))") from None
    doc = (inspect.getdoc(obj) or "").strip().splitlines()
    return ControllerSpec(name=name, entry=entry, kwargs=kwargs, version=code_version(obj),
                          description=doc[0] if doc else "")


def controller_name(controller: str | ControllerSpec) -> str:
    """The name a controller is shown and stored as (a column, a label, --controller)."""
    return controller if isinstance(controller, str) else controller.name


def controller_json(controller: str | ControllerSpec) -> str | dict[str, Any]:
    """What an episode's key hashes: a built-in's plain name, a plug-in's identity."""
    return controller if isinstance(controller, str) else controller.identity()


def supported_plants(spec: ControllerSpec) -> tuple[str, ...]:
    """The plant kinds a plug-in controller drives: its class's ``plants`` attribute
    (without one: the unicycle only)."""
    plants = getattr(load_entry(spec.entry), "plants", ("unicycle",))
    if isinstance(plants, str):
        plants = (plants,)
    return tuple(str(p) for p in plants)


def check_supports(spec: ControllerSpec, scenario: Scenario) -> None:
    """WmbenchError unless the controller drives the scenario's plant."""
    kind = scenario.plant.kind
    plants = supported_plants(spec)
    if kind not in plants:
        raise WmbenchError(f"controller {spec.name!r} does not drive the {kind} plant of "
                           f"scenario {scenario.name!r} (it drives: {', '.join(plants)})")
