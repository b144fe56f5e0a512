"""Dynamics, odometry, sensing, outage schedule, reference path, landmarks."""

import numpy as np
import pytest

from wmbench.config import load_conditions
from wmbench.scenario import load_scenario
from wmbench.sim.crosstrack import cross_track
from wmbench.sim.geometry import clip_controls, unicycle_step, wrap
from wmbench.sim.noise import draw_world
from wmbench.sim.reference import lemniscate, start_pose
from wmbench.sim.sensing import odometry, sense

SC = load_scenario("closed-lap")  # the world these tests were written for
LANDMARKS = SC.landmark_xy  # (K, 2) m: our ring draw (test_landmark_map_regenerates)


def params(**over):
    base = load_conditions().conditions["nominal"].params()
    base.update(over)
    return {k: np.array([float(v)]) for k, v in base.items()}


def test_wrap_range_and_identity():
    a = np.linspace(-20, 20, 2001)
    w = wrap(a)
    assert (w > -np.pi).all() and (w <= np.pi).all()
    assert np.allclose(np.sin(w), np.sin(a)) and np.allclose(np.cos(w), np.cos(a))
    assert wrap(np.array([-np.pi]))[0] == np.pi


def test_unicycle_step_exact_euler():
    s = np.array([[1.0, 2.0, np.pi / 2]])
    n = unicycle_step(s, np.array([2.0]), np.array([1.0]))
    assert np.allclose(n, [[1.0, 2.2, np.pi / 2 + 0.1]])


def test_actuator_limits():
    u = clip_controls(np.array([[-1.0, 5.0], [3.0, -9.0], [1.0, 0.5]]))
    assert np.array_equal(u, [[0.0, 3.0], [2.5, -3.0], [1.0, 0.5]])


def test_odometry_slip_and_bias():
    p = params(slip=0.9, gyro_bias=0.1, sig_v=0.0, sig_w=0.0)
    uo = odometry(np.array([[1.0, 0.5]]), p, np.zeros((1, 2)))
    assert np.allclose(uo, [[0.9, 0.6]])
    p = params(sig_v=0.5, sig_w=0.0)
    uo = odometry(np.array([[1.0, 0.0]]), p, np.array([[2.0, 7.0]]))
    assert np.isclose(uo[0, 0], 0.92 * 1.0 + 0.5 * 2.0) and np.isclose(uo[0, 1], 0.06)


def test_sensing_range_bearing_and_sensor_range():
    p = params(sig_r=0.0, sig_b=0.0, sensor_range=6.0)
    s = np.array([[0.0, 0.0, 0.3]])
    z, m = sense(s, p, np.ones((1, 8), bool), np.array([False]), np.zeros((1, 8, 2)), LANDMARKS)
    d = np.hypot(LANDMARKS[:, 0], LANDMARKS[:, 1])
    assert np.array_equal(m[0], d <= 6.0)
    i = int(np.flatnonzero(m[0])[0])
    assert np.isclose(z[0, i, 0], d[i])
    assert np.isclose(z[0, i, 1], wrap(np.arctan2(LANDMARKS[i, 1], LANDMARKS[i, 0]) - 0.3))
    far = np.array([[20.0, 0.0, 0.0]])
    z, m = sense(far, p, np.ones((1, 8), bool), np.array([False]), np.zeros((1, 8, 2)), LANDMARKS)
    assert not m.any() and not z.any()


def test_sensing_respects_active_subset_and_outage():
    p = params()
    s = np.zeros((1, 3))
    act = np.zeros((1, 8), bool)
    act[0, [0, 1]] = True
    _, m = sense(s, p, act, np.array([False]), np.zeros((1, 8, 2)), LANDMARKS)
    assert not m[0, 2:].any()
    z, m = sense(s, p, np.ones((1, 8), bool), np.array([True]), np.ones((1, 8, 2)), LANDMARKS)
    assert not m.any() and not z.any()


