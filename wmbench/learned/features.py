"""Per-step input features of the residual observers (docs/study.md: Observers). numpy only.

The layout follows the plant's (``wmbench.sim.plants.layout``, by id; the default is the
unicycle's). The unicycle's full layout (F = 2 + 4K + 1 + 4 + 3 = 42 for the paper's
K = 8 landmarks):

* ``dv, dw``: odometry increments (v_odo dt, omega_odo dt)
* per landmark i: ``r{i}`` = r / 6 * m, ``sinb{i}`` = sin(b) * m, ``cosb{i}`` = cos(b) * m,
  ``m{i}`` = m (the measurement mask)
* ``any``: 1 if any landmark is observed this step
* ``ax, ay, asin, acos``: the anchor's pose this step (x / 5, y / 5, sin theta, cos theta)
* ``pxx, pyy, ptt``: the EKF covariance diagonal (EKF-anchored models only)

Another plant's: its proprioception times dt (the bicycle's ``dv, dd`` or ``dv, dw``, the
quadrotor's ``dfx, dfz, dw``), a position fix channel first where it has one (``fixx,
fixz`` = x / 5 * m, z / 5 * m, and ``mfix``), the landmark channels as above, ``any``,
its anchor state (a position or velocity divided by its scale, an angle as sin and cos:
the quadrotor's ``ax, az, asin, acos, avx, avz, aw``) and its covariance diagonal.

A model uses a subset (``feature_names``): DR-anchored models drop the covariance
diagonal (F = 39 for the unicycle); the no-mask ablation drops the masks and ``any``
(F = 30 DR / 33 EKF).
"""

from __future__ import annotations

import functools

import numpy as np

POS_SCALE = 5.0  # m; the anchor position feature is x / 5, y / 5
SENSOR_RANGE_SCALE = 6.0  # m; the range feature is r / 6
UNICYCLE = "unicycle"


def _layout(plant: str):
    from wmbench.sim.plants import layout

    return layout(plant)


@functools.lru_cache(maxsize=64)
def all_feature_names(K: int = 8, plant: str = UNICYCLE) -> tuple[str, ...]:
    """The full layout for a map of K landmarks and a plant layout (the unicycle's:
    F = 4 K + 10)."""
    lay = _layout(plant)
    names = [q.feature for q in lay.proprio]
    if lay.fix:
        names += ["fixx", "fixz", "mfix"]
    for i in range(K):
        names += [f"r{i}", f"sinb{i}", f"cosb{i}", f"m{i}"]
    names.append("any")
    for q in lay.state:
        names += [f"{q.feature}sin", f"{q.feature}cos"] if q.angle else [q.feature]
    return tuple(names + [q.cov for q in lay.state])


def _mask_names(K: int, plant: str) -> set[str]:
    return {f"m{i}" for i in range(K)} | {"any"} | ({"mfix"} if _layout(plant).fix else set())


def feature_names(anchor: str, mask_features: bool = True, K: int = 8,
                  plant: str = UNICYCLE) -> list[str]:
    """The feature columns a model with this anchor, mask flag, map size and plant layout
    sees, in order."""
    drop = set() if anchor == "ekf" else {q.cov for q in _layout(plant).state}
    if not mask_features:
        drop |= _mask_names(K, plant)
    return [n for n in all_feature_names(K, plant) if n not in drop]


def feature_index(names: list[str], K: int = 8, plant: str = UNICYCLE) -> np.ndarray:
    """Column indices of ``names`` in the full layout."""
    pos = {n: i for i, n in enumerate(all_feature_names(K, plant))}
    return np.array([pos[n] for n in names], dtype=np.int64)


def full_features(u_odo: np.ndarray, z: np.ndarray, mask: np.ndarray, pose: np.ndarray,
                  p_diag: np.ndarray | None, dt, dtype=np.float32, plant: str = UNICYCLE
                  ) -> np.ndarray:
    """All feature columns (``dtype``). Leading axes (...) are free ((B,) or (B, T)).

    u_odo (..., p) the proprioception; z (..., C, 2), mask (..., C) bool the channels;
    pose (..., n) the anchor's estimate; p_diag (..., n) the EKF covariance diagonal or
    None; dt: the scenario's time step, s (a float or an array broadcasting against
    u_odo). The unicycle's (p = 2, C = K, n = 3) are the study's.
    """
    lay = _layout(plant)
    lead = u_odo.shape[:-1]
    C = z.shape[-2]
    nf = int(lay.fix)
    K = C - nf
    m = mask.astype(np.float64)
    out = np.zeros((*lead, len(all_feature_names(K, plant))), dtype=dtype)
    P = lay.n_proprio
    out[..., 0:P] = u_odo * dt
    j = P
    if nf:
        out[..., j] = z[..., 0, 0] / POS_SCALE * m[..., 0]
        out[..., j + 1] = z[..., 0, 1] / POS_SCALE * m[..., 0]
        out[..., j + 2] = m[..., 0]
        j += 3
    zl, ml = (z[..., nf:, :], m[..., nf:]) if nf else (z, m)
    lm = np.stack([zl[..., 0] / SENSOR_RANGE_SCALE * ml, np.sin(zl[..., 1]) * ml,
                   np.cos(zl[..., 1]) * ml, ml], axis=-1)  # (..., K, 4)
    k4 = 4 * K
    out[..., j: j + k4] = lm.reshape(*lead, k4)
    j += k4
    out[..., j] = mask.any(axis=-1)
    j += 1
    for i, q in enumerate(lay.state):
        if q.angle:
            out[..., j] = np.sin(pose[..., i])
            out[..., j + 1] = np.cos(pose[..., i])
            j += 2
        else:
            out[..., j] = pose[..., i] / q.scale
            j += 1
    if p_diag is not None:
        out[..., j: j + lay.n_state] = p_diag
    return out


def features(u_odo, z, mask, pose, p_diag, names: list[str], dt, dtype=np.float32,
             plant: str = UNICYCLE) -> np.ndarray:
    """The model's own feature columns (..., F)."""
    K = z.shape[-2] - int(_layout(plant).fix)
    return full_features(u_odo, z, mask, pose, p_diag, dt, dtype, plant)[
        ..., feature_index(names, K, plant)]
