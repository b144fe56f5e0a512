"""Validated, frozen configuration objects loaded from TOML (conditions, episodes).

Every config serializes to canonical JSON; that JSON (plus upstream artifact keys
and a schema version) is what an artifact key hashes.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from wmbench import environment
from wmbench.errors import WmbenchError

N_LANDMARKS_MAX = 8
REPO_ROOT = Path(__file__).resolve().parent.parent


def _package_configs() -> Path:
    """The default configs shipped with wmbench: ``wmbench/configs`` inside an installed
    wheel (package data, mapped from the repository's top-level ``configs/`` by
    setup.py); in a source checkout (editable install) the repository's ``configs/``."""
    shipped = resources.files("wmbench").joinpath("configs")
    if isinstance(shipped, Path) and shipped.is_dir():
        return shipped
    return REPO_ROOT / "configs"


PACKAGE_CONFIGS = _package_configs()
# The defaults without project overrides ($WMBENCH_CONFIGS, else the package's). The
# commands resolve each file with find_config (explicit file > $WMBENCH_CONFIGS >
# ./configs of the current directory > the package's).
CONFIG_DIR = Path(environment.get(environment.CONFIGS) or PACKAGE_CONFIGS)


@dataclass(frozen=True)
class ConfigFile:
    """A config file and where it came from: an option, an environment variable,
    ``project`` (./configs of the current directory) or ``package`` (the defaults)."""

    path: Path
    origin: str

    def describe(self) -> str:
        return f"{self.path} ({self.origin})"

    def to_json(self) -> dict[str, str]:
        return {"path": str(self.path), "origin": self.origin}


def config_dirs() -> list[tuple[Path, str]]:
    """Folders searched for config files, first match wins: $WMBENCH_CONFIGS, the current
    directory's ``configs/``, the package's defaults (read at call time)."""
    out: list[tuple[Path, str]] = []
    env = environment.get(environment.CONFIGS)
    if env:
        out.append((Path(env).absolute(), "$WMBENCH_CONFIGS"))
    project = Path.cwd() / "configs"
    if project.is_dir():
        out.append((project, "project"))
    out.append((PACKAGE_CONFIGS, "package"))
    seen: set[Path] = set()
    uniq = []
    for d, origin in out:
        r = d.resolve()
        if r not in seen:
            seen.add(r)
            uniq.append((d, origin))
    return uniq


def find_config(name: str, explicit: str | Path | None = None, option: str = "",
                env: str | None = None) -> ConfigFile:
    """The config file ``name`` (e.g. ``conditions.toml``): ``explicit`` (a command-line
    file) if given, else ``$env`` if set, else the first of :func:`config_dirs` that has
    it (else the package's path, which a reader reports as not found)."""
    if explicit is not None:
        return ConfigFile(Path(explicit), option or "given")
    if env and environment.get(env):
        return ConfigFile(Path(environment.get(env) or ""), f"${env}")
    dirs = config_dirs()
    for d, origin in dirs:
        if (d / name).is_file():
            return ConfigFile(d / name, origin)
    return ConfigFile(dirs[-1][0] / name, dirs[-1][1])


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: the byte string artifact keys hash."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if hasattr(obj, "item"):
        return obj.item()
    raise TypeError(f"not JSON-serializable: {type(obj).__name__}")


