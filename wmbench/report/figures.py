"""Figures of the study. Each function takes precomputed rows and returns a Figure.

No pyplot and no global matplotlib state: figures are ``matplotlib.figure.Figure``
objects built (and, by ``save``/``to_bytes``, written) inside ``matplotlib.rc_context(STYLE)``,
so the caller's rcParams are never touched. Observers are shown by their display names
(wmbench.report.names) and keep one look (colour, line style, hatch, marker) in every
figure: a model's curriculum variant (``+lb``, the paper's †) is a lighter shade of the
model's colour, dashed, hatched. Legends sit outside the axes (they cover no data) and
gather the entries of every axis of the figure, twin axes included.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatter, MaxNLocator

from wmbench.report import names as N

# Okabe & Ito's colour-blind-safe palette; every base model also has its own marker, so
# no two observers are told apart by colour alone (a reader with a colour-vision
# deficiency, a greyscale print)
PALETTE = {
    "dr": "#999999", "ekf": "#000000", "gru_dr": "#E69F00", "ssm_dr": "#D55E00",
    "gru_ekf": "#0072B2", "ssm_ekf": "#009E73",
}
MARKERS = {"dr": "v", "ekf": "o", "gru_dr": "^", "ssm_dr": "s", "gru_ekf": "D",
           "ssm_ekf": "P"}
EXTRA = ["#CC79A7", "#56B4E9", "#F0E442", "#882255", "#44AA99"]
ACCENT = ("#0072B2", "#D55E00")  # a figure's two quantities

STYLE = {"font.size": 9, "axes.titlesize": 9.5, "axes.labelsize": 9, "legend.fontsize": 8,
         "xtick.labelsize": 8, "ytick.labelsize": 8, "legend.frameon": False,
         "axes.grid": False, "pdf.fonttype": 42, "svg.fonttype": "path",
         "svg.hashsalt": "wmbench", "figure.dpi": 100, "savefig.dpi": 200}
DPI = 200
FORMATS = ("png", "pdf", "svg")
_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None},
             "svg": {"Date": None}}


def recorded(fn: Callable) -> Callable:
    """Mark ``fn`` (a figure builder) so that its figures remember what built them: its
    module, name and arguments (``figure_key``)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        fig = fn(*args, **kwargs)
        fig._wmbench_built = (fn.__module__, fn.__name__, args, kwargs)
        return fig
    return wrapper


def styled(fn: Callable) -> Callable:
    """Run ``fn`` (a figure builder) inside ``rc_context(STYLE)``; its figures are
    ``recorded``."""
    @functools.wraps(fn)
    def in_style(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)
    return recorded(in_style)


# ------------------------------------------------------------------------------ cache
FIGURE_CACHE = ".figures.json"  # in a report's figures/ folder: stem -> key, file hashes


@functools.lru_cache(maxsize=8)
def _code_fingerprint(module: str = __name__) -> str:
    """What else decides a figure's bytes: the source of the builder's module, of this
    one and of the display names, matplotlib's version, the formats and the resolution."""
    import hashlib
    import importlib
    import inspect

    h = hashlib.sha256()
    for name in dict.fromkeys((module, __name__, "wmbench.report.names")):
        try:
            h.update(inspect.getsource(importlib.import_module(name)).encode())
        except (ImportError, OSError, TypeError):  # no source to read: never reuse one
            return ""
    h.update(f"{matplotlib.__version__}|{np.__version__}|{FORMATS}|{DPI}".encode())
    return h.hexdigest()


def _feed(h, v) -> bool:
    """Hash a builder argument by type and value; False for a type it does not know."""
    if v is None or isinstance(v, (bool, int, str)):
        h.update(f"{type(v).__name__}:{v!r};".encode())
    elif isinstance(v, float):
        h.update(f"float:{v.hex()};".encode())
    elif isinstance(v, np.generic):
        return _feed(h, v.item())
    elif isinstance(v, np.ndarray):
        if v.dtype.hasobject:
            return _feed(h, v.tolist())
        h.update(f"nd:{v.dtype.str}:{v.shape};".encode())
        h.update(np.ascontiguousarray(v).tobytes())
    elif isinstance(v, (list, tuple)):
        h.update(f"{type(v).__name__}:{len(v)}[".encode())
        if not all(_feed(h, x) for x in v):
            return False
        h.update(b"]")
    elif dataclasses.is_dataclass(v) and not isinstance(v, type):
        h.update(f"dc:{type(v).__module__}.{type(v).__qualname__}(".encode())
        for f in dataclasses.fields(v):
            if not (_feed(h, f.name) and _feed(h, getattr(v, f.name))):
                return False
        h.update(b")")
    elif isinstance(v, dict):
        h.update(f"dict:{len(v)}{{".encode())
        for k, x in v.items():  # insertion order: it is the order the builder sees
            if not (_feed(h, k) and _feed(h, x)):
                return False
        h.update(b"}")
    else:
        return False
    return True


