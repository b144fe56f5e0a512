"""Scenarios: everything that defines the world and the task, as data (configs/scenarios/*.toml).

A scenario fixes the time step, the actuator limits, the reference path (a family
with its parameters and the convention at its end), the commanded speed and
episode length, the controllers (the default one and every family's parameters),
the landmark map and sensing range, the cross-track and outage conventions, and
the expert / training-data distribution. ``paper`` (the default) is the authors'
world; ``closed-lap`` is this benchmark's first world (the path wraps, cross-track
to the polyline, a ring map of our own). See docs/scenarios.md.

A scenario's canonical JSON (``to_json``: everything but its description and the
file it came from) is part of every artifact key, and its name is a column of
every per-run view.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmbench.config import CONFIG_DIR, canonical_json, read_toml
from wmbench.errors import WmbenchError
from wmbench.sim.plants import DEFAULT as DEFAULT_PLANT
from wmbench.sim.plants import UNICYCLE, Plant, make_plant
from wmbench.sim.plants.unicycle import CONTROLLER_PARAMS  # noqa: F401  (re-exported)
from wmbench.vocabulary import (
    CONTROLLERS,
    CROSS_TRACK,
    OUTAGES,
    PATH_FAMILIES,
    REFERENCE_TIMINGS,
)
from wmbench.vocabulary import PATH_ENDS as ENDS

SCENARIO_DIR = CONFIG_DIR / "scenarios"
DEFAULT = "paper"
# CONTROLLER_PARAMS (the unicycle's controller families: parameter -> default) is
# imported above; every plant declares its own (``Plant.controllers``).
PATH_PARAMS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {  # required, optional
    "figure8": (("amplitude",), {"laps": 1}),
    "circle": (("radius",), {"laps": 1}),
    "ellipse": (("a", "b"), {"laps": 1}),
    "racetrack": (("straight", "radius"), {"laps": 1}),
    "waypoints": ((), {"points": None, "file": None, "closed": False, "smooth": True,
                       "speed": None}),
}
RANDOMIZED = ("sig_v", "sig_w", "slip", "gyro_bias", "sig_r", "sig_b", "dropout_len",
              "dropout_period", "n_landmarks")  # the unicycle's; a plant's: randomized()
_INT_RANDOMIZED = ("dropout_len", "dropout_period", "n_landmarks")
# A number of a scenario beyond this size is no world (and overflows squares and sums).
MAX_MAGNITUDE = 1e6
DT_MIN = 1e-4  # s: a time step below this is no control loop (1e-300 overflowed step counts)


def randomized(plant: Plant) -> tuple[str, ...]:
    """The condition axes a plant's training data randomizes (all but the sensing range,
    which the scenario fixes), in the plant's axis order (the draw order)."""
    return tuple(a for a in plant.axes.names if a != "sensor_range")


def _freeze(v: Any) -> Any:
    if isinstance(v, dict):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    if isinstance(v, list | tuple):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    if isinstance(v, tuple) and v and all(isinstance(x, tuple) and len(x) == 2
                                          and isinstance(x[0], str) for x in v):
        return {k: _thaw(x) for k, x in v}
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return v


