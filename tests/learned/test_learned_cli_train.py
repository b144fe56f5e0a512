"""CLI: wmbench train / models, learned observers in replay and closedloop, bad input."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from cliutil import one_error_line, wm
from typer.testing import CliRunner

runner = CliRunner()




def test_train_then_cache_hit_then_use(tiny, tmp_path):
    args = ["train", "--model", "gru_ekf", "--curriculum", "tinylb", "--seed", "1",
            "--workers", "1", "--json"]
    r1 = wm(tmp_path, *args)
    assert r1.exit_code == 0, r1.output
    (m1,) = json.loads(r1.stdout)["models"]
    assert m1["model"] == "gru_ekf+lb@1" and m1["status"] == "computed"
    assert m1["best_val_loss"] < m1["init_val_loss"]
    r2 = wm(tmp_path, *args)
    (m2,) = json.loads(r2.stdout)["models"]
    assert m2["status"] == "cached" and m2["key"] == m1["key"]
    r3 = wm(tmp_path, "train", "--model", "gru_ekf+lb@1", "--workers", "1")
    assert r3.exit_code == 0 and "1 cached (cache hit), 0 trained" in r3.stderr
    # usable by name next to the analytic observers
    r4 = wm(tmp_path, "replay", "-o", "ekf,gru_ekf+lb@1", "-c", "nominal", "--seeds", "2",
            "--steps", "30", "--json")
    assert r4.exit_code == 0, r4.output
    rows = json.loads(r4.stdout)["summary"]
    assert {r["observer"] for r in rows} == {"ekf", "gru_ekf+lb@1"}
    r5 = wm(tmp_path, "closedloop", "-o", "dr,gru_ekf+lb@1", "-c", "nominal", "--seeds", "2",
            "--steps", "30", "--json")
    assert r5.exit_code == 0, r5.output
    keys = {a["key"] for a in json.loads(r5.stdout)["artifacts"]}
    assert len(keys) == 2
    # the closed-loop units hash the checkpoint's weights (bound by the planner)
    man = json.loads((tmp_path / "closedloop" / f"{sorted(keys)[0]}.json").read_text())
    learned = [m for m in (man,) if m["config"]["observer"]["name"] == "gru_ekf+lb@1"]
    for m in learned:
        assert m["config"]["observer"]["weights"] == m1["weights_sha256"]
        assert m["inputs"] == {"checkpoint": m1["key"]}


def test_missing_checkpoint_names_the_train_command(tiny, tmp_path):
    line = one_error_line(wm(tmp_path, "closedloop", "-o", "dr,gru_ekf", "-c", "nominal",
                             "--seeds", "2"))
    assert "no checkpoint for gru_ekf" in line
    assert f"wmbench --store {tmp_path} train --model gru_ekf" in line
    line = one_error_line(wm(tmp_path, "replay", "-o", "ssm_ekf+lb@2", "--seeds", "2"))
    assert "train --model ssm_ekf+lb@2" in line


@pytest.mark.parametrize("args, msg", [
    (["--model", "lstm_ekf"], "unknown model 'lstm_ekf'"),
    (["--model", "gru_ekf", "--curriculum", "huge-9000"], "unknown curriculum 'huge-9000'"),
    (["--zoo", "nope"], "unknown model group 'nope'"),
    ([], "give exactly one of --model NAME or --zoo GROUP"),
    (["--model", "gru_ekf", "--zoo", "primary"], "give exactly one of"),
    (["--zoo", "primary", "--seed", "1"], "--curriculum and --seed go with --model"),
    (["--model", "gru_ekf", "--workers", "0"], "--workers must be in 1..64"),
])
def test_train_bad_input(tiny, tmp_path, args, msg):
    assert msg in one_error_line(wm(tmp_path, "train", *args))
    assert not (tmp_path / "checkpoint").exists()


def test_unknown_observer_still_lists_learned_names(tiny, tmp_path):
    line = one_error_line(wm(tmp_path, "replay", "-o", "gru_ekf_typo", "--seeds", "2"))
    assert "unknown observer 'gru_ekf_typo'" in line and "gru_ekf" in line


def test_corrupted_checkpoint(trained_copy, tiny):
    store, _, st = trained_copy
    key = st["ssm_ekf"].key
    path = store.ref("checkpoint", key).path
    path.write_bytes(path.read_bytes()[: 100])
    line = one_error_line(wm(store.root, "replay", "-o", "ssm_ekf", "--seeds", "2"))
    assert f"checkpoint/{key}" in line and "damaged" in line and "train --model ssm_ekf" in line
    # train sees the damage and retrains it (saying so)
    r = wm(store.root, "train", "--model", "ssm_ekf", "--workers", "1", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["models"][0]["status"] == "computed"
    assert "recomputing damaged artifact" in r.stderr
    assert wm(store.root, "replay", "-o", "ssm_ekf", "--seeds", "2", "--steps", "30").exit_code == 0


def _rewrite(store, key, table):
    """Replace a checkpoint's tensors through the store (a valid artifact with bad content)."""
    man = store.manifest("checkpoint", key)
    extra = {k: man[k] for k in ("label", "slot", "model", "best_epoch", "feature_width",
                                 "weights_sha256") if k in man}
    store.write("checkpoint", key, table.drop_columns(["artifact"]), man["config"],
                man["inputs"], extra=extra)


