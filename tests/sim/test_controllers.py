"""Controllers on every path family, their end/timing conventions, and today's defaults.

Tracking with the TRUE pose on a noise-free unicycle (unicycle_step, clip_controls with
the default limits v in [0, 2.5], omega in [-3, 3]), dt = 0.1 s, 220 steps, from the
first sample with the path heading; v_cmd = the path's own mean speed. Max cross-track
(m) to the polyline of the samples (sim.crosstrack.cross_track_bruteforce; an open
path's polyline is not closed), measured (m):

                         pp   pp_stop       ppt  ppt_path       kan  kan_path      stan stan_wrap
figure8               0.073     0.073     0.089     0.220     0.038     0.027     0.137     0.137
circle                0.023     0.034     0.024     0.040     0.007     0.017     0.074     0.074
ellipse               0.038     0.042     0.043     0.110     0.020     0.014     0.081     0.081
racetrack             0.046     0.046     0.049     0.046     0.015     0.021     0.073     0.073
wp_smooth_closed      0.009     0.025     0.016     0.025     0.004     0.009     0.046     0.046
wp_polygon_closed     0.194     0.801     0.222     0.254     0.207     0.207     0.279     0.279
wp_smooth_open        0.052     0.052     0.060     0.052     0.013     0.025     0.097     0.097

bound (m), the test's BOUNDS (measured x 1.25, at least + 0.02 m):

                         pp   pp_stop       ppt  ppt_path       kan  kan_path      stan stan_wrap
figure8                0.10      0.10      0.12      0.28      0.06      0.05      0.18      0.18
circle                 0.05      0.06      0.05      0.07      0.03      0.04      0.10      0.10
ellipse                0.06      0.07      0.07      0.14      0.04      0.04      0.11      0.11
racetrack              0.07      0.07      0.07      0.07      0.04      0.05      0.10      0.10
wp_smooth_closed       0.03      0.05      0.04      0.05      0.03      0.03      0.07      0.07
wp_polygon_closed      0.25      1.01      0.28      0.32      0.26      0.26      0.35      0.35
wp_smooth_open         0.08      0.08      0.08      0.08      0.04      0.05      0.13      0.13

pp = pure pursuit (end="wrap"), pp_stop (end="stop"), ppt / ppt_path = time-indexed
pure pursuit timing="speed" / "path", kan / kan_path = Kanayama timing="speed" / "path",
stan = Stanley (end="stop"), stan_wrap (end="wrap"). Paths: figure8 = the paper
lemniscate (A = 3 m, N = 220); circle R = 2 m, 2 laps; ellipse 3.5 x 2 m; racetrack
straights 4 m, R = 1.5 m; the waypoint loops (a hexagon through a smooth spline, a
4 m square as a polygon) are driven one lap; the open spline (23.6 m) is sampled 260
times so its samples outrun the episode. The square's 90-degree corners dominate its
row: every controller cuts or overshoots them. pp_stop's 0.80 m there is its end
convention: the index reaches N-1 one lookahead early, the robot passes the final
point along the straight edge with it nearly dead behind (sin(alpha) ~ 0), so it
drives on for the last ~14 steps before turning back. ppt_path on the figure8 and
ellipse: the goal moves at the path's own, varying speed while the robot drives at
the constant v_cmd.
"""


import numpy as np
import pytest

from wmbench.sim.controllers import (
    CONTROLLERS,
    KANAYAMA_GAINS,
    LOOKAHEAD,
    Kanayama,
    PurePursuit,
    Stanley,
    TimeIndexedPurePursuit,
    controller_params,
    make_controller,
    steer,
)
from wmbench.sim.crosstrack import cross_track_bruteforce
from wmbench.sim.geometry import DT, clip_controls, unicycle_step, wrap
from wmbench.sim.reference import (
    lemniscate,
    make_path,
    start_pose,
    waypoints_length,
)

