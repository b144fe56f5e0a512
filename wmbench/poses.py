"""Pose files other tools read: TUM, KITTI and EuRoC trajectories (evo's formats).

Pure functions of arrays (no store, no wmbench imports): a planar pose (x, y, yaw) is
written as a 3-D pose at z = 0 rotated by yaw about z, and read back to (x, y, yaw).
Numbers are written with 17 significant digits, so reading a file back gives the
floats that were written.

* TUM: one line per pose, ``timestamp tx ty tz qx qy qz qw`` (seconds; Hamilton
  quaternion, scalar last), space separated, ``#`` comments;
* KITTI: one line per pose, the 12 entries of the 3 x 4 matrix ``[R | t]`` row by row,
  no timestamps;
* EuRoC: the ground-truth CSV ``#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],
  q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []`` (integer nanoseconds; scalar first).
"""

from __future__ import annotations

import numpy as np

EUROC_HEADER = ("#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],"
                "q_RS_y [],q_RS_z []")
FORMATS = ("tum", "kitti", "euroc")
SUFFIX = {"tum": ".txt", "kitti": ".txt", "euroc": ".csv"}


def _f(v: float) -> str:
    return f"{float(v):.17g}"


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    """(N,) yaw (rad) -> (N, 4) unit quaternions (qx, qy, qz, qw) of the rotation about z."""
    yaw = np.asarray(yaw, dtype=float)
    out = np.zeros((yaw.size, 4))
    out[:, 2], out[:, 3] = np.sin(yaw / 2.0), np.cos(yaw / 2.0)
    return out


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (qx, qy, qz, qw) -> (N,) yaw (rad) of their rotation about z."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    x, y, z, w = q.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _check(t: np.ndarray | None, pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.ndim != 2 or pose.shape[1] != 3:
        raise ValueError(f"poses must be (N, 3) x, y, yaw; got {pose.shape}")
    if t is not None and np.asarray(t).shape != (pose.shape[0],):
        raise ValueError(f"timestamps must be ({pose.shape[0]},)")
    return pose


def to_tum(t: np.ndarray, pose: np.ndarray) -> str:
    """TUM lines of planar poses (N, 3) at times t (N,) s."""
    pose = _check(t, pose)
    q = yaw_quaternion(pose[:, 2])
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for ti, p, qi in zip(np.asarray(t, dtype=float), pose, q, strict=True):
        lines.append(" ".join(_f(v) for v in (ti, p[0], p[1], 0.0, *qi)))
    return "\n".join(lines) + "\n"


def to_kitti(pose: np.ndarray) -> str:
    """KITTI lines (the 3 x 4 matrix [R | t] row by row) of planar poses (N, 3)."""
    pose = _check(None, pose)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    lines = []
    for ci, si, (x, y, _) in zip(c, s, pose, strict=True):
        m = (ci, -si, 0.0, x, si, ci, 0.0, y, 0.0, 0.0, 1.0, 0.0)
        lines.append(" ".join(_f(v) for v in m))
    return "\n".join(lines) + "\n"


def to_euroc(t: np.ndarray, pose: np.ndarray) -> str:
    """EuRoC ground-truth CSV of planar poses (N, 3) at times t (N,) s (written in ns)."""
    pose = _check(t, pose)
    q = yaw_quaternion(pose[:, 2])
    ns = np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    lines = [EUROC_HEADER]
    for ti, p, qi in zip(ns, pose, q, strict=True):
        lines.append(",".join([str(int(ti)), _f(p[0]), _f(p[1]), "0", _f(qi[3]), _f(qi[0]),
                               _f(qi[1]), _f(qi[2])]))
    return "\n".join(lines) + "\n"


def write(fmt: str, t: np.ndarray, pose: np.ndarray) -> str:
    """The text of one trajectory in ``fmt`` (one of FORMATS)."""
    if fmt == "tum":
        return to_tum(t, pose)
    if fmt == "kitti":
        return to_kitti(pose)
    if fmt == "euroc":
        return to_euroc(t, pose)
    raise ValueError(f"unknown pose format {fmt!r}; known: {', '.join(FORMATS)}")


def _rows(text: str, sep: str | None) -> list[list[str]]:
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(line.split(sep))
    return out


def read(fmt: str, text: str) -> tuple[np.ndarray | None, np.ndarray]:
    """(t (N,) s or None for KITTI, poses (N, 3) x, y, yaw) of a trajectory's text."""
    if fmt == "tum":
        a = np.array(_rows(text, None), dtype=float).reshape(-1, 8)
        return a[:, 0], np.column_stack([a[:, 1], a[:, 2], quaternion_yaw(a[:, 4:8])])
    if fmt == "kitti":
        a = np.array(_rows(text, None), dtype=float).reshape(-1, 12)
        return None, np.column_stack([a[:, 3], a[:, 7], np.arctan2(a[:, 4], a[:, 0])])
    if fmt == "euroc":
        rows = _rows(text, ",")
        ns = np.array([int(r[0]) for r in rows], dtype=np.int64)
        a = np.array([r[1:] for r in rows], dtype=float).reshape(-1, 7)
        q = np.column_stack([a[:, 4], a[:, 5], a[:, 6], a[:, 3]])  # to x, y, z, w
        return ns / 1e9, np.column_stack([a[:, 0], a[:, 1], quaternion_yaw(q)])
    raise ValueError(f"unknown pose format {fmt!r}; known: {', '.join(FORMATS)}")


def ape_rmse(gt: np.ndarray, est: np.ndarray) -> float:
    """Absolute position error RMSE of est against gt, both (N, 3) (evo_ape's default:
    the translation part, no alignment)."""
    d = np.asarray(est, dtype=float)[:, :2] - np.asarray(gt, dtype=float)[:, :2]
    return float(np.sqrt((d * d).sum(-1).mean()))
