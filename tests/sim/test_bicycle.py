"""The car (the kinematic bicycle, wmbench.sim.plants.bicycle) and its DR and EKF."""

import numpy as np
import pytest
from scipy.stats import chi2

from wmbench.cli import app
from wmbench.config import load_conditions, parse_conditions
from wmbench.errors import WmbenchError
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.observers.bicycle import BicycleEKF
from wmbench.observers.protocol import ObserverContext
from wmbench.observers.testing import check_observer
from wmbench.protocols.episode import run_episodes
from wmbench.scenario import load_scenario, parse_scenario
from wmbench.sim.geometry import wrap
from wmbench.sim.noise import draw_world
from wmbench.sim.plants.bicycle import Bicycle, arc_step, to_steering
from wmbench.vocabulary import PLANTS

SC = load_scenario("car")
CAR = SC.plant


def test_the_car_scenario_is_a_bicycle_named_in_its_key():
    assert "bicycle" in PLANTS and isinstance(CAR, Bicycle)
    assert SC.to_json()["plant"]["kind"] == "bicycle" and "limits" not in SC.to_json()
    assert CAR.min_radius == pytest.approx(0.3 / np.tan(0.55))
    assert SC.layout.control_columns() == ["v_cmd", "delta_cmd"]
    assert SC.layout.proprio_columns() == ["v_odo", "delta_odo"]


@pytest.mark.parametrize("delta", [0.3, -0.45, 0.05])
def test_constant_steering_is_a_circle_of_radius_wheelbase_over_tan_delta(delta):
    x = np.array([[1.0, -2.0, 0.4]])
    v, dt = 1.3, 0.1
    R = CAR.wheelbase / np.tan(delta)  # signed: > 0 turning left
    center = x[0, :2] + R * np.array([-np.sin(x[0, 2]), np.cos(x[0, 2])])
    u = np.array([[v, delta]])
    pts = [x]
    for _ in range(200):
        pts.append(CAR.step(pts[-1], u, dt))
    p = np.concatenate(pts)
    assert np.allclose(np.hypot(*(p[:, :2] - center).T), abs(R), rtol=0, atol=1e-9)
    # the heading turns at v tan(delta) / L and stays tangent to the circle
    assert np.allclose(wrap(p[1:, 2] - p[:-1, 2]), v * np.tan(delta) / CAR.wheelbase * dt)
    radial = p[:, :2] - center
    tangent = np.stack([np.cos(p[:, 2]), np.sin(p[:, 2])], -1)
    assert np.allclose((radial * tangent).sum(-1), 0.0, atol=1e-9)


def test_straight_driving_and_the_arc_step_at_zero_turn_rate():
    s = arc_step(np.array([[0.0, 0.0, 0.3]]), np.array([2.0]), np.array([0.0]), 0.5)
    assert np.allclose(s, [[np.cos(0.3), np.sin(0.3), 0.3]])


def test_clip_applies_the_steering_angle_and_rate_limits_and_the_speed_limits():
    prev = np.array([[1.0, 0.0], [1.0, 0.5], [1.0, -0.2]])
    u = np.array([[5.0, 1.0], [-1.0, 0.0], [1.0, -0.25]])
    out = CAR.clip(u, prev)
    step = CAR.max_steer_rate * CAR.dt  # 0.3 rad per step
    assert np.allclose(out[:, 0], [2.0, 0.0, 1.0])
    assert np.allclose(out[:, 1], [step, 0.5 - step, -0.25])
    big = CAR.clip(np.array([[1.0, 2.0]]), np.array([[1.0, 0.5]]))
    assert big[0, 1] == CAR.max_steer  # the angle limit after the rate limit


def test_car_pure_pursuit_steers_to_the_same_curvature_as_the_unicycles():
    u = np.array([[1.0, 0.8], [2.0, -1.5]])
    d = to_steering(u, CAR.wheelbase)[:, 1]
    assert np.allclose(np.tan(d) / CAR.wheelbase, u[:, 1] / u[:, 0])


