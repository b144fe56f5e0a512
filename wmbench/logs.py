"""A user's own logged run, read and aligned to a fixed step, for replay (``replay --log``).

Two layouts are read:

* **wmbench's** (docs/integrations.md, "Bring a log"): a folder with ``odometry`` (``t``
  s, ``v`` m/s, ``omega`` rad/s), ``measurements`` (``t`` s, ``landmark`` id, ``range_m``,
  ``bearing_rad``), ``landmarks`` (``landmark`` id, ``x_m``, ``y_m``) and, optionally,
  ``groundtruth`` (``t`` s, ``x_m``, ``y_m``, ``theta_rad``), each a ``.csv`` (a header
  row naming the columns) or a ``.parquet`` file, and an optional ``log.toml`` (``dt``
  s, ``start = [x, y, theta]``, ``[noise]`` sig_v, sig_w, sig_r, sig_b: what the
  observers assume);
* **UTIAS MRCLAM** (Leung et al., IJRR 2011): ``Robot<N>_Odometry.dat``,
  ``Robot<N>_Measurement.dat``, ``Robot<N>_Groundtruth.dat``, ``Landmark_Groundtruth.dat``
  and ``Barcodes.dat`` (whitespace columns, ``#`` comments), and the same optional
  ``log.toml``. Measurements name barcodes; those of the other robots' barcodes (subjects
  1-5) are ignored.

Alignment (:func:`align`): steps k = 0..T-1 cover (t_k, t_k+1] with t_k = t0 + k dt. The
step's odometry is the last sample at or before t_k (zero-order hold); its measurements
are those timed in (t_k, t_k+1] (one per landmark: a second one in the same step is
dropped and counted); its ground truth is interpolated at t_k+1 (the pose the step's
estimate is compared with). The start pose is the ground truth at t0 (else ``start``,
else the origin). Every defect (a missing column, unsorted or repeated time stamps, a
landmark id the map lacks, a non-finite value) is one WmbenchError naming file and row.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmbench.errors import WmbenchError

MAX_LOG_BYTES = 256 << 20  # a log file (MRCLAM's largest is about 40 MiB)
MAX_STEPS = 2_000_000
TABLES = {
    "odometry": ("t", "v", "omega"),
    "measurements": ("t", "landmark", "range_m", "bearing_rad"),
    "landmarks": ("landmark", "x_m", "y_m"),
    "groundtruth": ("t", "x_m", "y_m", "theta_rad"),
}
DEFAULT_NOISE = {"sig_v": 0.05, "sig_w": 0.05, "sig_r": 0.1, "sig_b": 0.05}
MRCLAM_DT = 0.02  # s, the step the dataset's own sampling script uses
MRCLAM_ROBOTS = range(1, 6)  # robot subjects; landmarks are 6..20


@dataclass(frozen=True)
class RawLog:
    """A log as read: each table a dict of column arrays, the landmark map, the settings,
    and the sha256 of every file read (the log's identity)."""

    name: str
    layout: str  # "wmbench" | "mrclam"
    tables: dict[str, dict[str, np.ndarray]]
    settings: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # file name -> sha256
    ignored: int = 0  # MRCLAM: measurements of other robots


@dataclass(frozen=True)
class AlignedLog:
    """A log on a fixed step. T steps, K landmarks (ids ``landmark_ids``)."""

    name: str
    dt: float
    t0: float
    u_odo: np.ndarray  # (T, 2) v, omega
    z: np.ndarray  # (T, K, 2) range, bearing
    mask: np.ndarray  # (T, K)
    landmark_ids: np.ndarray  # (K,)
    landmarks: np.ndarray  # (K, 2) m
    start: np.ndarray  # (3,)
    truth: np.ndarray | None  # (T, 3): the pose at the end of each step
    noise: dict[str, float]
    dropped: int  # second measurements of a landmark within one step
    ignored: int

    @property
    def n_steps(self) -> int:
        return int(self.u_odo.shape[0])


# ---------------------------------------------------------------------------- reading
def _read(path: Path, what: str) -> bytes:
    from wmbench.safeio import read_bytes

    return read_bytes(path, what, MAX_LOG_BYTES)


def _table(path: Path, data: bytes, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A CSV (header row) or Parquet table's ``columns`` as float arrays."""
    import pyarrow as pa

    try:
        if path.suffix == ".parquet":
            import pyarrow.parquet as pq

            t = pq.read_table(io.BytesIO(data))
        else:
            import pyarrow.csv as pcsv

            t = pcsv.read_csv(io.BytesIO(data), parse_options=pcsv.ParseOptions(
                ignore_empty_lines=True))
    except (pa.ArrowException, OSError) as e:
        raise WmbenchError(f"{path}: not a readable table ({str(e).splitlines()[0][:160]})"
                           ) from None
    missing = [c for c in columns if c not in t.column_names]
    if missing:
        raise WmbenchError(f"{path}: missing column(s) {', '.join(missing)} (it has "
                           f"{', '.join(t.column_names[:12]) or 'none'})")
    out = {}
    for c in columns:
        try:
            out[c] = np.asarray(t.column(c).to_numpy(zero_copy_only=False), dtype=float)
        except (ValueError, TypeError, pa.ArrowException):
            raise WmbenchError(f"{path}: column {c} is not numeric") from None
    return out


def _dat(path: Path, data: bytes, ncols: int) -> np.ndarray:
    """A whitespace-separated .dat file (``#`` comments) as an (N, ncols) float array."""
    rows = []
    for i, line in enumerate(data.decode("utf-8", "replace").splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != ncols:
            raise WmbenchError(f"{path}: line {i} has {len(parts)} fields, expected {ncols}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise WmbenchError(f"{path}: line {i} is not numeric") from None
    return np.array(rows, dtype=float).reshape(-1, ncols)


def _find(folder: Path, stem: str) -> Path | None:
    for suffix in (".csv", ".parquet"):
        p = folder / f"{stem}{suffix}"
        if p.exists():
            return p
    return None


def read_log(path: str | Path, robot: int = 1) -> RawLog:
    """The log in folder ``path`` (wmbench's layout, or MRCLAM's: ``robot`` picks the
    robot), every file read once through the input-file checks."""
    from wmbench.safeio import loads_toml

    folder = Path(path)
    if not folder.is_dir():
        raise WmbenchError(f"--log {path}: not a folder (a log is a folder of tables)")
    files: dict[str, str] = {}

    def load(p: Path, what: str) -> bytes:
        data = _read(p, what)
        files[p.name] = hashlib.sha256(data).hexdigest()
        return data

    settings: dict[str, Any] = {}
    meta = folder / "log.toml"
    if meta.exists():
        settings = loads_toml(load(meta, "log settings").decode("utf-8", "replace"), meta)
        unknown = set(settings) - {"dt", "start", "noise"}
        if unknown:
            raise WmbenchError(f"{meta}: unknown field(s) {', '.join(sorted(unknown))} "
                               "(known: dt, start, noise)")
    if (folder / "Barcodes.dat").exists():
        return _read_mrclam(folder, robot, load, files, settings)
    tables = {}
    for name, cols in TABLES.items():
        p = _find(folder, name)
        if p is None:
            if name == "groundtruth":
                continue
            raise WmbenchError(f"--log {path}: no {name}.csv or {name}.parquet (a log "
                               "folder holds odometry, measurements, landmarks and, "
                               "optionally, groundtruth)")
        tables[name] = _table(p, load(p, f"log table {p.name}"), cols)
    return RawLog(folder.name, "wmbench", tables, settings, files)


def _read_mrclam(folder: Path, robot: int, load, files, settings: dict[str, Any]) -> RawLog:
    if robot not in MRCLAM_ROBOTS:
        raise WmbenchError(f"--robot must be one of 1..5 (the MRCLAM robots), got {robot}")

    def dat(name: str, ncols: int) -> np.ndarray:
        p = folder / name
        if not p.exists():
            raise WmbenchError(f"--log {folder}: an MRCLAM folder needs {name}")
        return _dat(p, load(p, f"MRCLAM file {name}"), ncols)

    barcodes = dat("Barcodes.dat", 2)
    lm = dat("Landmark_Groundtruth.dat", 5)
    odo = dat(f"Robot{robot}_Odometry.dat", 3)
    meas = dat(f"Robot{robot}_Measurement.dat", 4)
    gt = dat(f"Robot{robot}_Groundtruth.dat", 4) if (
        folder / f"Robot{robot}_Groundtruth.dat").exists() else None
    subject_of = {int(b): int(s) for s, b in barcodes}
    subj = np.array([subject_of.get(int(b), -1) for b in meas[:, 1]], dtype=np.int64)
    bad = np.flatnonzero(subj < 0)
    if bad.size:
        i = int(bad[0])
        raise WmbenchError(f"{folder / f'Robot{robot}_Measurement.dat'}: barcode "
                           f"{int(meas[i, 1])} (data row {i + 1}) is not in Barcodes.dat")
    robots = np.isin(subj, list(MRCLAM_ROBOTS))
    meas, subj = meas[~robots], subj[~robots]
    tables = {
        "odometry": {"t": odo[:, 0], "v": odo[:, 1], "omega": odo[:, 2]},
        "measurements": {"t": meas[:, 0], "landmark": subj.astype(float),
                         "range_m": meas[:, 2], "bearing_rad": meas[:, 3]},
        "landmarks": {"landmark": lm[:, 0], "x_m": lm[:, 1], "y_m": lm[:, 2]},
    }
    if gt is not None:
        tables["groundtruth"] = {"t": gt[:, 0], "x_m": gt[:, 1], "y_m": gt[:, 2],
                                 "theta_rad": gt[:, 3]}
    return RawLog(f"{folder.name}-robot{robot}", "mrclam", tables,
                  {"dt": MRCLAM_DT, **settings}, files, int(robots.sum()))


# ---------------------------------------------------------------------------- checks
def _finite(name: str, cols: Mapping[str, np.ndarray]) -> None:
    for c, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise WmbenchError(f"log table {name}: {c} is not finite in data row "
                               f"{int(bad[0]) + 1}")


def _sorted_times(name: str, t: np.ndarray, strict: bool) -> None:
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0 if strict else d < 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "repeats" if d[i - 1] == 0 else "goes back"
        raise WmbenchError(f"log table {name}: time stamps must increase; t {what} at data "
                           f"row {i + 1} ({float(t[i])!r} after {float(t[i - 1])!r})")


def _ids(name: str, v: np.ndarray) -> np.ndarray:
    if not np.all(v == np.round(v)):
        raise WmbenchError(f"log table {name}: landmark ids must be whole numbers")
    return v.astype(np.int64)


# ---------------------------------------------------------------------------- align
def _settings(raw: RawLog, dt: float | None, start) -> tuple[float, np.ndarray | None,
                                                             dict[str, float]]:
    s = raw.settings
    step = dt if dt is not None else s.get("dt", 0.1)
    if isinstance(step, bool) or not isinstance(step, int | float) or not \
            1e-4 <= float(step) <= 10.0:
        raise WmbenchError(f"log dt must be a number of seconds in [1e-4, 10], got {step!r}")
    pose = start if start is not None else s.get("start")
    if pose is not None:
        pose = np.asarray(pose, dtype=float) if not isinstance(pose, str) else None
        if pose is None or pose.shape != (3,) or not np.isfinite(pose).all():
            raise WmbenchError("log start must be three finite numbers [x, y, theta]")
    noise = dict(DEFAULT_NOISE)
    given = s.get("noise", {})
    if not isinstance(given, dict) or set(given) - set(DEFAULT_NOISE):
        raise WmbenchError(f"log [noise] fields are {', '.join(DEFAULT_NOISE)}")
    for k, v in given.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 100:
            raise WmbenchError(f"log noise {k} must be a positive number, got {v!r}")
        noise[k] = float(v)
    return float(step), pose, noise


def align(raw: RawLog, dt: float | None = None, start=None) -> AlignedLog:
    """The log on a fixed step ``dt`` (default: its settings', else 0.1 s); see the module
    docstring for the rules."""
    step, start_pose, noise = _settings(raw, dt, start)
    for name, cols in raw.tables.items():
        _finite(name, cols)
    odo, meas, lm = (raw.tables[n] for n in ("odometry", "measurements", "landmarks"))
    gt = raw.tables.get("groundtruth")
    _sorted_times("odometry", odo["t"], strict=True)
    _sorted_times("measurements", meas["t"], strict=False)
    if gt is not None:
        _sorted_times("groundtruth", gt["t"], strict=True)
    ids = _ids("landmarks", lm["landmark"])
    if len(set(ids.tolist())) != ids.size:
        raise WmbenchError("log table landmarks: a landmark id is listed twice")
    if ids.size == 0 or odo["t"].size < 2:
        raise WmbenchError("log: needs at least one landmark and two odometry samples")
    order = np.argsort(ids)
    ids, xy = ids[order], np.column_stack([lm["x_m"], lm["y_m"]])[order]
    mid = _ids("measurements", meas["landmark"])
    col = np.searchsorted(ids, mid)
    unknown = np.flatnonzero((col >= ids.size) | (ids[np.minimum(col, ids.size - 1)] != mid))
    if unknown.size:
        i = int(unknown[0])
        raise WmbenchError(f"log table measurements: landmark {int(mid[i])} (data row "
                           f"{i + 1}) is not in the landmark map")
    t0 = float(odo["t"][0]) if gt is None else max(float(odo["t"][0]), float(gt["t"][0]))
    t1 = float(odo["t"][-1]) if gt is None else min(float(odo["t"][-1]), float(gt["t"][-1]))
    T = int(np.floor((t1 - t0) / step + 1e-9))
    if T < 1:
        raise WmbenchError(f"log: odometry and ground truth overlap for less than one step "
                           f"of {step} s")
    if T > MAX_STEPS:
        raise WmbenchError(f"log: {T} steps of {step} s is more than {MAX_STEPS}; give a "
                           "larger --dt")
    tk = t0 + step * np.arange(T)
    held = np.searchsorted(odo["t"], tk, side="right") - 1  # last sample at or before t_k
    u = np.column_stack([odo["v"][held], odo["omega"][held]])
    K = ids.size
    z = np.zeros((T, K, 2))
    mask = np.zeros((T, K), dtype=bool)
    k_of = np.ceil((meas["t"] - t0) / step - 1e-9).astype(np.int64) - 1  # (t_k, t_k+1]
    keep = (k_of >= 0) & (k_of < T)
    k_of, c_of = k_of[keep], col[keep]
    r, b = meas["range_m"][keep], meas["bearing_rad"][keep]
    flat = k_of * K + c_of
    first = np.zeros(flat.size, dtype=bool)
    _, first_idx = np.unique(flat, return_index=True)  # the first in time (stable order)
    first[first_idx] = True
    z[k_of[first], c_of[first], 0], z[k_of[first], c_of[first], 1] = r[first], b[first]
    mask[k_of[first], c_of[first]] = True
    truth = None
    if gt is not None:
        te = tk + step
        th = np.unwrap(gt["theta_rad"])
        truth = np.column_stack([np.interp(te, gt["t"], gt["x_m"]),
                                 np.interp(te, gt["t"], gt["y_m"]), np.interp(te, gt["t"], th)])
        truth[:, 2] = np.angle(np.exp(1j * truth[:, 2]))
        g0 = np.array([np.interp(t0, gt["t"], gt["x_m"]), np.interp(t0, gt["t"], gt["y_m"]),
                       np.interp(t0, gt["t"], th)])
        g0[2] = float(np.angle(np.exp(1j * g0[2])))
        start_pose = g0 if start_pose is None else start_pose
    return AlignedLog(raw.name, step, t0, u, z, mask, ids, xy,
                      start_pose if start_pose is not None else np.zeros(3), truth, noise,
                      int((~first).sum()), raw.ignored)
