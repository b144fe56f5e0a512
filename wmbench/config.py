"""Validated, frozen configuration objects loaded from TOML (conditions, episodes).

Every config serializes to canonical JSON; that JSON (plus upstream artifact keys
and a schema version) is what an artifact key hashes.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass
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
class Axis:
    """One condition axis a plant understands: its name, whether it is an integer, its
    admissible range and unit (units SI, angles rad). ``lo_open``/``hi_open``: the bound
    itself is excluded."""

    name: str
    integer: bool = False
    lo: float | None = 0.0
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    doc: str = ""

    def rule(self) -> str:
        """What a value of this axis must be (``must be >= 0``, ``must be in (0, 2]``)."""
        lo, hi = self.lo, self.hi
        if lo is not None and hi is None:
            return f"must be {'>' if self.lo_open else '>='} {lo:g}"
        if self.integer and lo is not None and hi is not None:
            return f"must be in {lo:g}..{hi:g}"
        a = "-inf" if lo is None else f"{lo:g}"
        b = "inf" if hi is None else f"{hi:g}"
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        return (f"must be in {'(' if self.lo_open or lo is None else '['}{a}, {b}"
                f"{')' if self.hi_open or hi is None else ']'}{unit}")

    def why(self, v: Any) -> str | None:
        """None if ``v`` is admissible (a finite number, an integer for an integer axis,
        within the range), else what the value must be."""
        lo, hi = self.lo, self.hi
        ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) \
            and (not self.integer or float(v) == int(v)) \
            and (lo is None or (v > lo if self.lo_open else v >= lo)) \
            and (hi is None or (v < hi if self.hi_open else v <= hi))
        if ok:
            return None
        return self.rule() + (" (an integer)" if self.integer else "")


@dataclass(frozen=True)
class AxisSet:
    """The condition axes of one plant layout (``wmbench.sim.plants``), in file order: what a
    conditions file may set, what an observer is told (``told``: the nominal noise levels an
    observer's noise model may read) and the conditions file a plant reads by default."""

    plant: str
    axes: tuple[Axis, ...]
    told: tuple[str, ...]
    conditions_file: str = "conditions.toml"

    @functools.cached_property
    def by_name(self) -> dict[str, Axis]:
        return {a.name: a for a in self.axes}

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.axes]

    def lacks(self, axis: str) -> str:
        """The error text for an axis this plant does not have."""
        return (f"the {self.plant} plant has no condition axis {axis!r} "
                f"(its axes: {', '.join(self.names)})")


# The landmark sensor's axes, the same on every plant that carries it (they close each
# plant's axis set, in this order).
LANDMARK_AXES: tuple[Axis, ...] = (
    Axis("sig_r", unit="m", doc="landmark range noise"),
    Axis("sig_b", unit="rad", doc="landmark bearing noise"),
    Axis("dropout_len", integer=True, doc="sensing outage length, steps"),
    Axis("dropout_period", integer=True, lo=1, doc="sensing outage period, steps"),
    Axis("n_landmarks", integer=True, lo=0, hi=N_LANDMARKS_MAX, doc="active landmarks"),
    Axis("sensor_range", lo=0.0, lo_open=True, unit="m", doc="landmark sensing range"),
)

UNICYCLE_AXES = AxisSet("unicycle", (
    Axis("sig_v", unit="m/s", doc="odometry speed noise"),
    Axis("sig_w", unit="rad/s", doc="odometry yaw-rate noise"),
    Axis("slip", lo=0.0, hi=2.0, lo_open=True, doc="odometry speed scale (wheel slip)"),
    Axis("gyro_bias", lo=-3.0, hi=3.0, unit="rad/s", doc="odometry yaw-rate bias"),
    *LANDMARK_AXES,
), told=("sig_v", "sig_w", "sig_r", "sig_b"))