@pytest.mark.parametrize("n_lm", [0, 2, 5, 8])
def test_active_subset_size(n_lm):
    c = load_conditions().conditions["nominal"]
    c = c.replace(n_landmarks=n_lm)
    w = draw_world([c] * 20, list(range(20)), "t", 50, False, SC)
    assert (w.active.sum(1) == n_lm).all()
    if 0 < n_lm < 8:
        assert len({tuple(a) for a in w.active}) > 1  # a random subset per run


def test_outage_schedule_periodic_with_phase():
    tab = load_conditions()
    c = tab.resolve("dropout_len=10")[0]
    w = draw_world([c] * 30, list(range(30)), "t", 220, False, SC)
    out = w.outage(SC.outage)
    for b in range(30):
        starts = np.flatnonzero(out[b, 1:] & ~out[b, :-1]) + 1  # windows begun in the episode
        assert len(starts) >= 4 and np.all(np.diff(starts) == c.dropout_period)
        # every complete window is exactly dropout_len long
        runs = np.diff(np.r_[0, out[b].astype(int), 0])
        lens = np.flatnonzero(runs == -1) - np.flatnonzero(runs == 1)
        assert (lens[1:-1] == 10).all() if len(lens) > 2 else (lens <= 10).all()
    assert len(set(w.phase.tolist())) > 5  # random phase per run
    assert ((w.phase >= 0) & (w.phase < c.dropout_period)).all()


def test_lemniscate_closed_and_start_pose():
    path = lemniscate(np.array([3.0]), 220)
    assert np.isclose(path.length[0], 18.29, atol=0.02)
    s0 = start_pose(path)
    assert np.allclose(s0, [[0.0, 0.0, np.pi / 4]])
    ct = cross_track(path.xy, path.xy + 0.0, closed=True)
    assert np.allclose(ct, 0.0)
    off = cross_track(path.xy, np.array([[[0.0, 5.0]]]), closed=True)
    assert off[0, 0] > 3.0


def test_landmark_map_regenerates():
    """closed-lap's map holds literal numbers (a numpy upgrade can never move a landmark),
    drawn once as angle_i = 2 pi i / 8 + N(0, 0.15^2), radius_i = 5 + N(0, 0.4^2) from
    SeedSequence(20261213)."""
    rng = np.random.default_rng(np.random.SeedSequence(20261213))
    i = np.arange(8)
    ang = 2 * np.pi * i / 8 + rng.normal(0, 0.15, 8)
    rad = 5.0 + rng.normal(0, 0.4, 8)
    drawn = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    assert np.allclose(drawn, LANDMARKS, atol=1e-12)
    r = np.hypot(LANDMARKS[:, 0], LANDMARKS[:, 1])
    assert ((r > 3.5) & (r < 6.5)).all()


def test_noise_does_not_depend_on_batch_or_length():
    c = load_conditions().conditions["nominal"]
    a = draw_world([c, c, c], [0, 1, 2], "closedloop", 100, False, SC)
    b = draw_world([c], [2], "closedloop", 150, False, SC)
    assert np.array_equal(a.odo_noise[2], b.odo_noise[0, :100])
    assert np.array_equal(a.meas_noise[2], b.meas_noise[0, :100])
    assert a.phase[2] == b.phase[0] and np.array_equal(a.active[2], b.active[0])
    other = draw_world([c], [2], "replay", 100, False, SC)
    assert not np.array_equal(other.odo_noise[0], a.odo_noise[2])  # separate streams


def test_cross_track_of_runs_with_their_own_paths_equals_bruteforce():
    from wmbench.sim.crosstrack import cross_track_bruteforce

    rng = np.random.default_rng(3)
    path = lemniscate(np.r_[np.full(6, 3.0), rng.uniform(2.5, 3.5, 4)], 220)
    p = rng.uniform(-5, 5, (10, 60, 2)) * rng.uniform(0, 1, (10, 60, 1))
    p[:, :30] = path.xy[:, :30] + rng.normal(0, 0.05, (10, 30, 2))
    p[:, 30:35] = 0.0  # the figure-eight crossing
    assert np.allclose(cross_track(path.xy, p, closed=True),
                       cross_track_bruteforce(path.xy, p, closed=True), atol=1e-12)
