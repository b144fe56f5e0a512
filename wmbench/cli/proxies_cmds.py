"""proxies: which offline score agrees with closed loop, with intervals and held-out conditions."""

from __future__ import annotations

from dataclasses import asdict
from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    Json,
    Observers,
    Quiet,
    RichReporter,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    emit_json,
    escape,
    fmt,
    get_budget,
    get_executor,
    get_store,
    jobs_count,
    machine_out,
    stderr,
    stdout,
)
from wmbench.cli.rank_cmds import Controller
from wmbench.stats.intervals import INTERVAL_LABEL

MetricOpt = Annotated[list[str] | None, typer.Option(
    "--metric", "-m", help="Offline score(s) to compare; repeat or comma-separate (default: "
    "every replay score, the rollout grid H 5/20/80 x k 1/5/20/inf and the policy-coupled "
    "grid H 20/80 x k 1/5/20/inf). See wmbench rank --list-metrics.")]


def _cols() -> list[tuple[str, str, int]]:
    """(statistic, header, digits) of the leaderboard's columns (wmbench.stats.statistics)."""
    from wmbench.stats import statistics

    return [(s.name, s.label, s.digits) for s in statistics.TABLE.values() if s.leaderboard]


def _pair(e, stat: str | None = None, digits: int | None = None):
    """An estimate as a table cell: the value and its interval (``[lo, hi]``) as a
    :class:`~wmbench.cli.fit.Pair`; a statistic's digits and bounds from the table of
    statistics (a count's interval in whole counts), else ``digits``."""
    from wmbench.cli.fit import Pair
    from wmbench.stats import statistics

    if e is None or e.value is None:
        return "-"
    st = statistics.get(stat) if stat is not None and digits is None else None
    if st is not None:
        value = st.fmt(e.value)
        lo, hi = st.fmt_bounds(e.lo, e.hi)
    else:
        d = 3 if digits is None else digits
        value, lo, hi = (fmt(v, d) for v in (e.value, e.lo, e.hi))
    if e.lo is None:
        return value
    return Pair(value, f"[{lo}, {hi}]", " ")


def _est(e, digits: int, interval: bool = True) -> str:
    """An estimate as one line of text: ``value [lo, hi]``."""
    p = _pair(e, digits=digits)
    return p if isinstance(p, str) else p.text(False) if interval else p.value


def _digits(stat: str) -> int:
    from wmbench.stats import statistics

    return statistics.get(stat).digits


def _print_leaderboard(res, title: str) -> None:
    from rich import box

    from wmbench.cli.fit import Column, print_fitted

    opts = res.options
    crit = opts.criterion
    columns = [Column("#"), Column("score", "left", key=True),
               *[Column(label.replace("\n", " ")) for _, label, _ in _cols()]]
    if opts.baseline:
        columns += [Column(f"Δ {crit} vs {opts.baseline}"), Column("P(better)")]
    if res.heldout is not None:
        columns += [Column("held out chosen"), Column(f"held-out {crit}")]
    rows = []
    for r in res.rows():
        cells: list = [str(r.place), escape(r.score)]
        cells += [_pair(getattr(r, s), s) for s, _, _ in _cols()]
        if opts.baseline:
            cells += [_pair(r.vs_baseline, digits=_digits(crit)) if r.score != opts.baseline
                      else "-", fmt(r.p_better, 2) if r.score != opts.baseline else "-"]
        if res.heldout is not None:
            cells += [f"{100 * r.chosen_share:.0f}%", _pair(r.heldout, digits=_digits(crit))]
        rows.append(cells)
    print_fitted(escape(title), columns, rows, box=box.SIMPLE_HEAD, collapse_padding=True,
                 pad_edge=False)


def _print_heldout(res) -> None:
    from rich import box

    from wmbench.cli.fit import Column, print_fitted

    s = res.heldout.summary()
    title = (f"held-out selection: best {s.criterion} on {s.select_size} random "
             f"conditions, scored on the other {s.eval_size} ({s.n_splits} splits)")
    columns = [Column("on the evaluation half", "left", key=True),
               *[Column(label.replace("\n", " ")) for _, label, _ in _cols()]]
    # means over splits (a mean of counts is not a count): their own digits
    rows = [["chosen score", *[_pair(s.chosen[st], digits=max(d, 2)) for st, _, d in _cols()]]]
    if s.baseline is not None:
        rows.append([f"always {escape(res.options.baseline)}",
                     *[_pair(s.baseline[st], digits=max(d, 2)) for st, _, d in _cols()]])
    print_fitted(escape(title), columns, rows, box=box.SIMPLE_HEAD, collapse_padding=True,
                 pad_edge=False)


def _heldout_foot(res) -> str:
    s = res.heldout.summary()
    crit = s.criterion
    out = (f"most chosen: {s.most_chosen} ({100 * s.most_chosen_share:.0f}% of splits); "
           f"best score in hindsight on each evaluation half: {crit} {_est(s.oracle, 3)}")
    out += f"; optimism (how much better {crit} is on the selection half than held out) "
    out += f"{fmt(s.optimism, 3)}"
    if s.share_not_worse is not None:
        out += (f"; chosen at least as good as {res.options.baseline} on "
                f"{100 * s.share_not_worse:.0f}% of evaluation halves")
    if s.share_tied:
        out += f"; {100 * s.share_tied:.0f}% of selections tied (first listed score chosen)"
    return out


