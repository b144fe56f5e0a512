"""Scenario files: the bundled worlds, the format's defaults and validation, feasibility.

The library pieces a scenario is made of are tested on their own: path families
(closure, continuity, analytic heading and curvature against finite differences) in
tests/sim/test_paths.py, controllers on every family with their per-family tracking
bounds in tests/sim/test_controllers.py, the authors' conventions and the first world's
numbers in tests/test_paper_conventions.py. Here: the scenario files themselves.
"""

import copy
import itertools
from pathlib import Path

import numpy as np
import pytest

from wmbench.config import CONFIG_DIR, load_conditions, read_toml
from wmbench.errors import WmbenchError
from wmbench.protocols.metrics import path_cross_track
from wmbench.scenario import (
    CONTROLLER_PARAMS,
    load_scenario,
    parse_scenario,
    ring_map,
    scenario_names,
)
from wmbench.sim.controllers import make_controller
from wmbench.sim.geometry import clip_controls, unicycle_step
from wmbench.sim.noise import draw_world
from wmbench.sim.reference import start_pose, waypoints_from_csv

BUNDLED = ("closed-lap", "figure8-fast", "paper", "paper-kanayama", "racetrack")
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "kidney.toml"
PAPER_RAW = read_toml(CONFIG_DIR / "scenarios" / "paper.toml", "scenario")


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _differs(a, b):
    fa, fb = _flat(a.to_json()), _flat(b.to_json())
    return sorted(k for k in fa.keys() | fb.keys() if fa.get(k) != fb.get(k))


# ------------------------------------------------------------------ the bundled worlds
def test_bundled_scenarios_are_listed_with_a_one_line_description():
    assert set(BUNDLED) <= set(scenario_names())
    for name in scenario_names():
        sc = load_scenario(name)
        assert sc.name == name  # the file's stem is its name
        assert sc.description and "\n" not in sc.description and len(sc.description) <= 120
    assert len({load_scenario(n).key for n in scenario_names()}) == len(scenario_names())


def test_new_scenarios_change_only_what_they_are_about():
    """Each generalization scenario is the paper's world but for what it varies."""
    paper = load_scenario("paper")
    assert _differs(paper, load_scenario("paper-kanayama")) == ["controller.default", "name"]
    assert _differs(paper, load_scenario("racetrack")) == [
        "expert.path.amplitude", "expert.path.radius", "expert.path.straight", "name",
        "path.amplitude", "path.family", "path.laps", "path.radius", "path.straight"]
    assert _differs(paper, load_scenario("figure8-fast")) == [
        "conventions.cross_track", "expert.path.amplitude", "expert.speed", "name",
        "path.laps", "speed"]
    k = load_scenario("paper-kanayama")
    assert k.controller == "kanayama" and k.controller_kwargs("kanayama")["timing"] == "path"


@pytest.mark.parametrize("name, speed", [("racetrack", 1.0), ("figure8-fast", 1.6)])
def test_new_paths_move_at_about_the_commanded_speed(name, speed):
    """Their paths are timed so the robot tracks them the whole episode (no circling at
    the end, unlike `paper`, whose path runs at 0.83 m/s against 1 m/s)."""
    sc = load_scenario(name)
    path = sc.make_path(sc.steps, batch=1)
    assert sc.speed == speed
    assert abs(path.speed.mean() / speed - 1) < 0.05
    assert path.speed.max() <= sc.v_limits[1]


@pytest.mark.parametrize("name", BUNDLED)
def test_expert_ranges_stay_within_the_actuator_limits(name):
    """Every corner of the expert's path and speed ranges is trackable: the tightest bend
    at the fastest expert speed needs no more than the turn-rate limit."""
    sc = load_scenario(name)
    ranges = sc.expert_ranges()
    v_hi = sc.expert_speed[1]
    assert v_hi <= sc.v_limits[1]
    need = []
    for corner in itertools.product(*[(lo, hi) for _, lo, hi in ranges]):
        over = {k: np.array([v]) for (k, _, _), v in zip(ranges, corner, strict=True)}
        path = sc.make_path(sc.expert_steps, overrides=over or None, batch=1)
        need.append(np.abs(path.curvature).max() * v_hi)
    assert max(need) <= min(-sc.omega_limits[0], sc.omega_limits[1])
    if name == "figure8-fast":
        assert max(need) > 0.95 * sc.omega_limits[1]  # close to its limit, as designed


