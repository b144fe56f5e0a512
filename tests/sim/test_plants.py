"""The plants (docs/platforms.md): the unicycle plant being the functions it wraps."""

import numpy as np

from wmbench.scenario import load_scenario
from wmbench.sim.geometry import clip_controls, unicycle_step
from wmbench.sim.plants import UNICYCLE
from wmbench.sim.sensing import odometry


def test_the_unicycle_plant_is_the_functions_it_wraps():
    rng = np.random.default_rng(3)
    x, u = rng.normal(size=(7, 3)), rng.normal(size=(7, 2)) * 3
    assert np.array_equal(UNICYCLE.clip(u, u), clip_controls(u))
    assert np.array_equal(UNICYCLE.step(x, u, 0.1), unicycle_step(x, u[:, 0], u[:, 1], 0.1))
    params = {"slip": np.full(7, 0.9), "sig_v": np.full(7, 0.1), "gyro_bias": np.full(7, 0.2),
              "sig_w": np.full(7, 0.05)}
    noise = rng.normal(size=(7, 2))
    assert np.array_equal(UNICYCLE.proprioception(x, u, 0.1, params, noise),
                          odometry(u, params, noise))


def test_a_scenario_without_a_plant_table_is_the_unicycle_with_its_old_json():
    sc = load_scenario("paper")
    assert sc.plant == UNICYCLE and sc.plant.v_limits == sc.v_limits
    assert "plant" not in sc.to_json() and sc.to_json()["limits"] == {
        "v": [0.0, 2.5], "omega": [-3.0, 3.0]}