HEXA = np.array([[3.0, 0.0], [1.5, 2.5], [-1.5, 2.8], [-3.2, 0.0], [-1.5, -2.6], [1.8, -2.4]])
SQUARE = np.array([[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]])
HOOK = np.array([[-4.0, -3.0], [0.0, -3.5], [3.5, -2.0], [3.5, 1.0], [0.0, 1.0], [-3.0, 2.0],
                 [-2.0, 4.0], [1.0, 4.2]])
T = 220

FAMILIES = {
    "figure8": ("figure8", {"amplitude": 3.0}, 220),
    "circle": ("circle", {"radius": 2.0, "laps": 2}, 220),
    "ellipse": ("ellipse", {"a": 3.5, "b": 2.0}, 220),
    "racetrack": ("racetrack", {"straight": 4.0, "radius": 1.5}, 220),
    "wp_smooth_closed": ("waypoints", {"points": HEXA, "closed": True,
                                       "speed": waypoints_length(HEXA, True) / (220 * DT)}, 220),
    "wp_polygon_closed": ("waypoints", {"points": SQUARE, "closed": True, "smooth": False,
                                        "speed": 16.0 / (220 * DT)}, 220),
    "wp_smooth_open": ("waypoints", {"points": HOOK, "speed": 0.8}, 260),
}
VARIANTS = {
    "pp": ("pure_pursuit", {}),
    "pp_stop": ("pure_pursuit", {"end": "stop"}),
    "ppt": ("pure_pursuit_time", {}),
    "ppt_path": ("pure_pursuit_time", {"timing": "path"}),
    "kan": ("kanayama", {}),
    "kan_path": ("kanayama", {"timing": "path"}),
    "stan": ("stanley", {}),
    "stan_wrap": ("stanley", {"end": "wrap"}),
}
# family: bound (m) per variant, in VARIANTS order (measured values in the module docstring)
BOUNDS = {
    "figure8": (0.10, 0.10, 0.12, 0.28, 0.06, 0.05, 0.18, 0.18),
    "circle": (0.05, 0.06, 0.05, 0.07, 0.03, 0.04, 0.10, 0.10),
    "ellipse": (0.06, 0.07, 0.07, 0.14, 0.04, 0.04, 0.11, 0.11),
    "racetrack": (0.07, 0.07, 0.07, 0.07, 0.04, 0.05, 0.10, 0.10),
    "wp_smooth_closed": (0.03, 0.05, 0.04, 0.05, 0.03, 0.03, 0.07, 0.07),
    "wp_polygon_closed": (0.25, 1.01, 0.28, 0.32, 0.26, 0.26, 0.35, 0.35),
    "wp_smooth_open": (0.08, 0.08, 0.08, 0.08, 0.04, 0.05, 0.13, 0.13),
}


def family_path(name):
    fam, params, n = FAMILIES[name]
    return make_path(fam, params, n, DT)


def mean_speed(path):
    return float(path.speed[0].mean())


def drive(path, ctrl, n_steps=T, noise=0.0, seed=0):
    """Episode from the start pose; the controller sees the true pose (+ white noise).

    Returns states (B, T+1, 3), commands (B, T, 2) (unclipped) and the per-step states.
    """
    B = path.xy.shape[0]
    rng = np.random.default_rng(seed)
    st, s = ctrl.init(B), start_pose(path)
    states, us, cstates = [s], [], []
    for k in range(n_steps):
        seen = s + noise * rng.standard_normal(s.shape)
        st, u = ctrl.act(st, seen, k)
        us.append(u)
        cstates.append(st)
        s = unicycle_step(s, *clip_controls(u).T)
        states.append(s)
    return np.stack(states, 1), np.stack(us, 1), cstates


def polyline_distance(path, p):
    """Distance to the samples' polyline, closed only where the samples close."""
    return cross_track_bruteforce(path.xy, p, closed=bool(path.closed))


def max_cross_track(family, variant):
    path = family_path(family)
    name, params = VARIANTS[variant]
    ctrl = make_controller(name, path, np.array([mean_speed(path)]), T, **params)
    states, _, _ = drive(path, ctrl)
    return float(polyline_distance(path, states[..., :2]).max())


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("family", list(FAMILIES))
def test_tracking_bound(family, variant):
    bound = BOUNDS[family][list(VARIANTS).index(variant)]
    assert max_cross_track(family, variant) <= bound


