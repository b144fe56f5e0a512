"""Errors that say what to type: did-you-mean for observers, conditions, metrics and
scenarios; an unknown keyword argument named as such; DuckDB's own hints kept by
`wmbench sql`; `artifacts show` accepting the KIND/KEY form commands print."""

import json

import pytest
from cliutil import one_error_line, wm

TYPOS = [
    (["closedloop", "-o", "ekff"], "unknown observer 'ekff' (did you mean 'ekf'?)"),
    (["closedloop", "-c", "nomnal"], "unknown condition or group 'nomnal' (did you mean "
     "'nominal'?)"),
    (["closedloop", "-s", "racetrak"], "unknown scenario 'racetrak' (did you mean "
     "'racetrack'?)"),
    (["rank", "-m", "replay_poss"], "unknown metric 'replay_poss' (did you mean 'replay_pos'"),
    (["rank", "-m", "rollout_pos_H20_kinff"], "(did you mean 'rollout_pos_H20_kinf'"),
]


@pytest.mark.parametrize("args,needle", TYPOS)
def test_did_you_mean(tmp_path, args, needle):
    line = one_error_line(wm(tmp_path / "s", *args))
    assert needle in line, line


def test_unknown_observer_lists_no_zoo_wall(tmp_path):
    line = one_error_line(wm(tmp_path / "s", "closedloop", "-o", "ekff"))
    assert "gru_ekf+lb" not in line and "wmbench models" in line  # not 39 names
    assert "module:Class" in line


def test_keyword_arguments_to_an_observer_that_takes_none(tmp_path):
    line = one_error_line(wm(tmp_path / "s", "closedloop", "-o", "ekf(gain=2)"))
    assert "'ekf' takes no keyword arguments (got gain)" in line
    assert "unknown observer" not in line


def test_unknown_keyword_argument_of_a_class(tmp_path, monkeypatch):
    (tmp_path / "kw.py").write_text(
        "class Obs:\n    def __init__(self, hidden=4, gain=0.1):\n        pass\n"
        "    def init(self, pose0, ctx):\n        return pose0\n"
        "    def step(self, state, u_odo, z, mask):\n        return state, state\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    line = one_error_line(wm(tmp_path / "s", "closedloop", "-o", "kw:Obs(hiden=8)"))
    assert "unknown keyword argument 'hiden' (did you mean 'hidden'?); Obs takes hidden, " \
           "gain" in line


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("msgstore")
    r = wm(root, "rank", "-o", "dr,ekf", "-c", "nominal,sig_r=0.5", "--seeds", "2",
           "--compute", "--quiet")
    assert r.exit_code == 0, r.output
    return root


def test_sql_keeps_duckdb_hints(store):
    line = one_error_line(wm(store, "sql", "SELECT * FROM closedloopp"))
    assert 'Did you mean "closedloop"?' in line
    line = one_error_line(wm(store, "sql", "SELECT observr FROM closedloop"))
    assert 'Candidate bindings: "observer"' in line
    line = one_error_line(wm(store, "sql", "selec 1"))
    assert "syntax error" in line and "(at line 1: 'selec')" in line


def test_artifacts_show_takes_the_form_rank_prints(store):
    r = wm(store, "rank", "-o", "dr,ekf", "-c", "nominal,sig_r=0.5", "--seeds", "2")
    printed = next(w for w in r.stdout.split() if w.startswith("rank/"))
    key = printed.removeprefix("rank/")
    for ref in (printed, key, key[:8], str(store / "rank" / f"{key}.parquet")):
        r = wm(store, "artifacts", "show", ref, "--json")
        assert r.exit_code == 0, (ref, r.output)
        assert json.loads(r.stdout)["kind"] == "rank"
    r = wm(store, "artifacts", "show", f"rank_conditions/{key}", "--json")
    assert json.loads(r.stdout)["kind"] == "rank_conditions"
    line = one_error_line(wm(store, "artifacts", "show", f"closedloop/{key}"))
    assert "is a rank artifact" in line
    line = one_error_line(wm(store, "artifacts", "show", f"rnak/{key}"))
    assert "unknown artifact kind 'rnak'" in line and "did you mean 'rank'" in line
