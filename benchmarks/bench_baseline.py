"""DR + EKF closed loop: a plain per-run numpy loop against the batched library (issue 16).

    python benchmarks/bench_baseline.py [--seeds 30] [--baseline-seeds 2] [--repeats 5]

The baseline is the straightforward way to write one closed-loop run of the ``paper``
scenario (pure pursuit whose progress index stops at the last sample, vertex cross-track,
the authors' outage windows and landmark map): one run at a time, numpy over the K
landmarks, 3 x 3 matrices for the EKF, a Python loop over the steps and over the observed
landmarks of the sequential update. It draws each run's noise with the library's own
``draw_run`` (so the runs are the same runs) and asserts that it reproduces the library's
per-run ct_rmse_m; the maximum absolute difference is printed.

Then, side by side, in one process:

(a) the baseline, ms per (observer, run), extrapolated to 2 observers x 24 conditions x
    ``--seeds`` seeds;
(b) the batched library in-process (noise draw, episodes, metrics) for that sweep,
    observer-steps per second;
(c) the whole ``wmbench closedloop --observers dr,ekf --conditions sweep24 --seeds N``
    process, cold, in an empty temporary store (subprocess wall time), and the process
    floor ``wmbench --version``; where PYTHONDONTWRITEBYTECODE is set (every process then
    compiles wmbench's modules), also (c') with the bytecode cache an install would have.

BLAS/OpenMP are pinned to one thread, here and in the subprocess ("on one core").
Figures are medians of ``--repeats`` runs; the load average is printed with them.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from wmbench.config import Condition, load_conditions  # noqa: E402
from wmbench.observers.analytic import EKF, DeadReckoning  # noqa: E402
from wmbench.protocols.episode import run_episodes  # noqa: E402
from wmbench.protocols.metrics import closedloop_metrics  # noqa: E402
from wmbench.scenario import Scenario, load_scenario  # noqa: E402
from wmbench.sim.noise import draw_run, draw_world, run_seed_sequence  # noqa: E402

WMBENCH = Path(sys.executable).with_name("wmbench")
TOL_M = 1e-9  # max |baseline - library| of ct_rmse_m


# ------------------------------------------------------------------ the plain baseline
def wrap(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    out = (a + math.pi) % (2 * math.pi) - math.pi
    return math.pi if out == -math.pi else out


def wrap_v(a: np.ndarray) -> np.ndarray:
    out = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(out == -np.pi, np.pi, out)


def figure8(amplitude: float, n: int, dt: float) -> tuple[np.ndarray, float]:
    """Gerono lemniscate samples (n, 2) and the start heading, one lap over n steps."""
    w = 2 * np.pi / (n * dt)
    t = np.arange(n) * dt
    xy = np.stack([amplitude * np.sin(w * t), amplitude / 2 * np.sin(2 * w * t)], axis=1)
    return xy, math.atan2(amplitude * w, amplitude * w)  # tangent at t = 0


def closed_loop_run(observer: str, cond: Condition, noise: dict, sc: Scenario) -> float:
    """One closed-loop run of ``observer`` ("dr" or "ekf"); returns ct_rmse_m."""
    T, dt, ld = noise["odo_noise"].shape[0], sc.dt, sc.controller_kwargs("pure_pursuit")[
        "lookahead"]
    path, th0 = figure8(sc.path_numbers()["amplitude"], T, dt)
    n = len(path)
    lm = sc.landmark_xy
    v_cmd = float(noise["v_cmd"])
    (v_lo, v_hi), (w_lo, w_hi) = sc.v_limits, sc.omega_limits
    # outage windows [phase + j period, + dropout_len), none before the phase
    k = np.arange(T)
    ln, per, ph = int(cond.dropout_len), int(cond.dropout_period), int(noise["phase"])
    outage = (np.mod(k - ph, per) < ln) & (ln > 0) & (k >= ph)

    s = np.array([path[0, 0], path[0, 1], th0])  # true pose
    est = s.copy()  # what the controller sees
    idx = 0
    if observer == "ekf":
        P = np.diag([0.05, 0.05, 0.02])
        qv = (cond.sig_v * dt) ** 2
        Q = np.diag([qv, qv, (cond.sig_w * dt) ** 2 + 1e-6])
        R = np.diag([cond.sig_r**2, cond.sig_b**2])
    true_xy = np.empty((T, 2))
    for k in range(T):
        # pure pursuit on the estimate, progress index stopping at the last sample
        while idx < n - 1 and math.hypot(path[idx, 0] - est[0], path[idx, 1] - est[1]) < ld:
            idx += 1
        alpha = wrap(math.atan2(path[idx, 1] - est[1], path[idx, 0] - est[0]) - est[2])
        v = min(max(v_cmd, v_lo), v_hi)
        w = min(max(v_cmd * 2.0 * math.sin(alpha) / ld, w_lo), w_hi)
        # odometry and the measurement at the current true pose
        n_odo = noise["odo_noise"][k]
        vo = cond.slip * v + cond.sig_v * n_odo[0]
        wo = w + cond.gyro_bias + cond.sig_w * n_odo[1]
        d = lm - s[:2]
        r_true = np.hypot(d[:, 0], d[:, 1])
        seen = noise["active"] & (r_true <= cond.sensor_range) & (not outage[k])
        n_z = noise["meas_noise"][k]
        z_r = r_true + cond.sig_r * n_z[:, 0]
        z_b = wrap_v(np.arctan2(d[:, 1], d[:, 0]) - s[2] + cond.sig_b * n_z[:, 1])
        # the observer
        th = est[2]
        if observer == "dr":
            est = np.array([est[0] + vo * math.cos(th) * dt, est[1] + vo * math.sin(th) * dt,
                            wrap(th + wo * dt)])
        else:
            F = np.array([[1.0, 0.0, -vo * math.sin(th) * dt],
                          [0.0, 1.0, vo * math.cos(th) * dt],
                          [0.0, 0.0, 1.0]])
            est = np.array([est[0] + vo * math.cos(th) * dt, est[1] + vo * math.sin(th) * dt,
                            wrap(th + wo * dt)])
            P = F @ P @ F.T + Q
            for i in np.flatnonzero(seen):  # sequential updates, in landmark order
                dx, dy = lm[i, 0] - est[0], lm[i, 1] - est[1]
                q = max(dx * dx + dy * dy, 1e-12)
                r = math.sqrt(q)
                H = np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])
                PHt = P @ H.T
                S = H @ PHt + R
                K = PHt @ np.linalg.inv(S)
                e = np.array([z_r[i] - r, wrap(z_b[i] - (math.atan2(dy, dx) - est[2]))])
                est = est + K @ e
                est[2] = wrap(est[2])
                P = P - K @ PHt.T
        true_xy[k] = s[:2]  # scored at the measured (pre-move) state
        s = np.array([s[0] + v * math.cos(s[2]) * dt, s[1] + v * math.sin(s[2]) * dt,
                      wrap(s[2] + w * dt)])
    # cross-track to the nearest path sample
    diff = true_xy[:, None, :] - path[None, :, :]
    ct = np.sqrt((diff**2).sum(-1)).min(axis=1)
    return float(np.sqrt(np.mean(ct**2)))


def baseline(runs: list[tuple[str, Condition, int]], sc: Scenario, T: int) -> np.ndarray:
    """ct_rmse_m of each (observer, condition, seed), one run after another."""
    out = np.empty(len(runs))
    for j, (obs, cond, seed) in enumerate(runs):
        noise = draw_run(cond.params(), run_seed_sequence("closedloop", cond.name, seed), T, sc,
                         False)
        out[j] = closed_loop_run(obs, cond, noise, sc)
    return out


# ------------------------------------------------------------------ the library
def library(conds: list[Condition], seeds: list[int], sc: Scenario, T: int
            ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Batched DR + EKF closed loop of runs (conds[i], seeds[i]); metrics (2 B rows: DR then
    EKF) and the wall time of each phase."""
    t0 = time.perf_counter()
    world = draw_world(conds, seeds, "closedloop", T, False, sc)
    t1 = time.perf_counter()
    log, path = run_episodes(world, sc, "pure_pursuit", "paper", [DeadReckoning(), EKF()],
                             record_sensing=False)  # as `wmbench closedloop` runs it
    t2 = time.perf_counter()
    m, _ = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage, sc.cross_track,
                              sc.dt)
    t3 = time.perf_counter()
    return m, {"noise": t1 - t0, "episodes": t2 - t1, "metrics": t3 - t2, "total": t3 - t0}


