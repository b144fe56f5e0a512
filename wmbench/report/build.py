"""Build every table, figure and claim check of the study from its artifacts.

One ``Section`` per design (its tables and figures, at the design's first training
seed) and one claim table over all designs (``wmbench.report.claims``: every claim at
every training seed of every design)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wmbench.report import figures as F
from wmbench.report import names as N
from wmbench.report import paper_numbers as P
from wmbench.report.claims import ClaimResult, evaluate
from wmbench.report.data import StudyData
from wmbench.stats import statistics as STATS
from wmbench.stats.intervals import INTERVAL_LABEL
from wmbench.study import Design, StudyContext
from wmbench.tables import Name, Num

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class Table:
    """A report table: cells are text, :class:`~wmbench.tables.Num` (a number, formatted
    only where shown; full precision in CSV) or :class:`~wmbench.tables.Name` (an
    observer: its display name, its id in CSV). ``command``: the command line(s) that
    make its artifacts, runnable as printed; ``keys``: the artifacts it read."""

    id: str
    title: str
    columns: list[str]
    rows: list[list]
    command: str | list[str]
    note: str = ""
    keys: list[str] = field(default_factory=list)

    @property
    def commands(self) -> list[str]:
        return [self.command] if isinstance(self.command, str) else list(self.command)


@dataclass
class Fig:
    id: str
    title: str
    figure: Figure
    caption: str
    command: str | list[str]
    keys: list[str] = field(default_factory=list)

    @property
    def commands(self) -> list[str]:
        return [self.command] if isinstance(self.command, str) else list(self.command)


@dataclass
class Section:
    """The tables and figures of one design (at its first training seed)."""

    design: Design
    seeds: int
    tables: list[Table] = field(default_factory=list)
    figures: list[Fig] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class Report:
    sections: list[Section] = field(default_factory=list)
    # claim id -> {column name -> ClaimResult}, in claim order; a column is a design
    # (the study report) or a scenario (the generalization report)
    claims: dict[str, dict[str, ClaimResult]] = field(default_factory=dict)
    # (column name, header) of the claim table; empty: one column per section's design
    claim_columns: list[tuple[str, str]] = field(default_factory=list)
    title: str = "wmbench study report"
    intro: str = ""

    @property
    def tables(self) -> list[Table]:
        return [t for s in self.sections for t in s.tables]

    @property
    def figures(self) -> list[Fig]:
        return [f for s in self.sections for f in s.figures]


def _finite(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def f3(v, d: int = 3, **kw) -> Num:
    """A number cell with ``d`` decimals shown (kw: Num's other fields)."""
    return Num(_finite(v), d, **kw)


def mci(r: dict | None, d: int = 3, paper: float | None = None) -> Num:
    """A seed summary's mean ± its 95% half-width."""
    if r is None or r.get("mean") is None:
        return Num(None, d, paper=paper)
    return Num(r["mean"], d, ci95=_finite(r.get("ci95")), paper=paper)


def obs(name: str) -> Name:
    """An observer cell: the paper's display name (GRU-EKF†), its id in CSV."""
    return Name(name, N.observer(name))


def stat(r: dict, col: str, with_ci: bool = True, of: int | None = None) -> Num:
    """A rank statistic of row ``r`` as the table of statistics shows it (its digits; a
    count's interval in whole counts), with its seed interval when there is one."""
    st = STATS.get(col)
    lo, hi = (r.get(f"{col}_lo"), r.get(f"{col}_hi")) if with_ci else (None, None)
    return Num(_finite(r.get(col)), st.digits, lo=_finite(lo), hi=_finite(hi), of=of,
               count=st.is_count)


def _cells(rows: list[dict]) -> dict:
    return {(r["observer"], r["condition"], r["metric"]): r for r in rows}


def _sweep_axes(data: StudyData) -> dict[str, list[tuple[str, float]]]:
    axes: dict[str, list[tuple[str, float]]] = {}
    for c in data.conds(data.study.c_sweep):
        axis, _, value = c.name.partition("=")
        axes.setdefault(axis, []).append((c.name, float(value)))
    return axes


STEPS: list[Callable[[StudyData, Section], None]] = []  # filled below


def build(store, study, designs: list[str] | None = None, seeds: int | None = None,
          threads: int = 1) -> Report:
    """The report of ``study`` at ``designs`` (default: all of the study's); ``seeds``
    overrides the paper design's evaluation seeds; ``threads`` read the proxy
    leaderboard's scores (the same numbers with any count). Reads artifacts only."""
    rep = Report()
    results: dict[str, list[ClaimResult]] = {}
    for name in designs or list(study.designs):
        ctx = StudyContext(study, study.design(name), seeds if name == "paper" else None)
        datas = [StudyData(store, ctx, ts, threads=threads)
                 for ts in ctx.design.training_seeds]
        sec = Section(ctx.design, ctx.n_seeds)
        for step in STEPS:
            step(datas[0], sec)
        for t in sec.tables:  # each key once, in the order read
            t.keys = list(dict.fromkeys(t.keys))
        for f in sec.figures:
            f.keys = list(dict.fromkeys(f.keys))
        rep.sections.append(sec)
        results[name] = evaluate(datas, name)
    for name, rs in results.items():
        for r in rs:
            rep.claims.setdefault(r.spec.id, {})[name] = r
    return rep


# ------------------------------------------------------------------------------ tables
def _nominal(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    obs_names = [s.name for s in d.specs(st.obs_primary)]
    cl = _cells(d.summary("closedloop", st.obs_primary, "nominal", "nominal"))
    rp = _cells(d.summary("replay", st.obs_primary, "nominal", "nominal"))
    rows = []
    for o in obs_names:
        p = P.NOMINAL.get(o, (None, None, None))
        rows.append([obs(o), mci(rp.get((o, "nominal", "pos_rmse_m"))), f3(p[0]),
                     mci(cl.get((o, "nominal", "ct_rmse_m"))), f3(p[1]),
                     mci(cl.get((o, "nominal", "diverged_frac"))), f3(p[2])])
    rep.tables.append(Table(
        "nominal", "Nominal performance", ["observer", "replay pos RMSE (m)", "paper",
                                           "cross-track RMSE (m)", "paper",
                                           "divergence fraction (share of steps)", "paper"],
        rows, d.commands("nominal"), f"mean ± 95% Student-t half-width over {n} seeds",
        d.keys("nominal")))
    # four degradation sweeps
    all_obs = [s.name for s in d.specs(f"{st.obs_primary},{st.obs_lb}")]
    sw = d.summary("closedloop", f"{st.obs_primary},{st.obs_lb}", st.c_sweep, "sweeps")
    ct = [r for r in sw if r["metric"] == "ct_rmse_m"]
    sweep_axes = _sweep_axes(d)
    rep.figures.append(Fig(
        "sweeps", f"Closed-loop cross-track RMSE across the {len(sweep_axes)} degradation "
        "sweeps", F.sweeps(ct, obs_names, sweep_axes, "cross-track RMSE (m)"),
        f"Primary observers; bands: 95% Student-t half-width over {n} seeds.",
        d.commands("sweeps"), d.keys("sweeps")))
    lb_obs = [o for pair in st.lb_pairs for o in pair]
    outage = [{"observer": r["observer"], "x": float(r["condition"].split("=")[1]),
               "mean": r["mean"], "ci95": r["ci95"]} for r in ct
              if r["condition"].startswith("dropout_len=") and r["observer"] in lb_obs]
    rep.figures.append(Fig(
        "lb_sweep", "Standard vs long-blackout training across the outage sweep",
        F.lines_by_x(outage, [o for o in lb_obs if o in all_obs], N.axis("dropout_len"),
                     "cross-track RMSE (m)", "standard vs long-blackout (†, dashed) training"),
        "Dashed, hollow markers, †: long-blackout-300 training (+lb). Bands: 95% Student-t "
        f"half-width over {n} seeds.", d.commands("sweeps"), d.keys("sweeps")))


def _rank_rows(run, names: list[str], labels: list[str] | None = None,
               paper: dict | None = None, with_ci: bool = False) -> list[list]:
    rows = []
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    for i, m in enumerate(names):
        r = by[m]
        p = (paper or {}).get(m if paper is not P.MODES else i, (None,) * 4)
        rows.append([(labels or names)[i], stat(r, "rho", with_ci), f3(p[0]),
                     stat(r, "top1_failures", with_ci, of=r["n_conditions"]),
                     Num(p[1], of=24, count=True) if p[1] is not None else Num(None),
                     stat(r, "regret_mean", with_ci), f3(p[2], 4),
                     stat(r, "regret_max", with_ci), f3(p[3], 4)])
    return rows


RANK_COLS = ["offline score", "Spearman ρ", "paper", "top-1 failures", "paper",
             "mean regret (m)", "paper", "max regret (m)", "paper"]


def _interval_note(boot: int) -> str:
    return (f"[brackets]: {INTERVAL_LABEL} ({boot} resamples of the evaluation seeds, per "
            "condition, with replacement; a count's bounds rounded outward to whole counts)")


def _selection(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.rank("selection")
    d.selection_run = run
    rep.tables.append(Table(
        "selection", "Offline selection criteria", RANK_COLS,
        _rank_rows(run, st.rank_selection, paper=P.SELECTION, with_ci=True),
        d.commands("selection"), _interval_note(st.seed_bootstrap), d.keys("selection")))
    # proxy scatter: replay vs measurement-free, closed loop on y
    cl = [r for r in d.summary("closedloop", st.obs_primary, st.c_sweep, "scatter")
          if r["metric"] == "ct_rmse_m"]
    ctv = {(r["observer"], r["condition"]): r["mean"] for r in cl}
    rp = [r for r in d.summary("replay", st.obs_primary, st.c_sweep, "scatter")
          if r["metric"] == "pos_rmse_m"]
    ro = d.rollout_scores(st.obs_primary, st.c_sweep, 20, None, "scatter")
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    panels = [
        {"title": "replay position RMSE", "xlabel": "replay position RMSE (m)",
         "rho": by["replay_pos"]["rho"],
         "points": [(r["observer"], r["mean"], ctv[(r["observer"], r["condition"])])
                    for r in rp]},
        {"title": "measurement-free H=20", "xlabel": "rollout position RMSE at H=20 (m)",
         "rho": by["rollout_pos_H20_kinf"]["rho"],
         "points": [(r["observer"], r["pos_m"], ctv[(r["observer"], r["condition"])])
                    for r in ro]},
    ]
    rep.figures.append(Fig("proxy_scatter", "Closed loop vs two offline scores",
                           F.proxy_scatter(panels), "One point per observer-condition pair.",
                           d.commands("scatter"), d.keys("scatter")))
    boot = max(st.seed_bootstrap_rest, st.seed_bootstrap, 200)
    curves = d.growth(st.obs_primary, "nominal", st.growth_H, None, "growth", boot)
    lb = d.growth(st.growth_observers().split(",", 1)[1], "nominal", st.growth_H, None,
                  "growth", boot)
    ekf_family = {o: c for o, c in curves.items() if "ekf" in o}
    rep.figures.append(Fig(
        "growth", "Position error growth with horizon (nominal, no measurements)",
        F.growth([{"title": "six primary observers", "curves": curves},
                  {"title": "standard vs long-blackout (EKF-anchored)",
                   "curves": {**ekf_family, **lb}}]),
        f"RMSE over all forks of {d.seeds} seeds at each rollout step, k = inf; bands: "
        f"{INTERVAL_LABEL} of that RMSE ({boot} resamples of the seeds).",
        d.commands("growth"), d.keys("growth")))


def _per_condition_stats(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.selection_run
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rows = []
    for m in st.rank_selection:
        r, p = by[m], P.PER_CONDITION.get(m, (None,) * 5)
        rows.append([m, stat(r, "rho_cond_median", False), f3(p[0]),
                     stat(r, "rho_cond_min", False), f3(p[1]),
                     stat(r, "pairwise_acc", False), f3(p[2]), stat(r, "top1_acc", False),
                     f3(p[3]), stat(r, "regret_cvar", False), f3(p[4], 4)])
    rep.tables.append(Table(
        "per_condition", "Condition-level ranking statistics",
        ["offline score", "median ρ", "paper", "min ρ", "paper", "pairwise accuracy (share)",
         "paper", "top-1 accuracy (share)", "paper", "CVaR-20 regret (m)", "paper"], rows,
        d.commands("selection"), "the rank table of the selection criteria, by condition",
        [run.key]))
    if st.rank_compare:
        a, b = st.rank_compare[0]
        r = by[a]
        rows = [[f"{a} - {b}", f3(r.get("diff_regret_mean"), 4,
                                   lo=_finite(r.get("diff_lo")), hi=_finite(r.get("diff_hi"))),
                 f3(r.get("p_signflip"), 4), f3(P.COMPARE["delta"], 4,
                                                lo=P.COMPARE["ci"][0], hi=P.COMPARE["ci"][1]),
                 f3(P.COMPARE["p"], 4)]]
        tags = ["selection"]
        for a2, b2 in st.rank_compare[1:]:
            run2 = d.rank("compare2")
            tags.append("compare2")
            r2 = run2.result.summary.to_pylist()[0]
            # the paper reports the first comparison only
            rows.append([f"{a2} - {b2}", f3(r2.get("diff_regret_mean"), 4,
                                             lo=_finite(r2.get("diff_lo")),
                                             hi=_finite(r2.get("diff_hi"))),
                         f3(r2.get("p_signflip"), 4), f3(None, 4), f3(None, 4)])
        rep.tables.append(Table(
            "significance", "Paired bootstrap and sign-flip test of the mean-regret difference",
            ["difference", "mean regret difference (m)", "sign-flip p", "paper (m)",
             "paper p"], rows, d.commands(*tags),
            "[brackets]: 95% paired bootstrap interval over conditions; sign-flip p +1 "
            "corrected, two-sided", d.keys(*tags)))


def _compound(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    cl = _cells(d.summary("closedloop", st.obs_compound, "compound", "compound"))
    base = {b: a for a, b in st.lb_pairs}
    rows = []
    for s in d.specs(st.obs_compound):
        o = s.name
        r = cl.get((o, "compound", "ct_rmse_m"))
        rel = Num(None)
        if o in base and (base[o], "compound", "ct_rmse_m") in cl and r:
            b = cl[(base[o], "compound", "ct_rmse_m")]["mean"]
            rel = Num((r["mean"] - b) / b, 0, pct=True, signed=True)
        rows.append([obs(o), mci(r), rel, f3(P.COMPOUND.get(o))])
    rep.tables.append(Table(
        "compound", "Combined sensing degradation (compound)",
        ["observer", "cross-track RMSE (m)", "change vs standard training", "paper"], rows,
        d.commands("compound"),
        f"mean ± 95% Student-t half-width over {n} seeds; †: long-blackout-300 training "
        "(+lb); change: its cross-track RMSE relative to the standard model's",
        d.keys("compound")))


def _ksweep_rows(by: dict, H: int, ks, paper: dict | None = None) -> tuple[list, list]:
    rows, fig_rows = [], []
    for k in sorted(ks, key=lambda x: (x == "inf", float(x) if x != "inf" else 0)):
        r = by[f"rollout_pos_H{H}_k{k}"]
        p = (paper or {}).get(k, (None, None))
        row = [k, stat(r, "rho"), f3(p[0]), stat(r, "top1_failures", of=r["n_conditions"]),
               Num(p[1], of=24, count=True) if p[1] is not None else Num(None),
               stat(r, "regret_mean")]
        rows.append(row if paper is not None else [row[0], row[1], row[3], row[5]])
        fig_rows.append({"k_label": k, **{c: r.get(c) for c in (
            "rho", "rho_lo", "rho_hi", "top1_failures", "top1_failures_lo",
            "top1_failures_hi", "n_conditions")}})
    return rows, fig_rows


def _ksweep(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.rank("ksweep")
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rows, fig_rows = _ksweep_rows(by, st.ksweep_H, st.ksweep_k, P.KSWEEP)
    d.ksweep = fig_rows
    boot = run.unit.options.seed_bootstrap
    rep.tables.append(Table(
        "ksweep", f"Measurement-update interval k at H = {st.ksweep_H}",
        ["k", "Spearman ρ", "paper", "top-1 failures", "paper", "mean regret (m)"], rows,
        d.commands("ksweep"), _interval_note(boot) if boot else "", [run.key]))
    rep.figures.append(Fig(
        "ksweep", f"Agreement with closed loop vs k (H = {st.ksweep_H})",
        F.agreement_vs_k(fig_rows, f"H = {st.ksweep_H}", INTERVAL_LABEL if boot else ""),
        "Top: pooled Spearman ρ (the axis spans the data)"
        + (f", whiskers: {INTERVAL_LABEL} ({boot} resamples)" if boot else "")
        + "; bottom: top-1 failures of the conditions"
        + (" (whiskers in whole counts)" if boot else "") + ".",
        d.commands("ksweep"), [run.key]))


def _grid(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.rank("grid")
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rho = np.array([[by[f"rollout_pos_H{h}_k{k}"]["rho"] for k in st.grid_k]
                    for h in st.grid_H])
    d.grid = {(h, k): by[f"rollout_pos_H{h}_k{k}"] for h in st.grid_H for k in st.grid_k}
    rows = []
    for h in st.grid_H:
        for k in st.grid_k:
            r = by[f"rollout_pos_H{h}_k{k}"]
            rows.append([Num(h), k, stat(r, "rho"), f3(P.GRID_RHO.get((h, k))),
                         stat(r, "top1_failures", of=r["n_conditions"]), stat(r, "regret_mean")])
    boot = run.unit.options.seed_bootstrap
    rep.tables.append(Table(
        "grid", "Horizon x update-interval grid", ["H (steps)", "k", "Spearman ρ", "paper",
                                                   "top-1 failures", "mean regret (m)"], rows,
        d.commands("grid"), ("paper at H=80, k=inf: 24/24 top-1 failures, mean regret 0.76 "
                             "m" + ("; " + _interval_note(boot) if boot else "")),
        [run.key]))
    rep.figures.append(Fig("grid", "Spearman ρ over the H x k grid",
                           F.heatmap(rho, [str(h) for h in st.grid_H], st.grid_k,
                                     "rank agreement with closed loop",
                                     cbar=r"Spearman $\rho$"),
                           "Pooled Spearman ρ of each (H, k) rollout score.",
                           d.commands("grid"), [run.key]))


def _modes(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.rank("modes")
    d.modes = {r["metric"]: r for r in run.result.summary.to_pylist()}
    boot = run.unit.options.seed_bootstrap
    rows = _rank_rows(run, st.modes_metrics, st.modes_labels, P.MODES, with_ci=bool(boot))
    rep.tables.append(Table(
        "modes", "Four offline protocols (time-indexed controller throughout)", RANK_COLS, rows,
        d.commands("modes"), _interval_note(boot) if boot else "", [run.key]))
    by = d.modes

    def band(col):
        if not boot:
            return None
        return ([by[m].get(f"{col}_lo") for m in st.modes_metrics],
                [by[m].get(f"{col}_hi") for m in st.modes_metrics])

    rep.figures.append(Fig(
        "modes", "Rollout modes", F.metric_bars(
            st.modes_labels, [(r"Spearman $\rho$ (higher: better agreement)",
                               [by[m]["rho"] for m in st.modes_metrics], band("rho")),
                              ("mean selection regret (m, lower: better)",
                               [by[m]["regret_mean"] for m in st.modes_metrics],
                               band("regret_mean"))],
            "agreement with closed loop, time-indexed controller"),
        "Left: pooled Spearman ρ against closed-loop cross-track RMSE; right: mean regret "
        "of picking by the score" + (f"; whiskers: {INTERVAL_LABEL} ({boot} resamples)"
                                     if boot else "") + ".",
        d.commands("modes"), [run.key]))


def _seed_sensitivity(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    seed_obs = st.seed_observers()
    cl = _cells(d.summary("closedloop", seed_obs, st.c_seedcheck, "seeds"))
    conds = [c.name for c in d.conds(st.c_seedcheck)]
    rows, series, lo, hi = [], {}, {}, {}
    for m in st.seed_models:
        names = [m if s == 0 else f"{m}@{s}" for s in st.training_seeds]
        vals = []
        for c in conds:
            v = [cl[(o, c, "ct_rmse_m")]["mean"] for o in names]
            vals.append(v)
            paper = P.SEEDS_SSM_EKF_LB.get(c) if m == "ssm_ekf+lb" else None
            rows.append([obs(m), c, *[f3(x) for x in v], f3(float(np.std(v, ddof=1))),
                         *[f3(None if paper is None else paper[i]) for i in range(3)]])
        series[m] = [float(np.mean(v)) for v in vals]
        lo[m] = [min(v) for v in vals]
        hi[m] = [max(v) for v in vals]
    rep.tables.append(Table(
        "seeds", "Sensitivity to the training seed",
        ["model", "condition", *[f"seed {s} (m)" for s in st.training_seeds],
         "sample sd over training seeds (m)",
         *[f"paper SSM-EKF† seed {i} (m)" for i in range(3)]], rows,
        d.commands("seeds"),
        f"cross-track RMSE (m), each a mean over {n} evaluation seeds; sd: the sample "
         f"standard deviation over the {len(st.training_seeds)} training seeds (n - 1 in the "
         "denominator)", d.keys("seeds")))
    rep.figures.append(Fig(
        "seeds", "Closed-loop cross-track RMSE across training seeds",
        F.bars(conds, series, "cross-track RMSE (m)", "mean over training seeds, whiskers min-max",
               errors={m: (lo[m], hi[m]) for m in series}),
        "Bars: mean over the training seeds; whiskers: min and max. Hatched, lighter: the "
        "long-blackout (†) variant.", d.commands("seeds"), d.keys("seeds")))


def _matched(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    matched = st.matched_observers()
    cl = _cells(d.summary("closedloop", matched, st.c_matched, "matched"))
    conds = [c.name for c in d.conds(st.c_matched)]
    rows = []
    for o in matched:
        rows.append([obs(o), *[mci(cl.get((o, c, "ct_rmse_m")), paper=P.MATCHED.get((o, c)))
                               for c in conds]])
    rep.tables.append(Table(
        "matched", "Matched-data controls (300 trajectories each)",
        ["model", *[f"{c}: cross-track RMSE (m)" for c in conds]], rows,
        d.commands("matched"),
        f"cross-track RMSE (m), mean ± 95% Student-t half-width over {n} seeds; (paper: its "
        "value, where it reports one)", d.keys("matched")))
    series = {o: [cl[(o, c, "ct_rmse_m")]["mean"] for c in conds] for o in matched}
    errors = {o: ([cl[(o, c, "ct_rmse_m")]["mean"] - (cl[(o, c, "ct_rmse_m")]["ci95"] or 0)
                   for c in conds],
                  [cl[(o, c, "ct_rmse_m")]["mean"] + (cl[(o, c, "ct_rmse_m")]["ci95"] or 0)
                   for c in conds]) for o in matched}
    rep.figures.append(Fig("matched", "Matched-data controls",
                           F.bars(conds, series, "cross-track RMSE (m)",
                                  "300-trajectory curricula", errors=errors, log=True,
                                  legend_cols=len(st.matched_curricula)),
                           "Each model with three 300-trajectory curricula: standard-300, "
                           "deployment-matched-300 and long-blackout-300 (†); whiskers: 95% "
                           f"Student-t half-width over {n} seeds (as in the table).",
                           d.commands("matched"), d.keys("matched")))


def _ablations(d: StudyData, rep: Section) -> None:
    st = d.study
    cl = _cells(d.summary("closedloop", st.obs_ablations, st.c_ablations, "ablations"))
    conds = [c.name for c in d.conds(st.c_ablations)]
    rows = [[obs(s.name), *[mci(cl.get((s.name, c, "ct_rmse_m"))) for c in conds]]
            for s in d.specs(st.obs_ablations)]
    rep.tables.append(Table(
        "ablations", "SSM ablations (selectivity, mask features)",
        ["model", *[f"{c}: cross-track RMSE (m)" for c in conds]], rows,
        d.commands("ablations"),
        "mean ± 95% Student-t half-width over the seeds; the paper names these ablations but "
        "reports no numbers", d.keys("ablations")))


def _path_end_note(d: StudyData, steps) -> str:
    """Why a perfect estimate tracks worse than the injected errors here: the robot with
    no error reaches the path's end (path end ``stop``) and circles its last point; the
    step it gets there and its cross-track error before and after, from the stored run."""
    sc = d.scenario
    none = steps.filter(pa_equal(steps, "shape", "none")).to_pylist()
    if sc.path_end != "stop" or not none:
        return ""
    path = sc.make_path(d.study.steps, batch=1)
    xy = np.array([(r["x_true_m"], r["y_true_m"]) for r in none])
    ct = np.array([r["ct_m"] for r in none])
    near = np.linalg.norm(xy[:, None, :] - path.xy[0][None], axis=-1).argmin(1)
    at_end = np.flatnonzero(near >= path.xy.shape[1] - 2)
    if at_end.size == 0:
        return ""
    k = int(at_end[0])
    before = float(np.sqrt(np.mean(ct[:k] ** 2))) if k else float("nan")
    after = float(np.sqrt(np.mean(ct[k:] ** 2)))
    return (f"The `none` row (a perfect estimate) is not the lowest: in the {sc.name} "
            f"scenario the path ends (`path.end = stop`) and the robot, tracking it "
            f"exactly, reaches its last point at step {k} of {len(none)} and circles it "
            f"from then on. Its cross-track RMSE is {before:.3f} m before step {k} and "
            f"{after:.3f} m after; "
            "an injected error changes how it circles the end, so the spread of the five "
            "shapes, not their distance to `none`, is what the claim measures "
            "(docs/scenarios.md, path end).")


def pa_equal(table, column: str, value: str):
    import pyarrow.compute as pc

    return pc.equal(table.column(column), value)


def _training(d: StudyData, rep: Section) -> None:
    """Every model of the design: its best validation epoch, flagged when it is the last
    (the model may still be improving when training stops), and the validation curves."""
    hist = d.train_histories("training")
    flagged = [h for h in hist if h.best_is_last]
    rows = [[obs(h.model), f3(h.best_epoch, 0, of=h.epochs), "⚑" if h.best_is_last else "",
             f3(h.val_loss[0], 4), f3(h.best_val_loss, 4), f3(h.val_loss[-1], 4)]
            for h in hist]
    rep.tables.append(Table(
        "training", "Training: the best validation epoch of every model",
        ["model", "best epoch", "best = last", "validation loss, untrained",
         "validation loss, best", "validation loss, last"],
        rows, ["wmbench models --json", *d.commands("training")],
        f"⚑: the best validation epoch is the last ({len(flagged)} of {len(hist)} models): "
        "the model may still be improving when training stops; the checkpoint holds the best "
        "epoch's parameters; validation loss: the training loss on the validation set "
        "(docs/learned.md)", d.keys("training")))
    panels: dict[str, dict] = {}
    for h in hist:
        key = f"{h.arch.upper()}-{h.anchor.upper()}"
        p = panels.setdefault(key, {"title": key, "curves": {}, "flagged": []})
        p["curves"][h.model] = list(h.val_loss)
        if h.best_is_last:
            p["flagged"].append(h.model)
    rep.figures.append(Fig(
        "training", "Validation loss per epoch", F.validation_curves(list(panels.values())),
        f"Each model's validation loss after each of its {hist[0].epochs if hist else 0} "
        "epochs (log scale); x: the best epoch is the last.",
        ["wmbench models --json", *d.commands("training")], d.keys("training")))


NONE_LABEL = "perfect estimate:\ncircles the path's end"


def _error_shapes(d: StudyData, rep: Section) -> None:
    rows = d.errorshape("errorshape")
    d.shapes = {r["shape"]: r for r in rows}
    (unit_key,) = d.keys("errorshape")
    note = _path_end_note(d, d.store.read("errorshape_steps", unit_key))
    rep.tables.append(Table(
        "errorshape", "Equal position RMSE, unequal tracking (shadow plant)",
        ["error shape", "injected pos RMSE (m)", "injected heading RMSE (rad)",
         "cross-track RMSE (m)", "paper"],
        [[r["shape"], f3(r["pos_rmse_m"]), f3(r["head_rmse_rad"]), f3(r["ct_rmse_m"]),
          f3(P.ERROR_SHAPES.get(r["shape"]), 2)] for r in rows],
        d.commands("errorshape"), "lateral (body-frame) position errors; see "
        "docs/protocols.md" + (". " + note if note else ""), d.keys("errorshape")))
    rep.figures.append(Fig("errorshape", "Tracking error of synthetic error sequences",
                           # the `none` bar explained where it stands (the table's note)
                           F.bars([r["shape"].replace("_", " ") for r in rows],
                                  {"cross-track RMSE (m)": [r["ct_rmse_m"] for r in rows]},
                                  "cross-track RMSE (m)", "shadow-plant pure pursuit",
                                  notes={"none": NONE_LABEL} if note else None),
                           "Five shapes share 0.30 m position RMSE; heading bias has none."
                           + (" 'none' circles the path's end (see the table's note)."
                              if note else ""), d.commands("errorshape"),
                           d.keys("errorshape")))


def _example(d: StudyData, rep: Section) -> None:
    st = d.study
    t = d.traces(st.obs_example, st.c_example, "example").to_pylist()
    runs = {}
    for o in st.obs_example.split(","):
        rr = [r for r in t if r["observer"] == o]
        runs[o] = (np.array([(r["x_true_m"], r["y_true_m"]) for r in rr]),
                   np.array([(r["x_est_m"], r["y_est_m"]) for r in rr]))
    path = d.ep().scenario.make_path(st.steps, batch=1).xy[0]
    rep.figures.append(Fig("example", f"Example closed-loop run ({st.c_example}, seed 0)",
                           F.trajectory(path, runs, "true pose (solid) and estimate (dotted)"),
                           "", d.commands("example"), d.keys("example")))


def _proxies(d: StudyData, rep: Section) -> None:
    """The proxy leaderboard: every offline score against closed loop, with seed-bootstrap
    intervals, and held-out selection over random halves of the conditions."""
    px = d.study.proxies
    if px is None or d.design.name not in px.designs:
        return
    ep = " ".join(d.ep().options())
    proxy_section(rep, d.proxies("proxies"), px,
                  f"wmbench proxies -o {d.study.obs_primary} -c {d.study.c_sweep} --seeds "
                  f"{d.seeds}" + (f" {ep}" if ep else ""))


def proxy_section(rep: Section, run, px, command: str) -> None:
    """Add the leaderboard and held-out tables and the interval figures of a ProxyRun (the
    study's [proxies] ``px``; ``command`` the `wmbench proxies` call without its options)."""
    from wmbench.report import proxy_figures as PF

    res = run.result
    keys = list(dict.fromkeys(run.inputs.values()))
    full = (f"{command} --seed-bootstrap {px.seed_bootstrap} --splits {px.splits}"
            + ("" if not px.scores else " -m " + ",".join(px.scores))
            + ("" if px.criterion == "rho" else f" --sort {px.criterion}")
            + ("" if px.baseline in (None, "replay_pos") else f" --baseline {px.baseline}"))

    def est(e, name: str | None = None, digits: int = 3) -> Num:
        if e is None or e.value is None:
            return Num(None, digits)
        st = STATS.get(name) if name else None
        return Num(e.value, st.digits if st else digits, lo=e.lo, hi=e.hi,
                   count=bool(st and st.is_count))

    rows = []
    for r in res.rows():
        rows.append([Num(r.place), r.score, est(r.rho, "rho"),
                     est(r.top1_failures, "top1_failures"), est(r.regret_mean, "regret_mean"),
                     est(r.vs_baseline), Num(r.p_better, 2),
                     Num(r.chosen_share, 0, pct=True), est(r.heldout)])
    rep.tables.append(Table(
        "proxies", "Proxy leaderboard: every offline score against closed loop",
        ["#", "score", "Spearman ρ", "top-1 failures", "mean regret (m)",
         f"{px.criterion} minus {px.baseline}'s", "P(better)", "chosen (held out, share)",
         f"held-out {px.criterion}"], rows, full,
        f"{_interval_note(px.seed_bootstrap)}; the paired difference to {px.baseline} is the "
        f"fair comparison; held out: {px.splits} random splits of the conditions in halves, "
        "the best score by the criterion on one half, scored on the other (its brackets: "
        "2.5-97.5% over the splits; docs/statistics.md, 'Proxy leaderboard')", keys))
    h = res.heldout.summary() if res.heldout is not None else None
    if h is not None:
        hrows = [["chosen on one half, scored on the other", est(h.chosen.get("rho")),
                  est(h.chosen.get("top1_failures"), digits=1),
                  est(h.chosen.get("regret_mean"), digits=4)]]
        if h.baseline:
            hrows.append([f"always {px.baseline}", est(h.baseline.get("rho")),
                          est(h.baseline.get("top1_failures"), digits=1),
                          est(h.baseline.get("regret_mean"), digits=4)])
        rep.tables.append(Table(
            "proxies_heldout", "Held-out selection of the offline score",
            ["selection", "Spearman ρ", "top-1 failures (mean over splits)",
             "mean regret (m)"], hrows, full,
            f"{h.n_splits} splits ({h.select_size} conditions to choose on, {h.eval_size} to "
            f"score on); most often chosen: {h.most_chosen} ({100 * h.most_chosen_share:.0f}% "
            f"of splits); the chosen score is at least as good as {px.baseline} on "
            f"{100 * (h.share_not_worse or 0):.1f}% of the evaluation halves; optimism "
            f"{h.optimism:+.3f}; brackets: 2.5-97.5% over splits", keys))
    boot = res.options.seed_bootstrap
    rep.figures.append(Fig(
        "proxies", "Offline scores against closed loop (interval estimates)",
        PF.interval_plot(res, top=16), f"Bars: {INTERVAL_LABEL} ({boot} resamples); tick: "
        "the value on the data; the best 16 scores by the criterion, the best on top.",
        full, keys))
    rep.figures.append(Fig(
        "proxies_aggregate", "Selection regret aggregated over conditions",
        PF.interval_plot(res, stats=PF.AGGREGATES, top=16),
        "rliable's aggregate view: for each score, the median, mean and CVaR-20% of its "
        "selection regret over the conditions and its top-1 accuracy; bars: "
        f"{INTERVAL_LABEL} ({boot} resamples).", full, keys))
    if res.regret is not None:
        rep.figures.append(Fig(
            "proxies_profile", "Performance profiles of selection regret",
            PF.performance_profile(res, top=6),
            "rliable's performance profile: the share of conditions in which picking the "
            "observer by the score costs at most τ of closed-loop cross-track error (τ = 0: "
            f"top-1 accuracy); bands: {INTERVAL_LABEL} ({boot} resamples); the best "
            "6 scores by the criterion and the baseline.", full, keys))


STEPS += [_nominal, _selection, _per_condition_stats, _compound, _ksweep, _grid, _modes,
          _seed_sensitivity, _matched, _ablations, _training, _error_shapes, _example,
          _proxies]