def figure_key(fig: Figure) -> str | None:
    """A content hash of what a figure's bytes depend on: its builder, the builder's
    arguments, and ``_code_fingerprint()``; None for a figure built elsewhere or from an
    argument whose value cannot be hashed (it is then always drawn)."""
    import hashlib

    built = getattr(fig, "_wmbench_built", None)
    if built is None:
        return None
    module, name, args, kwargs = built
    code = _code_fingerprint(module)
    if not code:
        return None
    h = hashlib.sha256(f"wmbench-figure-1|{code}|{module}.{name}|".encode())
    if not (_feed(h, list(args)) and _feed(h, dict(sorted(kwargs.items())))):
        return None
    return h.hexdigest()


class FigureCache:
    """The figures already in a report folder, by the key of what drew them.

    ``<figures>/.figures.json`` maps a figure's file stem to its ``figure_key`` and the
    sha256 of each of its files. A figure is reused only when its key is the same and
    every one of its files is present with the same sha256 (a file edited or removed
    since is drawn again); anything else about the record is a miss, never an error."""

    def __init__(self, folder: Path):
        import json

        self.folder = Path(folder)
        self.path = self.folder / FIGURE_CACHE
        try:
            raw = json.loads(self.path.read_text("utf-8"))
        except (OSError, ValueError):
            raw = {}
        self.entries: dict = raw if isinstance(raw, dict) else {}

    def get(self, stem: str, key: str | None) -> dict[str, bytes] | None:
        import hashlib

        e = self.entries.get(stem)
        if key is None or not isinstance(e, dict) or e.get("key") != key or \
                not isinstance(e.get("sha256"), dict) or set(e["sha256"]) != set(FORMATS):
            return None
        out = {}
        for fmt in FORMATS:
            try:
                data = (self.folder / f"{stem}.{fmt}").read_bytes()
            except OSError:
                return None
            if hashlib.sha256(data).hexdigest() != e["sha256"][fmt]:
                return None
            out[fmt] = data
        return out

    def put(self, stem: str, key: str | None, files: dict[str, bytes]) -> None:
        import hashlib

        if key is None:
            self.entries.pop(stem, None)
            return
        self.entries[stem] = {"key": key, "sha256": {
            fmt: hashlib.sha256(data).hexdigest() for fmt, data in files.items()}}

    def encode(self) -> bytes:
        import json

        return json.dumps(self.entries, sort_keys=True, indent=1).encode()


def to_bytes(fig: Figure, fmt: str = "png", dpi: int = DPI) -> bytes:
    """The figure as PNG, PDF or SVG bytes (no timestamps: same figure, same bytes)."""
    import io

    if fmt not in _METADATA:
        raise ValueError(f"unknown figure format {fmt!r} (png, pdf, svg)")
    buf = io.BytesIO()
    with matplotlib.rc_context(STYLE):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=_METADATA[fmt])
    return buf.getvalue()


def all_formats(fig: Figure, dpi: int = DPI) -> dict[str, bytes]:
    """The figure in every one of FORMATS. The layout engine runs for the first format
    only; the others reuse its axes positions (a constrained layout is a third of the
    time of a save)."""
    out = {FORMATS[0]: to_bytes(fig, FORMATS[0], dpi)}
    engine = fig.get_layout_engine()
    fig.set_layout_engine("none")
    try:
        for fmt in FORMATS[1:]:
            out[fmt] = to_bytes(fig, fmt, dpi)
    finally:
        fig.set_layout_engine(engine)
    return out


