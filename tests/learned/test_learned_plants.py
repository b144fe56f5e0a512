"""Learned residual observers on every plant: trained in the car's and the quadrotor's
world (features and readout from the plant's layout), they run in closed loop and pass
the observer checker there; a model runs only on the plant layout it was trained on."""

import json

import pytest
from cliutil import one_error_line, wm

from wmbench.learned.features import all_feature_names


def test_feature_layouts_follow_the_plant():
    assert len(all_feature_names(8)) == 42  # the study's
    car = all_feature_names(8, "bicycle")
    assert car[:2] == ("dv", "dd") and len(car) == 42
    quad = all_feature_names(0, "quadrotor2d")
    assert quad[:6] == ("dfx", "dfz", "dw", "fixx", "fixz", "mfix")
    assert quad[-6:] == ("pxx", "pzz", "ptt", "pvx", "pvz", "pww")


@pytest.mark.parametrize("scenario", ["car", "quadrotor"])
def test_a_model_trains_and_tracks_on_the_plant(scenario, tiny, tmp_path):
    store = tmp_path / "s"
    r = wm(store, "train", "--model", "gru_ekf", "--scenario", scenario)
    assert r.exit_code == 0, r.output
    r = wm(store, "closedloop", "--scenario", scenario, "-o", "ekf,gru_ekf", "-c", "nominal",
           "--seeds", "2", "--json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.stdout)["summary"]
    assert {row["observer"] for row in rows} == {"ekf", "gru_ekf"}
    r = wm(store, "check", "gru_ekf", "--scenario", scenario)
    assert r.exit_code == 0, r.output
    # a model trained on the unicycle does not run on another plant
    line = one_error_line(wm(store, "closedloop", "--scenario", scenario, "-o",
                             "gru_ekf~paper", "-c", "nominal", "--seeds", "1"))
    assert "paper" in line
