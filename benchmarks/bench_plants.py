"""Closed loop per observer-step on each plant (issue 23's target: the car within 1.5x the
unicycle's, the quadrotor within 3x), the EKF at nominal, 200 runs, best of three.

    python benchmarks/bench_plants.py

Pins BLAS/OpenMP to one thread, like bench_closedloop.py.
"""

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import time  # noqa: E402

from wmbench.config import load_conditions  # noqa: E402
from wmbench.observers.analytic import EKF  # noqa: E402
from wmbench.protocols.episode import run_episodes  # noqa: E402
from wmbench.scenario import load_scenario  # noqa: E402
from wmbench.sim.noise import draw_world  # noqa: E402

res = {}
for name in ("paper", "car", "quadrotor"):
    sc = load_scenario(name)
    c = load_conditions(axes=sc.axes).resolve("nominal")
    B = 200
    w = draw_world(c * B, list(range(B)), "bench", sc.steps, False, sc)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        run_episodes(w, sc, sc.plant.default_controller, "paper", [EKF()], record_sensing=False)
        best = min(best, time.perf_counter() - t0)
    res[name] = best / (B * sc.steps) * 1e6
    print(f"{name}: {best:.3f} s for {B} runs x {sc.steps} steps: {res[name]:.2f} us per observer-step")
print(f"car/unicycle {res['car']/res['paper']:.2f}x, quadrotor/unicycle {res['quadrotor']/res['paper']:.2f}x")
