"""The planar quadrotor (wmbench.sim.plants.quadrotor2d), its strapdown DR and its EKF."""

import numpy as np
import pytest
from scipy.stats import chi2

from wmbench.config import load_conditions
from wmbench.errors import WmbenchError
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.observers.protocol import ObserverContext
from wmbench.observers.quadrotor2d import QuadrotorEKF
from wmbench.observers.testing import check_observer
from wmbench.protocols.episode import run_episodes
from wmbench.protocols.metrics import closedloop_metrics
from wmbench.scenario import load_scenario, parse_scenario
from wmbench.sim.geometry import wrap
from wmbench.sim.noise import draw_world
from wmbench.sim.plants.quadrotor2d import G, Quadrotor2D

SC = load_scenario("quadrotor")
Q = SC.plant
DT = SC.dt


def test_the_quadrotor_has_the_published_crazyflie_parameters():
    assert isinstance(Q, Quadrotor2D)
    assert (Q.mass, Q.inertia, Q.arm, Q.thrust_to_weight) == (0.027, 1.4e-5, 0.0397, 2.25)
    assert Q.t_max == pytest.approx(2.25 * 0.027 * G / 2)
    assert SC.layout.state_columns() == ["x_m", "z_m", "theta_rad", "vx_m_s", "vz_m_s",
                                         "omega_rad_s"]
    assert SC.layout.proprio_columns() == ["fx_imu", "fz_imu", "omega_imu"]
    assert SC.layout.channel_columns(0) == [("fix_x_m", "fix_z_m", "m_fix")]


def test_hover_thrust_holds_position():
    x = np.array([[0.3, 1.5, 0.0, 0.0, 0.0, 0.0]])
    u = np.full((1, 2), Q.hover)
    s = x
    for _ in range(500):
        s = Q.step(s, u, DT)
    assert np.allclose(s, x, atol=1e-9)


def test_zero_thrust_is_free_fall():
    x = np.array([[0.0, 10.0, 0.2, 0.5, 1.0, 0.0]])
    t = 0.8
    s = x
    for _ in range(int(round(t / DT))):
        s = Q.step(s, np.zeros((1, 2)), DT)
    assert np.allclose(s[0, 4], 1.0 - G * t)
    assert np.allclose(s[0, [0, 2, 3, 5]], [0.5 * t, 0.2, 0.5, 0.0])
    # the height: the substeps' semi-implicit Euler, within g t h / 2 of the parabola
    h = DT / Q.substeps
    assert abs(s[0, 1] - (10.0 + t - 0.5 * G * t * t)) <= 0.5 * G * t * h + 1e-12


def test_differential_thrust_alone_rotates_at_arm_times_difference_over_inertia():
    d = 1e-4  # N
    u = np.array([[Q.hover - d / 2, Q.hover + d / 2]])
    x = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])
    a = Q.accelerations(x, u)
    assert np.allclose(a[0], [0.0, 0.0, Q.arm * d / Q.inertia])
    s = Q.step(x, u, DT)
    assert np.isclose(s[0, 5], Q.arm * d / Q.inertia * DT)
    assert s[0, 2] > 0 and abs(s[0, 4]) < 1e-9  # turns; the collective still holds height


def test_a_crash_is_a_recorded_divergence_never_an_exception():
    x = np.array([[0.0, 0.05, 0.0, 0.0, -1.0, 0.0], [0.0, 2.0, 1.3, 0.0, 0.0, 0.0]])
    assert Q.crashed(x).tolist() == [False, True]
    bad = load_conditions(axes=SC.axes).conditions["compound"].replace(acc_bias=0.3)
    world = draw_world([bad] * 4, [0, 1, 2, 3], "crash", SC.steps, False, SC)
    log, path = run_episodes(world, SC, "cascade", "paper", [DeadReckoning()])
    assert log.dead is not None and log.dead[:, -1].any()  # DR's drift crashes it
    b = int(np.flatnonzero(log.dead[:, -1])[0])
    first = int(log.dead[b].argmax())  # the first step that begins crashed
    # from its crash on the plant stays where it crashed
    assert np.allclose(log.states[b, first:], log.states[b, first])
    assert Q.crashed(log.states[b, first:first + 1])[0]
    m, _ = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage,
                              SC.cross_track, SC.dt, Q, "paper", log.dead)
    assert (m["diverged_frac"] >= log.dead.mean(1) - 1e-12).all()


