"""Rollouts (docs/study.md: Offline protocols and closed loop): fork rule, k delivery, policy coupling, batching invariances."""

import dataclasses

import numpy as np
import pytest

from wmbench.config import Condition, load_conditions
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.observers.protocol import ObserverContext
from wmbench.protocols.episode import run_episodes
from wmbench.protocols.replay import run_observer
from wmbench.protocols.rollout import (
    PolicyPlant,
    Sensing,
    check_grid,
    fork_steps,
    measured_rollouts,
    policy_rollouts,
)
from wmbench.scenario import load_scenario
from wmbench.sim.geometry import DT, unicycle_step, wrap
from wmbench.sim.noise import draw_world

SC = load_scenario("closed-lap")  # the world these tests were written for

T = 220
CLEAN = Condition(name="clean", sig_v=0.0, sig_w=0.0, slip=1.0, gyro_bias=0.0, sig_r=0.0,
                  sig_b=0.0, dropout_len=0, dropout_period=1, n_landmarks=8, sensor_range=6.0)


def _conds(names):
    return load_conditions().resolve(names)


def _log(conds, seeds, controller="pure_pursuit", timing="paper", n_steps=T):
    w = draw_world(conds, seeds, "replay", n_steps, True, SC)
    log, _ = run_episodes(w, SC, controller, timing)
    return w, log


def _measured(obs, w, log, grid, **kw):
    return measured_rollouts(obs, log.states[:, 0], ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt),
                             log.u_odo, log.z, log.mask, log.target, grid, **kw)


def _policy(obs, w, log, horizons, timing="paper", **kw):
    plant = PolicyPlant.build(log.states, w.path, w.v_cmd, w.params, w.odo_noise, SC, timing)
    return policy_rollouts(obs, log.states[:, 0], ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt),
                           log.u_odo, log.z, log.mask, plant, horizons, **kw)


class LaggedDR:
    """Dead reckoning that reports the pose *before* integrating this step's odometry.

    Under paper timing (e_k scored against s_k) it is exact on a noise-free log,
    as plain DR is under causal timing.
    """

    name = "lagged_dr"

    def init(self, pose0, ctx):
        return {"pose": np.array(pose0, dtype=float), "dt": np.full(pose0.shape[0], ctx.dt)}

    def step(self, state, u_odo, z, mask):
        out = state["pose"].copy()
        pose = unicycle_step(state["pose"], u_odo[:, 0], u_odo[:, 1], state["dt"])
        return {**state, "pose": pose}, out


class Recorder:
    """Outputs (measurements delivered so far, steps so far, last v_odo) as its 'pose'."""

    name = "recorder"

    def init(self, pose0, ctx):
        b = pose0.shape[0]
        return {"n_meas": np.zeros(b), "n": np.zeros(b)}

    def step(self, state, u_odo, z, mask):
        st = {"n_meas": state["n_meas"] + mask.any(axis=1), "n": state["n"] + 1}
        return st, np.stack([st["n_meas"], st["n"], u_odo[:, 0]], axis=-1)


@pytest.fixture(scope="module")
def nominal():
    return _log(_conds("nominal,compound") * 2, [0, 1, 2, 3])


# ---------------------------------------------------------------------------- fork rule
def test_fork_rule_and_bad_grids():
    assert fork_steps(220, 20).tolist() == list(range(10, 191, 10))
    assert fork_steps(220, 209).tolist() == [10]  # 10 + 209 = 219, the last step
    assert fork_steps(220, 210).size == 0
    assert fork_steps(220, 5, warmup=0, stride=50).tolist() == [0, 50, 100, 150, 200]
    for bad in ([(0, None)], [(210, 1)], [(20, 0)]):
        with pytest.raises(ValueError):
            check_grid(220, bad, 10, 10)
    with pytest.raises(ValueError):
        check_grid(220, [(20, 1)], 10, 0)