# ---------------------------------------------------------------------------- formats
def _row_dict(r) -> dict:
    d = {"place": r.place, "score": r.score}
    for k, e in r.stats.items():
        d[k], d[f"{k}_lo"], d[f"{k}_hi"] = e.value, e.lo, e.hi
    for k, v in asdict(r).items():
        if k in ("place", "score", "stats"):
            continue
        if isinstance(v, dict):  # an Estimate
            d[k] = v["value"]
            d[f"{k}_lo"], d[f"{k}_hi"] = v["lo"], v["hi"]
        elif v is not None or k in ("p_better", "chosen_share"):
            d[k] = v
    return d


def _csv(res) -> None:
    import csv

    rows = [_row_dict(r) for r in res.rows()]
    cols = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(machine_out(), fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else r[k] for k in cols})


def _tex(s: str) -> str:
    return s.replace("\\", r"\textbackslash{}").replace("_", r"\_").replace("%", r"\%") \
        .replace("&", r"\&").replace("#", r"\#")


def _tex_est(e, digits: int, stat: str | None = None) -> str:
    """value [lo, hi] for LaTeX; a statistic's bounds as the table of statistics shows them
    (a count's in whole counts)."""
    p = _pair(e, stat) if stat is not None else _pair(e, digits=digits)
    return "--" if p == "-" else p if isinstance(p, str) else p.text(False)