class Condition:
    """One sensing/odometry condition (docs/study.md: World; Conditions): a name, the plant
    layout it is for and a value per condition axis of that plant (units SI, angles rad).
    Axis values read as attributes (``c.sig_r``). Frozen; equal conditions hash equal.

    ``Condition(name="nominal", sig_v=..., ...)`` builds a unicycle condition (every axis
    of ``UNICYCLE_AXES`` needed); ``axes=`` another plant's axis set. Its JSON (part of
    every artifact key) is the name and the values, plus the plant when it is not the
    unicycle (so a unicycle condition's JSON is the one it always had).
    """

    __slots__ = ("name", "axes", "_values")

    def __init__(self, name: str, axes: AxisSet | None = None, **values: Any) -> None:
        axes = axes or UNICYCLE_AXES
        if not isinstance(name, str) or printable_name(name) != name:
            raise WmbenchError(f"condition {name!r}: a name must be printable text "
                               "(no control characters)")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "axes", axes)
        missing = [a for a in axes.names if a not in values]
        extra = [a for a in values if a not in axes.by_name]
        if extra:
            raise WmbenchError(f"condition {name!r}: {axes.lacks(extra[0])}")
        if missing:
            raise WmbenchError(f"condition {name!r}: lacks {', '.join(missing)}")
        object.__setattr__(self, "_values", tuple((a, values[a]) for a in axes.names))
        for a in axes.axes:
            check_param(a.name, values[a.name], f"condition {name!r}", axes)
        vals = dict(self._values)
        if "dropout_len" in vals and "dropout_period" in vals:
            check_outage(vals["dropout_len"], vals["dropout_period"], f"condition {name!r}")

    def __getattr__(self, item: str) -> Any:
        for k, v in object.__getattribute__(self, "_values"):
            if k == item:
                return v
        raise AttributeError(item)

    def __setattr__(self, key, value):
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {key!r}")

    def __reduce__(self):
        return (_rebuild_condition, (self.name, self.axes, dict(self._values)))

    def _ident(self):
        return (self.name, self.axes.plant, self._values)

    def __eq__(self, other) -> bool:
        return isinstance(other, Condition) and self._ident() == other._ident()

    def __hash__(self) -> int:
        return hash(self._ident())

    def __repr__(self) -> str:
        plant = "" if self.axes.plant == "unicycle" else f", plant={self.axes.plant!r}"
        vals = ", ".join(f"{k}={v!r}" for k, v in self._values)
        return f"Condition(name={self.name!r}{plant}, {vals})"

    @property
    def plant(self) -> str:
        """The plant layout this condition is for."""
        return self.axes.plant

    def replace(self, **changes: Any) -> Condition:
        """A copy with some fields changed (``name`` or axis values), validated anew."""
        name = changes.pop("name", self.name)
        return Condition(name, self.axes, **{**dict(self._values), **changes})

    __replace__ = replace  # copy.replace (Python 3.13)

    def params(self) -> dict[str, Any]:
        """The numeric parameters (everything but the name), in axis order."""
        return dict(self._values)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, **dict(self._values)}
        if self.axes.plant != "unicycle":
            out["plant"] = self.axes.plant
        return out

    def check_episode(self, n_steps: int) -> None:
        """Reject an outage that would swallow the whole episode."""
        ln = dict(self._values).get("dropout_len", 0)
        if ln >= n_steps:
            raise WmbenchError(
                f"condition {self.name!r}: dropout_len ({ln}) must be shorter "
                f"than the episode ({n_steps} steps)"
            )


def _rebuild_condition(name: str, axes: AxisSet, values: dict[str, Any]) -> Condition:
    return Condition(name, axes, **values)


# The one rule per condition axis (``Axis.why``), for a condition of the conditions file and
# for each bound of a scenario's training-data randomization (wmbench.scenario): the same
# field is accepted or refused the same way wherever it is written.
def check_param(field: str, v: Any, where: str, axes: AxisSet | None = None) -> None:
    """WmbenchError (``where: field must be ..., got v``) unless ``v`` is a valid value of
    the condition axis ``field`` of ``axes`` (default the unicycle's): a finite number, an
    integer for the integer ones, within the axis's range."""
    why = (axes or UNICYCLE_AXES).by_name[field].why(v)
    if why is not None:
        raise WmbenchError(f"{where}: {field} {why}, got {v}")


def check_outage(length: float, period: float, where: str) -> None:
    """An outage of ``length`` steps fits its ``period`` (with a step to measure)."""
    if period < length + 1:
        raise WmbenchError(f"{where}: dropout_period must be >= dropout_len + 1 "
                           f"({length + 1}), got {period}")


