"""Reference paths, batched over runs (docs/study.md: World).

The paper's path is the Gerono lemniscate: x = A sin(w t), y = (A/2) sin(2 w t),
w = 2 pi / (N dt), one lap over N samples (``lemniscate``). ``make_path`` builds
it and other families (``PATH_FAMILIES``), all centred at the origin inside the
landmark ring and sampled at t_k = k dt, k < N, with heading, curvature, speed
and yaw rate from analytic derivatives where the family has them.

Two arc-length conventions live side by side:

* ``cum`` / ``length`` / ``at_arc``: the closed lap of the samples (with the
  closing segment from sample N-1 back to sample 0), today's convention, used by
  the speed-timed controllers. On a path whose samples do not close on
  themselves (``closed`` False) the closing segment is a chord.
* ``arc``: the cumulative length along the samples themselves, no closing
  segment, used by the path-timed controllers.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from wmbench.sim.geometry import DT
from wmbench.vocabulary import PATH_FAMILIES

# A waypoints path holds its points in every (per-run) path object and the cross-track
# search looks at them: beyond this many, resample the path (docs/scenarios.md).
MAX_WAYPOINTS = 20_000
MAX_WAYPOINT_BYTES = 4 << 20  # a waypoint CSV


@dataclass(frozen=True)
class Path:
    """A batch of reference polylines. Shapes: B runs, N samples (sample k at t_k = k dt)."""

    xy: np.ndarray  # (B, N, 2) m
    heading: np.ndarray  # (B, N) rad, tangent direction
    curvature: np.ndarray  # (B, N) 1/m, signed (positive turning left)
    cum: np.ndarray  # (B, N + 1) arc length at each sample, cum[:, N] = lap length
    length: np.ndarray  # (B,) lap length m (with the closing segment)
    speed: np.ndarray  # (B, N) m/s, the path's own speed |dp/dt| at each sample
    omega: np.ndarray  # (B, N) rad/s, the path's yaw rate d(heading)/dt
    arc: np.ndarray  # (B, N) m, arc[:, j] = sum of the first j segment lengths (no closing one)
    closed: bool  # sample N would coincide with sample 0 (in every run)

    @property
    def n(self) -> int:
        return self.xy.shape[1]

    def take(self, idx: np.ndarray) -> Path:
        """Select runs: idx (B',) -> Path with B' runs."""
        return Path(self.xy[idx], self.heading[idx], self.curvature[idx], self.cum[idx],
                    self.length[idx], self.speed[idx], self.omega[idx], self.arc[idx],
                    self.closed)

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


def _samples_path(xy: np.ndarray, heading: np.ndarray, curvature: np.ndarray,
                  speed: np.ndarray, omega: np.ndarray, closed: bool) -> Path:
    """Assemble a Path; ``cum`` exactly as the lemniscate always had it (closing segment)."""
    seg = np.linalg.norm(np.roll(xy, -1, axis=1) - xy, axis=-1)  # closed: last -> first
    cum = np.concatenate([np.zeros((xy.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)
    return Path(xy=xy, heading=heading, curvature=curvature, cum=cum, length=cum[:, -1],
                speed=speed, omega=omega, arc=cum[:, :-1], closed=bool(closed))


def _analytic_path(x, y, dx, dy, ddx, ddy, closed: bool) -> Path:
    """Path from positions and their first two time derivatives, each (B, N)."""
    xy = np.stack([x, y], axis=-1)
    heading = np.arctan2(dy, dx)
    curvature = (dx * ddy - dy * ddx) / np.maximum((dx**2 + dy**2) ** 1.5, 1e-12)
    speed = np.hypot(dx, dy)
    omega = (dx * ddy - dy * ddx) / np.maximum(dx**2 + dy**2, 1e-12)
    return _samples_path(xy, heading, curvature, speed, omega, closed)


def _closes(p0: np.ndarray, p_n: np.ndarray) -> bool:
    """Whether the would-be sample N (B, 2) coincides with sample 0 (B, 2) in every run."""
    scale = 1.0 + np.abs(p0).max()
    return bool((np.linalg.norm(p_n - p0, axis=-1) <= 1e-9 * scale).all())


def _figure8(a: np.ndarray, w, n_samples: int, dt: float) -> Path:
    """Gerono lemniscate, a (B, 1) m, w rad/s (scalar or (B, 1))."""
    t = np.arange(n_samples)[None, :] * dt
    x, y = a * np.sin(w * t), a / 2 * np.sin(2 * w * t)
    dx, dy = a * w * np.cos(w * t), a * w * np.cos(2 * w * t)
    ddx, ddy = -a * w**2 * np.sin(w * t), -2 * a * w**2 * np.sin(2 * w * t)
    t_n = n_samples * dt
    p_n = np.concatenate([a * np.sin(w * t_n), a / 2 * np.sin(2 * w * t_n)], axis=-1)
    closed = _closes(np.concatenate([x[:, :1], y[:, :1]], axis=-1), p_n)
    return _analytic_path(x, y, dx, dy, ddx, ddy, closed)


def lemniscate(amplitude: np.ndarray, n_samples: int, dt: float = DT) -> Path:
    """Gerono lemniscate for each amplitude (B,) m, sampled at t = k dt, k < n_samples."""
    a = np.asarray(amplitude, dtype=float)[:, None]
    w = 2 * np.pi / (n_samples * dt)
    return _figure8(a, w, n_samples, dt)


# ------------------------------------------------------------------ other families
def _circle(r, w, n_samples: int, dt: float) -> Path:
    t = np.arange(n_samples + 1)[None, :] * dt
    c, s = np.cos(w * t), np.sin(w * t)
    x, y = r * c, r * s
    dx, dy = -r * w * s, r * w * c
    ddx, ddy = -r * w**2 * c, -r * w**2 * s
    closed = _closes(np.stack([x[:, 0], y[:, 0]], -1), np.stack([x[:, -1], y[:, -1]], -1))
    x, y, dx, dy, ddx, ddy = (v[:, :-1] for v in (x, y, dx, dy, ddx, ddy))
    return _analytic_path(x, y, dx, dy, ddx, ddy, closed)


def _ellipse(a, b, w, n_samples: int, dt: float) -> Path:
    t = np.arange(n_samples + 1)[None, :] * dt
    c, s = np.cos(w * t), np.sin(w * t)
    x, y = a * c, b * s
    dx, dy = -a * w * s, b * w * c
    ddx, ddy = -a * w**2 * c, -b * w**2 * s
    closed = _closes(np.stack([x[:, 0], y[:, 0]], -1), np.stack([x[:, -1], y[:, -1]], -1))
    x, y, dx, dy, ddx, ddy = (v[:, :-1] for v in (x, y, dx, dy, ddx, ddy))
    return _analytic_path(x, y, dx, dy, ddx, ddy, closed)


def _racetrack(straight, r, laps, n_samples: int, dt: float) -> Path:
    """Stadium: straights y = -R (heading +x) and y = +R (heading -x), joined by semicircles.

    Counter-clockwise at constant speed, starting at the middle of the lower straight
    (0, -R) heading +x. Arc length s along the lap, laps over n_samples dt.
    """
    half = straight / 2
    perim = 2 * straight + 2 * np.pi * r
    v = perim * laps / (n_samples * dt)
    t = np.arange(n_samples + 1)[None, :] * dt
    s = np.mod(v * t, perim)
    b1 = half  # end of the first half straight
    b2 = b1 + np.pi * r  # end of the right arc
    b3 = b2 + straight  # end of the upper straight
    b4 = b3 + np.pi * r  # end of the left arc
    phi_r = (s - b1) / r
    phi_l = (s - b3) / r
    conds = [s < b1, s < b2, s < b3, s < b4]
    x = np.select(conds, [s, half + r * np.sin(phi_r), half - (s - b2), -half - r * np.sin(phi_l)],
                  -half + (s - b4))
    y = np.select(conds, [-r + 0 * s, -r * np.cos(phi_r), r + 0 * s, r * np.cos(phi_l)], -r + 0 * s)
    h = np.select(conds, [0 * s, phi_r, np.pi + 0 * s, np.pi + phi_l], 0 * s)
    kappa = np.select(conds, [0 * s, 1 / r + 0 * s, 0 * s, 1 / r + 0 * s], 0 * s)
    ch, sh = np.cos(h), np.sin(h)
    dx, dy = v * ch, v * sh
    ddx, ddy = -(v**2) * kappa * sh, v**2 * kappa * ch
    closed = _closes(np.stack([x[:, 0], y[:, 0]], -1), np.stack([x[:, -1], y[:, -1]], -1))
    x, y, dx, dy, ddx, ddy = (q[:, :-1] for q in (x, y, dx, dy, ddx, ddy))
    return _analytic_path(x, y, dx, dy, ddx, ddy, closed)


class _Polyline:
    """The waypoint polygon itself, by arc length (no consecutive duplicates)."""

    def __init__(self, pts: np.ndarray, closed: bool):
        self.p = np.concatenate([pts, pts[:1]]) if closed else pts
        d = np.diff(self.p, axis=0)
        self.seg = np.hypot(d[:, 0], d[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg)])
        self.dir = np.arctan2(d[:, 1], d[:, 0])
        self.length = float(self.cum[-1])

    def at(self, s: np.ndarray):
        j = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg) - 1)
        f = (s - self.cum[j]) / self.seg[j]
        xy = self.p[j] + f[..., None] * (self.p[j + 1] - self.p[j])
        return xy, self.dir[j], np.zeros_like(s)


class _Spline:
    """Cubic spline through the waypoints, chord-length parameter u, by arc length s.

    s(u) is tabulated on a dense grid (Gauss-Legendre per cell); s -> u inverts the
    table linearly and polishes with two Newton steps on the exact local integral.
    """

    CELLS = 64  # grid cells per waypoint interval
    _GL_X, _GL_W = np.polynomial.legendre.leggauss(5)

    def __init__(self, pts: np.ndarray, closed: bool):
        from scipy.interpolate import CubicSpline

        p = np.concatenate([pts, pts[:1]]) if closed else pts
        chord = np.hypot(*np.diff(p, axis=0).T)
        u = np.concatenate([[0.0], np.cumsum(chord)])
        self.cs = CubicSpline(u, p, bc_type="periodic" if closed else "natural")
        f = np.linspace(0.0, 1.0, self.CELLS + 1)[:-1]
        self.ug = np.concatenate([(u[:-1, None] + f[None, :] * chord[:, None]).ravel(), u[-1:]])
        cells = self._integral(self.ug[:-1], self.ug[1:])
        self.sg = np.concatenate([[0.0], np.cumsum(cells)])
        self.length = float(self.sg[-1])

    def _rate(self, u: np.ndarray) -> np.ndarray:
        d = self.cs(u, 1)
        return np.hypot(d[..., 0], d[..., 1])

    def _integral(self, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
        """Arc length between parameters u0 and u1 (same shapes), 5-point Gauss-Legendre."""
        mid, half = (u0 + u1) / 2, (u1 - u0) / 2
        nodes = mid[..., None] + half[..., None] * self._GL_X
        return half * (self._rate(nodes) * self._GL_W).sum(-1)

    def u_at(self, s: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(self.sg, s, side="right") - 1, 0, len(self.ug) - 2)
        lo, hi = self.ug[i], self.ug[i + 1]
        u = lo + (s - self.sg[i]) / (self.sg[i + 1] - self.sg[i]) * (hi - lo)
        for _ in range(2):
            err = self.sg[i] + self._integral(lo, u) - s
            u = np.clip(u - err / np.maximum(self._rate(u), 1e-12), lo, hi)
        return u

    def at(self, s: np.ndarray):
        u = self.u_at(s)
        d1, d2 = self.cs(u, 1), self.cs(u, 2)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        rate = np.hypot(d1[..., 0], d1[..., 1])
        kappa = cross / np.maximum(rate**3, 1e-12)
        return self.cs(u), np.arctan2(d1[..., 1], d1[..., 0]), kappa


def _waypoints(pts: np.ndarray, closed: bool, smooth: bool, speed: np.ndarray,
               n_samples: int, dt: float) -> Path:
    geo = _Spline(pts, closed) if smooth else _Polyline(pts, closed)
    s = speed * dt * np.arange(n_samples + 1)[None, :]  # (B, N + 1)
    if closed:
        moving = np.ones(s.shape, dtype=bool)
        s = np.mod(s, geo.length)
    else:
        moving = s < geo.length
        s = np.minimum(s, geo.length)
    xy, heading, kappa = geo.at(s)
    v = np.where(moving, speed, 0.0)
    omega = v * kappa
    closes = closed and _closes(xy[:, 0], xy[:, -1])
    cut = slice(0, n_samples)
    return _samples_path(xy[:, cut], heading[:, cut], kappa[:, cut], v[:, cut], omega[:, cut],
                         closes)


# ------------------------------------------------------------------ make_path
_SPECS: dict[str, tuple[tuple[str, ...], dict[str, object]]] = {
    # family: (required params, optional params with defaults)
    "figure8": (("amplitude",), {"laps": 1.0}),
    "circle": (("radius",), {"laps": 1.0}),
    "ellipse": (("a", "b"), {"laps": 1.0}),
    "racetrack": (("straight", "radius"), {"laps": 1.0}),
    "waypoints": (("points",), {"closed": False, "smooth": True, "speed": 1.0}),
}
_FLAGS = ("closed", "smooth")


def _positive(family: str, name: str, value) -> np.ndarray:
    try:
        a = None if isinstance(value, bool) else np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim > 1:
        raise ValueError(f"{family}: {name} must be a number or a per-run array (B,), "
                         f"got {value!r}")
    if not np.isfinite(a).all() or (a <= 0).any():
        raise ValueError(f"{family}: {name} must be finite and > 0, got {value!r}")
    return a


def _points(value, closed: bool) -> np.ndarray:
    try:
        p = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"waypoints: points must be an (M, 2) array of numbers ({e})") from e
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"waypoints: points must have shape (M, 2), got {p.shape}")
    if len(p) > MAX_WAYPOINTS:
        raise ValueError(f"waypoints: {len(p)} points, more than {MAX_WAYPOINTS} (resample "
                         "the path: a path's memory grows with its waypoints)")
    if not np.isfinite(p).all():
        raise ValueError("waypoints: points must be finite")
    if closed and len(p) > 1 and np.array_equal(p[0], p[-1]):
        p = p[:-1]  # a closed loop given with its first point repeated at the end
    need = 3 if closed else 2
    if len(p) < need:
        kind = "closed" if closed else "open"
        raise ValueError(f"waypoints: an {kind} path needs at least {need} distinct points, "
                         f"got {len(p)}")
    ends = np.concatenate([p, p[:1]]) if closed else p
    same = np.flatnonzero((np.diff(ends, axis=0) == 0).all(axis=1))
    if same.size:
        raise ValueError(f"waypoints: consecutive points coincide (point {same[0]} and the next)")
    return p


def waypoints_length(points, closed: bool = False, smooth: bool = True) -> float:
    """Length m of the ``waypoints`` family's curve through points (M, 2) (one lap if closed).

    A closed path sampled with speed = laps * length / (n_samples dt) closes on itself.
    """
    pts = _points(points, closed)
    return (_Spline(pts, closed) if smooth else _Polyline(pts, closed)).length


def make_path(family: str, params: Mapping[str, object], n_samples: int,
              dt: float = DT) -> Path:
    """A batch of reference paths of one family (``PATH_FAMILIES``).

    ``params`` values are scalars or per-run arrays (B,), broadcast; B is the arrays'
    length, else ``params["batch"]``, else 1. Families (all centred at the origin):

    * ``figure8``: amplitude A m, laps (1). x = A sin(w t), y = (A/2) sin(2 w t),
      w = 2 pi laps / (N dt); laps=1 is ``lemniscate`` bit for bit.
    * ``circle``: radius R m, laps (1). Counter-clockwise from (R, 0), heading pi/2.
    * ``ellipse``: semi-axes a (x), b (y) m, laps (1). x = a cos(w t), y = b sin(w t).
    * ``racetrack``: straight L m, radius R m, laps (1). Straights along x at y = -R
      and y = +R joined by semicircles, counter-clockwise at constant speed from
      (0, -R) heading +x; curvature 0 on the straights, 1/R on the arcs.
    * ``waypoints``: points (M, 2) m (shared by the batch), closed (False), smooth
      (True), speed (1.0 m/s). Samples at arc spacing speed dt along a cubic spline
      through the points (chord-length parameter; periodic if closed, else natural)
      or, smooth=False, along the polygon itself (heading = segment direction,
      curvature 0). An open path ends: later samples stay at the end point with
      speed 0. A closed one wraps.
    """
    if family not in _SPECS:
        raise ValueError(f"unknown path family {family!r}; known: {', '.join(PATH_FAMILIES)}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) \
            or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    n_samples = int(n_samples)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    required, optional = _SPECS[family]
    accepted = (*required, *optional, "batch")
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ValueError(f"{family}: unknown parameter(s) {', '.join(unknown)}; "
                         f"accepted: {', '.join(accepted)}")
    missing = [p for p in required if p not in params]
    if missing:
        raise ValueError(f"{family}: missing parameter(s) {', '.join(missing)}")
    values = {**optional, **{k: v for k, v in params.items() if k != "batch"}}

    flags = {}
    for name in _FLAGS:
        if name in values:
            if not isinstance(values[name], bool | np.bool_):
                raise ValueError(f"{family}: {name} must be True or False, "
                                 f"got {values[name]!r}")
            flags[name] = bool(values[name])
    nums = {k: _positive(family, k, v) for k, v in values.items()
            if k not in _FLAGS and k != "points"}
    sizes = {a.shape[0] for a in nums.values() if a.ndim == 1}
    if len(sizes) > 1:
        raise ValueError(f"{family}: per-run arrays disagree in length: {sorted(sizes)}")
    batch = params.get("batch")
    if batch is not None:
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ValueError(f"{family}: batch must be an integer >= 1, got {batch!r}")
        if sizes and sizes != {int(batch)}:
            raise ValueError(f"{family}: batch={batch} but the per-run arrays have length "
                             f"{sizes.pop()}")
    B = sizes.pop() if sizes else int(batch or 1)
    scalar_laps = "laps" in nums and nums["laps"].ndim == 0
    col = {k: np.broadcast_to(a, (B,)).astype(float)[:, None] for k, a in nums.items()}

    if family == "figure8":
        # A scalar laps keeps w a Python float, as lemniscate has it (bit-for-bit equal).
        laps = float(nums["laps"]) if scalar_laps else col["laps"]
        return _figure8(col["amplitude"], 2 * np.pi * laps / (n_samples * dt), n_samples, dt)
    w = 2 * np.pi * col.get("laps", 1.0) / (n_samples * dt)
    if family == "circle":
        return _circle(col["radius"], w, n_samples, dt)
    if family == "ellipse":
        return _ellipse(col["a"], col["b"], w, n_samples, dt)
    if family == "racetrack":
        return _racetrack(col["straight"], col["radius"], col["laps"], n_samples, dt)
    pts = _points(values["points"], flags["closed"])
    return _waypoints(pts, flags["closed"], flags["smooth"], col["speed"], n_samples, dt)


def waypoints_from_csv(path) -> np.ndarray:
    """Waypoints (M, 2) from a CSV file with columns x, y; a header row is optional.

    With a header, the columns named x and y are used (others ignored); without,
    every row must hold exactly two numbers. Blank lines and lines starting with
    '#' are skipped. Raises ValueError on anything else.
    """
    import io

    from wmbench.errors import WmbenchError
    from wmbench.safeio import read_text

    try:  # a regular file (never a FIFO or /dev/zero), at most MAX_WAYPOINT_BYTES
        text = read_text(path, "waypoints file", MAX_WAYPOINT_BYTES)
    except WmbenchError as e:
        raise ValueError(str(e).removeprefix("waypoints file ")) from None
    rows = []
    for r in csv.reader(io.StringIO(text, newline="")):
        if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#"):
            rows.append(r)
            if len(rows) > MAX_WAYPOINTS + 1:  # + a header
                raise ValueError(f"{path}: more than {MAX_WAYPOINTS} waypoints (resample the "
                                 "path: a path's memory grows with its waypoints)")
    if not rows:
        raise ValueError(f"{path}: no waypoints (empty file)")
    cols = (0, 1)
    first = [c.strip().lower() for c in rows[0]]
    if not all(_is_number(c) for c in first):
        if "x" not in first or "y" not in first:
            raise ValueError(f"{path}: the header must name columns x and y, got {rows[0]}")
        cols = (first.index("x"), first.index("y"))
        rows = rows[1:]
    elif len(first) != 2:
        raise ValueError(f"{path}: expected two columns x, y without a header, "
                         f"got {len(first)} on line 1")
    width = len(first)
    out = []
    for i, r in enumerate(rows, start=1):
        if len(r) != width:
            raise ValueError(f"{path}: data row {i} has {len(r)} fields, expected {width}")
        try:
            xy = [float(r[cols[0]]), float(r[cols[1]])]
        except ValueError:
            raise ValueError(f"{path}: data row {i} is not numeric: {r}") from None
        if not np.isfinite(xy).all():
            raise ValueError(f"{path}: data row {i} is not finite: {r}")
        out.append(xy)
    if len(out) < 2:
        raise ValueError(f"{path}: need at least 2 waypoints, got {len(out)}")
    return np.array(out)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def start_pose(path: Path) -> np.ndarray:
    """The first path point with the path heading: (B, 3)."""
    return np.concatenate([path.xy[:, 0], path.heading[:, :1]], axis=1)
