"""The EKF's sequential range-bearing update of a planar pose (x, y, theta), shared by the
unicycle's EKF (wmbench.observers.analytic) and the car's (wmbench.observers.bicycle)."""

from __future__ import annotations

import numpy as np

from wmbench.observers.protocol import State
from wmbench.sim.geometry import wrap


def range_bearing_update(state: State, z: np.ndarray, mask: np.ndarray,
                         nis: np.ndarray | None = None) -> State:
    """One sequential range-bearing update per observed landmark, in landmark order.

    Closed-form 2 x 2 innovation inverse; only the runs that observe a landmark are
    updated with it. Runs are sorted by how many landmarks they observe (most first)
    and pass j updates every run with at least j + 1 observations by its j-th
    observed landmark: the runs of pass j are a prefix of that order, and the
    observations (landmark, measurement) are laid out pass by pass once per step, so
    each pass works on views. Every run sees exactly its own landmarks in its own order.
    Inside, the batch axis is last (pose X (3, B'), covariance M (3, 3, B')), so
    P H^T, the gain and the covariance update are one operation per quantity; each
    entry keeps its operation order, so the numbers do not depend on the batch.
    ``nis`` (B,), when given, gets each run's normalized innovation squared added (the
    sum over its sequential updates: the NIS of all its measurements at once); the
    update's numbers are the same with or without it.
    """
    count = np.count_nonzero(mask, axis=1)
    n_max = int(count.max(initial=0))
    if not n_max:
        return {**state, "pose": state["pose"].copy(), "P": state["P"].copy()}
    order = np.argsort(-count, kind="stable")  # runs, most observations first
    n_pass = np.bincount(count, minlength=n_max + 1)[::-1].cumsum()[::-1]
    # every observation (run, landmark) in run-major, landmark order; then laid out
    # pass by pass: pass j holds the j-th observation of the runs order[:n_pass[j+1]]
    obs = np.flatnonzero(mask)
    first = (np.cumsum(count) - count)[order]
    start = np.concatenate([[0], np.cumsum(n_pass[1:])])  # where pass j begins
    j_of = np.repeat(np.arange(n_max), n_pass[1:])  # the pass of each laid-out entry
    pick = obs[first[np.arange(len(j_of)) - start[j_of]] + j_of]
    L = np.empty((4, len(pick)))  # landmark x, y; range, bearing
    L[:2] = state["landmarks"].reshape(-1, 2)[pick].T
    L[2:] = z.reshape(-1, 2)[pick].T
    R = state["R"][order].T.copy()  # (2, B): sig_r^2, sig_b^2
    X = state["pose"][order].T.copy()  # (3, B): x, y, theta
    M = state["P"][order].transpose(1, 2, 0).copy()  # (3, 3, B), exactly symmetric
    lx, ly, zr, zb = L
    for j in range(n_max):
        n = int(n_pass[j + 1])  # runs with more than j observations
        x = X[:, :n]
        P = M[:, :, :n]
        sl = slice(start[j], start[j] + n)
        dx, dy = lx[sl] - x[0], ly[sl] - x[1]
        q = np.maximum(dx * dx + dy * dy, 1e-12)
        r = np.sqrt(q)
        ndx = -dx
        h00, h01 = ndx / r, -dy / r  # range row of H (0 on theta)
        h10, h11 = dy / q, ndx / q  # bearing row of H (-1 on theta)
        C = P[0] * h00 + P[1] * h01  # (3, n) P H^T, first column (P[a] is row a)
        D = P[0] * h10 + P[1] * h11 - P[2]  # second column
        s00 = h00 * C[0] + h01 * C[1] + R[0, :n]
        s01 = h00 * D[0] + h01 * D[1]
        s11 = h10 * D[0] + h11 * D[1] - D[2] + R[1, :n]
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        K0, K1 = C * i00 + D * i01, C * i01 + D * i11  # (3, n) gain columns
        e0 = zr[sl] - r
        e1 = wrap(zb[sl] - (np.arctan2(dy, dx) - x[2]))
        if nis is not None:
            nis[order[:n]] += e0 * (i00 * e0 + i01 * e1) + e1 * (i01 * e0 + i11 * e1)
        x += K0 * e0 + K1 * e1
        x[2] = wrap(x[2])
        # P - K (P H^T)^T: entry (a, b) is p_ab - (k_a0 c_b + k_a1 d_b); the lower
        # triangle is then copied from the upper one (P stays exactly symmetric)
        P -= K0[:, None] * C[None] + K1[:, None] * D[None]
        P[1, 0], P[2, 0], P[2, 1] = P[0, 1], P[0, 2], P[1, 2]
    pose, Pn = np.empty_like(state["pose"]), np.empty_like(state["P"])
    pose[order], Pn[order] = X.T, M.transpose(2, 0, 1)
    return {**state, "pose": pose, "P": Pn}
