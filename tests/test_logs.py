"""wmbench replay --log: a run wmbench did not simulate, in wmbench's log layout and in
UTIAS MRCLAM's, aligned, replayed, keyed by content; bad logs are one line."""

import json

import numpy as np
import pytest
from cliutil import one_error_line, wm

from wmbench import api

LANDMARKS = {11: (3.0, 2.0), 12: (-2.5, 3.0), 13: (0.5, -3.0), 14: (-3.0, -2.0)}
SIG_R, SIG_B = 0.05, 0.02


def _drive(seed=0, T=60.0):
    """A unicycle on a wide circle: ground truth at 100 Hz, noisy odometry at about 33 Hz
    with jittered time stamps, range-bearing measurements at about 5 Hz."""
    rng = np.random.default_rng(seed)
    tg = np.arange(0.0, T, 0.01)
    v, w = 0.4, 0.15
    th = w * tg
    gt = np.column_stack([tg, v / w * np.sin(th), v / w * (1 - np.cos(th)), th])
    to = np.cumsum(rng.uniform(0.025, 0.035, int(T / 0.03)))
    to = to[to < T - 0.1]
    odo = np.column_stack([to, v + rng.normal(0, 0.02, to.size), w + rng.normal(0, 0.01,
                                                                                to.size)])
    rows = []
    for t in np.arange(0.1, T - 0.1, 0.2):
        x, y, a = np.interp(t, tg, gt[:, 1]), np.interp(t, tg, gt[:, 2]), w * t
        for lid, (lx, ly) in LANDMARKS.items():
            r = np.hypot(lx - x, ly - y) + rng.normal(0, SIG_R)
            b = np.angle(np.exp(1j * (np.arctan2(ly - y, lx - x) - a))) + rng.normal(0, SIG_B)
            rows.append((t + rng.uniform(0, 0.005), lid, r, b))
    rows.sort()
    return gt, odo, np.array(rows)


def _csv(path, header, rows):
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def wmbench_log(folder, gt=True, **edits):
    g, o, m = _drive()
    folder.mkdir(parents=True, exist_ok=True)
    _csv(folder / "odometry.csv", ["t", "v", "omega"], edits.get("odometry", o))
    _csv(folder / "measurements.csv", ["t", "landmark", "range_m", "bearing_rad"],
         edits.get("measurements", m))
    _csv(folder / "landmarks.csv", ["landmark", "x_m", "y_m"],
         [(k, *xy) for k, xy in LANDMARKS.items()])
    if gt:
        _csv(folder / "groundtruth.csv", ["t", "x_m", "y_m", "theta_rad"], g)
    (folder / "log.toml").write_text(
        f"dt = 0.05\n[noise]\nsig_v = 0.02\nsig_w = 0.01\nsig_r = {SIG_R}\nsig_b = {SIG_B}\n")
    return folder


def mrclam_log(folder, robot=2):
    """The same run in MRCLAM's layout: landmark subjects map to barcodes, and one
    measurement of another robot's barcode (ignored)."""
    g, o, m = _drive()
    folder.mkdir(parents=True, exist_ok=True)
    bar = {s: 100 + s for s in (*range(1, 6), *LANDMARKS)}
    (folder / "Barcodes.dat").write_text("# Subject #  Barcode #\n" + "".join(
        f"{s}\t{b}\n" for s, b in bar.items()))
    (folder / "Landmark_Groundtruth.dat").write_text("# Subject # x y x-sd y-sd\n" + "".join(
        f"{s} {x!r} {y!r} 0.001 0.001\n" for s, (x, y) in LANDMARKS.items()))

    def dat(name, rows):
        (folder / name).write_text("# header\n" + "".join(
            " ".join(repr(float(v)) for v in r) + "\n" for r in rows))

    dat(f"Robot{robot}_Groundtruth.dat", g)
    dat(f"Robot{robot}_Odometry.dat", o)
    meas = [(t, bar[int(s)], r, b) for t, s, r, b in m] + [(m[3, 0], bar[1], 2.0, 0.1)]
    dat(f"Robot{robot}_Measurement.dat", sorted(meas))
    (folder / "log.toml").write_text(
        f"[noise]\nsig_v = 0.02\nsig_w = 0.01\nsig_r = {SIG_R}\nsig_b = {SIG_B}\n")
    return folder


def _rows(res):
    return {r["observer"]: r for r in json.loads(res.stdout)["rows"]}