class Renderer:
    """Figures to bytes in every format (``all_formats``), on ``processes`` worker processes
    when more than one: matplotlib draws in Python, so threads would not help, and a report's
    two dozen figures in three formats are most of its time. A figure goes to a worker
    pickled (the bytes are those of drawing it here); one that cannot be pickled is drawn
    here. Start it early (``start``) and the workers import matplotlib while the report
    reads the store; otherwise they start with the first ``render`` of two figures or
    more (a report whose figures are all reused starts none)."""

    def __init__(self, processes: int = 1):
        self.processes = max(1, int(processes))
        self._pool = None

    def start(self) -> Renderer:
        if self.processes > 1 and self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(self.processes, mp_context=mp.get_context("spawn"),
                                             initializer=_worker_init)
        return self

    def render(self, figs: Sequence[Figure]) -> list[dict[str, bytes]]:
        import pickle

        if not figs:
            return []
        self.start()
        if self._pool is None or len(figs) < 2:
            return [all_formats(f) for f in figs]
        jobs = []
        for f in figs:
            try:
                jobs.append((f, self._pool.submit(_render_pickled, pickle.dumps(f))))
            except Exception:  # noqa: BLE001 - an artist that does not pickle: draw it here
                jobs.append((f, None))
        return [self._result(f, job) for f, job in jobs]

    @staticmethod
    def _result(fig: Figure, job) -> dict[str, bytes]:
        if job is not None:
            try:
                return job.result()
            except Exception:  # noqa: BLE001 - a worker that failed or died: draw it here
                pass
        return all_formats(fig)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _worker_init() -> None:
    import importlib

    matplotlib.use("Agg")
    for backend in ("agg", "pdf", "svg"):  # imported once, before the first figure
        importlib.import_module(f"matplotlib.backends.backend_{backend}")


def _render_pickled(data: bytes) -> dict[str, bytes]:
    import pickle

    return all_formats(pickle.loads(data))


