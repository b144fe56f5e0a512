"""Closed-loop throughput: DR and EKF over sweep24 x 10 seeds, batched vs one run at a time.

    python benchmarks/bench_closedloop.py [--seeds 10] [--serial-sample 24]

Pins BLAS/OpenMP to one thread (the target is "on one core"). Reports
observer-steps per second (runs x steps / wall) and the wall time of the whole
sweep (2 observers x 24 conditions x 10 seeds x 220 steps), including metrics.
The serial figure runs a sample of single-run batches and scales it up.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from wmbench.config import load_conditions  # noqa: E402
from wmbench.observers.analytic import EKF, DeadReckoning  # noqa: E402
from wmbench.protocols.episode import run_episodes  # noqa: E402
from wmbench.protocols.metrics import closedloop_metrics  # noqa: E402
from wmbench.scenario import load_scenario  # noqa: E402
from wmbench.sim.noise import draw_world  # noqa: E402


def sweep(cs, ss, observers):
    """Closed loop of each observer on runs (cs[i], ss[i]); returns (noise s, run s, metrics)."""
    sc = load_scenario("paper")
    t0 = time.perf_counter()
    world = draw_world(cs, ss, "closedloop", 220, False, sc)
    t1 = time.perf_counter()
    log, path = run_episodes(world, sc, "pure_pursuit", "paper", observers,
                             record_sensing=False)  # as `wmbench closedloop` runs it
    m, _ = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage, sc.cross_track,
                              sc.dt)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, m


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--serial-sample", type=int, default=24)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    conds = load_conditions().resolve("sweep24")
    runs = len(conds) * a.seeds
    cs = [c for c in conds for _ in range(a.seeds)]
    ss = [s for _ in conds for s in range(a.seeds)]
    steps = 220
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}, numpy {np.__version__}, 1 BLAS thread")
    print(f"sweep: 2 observers x {len(conds)} conditions x {a.seeds} seeds x {steps} steps")
    for name, obs in (("dr+ekf together", [DeadReckoning(), EKF()]), ("dr", [DeadReckoning()]),
                      ("ekf", [EKF()])):
        best = min((sweep(cs, ss, obs) for _ in range(a.repeats)), key=lambda r: r[1])
        noise_s, run_s, _ = best
        n = runs * len(obs) * steps
        print(f"batched {name:16s}: noise draw {noise_s:.3f} s, episodes+metrics {run_s:.3f} s "
              f"-> {n / run_s:,.0f} observer-steps/s (total {noise_s + run_s:.3f} s)")
    # one run at a time (a sample of runs, scaled)
    idx = np.linspace(0, runs - 1, a.serial_sample).astype(int)
    t0 = time.perf_counter()
    for i in idx:
        sweep([cs[i]], [ss[i]], [DeadReckoning(), EKF()])
    per_run = (time.perf_counter() - t0) / len(idx)
    print(f"one run at a time (dr+ekf, {len(idx)} sampled runs): {per_run * 1e3:.1f} ms/run -> "
          f"{2 * steps / per_run:,.0f} observer-steps/s; whole sweep ~{per_run * runs:.1f} s")


if __name__ == "__main__":
    main()