@dataclass(frozen=True)
class Condition:
    """One sensing/odometry condition (docs/study.md: World; Conditions). Units SI, angles rad."""

    name: str
    sig_v: float
    sig_w: float
    slip: float
    gyro_bias: float
    sig_r: float
    sig_b: float
    dropout_len: int
    dropout_period: int
    n_landmarks: int
    sensor_range: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or printable_name(self.name) != self.name:
            raise WmbenchError(f"condition {self.name!r}: a name must be printable text "
                               "(no control characters)")
        for f in _PARAM_FIELDS:
            check_param(f, getattr(self, f), f"condition {self.name!r}")
        check_outage(self.dropout_len, self.dropout_period, f"condition {self.name!r}")

    def params(self) -> dict[str, Any]:
        """The numeric parameters (everything but the name)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "name"}

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def check_episode(self, n_steps: int) -> None:
        """Reject an outage that would swallow the whole episode."""
        if self.dropout_len >= n_steps:
            raise WmbenchError(
                f"condition {self.name!r}: dropout_len ({self.dropout_len}) must be shorter "
                f"than the episode ({n_steps} steps)"
            )


_INT_FIELDS = {"dropout_len", "dropout_period", "n_landmarks"}
_PARAM_FIELDS = [f.name for f in fields(Condition) if f.name != "name"]

# The one rule per condition parameter, for a condition of the conditions file and for
# each bound of a scenario's training-data randomization (wmbench.scenario): the same
# field is accepted or refused the same way wherever it is written.
PARAM_RULES: dict[str, tuple[Any, str]] = {
    **{f: (lambda v: v >= 0, "must be >= 0") for f in ("sig_v", "sig_w", "sig_r", "sig_b")},
    "slip": (lambda v: 0 < v <= 2, "must be in (0, 2]"),
    "gyro_bias": (lambda v: abs(v) <= 3, "must be in [-3, 3] rad/s"),
    "n_landmarks": (lambda v: 0 <= v <= N_LANDMARKS_MAX, f"must be in 0..{N_LANDMARKS_MAX}"),
    "dropout_len": (lambda v: v >= 0, "must be >= 0"),
    "dropout_period": (lambda v: v >= 1, "must be >= 1"),
    "sensor_range": (lambda v: v > 0, "must be > 0"),
}


def check_param(field: str, v: Any, where: str) -> None:
    """WmbenchError (``where: field must be ..., got v``) unless ``v`` is a valid value of
    the condition parameter ``field`` (a finite number; an integer for the integer ones)."""
    ok, rule = PARAM_RULES[field]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or \
            (field in _INT_FIELDS and float(v) != int(v)) or not ok(v):
        kind = " (an integer)" if field in _INT_FIELDS else ""
        raise WmbenchError(f"{where}: {field} {rule}{kind}, got {v}")


def check_outage(length: float, period: float, where: str) -> None:
    """An outage of ``length`` steps fits its ``period`` (with a step to measure)."""
    if period < length + 1:
        raise WmbenchError(f"{where}: dropout_period must be >= dropout_len + 1 "
                           f"({length + 1}), got {period}")


def printable_name(text: str) -> str:
    """``text`` without control characters (a name is shown on terminals)."""
    return "".join(ch for ch in text if ch.isprintable())


def _coerce(name: str, field: str, value: Any) -> float | int:
    if field not in _PARAM_FIELDS:
        raise WmbenchError(
            f"condition {name!r}: unknown field {field!r} (known: {', '.join(_PARAM_FIELDS)})"
        )
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WmbenchError(f"condition {name!r}: {field} must be a number, got {value!r}")
    if field in _INT_FIELDS:
        if float(value) != int(value):
            raise WmbenchError(f"condition {name!r}: {field} must be an integer, got {value!r}")
        return int(value)
    return float(value)


def _fmt(value: float | int) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class ConditionTable:
    """All named conditions and groups of one conditions file, in file order."""

    conditions: dict[str, Condition]
    groups: dict[str, list[str]]
    source: str

    def resolve(self, spec: str | list[str]) -> list[Condition]:
        """Names and groups (comma-separated) -> conditions, de-duplicated, order kept."""
        items = spec if isinstance(spec, list) else [s for s in spec.split(",")]
        items = [s.strip() for s in items if s.strip()]
        if not items:
            raise WmbenchError("no conditions given")
        out: dict[str, Condition] = {}
        for item in items:
            for c in self._resolve_one(item, depth=0):
                out.setdefault(c.name, c)
        return list(out.values())

    def _resolve_one(self, item: str, depth: int) -> list[Condition]:
        if depth > 8:
            raise WmbenchError(f"condition group {item!r} nests too deeply (cycle?)")
        if item in self.groups:
            return [c for sub in self.groups[item] for c in self._resolve_one(sub, depth + 1)]
        if item.startswith("sweep:"):
            axis = item.removeprefix("sweep:")
            found = [c for n, c in self.conditions.items() if n.split("=")[0] == axis and "=" in n]
            if not found:
                raise WmbenchError(f"unknown sweep {axis!r} in {self.source}")
            return found
        if item in self.conditions:
            return [self.conditions[item]]
        canon = _canonical_sweep_name(item)
        if canon is not None and canon in self.conditions:
            return [self.conditions[canon]]
        from wmbench.errors import did_you_mean

        hint = did_you_mean(item, [*self.groups, *self.conditions])
        sweeps = sorted({n.split("=")[0] for n in self.conditions if "=" in n})
        raise WmbenchError(
            f"unknown condition or group {item!r}{hint}; groups: {', '.join(self.groups)}; "
            f"{len(self.conditions)} conditions in {self.source}"
            + (f" (sweeps {', '.join(sweeps)}: NAME=VALUE)" if sweeps else "")
        )


def _canonical_sweep_name(item: str) -> str | None:
    """'sig_r=0.30' and 'gyro_bias=0.0' name the same condition as 'sig_r=0.3', 'gyro_bias=0'."""
    if item.count("=") != 1:
        return None
    axis, value = item.split("=")
    try:
        return f"{axis.strip()}={_fmt(float(value))}"
    except ValueError:
        return None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable, malformed, oversized (over
    ``wmbench.safeio.MAX_INPUT_BYTES``), too deeply nested or not regular file (a FIFO,
    ``/dev/zero``) is one WmbenchError, raised before more than the cap is read."""
    from wmbench.safeio import loads_toml, read_text

    path = Path(path)
    return loads_toml(read_text(path, f"{what} file"), path)


