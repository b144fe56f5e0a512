"""wmbench/Track-v0: the environment driven by the scenario's controller is wmbench
closedloop bit for bit; Gymnasium's checker; the vector env against SyncVectorEnv; the
registration; bad keyword arguments."""

import importlib.metadata
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the gym extra (gymnasium>=1.2) is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import wmbench.gym  # noqa: E402, F401  (registers wmbench/Track-v0)
from wmbench import api  # noqa: E402
from wmbench.errors import WmbenchError  # noqa: E402
from wmbench.gym import ENV_ID  # noqa: E402
from wmbench.store import Store  # noqa: E402

WHOLE = {"terminate_at_end": False, "terminate_on_crash": False,  # wmbench's own episode
         "divergence_m": None}
SEEDS = [0, 1, 2]


def _closedloop_ct(observer, condition, seeds, store, scenario=None):
    ep = api.episode(scenario) if scenario else None
    res = api.closedloop(observer, condition, seeds, episode=ep, store=store)
    t = res.store.read("closedloop", res.units[0].key).to_pydict()
    return dict(zip(t["seed"], t["ct_rmse_m"], strict=True))


def _single_ct(kw, seed):
    env = gym.make(ENV_ID, **kw)
    env.reset(seed=seed)
    ct = []
    while True:
        _, _, term, trunc, info = env.step(env.unwrapped.expert_action())
        ct.append(info["cross_track_m"])
        if term or trunc:
            assert trunc and not term
            break
    ct = np.array(ct)
    assert len(ct) == env.unwrapped.config.episode.n_steps
    return float(np.sqrt((ct**2).mean()))


def _vector_ct(kw, seeds):
    v = gym.make_vec(ENV_ID, num_envs=len(seeds), vectorization_mode="vector_entry_point",
                     **kw)
    v.reset(seed=list(seeds))
    ct = []
    for _ in range(v.unwrapped.config.episode.n_steps):
        _, _, term, trunc, info = v.step(v.unwrapped.expert_action())
        ct.append(info["cross_track_m"])
        assert not term.any()
    assert trunc.all()
    ct = np.ascontiguousarray(np.array(ct).T)  # (runs, steps), as closedloop_metrics
    return dict(zip(seeds, np.sqrt((ct**2).mean(-1)).tolist(), strict=True))


@pytest.mark.parametrize("observer,condition,scenario", [
    ("ekf", "nominal", None), ("dr", "dropout_len=34", None), ("ekf", "nominal", "car"),
    ("dr", "nominal", "quadrotor"), ("learned", "nominal", None)])
def test_expert_driven_env_is_wmbench_closedloop(observer, condition, scenario, tmp_path,
                                                 tiny_trained, monkeypatch):
    store = Store(tmp_path / "s")
    if observer == "learned":
        models, store = tiny_trained
        monkeypatch.setenv("WMBENCH_MODELS", str(models))
        observer = "ssm_dr"
    want = _closedloop_ct(observer, condition, SEEDS, store, scenario)
    kw = dict(WHOLE, observer=observer, condition=condition, scenario=scenario, store=store)
    got = {s: _single_ct(kw, s) for s in SEEDS}
    assert got == want  # bit for bit
    assert _vector_ct(kw, SEEDS) == want


def test_reward_and_info_follow_their_definitions():
    env = gym.make(ENV_ID, effort_weight=0.5, **WHOLE)
    u = env.unwrapped
    env.reset(seed=3)
    for _ in range(30):
        a = u.expert_action() + np.array([0.0, 0.4])
        _, r, _, _, info = env.step(a)
        applied = u.runs.loop.u[0]
        assert np.array_equal(applied, np.clip(a, env.action_space.low, env.action_space.high))
        assert r == -(info["cross_track_m"] ** 2 + 0.5 * float((applied**2).sum()))
        assert np.array_equal(info["state"], u.runs.loop.s[0])


def test_progress_weight_rewards_the_arc_gained():
    env = gym.make(ENV_ID, progress_weight=2.0, **WHOLE)
    u = env.unwrapped
    _, info = env.reset(seed=1)
    before, gained = info["progress_m"], 0.0
    for _ in range(60):
        _, r, _, _, info = env.step(u.expert_action())
        applied = u.runs.loop.u[0]
        step = info["progress_m"] - before
        before = info["progress_m"]
        assert step >= 0.0
        gained += step
        assert r == -(info["cross_track_m"] ** 2 + 0.01 * float((applied**2).sum())) \
            + 2.0 * step
    assert gained > 3.0  # about 1 m/s for 6 s along the figure-eight
    env.reset(seed=1)
    for _ in range(60):  # standing still gains nothing
        _, r, _, _, info = env.step(np.zeros(2))
    assert info["progress_m"] == 0.0 and r == 0.0