@dataclass(frozen=True)
class Scenario:
    """One world and task (validated). Lengths m, times s, angles rad."""

    name: str
    dt: float
    steps: int  # evaluation episode length
    speed: float  # commanded speed of the evaluation task, m/s
    v_limits: tuple[float, float]
    omega_limits: tuple[float, float]
    path_family: str
    path_params: tuple  # frozen {param: value} (waypoints: points inlined)
    path_end: str  # stop | wrap: the progress index at the last sample
    controller: str  # the default controller family
    controller_params: tuple  # frozen {family: {param: value}}
    landmarks: tuple[tuple[float, float], ...]
    landmark_map: tuple  # frozen: how the map was made (explicit, or ring + its seed)
    sensor_range: float  # the sensing range validation and expert data use, m
    cross_track: str  # vertex | polyline
    outage: str  # paper | wrapped
    expert_path: tuple  # frozen {path param: [lo, hi]} randomized per expert trajectory
    expert_speed: tuple[float, float]
    expert_steps: int  # training-trajectory length
    randomization: tuple  # frozen {condition param: [lo, hi]} of the training data
    plant: Plant = UNICYCLE  # the robot ([plant]: kind and parameters)
    description: str = field(default="", compare=False)
    source: str = field(default="", compare=False)

    # -- identity ------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The scenario as JSON (its identity). Computed once; treat it as read-only."""
        return self._json

    @functools.cached_property
    def _json(self) -> dict[str, Any]:
        out = self._world_json()
        if self.plant.kind != DEFAULT_PLANT:  # a unicycle's JSON is the one it always had
            del out["limits"]  # the plant's own parameters hold its limits
            out["plant"] = self.plant.to_json()
        return out

    def _world_json(self) -> dict[str, Any]:
        return {"name": self.name, "dt": self.dt, "steps": self.steps, "speed": self.speed,
                "limits": {"v": list(self.v_limits), "omega": list(self.omega_limits)},
                "path": {"family": self.path_family, **_thaw(self.path_params),
                         "end": self.path_end},
                "controller": {"default": self.controller, **_thaw(self.controller_params)},
                "landmarks": {"points": [list(p) for p in self.landmarks],
                              "made": _thaw(self.landmark_map),
                              "sensor_range": self.sensor_range},
                "conventions": {"cross_track": self.cross_track, "outage": self.outage},
                "expert": {"path": _thaw(self.expert_path), "speed": list(self.expert_speed),
                           "steps": self.expert_steps,
                           "randomization": _thaw(self.randomization)}}

    @functools.cached_property
    def key(self) -> str:
        return hashlib.sha256(canonical_json(self.to_json()).encode()).hexdigest()[:12]

    # -- the world as arrays ---------------------------------------------------------
    @property
    def K(self) -> int:
        return len(self.landmarks)

    @functools.cached_property
    def landmark_xy(self) -> np.ndarray:
        a = np.array(self.landmarks, dtype=float).reshape(-1, 2)
        a.setflags(write=False)
        return a

    def path_values(self) -> dict[str, Any]:
        return _thaw(self.path_params)

    def path_numbers(self) -> dict[str, float]:
        """The numeric path parameters (per-run arrays in a World)."""
        return dict(self._path_numbers)

    @functools.cached_property
    def _path_numbers(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.path_values().items()
                if isinstance(v, int | float) and not isinstance(v, bool)}

    def randomization_ranges(self) -> dict[str, tuple[float, float]]:
        """The training data's condition ranges, by parameter."""
        return {k: tuple(v) for k, v in _thaw(self.randomization).items()}

    def expert_ranges(self) -> list[tuple[str, float, float]]:
        """Randomized path parameters of expert trajectories, in the family's order."""
        req, opt = PATH_PARAMS[self.path_family]
        ranges = _thaw(self.expert_path)
        return [(k, float(ranges[k][0]), float(ranges[k][1])) for k in (*req, *opt)
                if k in ranges]

    def make_path(self, n_samples: int, overrides: dict[str, np.ndarray] | None = None,
                  batch: int | None = None):
        """The reference path (B runs), the scenario's parameters with per-run overrides."""
        from wmbench.sim.reference import make_path

        params = self.path_values()
        params = {k: (np.asarray(v, dtype=float) if k == "points" else v)
                  for k, v in params.items()}
        params.update(overrides or {})
        per_run = sorted(k for k, v in params.items()
                         if k != "points" and isinstance(v, np.ndarray) and v.ndim == 1)
        if batch is not None and not per_run:
            params["batch"] = batch
        if per_run:  # one path per distinct row of per-run parameters, indexed out to runs
            rows = np.ascontiguousarray(np.stack([params[k] for k in per_run], axis=1),
                                        dtype=float)
            keys = rows.view(np.dtype((np.void, rows.shape[1] * 8))).ravel()
            _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
            if len(first) < len(keys):
                params.update({k: rows[first, i] for i, k in enumerate(per_run)})
                return make_path(self.path_family, params, n_samples,
                                 self.dt).take(inverse.ravel())
        return make_path(self.path_family, params, n_samples, self.dt)

    def controller_kwargs(self, family: str) -> dict[str, Any]:
        """The plant's make_controller keyword arguments of one family under this scenario."""
        p = dict(_thaw(self.controller_params).get(family, {}))
        return self.plant.controller_kwargs(family, p, self)

    def make_controller(self, family, path, v_cmd: np.ndarray, n_steps: int):
        """A controller of ``family`` driving this scenario's plant on ``path``: a built-in
        family's name, or a plug-in / learned controller's spec (anything with
        ``make(scenario, path, v_cmd, n_steps)``: wmbench.controllers.registry)."""
        if not isinstance(family, str):
            return family.make(self, path, v_cmd, n_steps)
        return self.plant.make_controller(family, path, v_cmd, n_steps,
                                          **self.controller_kwargs(family))

    @property
    def layout(self):
        """The plant's layout (state, control, proprioception, exteroception)."""
        return self.plant.layout

    @property
    def axes(self):
        """The condition axes of the plant (wmbench.config.AxisSet)."""
        return self.plant.axes

    @property
    def n_channels(self) -> int:
        """Exteroceptive channels (a position fix, then the landmarks)."""
        return self.plant.layout.n_channels(self.K)

    def columns(self) -> dict[str, Any]:
        return {"scenario": self.name}

    def lap_length(self) -> float:
        """Length m of one lap of the track (waypoints: the whole curve, one lap of a
        closed one; a family with ``laps``: the sampled path over its laps)."""
        if self.path_family == "waypoints":
            from wmbench.sim.reference import waypoints_length

            v = self.path_values()
            return waypoints_length(np.asarray(v["points"], dtype=float), bool(v["closed"]),
                                    bool(v["smooth"]))
        # samples k = 0..N-1 cover laps (N-1)/N laps: the chords between them (no closing
        # segment, which a path of a non-whole number of laps would make a shortcut)
        n = max(self.steps, 2000)
        path = self.make_path(n, batch=1)
        laps = float(self.path_numbers().get("laps", 1.0))
        return float(path.arc[0, -1]) / (laps * (n - 1) / n)

    def preview(self, n_steps: int | None = None) -> dict[str, Any]:
        """The track at a glance (``wmbench scenarios NAME``): one lap's length, the range
        of its curvature and the tightest turning radius, a lap's time at the commanded
        speed, and what an episode of ``n_steps`` (default: the scenario's) covers. Units
        in the names."""
        n = int(n_steps or self.steps)
        path = self.make_path(n, batch=1)
        k = path.curvature[0]
        lap = self.lap_length()
        episode_s = n * self.dt
        out = {"name": self.name, "family": self.path_family, "lap_length_m": lap,
               "curvature_min_1_m": float(k.min()), "curvature_max_1_m": float(k.max()),
               "tightest_radius_m": float(1.0 / max(np.abs(k).max(), 1e-12)),
               "speed_m_s": self.speed, "lap_time_s": lap / self.speed,
               "episode_steps": n, "episode_s": episode_s,
               "laps_per_episode": self.speed * episode_s / lap,
               "path_speed_mean_m_s": float(path.speed[0].mean()),
               "path_speed_max_m_s": float(path.speed[0].max()),
               "path_end": self.path_end, "controller": self.controller,
               "landmarks": self.K, "sensor_range_m": self.sensor_range}
        if self.path_family == "waypoints":
            driven = self.speed * self.dt * n
            out["track_driven"] = min(1.0, driven / lap)
        return out


