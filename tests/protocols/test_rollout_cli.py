"""`wmbench rollout`: artifacts, caching, batch independence, metric names, bad input."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from cliutil import one_error_line, wm
from typer.testing import CliRunner

from wmbench.config import load_conditions
from wmbench.errors import WmbenchError
from wmbench.observers import registry
from wmbench.runs import EpisodeSettings, ensure_replay, ensure_trajectories, trajectory_unit
from wmbench.runs.rollout import (
    ensure_rollout,
    parse_intervals,
    parse_rollout_metric,
    rollout_metric_name,
    rollout_metric_names,
    rollout_scores,
    rollout_unit,
)
from wmbench.store import Store

runner = CliRunner()
COLUMNS = ["observer", "condition", "seed", "mode", "horizon", "k", "k_label", "h", "n_forks",
           "pos_rmse_m", "pos_mse_m2", "head_rmse_rad", "head_mse_rad2", "artifact"]




def test_rollout_cli_artifacts_cache_and_summary(tmp_path):
    args = ["rollout", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2", "--H", "5,20",
            "--k", "1,inf", "--json"]
    r1 = wm(tmp_path, *args)
    assert r1.exit_code == 0, r1.output
    j1 = json.loads(r1.stdout)
    assert len(j1["artifacts"]) == 2 * 2 * 2 and {a["status"] for a in j1["artifacts"]} == {
        "computed"}
    r2 = wm(tmp_path, *args)
    j2 = json.loads(r2.stdout)
    assert {a["status"] for a in j2["artifacts"]} == {"cached"} and j2["summary"] == j1["summary"]
    # one tidy table per unit: seeds x H rows
    files = sorted((tmp_path / "rollout").glob("*.parquet"))
    assert len(files) == 8
    tabs = [pq.read_table(f) for f in files]
    assert all(t.column_names == COLUMNS for t in tabs)
    t = next(t for t in tabs if t.column("horizon")[0].as_py() == 20 and
             t.column("k_label")[0].as_py() == "inf" and t.column("observer")[0].as_py() == "ekf")
    assert t.num_rows == 2 * 20 and t.column("k")[0].as_py() == math.inf
    assert t.column("h").to_pylist() == list(range(1, 21)) * 2
    assert set(t.column("n_forks").to_pylist()) == {19}
    # the summary's step-H score is the pooled RMSE of the h = H rows
    mse = np.array(t.column("pos_mse_m2").to_pylist()).reshape(2, 20)
    row = next(r for r in j1["summary"] if r["observer"] == "ekf" and r["H"] == 20
               and r["k"] == "inf")
    assert row["pos_m"] == pytest.approx(np.sqrt(mse[:, -1].mean()))
    assert row["metrics"]["rollout_pos_H20_kinf"] == row["pos_m"]
    assert row["posmean_m"] == pytest.approx(np.sqrt(mse.mean(0)).mean())
    assert len(row["pos_curve_m"]) == 20
    # plain output: one line per observer x condition x H x k
    r3 = wm(tmp_path, *args[:-1])
    assert r3.exit_code == 0 and "8 cached (cache hit), 0 computed" in r3.stderr
    assert "pos@H m" in r3.stdout and r3.stdout.count(" nominal ") == 8
    # the sql view
    r4 = wm(tmp_path, "sql", "SELECT count(*) AS n FROM rollout WHERE h = horizon", "--json")
    assert r4.exit_code == 0, r4.output
    assert json.loads(r4.stdout) == [{"n": 16}]  # 8 units x 2 seeds


def test_dry_run_and_policy_mode(tmp_path):
    r = wm(tmp_path, "rollout", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--H", "5,20",
           "--mode", "policy", "--controller", "pure_pursuit_time", "--dry-run")
    assert r.exit_code == 0 and "3 unit(s) would be computed" in r.stdout  # 1 log + 2 units
    assert not (tmp_path / "rollout").exists()
    r = wm(tmp_path, "rollout", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--H", "5,20",
           "--mode", "policy", "--controller", "pure_pursuit_time", "--json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.stdout)["summary"]
    assert [sorted(x["metrics"]) for x in rows] == [
        sorted(["policy_pos_H5", "policy_posmean_H5", "policy_head_H5", "policy_headmean_H5"]),
        sorted(["policy_pos_H20", "policy_posmean_H20", "policy_head_H20",
                "policy_headmean_H20"])]
    assert all(x["mode"] == "policy" and x["k"] == "inf" for x in rows)


def test_k1_reproduces_replay_scores_and_batch_independence(tmp_path):
    store = Store(tmp_path / "a")
    conds = load_conditions().resolve("nominal,compound")
    ep = EpisodeSettings()
    trajs = [trajectory_unit(c, 3, ep) for c in conds]
    ensure_trajectories(store, trajs)
    specs = registry.resolve("dr,ekf")
    st = ensure_rollout(store, specs, trajs, [(20, 1), (20, None)], "measured")
    rows = {(r["observer"], r["condition"], r["k"]): r
            for r in rollout_scores(store, [s.unit for s in st])}
    # k = 1: the rollout ranking equals the replay ranking (EKF < DR in both conditions)
    for c in ("nominal", "compound"):
        assert rows[("ekf", c, "1")]["pos_m"] < rows[("dr", c, "1")]["pos_m"]
    # ... and per seed, the step-H RMSE over forks is the replay error at steps t + H
    rep = {s.unit.config["observer"]["name"] + "@" + s.unit.label.split(" @ ")[1]: s.unit
           for s in ensure_replay(store, specs, trajs)}
    steps = store.read("replay_steps", rep["ekf@compound"].key).to_pydict()
    err = np.array(steps["pos_err_m"]).reshape(3, 220)
    forks = np.arange(10, 200, 10)
    want = np.sqrt((err[:, forks + 20] ** 2).mean(1))
    unit = rollout_unit(specs[1], trajs[1], H=20, k=1, mode="measured")
    t = store.read("rollout", unit.key).to_pydict()
    got = [v for v, h in zip(t["pos_rmse_m"], t["h"], strict=True) if h == 20]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # the same (condition, seeds) computed alone in a fresh store: identical tables
    other = Store(tmp_path / "b")
    ensure_trajectories(other, trajs[1:])
    st2 = ensure_rollout(other, specs[1:], trajs[1:], [(20, None)], "measured")
    u = st2[0].unit
    assert u.key in {s.unit.key for s in st}
    assert store.read("rollout", u.key).equals(other.read("rollout", u.key))


def test_metric_names_round_trip():
    names = rollout_metric_names()
    assert "rollout_pos_H20_kinf" in names and "rollout_pos_H20_k5" in names
    assert "policy_pos_H20" in names and "rollout_headmean_H80_k20" in names
    assert len(names) == (12 + 2 + 1) * 4
    for n in names:
        assert rollout_metric_name(*parse_rollout_metric(n)) == n
    assert parse_rollout_metric("rollout_pos_H20_kinf") == ("pos", 20, None, "measured")
    assert parse_rollout_metric("rollout_head_H5_k1") == ("head", 5, 1, "measured")
    assert parse_rollout_metric("policy_pos_H20") == ("pos", 20, None, "policy")
    for bad in ("rollout_pos_H20", "rollout_pos_H0_k1", "rollout_pos_H20_k0", "policy_pos_H20_k5",
                "rollout_speed_H20_k1", "replay_pos", "rollout_pos_H20_kx"):
        with pytest.raises(WmbenchError):
            parse_rollout_metric(bad)


def test_unit_keys_and_validation():
    spec = registry.resolve("ekf")[0]
    traj = trajectory_unit(load_conditions().conditions["nominal"], 10, EpisodeSettings())
    a = rollout_unit(spec, traj, H=20, k=None, mode="measured")
    assert a.key == rollout_unit(spec, traj, H=20, k=None, mode="measured", warmup=10,
                                 stride=10).key
    keys = {a.key, rollout_unit(spec, traj, H=20, k=5, mode="measured").key,
            rollout_unit(spec, traj, H=5, k=None, mode="measured").key,
            rollout_unit(spec, traj, H=20, k=None, mode="policy").key,
            rollout_unit(spec, traj, H=20, k=None, mode="measured", stride=5).key}
    assert len(keys) == 5
    with pytest.raises(WmbenchError, match="k must be inf|--k inf"):
        rollout_unit(spec, traj, H=20, k=5, mode="policy")
    with pytest.raises(WmbenchError, match="does not fit"):
        rollout_unit(spec, traj, H=210, k=1, mode="measured")
    assert parse_intervals("1, 5,inf,5") == [1, 5, None]


@pytest.mark.parametrize("args,needle", [
    (["--H", "0"], "--H"), (["--H", "210"], "beyond the episode"), (["--H", "x"], "--H"),
    (["--H", "5,,20"], "--H"), (["--H", "2.5"], "--H"), (["--k", "0"], "--k"),
    (["--k", "abc"], "--k"), (["--k", "-1"], "--k"), (["--k", "1.5"], "--k"),
    (["--mode", "open"], "--mode"), (["--mode", "policy", "--k", "5"], "--k inf"),
    (["--warmup", "300"], "warmup"), (["--stride", "0"], "--stride"),
    (["--H", "50", "--steps", "40"], "beyond the episode"),
])
def test_bad_input_is_one_clear_line(tmp_path, args, needle):
    line = one_error_line(wm(tmp_path, "rollout", "-o", "dr", "--seeds", "2", *args))
    assert needle in line
    assert not (tmp_path / "rollout").exists()


def test_policy_refuses_logs_its_regenerated_noise_does_not_reproduce(tmp_path):
    from wmbench.runs.logs import load_logs
    from wmbench.runs.rollout import _policy_plant

    store = Store(tmp_path)
    nominal, compound = load_conditions().resolve("nominal,compound")
    ep = EpisodeSettings(controller="pure_pursuit_time")
    good, other = trajectory_unit(nominal, 2, ep), trajectory_unit(compound, 2, ep)
    ensure_trajectories(store, [good, other])
    logs = load_logs(store, [good])
    assert _policy_plant(logs, [good]).timing == "paper"
    with pytest.raises(WmbenchError, match="regenerated"):
        _policy_plant(logs, [other])  # another condition's noise stream
