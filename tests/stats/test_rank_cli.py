"""wmbench rank end to end on a small real store (DR, EKF; two conditions, three seeds)."""

import csv
import io
import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from cliutil import one_error_line, wm
from scipy.stats import spearmanr
from typer.testing import CliRunner

from wmbench.cli import app
from wmbench.stats.intervals import INTERVAL_LABEL

runner = CliRunner()
SCOPE = ["--observers", "dr,ekf", "--conditions", "dropout_len=34,sig_r=0.5", "--seeds", "3"]




@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("rankstore")
    for cmd in ("closedloop", "replay"):
        r = wm(root, cmd, *SCOPE, "--quiet")
        assert r.exit_code == 0, r.output
    return root


def rank_json(store, *args):
    r = wm(store, "rank", *SCOPE, "--json", *args)
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def scores(store, kind, column):
    out = {}
    for f in sorted((store / kind).glob("*.parquet")):
        t = pq.read_table(f).to_pylist()
        for row in t:
            out.setdefault((row["observer"], row["condition"]), []).append(row[column])
    return {k: float(np.mean(v)) for k, v in out.items()}


def test_rank_json_matches_scipy_on_the_artifacts(store):
    j = rank_json(store, "--metric", "replay_pos", "--metric", "replay_head")
    assert [s["metric"] for s in j["summary"]] == ["replay_pos", "replay_head"]
    assert j["target"] == "closedloop_ct" and j["observers"] == ["dr", "ekf"]
    y = scores(store, "closedloop", "ct_rmse_m")
    keys = sorted(y)
    for s, col in zip(j["summary"], ("pos_rmse_m", "head_rmse_rad"), strict=True):
        x = scores(store, "replay", col)
        rho = spearmanr([x[k] for k in keys], [y[k] for k in keys]).statistic
        assert s["rho"] == pytest.approx(rho, abs=1e-12)
        assert s["n_conditions"] == 2 and s["n_observers"] == 2 and s["n_seeds"] == 3
    per = [p for p in j["per_condition"] if p["metric"] == "replay_pos"]
    for p in per:
        best = min(("dr", "ekf"), key=lambda o: y[(o, p["condition"])])
        assert p["oracle"] == best
        assert p["y_best"] == pytest.approx(y[(best, p["condition"])])


def test_rank_artifact_is_keyed_by_inputs_and_options(store):
    j1 = rank_json(store, "--metric", "replay_pos")
    key = j1["rank"]["key"]
    assert (store / "rank" / f"{key}.parquet").is_file()
    assert (store / "rank_conditions" / f"{key}.parquet").is_file()
    t = pq.read_table(store / "rank" / f"{key}.parquet")
    assert t.column("metric").to_pylist() == ["replay_pos"]
    man = json.loads((store / "rank" / f"{key}.json").read_text())
    assert man["config"]["metrics"][0]["name"] == "replay_pos"
    assert len(man["inputs"]) == 2 * 2 * 2  # (metric + target) x observers x conditions
    j2 = rank_json(store, "--metric", "replay_pos")
    assert j2["rank"] == {**j1["rank"], "status": "cached"} and j2["summary"] == j1["summary"]
    j3 = rank_json(store, "--metric", "replay_pos", "--compare", "replay_head", "--boot", "200",
                   "--perm", "200")
    j4 = rank_json(store, "--metric", "replay_pos", "--compare", "replay_head", "--boot", "200",
                   "--perm", "200", "--boot-seed", "3")
    assert len({j1["rank"]["key"], j3["rank"]["key"], j4["rank"]["key"]}) == 3
    assert (store / "rank_resamples" / f"{j3['rank']['key']}.parquet").is_file()
    s = j3["summary"][0]
    assert s["compare"] == "replay_head" and s["n_boot"] == 200 and s["n_perm"] == 200
    assert 1 / 201 <= s["p_signflip"] <= 1