# ---------------------------------------------------------------------------- parsing
def _num(where: str, v: Any, lo: float | None = None, hi: float | None = None,
         strict_lo: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise WmbenchError(f"{where} must be a finite number, got {v!r}")
    if abs(v) > MAX_MAGNITUDE:
        raise WmbenchError(f"{where} must be within +-{MAX_MAGNITUDE:g}, got {v!r}")
    v = float(v)
    if lo is not None and (v <= lo if strict_lo else v < lo):
        raise WmbenchError(f"{where} must be {'>' if strict_lo else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise WmbenchError(f"{where} must be <= {hi:g}, got {v:g}")
    return v


def _int(where: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise WmbenchError(f"{where} must be an integer in {lo}..{hi}, got {v!r}")
    return int(v)


def _pair(where: str, v: Any, lo: float | None = None) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise WmbenchError(f"{where} must be [low, high], got {v!r}")
    a, b = (_num(where, x, lo) for x in v)
    if a > b:
        raise WmbenchError(f"{where}: low {a:g} is above high {b:g}")
    return a, b


def _table(raw: dict, key: str, where: str) -> dict:
    t = raw.get(key, {})
    if not isinstance(t, dict):
        raise WmbenchError(f"{where}: [{key}] must be a table")
    return t


def _known(t: dict, allowed, where: str) -> None:
    extra = sorted(set(t) - set(allowed))
    if extra:
        raise WmbenchError(f"{where}: unknown field(s) {', '.join(extra)} "
                           f"(known: {', '.join(sorted(allowed))})")


def _plug_in_name(name: str) -> bool:
    """A name a scenario's controller.default may give besides the plant's families:
    ``module:Class(...)``, a ``[policy.*]`` of the models file or an entry point of
    ``wmbench.controllers`` (their code is loaded only when an episode uses them)."""
    if not name.strip() or len(name) > 4096 or not name.isprintable():
        return False
    if ":" in name.partition("(")[0]:
        return True
    from wmbench.config import find_config

    try:
        policies = read_toml(find_config("models.toml", env="WMBENCH_MODELS").path,
                             "models file").get("policy") or {}
    except WmbenchError:
        policies = {}
    if isinstance(policies, dict) and name in policies:
        return True
    import importlib.metadata

    try:
        return any(ep.name == name for ep in
                   importlib.metadata.entry_points(group="wmbench.controllers"))
    except Exception:
        return False


def _choice(where: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        raise WmbenchError(f"{where} must be one of {', '.join(allowed)}, got {v!r}")
    return v


def ring_map(n: int, radius: float, radius_sd: float, angle_sd: float, seed: int) -> np.ndarray:
    """A ring of n landmarks: angle 2 pi i / n + N(0, angle_sd^2), radius + N(0, radius_sd^2)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    i = np.arange(n)
    ang = 2 * np.pi * i / n + rng.normal(0, angle_sd, n)
    rad = radius + rng.normal(0, radius_sd, n)
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)


def parse_scenario(raw: dict[str, Any], source: str = "<scenario>",
                   base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario TOML; every defect is one WmbenchError naming the field."""
    where = source
    _known(raw, ("schema", "scenario", "plant", "limits", "path", "controller", "landmarks",
                 "conventions", "expert"), where)
    if raw.get("schema", 1) != 1:
        raise WmbenchError(f"{where}: schema must be 1, got {raw['schema']!r}")
    sc = _table(raw, "scenario", where)
    _known(sc, ("name", "description", "dt", "steps", "speed"), f"{where} [scenario]")
    name = sc.get("name")
    if not isinstance(name, str) or not name or not all(ch.isalnum() or ch in "-_." for ch in
                                                        name):
        raise WmbenchError(f"{where}: [scenario] name must be letters, digits, '-', '_' or '.'"
                           f", got {name!r}")
    dt = _num(f"{where}: dt", sc.get("dt", 0.1), 0.0, 10.0, strict_lo=True)
    if dt < DT_MIN:
        raise WmbenchError(f"{where}: dt must be >= {DT_MIN:g} s, got {dt:g}")
    steps = _int(f"{where}: steps", sc.get("steps", 220), 20, 100_000)
    speed = _num(f"{where}: speed", sc.get("speed", 1.0), 0.0, strict_lo=True)

    lim = _table(raw, "limits", where)
    plant = make_plant(_table(raw, "plant", where), lim, where, _pair, dt)
    _known(lim, plant.limits_keys, f"{where} [limits]")
    v_lim, w_lim = plant.v_limits, plant.omega_limits
    if speed > v_lim[1]:
        raise WmbenchError(f"{where}: speed {speed:g} m/s is above the actuator limit "
                           f"{v_lim[1]:g} m/s: the path is infeasible")

    path = dict(_table(raw, "path", where))
    family = _choice(f"{where}: path.family", path.pop("family", None), PATH_FAMILIES)
    end = _choice(f"{where}: path.end", path.pop("end", "stop"), ENDS)
    required, optional = PATH_PARAMS[family]
    _known(path, (*required, *optional), f"{where} [path] ({family})")
    for r in required:
        if r not in path:
            raise WmbenchError(f"{where}: path family {family} needs {r}")
    values: dict[str, Any] = {}
    if family == "waypoints":
        values = _waypoints(path, where, base_dir, speed)
    else:
        for k in (*required, *optional):
            v = path.get(k, optional.get(k))
            values[k] = _num(f"{where}: path.{k}", v, 0.0, strict_lo=True)

    ctl = dict(_table(raw, "controller", where))
    families = tuple(plant.controllers)
    default = ctl.pop("default", plant.default_controller)
    if isinstance(default, str) and default not in CONTROLLERS and _plug_in_name(default):
        # a plug-in or learned controller (module:Class(...), an entry point, a policy of
        # configs/models.toml): resolved, fingerprinted and checked when an episode uses it
        # (wmbench.controllers.registry)
        pass
    elif default not in families:
        raise WmbenchError(f"{where}: controller.default must be one of {', '.join(families)}"
                           f", a learned policy ([policy.*] of models.toml), a controller "
                           f"plug-in's name or module:Class(...), got {default!r}")
    _known(ctl, families, f"{where} [controller]")
    cparams: dict[str, dict[str, Any]] = {}
    for fam, defaults in plant.controllers.items():
        given = ctl.get(fam, {})
        if not isinstance(given, dict):
            raise WmbenchError(f"{where}: [controller.{fam}] must be a table")
        _known(given, defaults, f"{where} [controller.{fam}]")
        p = {**defaults, **given}
        for k, v in p.items():
            w = f"{where}: controller.{fam}.{k}"
            if k == "timing":
                p[k] = _choice(w, v, REFERENCE_TIMINGS)
            elif k == "gains":
                if not isinstance(v, list) or len(v) != 3:
                    raise WmbenchError(f"{w} must be [Kx, Ky, Kth]")
                p[k] = [_num(w, x, 0.0) for x in v]
            elif k == "window":
                p[k] = _int(w, v, 1, 10_000)
            elif k in ("softening", "kd", "k_rate"):
                p[k] = _num(w, v, 0.0)
            else:
                p[k] = _num(w, v, 0.0, strict_lo=True)
        cparams[fam] = p

    lm = dict(_table(raw, "landmarks", where))
    sensor_range = _num(f"{where}: landmarks.sensor_range", lm.pop("sensor_range", 6.0), 0.0,
                        strict_lo=True)
    kind = lm.pop("map", "explicit")
    if kind == "explicit":
        _known(lm, ("points",), f"{where} [landmarks] (explicit)")
        pts = lm.get("points")
        if not isinstance(pts, list) or not pts or not all(
                isinstance(p, list) and len(p) == 2 for p in pts):
            raise WmbenchError(f"{where}: landmarks.points must be a non-empty list of [x, y]")
        points = tuple((_num(f"{where}: landmarks.points", p[0]),
                        _num(f"{where}: landmarks.points", p[1])) for p in pts)
        made: dict[str, Any] = {"map": "explicit"}
    elif kind == "ring":
        ring = {"n": 8, "radius": 5.0, "radius_sd": 0.4, "angle_sd": 0.15, "seed": 0, **lm}
        _known(ring, ("n", "radius", "radius_sd", "angle_sd", "seed"), f"{where} [landmarks]")
        n = _int(f"{where}: landmarks.n", ring["n"], 1, 64)
        seed = _int(f"{where}: landmarks.seed", ring["seed"], 0, 2**63 - 1)
        radius = _num(f"{where}: landmarks.radius", ring["radius"], 0.0, strict_lo=True)
        rsd = _num(f"{where}: landmarks.radius_sd", ring["radius_sd"], 0.0)
        asd = _num(f"{where}: landmarks.angle_sd", ring["angle_sd"], 0.0)
        points = tuple((float(x), float(y)) for x, y in ring_map(n, radius, rsd, asd, seed))
        made = {"map": "ring", "n": n, "radius": radius, "radius_sd": rsd, "angle_sd": asd,
                "seed": seed}
    else:
        raise WmbenchError(f"{where}: landmarks.map must be explicit or ring, got {kind!r}")

    conv = _table(raw, "conventions", where)
    _known(conv, ("cross_track", "outage"), f"{where} [conventions]")
    cross = _choice(f"{where}: conventions.cross_track", conv.get("cross_track", "vertex"),
                    CROSS_TRACK)
    outage = _choice(f"{where}: conventions.outage", conv.get("outage", "paper"), OUTAGES)

    ex = dict(_table(raw, "expert", where))
    _known(ex, ("path", "speed", "steps", "randomization"), f"{where} [expert]")
    ex_path = ex.get("path", {})
    if not isinstance(ex_path, dict):
        raise WmbenchError(f"{where}: [expert.path] must be a table of [low, high] ranges")
    numeric = [k for k in (*required, *optional) if family != "waypoints" or k == "speed"]
    _known(ex_path, numeric, f"{where} [expert.path]")
    expert_path = {k: list(_pair(f"{where}: expert.path.{k}", v, 0.0))
                   for k, v in ex_path.items()}
    for k, (lo, _) in expert_path.items():
        if lo <= 0:
            raise WmbenchError(f"{where}: expert.path.{k} must stay > 0")
    ex_speed = _pair(f"{where}: expert.speed", ex.get("speed", [speed, speed]), 0.0)
    if ex_speed[0] <= 0 or ex_speed[1] > v_lim[1]:
        raise WmbenchError(f"{where}: expert.speed must be within (0, {v_lim[1]:g}] m/s")
    ex_steps = _int(f"{where}: expert.steps", ex.get("steps", 200), 20, 100_000)
    rnd = ex.get("randomization", {})
    if not isinstance(rnd, dict):
        raise WmbenchError(f"{where}: [expert.randomization] must be a table")
    rand_axes = randomized(plant)
    extra = sorted(set(rnd) - set(rand_axes))
    if extra and plant.kind != DEFAULT_PLANT:
        raise WmbenchError(f"{where} [expert.randomization]: {plant.axes.lacks(extra[0])}")
    _known(rnd, rand_axes, f"{where} [expert.randomization]")
    randomization = {k: list(_pair(f"{where}: expert.randomization.{k}", v))
                     for k, v in rnd.items()}
    missing = [k for k in rand_axes if k not in randomization]
    if missing:
        raise WmbenchError(f"{where}: [expert.randomization] lacks {', '.join(missing)}")
    from wmbench.config import check_outage, check_param

    for k, (lo, hi) in randomization.items():  # the conditions file's rule, on both bounds
        integer = plant.axes.by_name[k].integer
        for v in (lo, hi):
            check_param(k, int(v) if integer and v == int(v) else v,
                        f"{where}: expert.randomization", plant.axes)
    if "dropout_len" in randomization and "dropout_period" in randomization:
        check_outage(randomization["dropout_len"][1], randomization["dropout_period"][0],
                     f"{where}: expert.randomization (the longest outage in the shortest "
                     "period)")
    nl = randomization["n_landmarks"]
    if nl[1] > len(points) or nl[0] < 0:
        raise WmbenchError(f"{where}: expert.randomization.n_landmarks must stay within "
                           f"0..{len(points)} (the map has {len(points)} landmarks)")

    s = Scenario(
        name=name, dt=dt, steps=steps, speed=speed, v_limits=v_lim, omega_limits=w_lim,
        path_family=family, path_params=_freeze(values), path_end=end, controller=default,
        controller_params=_freeze(cparams), landmarks=points, landmark_map=_freeze(made),
        sensor_range=sensor_range, cross_track=cross, outage=outage,
        expert_path=_freeze(expert_path), expert_speed=ex_speed, expert_steps=ex_steps,
        randomization=_freeze(randomization), plant=plant,
        description=str(sc.get("description", "")), source=source)
    check_feasible(s)
    return s


def _waypoints(path: dict, where: str, base_dir: Path | None, speed: float
               ) -> dict[str, Any]:
    from wmbench.sim.reference import waypoints_from_csv

    if ("points" in path) == ("file" in path):
        raise WmbenchError(f"{where}: a waypoints path needs exactly one of points or file")
    if "file" in path:
        f = Path(str(path["file"]))
        if not f.is_absolute() and base_dir is not None:
            f = base_dir / f
        try:
            pts = waypoints_from_csv(f)
        except (OSError, ValueError) as e:
            raise WmbenchError(f"{where}: waypoints file {f}: {e}") from None
    else:
        pts = path["points"]
        if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) == 2
                                                for p in pts):
            raise WmbenchError(f"{where}: path.points must be a list of [x, y]")
        pts = np.array([[_num(f"{where}: path.points", x) for x in p] for p in pts])
    closed = path.get("closed", False)
    smooth = path.get("smooth", True)
    for k, v in (("closed", closed), ("smooth", smooth)):
        if not isinstance(v, bool):
            raise WmbenchError(f"{where}: path.{k} must be true or false")
    return {"points": [[float(x), float(y)] for x, y in np.asarray(pts)], "closed": closed,
            "smooth": smooth,
            "speed": _num(f"{where}: path.speed", path.get("speed", speed), 0.0, strict_lo=True)}


def check_feasible(s: Scenario) -> None:
    """Reject worlds no controller could track or sense (the plant's checks: the path's
    speed and turns against its limits, the map against the sensing range): one clear
    line each."""
    where = s.source or s.name
    try:
        path = s.make_path(s.steps, batch=1)
    except ValueError as e:
        raise WmbenchError(f"{where}: path: {e}") from None
    s.plant.check_feasible(s, path)
    if s.path_family == "waypoints":
        _check_lap(s, where)


def _check_lap(s: Scenario, where: str) -> None:
    """A waypoint track longer than the episode drives would be cut where the episode ends
    (the path's samples follow the track at the commanded speed): say so, with the fix.
    Two samples of slack (2 speed dt): a track within that is driven to its end."""
    lap = s.lap_length()
    step = s.speed * s.dt
    driven = step * s.steps
    if driven >= lap - 2 * step:
        return
    need = math.ceil(lap / step)
    what = "one lap of the closed track" if s.path_values().get("closed") else "the track"
    raise WmbenchError(
        f"{where}: {what} is {lap:.1f} m ({lap / s.speed:.1f} s at {s.speed:g} m/s), but the "
        f"{s.steps}-step episode lasts {s.steps * s.dt:g} s and drives {driven:.1f} m: the path "
        f"would be cut at {100 * driven / lap:.0f}% of it; set [scenario] steps to {need} or "
        f"more (or speed to {lap / (s.steps * s.dt):.3g} m/s)")


# ---------------------------------------------------------------------------- loading
def scenario_dirs() -> list[Path]:
    """Folders searched for scenarios by name, first match wins: $WMBENCH_SCENARIOS, then
    ``scenarios/`` of each config folder (wmbench.config.config_dirs: $WMBENCH_CONFIGS,
    ./configs, the package's defaults). Read at call time."""
    from wmbench import environment
    from wmbench.config import config_dirs

    env = environment.get(environment.SCENARIOS)
    out = [Path(env).absolute()] if env else []
    out += [d / "scenarios" for d, _ in config_dirs() if (d / "scenarios").is_dir()]
    return list(dict.fromkeys(out)) or [SCENARIO_DIR]


def scenario_file(name: str) -> Path | None:
    """``NAME.toml`` in the first scenario folder that has it."""
    for d in scenario_dirs():
        if (d / f"{name}.toml").is_file():
            return d / f"{name}.toml"
    return None


def is_named(sc: Scenario) -> bool:
    """True when ``sc`` was loaded from a scenario folder (so its name finds it again)."""
    if not sc.source:
        return False
    found = scenario_file(sc.name)
    return found is not None and str(found.resolve()) == sc.source


@functools.lru_cache(maxsize=64)
def _load_file(path: str, mtime_ns: int) -> Scenario:
    p = Path(path)
    return parse_scenario(read_toml(p, "scenario"), source=str(p), base_dir=p.parent)


def load_scenario(spec: str | Path | None = None) -> Scenario:
    """A scenario by name (configs/scenarios/NAME.toml) or by path to a TOML file."""
    spec = DEFAULT if spec is None else spec
    text = str(spec)
    p = Path(text)
    if not (text.endswith(".toml") or os.sep in text or p.is_file()):
        found = scenario_file(text)
        if found is None:
            from wmbench.errors import did_you_mean

            names = scenario_names()
            raise WmbenchError(f"unknown scenario {text!r}{did_you_mean(text, names)}; known: "
                               f"{', '.join(names)} (or give a path to a TOML file)")
        p = found
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        raise WmbenchError(f"scenario file not found: {p}") from None
    return _load_file(str(p.resolve()), mtime)


def scenario_names() -> list[str]:
    """Names of every scenario in :func:`scenario_dirs` (a name found twice: the first)."""
    return sorted({f.stem for d in scenario_dirs() if d.is_dir() for f in d.glob("*.toml")})