def test_k_delivery_rule(nominal):
    w, log = nominal
    grid = [(20, k) for k in (1, 2, 5, 7, None)]
    res = _measured(Recorder(), w, log, grid, keep_traces=True)
    any_meas = log.mask.any(axis=2)  # (B, T)
    for (H, k), e in res.errors.items():
        t = e.forks
        steps = t[:, None] + np.arange(1, H + 1)  # (F, H) log step of rollout step h
        h = np.arange(1, H + 1)
        deliver = np.zeros(H, bool) if k is None else (h % k == 0)
        expect = np.cumsum(any_meas[:, steps] & deliver, axis=-1)  # (B, F, H)
        base = res.replay_est[:, t, 0][..., None]  # measurements seen up to the fork
        assert np.array_equal(e.est[..., 0] - base, expect), (H, k)
        assert np.array_equal(e.est[..., 1], np.broadcast_to(t[:, None] + 1 + h, (4, *steps.shape)))
        assert np.array_equal(e.est[..., 2], log.u_odo[:, steps, 0])  # the logged odometry


# ---------------------------------------------------------------------------- measured
@pytest.mark.parametrize("obs", [DeadReckoning(), EKF()], ids=["dr", "ekf"])
def test_k1_step_h_error_equals_replay_error(nominal, obs):
    w, log = nominal
    res = _measured(obs, w, log, [(5, 1), (20, 1), (80, 1)])
    est, _ = run_observer(obs, log.states[:, 0], ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt),
                          log.u_odo, log.z, log.mask)
    assert np.array_equal(res.replay_est, est)
    pos = np.hypot(*(est[..., :2] - log.target[..., :2]).transpose(2, 0, 1))
    head = wrap(est[..., 2] - log.target[..., 2])
    for (H, _), e in res.errors.items():
        steps = e.forks[:, None] + np.arange(1, H + 1)
        assert e.pos_err_m.shape == (4, e.n_forks, H)
        assert np.array_equal(e.pos_err_m, pos[:, steps])
        assert np.array_equal(e.head_err_rad, head[:, steps])
        assert np.array_equal(e.pos_err_m[..., -1], pos[:, e.forks + H])  # the step-H score


def test_h1_kinf_is_one_step_prediction_by_hand(nominal):
    w, log = nominal
    res = _measured(EKF(), w, log, [(1, None)])
    e = res.errors[(1, None)]
    t = e.forks
    x, y, th = (res.replay_est[:, t, i] for i in range(3))  # e_t, (B, F)
    v, om = log.u_odo[:, t + 1, 0], log.u_odo[:, t + 1, 1]
    px, py = x + v * np.cos(th) * DT, y + v * np.sin(th) * DT
    pth = np.mod(th + om * DT + np.pi, 2 * np.pi) - np.pi
    tg = log.target[:, t + 1]
    assert e.n_forks == 21
    np.testing.assert_allclose(e.pos_err_m[..., 0], np.hypot(px - tg[..., 0], py - tg[..., 1]),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(e.head_err_rad[..., 0], wrap(pth - tg[..., 2]), rtol=0, atol=1e-12)
    # and it is not the measurement-updated estimate (the test can fail)
    r1 = _measured(EKF(), w, log, [(1, 1)]).errors[(1, 1)]
    assert np.abs(r1.pos_err_m - e.pos_err_m).max() > 1e-3


def test_forks_do_not_disturb_the_parent(nominal):
    w, log = nominal
    obs = EKF()
    ctx = ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt)
    est, saved = run_observer(obs, log.states[:, 0], ctx, log.u_odo, log.z, log.mask,
                              keep_after=[50])
    before = {k: v.copy() for k, v in saved[50].items()}
    res = _measured(obs, w, log, [(20, None), (80, 3), (5, 1)])
    assert np.array_equal(res.replay_est, est)  # the parent run is the plain replay
    for k, v in saved[50].items():
        assert np.array_equal(v, before[k])
    # the parent continues from its kept state exactly as the replay did
    st = saved[50]
    for k in range(51, T):
        st, e = obs.step(st, log.u_odo[:, k], log.z[:, k], log.mask[:, k])
        assert np.array_equal(e, est[:, k])


