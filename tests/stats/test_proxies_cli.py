"""wmbench proxies end to end on a small real store (DR, EKF; three conditions, three seeds)."""

import csv
import io
import json

import pytest
from cliutil import artifacts, one_error_line, wm

SCOPE = ["--observers", "dr,ekf", "--conditions", "nominal,dropout_len=34,sig_r=0.5",
         "--seeds", "3"]
METRICS = ["-m", "replay_pos,replay_lat,replay_cmd,rollout_pos_H20_kinf,policy_pos_H20_k5"]
FAST = ["--seed-bootstrap", "50", "--splits", "20"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("proxystore")
    r = wm(root, "proxies", *SCOPE, *METRICS, *FAST, "--compute", "--quiet")
    assert r.exit_code == 0, r.output
    return root


def proxies_json(store, *args):
    r = wm(store, "proxies", *SCOPE, *METRICS, *FAST, "--json", *args)
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def test_json_leaderboard_agrees_with_rank(store):
    j = proxies_json(store)
    board = j["leaderboard"]
    assert sorted(r["score"] for r in board) == sorted(METRICS[1].split(","))
    assert [r["place"] for r in board] == [1, 2, 3, 4, 5]
    rhos = [r["rho"] for r in board]
    assert rhos == sorted(rhos, reverse=True)  # sorted by rho, best first
    assert j["target"] == "closedloop_ct" and j["observers"] == ["dr", "ekf"]
    assert j["options"]["seed_bootstrap"] == 50 and j["options"]["baseline"] == "replay_pos"
    r = wm(store, "rank", *SCOPE, "-m", METRICS[1], "--json", "--seed-bootstrap", "50")
    assert r.exit_code == 0, r.output
    ranked = {s["metric"]: s for s in json.loads(r.stdout)["summary"]}
    for row in board:
        want = ranked[row["score"]]
        for stat in ("rho", "pairwise_acc", "top1_failures", "regret_mean", "regret_cvar"):
            assert row[stat] == pytest.approx(want[stat], abs=1e-12), (row["score"], stat)
            assert row[f"{stat}_lo"] == pytest.approx(want[f"{stat}_lo"], abs=1e-12)
    base = next(r for r in board if r["score"] == "replay_pos")
    assert base["vs_baseline"] == 0
    shares = j["heldout"]["chosen_share"]
    assert sum(shares.values()) == pytest.approx(1.0)
    assert j["heldout"]["n_splits"] == 20


def test_baseline_defaults_to_replay_pos_only_when_compared(store):
    j = proxies_json(store, "--baseline", "none")
    assert j["options"]["baseline"] is None
    assert all("vs_baseline" not in r for r in j["leaderboard"])
    r = wm(store, "proxies", *SCOPE, "-m", "replay_lat,replay_cmd", *FAST, "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["options"]["baseline"] is None
    j = proxies_json(store, "--baseline", "replay_lat")
    assert next(r for r in j["leaderboard"] if r["score"] == "replay_lat")["vs_baseline"] == 0


def test_csv_and_latex(store):
    r = wm(store, "proxies", *SCOPE, *METRICS, *FAST, "--csv")
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert len(rows) == 5 and {"score", "rho", "rho_lo", "rho_hi", "regret_cvar",
                               "chosen_share"} <= set(rows[0])
    assert rows[0]["place"] == "1"
    r = wm(store, "proxies", *SCOPE, *METRICS, *FAST, "--latex", "--sort", "regret_mean")
    assert r.exit_code == 0, r.output
    tex = r.stdout
    assert tex.startswith("\\begin{table}") and tex.rstrip().endswith("\\end{table}")
    assert "\\texttt{replay\\_pos}" in tex and "\\toprule" in tex
    assert tex.count("\\begin{tabular}") == 2  # leaderboard and held-out table


def test_rich_table_and_reproducible_numbers(store):
    r = wm(store, "proxies", *SCOPE, *METRICS, *FAST)
    assert r.exit_code == 0, r.output
    assert "proxy leaderboard" in r.stdout and "held-out selection" in r.stdout
    a, b = proxies_json(store), proxies_json(store)
    assert a == b  # every resample and split comes from the two seeds
    r = wm(store, "--jobs", "2", "proxies", *SCOPE, *METRICS, *FAST, "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout) == a  # the scores read on two threads: the same numbers
    c = proxies_json(store, "--split-seed", "1", "--boot-seed", "2")
    assert c["options"]["split_seed"] == 1 and c["options"]["boot_seed"] == 2
    for x, y in zip(a["leaderboard"], c["leaderboard"], strict=True):
        assert x["rho"] == y["rho"]  # the data's statistics do not depend on the seeds


def test_missing_inputs_name_the_commands_and_touch_nothing(store, tmp_path):
    before = artifacts(store)
    r = wm(store, "proxies", *SCOPE, "-m", "policy_pos_H80_k20,replay_pos", *FAST)
    line = one_error_line(r)
    assert "missing input artifacts" in line and "--mode policy" in line and "--k 20" in line
    assert "--compute" in line
    assert artifacts(store) == before
    r = wm(tmp_path, "proxies", *SCOPE, *FAST)  # an empty store
    assert "missing input artifacts" in one_error_line(r)
    assert artifacts(tmp_path) == []


@pytest.mark.parametrize("args,needle", [
    (["-m", "replay_speed"], "unknown metric"),
    (["-m", "closedloop_ct"], "closed-loop score"),
    (["--target", "replay_pos"], "--target"),
    (["--sort", "auc"], "criterion"),
    (["--splits", "-1"], "--splits"),
    (["--seed-bootstrap", "1000000"], "--seed-bootstrap"),
    (["--seeds", "0"], "--seeds"),
    (["--boot-seed", "-3"], "--boot-seed"),
    (["--json", "--csv"], "one of"),
    (["-m", "replay_lat", "--baseline", "replay_pos"], "--baseline"),
    (["--observers", "dr"], "two observers"),
    (["--observers", "dr,nosuch"], "nosuch"),
])
def test_bad_input_is_one_clear_line(store, args, needle):
    before = artifacts(store)
    line = one_error_line(wm(store, "proxies", *SCOPE, *([] if "-m" in args else METRICS),
                             *FAST, *args))
    assert needle in line
    assert artifacts(store) == before