def test_checkpoint_with_wrong_feature_width(trained_copy, tiny):
    store, _, st = trained_copy
    key = st["gru_ekf"].key
    dr = pq.read_table(store.ref("checkpoint", st["gru_dr"].key).path)
    _rewrite(store, key, dr)  # a 39-feature model under a 42-feature key
    line = one_error_line(wm(store.root, "closedloop", "-o", "gru_ekf", "--seeds", "2",
                             "--steps", "30"))
    assert "feature width 39, but the model needs 42" in line
    # a checkpoint whose values do not fill its shapes
    t = pq.read_table(store.ref("checkpoint", st["ssm_dr"].key).path)
    vals = t.column("values").to_pylist()
    vals[0] = vals[0][:-1]
    t = t.set_column(t.column_names.index("values"), "values", pa.array(vals, pa.list_(pa.float32())))
    _rewrite(store, st["ssm_dr"].key, t)
    line = one_error_line(wm(store.root, "replay", "-o", "ssm_dr", "--seeds", "2"))
    assert "corrupted" in line and "values for shape" in line


def test_dry_run_and_models_listing(trained_copy, tiny):
    store, _, st = trained_copy
    r = wm(store.root, "train", "--zoo", "some", "--dry-run", "--json")
    assert r.exit_code == 0
    arts = json.loads(r.stdout)["artifacts"]
    assert {a["status"] for a in arts if a["kind"] == "checkpoint"} == {"cached"}
    r = wm(store.root, "train", "--model", "gru_ekf@9,ssm_dr", "--dry-run")
    assert r.exit_code == 0 and "1 model(s) would be trained, 1 are cached" in r.stdout
    assert not any(store.root.glob("checkpoint/*.tmp*"))
    store.ref("checkpoint", st["ssm_ekf"].key).manifest_path.unlink()
    r = wm(store.root, "models", "--json")
    rows = {m["model"]: m for m in json.loads(r.stdout)["models"]}
    assert rows["gru_ekf"]["status"] == "trained" and rows["gru_ekf"]["key"] == st["gru_ekf"].key
    assert rows["ssm_ekf"]["status"] == "missing"
    assert rows["ssm_ekf"]["train_command"] == "wmbench train --model ssm_ekf"
    r = wm(store.root, "models")
    assert r.exit_code == 0 and "gru_ekf+lb" in r.stdout and "1 missing" in r.stdout


