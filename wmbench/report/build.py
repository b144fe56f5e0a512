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
from wmbench.stats.intervals import INTERVAL_LABEL
from wmbench.study import Design, StudyContext

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class Table:
    id: str
    title: str
    columns: list[str]
    rows: list[list[str]]
    command: str
    note: str = ""
    keys: list[str] = field(default_factory=list)


@dataclass
class Fig:
    id: str
    title: str
    figure: Figure
    caption: str
    command: str
    keys: list[str] = field(default_factory=list)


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


def f3(v, d: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{d}f}" if isinstance(v, float) else str(v)


def mci(r: dict | None, d: int = 3) -> str:
    if r is None or r.get("mean") is None:
        return "-"
    ci = r.get("ci95")
    return f"{r['mean']:.{d}f} ± {ci:.{d}f}" if ci is not None else f"{r['mean']:.{d}f}"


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
        rep.sections.append(sec)
        results[name] = evaluate(datas, name)
    for name, rs in results.items():
        for r in rs:
            rep.claims.setdefault(r.spec.id, {})[name] = r
    return rep


# ------------------------------------------------------------------------------ tables
def _nominal(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    obs = [s.name for s in d.specs(st.obs_primary)]
    cl = _cells(d.summary("closedloop", st.obs_primary, "nominal", "nominal"))
    rp = _cells(d.summary("replay", st.obs_primary, "nominal", "nominal"))
    rows = []
    for o in obs:
        p = P.NOMINAL.get(o, (None, None, None))
        rows.append([o, mci(rp.get((o, "nominal", "pos_rmse_m"))), f3(p[0]),
                     mci(cl.get((o, "nominal", "ct_rmse_m"))), f3(p[1]),
                     mci(cl.get((o, "nominal", "diverged_frac"))), f3(p[2])])
    rep.tables.append(Table(
        "nominal", "Nominal performance", ["observer", "replay pos RMSE (m)", "paper",
                                           "cross-track RMSE (m)", "paper", "divergence fraction",
                                           "paper"], rows,
        f"wmbench replay|closedloop -o {st.obs_primary} -c nominal --seeds {n}",
        f"mean ± 95% half-width over {n} seeds", d.used["nominal"]))
    # four degradation sweeps
    all_obs = [s.name for s in d.specs(f"{st.obs_primary},{st.obs_lb}")]
    sw = d.summary("closedloop", f"{st.obs_primary},{st.obs_lb}", st.c_sweep, "sweeps")
    ct = [r for r in sw if r["metric"] == "ct_rmse_m"]
    sweep_axes = _sweep_axes(d)
    rep.figures.append(Fig(
        "sweeps", f"Closed-loop cross-track RMSE across the {len(sweep_axes)} degradation "
        "sweeps", F.sweeps(ct, obs, sweep_axes, "cross-track RMSE (m)"),
        f"Primary observers; bands: 95% half-width over {n} seeds.",
        f"wmbench closedloop -o {st.obs_primary} -c {st.c_sweep} --seeds {n}",
        d.used["sweeps"]))
    lb_obs = [o for pair in st.lb_pairs for o in pair]
    outage = [{"observer": r["observer"], "x": float(r["condition"].split("=")[1]),
               "mean": r["mean"], "ci95": r["ci95"]} for r in ct
              if r["condition"].startswith("dropout_len=") and r["observer"] in lb_obs]
    rep.figures.append(Fig(
        "lb_sweep", "Standard vs long-blackout training across the outage sweep",
        F.lines_by_x(outage, [o for o in lb_obs if o in all_obs], N.axis("dropout_len"),
                     "cross-track RMSE (m)", "standard vs long-blackout (†, dashed) training"),
        f"Dashed, †: long-blackout-300 training (+lb). Bands: 95% half-width over {n} seeds.",
        f"wmbench closedloop -o {st.obs_primary},{st.obs_lb} -c outage --seeds {n}",
        d.used["sweeps"]))


def _rank_rows(run, names: list[str], labels: list[str] | None = None,
               paper: dict | None = None, with_ci: bool = False) -> list[list[str]]:
    rows = []
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    for i, m in enumerate(names):
        r = by[m]
        p = (paper or {}).get(m if paper is not P.MODES else i, (None,) * 4)

        def ci(col, dd=3, r=r):
            v = f3(r[col], dd) if not isinstance(r[col], int) else str(r[col])
            lo, hi = r.get(f"{col}_lo"), r.get(f"{col}_hi")
            if with_ci and lo is not None:
                v += f" [{f3(lo, dd)}, {f3(hi, dd)}]" if dd else f" [{lo:g}, {hi:g}]"
            return v

        top1 = ci("top1_failures", 0).split(" ", 1)  # "3/24 [1, 5]", not "3 [1, 5]/24"
        rows.append([(labels or names)[i], ci("rho"), f3(p[0]),
                     " ".join([f"{top1[0]}/{r['n_conditions']}", *top1[1:]]),
                     "-" if p[1] is None else f"{p[1]}/24", ci("regret_mean", 4), f3(p[2], 4),
                     ci("regret_max", 4), f3(p[3], 4)])
    return rows


RANK_COLS = ["offline score", "Spearman ρ", "paper", "top-1 failures", "paper",
             "mean regret (m)", "paper", "max regret (m)", "paper"]


def _selection(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    run = d.rank("selection")
    d.selection_run = run
    rep.tables.append(Table(
        "selection", "Offline selection criteria", RANK_COLS,
        _rank_rows(run, st.rank_selection, paper=P.SELECTION, with_ci=True),
        f"wmbench rank -o {st.obs_primary} -c {st.c_sweep} --seeds {n} "
        + " ".join(f"-m {m}" for m in st.rank_selection)
        + f" --seed-bootstrap {st.seed_bootstrap}",
        f"[brackets]: {INTERVAL_LABEL} ({st.seed_bootstrap} resamples of the evaluation "
        "seeds per condition; the interval is for the statistic with infinitely many "
        "evaluation seeds, which a rank statistic of noisy means underestimates (rho) or "
        "overstates (failures, regret): it need not be centred on the estimate; "
        "docs/statistics.md, 'Intervals')",
        d.used["selection"]))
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
                           "wmbench rank ... -m replay_pos -m rollout_pos_H20_kinf",
                           d.used["scatter"]))
    curves = d.growth(st.obs_primary, "nominal", st.growth_H, None, "growth")
    lb = d.growth(st.growth_observers().split(",", 1)[1], "nominal", st.growth_H, None,
                  "growth")
    ekf_family = {o: c for o, c in curves.items() if "ekf" in o}
    rep.figures.append(Fig(
        "growth", "Position error growth with horizon (nominal, no measurements)",
        F.growth([{"title": "six primary observers", "curves": curves},
                  {"title": "standard vs long-blackout (EKF-anchored)",
                   "curves": {**ekf_family, **lb}}]),
        f"RMSE over all forks of {n} seeds at each rollout step, k = inf.",
        f"wmbench rollout -o {st.growth_observers()} -c nominal --H {st.growth_H} --k inf",
        d.used["growth"]))


