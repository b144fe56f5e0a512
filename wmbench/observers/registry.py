"""Observer specs by name, groups of names, and plug-ins (Gymnasium's ``EnvSpec`` habit).

A name resolves, in this order, to

1. a group (``analytic`` here; a provider's: ``core``, the learned zoo's ``lb``,
   ...), expanded;
2. a built-in spec (``dr``, ``ekf``);
3. a name offered by a *provider* or an *entry point* of the group
   ``wmbench.observers`` (``importlib.metadata.entry_points``): wmbench's own
   entry points (its pyproject.toml: the learned zoo of ``configs/models.toml``)
   come first; an installed package adds its own observers the same way (see
   ``examples/wmbench-example-observer``);
4. ``module:Class`` or ``module:Class(key=value, ...)`` naming a user's class or
   factory (the current directory is importable, as with ``python -m``).

Resolving a name never touches the artifact store: whether a learned model's
checkpoint exists is the planner's business (``wmbench.runs.plan``). A spec's
``identity()`` covers everything that can change the observer's numbers: entry
point, keyword arguments, a code fingerprint (``code_version``: for wmbench's own
classes their ``version``; for any other class the source of its module and of every
module it inherits from outside wmbench, plus its ``version`` and ``fingerprint()``
where it declares them) and, for learned models, the weights hash the planner binds.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import inspect
import os
import re
import sys
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from wmbench.errors import WmbenchError
from wmbench.observers.protocol import Observer

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

ENTRY_POINT_GROUP = "wmbench.observers"


class PluginIdentity:
    """What identifies a plug-in's numbers in artifact keys, shared by observer and
    controller specs: ``identity()`` (name, entry, kwargs, code fingerprint and, for a
    learned one, its bound weights hash) and ``id``, its short hash. A subclass says
    whether it is learned (``learned_part``: the model or policy it needs)."""

    name: str
    entry: str
    kwargs: dict[str, Any]
    version: dict[str, Any]
    weights: str | None

    @property
    def learned_part(self) -> Any:
        return None

    def identity(self) -> dict[str, Any]:
        """What artifact keys hash: entry, kwargs, code fingerprint, bound weights."""
        out: dict[str, Any] = {"name": self.name, "entry": self.entry,
                               "kwargs": self.kwargs, "version": self.version}
        if self.learned_part is not None or self.weights is not None:
            out["weights"] = self.weights
        return out

    @functools.cached_property
    def id(self) -> str:
        """Short hash of ``identity()``: tells two versions of one name apart."""
        from wmbench.config import canonical_json

        return hashlib.sha256(canonical_json(self.identity()).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class ObserverSpec(PluginIdentity):
    """How to build one observer, and what identifies its numbers in artifact keys.

    ``version``: the code fingerprint (see the module docstring). ``model``: for a
    learned observer the zoo entry whose checkpoint it needs (the runs layer turns
    it into a checkpoint unit); ``weights``: that checkpoint's tensor hash, bound by
    the planner (None until bound, and for observers without weights).
    """

    name: str
    entry: str  # "package.module:attr", attr a class or factory taking **kwargs
    kwargs: dict[str, Any] = field(default_factory=dict)
    version: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    model: Any = None
    weights: str | None = None

    def make(self, params: Any = None) -> Observer:
        """Build the observer (``params``: a learned model's tensors, from its checkpoint).
        The entry is checked to be an observer class or factory before it is called."""
        factory = check_observer_entry(load_entry(self.entry), self.entry, self.name)
        kwargs = dict(self.kwargs)
        if params is not None:
            kwargs["params"] = params
        try:
            obs = factory(**kwargs)
        except (WmbenchError, KeyboardInterrupt):
            raise
        except BaseException as e:  # a plug-in's constructor misbehaving (GeneratorExit too)
            raise WmbenchError(f"observer {self.name!r}: building it raised "
                               f"{type(e).__name__}: {_first_line(e)}") from None
        if not (callable(getattr(obs, "init", None)) and callable(getattr(obs, "step", None))):
            raise WmbenchError(f"observer {self.name!r}: {self.entry} does not provide "
                               "init(pose0, ctx) and step(state, u_odo, z, mask)")
        return obs

    @property
    def learned_part(self) -> Any:
        return self.model

    def with_weights(self, weights: str) -> ObserverSpec:
        return dataclasses.replace(self, weights=weights)


class Provider(Protocol):
    """A source of observer names (the learned zoo, a plug-in package). ``resolve`` gets the
    scenario the name is used in (a provider of learned models picks the model trained
    there); it may ignore it."""

    def names(self) -> list[str]: ...

    def groups(self) -> dict[str, list[str]]: ...

    def resolve(self, name: str, scenario: Scenario | None = None) -> ObserverSpec | None: ...


# ---------------------------------------------------------------------------- loading
def load_entry(entry: str):
    """Import ``module:attr`` (attr may be dotted); WmbenchError naming what failed."""
    mod, _, attr = entry.partition(":")
    if not mod or not attr:
        raise WmbenchError(f"cannot load observer {entry!r}: expected module:Class")
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # like `python -m`: the current directory imports
    try:
        obj = importlib.import_module(mod)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (WmbenchError, KeyboardInterrupt):
        raise
    except BaseException as e:  # ImportError, or the module's own code failing (any way)
        raise WmbenchError(f"cannot load observer {entry!r}: {type(e).__name__}: "
                           f"{_first_line(e)}") from None
    return obj


def observer_factory(fn):
    """Mark a function as an observer factory: ``module:fn(key=value)`` may then name it
    (it is called with the keyword arguments and must return an object with ``init`` and
    ``step``). A name may only resolve to such a function or to a class that defines
    ``init`` and ``step``: anything else is refused before it is called."""
    fn.wmbench_observer_factory = True
    return fn


def check_observer_entry(obj: Any, entry: str, name: str | None = None):
    """``obj`` if it may be called to build an observer: a class whose ``init`` and ``step``
    are callable, or a function marked with :func:`observer_factory`. Nothing is called
    here: an entry such as ``os:system`` is refused before it can run anything."""
    who = f"observer {name!r}: " if name else ""
    if inspect.isclass(obj):
        if callable(getattr(obj, "init", None)) and callable(getattr(obj, "step", None)):
            return obj
        raise WmbenchError(f"{who}{entry} does not provide init(pose0, ctx) and "
                           "step(state, u_odo, z, mask)")
    if getattr(obj, "wmbench_observer_factory", False) is True and callable(obj):
        return obj
    raise WmbenchError(f"{who}{entry} is not an observer class (a class with init and step) "
                       "nor a function marked @wmbench.observers.registry.observer_factory; "
                       "nothing was called")


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0][:200] if s else "(no message)"


def _is_wmbench(obj: Any) -> bool:
    mod = getattr(obj, "__module__", None) or ""
    return mod == "wmbench" or mod.startswith("wmbench.")


def _inherited_code(obj: Any) -> list[Any]:
    """The object and, for a class, every class it inherits from, in MRO order."""
    return list(inspect.getmro(obj)) if inspect.isclass(obj) else [obj]


def _is_stdlib(mod: str) -> bool:
    return mod.partition(".")[0] in sys.stdlib_module_names or mod == "builtins"


def code_version(obj: Any) -> dict[str, Any]:
    """The code fingerprint of a class or factory (what artifact keys hash as its code).

    wmbench's own classes (``dr``, ``ekf``) keep the identity they always had: their
    declared ``version`` (``{"version": N}``, in every stored key), else ``fingerprint()``,
    else their module's source hash. Anything else: a hash of the source file of every
    module that defines it or a class it inherits from outside wmbench and the standard
    library (``source_sha256``: an edit anywhere there changes it), the versions of the
    wmbench classes it inherits (``wmbench_bases``) and, when it has them, its
    ``version`` and the value of its ``fingerprint()``: a declared version adds to the
    key, it never replaces the source hash."""
    if _is_wmbench(obj):
        v = _version(obj)
        if v is not None:
            return {"version": v}
        fp = _fingerprint(obj)
        return {"fingerprint": fp} if fp is not None else _source_identity([obj])
    chain = _inherited_code(obj)
    out = _source_identity([c for c in chain if not _is_wmbench(c)])
    bases = {f"{c.__module__}:{c.__qualname__}": c.__dict__["version"]
             for c in chain[1:] if _is_wmbench(c) and _version(c) is not None
             and "version" in c.__dict__}
    if bases:
        out["wmbench_bases"] = bases
    v, fp = _version(obj), _fingerprint(obj)
    if v is not None:
        out["version"] = v
    if fp is not None:
        out["fingerprint"] = fp
    return out


def _version(obj: Any) -> str | int | None:
    v = getattr(obj, "version", None)
    return v if isinstance(v, (str, int)) and not isinstance(v, bool) else None


def _fingerprint(obj: Any) -> str | None:
    fp = getattr(obj, "fingerprint", None)
    if not callable(fp):
        return None
    try:
        return str(fp())
    except KeyboardInterrupt:
        raise
    except BaseException as e:
        raise WmbenchError(f"observer {getattr(obj, '__name__', obj)!r}: fingerprint() "
                           f"raised {type(e).__name__}: {_first_line(e)}") from None


def _source_identity(objs: list[Any]) -> dict[str, Any]:
    """``source_sha256`` over the source files of the modules defining ``objs`` (each file
    once, in order; one file: the hash of that file, as before inheritance was covered),
    and ``module``, the first one's module; without a readable file, module and qualname."""
    files: list[str] = []
    for o in objs:
        mod = getattr(o, "__module__", "") or ""
        if o is not objs[0] and _is_stdlib(mod):
            continue
        try:
            src = inspect.getsourcefile(o) or inspect.getfile(o)
        except (TypeError, OSError):
            src = None
        if src is None:
            if o is objs[0]:
                return {"module": mod, "qualname": getattr(o, "__qualname__", repr(o))}
            continue
        if src not in files:
            files.append(src)
    first = objs[0] if objs else None
    try:
        digests = [_file_sha256(f) for f in files]
    except OSError:
        return {"module": getattr(first, "__module__", ""),
                "qualname": getattr(first, "__qualname__", repr(first))}
    if not digests:
        return {"module": getattr(first, "__module__", ""),
                "qualname": getattr(first, "__qualname__", repr(first))}
    digest = digests[0] if len(digests) == 1 else hashlib.sha256(
        "|".join(digests).encode()).hexdigest()[:16]
    return {"source_sha256": digest, "module": getattr(first, "__module__", "")}


def _file_sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


_CALL = re.compile(r"^(?P<head>[^()]+?)\s*(?:\((?P<args>.*)\))?\s*$", re.S)


MAX_CALL_CHARS = 4096  # an observer name with its keyword arguments
MAX_KWARG_DEPTH = 8  # nesting of a keyword value (lists, tuples, dicts)


def parse_call(text: str) -> tuple[str, dict[str, Any]]:
    """'mymod:MyObs(hidden=4, mode="x")' -> ('mymod:MyObs', {'hidden': 4, 'mode': 'x'}).

    Values are literals of the kinds JSON holds (numbers, strings, booleans, None, and
    lists, tuples and string-keyed dicts of those, at most MAX_KWARG_DEPTH deep): they are
    part of artifact keys. Anything else, and a name over MAX_CALL_CHARS, is one error."""
    if len(text) > MAX_CALL_CHARS:
        raise WmbenchError(f"observer {_short_text(text)}: longer than {MAX_CALL_CHARS} "
                           "characters")
    m = _CALL.match(text.strip())
    if m is None:
        raise WmbenchError(f"cannot parse observer {_short_text(text)}")
    head, args = m.group("head").strip(), m.group("args")
    if args is None or not args.strip():
        return head, {}
    try:
        call = ast.parse(f"f({args})", mode="eval").body
        if not isinstance(call, ast.Call) or call.args:
            raise ValueError("only keyword arguments are accepted")
        kwargs = {}
        for kw in call.keywords:
            if kw.arg is None:
                raise ValueError("** is not accepted")
            kwargs[kw.arg] = _plain(ast.literal_eval(kw.value), kw.arg, 0)
    except (SyntaxError, ValueError, TypeError, MemoryError, RecursionError) as e:
        why = "nested too deeply" if isinstance(e, MemoryError | RecursionError) else \
            _first_line(e)
        raise WmbenchError(f"observer {_short_text(text)}: bad keyword arguments ({why}); "
                           "write module:Class(name=value, ...) with literal values") from None
    return head, kwargs


def _plain(v: Any, name: str, depth: int) -> Any:
    """``v`` if it is a JSON-like literal (see :func:`parse_call`), else ValueError."""
    if depth > MAX_KWARG_DEPTH:
        raise ValueError(f"{name} is nested deeper than {MAX_KWARG_DEPTH} levels")
    if v is None or isinstance(v, bool | str):
        return v
    if isinstance(v, int):
        if abs(v) >= 2**63:
            raise ValueError(f"{name}: {str(v)[:20]}... is out of range")
        return v
    if isinstance(v, float):
        return v
    if isinstance(v, list | tuple):
        return type(v)(_plain(x, name, depth + 1) for x in v)
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise ValueError(f"{name}: dict keys must be strings")
        return {k: _plain(x, name, depth + 1) for k, x in v.items()}
    raise ValueError(f"{name}: a {type(v).__name__} is not accepted")


def _short_text(text: str) -> str:
    s = repr(text)
    return s if len(s) <= 80 else s[:77] + "..."


def canonical_name(head: str, kwargs: dict[str, Any]) -> str:
    if not kwargs:
        return head
    return f"{head}(" + ", ".join(f"{k}={v!r}" for k, v in sorted(kwargs.items())) + ")"


# ---------------------------------------------------------------------------- the registry
_SPECS: dict[str, ObserverSpec] = {}
_GROUPS: dict[str, list[str]] = {}
_PROVIDERS: dict[str, Provider] = {}
_ENTRY: dict[str, str] = {}  # entry-point observer name -> "module:attr"
_LOADED = False
_DISCOVER_LOCK = threading.RLock()
PLUGIN_WARNINGS: list[str] = []


def register(spec: ObserverSpec) -> None:
    _SPECS[spec.name] = spec


def register_group(name: str, members: list[str]) -> None:
    _GROUPS[name] = list(members)


def register_provider(name: str, provider: Provider) -> None:
    _PROVIDERS[name] = provider


def _discover() -> None:
    """Load the entry points of ``wmbench.observers`` once (providers and observer classes)."""
    global _LOADED
    with _DISCOVER_LOCK:  # other threads wait until every entry point is registered
        if _LOADED:
            return
        _LOADED = True  # before loading: a plug-in that resolves names while it loads
        _load_entry_points()  # re-enters (same thread, reentrant lock) and sees it


def own_entry_points() -> dict[str, str]:
    """wmbench's own entry points of ``wmbench.observers`` (name -> ``module:attr``): those
    of its installed metadata, else those its pyproject.toml declares (a source tree used
    without installing it). pyproject.toml is the one list of them."""
    try:
        eps = importlib.metadata.distribution("wmbench").entry_points
        own = {ep.name: ep.value for ep in eps if ep.group == ENTRY_POINT_GROUP}
    except Exception:  # not installed, or unreadable metadata
        own = {}
    return own or _declared_entry_points()


def _declared_entry_points() -> dict[str, str]:
    """The ``wmbench.observers`` entry points of the pyproject.toml beside the package."""
    import tomllib
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "pyproject.toml"
    try:
        project = tomllib.loads(path.read_text())["project"]
    except (OSError, ValueError, KeyError):
        return {}
    if project.get("name") != "wmbench":
        return {}
    eps = project.get("entry-points", {}).get(ENTRY_POINT_GROUP, {})
    return {str(k): str(v) for k, v in eps.items()}


def _load_entry_points() -> None:
    # wmbench's own first: its groups (``core``) come before any plug-in's, as the
    # registry's own do, and its names resolve first
    found: dict[str, str] = dict(own_entry_points())
    try:
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.value not in found.values():
                found.setdefault(ep.name, ep.value)
    except Exception as e:  # broken metadata must not break the tool
        PLUGIN_WARNINGS.append(f"cannot read entry points of {ENTRY_POINT_GROUP}: {e}")
    for name, value in found.items():
        try:
            obj = load_entry(value)
        except WmbenchError as e:
            PLUGIN_WARNINGS.append(f"plug-in {name!r} ({value}) skipped: {e}")
            continue
        if callable(getattr(obj, "resolve", None)) and callable(getattr(obj, "names", None)):
            register_provider(name, obj() if isinstance(obj, type) else obj)
        else:
            _ENTRY[name] = value


def known_names() -> list[str]:
    _discover()
    names = list(_SPECS) + [n for n in _ENTRY if n not in _SPECS]
    for p in _PROVIDERS.values():
        try:
            names += [n for n in p.names() if n not in names]
        except WmbenchError:
            pass
    return names


def groups() -> dict[str, list[str]]:
    """Every group: the registry's own, then each provider's (read at call time, so a
    provider's config file is taken as it is now)."""
    _discover()
    out = dict(_GROUPS)
    for name, p in _PROVIDERS.items():
        try:
            for g, members in (p.groups() if hasattr(p, "groups") else {}).items():
                out.setdefault(g, list(members))
        except WmbenchError as e:
            PLUGIN_WARNINGS.append(f"plug-in {name!r}: {e}")
    return out


def resolve(spec: str | list[str], scenario: Scenario | None = None) -> list[ObserverSpec]:
    """'core,ekf' -> specs (groups expanded, duplicates dropped, order kept).

    ``scenario``: the scenario the observers will run in (learned names pick the model
    trained there unless they say ~SCENARIO). A name registered here (dr, ekf) is that
    observer, never a plug-in's group, so a list of such names needs no plug-in loaded."""
    items = spec if isinstance(spec, list) else _split(spec)
    items = [s.strip() for s in items if s.strip()]
    if not items:
        raise WmbenchError("no observers given")
    out: dict[str, ObserverSpec] = {}
    if all(i in _SPECS and i not in _GROUPS for i in items):
        for i in items:
            out.setdefault(i, _SPECS[i])
        return list(out.values())
    _discover()
    gs = {g: m for g, m in groups().items() if g in _GROUPS or g not in _SPECS}
    for item in items:
        for name in _expand(item, 0, gs):
            found = resolve_one(name, scenario)
            check_supports(found, scenario)
            out.setdefault(found.name, found)
    return list(out.values())


def _split(text: str) -> list[str]:
    """Split on commas outside parentheses (kwargs may contain commas)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [*out, cur]


def _expand(item: str, depth: int, gs: dict[str, list[str]]) -> list[str]:
    if depth > 8:
        raise WmbenchError(f"observer group {item!r} nests too deeply (cycle?)")
    if item in gs:
        return [n for m in gs[item] for n in _expand(m, depth + 1, gs)]
    return [item]


def resolve_one(name: str, scenario: Scenario | None = None) -> ObserverSpec:
    """One name (no groups) -> its spec; WmbenchError listing what is known otherwise."""
    if name in _SPECS:
        return _SPECS[name]
    head, kwargs = parse_call(name)
    if head in _ENTRY:
        return _class_spec(canonical_name(head, kwargs), _ENTRY[head], kwargs)
    if not kwargs:
        for p in _PROVIDERS.values():
            try:
                found = p.resolve(name, scenario)
            except TypeError:  # a provider that takes no scenario
                found = p.resolve(name)
            if found is not None:
                return found
    if ":" in head:
        return _class_spec(canonical_name(head, kwargs), head, kwargs)
    raise _unknown(name, head, kwargs)


def _unknown(name: str, head: str, kwargs: dict[str, Any]) -> WmbenchError:
    """Why ``name`` resolves to nothing: keyword arguments to an observer that takes none,
    or an unknown name, with the closest known names (never the whole list)."""
    from wmbench.errors import did_you_mean

    known = known_names()
    gs = list(groups())
    if kwargs and head in known:
        return WmbenchError(f"observer {name!r}: {head!r} takes no keyword arguments (got "
                            f"{', '.join(sorted(kwargs))}); give a module:Class for an "
                            "observer with arguments")
    builtins = [n for n in _SPECS if n in known]
    rest = len(known) - len(builtins)
    return WmbenchError(
        f"unknown observer {name!r}{did_you_mean(head, [*known, *gs])}; known: "
        f"{', '.join(builtins)}" + (f" and {rest} more (wmbench models lists the learned "
                                    "ones)" if rest else "")
        + f"; groups: {', '.join(gs)}; or give module:Class for your own")


def _class_spec(name: str, entry: str, kwargs: dict[str, Any]) -> ObserverSpec:
    obj = load_entry(entry)  # fail now, before any work is done
    check_observer_entry(obj, entry, name)  # before anything of it is called
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        sig = None  # no signature to check (a builtin); the constructor will tell
    if sig is not None:
        try:
            sig.bind(**kwargs)
        except TypeError as e:
            raise WmbenchError(f"observer {name!r}: {_bad_kwargs(obj, sig, kwargs, e)}"
                               ) from None
    doc = (inspect.getdoc(obj) or "").strip().splitlines()
    return ObserverSpec(name=name, entry=entry, kwargs=kwargs, version=code_version(obj),
                        description=doc[0] if doc else "")


def supported_plants(spec: ObserverSpec) -> tuple[str, ...]:
    """The plant kinds an observer supports: its class's ``plants`` attribute (without
    one: the unicycle only, the plant every observer was written for)."""
    obj = load_entry(spec.entry)
    plants = getattr(obj, "plants", ("unicycle",))
    if isinstance(plants, str):
        plants = (plants,)
    return tuple(str(p) for p in plants)


def check_supports(spec: ObserverSpec, scenario: Scenario | None) -> None:
    """WmbenchError unless the observer supports the scenario's plant."""
    kind = "unicycle" if scenario is None else scenario.plant.kind
    plants = supported_plants(spec)
    if kind not in plants:
        where = "" if scenario is None else f" of scenario {scenario.name!r}"
        raise WmbenchError(f"observer {spec.name!r} does not support the {kind} plant{where} "
                           f"(it supports: {', '.join(plants)})")


def _bad_kwargs(obj: Any, sig: inspect.Signature, kwargs: dict[str, Any], e: TypeError
                ) -> str:
    """An unknown keyword argument named with the closest accepted one and the accepted
    list; any other binding error as Python says it."""
    from wmbench.errors import did_you_mean

    params = [p.name for p in sig.parameters.values()
              if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    unknown = [k for k in kwargs if k not in params]
    what = getattr(obj, "__name__", "it")
    if unknown and not takes_any:
        k = unknown[0]
        return (f"unknown keyword argument {k!r}{did_you_mean(k, params)}; {what} takes "
                + (", ".join(params) if params else "none"))
    return str(e)


def builtin(name: str, entry: str, description: str) -> ObserverSpec:
    """A spec of an observer shipped with wmbench (its code version from the class)."""
    obj = load_entry(entry)
    return ObserverSpec(name, entry, version=code_version(obj), description=description)


register(builtin("dr", "wmbench.observers.analytic:DeadReckoning",
                 "dead reckoning: integrate odometry"))
register(builtin("ekf", "wmbench.observers.analytic:EKF",
                 "EKF with sequential range-bearing updates"))
register_group("analytic", ["dr", "ekf"])