def process(exe: str, args: list[str], env: dict[str, str] | None = None) -> float:
    """Wall time of one wmbench process (command line ``exe``) in a fresh empty store."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([*shlex.split(exe), "--store", d, *args], check=True,
                       stdout=subprocess.DEVNULL, env=env)
        return time.perf_counter() - t0


def med(xs: list[float]) -> str:
    return f"median {statistics.median(xs):.3f} s (min {min(xs):.3f}, max {max(xs):.3f}, " \
           f"{len(xs)} runs)"


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=30, help="seeds of the sweep (a, b, c)")
    ap.add_argument("--baseline-seeds", type=int, default=2,
                    help="seeds per condition the baseline runs (and checks); scaled up")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--wmbench", default=str(WMBENCH),
                    help="the wmbench command line of (c) (see benchmarks/with_tree.py)")
    a = ap.parse_args()
    sc = load_scenario("paper")
    T = sc.steps
    conds = load_conditions().resolve("sweep24")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}, numpy {np.__version__}, 1 BLAS thread; "
          f"{load()}")
    n_runs = 2 * len(conds) * a.seeds
    print(f"sweep: 2 observers (dr, ekf) x {len(conds)} conditions x {a.seeds} seeds x {T} "
          f"steps = {n_runs} runs, {n_runs * T:,} observer-steps (scenario {sc.name})")

    # correctness: the baseline reproduces the library on the sampled runs
    bs = list(range(a.baseline_seeds))
    sample = [(o, c, s) for o in ("dr", "ekf") for c in conds for s in bs]
    ref, _ = library([c for c in conds for _ in bs], [s for _ in conds for s in bs], sc, T)
    lib = ref["ct_rmse_m"]  # DR rows, then EKF rows
    times, got = [], None
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        got = baseline(sample, sc, T)
        times.append(time.perf_counter() - t0)
    diff = float(np.abs(got - lib).max())
    print(f"check: baseline vs library ct_rmse_m on {len(sample)} runs: max |diff| "
          f"{diff:.3e} m (tolerance {TOL_M:g})")
    assert diff <= TOL_M, f"baseline does not reproduce the library: {diff} m"

    per_run = statistics.median(times) / len(sample)
    base_total = per_run * n_runs
    print(f"(a) baseline, one run at a time: {per_run * 1e3:.2f} ms/run "
          f"({med(times)} for {len(sample)} runs) -> {T / per_run:,.0f} observer-steps/s; "
          f"sweep extrapolated {base_total:.1f} s; {load()}")

    cs = [c for c in conds for _ in range(a.seeds)]
    ss = [s for _ in conds for s in range(a.seeds)]
    phases = [library(cs, ss, sc, T)[1] for _ in range(a.repeats)]
    tot = [p["total"] for p in phases]
    lib_total = statistics.median(tot)
    ph = {k: statistics.median(p[k] for p in phases) for k in phases[0]}
    print(f"(b) library batched in-process: {med(tot)} -> {n_runs * T / lib_total:,.0f} "
          f"observer-steps/s (noise {ph['noise']:.3f} s, episodes {ph['episodes']:.3f} s "
          f"= {n_runs * T / ph['episodes']:,.0f} observer-steps/s, metrics "
          f"{ph['metrics']:.3f} s); {load()}")

    cmd = ["closedloop", "--observers", "dr,ekf", "--conditions", "sweep24", "--seeds",
           str(a.seeds), "-q"]
    walls = [process(a.wmbench, cmd) for _ in range(a.repeats)]
    floor = [process(a.wmbench, ["--version"]) for _ in range(a.repeats)]
    proc = statistics.median(walls)
    print(f"(c) wmbench {' '.join(cmd)}, cold, empty store: {med(walls)}; "
          f"`wmbench --version` {med(floor)}; {load()}")
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        # this environment keeps Python from caching bytecode, so every process compiles
        # wmbench's modules; an ordinary install caches them after the first run
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        process(a.wmbench, ["--version"], env)  # writes the bytecode cache
        process(a.wmbench, cmd, env)
        cached = [process(a.wmbench, cmd, env) for _ in range(a.repeats)]
        print(f"(c') the same with Python's bytecode cache (PYTHONDONTWRITEBYTECODE unset): "
              f"{med(cached)}; {load()}")
    print(f"ratios: library in-process {base_total / lib_total:.1f}x the baseline, whole "
          f"process {base_total / proc:.1f}x the baseline (targets: >= 1,000,000 "
          f"observer-steps/s in-process, whole process >= 20x)")


if __name__ == "__main__":
    main()