def test_grid_in_one_pass_equals_each_pair_alone(nominal):
    w, log = nominal
    grid = [(H, k) for H in (5, 20, 80) for k in (1, 5, 20, None)] + [(20, 2), (20, 10)]
    full = _measured(EKF(), w, log, grid)
    assert list(full.errors) == grid
    for g in [(80, None), (20, 5), (5, 20), (20, 2)]:
        alone = _measured(EKF(), w, log, [g]).errors[g]
        assert np.array_equal(alone.pos_err_m, full.errors[g].pos_err_m), g
        assert np.array_equal(alone.forks, full.errors[g].forks)


def test_results_do_not_depend_on_the_batch():
    cs = _conds("nominal,compound,n_landmarks=2")
    w_all, log_all = _log([cs[0], cs[1], cs[2], cs[1]], [3, 7, 1, 2],
                          controller="pure_pursuit_time")
    w_one, log_one = _log([cs[1]], [7], controller="pure_pursuit_time")
    grid = [(20, 5), (80, None), (5, 1)]
    a, b = _measured(EKF(), w_all, log_all, grid), _measured(EKF(), w_one, log_one, grid)
    pa, pb = _policy(EKF(), w_all, log_all, [20, 80]), _policy(EKF(), w_one, log_one, [20, 80])
    for res_all, res_one in ((a, b), (pa, pb)):
        for g in res_one.errors:
            for f in ("pos_err_m", "head_err_rad"):
                assert np.array_equal(getattr(res_all.errors[g], f)[1],
                                      getattr(res_one.errors[g], f)[0]), (g, f)


@pytest.mark.parametrize("timing,obs", [("causal", DeadReckoning()), ("paper", LaggedDR())])
def test_noise_free_perfect_observer_has_zero_rollout_error(timing, obs):
    w, log = _log([CLEAN] * 3, [0, 1, 2], controller="pure_pursuit_time", timing=timing)
    res = _measured(obs, w, log, [(1, None), (20, 1), (20, 3), (80, None)])
    pol = _policy(obs, w, log, [1, 20, 80], timing=timing, keep_traces=True)
    for e in [*res.errors.values(), *pol.errors.values()]:
        assert e.pos_err_m.max() < 1e-12 and np.abs(e.head_err_rad).max() < 1e-12
    # Causal timing: the controller sees e_{k-1} = s_k, the expert's view, so the policy
    # rollout repeats the expert exactly. (Paper timing shows it s_{k-1}: it need not.)
    if timing == "causal":
        e = pol.errors[(80, None)]
        steps = e.forks[:, None] + np.arange(2, 82)  # scored against s_{t+h+1}
        np.testing.assert_allclose(e.truth, log.states[:, steps], rtol=0, atol=1e-12)
    # the same observer on a noisy log is not perfect (the test can fail)
    w2, log2 = _log(_conds("nominal"), [0], controller="pure_pursuit_time", timing=timing)
    assert _measured(obs, w2, log2, [(20, None)]).errors[(20, None)].pos_err_m.max() > 0.01


# ---------------------------------------------------------------------------- policy
@pytest.mark.parametrize("timing", ["paper", "causal"])
def test_policy_rollout_is_the_closed_loop_restarted_without_measurements(timing):
    """A closed loop whose sensing goes dark after step t, logged and replayed: the
    policy rollout from the fork at t must reproduce its estimates and true states."""
    t, H = 60, 80
    cs = _conds("nominal,compound")
    dark = [c.replace(dropout_len=T - t - 1, dropout_period=T) for c in cs]
    w = draw_world(dark, [4, 5], "replay", T, True, SC)
    w = dataclasses.replace(w, phase=np.full(2, t + 1))  # outage = steps t+1 .. T-1
    assert not w.outage(SC.outage)[:, : t + 1].any() and w.outage(SC.outage)[:, t + 1 :].all()
    log, _ = run_episodes(w, SC, "pure_pursuit_time", timing, [EKF()])
    res = _policy(EKF(), w, log, [H], timing=timing, warmup=t, stride=1000, keep_traces=True)
    e = res.errors[(H, None)]
    assert e.forks.tolist() == [t]
    np.testing.assert_allclose(e.est[:, 0], log.est[:, t + 1 : t + 1 + H], rtol=0, atol=1e-9)
    np.testing.assert_allclose(e.truth[:, 0], log.target[:, t + 1 : t + 1 + H], rtol=0,
                               atol=1e-9)
    # (the replay of the closed-loop log reproduces the closed loop up to the fork)
    assert np.abs(res.replay_est - log.est).max() < 1e-12