def test_table_csv_per_condition_and_seed_bootstrap(store):
    r = wm(store, "rank", *SCOPE, "-m", "replay_pos,replay_head", "--per-condition",
           "--seed-bootstrap", "30", "--compare", "replay_head", "--boot", "100", "--perm", "100")
    assert r.exit_code == 0, r.output
    for text in ("agreement with", "regret mean", "replay_head", "per condition",
                 "dropout_len=34", "oracle"):
        assert text in r.stdout
    flat = " ".join(r.stdout.split())  # the footer wraps at the terminal width
    assert f"[brackets]: {INTERVAL_LABEL} (30 resamples" in flat, flat
    r = wm(store, "rank", *SCOPE, "-m", "replay_pos", "--csv")
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert r.exit_code == 0 and [row["metric"] for row in rows] == ["replay_pos"]
    assert float(rows[0]["rho"]) == pytest.approx(rank_json(store)["summary"][0]["rho"])
    r = wm(store, "rank", *SCOPE, "-m", "replay_pos", "--csv", "--per-condition")
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert [row["condition"] for row in rows] == ["dropout_len=34", "sig_r=0.5"]
    j = rank_json(store, "--seed-bootstrap", "20")
    s = j["summary"][0]
    assert s["seed_bootstrap"] == 20 and s["rho_lo"] <= s["rho_hi"]


def test_show_sql_script_runs_in_wmbench_sql(store, tmp_path):
    r = wm(store, "rank", *SCOPE, "-m", "replay_pos,replay_head", "--compare", "replay_head",
           "--boot", "300", "--perm", "300", "--show-sql")
    assert r.exit_code == 0, r.output
    script = r.stdout[r.stdout.index("-- wmbench rank: the statements"):]
    for name in ("seed_values", "scores", "pairs", "rho", "selection", "rank_stats",
                 "boot_idx", "bootstrap", "signflip"):
        assert f"CREATE OR REPLACE TEMP TABLE {name} AS" in script
    assert "$" not in "".join(ln.split("--")[0] for ln in script.splitlines())
    f = tmp_path / "rank.sql"
    f.write_text(script)
    # it reads the artifact files by path: the read-only default refuses, --unsafe runs it
    assert "SQL error" in one_error_line(wm(store, "sql", "--file", str(f), "--json"))
    out = wm(store, "sql", "--unsafe", "--file", str(f), "--json")
    assert out.exit_code == 0, out.output
    want = rank_json(store, "-m", "replay_pos,replay_head", "--compare", "replay_head",
                     "--boot", "300", "--perm", "300")
    got = json.loads(out.stdout)  # the last statement: per_condition
    assert [(g["metric"], g["condition"], g["chosen"]) for g in got] == [
        (w["metric"], w["condition"], w["chosen"]) for w in want["per_condition"]]
    assert [g["regret"] for g in got] == pytest.approx([w["regret"] for w in want["per_condition"]])