def test_reset_seed_reproduces_the_world():
    env = gym.make(ENV_ID)

    def episode(seed):
        obs = [env.reset(seed=seed)[0]]
        for _ in range(40):
            obs.append(env.step(np.array([1.0, 0.5]))[0])
        return np.array(obs)

    assert np.array_equal(episode(4), episode(4))
    assert not np.array_equal(episode(4), episode(5))


def test_path_end_and_divergence_terminate():
    env = gym.make(ENV_ID)  # the paper's robot reaches the path's end early
    env.reset(seed=0)
    T = env.unwrapped.config.episode.n_steps
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(env.unwrapped.expert_action())
        steps += 1
        if term or trunc:
            break
    assert term and not trunc and steps < T
    xy = env.unwrapped.runs.loop.path.xy[0, -1]
    assert np.hypot(*(info["state"][:2] - xy)) <= 0.25
    env = gym.make(ENV_ID, divergence_m=0.5)
    env.reset(seed=0)
    for _ in range(T):  # straight ahead leaves the figure-eight
        _, _, term, _, info = env.step(np.array([2.5, 0.0]))
        if term:
            break
    assert term and info["cross_track_m"] > 0.5
    env = gym.make(ENV_ID, scenario="quadrotor", observer="dr", divergence_m=None)
    env.reset(seed=0)  # dead reckoning drifts until the quadrotor crashes
    while True:
        _, _, term, trunc, info = env.step(env.unwrapped.expert_action())
        if term or trunc:
            break
    assert term and env.unwrapped.runs.loop.dead[0]


def _fixable(ws):
    """The checker's warnings but its advice to normalize the action box (the box is the
    plant's actuator limits in their units: gymnasium.wrappers.RescaleAction rescales)."""
    return [str(w.message) for w in ws if "symmetric and normalized" not in str(w.message)]


@pytest.mark.parametrize("kw", [{}, {"obs_extra": ("proprio", "measurements")},
                                {"scenario": "quadrotor", "obs_extra": "measurements"}])
def test_check_env_passes(kw):
    env = gym.make(ENV_ID, **kw)
    with warnings.catch_warnings(record=True) as ws:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert _fixable(ws) == []


def test_vector_env_equals_sync_vector_env_step_for_step():
    N, kw = 4, {"divergence_m": 0.3}  # episodes end early: autoresets at distinct steps
    v = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **kw)
    s = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync", **kw)
    assert v.metadata["autoreset_mode"] == s.metadata["autoreset_mode"]
    assert np.array_equal(v.reset(seed=5)[0], s.reset(seed=5)[0])
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(400):
        a = v.unwrapped.expert_action() + rng.normal(0.0, 0.3, (N, 2))
        got, want = v.step(a), s.step(a)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(x, y)
        ended += int(got[2].sum() + got[3].sum())
    assert ended > N  # several episodes of each env, ended at different steps


def test_entry_point_and_module_id_register_the_env():
    code = ("import gymnasium as gym; e = gym.make('wmbench.gym:wmbench/Track-v0'); "
            "from gymnasium.utils.env_checker import check_env; check_env(e.unwrapped)")
    subprocess.run([sys.executable, "-c", code], check=True)
    eps = importlib.metadata.entry_points(group="gymnasium.envs")
    ep = {e.name: e for e in eps}["wmbench"]
    assert ep.value == "wmbench.gym:register_envs"
    ep.load()()  # what a Gymnasium that loads plug-ins calls: a no-op the second time
    assert ENV_ID in gym.envs.registry


def test_a_learned_observer_without_its_checkpoint_names_the_command(tmp_path, tiny_trained,
                                                                     monkeypatch):
    monkeypatch.setenv("WMBENCH_MODELS", str(tiny_trained[0]))
    with pytest.raises(WmbenchError, match=r"'ssm_dr' needs its trained checkpoint.*"
                                           r"wmbench .*train --model ssm_dr"):
        gym.make(ENV_ID, observer="ssm_dr", store=tmp_path / "empty")


@pytest.mark.parametrize("kw,words", [
    ({"scenario": "nope"}, ["'nope'", "paper"]),
    ({"condition": "nope"}, ["'nope'", "nominal"]),
    ({"observer": "nope"}, ["'nope'", "ekf"]),
    ({"effort_weight": -1.0}, ["effort_weight", "-1.0", ">= 0"]),
    ({"effort_weight": float("nan")}, ["effort_weight", "nan"]),
    ({"progress_weight": "1"}, ["progress_weight", "'1'"]),
    ({"obs_extra": ("pose",)}, ["'pose'", "proprio", "measurements"]),
    ({"divergence_m": 0}, ["divergence_m", "> 0"]),
    ({"seed": -1}, ["seed", "-1"]),
])
def test_bad_kwargs_raise_one_clear_error(kw, words):
    with pytest.raises(WmbenchError) as e:
        gym.make(ENV_ID, **kw)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg
    with pytest.raises(WmbenchError):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)