def _ekf_state(B=4, seed=0):
    rng = np.random.default_rng(seed)
    pose = rng.normal(size=(B, 6))
    ctx = ObserverContext.from_params({k: np.full(B, 0.1) for k in SC.axes.told},
                                      SC.landmark_xy, DT, Q)
    st = QuadrotorEKF().init(pose, ctx)
    imu = np.stack([rng.normal(0, 1, B), rng.uniform(5, 15, B), rng.normal(0, 2, B)], -1)
    return st, imu


def test_ekf_jacobians_match_finite_differences():
    st, imu = _ekf_state()
    new, F, Gm = QuadrotorEKF.jacobians(st, imu)
    eps = 1e-6

    def fd(f, n):
        out = []
        for j in range(n):
            e = np.zeros(n)
            e[j] = eps
            d = f(e) - f(-e)
            d[:, 2] = wrap(d[:, 2])
            out.append(d / (2 * eps))
        return np.stack(out, -1)

    Fd = fd(lambda e: QuadrotorEKF.jacobians({**st, "pose": st["pose"] + e}, imu)[0], 6)
    Gd = fd(lambda e: QuadrotorEKF.jacobians(st, imu + e)[0], 3)
    assert np.allclose(F, Fd, rtol=0, atol=1e-7)
    assert np.allclose(Gm, Gd, rtol=0, atol=1e-7)


def test_dr_is_exact_without_imu_errors_on_a_hover():
    x = np.array([[0.0, 1.5, 0.0, 0.0, 0.0, 0.0]])
    ctx = ObserverContext.from_params({k: np.zeros(1) for k in SC.axes.told},
                                      SC.landmark_xy, DT, Q)
    dr = DeadReckoning()
    st = dr.init(x, ctx)
    for _ in range(100):
        st, est = dr.step(st, np.array([[0.0, G, 0.0]]), np.zeros((1, 1 + SC.K, 2)),
                          np.zeros((1, 1 + SC.K), dtype=bool))
    assert np.allclose(est, x, atol=1e-9)


def test_ekf_nees_and_nis_are_inside_chi_square_bounds_at_the_nominal_noise():
    """Biases removed (the EKF does not model them); causal timing (the fix is of the
    state the EKF predicts to); NEES over position, pitch and velocity (the rate state is
    the gyro's mean rate over the step, by construction not the end-of-step rate)."""
    nom = load_conditions(axes=SC.axes).conditions["nominal"]
    clean = nom.replace(name="clean", acc_bias=0.0, gyro_bias=0.0, dropout_len=0)
    B, T = 100, SC.steps
    world = draw_world([clean] * B, list(range(B)), "nees", T, False, SC)
    log, _ = run_episodes(world, SC, "cascade", "causal")
    ctx = ObserverContext.from_params(world.params, SC.landmark_xy, DT, Q)
    ekf = EKF()
    st = ekf.init(log.states[:, 0].copy(), ctx)
    nees, nis, dof = np.empty((T, B)), np.zeros(T), np.zeros(T)
    for k in range(T):
        st, est, n, d = ekf.step_nis(st, log.u_odo[:, k], log.z[:, k], log.mask[:, k])
        e = est[:, :5] - log.target[:, k, :5]
        e[:, 2] = wrap(e[:, 2])
        nees[k] = np.einsum("bi,bij,bj->b", e, np.linalg.inv(st["P"][:, :5, :5]), e)
        nis[k], dof[k] = n.sum(), d.sum()
    anees = nees[50:].mean(1)
    lo, hi = chi2.ppf([0.005, 0.995], 5 * B) / B
    assert ((anees >= lo) & (anees <= hi)).mean() >= 0.9, anees.mean()
    n_dof = dof[50:].sum()
    lo, hi = chi2.ppf([0.005, 0.995], n_dof) / n_dof
    assert lo <= nis[50:].sum() / n_dof <= hi * 1.02


def test_ekf_beats_strapdown_dr_and_tracks_in_closed_loop():
    conds = load_conditions(axes=SC.axes).resolve("nominal")
    world = draw_world(conds * 3, [0, 1, 2], "q", SC.steps, False, SC)
    log, path = run_episodes(world, SC, "cascade", "paper", [DeadReckoning(), EKF()])
    ct = Q.tracking_error(path, log.target[..., :2], "vertex", "paper")
    assert log.dead[:3].any() and not log.dead[3:].any()  # DR crashes, the EKF flies
    assert np.sqrt((ct[3:] ** 2).mean()) < 0.5
    expert, path = run_episodes(world, SC, "cascade", "paper")
    ct = Q.tracking_error(path, expert.target[..., :2], "vertex", "paper")
    assert np.sqrt((ct**2).mean()) < 0.05  # the cascade on the true state