def _ekf_state(B=5, seed=0):
    rng = np.random.default_rng(seed)
    pose = rng.normal(size=(B, 3))
    ctx = ObserverContext.from_params(
        {"sig_v": np.full(B, 0.05), "sig_delta": np.full(B, 0.02), "sig_r": np.full(B, 0.1),
         "sig_b": np.full(B, 0.05)}, SC.landmark_xy, 0.02, CAR)
    st = BicycleEKF().init(pose, ctx)
    u = np.stack([rng.uniform(0.3, 2.0, B), rng.uniform(-0.5, 0.5, B)], -1)
    return st, u


def test_ekf_motion_jacobians_match_finite_differences():
    st, u = _ekf_state()
    new, F, G = BicycleEKF.jacobians(st, u)
    eps = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        hi = BicycleEKF.jacobians({**st, "pose": st["pose"] + e}, u)[0]
        lo = BicycleEKF.jacobians({**st, "pose": st["pose"] - e}, u)[0]
        fd = wrap(hi - lo) / (2 * eps)
        assert np.allclose(F[:, :, j], fd, rtol=0, atol=1e-7)
    dt = st["dt"][0]
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        fd = wrap(BicycleEKF.jacobians(st, u + e)[0] - BicycleEKF.jacobians(st, u - e)[0]) \
            / (2 * eps)
        assert np.allclose(G[:, :, j], fd, rtol=0, atol=1e-7)
    assert not np.allclose(G[:, :2, 1], 0.0)  # steering moves the position within a step
    # near straight driving (the small-arc branch) too
    u0 = u.copy()
    u0[:, 1] = 1e-7
    G0 = BicycleEKF.jacobians(st, u0)[2]
    fd = (BicycleEKF.jacobians(st, u0 + [0, 1e-6])[0] - BicycleEKF.jacobians(st, u0 - [0, 1e-6])[0]) / 2e-6
    assert np.allclose(G0[:, :, 1], fd, rtol=0, atol=1e-7) and dt > 0


def test_ekf_covariance_prediction_is_f_p_ft_plus_g_sigma_gt():
    st, u = _ekf_state(seed=3)
    _, F, G = BicycleEKF.jacobians(st, u)
    P = st["P"]
    S = np.stack([np.diag([a, b]) for a, b in zip(st["sv2"], st["sd2"], strict=True)])
    want = F @ P @ F.transpose(0, 2, 1) + G @ S @ G.transpose(0, 2, 1) + \
        np.diag([1e-8, 1e-8, 1e-6])
    got = BicycleEKF.predict(st, u)["P"]
    assert np.allclose(got, want, rtol=1e-12, atol=1e-15)
    assert np.array_equal(got, got.transpose(0, 2, 1))


def _clean_nominal():
    """The car's nominal condition with its unmodelled biases removed (the EKF's model)."""
    nom = load_conditions(axes=SC.axes).conditions["nominal"]
    return nom.replace(name="clean", speed_scale=1.0, steer_offset=0.0, dropout_len=0,
                       dropout_period=45)


def test_ekf_nees_and_nis_are_inside_chi_square_bounds_at_the_nominal_noise():
    B, T = 200, 220
    world = draw_world([_clean_nominal()] * B, list(range(B)), "nees", T, False, SC)
    # causal timing: z_k is taken at the state the EKF has predicted to (its model)
    log, _ = run_episodes(world, SC, "pure_pursuit", "causal")
    ctx = ObserverContext.from_params(world.params, SC.landmark_xy, SC.dt, CAR)
    ekf = EKF()
    st = ekf.init(log.states[:, 0].copy(), ctx)
    nees, nis, dof = np.empty((T, B)), np.zeros(T), np.zeros(T)
    for k in range(T):
        st, est, n, d = ekf.step_nis(st, log.u_odo[:, k], log.z[:, k], log.mask[:, k])
        e = est - log.target[:, k]
        e[:, 2] = wrap(e[:, 2])
        nees[k] = np.einsum("bi,bij,bj->b", e, np.linalg.inv(st["P"]), e)
        nis[k], dof[k] = n.sum(), d.sum()
    anees = nees[20:].mean(1)  # after the start transient, per step over the B runs
    lo, hi = chi2.ppf([0.005, 0.995], 3 * B) / B
    inside = ((anees >= lo) & (anees <= hi)).mean()
    assert inside >= 0.9, (inside, anees.mean())
    # NIS over all updates: its mean per degree of freedom near 1, inside the 99% bounds
    lo, hi = chi2.ppf([0.005, 0.995], dof[20:].sum()) / dof[20:].sum()
    assert lo <= nis[20:].sum() / dof[20:].sum() <= hi * 1.02