def test_models_show_the_validation_curve_and_flag_a_best_last_epoch(trained_copy, tiny):
    """Every trained checkpoint's validation curve and best epoch come from its stored
    train_history; a model whose best epoch is its last is flagged (it may still be
    improving)."""
    from wmbench.runs.kinds.learned import TrainHistory

    store, _, st = trained_copy
    rows = {m["model"]: m for m in json.loads(wm(store.root, "models", "--json").stdout)
            ["models"] if m["status"] == "trained"}
    assert rows
    for m in rows.values():
        hist = store.read("train_history", m["key"]).to_pylist()
        assert m["val_loss"] == [r["val_loss"] for r in sorted(hist, key=lambda r: r["epoch"])]
        assert m["epochs"] == len(m["val_loss"]) - 1
        assert m["best_epoch"] == 1 + int(np.argmin(m["val_loss"][1:]))
        assert m["best_is_last"] == (m["best_epoch"] == m["epochs"])
    out = wm(store.root, "models").stdout
    flagged = [n for n, m in rows.items() if m["best_is_last"]]
    for m in rows.values():
        line = next(x for x in out.splitlines() if f" {m['key']} " in x)
        assert (f"{m['best_epoch']}/{m['epochs']} ⚑" in line) == m["best_is_last"], line
    assert ("best validation loss came at the last epoch" in out) == bool(flagged)
    h = TrainHistory("m", 3, 3, (1.0, 0.5, 0.4, 0.3), (None, 1.0, 0.9, 0.8))
    assert h.best_is_last and h.best_val_loss == 0.3
    assert not TrainHistory("m", 3, 2, (1.0, 0.5, 0.3, 0.4), (None,) * 4).best_is_last


def test_retrained_weights_change_downstream_keys(trained_copy, tiny):
    """A checkpoint with other weights under the same key (retrained with other code, say)
    makes every downstream unit stale: 'weights changed'; the old artifact stays."""
    from wmbench.learned.checkpoints import params_table, read_params, weights_sha256

    store, _, st = trained_copy
    args = ["closedloop", "-o", "gru_dr", "-c", "nominal", "--seeds", "2", "--steps", "30"]
    r1 = wm(store.root, *args, "--json")
    (a1,) = json.loads(r1.stdout)["artifacts"]
    key = st["gru_dr"].key
    params = {n: v * 1.01 for n, v in read_params(store, key).items()}
    man = store.manifest("checkpoint", key)
    store.write("checkpoint", key, params_table(params), man["config"], man["inputs"],
                extra={**{k: man[k] for k in ("label", "slot", "best_epoch", "feature_width")},
                       "weights_sha256": weights_sha256(params)})
    r2 = wm(store.root, *args, "--dry-run", "--json")
    (s2,) = [a for a in json.loads(r2.stdout)["artifacts"] if a["kind"] == "closedloop"]
    assert s2["status"] == "stale" and s2["reason"] == "weights changed"
    (a3,) = json.loads(wm(store.root, *args, "--json").stdout)["artifacts"]
    assert a3["status"] == "computed" and a3["key"] != a1["key"]
    assert store.exists("closedloop", a1["key"])


def test_piped_train_prints_a_line_per_unit_and_stacked_models_their_share(tiny, tmp_path):
    """Piped (no bar can be drawn), each written unit is one stderr line; models trained
    in one stack show their share of its time and the stack's own."""
    r = wm(tmp_path, "train", "--model", "gru_ekf,gru_dr", "--seed", "3", "--workers", "1")
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("[")]
    n = len(lines)
    assert n >= 3  # the datasets and both checkpoints
    assert all(ln.startswith(f"[{i}/{n}] ") and ln.endswith(" s)") for i, ln in
               enumerate(lines, start=1))
    ckpts = [ln for ln in lines if " checkpoint " in ln]
    assert {ln.split(" checkpoint ")[1].split(" written")[0] for ln in ckpts} == \
        {"gru_ekf@3", "gru_dr@3"}
    assert "stack" in r.stdout and "2 models" in r.stdout
    rows = json.loads(wm(tmp_path, "train", "--model", "gru_ekf,gru_dr", "--seed", "3",
                         "--workers", "1", "--json").stdout)["models"]
    for row in rows:
        assert row["stack_size"] == 2
        assert row["stack_wall_s"] == pytest.approx(2 * row["wall_s"], abs=2e-3)
    quiet = wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2", "-q")
    assert quiet.stderr == ""