def _latex(res, caption: str) -> str:
    opts = res.options
    crit = opts.criterion
    head = ["\\#", "score"] + [_tex(label.replace("\n", " ")) for _, label, _ in _cols()]
    head = [h.replace("ρ", "$\\rho$") for h in head]
    if opts.baseline:
        head.append(f"$\\Delta$ {_tex(crit)} vs {_tex(opts.baseline)}")
    if res.heldout is not None:
        head += ["chosen", f"held-out {_tex(crit)}"]
    lines = ["\\begin{table}", "\\centering", "\\footnotesize",
             f"\\caption{{{_tex(caption)}}}",
             "\\begin{tabular}{r l " + "r " * (len(head) - 2) + "}", "\\toprule",
             " & ".join(head) + " \\\\", "\\midrule"]
    for r in res.rows():
        cells = [str(r.place), f"\\texttt{{{_tex(r.score)}}}"]
        cells += [_tex_est(getattr(r, s), d, s) for s, _, d in _cols()]
        if opts.baseline:
            cells.append("--" if r.score == opts.baseline else _tex_est(r.vs_baseline,
                                                                        _digits(crit)))
        if res.heldout is not None:
            cells += [f"{100 * r.chosen_share:.0f}\\%", _tex_est(r.heldout, _digits(crit))]
        lines.append(" & ".join(cells) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    if res.heldout is not None:
        s = res.heldout.summary()
        lines += ["", "\\medskip", "",
                  "\\begin{tabular}{l " + "r " * len(_cols()) + "}", "\\toprule",
                  f"evaluation half ({s.n_splits} splits, {s.select_size} / {s.eval_size}) & "
                  + " & ".join(_tex(label.replace("\n", " ")).replace("ρ", "$\\rho$")
                               for _, label, _ in _cols()) + " \\\\", "\\midrule",
                  f"chosen by {_tex(crit)} & "
                  + " & ".join(_tex_est(s.chosen[st], d) for st, _, d in _cols()) + " \\\\"]
        if s.baseline is not None:
            lines.append(f"always \\texttt{{{_tex(opts.baseline)}}} & "
                         + " & ".join(_tex_est(s.baseline[st], d) for st, _, d in _cols())
                         + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}"]
    lines.append("\\end{table}")
    return "\n".join(lines) + "\n"


def _json(run, req, seeds: int) -> dict:
    res = run.result
    out = {"target": res.target, "observers": list(res.observers),
           "conditions": list(res.conditions), "seeds": seeds,
           "scenario": req.episode.scenario.name, "controller": req.episode.controller_name,
           "timing": req.episode.timing,
           "options": {**asdict(res.options), "boot_seed": req.boot_seed,
                       "split_seed": req.split_seed, "warmup": req.warmup,
                       "stride": req.stride},
           "cvar_k": res.cvar_k, "n_inputs": len(run.inputs),
           "leaderboard": [_row_dict(r) for r in res.rows()]}
    if res.heldout is not None:
        s = res.heldout.summary()
        out["heldout"] = {**asdict(s),
                          "chosen_share": dict(zip(res.scores,
                                                   res.heldout.chosen_share().tolist(),
                                                   strict=True))}
    return out


# ---------------------------------------------------------------------------- command
@cli_command
def proxies(metric: MetricOpt = None,
            target: Annotated[str, typer.Option(
                "--target", "-t", help="Closed-loop score the offline ones should agree with "
                "(any closedloop_* field).")] = "closedloop_ct",
            observers: Observers = "core", conditions: Conditions = "sweep24",
            seeds: Seeds = 10, conditions_file: ConditionsFile = None,
            scenario: Scenario = None, steps: Steps = None, timing: Timing = "paper",
            controller: Controller = None,
            warmup: Annotated[int, typer.Option("--warmup", help="Rollout scores: first "
                                                "fork after this step.")] = 10,
            stride: Annotated[int, typer.Option("--stride", help="Rollout scores: steps "
                                                "between forks.")] = 10,
            sort: Annotated[str, typer.Option(
                "--sort", help="Criterion that sorts the table and chooses on each "
                "selection half: rho | rho_cond_median | rho_cond_min | pairwise_acc | "
                "top1_failures | top1_acc | regret_mean | regret_median | regret_max | "
                "regret_cvar.")] = "rho",
            baseline: Annotated[str | None, typer.Option(
                "--baseline", help="Score the paired differences are taken against "
                "(default: replay_pos when it is among the scores; 'none': no "
                "differences).")] = None,
            seed_bootstrap: Annotated[int, typer.Option(
                "--seed-bootstrap", help="Seed resamples for each statistic's "
                f"{INTERVAL_LABEL} (per condition, with replacement; 0 = none).")] = 1000,
            boot_seed: Annotated[int, typer.Option(
                "--boot-seed", help="Seed of the seed bootstrap (rank's draws: "
                "default_rng([boot_seed, 2])).")] = 0,
            splits: Annotated[int, typer.Option(
                "--splits", help="Random halvings of the conditions for held-out "
                "selection (0 = none).")] = 200,
            split_seed: Annotated[int, typer.Option(
                "--split-seed", help="Seed of the condition splits "
                "(default_rng(split_seed)).")] = 0,
            compute: Annotated[bool, typer.Option(
                "--compute", help="Compute missing input artifacts instead of "
                "stopping.")] = False,
            json: Json = False,
            csv: Annotated[bool, typer.Option("--csv", help="CSV on stdout.")] = False,
            latex: Annotated[bool, typer.Option(
                "--latex", help="A LaTeX (booktabs) table on stdout.")] = False,
            quiet: Quiet = False) -> None:
    """Which offline score should I trust? Every score against a closed-loop target:
    Spearman rho, pairwise accuracy, top-1 failures, mean and CVaR regret with basic
    bootstrap confidence intervals over evaluation seeds, and held-out selection over
    random condition halves (see docs/statistics.md, "Proxy leaderboard")."""
    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.runs.plan import MissingInputs

    if sum([json, csv, latex]) > 1:
        raise WmbenchError("give one of --json, --csv, --latex")
    store = get_store()
    ep = api.episode(scenario, steps, timing, controller, store=get_store())
    rep = RichReporter(quiet or json or csv or latex, warnings=not quiet)
    try:
        run = api.proxies(metric, observers, conditions, seeds, target=target,
                          seed_bootstrap=seed_bootstrap, splits=splits, criterion=sort,
                          baseline="default" if baseline is None else baseline,
                          boot_seed=boot_seed, split_seed=split_seed, episode=ep,
                          warmup=warmup, stride=stride, compute=compute, threads=jobs_count(),
                          conditions_file=conditions_file, store=store,
                          executor=get_executor(), reporter=rep, budget=get_budget())
    except MissingInputs as e:
        raise WmbenchError(f"{e} (or rerun proxies with --compute)") from None
    req = run.request
    base = req.options.baseline
    res = run.result
    what = (f"{len(res.conditions)} conditions x {len(res.observers)} observers, {seeds} "
            f"seeds, {ep.scenario.name}, {ep.controller_name}, {ep.timing} timing")
    if json:
        return emit_json(_json(run, req, seeds))
    if csv:
        return _csv(res)
    if latex:
        machine_out().write(_latex(res, f"Offline scores against {res.target} ({what}); "
                                     f"sorted by {sort}; {INTERVAL_LABEL} "
                                     f"({seed_bootstrap} resamples)."))
        return
    _print_leaderboard(res, f"proxy leaderboard: offline scores vs {res.target} ({what}); "
                            f"sorted by {sort}")
    foot = (f"lower is better for every score; regret in {req.target.unit}; CVaR: mean regret "
            f"of the {res.cvar_k} worst of {len(res.conditions)} conditions")
    if seed_bootstrap:
        foot += (f"; [brackets]: {INTERVAL_LABEL} ({seed_bootstrap} resamples of the seeds "
                 "per condition, with replacement; paired across scores; a count's bounds "
                 "rounded outward to whole counts)")
    if base:
        foot += (f"; Δ and P(better): paired over the same resamples, share of resamples "
                 f"in which the score beats {base} on {sort}")
    stdout.print(foot, style="dim", highlight=False, markup=False)
    if res.heldout is not None:
        _print_heldout(res)
        stdout.print(_heldout_foot(res), style="dim", highlight=False, markup=False)
    tied = [r.score for r in res.rows() if r.n_choice_tied]
    if tied and not quiet:
        stderr.print(f"note: {len(tied)} score(s) tie for the best observer in some "
                     f"condition (the first listed observer is chosen): {', '.join(tied)}",
                     highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(proxies)
