"""The generalization study with a learned policy in the loop: the runner trains the
policy when it is missing, ranks replay vs rollouts vs policy-coupled rollouts (forks
driven by the policy) against closed loop under it, and reports it like any scenario."""

import json
from pathlib import Path

from tests.cliutil import wm

ROOT = Path(__file__).resolve().parents[2]
STUDY = """schema = 1
[generalization]
description = "the learned policy in the loop"
scenarios = ["paper-bc"]
seeds = 3
observers = "analytic"
conditions = "dropout_len=34,sig_r=0.5,gyro_bias=0.25"
ksweep_H = 20
ksweep_k = ["5", "inf"]
policy_selection = ["replay_pos", "rollout_pos_H20_kinf", "policy_pos_H20"]
boot = 100
perm = 100
seed_bootstrap = 10
seed_bootstrap_rest = 10
"""
TINY_BC = """
[policy.bc]
expert = "kanayama"
conditions = ["nominal"]
seeds = 3
hidden = 12
epochs = 150
lr = 2e-2
noise = [0.2, 0.2]
copies = 2
"""


def test_the_study_trains_the_policy_and_ranks_under_it(tmp_path, monkeypatch):
    models = tmp_path / "models.toml"
    models.write_text((ROOT / "tests" / "data" / "tiny_models.toml").read_text() + TINY_BC)
    monkeypatch.setenv("WMBENCH_MODELS", str(models))
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    store = tmp_path / "store"
    dry = wm(store, "study", "run", str(study), "--dry-run", "--json")
    assert dry.exit_code == 0, dry.output
    res = wm(store, "study", "run", str(study), "-q")
    assert res.exit_code == 0, res.output
    (pol,) = [json.loads(p.read_text()) for p in (store / "policy").glob("*.json")]
    assert pol["config"]["protocol"] == "policy-bc"
    # every closed loop, log and policy-coupled rollout ran under the trained policy
    for kind in ("closedloop", "trajectories"):
        for p in (store / kind).glob("*.json"):
            ep = json.loads(p.read_text())["config"]["episode"]
            if ep["controller"] == "kanayama":  # the policy's own training logs
                continue
            assert ep["controller"]["weights"] == pol["weights_sha256"], p
    modes = [json.loads(p.read_text())["config"] for p in (store / "rollout").glob("*.json")]
    assert {c["mode"] for c in modes} == {"measured", "policy"}
    assert {c.get("controller") for c in modes if c["mode"] == "policy"} == {"bc"}
    out = tmp_path / "report"
    rep = wm(store, "report", "--study", str(study), "--out", str(out), "-q")
    assert rep.exit_code == 0, rep.output
    md = (out / "index.md").read_text()
    assert ("Replay vs rollouts vs policy-coupled rollouts (closed loop: bc; policy-coupled "
            "rollouts: bc)") in md
    section = md.split("Replay vs rollouts vs policy-coupled rollouts")[1].split("\n## ")[0]
    for m in ("replay_pos", "rollout_pos_H20_kinf", "policy_pos_H20"):
        assert m in section
    # warm: nothing trained or computed again
    before = {p: p.stat().st_mtime_ns for p in store.rglob("*.parquet")}
    assert wm(store, "study", "run", str(study), "-q").exit_code == 0
    assert {p: p.stat().st_mtime_ns for p in store.rglob("*.parquet")} == before
