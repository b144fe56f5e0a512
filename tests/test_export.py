"""wmbench export: TUM / KITTI / EuRoC files and the tidy table, read back to the numbers
the store holds (and, where evo is installed, evo's own APE)."""

import shutil
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
from cliutil import one_error_line, wm

from wmbench import api, poses

SCOPE = ["-o", "dr,ekf", "-c", "nominal,sig_r=0.5", "--seeds", "2"]


@pytest.mark.parametrize("fmt", poses.FORMATS)
def test_every_format_reads_back_the_poses(fmt):
    rng = np.random.default_rng(0)
    t = np.arange(30) * 0.1
    pose = np.column_stack([rng.normal(size=30) * 5, rng.normal(size=30) * 5,
                            rng.uniform(-np.pi, np.pi, 30)])
    pose[0, 2], pose[1, 2] = np.pi - 1e-12, -np.pi + 1e-12  # near the wrap
    t2, back = poses.read(fmt, poses.write(fmt, t, pose))
    np.testing.assert_array_equal(back[:, :2], pose[:, :2])  # 17 digits: the same floats
    d = np.angle(np.exp(1j * (back[:, 2] - pose[:, 2])))
    assert np.abs(d).max() < 1e-12
    if fmt != "kitti":
        np.testing.assert_allclose(t2, t, atol=1e-9)
    assert poses.ape_rmse(pose, back) == 0.0


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    out = tmp_path_factory.mktemp("out")
    r = wm(store, "export", "--out", str(out), *SCOPE, "--protocol",
           "replay,closedloop,rollout", "--H", "20", "--k", "inf")
    assert r.exit_code == 0, r.output
    return store, out


def _pair(out, fmt, stem):
    suffix = poses.SUFFIX[fmt]
    gt = poses.read(fmt, (out / fmt / f"{stem}_gt{suffix}").read_text())[1]
    est = poses.read(fmt, (out / fmt / f"{stem}_est{suffix}").read_text())[1]
    return gt, est


def test_files_give_the_stores_rmse(exported):
    store, out = exported
    for kind in ("replay", "closedloop"):
        rows = api.query(f"SELECT observer, condition, seed, pos_rmse_m FROM {kind}",
                         store=store).to_pylist()
        assert len(rows) == 8
        for r in rows:
            stem = f"{kind}_{r['observer']}_{r['condition']}_s{r['seed']}"
            for fmt in poses.FORMATS:
                gt, est = _pair(out, fmt, stem)
                assert poses.ape_rmse(gt, est) == pytest.approx(r["pos_rmse_m"], rel=1e-12)


def test_rollout_forks_give_the_rollout_scores(exported):
    store, out = exported
    t = pq.read_table(out / "tracks.parquet").to_pylist()
    last = {}
    for r in t:
        if r["protocol"] == "rollout" and r["step"] - r["fork"] == 20:
            key = (r["observer"], r["condition"], r["seed"])
            d2 = (r["x_est_m"] - r["x_true_m"]) ** 2 + (r["y_est_m"] - r["y_true_m"]) ** 2
            last.setdefault(key, []).append(d2)
    # the rollout artifacts of the same forks (export rolls them out again, storing none)
    api.rollout("dr,ekf", "nominal,sig_r=0.5", 2, grid=[(20, None)], store=store)
    rows = api.query("SELECT observer, condition, seed, pos_mse_m2 FROM rollout "
                     "WHERE h = 20", store=store).to_pylist()
    assert len(rows) == 8
    for r in rows:
        mse = np.mean(last[(r["observer"], r["condition"], r["seed"])])
        assert mse == pytest.approx(r["pos_mse_m2"], rel=1e-12)


def test_the_tidy_table_holds_every_pose(exported):
    _, out = exported
    t = pq.read_table(out / "tracks.parquet")
    assert t.column_names[:8] == ["protocol", "rollout", "observer", "condition", "seed",
                                  "fork", "step", "t_s"]
    protocols = set(t.column("protocol").to_pylist())
    assert protocols == {"replay", "closedloop", "rollout"}
    csv_lines = (out / "tracks.csv").read_text().count("\n")
    assert csv_lines == t.num_rows + 1


@pytest.mark.skipif(shutil.which("evo_ape") is None, reason="evo is not installed (optional)")
def test_evo_reads_the_files_and_agrees(exported):
    store, out = exported
    (row,) = api.query("SELECT pos_rmse_m FROM replay WHERE observer = 'ekf' AND "
                       "condition = 'nominal' AND seed = 0", store=store).to_pylist()
    stem = out / "tum" / "replay_ekf_nominal_s0"
    res = subprocess.run(["evo_ape", "tum", f"{stem}_gt.txt", f"{stem}_est.txt"],
                         capture_output=True, text=True, check=True)
    rmse = float(next(ln for ln in res.stdout.splitlines() if "rmse" in ln).split()[-1])
    assert rmse == pytest.approx(row["pos_rmse_m"], abs=5e-7)  # evo prints 6 decimals


def test_bad_export_requests_are_one_line(tmp_path):
    for args, needle in ((["--protocol", "replays"], "--protocol: unknown replays"),
                         (["--format", "csv"], "--format: unknown csv"),
                         (["--k", "0"], "--k")):
        line = one_error_line(wm(tmp_path, "export", "--out", str(tmp_path / "o"), *SCOPE,
                                 *args))
        assert needle in line
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    line = one_error_line(wm(tmp_path, "export", "--out", str(blocked / "x"), *SCOPE))
    assert "cannot create" in line