# The default controller of each bundled scenario on the TRUE pose (noise-free unicycle, the
# scenario's limits, speed, conventions and cross-track definition): max cross-track (m)
# over the episode, measured: closed-lap 0.078, figure8-fast 0.090, paper-kanayama 0.028,
# racetrack 0.070, paper 0.089 until the robot reaches the path's end at step 173 (then it
# circles the final point: 1.47 m, the authors' convention). Bounds: measured x 1.25, at
# least + 0.02 m.
TRACKING = {"closed-lap": 0.10, "figure8-fast": 0.12, "paper-kanayama": 0.05,
            "racetrack": 0.09, "paper": 0.12}


@pytest.mark.parametrize("name", BUNDLED)
def test_default_controller_tracks_its_path_with_the_true_pose(name):
    sc = load_scenario(name)
    path = sc.make_path(sc.steps, batch=1)
    ctrl = make_controller(sc.controller, path, np.array([sc.speed]), sc.steps,
                           **sc.controller_kwargs(sc.controller))
    st, s = ctrl.init(1), start_pose(path)
    xs, idx = [], []
    for k in range(sc.steps):
        xs.append(s)
        st, u = ctrl.act(st, s, k)
        u = clip_controls(u, sc.v_limits, sc.omega_limits)
        idx.append(int(st["idx"][0]) if "idx" in st else k)
        s = unicycle_step(s, u[:, 0], u[:, 1], sc.dt)
    ct = path_cross_track(path, np.stack(xs, 1)[..., :2], sc.cross_track)[0]
    if name == "paper":
        arrived = int(np.argmax(np.array(idx) >= path.n - 1))
        assert 160 < arrived < 190 and ct[arrived:].max() > 1.0
        ct = ct[:arrived]
    assert ct.max() <= TRACKING[name]


# ------------------------------------------------------------------ format and defaults
MINIMAL = {
    "scenario": {"name": "mini"},
    "path": {"family": "circle", "radius": 2.0},
    "landmarks": {"points": [[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0]]},
    "expert": {"randomization": {k: [lo, hi] for k, (lo, hi) in {
        "sig_v": (0.02, 0.05), "sig_w": (0.02, 0.05), "slip": (0.82, 1.0),
        "gyro_bias": (-0.15, 0.15), "sig_r": (0.05, 0.35), "sig_b": (0.03, 0.18),
        "dropout_len": (6, 27), "dropout_period": (30, 69), "n_landmarks": (0, 3)}.items()}},
}


def test_defaults_of_every_optional_field():
    """The defaults docs/scenarios.md lists."""
    sc = parse_scenario(copy.deepcopy(MINIMAL))
    assert (sc.dt, sc.steps, sc.speed) == (0.1, 220, 1.0)
    assert (sc.v_limits, sc.omega_limits) == ((0.0, 2.5), (-3.0, 3.0))
    assert sc.path_values() == {"radius": 2.0, "laps": 1.0} and sc.path_end == "stop"
    assert sc.controller == "pure_pursuit"
    assert sc.to_json()["controller"] == {"default": "pure_pursuit", **CONTROLLER_PARAMS}
    assert CONTROLLER_PARAMS == {
        "pure_pursuit": {"lookahead": 0.8},
        "pure_pursuit_time": {"lookahead": 0.8, "timing": "path"},
        "kanayama": {"gains": [1.5, 6.0, 3.0], "timing": "path"},
        "stanley": {"gain": 4.0, "softening": 0.5, "wheelbase": 0.25, "max_steer": 1.2,
                    "window": 20}}
    assert (sc.sensor_range, sc.cross_track, sc.outage) == (6.0, "vertex", "paper")
    assert sc.landmark_map == (("map", "explicit"),) and sc.K == 3
    assert (sc.expert_speed, sc.expert_steps, sc.expert_ranges()) == ((1.0, 1.0), 200, [])
    assert sc.description == "" and sc.columns() == {"scenario": "mini"}


