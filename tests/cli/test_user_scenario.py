"""A user's own scenario (examples/scenarios: a waypoints CSV and its TOML) through the CLI:
every command that simulates or evaluates runs in it, and a defective file is one
`error:` line with exit 2."""

import json
import re
import shutil
from pathlib import Path

import pytest
from cliutil import one_error_line, wm

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios"
RUN = ["-o", "dr,ekf", "-c", "nominal,compound", "--seeds", "2"]


@pytest.fixture
def user_dir(tmp_path):
    """The example copied into a directory of the user's own (the CSV beside the TOML)."""
    d = tmp_path / "mine"
    d.mkdir()
    for f in ("kidney.toml", "kidney.csv"):
        shutil.copy(EXAMPLES / f, d / f)
    return d


def _json(res):
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_a_waypoints_scenario_runs_every_command(tmp_path, user_dir, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the CSV is found relative to the TOML, not the cwd
    store = tmp_path / "store"
    sc = ["--scenario", str(user_dir / "kidney.toml")]
    sim = _json(wm(store, "simulate", *sc, "-c", "nominal,compound", "--seeds", "2", "--json"))
    assert len(sim["artifacts"]) == 2
    rep = _json(wm(store, "replay", *sc, *RUN, "--json"))
    pos = {(r["observer"], r["condition"]): r["mean"] for r in rep["summary"]
           if r["metric"] == "pos_rmse_m"}
    assert pos[("ekf", "nominal")] < pos[("dr", "nominal")]
    roll = _json(wm(store, "rollout", *sc, *RUN, "--H", "20", "--json"))
    assert {r["observer"] for r in roll["summary"]} == {"dr", "ekf"}
    cl = _json(wm(store, "closedloop", *sc, *RUN, "--json"))
    ct = {(r["observer"], r["condition"]): r["mean"] for r in cl["summary"]
          if r["metric"] == "ct_rmse_m"}
    assert ct[("ekf", "nominal")] < 0.5 < ct[("dr", "nominal")]
    rank = wm(store, "rank", *sc, *RUN, "-m", "replay_pos,rollout_pos_H20_kinf", "--json")
    out = _json(rank)
    assert [r["metric"] for r in out["summary"]] == ["replay_pos", "rollout_pos_H20_kinf"]
    assert all((r["n_observers"], r["n_conditions"], r["n_seeds"]) == (2, 2, 2)
               for r in out["summary"])
    assert out["summary"][0]["top1_failures"] == 0  # the EKF wins both, in replay too
    # every view says which world its rows come from
    q = _json(wm(store, "sql", "SELECT DISTINCT scenario FROM closedloop UNION "
                 "SELECT DISTINCT scenario FROM replay UNION SELECT DISTINCT scenario FROM "
                 "rollout UNION SELECT DISTINCT scenario FROM trajectories", "--json"))
    assert q == [{"scenario": "kidney"}]


def _edit(d: Path, old: str, new: str) -> Path:
    p = d / "kidney.toml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old, new, match", [
    ('family = "waypoints"', 'family = "spiral"', "path.family must be one of figure8, circle, "
     "ellipse, racetrack, waypoints, got 'spiral'"),
    ("dt = 0.1 ", "dt = -0.1 ", "dt must be > 0, got -0.1"),
    ("speed = 1.0 ", "speed = 3.0 ", "speed 3 m/s is above the actuator limit 2.5 m/s: the path "
     "is infeasible"),
    ("v = [0.0, 2.5]", "v = [0.0, 0.8]", "speed 1 m/s is above the actuator limit 0.8 m/s"),
    ("omega = [-3.0, 3.0]", "omega = [-3.0, 0.5]", "tightest bend needs 1.05 rad/s turning "
     "left, beyond the turn-rate limit 0.5 rad/s: infeasible"),
    ("radius = 6.0", "radius = 60.0", "no landmark is within the sensing range \\(6 m\\) of any "
     "point of the path"),
    ('file = "kidney.csv"', 'file = "elsewhere.csv"', "waypoints file .*elsewhere.csv"),
])
def test_a_defective_scenario_file_is_one_error_line(tmp_path, user_dir, old, new, match):
    bad = _edit(user_dir, old, new)
    for cmd in (["closedloop", "-o", "dr"], ["simulate"]):
        line = one_error_line(wm(tmp_path / "store", *cmd, "--scenario", str(bad),
                                 "--seeds", "1"))
        assert bad.name in line
        assert re.search(match, line), line
    assert not (tmp_path / "store").exists() or not any((tmp_path / "store").rglob("*.parquet"))