def test_ekf_beats_dr_and_dr_integrates_the_encoders():
    conds = load_conditions(axes=SC.axes).resolve("nominal,compound")
    world = draw_world(conds * 3, list(range(6)), "car", 150, True, SC)
    log, _ = run_episodes(world, SC, "pure_pursuit", "paper")
    ctx = ObserverContext.from_params(world.params, SC.landmark_xy, SC.dt, CAR)
    from wmbench.protocols.replay import run_observer

    dr, _ = run_observer(DeadReckoning(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask)
    ekf, _ = run_observer(EKF(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask)
    err = lambda e: np.linalg.norm(e[..., :2] - log.target[..., :2], axis=-1).mean()  # noqa
    assert err(ekf) < 0.5 * err(dr)
    # DR is the car's step on the encoders' (v, delta)
    s = log.states[:, 0]
    for k in range(3):
        s = CAR.step(s, log.u_odo[:, k], SC.dt)
        assert np.allclose(dr[:, k], s)


@pytest.mark.parametrize("name", ["dr", "ekf"])
def test_builtin_observers_pass_the_checker_on_the_car(name):
    from wmbench.observers import registry

    check_observer(registry.resolve(name, SC)[0].make(), scenario=SC)


def test_the_car_tracks_its_path_with_each_of_its_controllers():
    conds = load_conditions(axes=SC.axes).resolve("nominal")
    world = draw_world(conds * 2, [0, 1], "car-track", SC.steps, False, SC)
    for ctrl in ("pure_pursuit", "pure_pursuit_time", "stanley"):
        log, path = run_episodes(world, SC, ctrl, "paper")
        from wmbench.sim.crosstrack import cross_track

        ct = cross_track(path.xy, log.target[..., :2], closed=path.closed, kind="vertex")
        assert np.sqrt((ct**2).mean()) < 0.15, ctrl
        assert np.all(np.abs(log.u_cmd[..., 1]) <= CAR.max_steer + 1e-12)
        assert np.all(np.abs(np.diff(log.u_cmd[..., 1], axis=1)) <= 0.3 + 1e-12)


def _car_raw(**changes):
    import tomllib

    from wmbench.config import find_config

    raw = tomllib.loads(find_config("scenarios/car.toml").path.read_text())
    for path, v in changes.items():
        d = raw
        *head, last = path.split(".")
        for h in head:
            d = d[h]
        if v is None:
            d.pop(last)
        else:
            d[last] = v
    return raw


@pytest.mark.parametrize("changes, msg", [
    ({"plant.kind": "tank"}, "unknown plant 'tank'"),
    ({"plant.wheelbase": -1.0}, "wheelbase must be > 0"),
    ({"plant.max_steer": 2.0}, "max_steer must be > 0 and <= 1.5"),
    ({"plant.trailer": 1}, "unknown field(s) trailer"),
    ({"path.amplitude": 1.2}, "below the car's minimum turning radius"),
    ({"plant.max_steer_rate": 0.3}, "beyond the steering-rate limit"),
    ({"controller.kanayama": {"gains": [1, 2, 3]}}, "unknown field(s) kanayama"),
    ({"expert.randomization.slip": [0.9, 1.0]}, "no condition axis 'slip'"),
])
def test_bad_car_scenarios_are_one_clear_error(changes, msg):
    with pytest.raises(WmbenchError) as e:
        parse_scenario(_car_raw(**changes), "car.toml")
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_a_condition_axis_the_car_lacks_is_one_clear_error():
    raw = {"plant": "bicycle", "nominal": {**_clean_nominal().params(), "gyro_bias": 0.1}}
    with pytest.raises(WmbenchError, match="the bicycle plant has no condition axis "
                                           "'gyro_bias'"):
        parse_conditions(raw, "c.toml", SC.axes)
    with pytest.raises(WmbenchError, match="conditions are for plant 'unicycle'"):
        load_conditions(find_unicycle(), SC.axes)


def find_unicycle():
    from wmbench.config import find_config

    return find_config("conditions.toml").path


@pytest.mark.parametrize("args, msg", [
    (["closedloop", "--scenario", "car", "--controller", "kanayama", "-o", "ekf",
      "-c", "nominal", "--seeds", "1"], "does not drive the bicycle"),
    (["closedloop", "--scenario", "car", "-o", "ekf", "-c", "gyro_bias=0.1", "--seeds", "1"],
     "the bicycle plant has no condition axis 'gyro_bias'"),
])
def test_cli_bad_input_on_the_car_is_one_line_and_exit_2(args, msg, tmp_path):
    from typer.testing import CliRunner

    r = CliRunner().invoke(app, ["--store", str(tmp_path / "s"), *args])
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output


def _gyro_car():
    raw = _car_raw(**{"plant.proprio": "gyro"})
    raw["scenario"]["name"] = "car-gyro"
    r = raw["expert"]["randomization"]
    r.pop("sig_delta"), r.pop("steer_offset")
    r["sig_w"], r["gyro_bias"] = [0.02, 0.05], [-0.15, 0.15]
    return parse_scenario(raw, "car-gyro.toml")


def test_a_car_with_a_yaw_rate_gyro():
    sc = _gyro_car()
    car = sc.plant
    assert car.gyro and sc.layout.proprio_columns() == ["v_odo", "omega_odo"]
    assert sc.axes.conditions_file == "conditions_bicycle_gyro.toml"
    conds = load_conditions(axes=sc.axes).resolve("nominal,compound")
    world = draw_world(conds * 2, list(range(4)), "gyro", 120, True, sc)
    log, _ = run_episodes(world, sc, "pure_pursuit", "paper")
    # the gyro reads the yaw rate v tan(delta) / L plus its bias and noise
    u = log.u_cmd
    want = car.yaw_rate(u) + world.params["gyro_bias"][:, None] + \
        world.params["sig_w"][:, None] * world.odo_noise[..., 1]
    assert np.allclose(log.u_odo[..., 1], want)
    ctx = ObserverContext.from_params(world.params, sc.landmark_xy, sc.dt, car)
    from wmbench.protocols.replay import run_observer

    dr, _ = run_observer(DeadReckoning(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask)
    s = arc_step(log.states[:, 0], log.u_odo[:, 0, 0], log.u_odo[:, 0, 1], sc.dt)
    assert np.allclose(dr[:, 0], s)
    ekf, _ = run_observer(EKF(), log.states[:, 0], ctx, log.u_odo, log.z, log.mask)
    err = lambda e: np.linalg.norm(e[..., :2] - log.target[..., :2], axis=-1).mean()  # noqa
    assert err(ekf) < 0.5 * err(dr)
    for name in ("dr", "ekf"):
        from wmbench.observers import registry

        check_observer(registry.resolve(name, sc)[0].make(), scenario=sc)


def test_the_gyro_cars_ekf_input_jacobian_matches_finite_differences():
    sc = _gyro_car()
    B = 5
    rng = np.random.default_rng(1)
    ctx = ObserverContext.from_params(
        {"sig_v": np.full(B, 0.05), "sig_w": np.full(B, 0.02), "sig_r": np.full(B, 0.1),
         "sig_b": np.full(B, 0.05)}, sc.landmark_xy, 0.02, sc.plant)
    st = BicycleEKF().init(rng.normal(size=(B, 3)), ctx)
    u = np.stack([rng.uniform(0.3, 2.0, B), rng.uniform(-2.0, 2.0, B)], -1)
    _, _, G = BicycleEKF.jacobians(st, u)
    eps = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        fd = wrap(BicycleEKF.jacobians(st, u + e)[0] - BicycleEKF.jacobians(st, u - e)[0]) \
            / (2 * eps)
        assert np.allclose(G[:, :, j], fd, rtol=0, atol=1e-7)
