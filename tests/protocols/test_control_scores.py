"""Control-oriented replay scores on hand-worked cases (wmbench.protocols.control_scores)."""

import numpy as np
import pytest

from wmbench.config import load_conditions
from wmbench.protocols.control_scores import (
    counterfactual_commands,
    lateral_gains,
    nearest_samples,
    path_frame_errors,
    predicted_cross_track,
    replay_control_scores,
    tracking_loop,
)
from wmbench.protocols.episode import run_episodes
from wmbench.scenario import load_scenario
from wmbench.sim.controllers import make_controller
from wmbench.sim.noise import draw_world
from wmbench.sim.plants import UNICYCLE

CONTROLLERS = tuple(UNICYCLE.controllers)  # the unicycle's four

SC = load_scenario("paper")
T = 220


def _expert(controller, timing="paper", n=3):
    conds = load_conditions().resolve("nominal") * n
    w = draw_world(conds, list(range(n)), "replay", T, True, SC)
    log, path = run_episodes(w, SC, controller, timing)
    kw = SC.controller_kwargs(controller)

    def ctrl(rows):
        return make_controller(controller, path.take(rows), w.v_cmd[rows], T, **kw)

    return w, log, path, ctrl


def _on_path(path):
    """True poses on the path samples themselves, with the path heading: (B, N, 3)."""
    return np.concatenate([path.xy, path.heading[..., None]], axis=-1)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_perfect_observer_scores_zero_and_the_true_pose_gives_the_logged_command(controller):
    w, log, path, ctrl = _expert(controller)
    s = replay_control_scores(path, ctrl, log.target, log.target, SC, controller, "paper")
    for name, v in s.per_run().items():
        assert np.array_equal(v, np.zeros_like(v)), name
    for name, v in s.per_step().items():
        assert not np.abs(v).any(), name
    # paper timing: target_k = s_k, the pose the expert acted on, so the controller rebuilt
    # for the replay gives exactly the logged (clipped) commands
    cf = counterfactual_commands(ctrl, log.target, log.target, SC.v_limits, SC.omega_limits)
    np.testing.assert_array_equal(cf.u_true, log.u_cmd)


