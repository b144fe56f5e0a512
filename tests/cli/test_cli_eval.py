"""CLI: simulate/replay/closedloop caching, determinism, and every bad input."""

import json

import pytest
from cliutil import artifacts, one_error_line, wm
from typer.testing import CliRunner

from wmbench.cli import app

runner = CliRunner()





def test_closedloop_cache_hit_force_and_determinism(tmp_path):
    args = ["closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "3", "--json"]
    r1 = wm(tmp_path, *args)
    assert r1.exit_code == 0, r1.output
    j1 = json.loads(r1.stdout)
    assert {a["status"] for a in j1["artifacts"]} == {"computed"}
    r2 = wm(tmp_path, *args)
    j2 = json.loads(r2.stdout)
    assert {a["status"] for a in j2["artifacts"]} == {"cached"}
    assert [a["key"] for a in j1["artifacts"]] == [a["key"] for a in j2["artifacts"]]
    assert j1["summary"] == j2["summary"]
    r3 = wm(tmp_path, *args, "--force")
    j3 = json.loads(r3.stdout)
    assert {a["status"] for a in j3["artifacts"]} == {"computed"} and j3["summary"] == j1["summary"]
    # a separate store computes the same key and the same numbers
    j4 = json.loads(wm(tmp_path / "other", *args).stdout)
    assert j4["summary"] == j1["summary"]
    assert [a["key"] for a in j4["artifacts"]] == [a["key"] for a in j1["artifacts"]]


def test_cache_hit_is_said_in_plain_output(tmp_path):
    wm(tmp_path, "closedloop", "-c", "nominal", "--seeds", "2")
    r = wm(tmp_path, "closedloop", "-c", "nominal", "--seeds", "2")
    assert r.exit_code == 0 and "2 cached (cache hit), 0 computed" in r.stderr


def test_recovery_time_is_labelled_a_restricted_mean(tmp_path):
    """Recovery of an outage never recovered is censored at the episode end: the table
    says its column is a restricted mean (a lower bound), and so does the catalogue."""
    from wmbench.runs.kinds import get_metric

    r = wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2")
    assert r.exit_code == 0 and "recovery: a restricted mean, censored" in " ".join(
        r.stdout.split())
    assert "restricted mean" in get_metric("closedloop_recovery").description


def test_dry_run_writes_nothing(tmp_path):
    r = wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal,compound", "--seeds", "2",
           "--dry-run")
    assert r.exit_code == 0 and "2 unit(s) would be computed" in r.stdout
    assert artifacts(tmp_path) == []
    wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2")
    r = wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal,compound", "--seeds", "2",
           "--dry-run", "--json")
    st = {a["unit"]: a["status"] for a in json.loads(r.stdout)["artifacts"]}
    assert st == {"dr @ nominal": "cached", "dr @ compound": "missing"}


def test_replay_simulates_missing_logs_and_sql(tmp_path):
    r = wm(tmp_path, "replay", "-o", "dr,ekf", "-c", "nominal", "--seeds", "3", "--json")
    assert r.exit_code == 0, r.output
    rows = {(s["observer"], s["metric"]): s["mean"] for s in json.loads(r.stdout)["summary"]}
    assert rows[("ekf", "pos_rmse_m")] < rows[("dr", "pos_rmse_m")]
    r = wm(tmp_path, "sql", "SELECT observer, count(*) AS n FROM replay_steps GROUP BY 1 "
           "ORDER BY 1", "--json")
    assert json.loads(r.stdout) == [{"observer": "dr", "n": 660}, {"observer": "ekf", "n": 660}]
    r = wm(tmp_path, "sql", "SELECT count(DISTINCT seed) AS n FROM trajectories", "--json")
    assert json.loads(r.stdout) == [{"n": 3}]


def test_traces_and_artifacts_commands(tmp_path):
    r = wm(tmp_path, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--traces",
           "--json")
    key = json.loads(r.stdout)["artifacts"][0]["key"]
    r = wm(tmp_path, "sql", "SELECT count(*) AS n FROM closedloop_steps", "--json")
    assert json.loads(r.stdout) == [{"n": 440}]
    r = wm(tmp_path, "artifacts", "list", "--json")
    assert {a["kind"] for a in json.loads(r.stdout)["artifacts"]} == {"closedloop", "closedloop_steps"}
    r = wm(tmp_path, "artifacts", "show", key[:8], "--json")
    man = json.loads(r.stdout)
    assert r.exit_code == 0 and man["key"] == key and man["rows"] == 2
    assert man["config"]["condition"]["name"] == "nominal"


