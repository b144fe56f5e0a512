"""Figures of a user's own runs, for ``wmbench plot`` and notebooks: each function
loads what it needs from the store (computing what is missing, as the wmbench.api
commands do, cached afterwards) and returns a ``matplotlib.figure.Figure``::

    from wmbench import plots
    fig = plots.trajectory("dr,ekf", "nominal", seed=0)
    plots.save(fig, "run.pdf")

The drawing is wmbench.report.figures' (the report's look: display names, fixed
colours per observer, legends outside the axes, no global matplotlib state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wmbench import api
from wmbench.errors import WmbenchError
from wmbench.progress import SILENT, Reporter
from wmbench.report import figures as F
from wmbench.report import names as N
from wmbench.runs.base import Episode
from wmbench.runs.execute import DEFAULT_BUDGET

SOURCES = ("closedloop", "replay")
QUANTITIES = {"pos": ("pos_curve_m", "position RMSE over forks (m)"),
              "head": ("head_curve_rad", "heading RMSE over forks (rad)")}


def check_out(path: Path | str) -> Path:
    """An output file whose extension names a figure format (.png, .pdf, .svg)."""
    path = Path(path)
    ext = path.suffix.lower().lstrip(".")
    if ext not in F.FORMATS:
        raise WmbenchError(f"--out {path}: the extension picks the format; use one of "
                           + ", ".join(f".{f}" for f in F.FORMATS))
    if not path.parent.is_dir():
        raise WmbenchError(f"--out {path}: folder {path.parent} does not exist")
    import os

    if not os.access(path.parent, os.W_OK | os.X_OK) or (
            path.exists() and not os.access(path, os.W_OK)):
        raise WmbenchError(f"--out {path}: cannot write there (permission denied)")
    return path


def save(fig, path: Path | str) -> Path:
    """Write a figure; the format follows the extension (PNG at 200 dpi, PDF, SVG). A file
    that cannot be written is one WmbenchError."""
    try:
        return F.save(fig, check_out(path))
    except OSError as e:
        raise WmbenchError(f"--out {path}: cannot write the figure "
                           f"({e.strerror or type(e).__name__})") from None


def _one_condition(condition: str, conditions_file, scenario=None) -> object:
    conds = api.conditions(condition, conditions_file, scenario)
    if len(conds) != 1:
        raise WmbenchError(f"--condition {condition!r} names {len(conds)} conditions; a "
                           "trajectory is drawn for one")
    return conds[0]


def trajectory(observers: str | Sequence[str], condition: str = "nominal", seed: int = 0, *,
               source: str = "closedloop", episode: Episode | None = None,
               conditions_file=None, store=None, executor=None, reporter: Reporter = SILENT,
               budget: int = DEFAULT_BUDGET) -> object:
    """True pose, estimate and reference path of one condition and seed, per observer:
    from closed-loop traces (the estimate drives the robot; each observer its own run)
    or from the replay of a logged expert trajectory (one true path for all)."""
    if source not in SOURCES:
        raise WmbenchError(f"--source must be one of {', '.join(SOURCES)}, got {source!r}")
    if seed < 0:
        raise WmbenchError(f"--seed must be >= 0, got {seed}")
    ep = episode or Episode()
    cond = _one_condition(condition, conditions_file, ep.scenario)
    st = api.open_store(store)
    kw = {"episode": ep, "conditions_file": conditions_file, "store": st,
          "executor": executor, "reporter": reporter, "budget": budget}
    runs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    true_xy = None
    sc = ep.scenario
    # the plant's two position columns (the unicycle's x, y; the quadrotor's x, z)
    tx, ty = sc.layout.state_columns("_true")[:2]
    ex, ey = sc.layout.state_columns("_est")[:2]
    if source == "closedloop":
        res = api.closedloop(observers, cond.name, [seed], traces=True, **kw)
        for u in res.units:
            t = st.read("closedloop_steps", u.key).to_pydict()
            runs[u.observer.name] = (np.column_stack([t[tx], t[ty]]),
                                     np.column_stack([t[ex], t[ey]]))
        path = sc.plant.reference_xy(sc.make_path(ep.n_steps, batch=1))[0]
    else:
        res = api.replay(observers, cond.name, [seed], **kw)
        log = st.read("trajectories", res.units[0].trajectories.key)
        true_xy = np.column_stack([log.column(tx).to_numpy(), log.column(ty).to_numpy()])
        for u in res.units:
            t = st.read("replay_steps", u.key).to_pydict()
            runs[u.observer.name] = (true_xy, np.column_stack([t[ex], t[ey]]))
        # expert trajectories may randomize the path: this run's parameters are logged
        over = {c.removeprefix("path_"): np.array([log.column(c)[0].as_py()], dtype=float)
                for c in log.column_names if c.startswith("path_")}
        path = sc.plant.reference_xy(sc.make_path(ep.n_steps, overrides=over))[0]
    what = "closed loop" if source == "closedloop" else "replay"
    return F.trajectory(path, runs, f"{what}, {N.condition(cond.name)}, seed {seed}",
                        closed=sc.path_end == "wrap", true_xy=true_xy)


def growth(observers: str | Sequence[str], conditions: str = "nominal", seeds=10, *,
           H: int = 40, k: int | None = None, mode: str = "measured", quantity: str = "pos",
           warmup: int = 10, stride: int = 10, episode: Episode | None = None,
           conditions_file=None, store=None, executor=None, reporter: Reporter = SILENT,
           budget: int = DEFAULT_BUDGET) -> object:
    """Rollout error against horizon h = 1..H (RMSE over all forks and seeds at each h),
    one curve per observer, one panel per condition."""
    if quantity not in QUANTITIES:
        raise WmbenchError(f"--quantity must be one of {', '.join(QUANTITIES)}, got "
                           f"{quantity!r}")
    if mode == "policy" and k is not None:
        raise WmbenchError("policy rollouts deliver no measurements: use --k inf")
    ep = episode or Episode()
    res = api.rollout(observers, conditions, seeds, grid=[(H, k)], mode=mode, warmup=warmup,
                      stride=stride, episode=ep, conditions_file=conditions_file, store=store,
                      executor=executor, reporter=reporter, budget=budget)
    col, ylabel = QUANTITIES[quantity]
    panels: dict[str, dict] = {}
    for r in res.rows:
        curve = r[col]
        p = panels.setdefault(r["condition"], {"title": N.condition(r["condition"]),
                                               "curves": {}})
        p["curves"][r["observer"]] = (np.arange(1, len(curve) + 1), curve)
    what = ("policy-coupled" if mode == "policy" else "measurement-free" if k is None
            else f"measurement-updated, k = {k}")
    fig = F.growth(list(panels.values()), dt=ep.scenario.dt, ylabel=ylabel)
    fig.suptitle(f"{what} rollouts, {len(api.seeds_of(seeds))} seeds")
    return fig


def rank_scatter(metrics: str | Sequence[str], target: str = "closedloop_ct",
                 observers: str | Sequence[str] = "core", conditions: str = "sweep24",
                 seeds: int = 10, *, warmup: int = 10, stride: int = 10,
                 episode: Episode | None = None, conditions_file=None, store=None,
                 executor=None, reporter: Reporter = SILENT, budget: int = DEFAULT_BUDGET
                 ) -> object:
    """Closed loop (``target``) against each offline score, one point per observer and
    condition, one panel per score, titled with the pooled Spearman rho of
    ``wmbench rank`` (the same scores, by the same SQL)."""
    from wmbench.observers import registry
    from wmbench.runs.execute import ExecOptions
    from wmbench.runs.kinds import get_metric
    from wmbench.runs.scores import score_inputs
    from wmbench.stats.catalog import split_names
    from wmbench.stats.rank import score_pairs

    names = split_names([metrics] if isinstance(metrics, str) else list(metrics))
    if not names:
        raise WmbenchError("no metric given")
    ms, tgt = [get_metric(n) for n in names], get_metric(target)
    if tgt in ms:
        raise WmbenchError(f"metric {tgt.name} is the target itself")
    ep = episode or Episode()
    st = api.open_store(store)
    specs = registry.resolve(observers, ep.scenario)
    conds = api.conditions(conditions, conditions_file, ep.scenario)
    seed_set = api.seeds_of(seeds)
    if seed_set != tuple(range(len(seed_set))):
        raise WmbenchError("rank scores need the seeds 0..N-1 (--seeds N)")
    *inputs, target = score_inputs(st, [*ms, tgt], specs, conds, seed_set, ep, warmup, stride,
                                   compute_inputs=True, how=ExecOptions(
                                       executor, reporter, budget, api.store_hint(st)))
    rows, rho = score_pairs(inputs, target, [s.name for s in specs], [c.name for c in conds])
    panels = [{"title": m.name, "xlabel": N.metric(m.name), "rho": rho[m.name],
               "points": [(r["observer"], r["x"], r["y"]) for r in rows
                          if r["metric"] == m.name]} for m in ms]
    fig = F.proxy_scatter(panels, ylabel=N.metric(tgt.name))
    fig.suptitle(f"{len(conds)} conditions x {len(specs)} observers, {len(seed_set)} seeds; "
                 "one point per observer and condition")
    return fig


def scenario(name: str | Path | None = None):
    """A scenario's track, start and landmarks (``wmbench scenarios NAME --plot``), its
    title the preview's numbers (lap length, lap time at the commanded speed)."""
    sc = api.load(name)
    path = sc.make_path(sc.steps, batch=1)
    pv = sc.preview()
    return F.track(path.xy[0], sc.landmark_xy,
                   f"{sc.name}: lap {pv['lap_length_m']:.1f} m, {pv['lap_time_s']:.1f} s at "
                   f"{sc.speed:g} m/s; episode {pv['episode_s']:g} s", closed=path.closed,
                   heading0=float(path.heading[0, 0]))