def _per_condition_stats(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.selection_run
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rows = []
    for m in st.rank_selection:
        r, p = by[m], P.PER_CONDITION.get(m, (None,) * 5)
        rows.append([m, f3(r["rho_cond_median"]), f3(p[0]), f3(r["rho_cond_min"]), f3(p[1]),
                     f3(r["pairwise_acc"]), f3(p[2]), f3(r["top1_acc"]), f3(p[3]),
                     f3(r["regret_cvar"], 4), f3(p[4], 4)])
    rep.tables.append(Table(
        "per_condition", "Condition-level ranking statistics",
        ["offline score", "median ρ", "paper", "min ρ", "paper", "pairwise acc", "paper",
         "top-1 acc", "paper", "CVaR-20 regret (m)", "paper"], rows,
        "wmbench rank ... (same run as the selection table)", "", [run.key]))
    if st.rank_compare:
        a, b = st.rank_compare[0]
        r = by[a]
        rows = [[f"{a} - {b}", f3(r.get("diff_regret_mean"), 4),
                 f"[{f3(r.get('diff_lo'), 4)}, {f3(r.get('diff_hi'), 4)}]",
                 f3(r.get("p_signflip"), 4), f"{P.COMPARE['delta']:.4f}",
                 f"[{P.COMPARE['ci'][0]}, {P.COMPARE['ci'][1]}]", f"{P.COMPARE['p']}"]]
        for a2, b2 in st.rank_compare[1:]:
            run2 = d.rank("compare2")
            r2 = run2.result.summary.to_pylist()[0]
            # the paper reports the first comparison only
            rows.append([f"{a2} - {b2}", f3(r2.get("diff_regret_mean"), 4),
                         f"[{f3(r2.get('diff_lo'), 4)}, {f3(r2.get('diff_hi'), 4)}]",
                         f3(r2.get("p_signflip"), 4), "-", "-", "-"])
        rep.tables.append(Table(
            "significance", "Paired bootstrap and sign-flip test of the mean-regret difference",
            ["difference", "mean regret diff (m)", "95% bootstrap CI", "sign-flip p",
             "paper diff", "paper CI", "paper p"], rows,
            f"wmbench rank ... -m {a} --compare {b} --boot {st.boot} --perm {st.perm}",
            "bootstrap over conditions (paired), sign-flip p +1 corrected, two-sided",
            [run.key, *d.used.get("compare2", [])]))


def _compound(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    cl = _cells(d.summary("closedloop", st.obs_compound, "compound", "compound"))
    base = {b: a for a, b in st.lb_pairs}
    rows = []
    for s in d.specs(st.obs_compound):
        o = s.name
        r = cl.get((o, "compound", "ct_rmse_m"))
        rel = "-"
        if o in base and (base[o], "compound", "ct_rmse_m") in cl and r:
            b = cl[(base[o], "compound", "ct_rmse_m")]["mean"]
            rel = f"{100 * (r['mean'] - b) / b:+.0f}%"
        rows.append([o, mci(r), rel, f3(P.COMPOUND.get(o))])
    rep.tables.append(Table(
        "compound", "Combined sensing degradation (compound)",
        ["observer", "cross-track RMSE (m)", "change vs standard", "paper"], rows,
        f"wmbench closedloop -o {st.obs_compound} -c compound --seeds {n}",
        f"mean ± 95% half-width over {n} seeds; +lb = long-blackout-300 training",
        d.used["compound"]))


def _ksweep(d: StudyData, rep: Section) -> None:
    st = d.study
    names = [f"rollout_pos_H{st.ksweep_H}_k{k}" for k in st.ksweep_k]
    run = d.rank("ksweep")
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rows, fig_rows = [], []
    for k, m in zip(st.ksweep_k, names, strict=True):
        r = by[m]
        p = P.KSWEEP.get(k, (None, None))
        rows.append([k, f3(r["rho"]), f3(p[0]), f"{r['top1_failures']}/{r['n_conditions']}",
                     "-" if p[1] is None else f"{p[1]}/24", f3(r["regret_mean"], 4)])
        fig_rows.append({"k_label": k, "rho": r["rho"], "top1_failures": r["top1_failures"],
                         "n_conditions": r["n_conditions"]})
    d.ksweep = fig_rows
    rep.tables.append(Table(
        "ksweep", f"Measurement-update interval k at H = {st.ksweep_H}",
        ["k", "Spearman ρ", "paper", "top-1 failures", "paper", "mean regret (m)"], rows,
        f"wmbench rank -o {st.obs_primary} -c {st.c_sweep} " + " ".join(f"-m {m}" for m in names),
        "", [run.key]))
    rep.figures.append(Fig("ksweep", f"Agreement with closed loop vs k (H = {st.ksweep_H})",
                           F.agreement_vs_k(fig_rows, f"H = {st.ksweep_H}"),
                           "Pooled Spearman ρ (line, left axis) and top-1 failures (bars, "
                           "right axis).",
                           rows and "wmbench rank ... (k sweep)", [run.key]))


def _grid(d: StudyData, rep: Section) -> None:
    st = d.study
    names = [f"rollout_pos_H{h}_k{k}" for h in st.grid_H for k in st.grid_k]
    run = d.rank("grid")
    by = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rho = np.array([[by[f"rollout_pos_H{h}_k{k}"]["rho"] for k in st.grid_k]
                    for h in st.grid_H])
    d.grid = {(h, k): by[f"rollout_pos_H{h}_k{k}"] for h in st.grid_H for k in st.grid_k}
    rows = []
    for h in st.grid_H:
        for k in st.grid_k:
            r = by[f"rollout_pos_H{h}_k{k}"]
            rows.append([str(h), k, f3(r["rho"]), f3(P.GRID_RHO.get((h, k))),
                         f"{r['top1_failures']}/{r['n_conditions']}", f3(r["regret_mean"], 4)])
    rep.tables.append(Table(
        "grid", "Horizon x update-interval grid", ["H", "k", "Spearman ρ", "paper",
                                                   "top-1 failures", "mean regret (m)"], rows,
        f"wmbench rank -o {st.obs_primary} -c {st.c_sweep} " + " ".join(f"-m {m}" for m in names),
        "paper at H=80, k=inf: 24/24 top-1 failures, mean regret 0.76 m", [run.key]))
    rep.figures.append(Fig("grid", "Spearman ρ over the H x k grid",
                           F.heatmap(rho, [str(h) for h in st.grid_H], st.grid_k,
                                     "rank agreement with closed loop",
                                     cbar=r"Spearman $\rho$"),
                           "", "wmbench rank ... (grid)", [run.key]))


def _modes(d: StudyData, rep: Section) -> None:
    st = d.study
    run = d.rank("modes")
    d.modes = {r["metric"]: r for r in run.result.summary.to_pylist()}
    rows = _rank_rows(run, st.modes_metrics, st.modes_labels, P.MODES)
    rep.tables.append(Table(
        "modes", "Four offline protocols (time-indexed controller throughout)", RANK_COLS, rows,
        f"wmbench rank -o {st.obs_primary} -c {st.c_sweep} --controller {st.modes_controller} "
        + " ".join(f"-m {m}" for m in st.modes_metrics), "", [run.key]))
    by = d.modes
    rep.figures.append(Fig(
        "modes", "Rollout modes", F.metric_bars(
            st.modes_labels, [(r"Spearman $\rho$ (higher: better agreement)",
                               [by[m]["rho"] for m in st.modes_metrics]),
                              ("mean selection regret (m, lower: better)",
                               [by[m]["regret_mean"] for m in st.modes_metrics])],
            "agreement with closed loop, time-indexed controller"),
        "Left: pooled Spearman ρ against closed-loop cross-track RMSE; right: mean regret "
        "of picking by the score.", "wmbench rank ... --controller "
        f"{st.modes_controller}", [run.key]))


def _seed_sensitivity(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    obs = st.seed_observers()
    cl = _cells(d.summary("closedloop", obs, st.c_seedcheck, "seeds"))
    conds = [c.name for c in d.conds(st.c_seedcheck)]
    rows, series, lo, hi = [], {}, {}, {}
    for m in st.seed_models:
        names = [m if s == 0 else f"{m}@{s}" for s in st.training_seeds]
        vals = []
        for c in conds:
            v = [cl[(o, c, "ct_rmse_m")]["mean"] for o in names]
            vals.append(v)
            paper = P.SEEDS_SSM_EKF_LB.get(c) if m == "ssm_ekf+lb" else None
            rows.append([m, c, *[f3(x) for x in v], f3(float(np.std(v, ddof=1))),
                         "-" if paper is None else " / ".join(f3(x) for x in paper)])
        series[m] = [float(np.mean(v)) for v in vals]
        lo[m] = [min(v) for v in vals]
        hi[m] = [max(v) for v in vals]
    rep.tables.append(Table(
        "seeds", "Sensitivity to the training seed",
        ["model", "condition", *[f"seed {s}" for s in st.training_seeds],
         "sd over training seeds (n-1)",
         "paper (SSM-EKF† seeds 0/1/2)"], rows,
        f"wmbench closedloop -o {','.join(obs)} -c {st.c_seedcheck} --seeds {n}",
        f"cross-track RMSE (m), each a mean over {n} evaluation seeds; sd: the sample "
        f"standard deviation over the {len(st.training_seeds)} training seeds (n - 1 in the "
        "denominator)", d.used["seeds"]))
    rep.figures.append(Fig(
        "seeds", "Closed-loop cross-track RMSE across training seeds",
        F.bars(conds, series, "cross-track RMSE (m)", "mean over training seeds, whiskers min-max",
               errors={m: (lo[m], hi[m]) for m in series}),
        "Bars: mean over the training seeds; whiskers: min and max. Hatched, lighter: the "
        "long-blackout (†) variant.", f"wmbench closedloop -o {','.join(obs)} -c "
        f"{st.c_seedcheck} --seeds {n}", d.used["seeds"]))


def _matched(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    obs = st.matched_observers()
    cl = _cells(d.summary("closedloop", obs, st.c_matched, "matched"))
    conds = [c.name for c in d.conds(st.c_matched)]
    rows = []
    for o in obs:
        rows.append([o, *[f"{mci(cl.get((o, c, 'ct_rmse_m')))} (paper "
                          f"{f3(P.MATCHED.get((o, c)), 2)})" for c in conds]])
    rep.tables.append(Table(
        "matched", "Matched-data controls (300 trajectories each)", ["model", *conds], rows,
        f"wmbench closedloop -o {','.join(obs)} -c {st.c_matched} --seeds {n}",
        f"cross-track RMSE (m), mean ± 95% half-width over {n} seeds", d.used["matched"]))
    series = {o: [cl[(o, c, "ct_rmse_m")]["mean"] for c in conds] for o in obs}
    rep.figures.append(Fig("matched", "Matched-data controls",
                           F.bars(conds, series, "cross-track RMSE (m)",
                                  "300-trajectory curricula", log=True,
                                  legend_cols=len(st.matched_curricula)),
                           "Each model with three 300-trajectory curricula: standard-300, "
                           "deployment-matched-300 and long-blackout-300 (†).",
                           f"wmbench closedloop -o {','.join(obs)} -c {st.c_matched} "
                           f"--seeds {n}", d.used["matched"]))


def _ablations(d: StudyData, rep: Section) -> None:
    st, n = d.study, d.seeds
    cl = _cells(d.summary("closedloop", st.obs_ablations, st.c_ablations, "ablations"))
    conds = [c.name for c in d.conds(st.c_ablations)]
    rows = [[s.name, *[mci(cl.get((s.name, c, "ct_rmse_m"))) for c in conds]]
            for s in d.specs(st.obs_ablations)]
    rep.tables.append(Table(
        "ablations", "SSM ablations (selectivity, mask features)", ["model", *conds], rows,
        f"wmbench closedloop -o {st.obs_ablations} -c {st.c_ablations} --seeds {n}",
        "cross-track RMSE (m); the paper names these ablations but reports no numbers",
        d.used["ablations"]))


def _training(d: StudyData, rep: Section) -> None:
    """Every model of the design: its best validation epoch, flagged when it is the last
    (the model may still be improving when training stops), and the validation curves."""
    hist = d.train_histories("training")
    flagged = [h for h in hist if h.best_is_last]
    rows = [[h.model, f"{h.best_epoch}/{h.epochs}" + (" ⚑" if h.best_is_last else ""),
             f3(h.val_loss[0], 4), f3(h.best_val_loss, 4),
             f3(h.val_loss[-1], 4)] for h in hist]
    fams: dict[str, list] = {}
    for h in flagged:
        fams.setdefault(h.model.partition("@")[0], []).append(h.model)
    rep.tables.append(Table(
        "training", "Training: the best validation epoch of every model",
        ["model", "best epoch", "val loss, untrained", "val loss, best", "val loss, last"],
        rows, "wmbench models --json (train_history of each checkpoint)",
        f"⚑: the best validation epoch is the last ({len(flagged)} of {len(hist)} models): "
        "the model may still be improving when training stops; the checkpoint is the best "
        "epoch's parameters", d.used["training"]))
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
        "wmbench models --json", d.used["training"]))


def _error_shapes(d: StudyData, rep: Section) -> None:
    rows = d.errorshape("errorshape")
    d.shapes = {r["shape"]: r for r in rows}
    rep.tables.append(Table(
        "errorshape", "Equal position RMSE, unequal tracking (shadow plant)",
        ["error shape", "injected pos RMSE (m)", "injected heading RMSE (rad)",
         "cross-track RMSE (m)", "paper"],
        [[r["shape"], f3(r["pos_rmse_m"]), f3(r["head_rmse_rad"]), f3(r["ct_rmse_m"]),
          f3(P.ERROR_SHAPES.get(r["shape"]), 2)] for r in rows],
        "wmbench errorshape", "lateral (body-frame) position errors; see docs/protocols.md",
        d.used["errorshape"]))
    rep.figures.append(Fig("errorshape", "Tracking error of synthetic error sequences",
                           F.bars([r["shape"].replace("_", " ") for r in rows],
                                  {"cross-track RMSE (m)": [r["ct_rmse_m"] for r in rows]},
                                  "cross-track RMSE (m)", "shadow-plant pure pursuit"),
                           "Five shapes share 0.30 m position RMSE; heading bias has none.",
                           "wmbench errorshape", d.used["errorshape"]))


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
                           "", f"wmbench closedloop -o {st.obs_example} -c {st.c_example} "
                           "--seeds 1 --traces", d.used["example"]))