@pytest.mark.parametrize("args, needle", [
    (["closedloop", "-o", "dr,kalman"], "unknown observer 'kalman'"),
    (["closedloop", "-c", "nominal,foggy"], "unknown condition or group 'foggy'"),
    (["closedloop", "--seeds", "0"], "--seeds must be in 1.."),
    (["closedloop", "--seeds", "-3"], "--seeds: expected a count N"),
    (["closedloop", "--seeds", "5-2"], "runs backwards"),
    (["closedloop", "--seeds", "0-9,x"], "--seeds: expected a count N"),
    (["closedloop", "--timing", "late"], "'late' is not one of 'paper', 'causal'"),
    (["closedloop", "--controller", "mpc"], "unknown controller 'mpc'; known: pure_pursuit"),
    (["closedloop", "-c", "dropout_len=34", "--steps", "30"], "dropout_len (34) must be shorter"),
    (["replay", "-o", "nope:Thing"], "cannot load observer 'nope:Thing'"),
    (["artifacts", "show", "0000"], "no artifact with key '0000'"),
    (["sql", "SELECT * FROM no_such_view"], "SQL error"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, args, needle):
    res = wm(tmp_path, *args)
    line = one_error_line(res)
    assert needle in line
    assert [a for a in artifacts(tmp_path)] == []


BAD_TOML = {
    "negative": ("sig_r = -0.1", "sig_r must be >= 0"),
    "landmarks": ("n_landmarks = 9", "n_landmarks must be in 0..8"),
    "period": ("dropout_period = 5", "dropout_period must be >= dropout_len + 1"),
    "typo": ("sig_rr = 0.1", "unknown field 'sig_rr'"),
    "string": ('sig_r = "high"', "sig_r must be a number"),
    "malformed": ("sig_r = = 0.1", "malformed TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_TOML))
def test_bad_conditions_file(tmp_path, case):
    from wmbench.config import CONFIG_DIR

    line, needle = BAD_TOML[case]
    text = (CONFIG_DIR / "conditions.toml").read_text()
    text += f"\n[condition.bad]\n{line}\n"
    f = tmp_path / "conds.toml"
    f.write_text(text)
    store = tmp_path / "store"
    res = wm(store, "closedloop", "--conditions-file", str(f), "-c", "compound")
    assert needle in one_error_line(res)
    assert not store.exists()


def test_missing_conditions_file(tmp_path):
    res = wm(tmp_path, "simulate", "--conditions-file", str(tmp_path / "nope.toml"))
    assert "conditions file not found" in one_error_line(res)


def test_own_conditions_file_works(tmp_path):
    from wmbench.config import CONFIG_DIR

    text = (CONFIG_DIR / "conditions.toml").read_text() + "\n[condition.foggy]\nsig_r = 0.45\n"
    f = tmp_path / "conds.toml"
    f.write_text(text)
    res = wm(tmp_path / "s", "closedloop", "--conditions-file", str(f), "-c", "foggy",
             "--seeds", "2", "--json")
    assert res.exit_code == 0, res.output
    assert {s["condition"] for s in json.loads(res.stdout)["summary"]} == {"foggy"}


def test_corrupted_artifact_is_recomputed_saying_so(tmp_path):
    args = ["closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--json"]
    j0 = json.loads(wm(tmp_path, *args).stdout)
    key = j0["artifacts"][0]["key"]
    p = tmp_path / "closedloop" / f"{key}.parquet"
    good = p.read_bytes()
    p.write_bytes(b"PAR1 this is not parquet")
    res = wm(tmp_path, *args)
    assert res.exit_code == 0 and "recomputing damaged artifact" in res.stderr
    assert json.loads(res.stdout)["artifacts"][0]["status"] == "computed"
    assert p.read_bytes() == good
    assert json.loads(wm(tmp_path, *args).stdout)["artifacts"][0]["status"] == "cached"


def test_corrupted_manifest_is_recomputed(tmp_path):
    args = ["closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--json"]
    key = json.loads(wm(tmp_path, *args).stdout)["artifacts"][0]["key"]
    (tmp_path / "closedloop" / f"{key}.json").write_text("{not json")
    res = wm(tmp_path, *args)
    assert res.exit_code == 0 and "recomputing damaged artifact" in res.stderr
    assert json.loads((tmp_path / "closedloop" / f"{key}.json").read_text())["key"] == key


def test_ctrl_c_leaves_no_partial_artifact(tmp_path, monkeypatch):
    import wmbench.protocols.episode as episode

    real = episode.run_episodes

    def interrupted(*a, progress=None, **k):
        def tick(step):
            if step == 50:
                raise KeyboardInterrupt
            progress(step)

        return real(*a, progress=tick, **k)

    monkeypatch.setattr(episode, "run_episodes", interrupted)
    res = wm(tmp_path, "closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2")
    assert res.exit_code == 130 and "no partial artifact" in res.stderr
    assert artifacts(tmp_path) == []


def test_debug_shows_traceback(tmp_path):
    res = runner.invoke(app, ["--store", str(tmp_path), "--debug", "closedloop", "-o", "zzz"])
    assert res.exit_code != 0 and res.exception is not None