# ------------------------------------------------------------------ today's controllers
class LegacyPurePursuit:
    """Today's (pre-conventions) controllers, verbatim apart from the names."""

    def __init__(self, path, v_cmd):
        self.path, self.v_cmd = path, v_cmd

    def init(self, batch):
        return {"idx": np.zeros(batch, dtype=np.int64)}

    def act(self, state, pose, k):
        idx = state["idx"].copy()
        b = np.arange(idx.shape[0])
        for _ in range(self.path.n):
            near = np.hypot(*(self.path.xy[b, idx] - pose[:, :2]).T) < 0.8
            if not near.any():
                break
            idx = np.where(near, (idx + 1) % self.path.n, idx)
        return {"idx": idx}, legacy_steer(pose, self.path.xy[b, idx], self.v_cmd)


def legacy_steer(pose, goal, v):
    alpha = wrap(np.arctan2(goal[:, 1] - pose[:, 1], goal[:, 0] - pose[:, 0]) - pose[:, 2])
    return np.stack([v, v * 2.0 * np.sin(alpha) / 0.8], axis=-1)


class LegacyTimeIndexed:
    def __init__(self, path, v_cmd, n_steps):
        self.path, self.v_cmd, self.n_steps = path, v_cmd, n_steps

    def goals(self):
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * 0.1 + 0.8
        return self.path.at_arc(s)[0]

    def init(self, batch):
        return {"goals": self.goals()}

    def act(self, state, pose, k):
        return state, legacy_steer(pose, state["goals"][:, k], self.v_cmd)


class LegacyKanayama:
    def __init__(self, path, v_cmd, n_steps):
        self.path, self.v_cmd, self.n_steps = path, v_cmd, n_steps

    def init(self, batch):
        s = self.v_cmd[:, None] * np.arange(self.n_steps)[None, :] * 0.1
        p, th, kappa = self.path.at_arc(s)
        return {"ref": np.concatenate([p, th[..., None]], axis=-1), "kappa": kappa}

    def act(self, state, pose, k):
        kx, ky, kth = (1.5, 6.0, 3.0)
        ref = state["ref"][:, k]
        dx, dy = ref[:, 0] - pose[:, 0], ref[:, 1] - pose[:, 1]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        eth = wrap(ref[:, 2] - pose[:, 2])
        v_ref = self.v_cmd
        w_ref = v_ref * state["kappa"][:, k]
        v = v_ref * np.cos(eth) + kx * ex
        w = w_ref + v_ref * (ky * ey + kth * np.sin(eth))
        return state, np.stack([v, w], axis=-1)


LEGACY = {"pure_pursuit": lambda p, v, n: LegacyPurePursuit(p, v),
          "pure_pursuit_time": LegacyTimeIndexed, "kanayama": LegacyKanayama}


def _same(a, b):
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", list(LEGACY))
@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_defaults_reproduce_todays_controllers_bit_for_bit(name, noise):
    rng = np.random.default_rng(11)
    amp, v = np.r_[3.0, rng.uniform(2.5, 3.5, 5)], np.r_[1.0, rng.uniform(0.9, 1.2, 5)]
    path = lemniscate(amp, 220)
    n_steps = 300  # past the lap: pure pursuit wraps
    want_s, want_u, _ = drive(path, LEGACY[name](path, v, n_steps), n_steps, noise, seed=4)
    for ctrl in (make_controller(name, path, v, n_steps),
                 {"pure_pursuit": lambda: PurePursuit(path, v),
                  "pure_pursuit_time": lambda: TimeIndexedPurePursuit(path, v, n_steps),
                  "kanayama": lambda: Kanayama(path, v, n_steps)}[name]()):
        got_s, got_u, _ = drive(path, ctrl, n_steps, noise, seed=4)
        assert _same(got_u, want_u) and _same(got_s, want_s)
    if name == "pure_pursuit_time":
        assert _same(make_controller(name, path, v, 220).goals(),
                     LegacyTimeIndexed(path, v, 220).goals())