def save(fig: Figure, path: Path | str, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path``; the format follows the extension (.png, .pdf, .svg)."""
    path = Path(path)
    path.write_bytes(to_bytes(fig, path.suffix.lower().lstrip("."), dpi))
    return path


# ------------------------------------------------------------------------------ looks
@dataclass(frozen=True)
class Look:
    color: str
    ls: str = "-"
    hatch: str = ""
    marker: str = "o"
    filled: bool = True  # a variant's marker is hollow

    @property
    def mfc(self) -> str:
        """The marker's face colour: the line's, or white for a hollow one."""
        return self.color if self.filled else "white"


# curriculum / ablation variants: (shade: + lighter, - darker), line style, hatch; the
# base model keeps its marker (hollow for a variant), so colour is never the only cue
_VARIANTS = {"lb": (0.5, "--", "///"), "std300": (-0.35, "-.", "..."),
             "dm300": (0.25, ":", "xxx"), "nosel": (-0.35, "-.", "\\\\\\"),
             "nomask": (0.45, ":", "ooo")}
_MARKERS = "os^vDP*Xh"


def shade(c: str, amount: float) -> str:
    """Mix a colour toward white (amount > 0) or black (amount < 0)."""
    rgb = np.array(to_rgb(c))
    target = 1.0 if amount > 0 else 0.0
    return to_hex(rgb + (target - rgb) * abs(amount))


def look(observer: str) -> Look:
    """The canonical look of an observer: its base model's colour, shaded per variant."""
    p = N.parts(observer) or {"base": observer, "ablation": "", "curriculum": ""}
    base = p["base"]
    h = sum(map(ord, base))
    c = PALETTE.get(base, EXTRA[h % len(EXTRA)])
    lk = Look(c, marker=MARKERS.get(base, _MARKERS[h % len(_MARKERS)]))
    for v in (p["ablation"], p["curriculum"]):
        if v:
            amt, ls, hatch = _VARIANTS.get(v, (0.3, "--", "+++"))
            lk = Look(shade(lk.color, amt) if base != "ekf" or amt > 0 else "#555555", ls,
                      lk.hatch + hatch, lk.marker, filled=False)
    return lk


def looks(observers: Sequence[str]) -> dict[str, Look]:
    """Looks of the observers of one figure, all distinct (a repeat, e.g. another
    training seed of the same model, gets another shade and marker)."""
    out: dict[str, Look] = {}
    seen: set[tuple[str, str, str]] = set()
    for o in observers:
        lk = look(o)
        i = 0
        while (lk.color, lk.ls, lk.hatch, lk.marker) in seen:
            i += 1
            amt = (0.3 if i % 2 else -0.3) * math.ceil(i / 2) / 1.5
            lk = replace(look(o), color=shade(look(o).color, max(-0.8, min(0.8, amt))),
                         marker=_MARKERS[i % len(_MARKERS)])
        seen.add((lk.color, lk.ls, lk.hatch, lk.marker))
        out[o] = lk
    return out


def color(observer: str) -> str:
    return look(observer).color


def style(observer: str) -> str:
    return look(observer).ls


# ------------------------------------------------------------------------------ layout
def _fig(nrows: int = 1, ncols: int = 1, w: float = 6.4, h: float = 4.0,
         **kw) -> tuple[Figure, list]:
    fig = Figure(figsize=(w, h), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw).ravel().tolist()
    return fig, axes


def _grid(n: int) -> tuple[int, int]:
    """Rows and columns for n panels, none left empty where n allows it."""
    if n <= 3:
        return 1, max(n, 1)
    if n == 4:
        return 2, 2
    return math.ceil(n / 3), 3


def legend(fig: Figure, axes: Sequence, loc: str = "outside lower center",
           ncols: int | None = None, title: str | None = None):
    """One legend for the figure, outside the axes, with every labelled artist of
    ``axes`` (twin axes included) once."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels and not lab.startswith("_"):
                handles.append(h)
                labels.append(lab)
    if not handles:
        return None
    if ncols is None:
        ncols = 1 if loc.startswith("outside right") else min(len(labels), 4)
    order = _row_major(len(labels), ncols)
    return fig.legend([handles[i] for i in order], [labels[i] for i in order], loc=loc,
                      ncols=ncols, title=title)


def _row_major(n: int, ncols: int) -> list[int]:
    """Entry order that makes matplotlib's column-by-column legend read row by row."""
    nrows, nlarge = divmod(n, ncols)
    heights = [nrows + 1] * nlarge + [nrows] * (ncols - nlarge)
    cells = [(r, c) for r in range(max(heights, default=0)) for c in range(ncols)
             if r < heights[c]]
    return sorted(range(n), key=lambda k: (cells[k][1], cells[k][0]))


class _PlainLog(LogFormatter):
    """Log-axis tick labels as plain numbers (0.3, 1, 20), not 3e-01."""

    def _num_to_string(self, x, vmin, vmax):
        return f"{x:g}"


def _log_axis(ax, which: str = "y") -> None:
    """Log scale with plain tick labels (0.3, 1, 2; not 3x10^-1), minor ticks labelled
    only where the axis spans little more than a decade."""
    for name in which:
        axis = ax.yaxis if name == "y" else ax.xaxis
        (ax.set_yscale if name == "y" else ax.set_xscale)("log")
        axis.set_major_formatter(_PlainLog())
        axis.set_minor_formatter(_PlainLog(labelOnlyBase=False))


def _log_band(m: np.ndarray, ci: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A mean +- half-width band that stays positive on a log axis."""
    return np.maximum(m - ci, m * 0.05), m + ci


# ------------------------------------------------------------------------------ figures
@styled
def sweeps(rows: Sequence[dict], observers: Sequence[str],
           axes_def: dict[str, list[tuple[str, float]]], metric_label: str) -> Figure:
    """Closed-loop metric across each sweep. rows: observer, condition, mean, ci95."""
    cell = {(r["observer"], r["condition"]): r for r in rows}
    lk = looks(observers)
    nr, nc = _grid(len(axes_def))
    fig, axes = _fig(nr, nc, 3.4 * nc + 0.4, 2.9 * nr + 0.8)
    for ax in axes[len(axes_def):]:
        ax.remove()
    for ax, (axis, points) in zip(axes, axes_def.items(), strict=False):
        for o in observers:
            pts = sorted((x, cell[(o, c)]) for c, x in points if (o, c) in cell)
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            m = np.array([p[1]["mean"] for p in pts])
            ci = np.array([p[1]["ci95"] or 0.0 for p in pts])
            ax.plot(x, m, lk[o].ls, marker=lk[o].marker, ms=4, color=lk[o].color,
                    mfc=lk[o].mfc, label=N.observer(o))
            ax.fill_between(x, *_log_band(m, ci), color=lk[o].color, alpha=0.15, lw=0)
        ax.set_xlabel(N.axis(axis))
        ax.set_ylabel(metric_label)
        _log_axis(ax)
        ax.grid(alpha=0.3)
    legend(fig, axes[:len(axes_def)], ncols=min(len(observers), 6))
    return fig


@styled
def proxy_scatter(panels: Sequence[dict], ylabel: str = "closed-loop cross-track RMSE (m)"
                  ) -> Figure:
    """Closed loop vs offline score, one panel per metric: {title, xlabel, rho,
    points: [(observer, x, y)]}. An axis is logarithmic where all its values are > 0."""
    panels = [p for p in panels if p["points"]]
    fig, axes = _fig(1, max(len(panels), 1), 3.9 * max(len(panels), 1) + 0.3, 3.9)
    obs = list(dict.fromkeys(pt[0] for p in panels for pt in p["points"]))
    lk = looks(obs)
    for ax, p in zip(axes, panels, strict=False):
        for o in dict.fromkeys(pt[0] for pt in p["points"]):
            xy = np.array([(x, y) for ob, x, y in p["points"] if ob == o], dtype=float)
            ax.scatter(xy[:, 0], xy[:, 1], s=18, marker=lk[o].marker, label=N.observer(o),
                       alpha=0.9, facecolors=lk[o].mfc, edgecolors=lk[o].color, lw=0.9)
        pts = np.array([(x, y) for _, x, y in p["points"]], dtype=float)
        _log_axis(ax, "x" * bool(np.all(pts[:, 0] > 0)) + "y" * bool(np.all(pts[:, 1] > 0)))
        ax.set_xlabel(p["xlabel"])
        ax.set_ylabel(ylabel)
        rho = p.get("rho")
        rho_t = "undefined" if rho is None or not np.isfinite(rho) else f"{rho:.3f}"
        ax.set_title(f"{p['title']}\nSpearman $\\rho$ = {rho_t}")
        ax.grid(alpha=0.3, which="both")
    legend(fig, axes, ncols=min(len(obs), 6))
    return fig


@styled
def growth(panels: Sequence[dict], dt: float = 0.1,
           ylabel: str = "position RMSE over forks (m)") -> Figure:
    """Error growth with horizon: panels of {title, curves: {observer: (h, rmse) or
    (h, rmse, lo, hi)}}; a band from lo to hi where given (an interval over resampled
    seeds), a marker every few steps (each observer its own)."""
    panels = [p for p in panels if p["curves"]]
    fig, axes = _fig(1, max(len(panels), 1), 4.2 * max(len(panels), 1) + 0.3, 3.6)
    obs = list(dict.fromkeys(o for p in panels for o in p["curves"]))
    lk = looks(obs)
    for ax, p in zip(axes, panels, strict=False):
        for o, curve in p["curves"].items():
            h, e = np.asarray(curve[0]) * dt, np.asarray(curve[1], dtype=float)
            ax.plot(h, e, lk[o].ls, color=lk[o].color, marker=lk[o].marker, ms=3.5,
                    mfc=lk[o].mfc, markevery=max(1, len(h) // 6), label=N.observer(o))
            if len(curve) == 4:
                lo, hi = (np.asarray(v, dtype=float) for v in curve[2:])
                ax.fill_between(h, np.maximum(lo, e * 0.05), hi, color=lk[o].color,
                                alpha=0.15, lw=0)
        ax.set_xlabel("rollout horizon (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(p["title"])
        _log_axis(ax)
        ax.grid(alpha=0.3)
    legend(fig, axes, ncols=min(len(obs), 5))
    return fig


@styled
def lines_by_x(rows: Sequence[dict], observers: Sequence[str], xlabel: str,
               ylabel: str, title: str, log: bool = True) -> Figure:
    """Generic: rows of observer, x, mean, ci95 -> one line per observer with bands."""
    fig, (ax,) = _fig(1, 1, 6.0, 4.0)
    lk = looks(observers)
    for o in observers:
        pts = sorted((r["x"], r["mean"], r.get("ci95") or 0.0) for r in rows if r["observer"] == o)
        if not pts:
            continue
        x, m, ci = (np.array(v) for v in zip(*pts, strict=True))
        ax.plot(x, m, lk[o].ls, marker=lk[o].marker, ms=4, color=lk[o].color,
                mfc=lk[o].mfc, label=N.observer(o))
        band = _log_band(m, ci) if log else (m - ci, m + ci)
        ax.fill_between(x, *band, color=lk[o].color, alpha=0.15, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if log:
        _log_axis(ax)
    ax.grid(alpha=0.3)
    legend(fig, [ax], ncols=3)
    return fig


def _whiskers(ax, pos, lo, hi, horizontal: bool = False, **kw) -> None:
    """Whiskers spanning [lo, hi] exactly, wherever the estimate lies: a resampling
    interval need not contain its estimate (a percentile interval of a biased statistic),
    and matplotlib's errorbar refuses a negative extent."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    if horizontal:
        ax.errorbar(mid, pos, xerr=half, fmt="none", **kw)
    else:
        ax.errorbar(pos, mid, yerr=half, fmt="none", **kw)


@styled
def agreement_vs_k(rows: Sequence[dict], title: str, interval: str = "") -> Figure:
    """rows: k_label, rho, top1_failures, n_conditions (and rho_lo/rho_hi,
    top1_failures_lo/hi where the rank table has seed intervals) -> two panels sharing
    k: pooled Spearman rho (the axis fits the data and its intervals) and top-1 failures
    (of the conditions, whiskers: their intervals, in whole counts). ``interval`` names
    the whiskers in the caption's words."""
    fig, (ax, ax2) = _fig(2, 1, 5.2, 4.6, sharex=True,
                          gridspec_kw={"height_ratios": [3, 2]})
    x = np.arange(len(rows))
    n = rows[0]["n_conditions"] if rows else 0

    def col(name: str) -> np.ndarray:
        return np.array([np.nan if r.get(name) is None else r[name] for r in rows], float)

    rho, lo, hi = col("rho"), col("rho_lo"), col("rho_hi")
    ax.plot(x, rho, "-", color=ACCENT[0], marker="o", ms=5, label=r"pooled Spearman $\rho$")
    if np.isfinite(lo).any():
        _whiskers(ax, x, lo, hi, ecolor=ACCENT[0], capsize=3, lw=1,
                  label=interval or "interval")
    span = np.concatenate([rho, lo, hi])
    span = span[np.isfinite(span)]
    if span.size:
        a0, b0 = float(span.min()), float(span.max())
        pad = max(0.08 * (b0 - a0), 0.01)
        ax.set_ylim(max(-1.0, a0 - pad), min(1.0, b0 + pad))
    ax.set_ylabel(r"Spearman $\rho$")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    f, flo, fhi = col("top1_failures"), col("top1_failures_lo"), col("top1_failures_hi")
    ax2.bar(x, f, 0.5, color=ACCENT[1], alpha=0.55, hatch="//", edgecolor=ACCENT[1],
            label=f"top-1 failures (of {n} conditions)")
    if np.isfinite(flo).any():
        flo, fhi = np.floor(flo + 1e-9), np.ceil(fhi - 1e-9)  # whole counts, outward
        _whiskers(ax2, x, flo, fhi, ecolor="k", capsize=3, lw=1)
    ax2.set_ylim(0, max(n, 1))
    ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_ylabel(f"top-1 failures (of {n})")
    ax2.set_xticks(x, [N.k(r["k_label"]) for r in rows])
    ax2.set_xlabel("measurement-update interval k (steps)")
    ax2.grid(alpha=0.3, axis="y")
    legend(fig, [ax, ax2], ncols=2)  # three entries do not fit one row of this width
    return fig


@styled
def heatmap(values: np.ndarray, row_labels: Sequence[str], col_labels: Sequence[str],
            title: str, fmt: str = "{:.2f}", cbar: str = "", vmin: float | None = -1.0,
            vmax: float | None = 1.0, xlabel: str = "measurement-update interval k",
            ylabel: str = "horizon H (steps)") -> Figure:
    """Annotated heatmap (rows x cols); ``inf`` column labels are shown as infinity."""
    values = np.asarray(values, dtype=float)
    fig, (ax,) = _fig(1, 1, max(3.6, 1.0 + 0.9 * len(col_labels)),
                      max(2.6, 1.3 + 0.55 * len(row_labels)))
    im = ax.imshow(values, cmap="viridis", aspect="auto", vmin=vmin, vmax=vmax)
    ax.set_xticks(range(len(col_labels)), [N.k(c) for c in col_labels])
    ax.set_yticks(range(len(row_labels)), row_labels)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            v = values[i, j]
            if not np.isfinite(v):
                ax.text(j, i, "-", ha="center", va="center")
                continue
            r, g, b, _ = im.cmap(im.norm(v))
            ax.text(j, i, fmt.format(v), ha="center", va="center",
                    color="k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label=cbar)
    return fig


def _is_observer(name: str) -> bool:
    p = N.parts(name)
    return p is not None and p["base"] in N.BASES


@styled
def bars(groups: Sequence[str], series: dict[str, Sequence[float]], ylabel: str, title: str,
         errors: dict[str, tuple[Sequence[float], Sequence[float]]] | None = None,
         colors: dict[str, str] | None = None, log: bool = False,
         legend_cols: int | None = None, notes: dict[str, str] | None = None) -> Figure:
    """Grouped bars: groups on x (condition names shown by their display names), one bar
    per series (observer series by display name, colour and hatch); optional (low, high)
    whiskers. ``colors`` overrides the colour of a series; ``notes``: group -> a short
    text written above that group's tallest bar (a bar that needs its explanation)."""
    n = len(series)
    width = 0.8 / max(n, 1)
    x = np.arange(len(groups))
    labels = [N.condition(g) for g in groups]
    fig, (ax,) = _fig(1, 1, min(10.0, max(5.2, 0.5 * len(groups) * max(1, n) + 1.5)), 3.8)
    obs = [s for s in series if _is_observer(s)]
    lk = looks(obs)
    for i, (name, vals) in enumerate(series.items()):
        look_ = lk.get(name)
        c = (colors or {}).get(name) or (look_.color if look_ else None)
        pos = x - 0.4 + width * (i + 0.5)
        vals = np.asarray(vals, dtype=float)
        ax.bar(pos, vals, width, label=N.observer(name), color=c,
               hatch=look_.hatch if look_ else None, edgecolor="white" if look_ else None,
               linewidth=0)
        if errors and name in errors:
            lo, hi = (np.asarray(v, dtype=float) for v in errors[name])
            if log:  # a whisker below zero has no place on a log axis
                lo = np.maximum(lo, vals * 0.05)
            _whiskers(ax, pos, lo, hi, ecolor="k", capsize=2, lw=0.8)
    for g, text in (notes or {}).items():
        if g in groups:
            i = list(groups).index(g)
            top = np.nanmax([float(v[i]) for v in series.values()])
            ax.annotate(text, (float(x[i]), top), xytext=(0, 3), textcoords="offset points",
                        ha="center", va="bottom", fontsize=7)
            ax.margins(y=0.18)
    long = max(map(len, labels), default=0) * len(labels) > 60  # they would collide
    ax.set_xticks(x, labels, rotation=20 if long else 0, ha="right" if long else "center")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if log:
        _log_axis(ax)
    ax.grid(alpha=0.3, axis="y")
    if n > 1:
        legend(fig, [ax], ncols=legend_cols or min(n, 4))
    return fig


@styled
def metric_bars(labels: Sequence[str], panels: Sequence[tuple],
                title: str = "") -> Figure:
    """One horizontal-bar panel per quantity (its own axis and label), the same rows
    (``labels``) in each: e.g. Spearman rho and mean regret of four protocols. A panel is
    (xlabel, values) or (xlabel, values, (lo, hi)): whiskers over an interval."""
    fig, axes = _fig(1, len(panels), 2.7 * len(panels) + 2.4, 0.45 * len(labels) + 1.6,
                     sharey=True)
    y = np.arange(len(labels))
    for i, (ax, panel) in enumerate(zip(axes, panels, strict=True)):
        xlabel, vals = panel[0], panel[1]
        vals = np.asarray([np.nan if v is None else v for v in vals], dtype=float)
        ax.barh(y, vals, 0.6, color=ACCENT[i % len(ACCENT)], alpha=0.8,
                hatch=("", "//")[i % 2], edgecolor="white")
        ends = vals  # where each value's label goes: past its bar and its whisker
        if len(panel) > 2 and panel[2] is not None:
            lo, hi = (np.asarray([np.nan if v is None else v for v in b], dtype=float)
                      for b in panel[2])
            if np.isfinite(lo).any():
                _whiskers(ax, y, lo, hi, horizontal=True, ecolor="k",
                          capsize=3, lw=0.9)
                ends = np.where(vals >= 0, np.fmax(vals, hi), np.fmin(vals, lo))
        for yy, v, end in zip(y, vals, ends, strict=True):
            if np.isfinite(v):
                ax.annotate(f"{v:.3g}", (end, yy), xytext=(3 if v >= 0 else -3, 0),
                            textcoords="offset points", va="center",
                            ha="left" if v >= 0 else "right", fontsize=7)
        ax.set_xlabel(xlabel)
        ax.axvline(0, color="k", lw=0.6)
        ax.grid(alpha=0.3, axis="x")
        ax.margins(x=0.2)
    axes[0].set_yticks(y, labels)
    axes[0].invert_yaxis()
    if title:
        fig.suptitle(title)
    return fig


@styled
def trajectory(path_xy: np.ndarray | None, runs: dict[str, tuple[np.ndarray, np.ndarray]],
               title: str, closed: bool = True, true_xy: np.ndarray | None = None) -> Figure:
    """Reference path and, per observer, (true xy (T, 2), estimated xy (T, 2)).
    ``closed``: the path is a lap (drawn back to its start). ``true_xy``: one true
    trajectory shared by every observer (a replay): drawn once, runs give estimates."""
    fig, (ax,) = _fig(1, 1, 6.4, 5.0)
    if path_xy is not None and len(path_xy):
        p = np.vstack([path_xy, path_xy[:1]]) if closed else np.asarray(path_xy)
        ax.plot(p[:, 0], p[:, 1], color="#bbbbbb", lw=4, label="reference path",
                solid_capstyle="round")
    if true_xy is not None:
        ax.plot(true_xy[:, 0], true_xy[:, 1], "-", color="#555555", lw=1.4,
                label="true pose (logged expert run)")
        ax.plot(*true_xy[0], marker="o", ms=4, color="#555555")
    lk = looks(list(runs))
    for o, (t_xy, est_xy) in runs.items():
        name = N.observer(o)
        if true_xy is None:
            ax.plot(t_xy[:, 0], t_xy[:, 1], "-", color=lk[o].color, lw=1.4,
                    label=f"{name}: true pose")
            ax.plot(*t_xy[0], marker="o", ms=4, color=lk[o].color)
        ax.plot(est_xy[:, 0], est_xy[:, 1], ":", color=lk[o].color, lw=1.1,
                label=f"{name}: estimate")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    legend(fig, [ax], ncols=3 if true_xy is None else 2)
    return fig


@styled
def validation_curves(panels: Sequence[dict]) -> Figure:
    """Validation loss per epoch of trained models: panels of {title, curves: {model:
    val_loss (epochs + 1,) with epoch 0 the untrained model}, flagged: models whose best
    epoch is the last}. A model at its first training seed is labelled; its other seeds
    share its look, thinner; x: a flagged model's last (and best) epoch."""
    panels = [p for p in panels if p["curves"]]
    rows, cols = _grid(len(panels))
    fig, axes = _fig(rows, cols, 3.4 * cols + 0.4, 2.9 * rows + 0.8)
    for ax, p in zip(axes, panels, strict=False):
        for m, v in p["curves"].items():
            base, _, seed = m.partition("@")
            lk = look(base)
            e = np.arange(len(v))
            ax.plot(e[1:], v[1:], lk.ls, color=lk.color, lw=1.3 if not seed else 0.7,
                    alpha=1.0 if not seed else 0.6,
                    label=N.observer(base) if not seed else "_seed")
            if m in p.get("flagged", ()):
                ax.plot(e[-1], v[-1], "x", color="#000000", ms=5, mew=1.2,
                        label="best epoch = last")
        ax.set_xlabel("epoch")
        ax.set_ylabel("validation loss")
        ax.set_title(p["title"])
        _log_axis(ax)
        ax.grid(alpha=0.3)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    legend(fig, axes, ncols=4)
    return fig


@styled
def track(path_xy: np.ndarray, landmarks: np.ndarray, title: str, closed: bool = True,
          heading0: float | None = None) -> Figure:
    """A scenario's track (N, 2) m, its start (a triangle pointing along ``heading0``) and
    its landmarks (K, 2): ``wmbench scenarios NAME --plot``."""
    fig, (ax,) = _fig(1, 1, 4.6, 3.8)
    p = np.vstack([path_xy, path_xy[:1]]) if closed else np.asarray(path_xy)
    ax.plot(p[:, 0], p[:, 1], "-", color="#555555", lw=1.6, label="track")
    x0, y0 = path_xy[0]
    ax.plot([x0], [y0], marker=(3, 0, np.degrees(heading0 or 0.0) - 90), ms=9,
            color=ACCENT[1], ls="none", label="start")
    if len(landmarks):
        ax.plot(landmarks[:, 0], landmarks[:, 1], "s", ms=5, color=ACCENT[0], ls="none",
                label="landmarks")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    legend(fig, [ax], ncols=3)
    return fig
