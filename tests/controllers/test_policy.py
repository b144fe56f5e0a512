"""The behaviour-cloned policy: trained by `wmbench train --policy`, keyed by its config
and its data, a controller under `--controller NAME` whose weights hash is in every key it
drives, row-invariant, and better than standing still."""

import json
from pathlib import Path

import numpy as np
import pytest

from tests.cliutil import one_error_line, wm
from wmbench.learned.policy import load_policies, policy_entry
from wmbench.runs.kinds.policy import PolicyUnit
from wmbench.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
TINY = """
[policy.tiny]
expert = "kanayama"
conditions = ["nominal"]
seeds = 3
hidden = 12
epochs = 150
lr = 2e-2
noise = [0.2, 0.2]
copies = 2
seed = 0
"""


@pytest.fixture
def models(tmp_path, monkeypatch):
    p = tmp_path / "models.toml"
    p.write_text((ROOT / "configs" / "models.toml").read_text() + TINY)
    monkeypatch.setenv("WMBENCH_MODELS", str(p))
    return p


def ct(store, controller: str) -> np.ndarray:
    r = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "4",
           "--controller", controller, "--json")
    assert r.exit_code == 0, r.output
    (row,) = [m for m in json.loads(r.stdout)["summary"] if m["metric"] == "ct_rmse_m"]
    assert row["n"] == 4
    return np.array(row["mean"])


def test_train_then_drive_with_the_policy(tmp_path, models):
    store = tmp_path / "s"
    r = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2",
           "--controller", "tiny")
    assert "wmbench train --policy tiny" in one_error_line(r)  # not trained yet
    r = wm(store, "train", "--policy", "tiny", "--json")
    assert r.exit_code == 0, r.output
    (row,) = json.loads(r.stdout)["policies"]
    assert row["status"] == "computed" and row["samples"] == 3 * 2 * load_scenario().steps
    again = wm(store, "train", "--policy", "tiny", "--json")
    assert json.loads(again.stdout)["policies"][0]["status"] == "cached"
    learned, zero = ct(store, "tiny"), ct(store, "plugin_ctrl:ZeroTurn")
    assert np.isfinite(learned) and learned < 0.5 * zero, (learned, zero)
    # its weights hash is in the identity of what it drove
    ctrls = [json.loads(p.read_text())["config"]["episode"]["controller"]
             for p in (store / "closedloop").glob("*.json")]
    (tiny,) = [c for c in ctrls if c["name"] == "tiny"]
    assert tiny["weights"] == row["weights_sha256"]


def test_the_checkpoint_key_changes_with_its_config_and_its_data(models):
    sc = load_scenario()
    table = load_policies()["tiny"]
    key = PolicyUnit(policy_entry("tiny", sc, table)).key
    assert PolicyUnit(policy_entry("tiny", sc, dict(table))).key == key  # deterministic
    for change in ({"hidden": 16}, {"epochs": 151}, {"lr": 1e-2}, {"noise": [0.1, 0.2]},
                   {"seed": 1}, {"expert": "stanley"}):
        assert PolicyUnit(policy_entry("tiny", sc, {**table, **change})).key != key, change
    for data in ({"seeds": 4}, {"conditions": ["compound"]}):
        other = PolicyUnit(policy_entry("tiny", sc, {**table, **data}))
        assert other.key != key and other.config == PolicyUnit(
            policy_entry("tiny", sc, table)).config  # same config, other trajectories
    assert PolicyUnit(policy_entry("tiny", load_scenario("racetrack"), table)).key != key


def test_the_policy_is_row_invariant_bit_for_bit(models):
    from wmbench.learned.policy import BCPolicy, init_params

    sc = load_scenario()
    rng = np.random.default_rng(3)
    params = init_params(6, 12, 2, 0)
    params["W3"] = rng.normal(0, 0.5, params["W3"].shape)
    B, T = 13, 30
    path = sc.make_path(T).take(np.zeros(B, dtype=np.int64))
    v = np.full(B, sc.speed)
    pose = rng.normal(0, 0.3, (B, 3))
    full = BCPolicy(path, v, T, params=params, scenario=sc)
    _, u = full.act(full.init(B), pose, 5)
    for rows in (np.array([4]), np.array([12, 0, 7]), np.arange(9)):
        part = BCPolicy(path.take(rows), v[rows], T, params=params, scenario=sc)
        _, ur = part.act(part.init(len(rows)), pose[rows], 5)
        assert np.array_equal(ur, u[rows])


def test_bad_policy_tables_are_one_error(tmp_path, monkeypatch):
    p = tmp_path / "models.toml"
    p.write_text((ROOT / "configs" / "models.toml").read_text()
                 + "\n[policy.bad]\nepochs = 0\n")
    monkeypatch.setenv("WMBENCH_MODELS", str(p))
    r = wm(tmp_path / "s", "train", "--policy", "bad")
    assert "epochs must be an integer" in one_error_line(r)
    r = wm(tmp_path / "s", "train", "--policy", "nope")
    assert "unknown policy 'nope'" in one_error_line(r)
    assert not (tmp_path / "s" / "policy").exists()


def test_chunked_closed_loops_under_the_policy_write_the_same_bytes(tmp_path, models):
    import shutil

    a, b = tmp_path / "a", tmp_path / "b"
    assert wm(a, "train", "--policy", "tiny", "-q").exit_code == 0
    shutil.copytree(a, b)
    args = ["closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "40", "--controller",
            "tiny", "-q"]
    assert wm(a, *args).exit_code == 0
    assert wm(b, "--max-memory", "16M", *args).exit_code == 0  # in seed chunks
    files = sorted(p.name for p in (a / "closedloop").glob("*.parquet"))
    assert len(files) == 2
    assert files == sorted(p.name for p in (b / "closedloop").glob("*.parquet"))
    for f in files:
        assert (a / "closedloop" / f).read_bytes() == (b / "closedloop" / f).read_bytes()
