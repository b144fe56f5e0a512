"""The hot paths equal their plain expressions bit for bit (issue 16)."""

import numpy as np

from wmbench.scenario import load_scenario
from wmbench.sim.controllers import PurePursuit, steer
from wmbench.sim.geometry import wrap
from wmbench.sim.sensing import sense


def plain_wrap(a):
    out = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(out == -np.pi, np.pi, out)


def test_wrap_is_np_mod_bit_for_bit():
    rng = np.random.default_rng(0)
    special = np.array([0.0, -0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi,
                        -2 * np.pi, 1e-300, -1e-300, 5e-324, -5e-324, np.nan])
    # arrays inside (-pi, pi) take wrap's short path: also at its edges (a + pi near 1e-12
    # and near 2 pi), where a result could round to -pi or pi
    edge = -np.pi + np.array([1e-12, 2e-12, 1e-11, 1e-13, 5e-13, 1.0])
    top = np.array([np.nextafter(np.pi, 0), np.nextafter(np.nextafter(np.pi, 0), 0), 3.0])
    for a in (rng.uniform(-4, 4, 10_000), rng.normal(0, 1e6, 10_000), special,
              np.nextafter(np.pi, 0) * np.arange(-5, 6), rng.uniform(-4, 4, (7, 3, 2)),
              rng.uniform(-3, 3, 10_000), edge, edge[:3], top, np.concatenate([edge, top]),
              rng.uniform(-3, 3, (4, 5))):
        got, want = wrap(a), plain_wrap(a)
        assert got.shape == want.shape and got.dtype == want.dtype
        assert got.tobytes() == want.tobytes()
    assert wrap(3 * np.pi) == plain_wrap(3 * np.pi) and np.ndim(wrap(1.0)) == 0


def plain_sense(s, params, active, in_outage, noise, landmarks):
    dx = landmarks[None, :, 0] - s[:, None, 0]
    dy = landmarks[None, :, 1] - s[:, None, 1]
    r_true = np.hypot(dx, dy)
    mask = active & (r_true <= params["sensor_range"][:, None]) & ~in_outage[:, None]
    r = r_true + params["sig_r"][:, None] * noise[..., 0]
    b = plain_wrap(np.arctan2(dy, dx) - s[:, None, 2] + params["sig_b"][:, None] * noise[..., 1])
    return np.where(mask[..., None], np.stack([r, b], axis=-1), 0.0), mask


def test_sense_equals_dense_expression():
    rng = np.random.default_rng(1)
    B, K = 300, 8
    lm = load_scenario("paper").landmark_xy
    s = np.concatenate([rng.uniform(-6, 6, (B, 2)), rng.uniform(-np.pi, np.pi, (B, 1))], 1)
    params = {"sensor_range": rng.uniform(2, 8, B), "sig_r": rng.uniform(0, 0.3, B),
              "sig_b": rng.uniform(0, 0.2, B)}
    active, outage = rng.random((B, K)) < 0.7, rng.random(B) < 0.3
    noise = rng.standard_normal((B, K, 2))
    z, m = sense(s, params, active, outage, noise, lm)
    z0, m0 = plain_sense(s, params, active, outage, noise, lm)
    assert np.array_equal(m, m0) and z.tobytes() == z0.tobytes()


def plain_pursuit_act(pp, idx, pose):
    b, n = np.arange(idx.shape[0]), pp.path.n
    for _ in range(n):
        near = np.hypot(*(pp.path.xy[b, idx] - pose[:, :2]).T) < pp.lookahead
        if pp.end == "wrap":
            if not near.any():
                break
            idx = np.where(near, (idx + 1) % n, idx)
        else:
            move = near & (idx < n - 1)
            if not move.any():
                break
            idx = np.where(move, idx + 1, idx)
    return idx, steer(pose, pp.path.xy[b, idx], pp.v_cmd, pp.lookahead)


def test_pure_pursuit_equals_plain_loop():
    rng = np.random.default_rng(2)
    sc = load_scenario("paper")
    B = 64
    path = sc.make_path(40, overrides={"amplitude": rng.uniform(0.5, 3.5, B),
                                       "laps": np.ones(B)})
    for end in ("stop", "wrap"):
        pp = PurePursuit(path, rng.uniform(0.5, 1.5, B), end=end)
        idx = rng.integers(0, 40, B)
        for _ in range(20):
            pose = np.concatenate([rng.normal(0, 2, (B, 2)), rng.uniform(-3, 3, (B, 1))], 1)
            want_idx, want_u = plain_pursuit_act(pp, idx.copy(), pose)
            st, u = pp.act({"idx": idx}, pose, 0)
            assert np.array_equal(st["idx"], want_idx) and u.tobytes() == want_u.tobytes()
            idx = st["idx"]