def test_default_parameters_and_helpers_unchanged():
    rng = np.random.default_rng(2)
    pose, goal, v = rng.normal(size=(7, 3)), rng.normal(size=(7, 2)), rng.uniform(0.5, 2, 7)
    assert _same(steer(pose, goal, v), legacy_steer(pose, goal, v))
    assert LOOKAHEAD == 0.8 and KANAYAMA_GAINS == (1.5, 6.0, 3.0)
    path = lemniscate(np.array([3.0]), 220)
    assert PurePursuit(path, v[:1]).end == "wrap" and PurePursuit(path, v[:1]).lookahead == 0.8
    assert TimeIndexedPurePursuit(path, v[:1], 5).timing == "speed"
    assert Kanayama(path, v[:1], 5).timing == "speed"
    assert Kanayama(path, v[:1], 5).gains == KANAYAMA_GAINS
    u = rng.normal(0, 4, (50, 2))
    want = np.stack([np.clip(u[:, 0], 0.0, 2.5), np.clip(u[:, 1], -3.0, 3.0)], -1)
    assert _same(clip_controls(u), want)
    got = clip_controls(u, v_limits=(-1.0, 1.0), omega_limits=(-0.5, 2.0))
    assert _same(got, np.stack([np.clip(u[:, 0], -1, 1), np.clip(u[:, 1], -0.5, 2)], -1))


# ------------------------------------------------------------------ pure pursuit ends
def _paper_run(end):
    path = lemniscate(np.array([3.0]), 220)
    ctrl = PurePursuit(path, np.array([1.0]), end=end)
    states, us, cstates = drive(path, ctrl)
    return path, states, us, np.array([c["idx"][0] for c in cstates])


def test_pure_pursuit_stop_pins_the_index_and_circles_the_final_point():
    path, states, _, idx = _paper_run("stop")
    n = path.n
    assert (np.diff(idx) >= 0).all() and idx.max() == n - 1
    at_end = idx == n - 1
    assert at_end.mean() >= 0.10  # the path's own speed is 0.83 m/s: v = 1 arrives early
    assert at_end[np.argmax(at_end):].all()  # once there, it stays there
    tail = states[0, 1:][at_end]  # the poses after the steps spent at the final sample
    assert np.hypot(*(tail[:, :2] - path.xy[0, -1]).T).max() < 2.5  # stays near the point
    turned = np.abs(np.unwrap(tail[:, 2])[-1] - tail[0, 2])
    assert turned > np.pi  # and circles it


def test_pure_pursuit_wrap_wraps_onto_the_next_lap():
    path, states, _, idx = _paper_run("wrap")
    n = path.n
    drops = np.flatnonzero(np.diff(idx) < 0)
    assert len(drops) == 1 and idx[drops[0]] >= n - 20 and idx[drops[0] + 1] < 20
    unwrapped = idx + n * (np.arange(len(idx)) > drops[0])
    assert (np.diff(unwrapped) >= 0).all()
    assert polyline_distance(path, states[..., :2]).max() < 0.15  # on to a second lap


def test_pure_pursuit_lookahead_parameter():
    path = lemniscate(np.array([3.0]), 220)
    short = PurePursuit(path, np.array([1.0]), lookahead=0.4)
    _, us, cstates = drive(path, short, 5)
    pose = start_pose(path)
    idx = cstates[0]["idx"]
    assert np.hypot(*(path.xy[0, idx[0]] - pose[0, :2])) >= 0.4
    assert np.hypot(*(path.xy[0, idx[0] - 1] - pose[0, :2])) < 0.4
    assert np.allclose(us[:, 0], steer(pose, path.xy[0, idx], np.array([1.0]), 0.4))


