"""Closed loop: batch-composition invariance, determinism, metrics."""

import numpy as np

from wmbench.config import load_conditions
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.protocols.episode import run_episodes
from wmbench.protocols.metrics import closedloop_metrics, recovery_times
from wmbench.scenario import load_scenario
from wmbench.sim.noise import draw_world

SC = load_scenario("closed-lap")  # the world these tests were written for


def _cl(conds, seeds, observers, timing="paper"):
    w = draw_world(conds, seeds, "closedloop", 220, False, SC)
    log, path = run_episodes(w, SC, "pure_pursuit", timing, observers)
    m, ct = closedloop_metrics(path, log.target, log.est, log.u_cmd, log.outage,
                               SC.cross_track, SC.dt)
    return m, log


def test_batch_composition_invariance():
    tab = load_conditions()
    nom, comp, lm = tab.resolve("nominal,compound,n_landmarks=2")
    alone, _ = _cl([comp], [7], [EKF()])
    mixed, _ = _cl([nom, comp, lm, comp], [3, 7, 1, 2], [DeadReckoning(), EKF()])
    # layout: observer-major, then runs in the order given -> EKF on (compound, 7) is index 4+1
    for k in alone:
        assert np.array_equal(alone[k][0], mixed[k][5], equal_nan=True), k


def test_deterministic_and_observers_share_noise():
    nom = load_conditions().conditions["nominal"]
    a, la = _cl([nom] * 3, [0, 1, 2], [DeadReckoning(), EKF()])
    b, lb = _cl([nom] * 3, [0, 1, 2], [DeadReckoning(), EKF()])
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True)
    # common random numbers: measurement noise realization identical for DR and EKF runs
    # (the trajectories differ, so compare the drawn phase/active through outage and masks)
    assert np.array_equal(la.outage[:3], la.outage[3:])


def test_nominal_ordering_and_paper_ballpark():
    nom = load_conditions().conditions["nominal"]
    m, _ = _cl([nom] * 20, list(range(20)), [DeadReckoning(), EKF()])
    dr, ekf = m["ct_rmse_m"][:20].mean(), m["ct_rmse_m"][20:].mean()
    assert ekf < 0.35 and 0.6 < dr < 1.6 and ekf < dr / 3
    assert m["diverged_frac"][20:].mean() < 0.05 < m["diverged_frac"][:20].mean()


def test_causal_timing_differs_but_is_consistent():
    nom = load_conditions().conditions["nominal"]
    p, lp = _cl([nom] * 4, list(range(4)), [EKF()], "paper")
    c, lc = _cl([nom] * 4, list(range(4)), [EKF()], "causal")
    assert not np.array_equal(p["ct_rmse_m"], c["ct_rmse_m"])
    assert np.array_equal(lc.target, lc.states[:, 1:])
    assert np.array_equal(lp.target, lp.states[:, :-1])


def test_recovery_time_by_hand():
    ct = np.array([[0.1, 0.1, 0.5, 0.6, 0.4, 0.2, 0.1, 0.5, 0.5, 0.5]])
    out = np.array([[0, 1, 1, 0, 0, 0, 0, 1, 0, 0]], bool)
    # outage ends at k=3 (ct 0.6) -> first ct<=0.25 at k=5 -> 0.2 s; ends at k=8 -> never:
    # censored at the episode end, (10 - 8) * 0.1 = 0.2 s. Mean 0.2 s.
    assert np.allclose(recovery_times(ct, out, 0.1), [0.2])
    assert np.isnan(recovery_times(ct, np.zeros_like(out), 0.1))[0]


class _Spy:
    """Dead reckoning that records the measurements it is handed."""

    name = "spy"

    def __init__(self, reads: bool):
        self.reads_measurements = reads
        self.seen = []
        self.dr = DeadReckoning()

    def init(self, pose0, ctx):
        return self.dr.init(pose0, ctx)

    def step(self, state, u_odo, z, mask):
        self.seen.append((z.copy(), mask.copy()))
        return self.dr.step(state, u_odo, z, mask)


def test_a_closed_loop_that_keeps_no_sensing_record_has_the_same_numbers():
    """record_sensing=False (what `wmbench closedloop` runs): z and mask are not kept and
    only observers that read measurements are sensed for; every number is the same."""
    cs = load_conditions().resolve("nominal,compound,n_landmarks=2")
    w = draw_world(cs, [3, 7, 1], "closedloop", 220, False, SC)
    spy_off, spy_on = _Spy(False), _Spy(True)
    full, _ = run_episodes(w, SC, "pure_pursuit", "paper",
                           [DeadReckoning(), EKF(), _Spy(False), EKF()])
    lean, _ = run_episodes(w, SC, "pure_pursuit", "paper",
                           [DeadReckoning(), EKF(), spy_off, EKF()], record_sensing=False)
    for f in ("states", "target", "u_cmd", "u_odo", "est"):
        assert np.array_equal(getattr(full, f), getattr(lean, f)), f
    assert lean.z is None and lean.mask is None and full.z is not None
    # the observer that does not read measurements was handed none; one that does, was
    assert all(not m.any() and not z.any() for z, m in spy_off.seen)
    run_episodes(w, SC, "pure_pursuit", "paper", [DeadReckoning(), spy_on],
                 record_sensing=False)
    assert any(m.any() for _, m in spy_on.seen)
    # and a loop of observers that all ignore measurements senses nothing at all
    only_dr, _ = run_episodes(w, SC, "pure_pursuit", "paper", [DeadReckoning()],
                              record_sensing=False)
    assert np.array_equal(only_dr.est, full.est[:3])