@pytest.mark.parametrize("csv, match", [
    ("x,y\n0,0\n", "need at least 2 waypoints"),
    ("x,y\n0,0\n1,two\n", "data row 2 is not numeric"),
    ("a,b\n0,0\n1,1\n", "the header must name columns x and y"),
])
def test_a_defective_waypoints_csv_is_one_error_line(tmp_path, user_dir, csv, match):
    (user_dir / "kidney.csv").write_text(csv)
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "--scenario",
                             str(user_dir / "kidney.toml"), "--seeds", "1"))
    assert match in line


def test_unknown_scenario_name_and_missing_file(tmp_path):
    line = one_error_line(wm(tmp_path, "closedloop", "--scenario", "moon", "--seeds", "1"))
    assert "unknown scenario 'moon'; known: car, closed-lap, figure8-fast, paper" in line
    line = one_error_line(wm(tmp_path, "simulate", "--scenario", str(tmp_path / "no.toml")))
    assert "scenario file not found" in line


def test_a_waypoint_lap_longer_than_the_episode_is_an_error_not_a_cut(tmp_path, user_dir):
    """220 steps at 1 m/s drive the 21.7 m kidney; 120 steps would stop at 55% of it: the
    scenario is refused with the numbers and the fix, never silently cut."""
    p = _edit(user_dir, "steps = 220 ", "steps = 120 ")
    line = one_error_line(wm(tmp_path / "s", "closedloop", "-s", str(p), "-o", "dr",
                             "--seeds", "2"))
    assert "one lap of the closed track is 21.7 m (21.7 s at 1 m/s)" in line, line
    assert "the 120-step episode lasts 12 s and drives 12.0 m" in line
    assert "cut at 55% of it; set [scenario] steps to 218 or more" in line


def test_scenarios_name_previews_the_track(tmp_path, user_dir):
    import math

    j = _json(wm(tmp_path / "s", "scenarios", "racetrack", "--json"))
    pv = j["preview"]
    assert pv["lap_length_m"] == pytest.approx(2 * 4.0 + 2 * math.pi * 1.5, rel=1e-4)
    assert pv["curvature_max_1_m"] == pytest.approx(1 / 1.5, rel=1e-6)
    assert pv["tightest_radius_m"] == pytest.approx(1.5, rel=1e-6)
    assert pv["lap_time_s"] == pytest.approx(pv["lap_length_m"] / j["speed"])
    assert pv["laps_per_episode"] == pytest.approx(j["speed"] * j["steps"] * j["dt"]
                                                   / pv["lap_length_m"])
    assert j["path"]["family"] == "racetrack" and j["key"]  # the definition is still there
    png = tmp_path / "track.png"
    r = wm(tmp_path / "s", "scenarios", "racetrack", "--plot", str(png))
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = r.stdout.replace("\n", " ")
    assert "one lap 17.42 m" in text and "tightest radius 1.50 m" in text
    assert "17.4 s at 1 m/s" in text
    kidney = _json(wm(tmp_path / "s", "scenarios", str(user_dir / "kidney.toml"), "--json"))
    assert kidney["preview"]["track_driven"] == 1.0
    line = one_error_line(wm(tmp_path / "s", "scenarios", "--plot", str(png)))
    assert "--plot draws one scenario" in line