# ------------------------------------------------------------------ time-indexed timings
def _goal_index_bruteforce(path, n_steps, lookahead):
    B, N = path.arc.shape
    out = np.empty((B, n_steps), dtype=int)
    for b in range(B):
        for k in range(n_steps):
            kk = min(k, N - 1)
            js = [j for j in range(N) if path.arc[b, j] >= path.arc[b, kk] + lookahead]
            out[b, k] = js[0] if js else N - 1
    return out


@pytest.mark.parametrize("lookahead", [0.8, 0.25, 3.0])
def test_path_timed_goal_index_equals_the_definition(lookahead):
    paths = [
        lemniscate(np.array([3.0, 2.5]), 220),
        make_path("waypoints", {"points": HOOK, "speed": [1.5, 0.7]}, 200, DT),  # ends early
        make_path("waypoints", {"points": SQUARE, "closed": True, "smooth": False}, 90, DT),
        make_path("ellipse", {"a": 3.0, "b": 1.0, "laps": 1.5}, 120, DT),
    ]
    for path in paths:
        n_steps = path.n + 25  # past the last sample: kk = N - 1
        v = np.ones(path.xy.shape[0])
        ctrl = TimeIndexedPurePursuit(path, v, n_steps, lookahead=lookahead, timing="path")
        want = _goal_index_bruteforce(path, n_steps, lookahead)
        assert np.array_equal(ctrl.goal_index(), want)
        b = np.arange(path.xy.shape[0])[:, None]
        goals = ctrl.goals()
        assert goals.shape == (path.xy.shape[0], n_steps, 2)
        assert np.array_equal(goals, path.xy[b, want])
        st = ctrl.init(len(v))
        pose = start_pose(path)
        for k in (0, path.n - 1, n_steps - 1):
            _, u = ctrl.act(st, pose, k)
            assert np.array_equal(u, steer(pose, path.xy[b[:, 0], want[:, k]], v, lookahead))


def test_speed_timed_goals_use_the_lookahead_field():
    path = lemniscate(np.array([3.0]), 220)
    v = np.array([1.0])
    ctrl = TimeIndexedPurePursuit(path, v, 30, lookahead=1.3)
    s = v[:, None] * np.arange(30)[None, :] * DT + 1.3
    assert np.array_equal(ctrl.goals(), path.at_arc(s)[0])
    with pytest.raises(ValueError, match="timing='path'"):
        ctrl.goal_index()


# ------------------------------------------------------------------ Kanayama timings
def test_kanayama_path_timing_uses_the_path_sample():
    path = make_path("ellipse", {"a": np.array([3.0, 2.0]), "b": 1.5}, 50, DT)
    n_steps = 70
    gains = (1.2, 5.0, 2.5)
    ctrl = Kanayama(path, np.array([0.3, 9.0]), n_steps, gains=gains, timing="path")
    st = ctrl.init(2)
    rng = np.random.default_rng(5)
    for k in (0, 17, 49, 50, 69):
        pose = np.c_[rng.normal(0, 2, (2, 2)), rng.uniform(-3, 3, 2)]
        _, u = ctrl.act(st, pose, k)
        kk = min(k, path.n - 1)
        ref = np.c_[path.xy[:, kk], path.heading[:, kk]]
        v_ref, w_ref = path.speed[:, kk], path.omega[:, kk]
        dx, dy = ref[:, 0] - pose[:, 0], ref[:, 1] - pose[:, 1]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ex, ey, eth = c * dx + s * dy, -s * dx + c * dy, wrap(ref[:, 2] - pose[:, 2])
        kx, ky, kth = gains
        want = np.c_[v_ref * np.cos(eth) + kx * ex, w_ref + v_ref * (ky * ey + kth * np.sin(eth))]
        assert np.allclose(u, want, rtol=0, atol=1e-12)  # v_cmd plays no part