def load_conditions(path: str | Path | None = None) -> ConditionTable:
    """Parse and validate a conditions TOML file (default: conditions.toml found by
    :func:`find_config`)."""
    path = Path(path) if path is not None else find_config("conditions.toml").path
    return parse_conditions(read_toml(path, "conditions"), source=str(path))


def parse_conditions(raw: dict[str, Any], source: str = "<conditions>") -> ConditionTable:
    """Build a ConditionTable from the parsed TOML mapping."""
    if not isinstance(raw.get("nominal"), dict):
        raise WmbenchError(f"{source}: missing [nominal] table")
    # field -> value, each of its field's type (int or float, see _coerce)
    nominal: dict[str, Any] = {k: _coerce("nominal", k, v) for k, v in raw["nominal"].items()}
    missing = [f for f in _PARAM_FIELDS if f not in nominal]
    if missing:
        raise WmbenchError(f"{source}: [nominal] lacks {', '.join(missing)}")
    conds: dict[str, Condition] = {"nominal": Condition(name="nominal", **nominal)}
    where: dict[str, str] = {"nominal": "[nominal]"}  # name -> where it was defined

    def define(name: str, place: str, cond: Condition) -> None:
        if name in conds:
            raise WmbenchError(f"{source}: condition {name!r} is defined twice: by {where[name]} "
                               f"and by {place}; rename one")
        conds[name], where[name] = cond, place

    for axis, table in (raw.get("sweep") or {}).items():
        if not isinstance(table, dict) or axis not in table:
            raise WmbenchError(f"{source}: [sweep.{axis}] must list values for {axis}")
        lengths = {len(v) if isinstance(v, list) else -1 for v in table.values()}
        if len(lengths) != 1 or -1 in lengths:
            raise WmbenchError(f"{source}: [sweep.{axis}] fields must be lists of equal length")
        for i in range(len(table[axis])):
            over: dict[str, Any] = {k: _coerce(f"sweep.{axis}", k, v[i])
                                    for k, v in table.items()}
            name = f"{axis}={_fmt(over[axis])}"
            define(name, f"[sweep.{axis}] value {i + 1}",
                   Condition(name=name, **{**nominal, **over}))

    for name, table in (raw.get("condition") or {}).items():
        if not isinstance(table, dict):
            raise WmbenchError(f"{source}: [condition.{name}] must be a table")
        over = {k: _coerce(name, k, v) for k, v in table.items()}
        canon = _canonical_sweep_name(name)
        if canon is not None and canon != name and canon in conds:
            raise WmbenchError(f"{source}: [condition.{name}] names the same condition as "
                               f"{where[canon]} ({canon}); rename one")
        define(name, f"[condition.{name}]", Condition(name=name, **{**nominal, **over}))

    groups: dict[str, list[str]] = {}
    for gname, members in (raw.get("group") or {}).items():
        if not isinstance(members, list) or not all(isinstance(m, str) for m in members):
            raise WmbenchError(f"{source}: group {gname!r} must be a list of names")
        if gname in conds:
            raise WmbenchError(f"{source}: group {gname!r} clashes with a condition name")
        groups[gname] = members
    table = ConditionTable(conditions=conds, groups=groups, source=source)
    for gname in groups:  # fail at load time, not at first use
        table.resolve(gname)
    return table


def parse_int_list(text: str, what: str, lo: int = 1, hi: int | None = None) -> list[int]:
    """'5,20,80' -> [5, 20, 80] with a clear error for non-numbers and out-of-range values."""
    out = []
    for tok in str(text).split(","):
        tok = tok.strip()
        try:
            v = int(tok)
        except ValueError:
            raise WmbenchError(f"{what}: expected whole numbers, got {tok!r}") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            raise WmbenchError(f"{what}: {v} is out of range (must be {rng})")
        out.append(v)
    return out
