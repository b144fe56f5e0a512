"""Training: loss goes down, checkpoints round-trip, cache hits, stacking changes nothing."""

import numpy as np
import pytest
import torch

from wmbench.learned.datasets import load_dataset
from wmbench.learned.observer import read_checkpoint
from wmbench.learned.train import make_job, plan_jobs, train_models, train_stack
from wmbench.protocols.replay import run_observer


def test_short_training_lowers_validation_loss(trained):
    _, _, st = trained
    for name in ("gru_dr", "gru_ekf", "ssm_dr", "ssm_ekf", "gru_ekf+lb"):
        s = st[name]
        assert s.status == "computed"
        assert s.best_val < s.init_val, name
        assert [h["epoch"] for h in s.history] == [0, 1, 2]
        vals = [h["val_loss"] for h in s.history[1:]]
        assert s.best_val == pytest.approx(min(vals))
        assert s.history[s.best_epoch]["best"]


def test_checkpoint_round_trip_and_history(trained):
    store, zoo, st = trained
    s = st["ssm_ekf-nomask"]
    arch, params, man = read_checkpoint(store, s.job.key)
    assert arch == zoo.entry("ssm_ekf-nomask").arch
    assert params["W_dbc"].shape == (33, 96) and params["W_in"].shape == (33, 32)
    assert man["best_epoch"] == s.best_epoch and man["feature_width"] == 33
    assert man["inputs"] == {"train": s.job.train.key, "val": s.job.val.key}
    hist = store.read("train_history", s.job.key).to_pylist()
    assert [h["epoch"] for h in hist] == [0, 1, 2]
    assert hist[s.best_epoch]["best"] and hist[0]["train_loss"] is None
    # the stored model reproduces the stored best validation loss
    ds = load_dataset(store, s.job.val)
    from wmbench.learned.observer import ResidualObserver

    obs = ResidualObserver("x", arch, params)
    est, _ = run_observer(obs, ds.pose0, ds.context(), ds.u_odo, ds.z, ds.mask)
    d = est - ds.target
    loss = (d[..., :2] ** 2).sum(-1).mean() + 0.5 * (1 - np.cos(d[..., 2])).mean()
    assert loss == pytest.approx(s.best_val, rel=1e-4)


def test_nonselective_ablation_keeps_input_gates_at_zero(trained):
    store, _, st = trained
    _, params, _ = read_checkpoint(store, st["ssm_dr-nosel"].job.key)
    assert (params["W_dbc"] == 0).all() and (params["W_in"] != 0).any()
    _, sel, _ = read_checkpoint(store, st["ssm_dr"].job.key)
    assert (sel["W_dbc"] != 0).any()


def test_retrain_is_a_cache_hit(trained):
    store, zoo, st = trained
    path = store.ref("checkpoint", st["gru_ekf"].job.key).path
    mtime = path.stat().st_mtime_ns
    again = train_models(store, zoo.resolve("gru_ekf,ssm_dr"), workers=1)
    assert [s.status for s in again] == ["cached", "cached"]
    assert path.stat().st_mtime_ns == mtime
    assert again[0].best_val == pytest.approx(st["gru_ekf"].best_val)
    cached, todo = plan_jobs(store, zoo.resolve("gru_ekf,gru_ekf@0,gru_ekf@5"), False)
    assert [j.name for j in cached] == ["gru_ekf"] and [j.name for j in todo] == ["gru_ekf@5"]


def test_same_inputs_same_weights_alone_or_stacked(trained, tmp_path):
    """Retraining from scratch (serially, alone, in a stack) reproduces the weights bit for bit."""
    store, zoo, _ = trained
    jobs = [make_job(zoo.entry(n)) for n in ("gru_dr", "gru_ekf", "gru_ekf+lb")]
    data = {u.key: load_dataset(store, u) for j in jobs for u in (j.train, j.val)}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        alone = train_stack([jobs[1]], data)[0]
        stacked = train_stack(jobs, data)[1]
    finally:
        torch.set_num_threads(threads)
    _, stored, _ = read_checkpoint(store, jobs[1].key)
    for n, v in stored.items():
        assert np.array_equal(alone["params"][n], v.numpy()), n
        assert np.array_equal(stacked["params"][n], v.numpy()), n
    assert alone["history"][1:] != [] and \
        [h["val_loss"] for h in alone["history"]] == [h["val_loss"] for h in stacked["history"]]


def test_parallel_workers_give_the_serial_weights(trained, tmp_path):
    store, zoo, st = trained
    from wmbench.store import Store

    other = Store(tmp_path / "par")
    res = train_models(other, zoo.resolve("gru_ekf,ssm_ekf"), workers=2)
    assert {s.status for s in res} == {"computed"}
    for s in res:
        _, a, _ = read_checkpoint(other, s.job.key)
        _, b, _ = read_checkpoint(store, s.job.key)
        assert all(np.array_equal(a[n], b[n]) for n in a), s.job.name