def test_kanayama_path_timing_stops_at_the_end_of_an_open_path():
    path = make_path("waypoints", {"points": HOOK, "speed": 1.5}, 220, DT)  # 23.6 m in 15.7 s
    ctrl = Kanayama(path, np.array([1.5]), T, timing="path")
    states, us, _ = drive(path, ctrl)
    k_end = int(np.argmax(path.speed[0] == 0))  # the path's samples stop at its end
    assert 0 < k_end < T - 20
    # it stops there, up to the lateral lag it had (v_ref = 0 leaves no way to steer it out)
    assert np.hypot(*(states[0, -1, :2] - HOOK[-1])) < 0.1
    assert np.abs(clip_controls(us[0, k_end + 10 :])).max() < 1e-3
    assert polyline_distance(path, states[..., :2]).max() < 0.1


# ------------------------------------------------------------------ Stanley
def _line(n=80):
    return make_path("waypoints", {"points": [[-4.0, 0.0], [4.0, 0.0]], "smooth": False}, n, DT)


def test_stanley_steers_back_toward_the_path():
    path = _line()
    ctrl = Stanley(path.take(np.zeros(4, int)), np.ones(4))
    poses = np.array([[-3.0, 0.5, 0.0], [-3.0, -0.5, 0.0], [-3.0, 0.0, 0.3], [-3.0, 0.0, -0.3]])
    _, u = ctrl.act(ctrl.init(4), poses, 0)
    assert u[0, 1] < 0 < u[1, 1]  # left of the path -> turn right, and vice versa
    assert u[2, 1] < 0 < u[3, 1]  # heading left of the path -> turn right
    assert np.allclose(u[:, 0], 1.0)
    e = np.array([0.5, -0.5, 0.0, 0.0])
    psi = -poses[:, 2]
    delta = np.clip(psi + np.arctan2(-ctrl.gain * e, ctrl.softening + 1.0), -1.2, 1.2)
    assert np.allclose(u[:, 1], np.tan(delta) / ctrl.wheelbase)
    _, far = ctrl.act(ctrl.init(1), np.array([[-3.0, 3.0, 0.0]]), 0)
    assert np.isclose(far[0, 1], np.tan(-ctrl.max_steer) / ctrl.wheelbase)  # clipped


def test_stanley_index_is_forward_only_within_its_window():
    path = _line()  # samples every 0.1 m from x = -4
    ctrl = Stanley(path, np.array([1.0]), window=20)
    st = ctrl.init(1)
    at = np.array([[1.0, 0.0, 0.0]])  # sample 50
    seen = []
    for _ in range(4):
        st, _ = ctrl.act(st, at, 0)
        seen.append(int(st["idx"][0]))
    assert seen == [19, 38, 50, 50]  # at most window - 1 samples per step
    st, _ = ctrl.act(st, np.array([[-3.0, 0.0, 0.0]]), 0)  # back to sample 10
    assert st["idx"][0] == 50
    st, _ = ctrl.act({"idx": np.array([75])}, np.array([[9.0, 0.0, 0.0]]), 0)
    assert st["idx"][0] == path.n - 1  # end="stop" pins it at the last sample
    circle = make_path("circle", {"radius": 2.0}, 100, DT)
    wrap_ctrl = Stanley(circle, np.array([1.0]), end="wrap")
    st, _ = wrap_ctrl.act({"idx": np.array([97])}, np.array([[*circle.xy[0, 3], 0.0]]), 0)
    assert st["idx"][0] == 3
    stop_ctrl = Stanley(circle, np.array([1.0]))
    st, _ = stop_ctrl.act({"idx": np.array([97])}, np.array([[*circle.xy[0, 3], 0.0]]), 0)
    assert st["idx"][0] == 99