def _proxies(d: StudyData, rep: Section) -> None:
    """The proxy leaderboard: every offline score against closed loop, with seed-bootstrap
    intervals, and held-out selection over random halves of the conditions."""
    px = d.study.proxies
    if px is None or d.design.name not in px.designs:
        return
    proxy_section(rep, d.proxies("proxies"), px,
                  f"wmbench proxies -o {d.study.obs_primary} -c {d.study.c_sweep} "
                  f"--seeds {d.seeds}")


def proxy_section(rep: Section, run, px, command: str) -> None:
    """Add the leaderboard and held-out tables and the interval figure of a ProxyRun (the
    study's [proxies] ``px``; ``command`` the `wmbench proxies` call without its options)."""
    from wmbench.report import proxy_figures as PF

    res = run.result
    rows = []

    def ci(e, dd=3):
        if e is None or e.value is None:
            return "-"
        return (f"{f3(e.value, dd)} [{f3(e.lo, dd)}, {f3(e.hi, dd)}]" if e.lo is not None
                else f3(e.value, dd))

    for r in res.rows():
        rows.append([str(r.place), r.score, ci(r.rho), ci(r.top1_failures, 0),
                     ci(r.regret_mean, 4), ci(r.vs_baseline),
                     "-" if r.p_better is None else f"{r.p_better:.2f}",
                     "-" if r.chosen_share is None else f"{100 * r.chosen_share:.0f}%",
                     ci(r.heldout)])
    rep.tables.append(Table(
        "proxies", "Proxy leaderboard: every offline score against closed loop",
        ["#", "score", "Spearman rho", "top-1 failures", "mean regret (m)",
         f"{px.criterion} - {px.baseline}'s", "P(better)", "chosen (held out)",
         f"held-out {px.criterion}"], rows,
        f"{command} --seed-bootstrap {px.seed_bootstrap} --splits {px.splits}"
        + ("" if not px.scores else " " + " ".join(f"-m {m}" for m in px.scores)),
        f"[brackets]: {INTERVAL_LABEL} ({px.seed_bootstrap} resamples; the paired "
        f"difference to {px.baseline} is the fair comparison); held out: {px.splits} random "
        "splits of the conditions in halves, the best score by the criterion on one half, "
        "scored on the other (docs/statistics.md, 'Proxy leaderboard')",
        list(dict.fromkeys(run.inputs.values()))))
    h = res.heldout.summary() if res.heldout is not None else None
    if h is not None:
        def est(e, dd=3):
            return "-" if e is None else ci(e, dd)
        hrows = [["chosen on one half, scored on the other", est(h.chosen.get("rho")),
                  est(h.chosen.get("top1_failures"), 1), est(h.chosen.get("regret_mean"), 4)]]
        if h.baseline:
            hrows.append([f"always {px.baseline}", est(h.baseline.get("rho")),
                          est(h.baseline.get("top1_failures"), 1),
                          est(h.baseline.get("regret_mean"), 4)])
        rep.tables.append(Table(
            "proxies_heldout", "Held-out selection of the offline score",
            ["selection", "Spearman rho", "top-1 failures", "mean regret (m)"], hrows,
            "wmbench proxies ... (same run)",
            f"{h.n_splits} splits ({h.select_size} conditions to choose on, {h.eval_size} to "
            f"score on); most often chosen: {h.most_chosen} ({100 * h.most_chosen_share:.0f}% "
            f"of splits); the chosen score is at least as good as {px.baseline} on "
            f"{100 * (h.share_not_worse or 0):.1f}% of the evaluation halves; optimism "
            f"{h.optimism:+.3f}; brackets: 2.5-97.5% over splits", []))
    rep.figures.append(Fig(
        "proxies", f"Offline scores against closed loop ({INTERVAL_LABEL})",
        PF.interval_plot(res, top=16), f"Bars: {INTERVAL_LABEL}; tick: the "
        "data's value; the best 16 scores by the criterion.",
        "wmbench proxies ...", []))


STEPS += [_nominal, _selection, _per_condition_stats, _compound, _ksweep, _grid, _modes,
          _seed_sensitivity, _matched, _ablations, _training, _error_shapes, _example,
          _proxies]