@pytest.mark.parametrize("name", ["dr", "ekf"])
def test_builtin_observers_pass_the_checker_on_the_quadrotor(name):
    from wmbench.observers import registry

    check_observer(registry.resolve(name, SC)[0].make(), scenario=SC)


def test_fixes_are_intermittent_and_lost_in_outages():
    conds = load_conditions(axes=SC.axes).resolve("nominal")
    world = draw_world(conds * 8, list(range(8)), "fix", SC.steps, False, SC)
    log, _ = run_episodes(world, SC, "cascade", "paper")
    m = log.mask[..., 0]
    assert not m[:, np.arange(SC.steps) % 5 != 0].any()  # every fix_period = 5 steps
    on = m[:, ::5].mean()
    assert 0.6 < on < 0.9  # fix_dropout 0.1 and the outage windows
    assert not m[log.outage].any()
    err = log.z[m][:, 0] - log.states[:, :-1][m][:, :2]  # paper timing: z_k of s_k
    assert 0.03 < err.std() < 0.07  # sig_fix 0.05 m


def _raw(**changes):
    import tomllib

    from wmbench.config import find_config

    raw = tomllib.loads(find_config("scenarios/quadrotor.toml").path.read_text())
    for path, v in changes.items():
        d = raw
        *head, last = path.split(".")
        for h in head:
            d = d[h]
        d[last] = v
    return raw


@pytest.mark.parametrize("changes, msg", [
    ({"plant.mass": 0.0}, "mass must be > 0"),
    ({"plant.thrust_to_weight": 0.5}, "thrust_to_weight must be > 1"),
    ({"plant.substeps": 0}, "substeps must be an integer in 1..100"),
    ({"plant.altitude": 0.5}, "within 0.2 m of the ground"),
    ({"path.laps": 4}, "of the total thrust"),
    ({"expert.randomization.slip": [0.9, 1.0]}, "no condition axis 'slip'"),
    ({"controller.default": "pure_pursuit"}, "controller.default"),
])
def test_bad_quadrotor_scenarios_are_one_clear_error(changes, msg):
    with pytest.raises(WmbenchError) as e:
        parse_scenario(_raw(**changes), "quadrotor.toml")
    assert msg in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("args, msg", [
    (["closedloop", "--scenario", "quadrotor", "-o", "ekf", "-c", "slip=0.9", "--seeds", "1"],
     "the quadrotor2d plant has no condition axis 'slip'"),
    (["closedloop", "--scenario", "quadrotor", "--controller", "stanley", "-o", "ekf",
      "-c", "nominal", "--seeds", "1"], "does not drive the quadrotor2d plant"),
    (["errorshape", "--scenario", "quadrotor"], "needs a path-tracking robot"),
])
def test_cli_bad_input_on_the_quadrotor_is_one_line_and_exit_2(args, msg, tmp_path):
    from typer.testing import CliRunner

    from wmbench.cli import app

    r = CliRunner().invoke(app, ["--store", str(tmp_path / "s"), *args])
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output


class UnicycleOnly:  # an observer that declares no plants
    def init(self, pose0, ctx):
        return {"pose": pose0}

    def step(self, state, u_odo, z, mask):
        return state, state["pose"]


def test_an_observer_that_does_not_support_the_plant_is_one_clear_error():
    from wmbench.observers import registry

    name = "tests.sim.test_quadrotor2d:UnicycleOnly"
    with pytest.raises(WmbenchError, match="does not support the quadrotor2d plant of "
                                           "scenario 'quadrotor'"):
        registry.resolve(name, SC)
    spec = registry.resolve(name, load_scenario("paper"))[0]  # the unicycle: fine
    with pytest.raises(WmbenchError, match="does not support the bicycle plant"):
        registry.check_supports(spec, load_scenario("car"))


def test_export_writes_the_quadrotors_planar_pose(tmp_path):
    from typer.testing import CliRunner

    from wmbench.cli import app

    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["--store", str(tmp_path / "s"), "export", "--scenario",
                                 "quadrotor", "--out", str(out), "-o", "ekf", "--seeds", "1",
                                 "--protocol", "closedloop", "--format", "tidy"])
    assert r.exit_code == 0, r.output
    import pyarrow.parquet as pq

    t = pq.read_table(out / "tracks.parquet")
    assert t.num_rows == SC.steps
    # the pose files' (x, y, theta) are the quadrotor's (x, z, pitch): z about the altitude
    z = t.column("y_true_m").to_pylist()
    assert 0.5 < min(z) < 1.5 < max(z) < 2.5