def test_missing_inputs_name_the_command_then_compute(tmp_path):
    line = one_error_line(wm(tmp_path, "rank", *SCOPE, "-m", "replay_pos"))
    assert "missing input artifacts" in line
    assert (f"wmbench --store {tmp_path} replay --observers dr,ekf --conditions "
            "dropout_len=34,sig_r=0.5 --seeds 3") in line
    assert f"wmbench --store {tmp_path} closedloop --observers dr,ekf" in line
    assert "--compute" in line
    line = one_error_line(wm(tmp_path, "rank", *SCOPE, "-m", "rollout_pos_H20_k5",
                             "--steps", "120", "--warmup", "20"))
    assert "rollout --observers dr,ekf" in line and "--H 20 --k 5" in line
    assert "--steps 120" in line and "--warmup 20" in line
    r = wm(tmp_path, "rank", *SCOPE, "-m", "replay_pos", "--compute", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["summary"][0]["n_conditions"] == 2


def test_rollout_metric_end_to_end_matches_the_rollout_module(tmp_path):
    from wmbench.config import load_conditions
    from wmbench.observers import registry
    from wmbench.runs import requests
    from wmbench.runs.base import Episode, seed_range
    from wmbench.runs.kinds.rollout import rollout_scores
    from wmbench.store import Store

    r = wm(tmp_path, "rank", *SCOPE, "-m", "rollout_pos_H20_kinf,rollout_posmean_H20_kinf",
           "--compute", "--json", "--per-condition")
    assert r.exit_code == 0, r.output
    j = json.loads(r.stdout)
    st = Store(tmp_path)
    conds = load_conditions().resolve("dropout_len=34,sig_r=0.5")
    units = requests.rollouts(registry.resolve("dr,ekf"), conds, seed_range(3), Episode(),
                              [(20, None)])
    ref = {(row["observer"], row["condition"]): row for row in rollout_scores(st, units)}
    for p in j["per_condition"]:
        col = "pos_m" if p["metric"] == "rollout_pos_H20_kinf" else "posmean_m"
        assert p["x_chosen"] == pytest.approx(ref[(p["chosen"], p["condition"])][col], rel=1e-12)


def test_list_metrics_and_bad_input():
    r = runner.invoke(app, ["rank", "--list-metrics", "--json"])
    assert r.exit_code == 0
    names = [m["name"] for m in json.loads(r.stdout)]
    assert {"replay_pos", "replay_head", "closedloop_ct", "rollout_pos_H20_kinf",
            "policy_pos_H20", "closedloop_recovery"} <= set(names)
    r = runner.invoke(app, ["rank", "--list-metrics"])
    assert r.exit_code == 0 and "rollout_posmean_H20_kinf" in r.stdout
    assert "unknown metric 'replay_speed'" in one_error_line(
        runner.invoke(app, ["rank", "-m", "replay_speed"]))
    assert "unknown metric" in one_error_line(runner.invoke(app, ["rank", "--target", "nope"]))
    assert "--json or --csv" in one_error_line(runner.invoke(app, ["rank", "--json", "--csv"]))
    assert "--boot must be" in one_error_line(runner.invoke(app, ["rank", "--boot", "0"]))
    assert "at least two observers" in one_error_line(
        runner.invoke(app, ["rank", "--observers", "ekf", "--conditions", "nominal"]))


def test_dry_run_plans_the_rank_table_and_its_inputs(store):
    """rank --dry-run (README's general convention): the table's status and its inputs',
    nothing written; with --compute the missing inputs would be computed, else blocked."""
    before = sorted(p.name for p in store.rglob("*.parquet"))
    r = wm(store, "rank", *SCOPE, "-m", "replay_lat", "--seed-bootstrap", "7", "--dry-run",
           "--json")
    assert r.exit_code == 0, r.output
    j = json.loads(r.stdout)
    assert j["dry_run"] is True
    (table,) = [a for a in j["artifacts"] if a["kind"] == "rank"]
    assert table["status"] == "missing" and " rank --observers dr,ekf" in table["command"]
    assert {a["status"] for a in j["artifacts"] if a["kind"] == "replay"} == {"cached"}
    r = wm(store, "rank", *SCOPE, "-m", "rollout_pos_H20_kinf", "--dry-run", "--json")
    rolls = [a for a in json.loads(r.stdout)["artifacts"] if a["kind"] == "rollout"]
    assert rolls and {a["status"] for a in rolls} == {"blocked"}
    r = wm(store, "rank", *SCOPE, "-m", "rollout_pos_H20_kinf", "--dry-run", "--compute",
           "--json")
    rolls = [a for a in json.loads(r.stdout)["artifacts"] if a["kind"] == "rollout"]
    assert {a["status"] for a in rolls} == {"missing"}
    text = wm(store, "rank", *SCOPE, "-m", "replay_lat", "--dry-run").stdout
    assert "dry run: nothing computed" in text and "would be computed" in text
    assert sorted(p.name for p in store.rglob("*.parquet")) == before