def test_a_log_is_replayed_scored_and_keyed_by_content(tmp_path):
    log = wmbench_log(tmp_path / "log")
    r = wm(tmp_path / "store", "replay", "-o", "dr,ekf", "--log", str(log), "--json")
    assert r.exit_code == 0, r.output
    rows = _rows(r)
    assert rows["ekf"]["n_steps"] == rows["dr"]["n_steps"] > 1000
    assert 0 < rows["ekf"]["pos_rmse_m"] < rows["dr"]["pos_rmse_m"]
    assert rows["ekf"]["pos_rmse_m"] < 0.2
    # the EKF's noise model is the generator's: NIS per dof near 1, most updates inside
    assert 0.6 < rows["ekf"]["nis_per_dof"] < 1.6 and rows["ekf"]["nis_in_95"] > 0.85
    assert rows["dr"]["nis_per_dof"] is None  # no innovations to report
    again = wm(tmp_path / "store", "replay", "-o", "dr,ekf", "--log", str(log), "--json")
    assert _rows(again) == rows
    logs = list((tmp_path / "store" / "log").glob("*.parquet"))
    assert len(logs) == 1
    (log / "odometry.csv").write_text((log / "odometry.csv").read_text().replace(
        "0.4", "0.41", 1))  # another log: another key
    wm(tmp_path / "store", "replay", "-o", "ekf", "--log", str(log), "-q")
    assert len(list((tmp_path / "store" / "log").glob("*.parquet"))) == 2


def test_without_ground_truth_the_nis_still_scores(tmp_path):
    log = wmbench_log(tmp_path / "log", gt=False)
    res = api.replay_log("dr,ekf", log, store=tmp_path / "store")
    rows = {r["observer"]: r for r in res.rows}
    assert np.isnan(rows["ekf"]["pos_rmse_m"]) and rows["ekf"]["n_updates"] > 100
    assert 0.5 < rows["ekf"]["nis_per_dof"] < 2.0


def test_an_mrclam_folder_gives_the_same_numbers(tmp_path):
    a = _rows(wm(tmp_path / "s1", "replay", "-o", "dr,ekf", "--log",
                 str(wmbench_log(tmp_path / "w")), "--json", "--dt", "0.05"))
    folder = mrclam_log(tmp_path / "m", robot=2)
    r = wm(tmp_path / "s2", "replay", "-o", "dr,ekf", "--log", str(folder), "--robot", "2",
           "--dt", "0.05", "--json")
    assert r.exit_code == 0, r.output
    b = _rows(r)
    for obs in ("dr", "ekf"):
        assert b[obs]["pos_rmse_m"] == pytest.approx(a[obs]["pos_rmse_m"], rel=1e-9)
    from wmbench.logs import read_log

    assert read_log(folder, 2).ignored == 1  # the other robot's barcode
    line = one_error_line(wm(tmp_path / "s2", "replay", "--log", str(folder), "--robot", "7"))
    assert "--robot must be one of 1..5" in line


@pytest.mark.parametrize("defect, needle", [
    ("column", "missing column(s) omega"),
    ("unsorted", "time stamps must increase; t goes back"),
    ("duplicate", "time stamps must increase; t repeats"),
    ("landmark", "landmark 99"),
    ("nan", "not finite"),
    ("folder", "not a folder"),
    ("missing", "no measurements.csv"),
])
def test_a_bad_log_is_one_line(tmp_path, defect, needle):
    log = wmbench_log(tmp_path / "log")
    g, o, m = _drive()
    if defect == "column":
        (log / "odometry.csv").write_text("t,v\n0.0,0.4\n0.1,0.4\n")
    elif defect == "unsorted":
        o[[3, 4]] = o[[4, 3]]
        wmbench_log(log, odometry=o)
    elif defect == "duplicate":
        o[4, 0] = o[3, 0]
        wmbench_log(log, odometry=o)
    elif defect == "landmark":
        m[5, 1] = 99
        wmbench_log(log, measurements=m)
    elif defect == "nan":
        m[7, 2] = np.nan
        wmbench_log(log, measurements=m)
    elif defect == "folder":
        log = log / "odometry.csv"
    elif defect == "missing":
        (log / "measurements.csv").unlink()
    store = tmp_path / "store"
    line = one_error_line(wm(store, "replay", "-o", "ekf", "--log", str(log)))
    assert needle in line
    assert not (store / "log").exists()  # nothing stored from a bad log