# ------------------------------------------------------------------ batching, factory
@pytest.mark.parametrize("name, params", [
    ("pure_pursuit", {"end": "stop"}), ("pure_pursuit", {"lookahead": 0.5}),
    ("pure_pursuit_time", {"timing": "path"}), ("kanayama", {"timing": "path"}),
    ("stanley", {}), ("stanley", {"end": "wrap", "window": 5}),
])
def test_batched_equals_one_run_at_a_time(name, params):
    amp, v = np.array([3.0, 2.6, 3.3]), np.array([1.0, 0.8, 1.2])
    path = lemniscate(amp, 120)
    states, us, _ = drive(path, make_controller(name, path, v, 150, **params), 150, 0.2, seed=3)
    for b in range(3):
        one = path.take(np.array([b]))
        # the same noise draws: replay run b's seen poses through a one-run controller
        rng = np.random.default_rng(3)
        ctrl = make_controller(name, one, v[b : b + 1], 150, **params)
        st, s = ctrl.init(1), start_pose(one)
        for k in range(150):
            seen = s + 0.2 * rng.standard_normal((3, 3))[b : b + 1]
            st, u = ctrl.act(st, seen, k)
            assert np.allclose(u, us[b : b + 1, k], rtol=0, atol=1e-12)
            s = unicycle_step(s, *clip_controls(u).T)
        assert np.allclose(s, states[b : b + 1, -1], rtol=0, atol=1e-12)


def test_make_controller_names_and_params():
    assert CONTROLLERS == ("pure_pursuit", "pure_pursuit_time", "kanayama", "stanley",
                           "cascade")  # cascade: the quadrotor's (wmbench.sim.plants)
    path = lemniscate(np.array([3.0]), 50)
    v = np.array([1.0])
    kinds = {"pure_pursuit": PurePursuit, "pure_pursuit_time": TimeIndexedPurePursuit,
             "kanayama": Kanayama, "stanley": Stanley}
    for name in kinds:
        assert isinstance(make_controller(name, path, v, 50), kinds[name])
    c = make_controller("stanley", path, v, 50, gain=2.0, end="wrap")
    assert c.gain == 2.0 and c.end == "wrap" and c.wheelbase == 0.25
    assert make_controller("kanayama", path, v, 50, gains=(1, 2, 3)).gains == (1, 2, 3)
    assert controller_params("pure_pursuit") == ("lookahead", "end")
    assert controller_params("pure_pursuit_time") == ("lookahead", "timing", "dt")
    assert controller_params("kanayama") == ("gains", "timing", "dt")
    with pytest.raises(ValueError, match="unknown controller 'mpc'"):
        make_controller("mpc", path, v, 50)
    with pytest.raises(ValueError, match="unknown parameter.*timing.*accepted: lookahead, end"):
        make_controller("pure_pursuit", path, v, 50, timing="path")
    with pytest.raises(ValueError, match="accepted: gain, softening, wheelbase, max_steer, end"):
        make_controller("stanley", path, v, 50, lookahead=1.0)


@pytest.mark.parametrize("name, params, match", [
    ("pure_pursuit", {"end": "bounce"}, "end must be one of"),
    ("pure_pursuit", {"lookahead": 0.0}, "lookahead must be"),
    ("pure_pursuit_time", {"timing": "clock"}, "timing must be one of"),
    ("pure_pursuit_time", {"lookahead": -1.0}, "lookahead must be"),
    ("kanayama", {"timing": "clock"}, "timing must be one of"),
    ("kanayama", {"gains": (1.0, 2.0)}, "gains must be three"),
    ("stanley", {"gain": 0.0}, "gain must be"),
    ("stanley", {"wheelbase": -0.1}, "wheelbase must be"),
    ("stanley", {"softening": -1.0}, "softening must be"),
    ("stanley", {"max_steer": 2.0}, "max_steer must be < pi/2"),
    ("stanley", {"window": 0}, "window must be"),
    ("stanley", {"end": "loop"}, "end must be one of"),
])
def test_controller_parameter_validation(name, params, match):
    path = lemniscate(np.array([3.0]), 50)
    with pytest.raises(ValueError, match=match):
        make_controller(name, path, np.array([1.0]), 50, **params)


if __name__ == "__main__":  # print the measured table for the docstring
    print(f"{'family':18s}" + "".join(f"{v:>10s}" for v in VARIANTS))
    for fam in FAMILIES:
        print(f"{fam:18s}" + "".join(f"{max_cross_track(fam, v):10.3f}" for v in VARIANTS))