def test_key_hashes_the_content_not_the_description():
    a = parse_scenario(copy.deepcopy(MINIMAL))
    raw = copy.deepcopy(MINIMAL)
    raw["scenario"]["description"] = "another text"
    assert parse_scenario(raw, source="elsewhere.toml").key == a.key
    raw["path"]["radius"] = 2.5
    assert parse_scenario(raw).key != a.key


def test_ring_map_and_explicit_points():
    raw = copy.deepcopy(MINIMAL)
    raw["landmarks"] = {"map": "ring", "n": 5, "radius": 4.0, "seed": 3}
    sc = parse_scenario(raw)
    assert np.array_equal(sc.landmark_xy, ring_map(5, 4.0, 0.4, 0.15, 3))
    assert dict(sc.landmark_map) == {"map": "ring", "n": 5, "radius": 4.0, "radius_sd": 0.4,
                                     "angle_sd": 0.15, "seed": 3}
    # the first world's literal map is this ring draw
    closed = load_scenario("closed-lap")
    assert np.allclose(closed.landmark_xy, ring_map(8, 5.0, 0.4, 0.15, 20261213), atol=1e-12)


def test_waypoints_from_a_file_next_to_the_scenario(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # the CSV is found relative to the TOML, not the cwd
    sc = load_scenario(str(EXAMPLE))
    pts = waypoints_from_csv(EXAMPLE.parent / "kidney.csv")
    assert sc.name == "kidney" and sc.path_family == "waypoints"
    assert np.array_equal(np.array(sc.path_values()["points"]), pts)
    raw = read_toml(EXAMPLE, "scenario")
    del raw["path"]["file"]
    raw["path"]["points"] = pts.tolist()
    assert parse_scenario(raw).key == sc.key  # inline points: the same world


def test_a_world_without_randomized_path_parameters_draws_its_expert_runs():
    """No [expert.path] (the waypoints example): the replay trajectories keep the path and
    still draw their speed."""
    sc = load_scenario(str(EXAMPLE))
    assert sc.expert_ranges() == []
    conds = load_conditions().resolve("nominal") * 3
    w = draw_world(conds, [0, 1, 2], "replay", 50, True, sc)
    assert set(w.path) == {"speed"} and (w.path["speed"] == 1.0).all()
    assert ((w.v_cmd >= 0.9) & (w.v_cmd <= 1.2)).all() and len(set(w.v_cmd)) == 3


# ------------------------------------------------------------------ validation
def _raw(**edits):
    raw = copy.deepcopy(PAPER_RAW)
    for dotted, v in edits.items():
        *parents, leaf = dotted.split("__")
        t = raw
        for p in parents:
            t = t.setdefault(p, {})
        if v is None:
            t.pop(leaf, None)
        else:
            t[leaf] = v
    return raw


@pytest.mark.parametrize("edits, match", [
    ({"schema": 2}, "schema must be 1"),
    ({"world": {}}, r"unknown field\(s\) world"),
    ({"scenario__name": "a b"}, "name must be letters"),
    ({"scenario__dt": -0.1}, "dt must be > 0, got -0.1"),
    ({"scenario__dt": 0}, "dt must be > 0"),
    ({"scenario__steps": 10}, "steps must be an integer in 20"),
    ({"scenario__speed": 3.0}, "speed 3 m/s is above the actuator limit 2.5 m/s"),
    ({"limits__omega": [0.0, 3.0]}, "turning both ways"),
    ({"limits__v": [1.0, 0.5]}, "low 1 is above high 0.5"),
    ({"path__family": "spiral"}, "path.family must be one of figure8, circle"),
    ({"path__radius": 1.0}, r"unknown field\(s\) radius"),
    ({"path__family": "racetrack", "path__amplitude": None, "path__straight": 3.0},
     "racetrack needs radius"),
    ({"path__amplitude": -3.0}, "path.amplitude must be > 0"),
    ({"path__end": "loop"}, "path.end must be one of wrap, stop"),
    ({"path__family": "waypoints", "path__amplitude": None, "path__laps": None},
     "needs exactly one of points or file"),
    ({"path__family": "waypoints", "path__amplitude": None, "path__laps": None,
      "path__file": "nowhere.csv"}, "waypoints file .*nowhere.csv"),
    ({"controller__default": "mpc"}, "controller.default must be one of"),
    ({"controller__kanayama__gains": [1.0, 2.0]}, "gains must be"),
    ({"controller__pure_pursuit_time__timing": "clock"}, "timing must be one of speed, path"),
    ({"controller__stanley__wheel": 1.0}, r"unknown field\(s\) wheel"),
    ({"landmarks__map": "grid"}, "landmarks.map must be explicit or ring"),
    ({"landmarks__points": []}, "non-empty list"),
    ({"landmarks__points": [[6.0, 6.0], [-6.0, 6.0]]}, "n_landmarks must stay within 0..2"),
    ({"landmarks__points": [[40.0, 0.0]] * 8}, "no landmark is within the sensing range"),
    ({"conventions__cross_track": "exact"}, "cross_track must be one of polyline, vertex"),
    ({"conventions__outage": "late"}, "outage must be one of paper, wrapped"),
    ({"expert__speed": [0.9, 2.6]}, "expert.speed must be within"),
    ({"expert__path__radius": [1.0, 2.0]}, r"unknown field\(s\) radius"),
    ({"expert__path__amplitude": [0.0, 2.0]}, "must stay > 0"),
    ({"expert__randomization__slip": None}, "lacks slip"),
    ({"expert__randomization__gain": [0, 1]}, r"unknown field\(s\) gain"),
    # the lemniscate's sharpest bends need 1.59 rad/s at 1 m/s; 4 laps: the path's own
    # speed reaches 4.8 m/s
    ({"limits__omega": [-1.5, 1.5]}, "tightest bend needs 1.59 rad/s turning (left|right)"),
    ({"limits__omega": [-1.5, 3.0]}, "tightest bend needs 1.59 rad/s turning right, beyond "
     "the turn-rate limit 1.5"),
    ({"path__laps": 4}, "path's own speed reaches 4.85 m/s, above the actuator limit"),
])
def test_every_defect_is_one_error_naming_it(edits, match):
    with pytest.raises(WmbenchError, match=match):
        parse_scenario(_raw(**edits), source="bad.toml")


def test_the_paths_own_yaw_rate_is_checked_for_the_time_indexed_controllers():
    # a 0.5 m circle four times in 22 s: 0.57 m/s and 1.14 rad/s on its own timing, while
    # the commanded 0.4 m/s needs only 0.8 rad/s
    raw = _raw(path__family="circle", path__amplitude=None, path__radius=0.5, path__laps=4,
               scenario__speed=0.4, limits__omega=[-1.0, 1.0], expert__path=None,
               expert__speed=[0.4, 0.4])
    with pytest.raises(WmbenchError, match="path's own yaw rate needs 1.14 rad/s turning left"):
        parse_scenario(raw)


def test_unknown_scenario_name_lists_the_known_ones():
    with pytest.raises(WmbenchError, match="unknown scenario 'moon'; known: car, closed-lap, "
                                           "figure8-fast, paper, paper-bc, paper-kanayama, "
                                           "quadrotor, "
                                           "racetrack"):
        load_scenario("moon")
    with pytest.raises(WmbenchError, match="scenario file not found"):
        load_scenario("nowhere/else.toml")
