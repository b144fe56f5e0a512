"""Learned models and scenarios: trained in one, evaluated in any with as many landmarks,
labelled by ~SCENARIO when the two differ; the expert of the training data is the
scenario's own controller."""

import json

import numpy as np
import pytest
from cliutil import one_error_line, wm

from wmbench.config import CONFIG_DIR, read_toml
from wmbench.errors import WmbenchError
from wmbench.learned.datasets import DatasetSpec, dataset_spec, simulate
from wmbench.scenario import load_scenario, parse_scenario


def test_names_are_read_in_the_evaluation_scenario(tiny):
    race, paper = load_scenario("racetrack"), load_scenario("paper")
    here = tiny.entry("gru_ekf", scenario=race)
    assert (here.name, here.scenario.name) == ("gru_ekf", "racetrack")
    away = tiny.entry("gru_ekf~paper", scenario=race)
    assert (away.name, away.scenario.name) == ("gru_ekf~paper", "paper")
    assert tiny.entry("gru_ekf~racetrack", scenario=race).name == "gru_ekf"  # canonical
    assert tiny.entry("gru_ekf~racetrack").name == "gru_ekf~racetrack"  # read in paper
    # trained elsewhere = another model: other data, other checkpoint
    assert dataset_spec(here, "train").config() != dataset_spec(away, "train").config()
    assert dataset_spec(away, "train").config() == dataset_spec(tiny.entry("gru_ekf"),
                                                                "train").config()
    assert "--scenario racetrack" in here.train_command()
    assert tiny.entry("gru_ekf", scenario=paper).train_command() == \
        "wmbench train --model gru_ekf"


def test_a_model_runs_only_where_the_landmark_count_matches(tiny):
    raw = read_toml(CONFIG_DIR / "scenarios" / "paper.toml", "scenario")
    raw["scenario"]["name"] = "seven"
    raw["landmarks"]["points"] = raw["landmarks"]["points"][:7]
    raw["expert"]["randomization"]["n_landmarks"] = [2, 7]
    seven = parse_scenario(raw)
    assert tiny.entry("gru_ekf", scenario=seven).arch.landmarks == 7  # trained there: fine
    with pytest.raises(WmbenchError, match="trained in scenario 'paper' with 8 landmarks; "
                                           "scenario 'seven' has 7"):
        tiny.entry("gru_ekf~paper", scenario=seven)


def test_training_data_expert_is_the_scenarios_controller():
    paper, kan = load_scenario("paper"), load_scenario("paper-kanayama")
    # paper (and the first world) keep pure pursuit: the same dataset keys as before
    for sc in (paper, load_scenario("closed-lap"), load_scenario("racetrack")):
        assert DatasetSpec("val", 3, 40, "paper", scenario=sc).config()["controller"] == \
            "pure_pursuit"
    assert DatasetSpec("val", 3, 40, "paper", scenario=kan).config()["controller"] == \
        "kanayama"
    a = simulate(DatasetSpec("val", 3, 40, "paper", scenario=paper))
    b = simulate(DatasetSpec("val", 3, 40, "paper", scenario=kan))
    # same world, same conditions and noise; only the expert's commands differ
    assert np.array_equal(a.pose0, b.pose0)
    assert all(np.array_equal(a.params[k], b.params[k]) for k in a.params)
    assert not np.allclose(a.target, b.target)


def test_evaluating_outside_the_training_scenario_is_labelled(trained_copy, tiny,
                                                              monkeypatch):
    store, _, _ = trained_copy  # the tiny zoo, trained in paper (the default)
    args = ["-o", "ekf,gru_ekf~paper", "-c", "nominal", "--seeds", "2", "--steps", "30",
            "--scenario", "racetrack", "--json"]
    for cmd in ("replay", "closedloop"):
        r = wm(store.root, cmd, *args)
        assert r.exit_code == 0, r.output
        assert {s["observer"] for s in json.loads(r.stdout)["summary"]} == {"ekf",
                                                                             "gru_ekf~paper"}
        q = wm(store.root, "sql", f"SELECT DISTINCT scenario, observer FROM {cmd} ORDER BY 2",
               "--json")
        assert json.loads(q.stdout) == [{"scenario": "racetrack", "observer": "ekf"},
                                        {"scenario": "racetrack", "observer": "gru_ekf~paper"}]
    # the printed tables never cut the suffix, however narrow the terminal
    from wmbench.cli.common import stdout

    monkeypatch.setattr(stdout.real(), "width", 60)  # the rich Console behind the CLI
    for cmd in ("replay", "closedloop", "rollout"):
        r = wm(store.root, cmd, *args[:-1], *(["--H", "10"] if cmd == "rollout" else []))
        assert r.exit_code == 0, r.output
        assert "gru_ekf~paper" in r.stdout, r.stdout
    # the same name without ~paper is the model trained in racetrack, which is not trained
    line = one_error_line(wm(store.root, "closedloop", "-o", "gru_ekf", "--seeds", "2",
                             "--scenario", "racetrack"))
    assert "no checkpoint for gru_ekf" in line and "--scenario racetrack" in line