@pytest.mark.parametrize("timing,k", [("paper", 1), ("paper", 5), ("causal", 5)])
def test_policy_rollout_with_updates_every_k_is_the_closed_loop_measured_every_k(timing, k):
    """A closed loop sensed at every step up to t and then only at steps t + k, t + 2k, ...
    (outage windows of k - 1 steps), logged and replayed: the policy rollout with interval
    k from the fork at t must reproduce its estimates and true states."""
    t, H = 60, 80
    cs = _conds("nominal,compound")
    if k == 1:
        sched = [c.replace(dropout_len=0, dropout_period=T) for c in cs]
    else:
        sched = [c.replace(dropout_len=k - 1, dropout_period=k) for c in cs]
    sc = dataclasses.replace(SC, outage="paper")  # windows from the phase on, none before
    w = draw_world(sched, [4, 5], "replay", T, True, sc)
    w = dataclasses.replace(w, phase=np.full(2, t + 1))  # dark: t+1..t+k-1, t+k+1.., ...
    out = w.outage(sc.outage)
    assert not out[:, : t + 1].any() and not out[:, t + k].any()
    assert k == 1 or out[:, t + 1 : t + k].all()
    log, _ = run_episodes(w, sc, "pure_pursuit_time", timing, [EKF()])
    assert log.mask[:, t + 1 :].any()  # measurements do arrive after the fork
    plant = PolicyPlant.build(log.states, w.path, w.v_cmd, w.params, w.odo_noise, sc, timing,
                              Sensing.from_world(w, sc))
    ctx = ObserverContext.from_params(w.params, sc.landmark_xy, sc.dt)
    res = policy_rollouts(EKF(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask, plant,
                          [H], warmup=t, stride=1000, keep_traces=True, intervals=[k, None])
    e = res.errors[(H, k)]
    np.testing.assert_allclose(e.est[:, 0], log.est[:, t + 1 : t + 1 + H], rtol=0, atol=1e-9)
    np.testing.assert_allclose(e.truth[:, 0], log.target[:, t + 1 : t + 1 + H], rtol=0,
                               atol=1e-9)
    # the measurement-free rollout in the same batch is the one computed alone
    alone = _policy(EKF(), w, log, [H], timing=timing, warmup=t, stride=1000)
    np.testing.assert_array_equal(res.errors[(H, None)].pos_err_m,
                                  alone.errors[(H, None)].pos_err_m)
    assert np.abs(e.pos_err_m - alone.errors[(H, None)].pos_err_m).max() > 1e-3


def test_policy_with_measurements_needs_the_sensing(nominal):
    w, log = nominal
    plant = PolicyPlant.build(log.states, w.path, w.v_cmd, w.params, w.odo_noise, SC)
    ctx = ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt)
    with pytest.raises(ValueError, match="sensing"):
        policy_rollouts(EKF(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask, plant, [20],
                        intervals=[5])


def test_policy_differs_from_measurement_free_and_starts_from_the_log(nominal):
    w, log = nominal
    pol = _policy(EKF(), w, log, [20], keep_traces=True).errors[(20, None)]
    free = _measured(EKF(), w, log, [(20, None)], keep_traces=True).errors[(20, None)]
    # paper timing: the first scored state is the logged s_{t+1}, independent of the policy
    np.testing.assert_array_equal(pol.truth[:, :, 0], log.states[:, pol.forks + 1])
    assert np.abs(pol.truth[:, :, -1] - free.truth[:, :, -1]).max() > 1e-3


def test_growth_curve_rises_with_h():
    w, log = _log(_conds("nominal") * 8, list(range(8)))
    e = _measured(EKF(), w, log, [(20, None), (20, 1)])
    free = np.sqrt(e.errors[(20, None)].pos_mse().mean(0))
    upd = np.sqrt(e.errors[(20, 1)].pos_mse().mean(0))
    assert free[-1] > 1.5 * free[0]
    assert np.corrcoef(np.arange(20), free)[0, 1] > 0.95
    assert free[-1] > 1.5 * upd[-1]  # measurements every step hold the error down


def _reference_measured(obs, pose0, ctx, u_odo, z, mask, target, grid, warmup=10, stride=10):
    """The plain algorithm: every k rolls every fork from h = 1, nothing shared (the
    definition ``measured_rollouts`` must reproduce bit for bit)."""
    from wmbench.observers.protocol import take_state
    from wmbench.protocols.rollout import _Collector, _Forks, _horizon_plan, _replay_forks

    B, T = u_odo.shape[:2]
    fk = _Forks.make(fork_steps(T, min(H for H, _ in grid), warmup, stride), B)
    _, state0 = _replay_forks(obs, pose0, ctx, u_odo, z, mask, fk.forks, lambda: None)
    out = {}
    for k in dict.fromkeys(k for _, k in grid):
        Hs = [H for H, kk in grid if kk == k]
        H_max, need = _horizon_plan(Hs, fk, T)
        col = _Collector(Hs, fk, T, False)
        n = need[0]
        state = take_state(state0, np.arange(n))
        for h in range(1, H_max + 1):
            if need[h - 1] < n:
                n = need[h - 1]
                state = take_state(state, np.arange(n))
            run, idx = fk.run[:n], fk.t[:n] + h
            if k is not None and h % k == 0:
                zz, mm = z[run, idx], mask[run, idx]
            else:
                zz, mm = np.zeros((n, *z.shape[2:])), np.zeros((n, mask.shape[2]), bool)
            state, pose = obs.step(state, u_odo[run, idx], zz, mm)
            col.add(h, pose, target[run, idx])
        out |= {(H, k): col.result(H, k, "measured") for H in Hs}
    return out


@pytest.mark.parametrize("which", ["ekf", "gru_ekf", "ssm_dr"])
def test_shared_trunk_and_k1_from_replay_equal_the_plain_algorithm(which):
    """k = 1 read off the replay and k branching off the measurement-free trunk give the
    same bits as rolling every k from scratch (study grid + k sweep)."""
    from wmbench.learned.model import init_params
    from wmbench.learned.observer import ResidualObserver
    from wmbench.learned.zoo import ArchSpec

    if which == "ekf":
        obs = EKF()
    else:
        arch = ArchSpec(which.split("_")[0], which.split("_")[1])
        params = init_params(arch, len(arch.feature_names()), 1, "normal", "float64")
        params["W_o"] = params["W_o"] * 300
        obs = ResidualObserver("x", arch, params, "float64")
    w, log = _log(_conds("nominal,compound"), [0, 1])
    grid = ([(H, k) for H in (5, 20, 80) for k in (1, 5, 20, None)]
            + [(20, k) for k in (2, 10)])
    grid = [(H, None if k is not None and k > H else k) for H, k in grid]
    ctx = ObserverContext.from_params(w.params, SC.landmark_xy, SC.dt)
    args = (log.states[:, 0], ctx, log.u_odo, log.z, log.mask, log.target)
    got = measured_rollouts(obs, *args, grid).errors
    want = _reference_measured(obs, *args, list(dict.fromkeys(grid)))
    for g in want:
        assert np.array_equal(got[g].pos_err_m, want[g].pos_err_m), g
        assert np.array_equal(got[g].head_err_rad, want[g].head_err_rad), g