@pytest.mark.parametrize("d", [0.3, -0.12])
def test_a_constant_lateral_offset_gives_exactly_that_lateral_rmse(d):
    _, _, path, _ = _expert("pure_pursuit")
    true = _on_path(path)
    h = path.heading
    est = true.copy()
    est[..., 0] -= np.sin(h) * d  # d to the left of the path
    est[..., 1] += np.cos(h) * d
    lat, along = path_frame_errors(path, est, true)
    np.testing.assert_allclose(lat, d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(along, 0.0, rtol=0, atol=1e-12)
    assert np.sqrt((lat**2).mean(-1)) == pytest.approx(abs(d), abs=1e-12)
    # and along the path: exactly that along-track error, no lateral one
    est = true.copy()
    est[..., 0] += np.cos(h) * d
    est[..., 1] += np.sin(h) * d
    lat, along = path_frame_errors(path, est, true)
    np.testing.assert_allclose(along, d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lat, 0.0, rtol=0, atol=1e-12)


def test_path_frame_components_split_the_position_error(nominal_replay):
    path, est, target = nominal_replay
    lat, along = path_frame_errors(path, est, target)
    pos2 = ((est[..., :2] - target[..., :2]) ** 2).sum(-1)
    np.testing.assert_allclose(lat**2 + along**2, pos2, rtol=1e-12, atol=1e-15)
    assert np.abs(lat).max() > 0.01 and np.abs(along).max() > 0.01


def test_a_pose_at_the_crossing_keeps_its_own_branch():
    """The figure eight crosses itself at the origin at right angles: the nearest sample
    of a pose there must be on the branch it is driving along."""
    _, _, path, _ = _expert("pure_pursuit", n=1)
    h = path.heading[0]
    centre = np.flatnonzero(np.hypot(*path.xy[0].T) < 0.2)
    assert centre.size >= 2 and np.ptp(np.cos(h[centre])) > 1  # two branches meet there
    for j in centre:
        pose = np.array([[[0.0, 0.0, h[j]]]])
        k = nearest_samples(path.take(np.array([0])), pose)[0, 0]
        assert np.cos(h[k] - h[j]) > 0.5


def test_heading_only_error_moves_the_command_not_the_position():
    w, log, path, ctrl = _expert("pure_pursuit")
    est = log.target.copy()
    est[..., 2] += 0.1
    s = replay_control_scores(path, ctrl, est, log.target, SC, "pure_pursuit", "paper")
    assert np.array_equal(s.lat_rmse_m, np.zeros(3)) and np.array_equal(s.along_rmse_m,
                                                                         np.zeros(3))
    assert (s.cmd_omega_rmse_rad_s > 0.1).all() and (s.ctpred_rmse_m > 0).all()
    assert np.array_equal(s.cmd_v_rmse_m_s, np.zeros(3))  # pure pursuit: v = v_cmd
    # thought to point more to the left, the controller turns right: omega deviates down
    assert np.median(s.omega_dev_rad_s) < 0
    # cmd_dev: the deviations as fractions of the actuator ranges (omega spans 6 rad/s)
    np.testing.assert_allclose(s.cmd_dev, s.cmd_omega_rmse_rad_s / 6.0, rtol=1e-12)


def test_look_ahead_error_is_zero_for_a_time_indexed_goal_not_for_pure_pursuit():
    for controller, zero in (("pure_pursuit_time", True), ("kanayama", True),
                             ("pure_pursuit", False)):
        w, log, path, ctrl = _expert(controller)
        est = log.target.copy()
        est[..., :2] += 1.0  # a 1.4 m offset
        s = replay_control_scores(path, ctrl, est, log.target, SC, controller, "paper")
        assert (s.goal_rmse_m == 0).all() == zero, controller
        assert (s.cmd_dev > 0).all()


def test_tracking_loop_by_hand():
    """Causal loop, unit yaw-rate impulse at step 0: psi_1 = dt, y_2 = v dt^2, and then
    the recurrence; a constant deviation d settles at y = d / a_y."""
    a_y, a_psi = lateral_gains("pure_pursuit", 1.0, {"lookahead": 0.8})
    assert (a_y, a_psi) == pytest.approx((2 / 0.64, 2 / 0.8))
    v, dt = 1.0, 0.1
    num, den = tracking_loop(a_y, a_psi, v, dt, delayed=False)
    d = np.zeros((1, 6))
    d[0, 0] = 1.0
    y = predicted_cross_track(d, num, den)[0]
    yy, pp, ref = 0.0, 0.0, []
    for k in range(6):
        ref.append(yy)
        w = -(a_y * yy + a_psi * pp) + d[0, k]
        yy, pp = yy + v * dt * pp, pp + dt * w
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-15)
    assert y[2] == pytest.approx(v * dt * dt)
    for delayed in (False, True):
        num, den = tracking_loop(a_y, a_psi, v, dt, delayed)
        y = predicted_cross_track(np.full((1, 400), 0.5), num, den)[0]
        assert y[-1] == pytest.approx(0.5 / a_y, rel=1e-6)
        assert np.abs(np.roots(den)).max() < 1  # the linearized loop is stable


def test_lateral_gains_of_every_family():
    assert lateral_gains("kanayama", 2.0, {"gains": [1.5, 6.0, 3.0]}) == (12.0, 6.0)
    a_y, a_psi = lateral_gains("stanley", 1.0, {"gain": 4.0, "softening": 0.5,
                                                "wheelbase": 0.25})
    assert (a_y, a_psi) == pytest.approx((4 * 4 / 1.5, 4.0))
    with pytest.raises(ValueError):
        lateral_gains("mpc", 1.0, {})


@pytest.fixture(scope="module")
def nominal_replay():
    from wmbench.observers.analytic import EKF
    from wmbench.observers.protocol import ObserverContext
    from wmbench.protocols.replay import run_observer

    w, log, path, _ = _expert("pure_pursuit")
    ctx = ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt)
    est, _ = run_observer(EKF(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask)
    return path, est, log.target