def printable_name(text: str) -> str:
    """``text`` without control characters (a name is shown on terminals)."""
    return "".join(ch for ch in text if ch.isprintable())


def _coerce(name: str, field: str, value: Any, axes: AxisSet | None = None) -> float | int:
    axes = axes or UNICYCLE_AXES
    if field not in axes.by_name:
        if axes is UNICYCLE_AXES:
            raise WmbenchError(f"condition {name!r}: unknown field {field!r} "
                               f"(known: {', '.join(axes.names)})")
        raise WmbenchError(f"condition {name!r}: {axes.lacks(field)}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WmbenchError(f"condition {name!r}: {field} must be a number, got {value!r}")
    if axes.by_name[field].integer:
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
    axes: AxisSet = UNICYCLE_AXES  # the plant layout the file is for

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
        axis = item.split("=")[0].strip()
        if canon is not None and axis not in self.axes.by_name:
            raise WmbenchError(f"unknown condition {item!r}: {self.axes.lacks(axis)}")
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


def load_conditions(path: str | Path | None = None, axes: AxisSet | None = None
                    ) -> ConditionTable:
    """Parse and validate a conditions TOML file for a plant layout's axes (default: the
    unicycle's; the file: ``axes.conditions_file``, conditions.toml for the unicycle, found
    by :func:`find_config`)."""
    axes = axes or UNICYCLE_AXES
    path = Path(path) if path is not None else find_config(axes.conditions_file).path
    return parse_conditions(read_toml(path, "conditions"), source=str(path), axes=axes)


def parse_conditions(raw: dict[str, Any], source: str = "<conditions>",
                     axes: AxisSet | None = None) -> ConditionTable:
    """Build a ConditionTable from the parsed TOML mapping (``axes``: the plant layout's
    condition axes, default the unicycle's). A file for another plant says so with a
    top-level ``plant = "NAME"``; a unicycle file names none."""
    axes = axes or UNICYCLE_AXES
    plant = raw.get("plant", "unicycle")
    if plant != axes.plant:
        raise WmbenchError(f"{source}: the conditions are for plant {plant!r}, the scenario's "
                           f"plant is {axes.plant!r} (give its conditions file, e.g. "
                           f"{axes.conditions_file})")
    if not isinstance(raw.get("nominal"), dict):
        raise WmbenchError(f"{source}: missing [nominal] table")
    # field -> value, each of its field's type (int or float, see _coerce)
    nominal: dict[str, Any] = {k: _coerce("nominal", k, v, axes)
                               for k, v in raw["nominal"].items()}
    missing = [f for f in axes.names if f not in nominal]
    if missing:
        raise WmbenchError(f"{source}: [nominal] lacks {', '.join(missing)}")
    conds: dict[str, Condition] = {"nominal": Condition("nominal", axes, **nominal)}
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
            over: dict[str, Any] = {k: _coerce(f"sweep.{axis}", k, v[i], axes)
                                    for k, v in table.items()}
            name = f"{axis}={_fmt(over[axis])}"
            define(name, f"[sweep.{axis}] value {i + 1}",
                   Condition(name, axes, **{**nominal, **over}))

    for name, table in (raw.get("condition") or {}).items():
        if not isinstance(table, dict):
            raise WmbenchError(f"{source}: [condition.{name}] must be a table")
        over = {k: _coerce(name, k, v, axes) for k, v in table.items()}
        canon = _canonical_sweep_name(name)
        if canon is not None and canon != name and canon in conds:
            raise WmbenchError(f"{source}: [condition.{name}] names the same condition as "
                               f"{where[canon]} ({canon}); rename one")
        define(name, f"[condition.{name}]", Condition(name, axes, **{**nominal, **over}))

    groups: dict[str, list[str]] = {}
    for gname, members in (raw.get("group") or {}).items():
        if not isinstance(members, list) or not all(isinstance(m, str) for m in members):
            raise WmbenchError(f"{source}: group {gname!r} must be a list of names")
        if gname in conds:
            raise WmbenchError(f"{source}: group {gname!r} clashes with a condition name")
        groups[gname] = members
    table = ConditionTable(conditions=conds, groups=groups, source=source, axes=axes)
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
