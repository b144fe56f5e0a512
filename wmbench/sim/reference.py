"""Lemniscate-of-Gerono reference path, batched over runs (SPEC section 1).

x = A sin(w t), y = (A/2) sin(2 w t), w = 2 pi / (N dt): one lap over N samples.
The path is closed (sample N equals sample 0), so progress indices wrap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmbench.sim.geometry import DT


@dataclass(frozen=True)
class Path:
    """A batch of closed reference polylines. Shapes: B runs, N samples."""

    xy: np.ndarray  # (B, N, 2) m
    heading: np.ndarray  # (B, N) rad, tangent direction
    curvature: np.ndarray  # (B, N) 1/m
    cum: np.ndarray  # (B, N + 1) arc length at each sample, cum[:, N] = lap length
    length: np.ndarray  # (B,) lap length m

    @property
    def n(self) -> int:
        return self.xy.shape[1]

    def take(self, idx: np.ndarray) -> Path:
        """Select runs: idx (B',) -> Path with B' runs."""
        return Path(self.xy[idx], self.heading[idx], self.curvature[idx], self.cum[idx],
                    self.length[idx])

    def at_arc(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point, tangent heading and curvature at arc length s (B, M) (wrapped to a lap).

        Returns xy (B, M, 2), heading (B, M), curvature (B, M); linear along segments.
        """
        s = np.mod(s, self.length[:, None])
        b = np.arange(self.xy.shape[0])[:, None]
        # segment j spans cum[j] .. cum[j+1]; count of cum[1:] <= s gives j
        j = (self.cum[:, None, 1:] <= s[..., None]).sum(-1)
        j = np.minimum(j, self.n - 1)
        j1 = (j + 1) % self.n
        seg = self.cum[b, j + 1] - self.cum[b, j]
        f = np.where(seg > 0, (s - self.cum[b, j]) / np.where(seg > 0, seg, 1.0), 0.0)
        p = self.xy[b, j] + f[..., None] * (self.xy[b, j1] - self.xy[b, j])
        d = self.xy[b, j1] - self.xy[b, j]
        return p, np.arctan2(d[..., 1], d[..., 0]), self.curvature[b, j]


def lemniscate(amplitude: np.ndarray, n_samples: int, dt: float = DT) -> Path:
    """Gerono lemniscate for each amplitude (B,) m, sampled at t = k dt, k < n_samples."""
    a = np.asarray(amplitude, dtype=float)[:, None]
    w = 2 * np.pi / (n_samples * dt)
    t = np.arange(n_samples)[None, :] * dt
    x, y = a * np.sin(w * t), a / 2 * np.sin(2 * w * t)
    dx, dy = a * w * np.cos(w * t), a * w * np.cos(2 * w * t)
    ddx, ddy = -a * w**2 * np.sin(w * t), -2 * a * w**2 * np.sin(2 * w * t)
    xy = np.stack([x, y], axis=-1)
    heading = np.arctan2(dy, dx)
    curvature = (dx * ddy - dy * ddx) / np.maximum((dx**2 + dy**2) ** 1.5, 1e-12)
    seg = np.linalg.norm(np.roll(xy, -1, axis=1) - xy, axis=-1)  # closed: last -> first
    cum = np.concatenate([np.zeros((xy.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)
    return Path(xy=xy, heading=heading, curvature=curvature, cum=cum, length=cum[:, -1])


def start_pose(path: Path) -> np.ndarray:
    """The first path point with the path heading: (B, 3)."""
    return np.concatenate([path.xy[:, 0], path.heading[:, :1]], axis=1)


def cross_track_bruteforce(path: Path, p: np.ndarray, chunk: int = 32) -> np.ndarray:
    """Exact distance from points p (B, T, 2) to each run's closed polyline: (B, T) m.

    O(B T N); kept as the reference for ``cross_track``.
    """
    a = path.xy[:, None]  # (B, 1, N, 2)
    d = np.roll(path.xy, -1, axis=1)[:, None] - a
    dd = np.maximum((d**2).sum(-1), 1e-18)
    out = np.empty(p.shape[:2])
    for t0 in range(0, p.shape[1], chunk):
        q = p[:, t0 : t0 + chunk, None, :]  # (B, c, 1, 2)
        f = np.clip(((q - a) * d).sum(-1) / dd, 0.0, 1.0)
        r = q - (a + f[..., None] * d)
        out[:, t0 : t0 + chunk] = np.sqrt((r**2).sum(-1).min(-1))
    return out


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points q (..., 2) to segments a-b (..., 2)."""
    d = b - a
    f = np.clip(((q - a) * d).sum(-1) / np.maximum((d**2).sum(-1), 1e-18), 0.0, 1.0)
    r = q - (a + f[..., None] * d)
    return np.sqrt((r**2).sum(-1))


def cross_track(path: Path, p: np.ndarray, k: int = 8) -> np.ndarray:
    """Exact distance from points p (B, T, 2) to each run's closed polyline: (B, T) m.

    Runs sharing a path (every closed-loop run does) share one KD-tree over its
    vertices. Only segments touching the k nearest vertices are measured; that is
    exact whenever the k-th nearest vertex is farther than sqrt(d^2 + (L/2)^2)
    (d the best distance found, L the longest segment), because a closer segment
    must have an endpoint within that radius. Points failing the bound fall back
    to all segments.
    """
    from scipy.spatial import cKDTree

    B, T = p.shape[:2]
    out = np.empty((B, T))
    _, inverse = np.unique(path.xy.reshape(B, -1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    for g in np.unique(inverse):
        rows = np.flatnonzero(inverse == g)
        xy = path.xy[rows[0]]
        n = xy.shape[0]
        kk = min(k, n)
        q = p[rows].reshape(-1, 2)
        dist_v, j = cKDTree(xy).query(q, k=kk)
        j = j.reshape(len(q), kk)
        dist_v = dist_v.reshape(len(q), kk)
        a = np.concatenate([xy[(j - 1) % n], xy[j]], axis=1)  # (P, 2k, 2)
        b = np.concatenate([xy[j], xy[(j + 1) % n]], axis=1)
        best = _segment_distance(q[:, None], a, b).min(1)
        seg_max = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1).max()
        unsure = np.flatnonzero(np.sqrt(best**2 + seg_max**2 / 4) >= dist_v[:, -1])
        if unsure.size:
            nxt = np.roll(xy, -1, axis=0)
            best[unsure] = _segment_distance(q[unsure, None], xy[None], nxt[None]).min(1)
        out[rows] = best.reshape(len(rows), T)
    return out
