"""rank: agreement between offline scores and the closed loop (wmbench.stats.rank)."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    ControllerChoice,
    Csv,
    DryRun,
    Json,
    Observers,
    Quiet,
    RichReporter,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    complete_controllers,
    complete_metrics,
    emit_json,
    emit_records_csv,
    escape,
    fmt,
    get_budget,
    get_executor,
    get_store,
    machine_out,
    one_output,
    print_plan,
    seeds_title,
    stderr,
    stdout,
)
from wmbench.stats.intervals import INTERVAL_LABEL

Controller = Annotated[ControllerChoice | None, typer.Option(
    "--controller", help="Controller of the episodes (closed loop and logged trajectories; "
    "default: the scenario's).",
    autocompletion=complete_controllers)]
MetricOpt = Annotated[list[str] | None, typer.Option(
    "--metric", "-m", help="Offline score(s) to rank by; repeat or comma-separate for one row "
    "each (default replay_pos). See --list-metrics.", autocompletion=complete_metrics)]


def _stat_cols(*families: str) -> list[tuple[str, str, int]]:
    """(statistic, header, digits) of the rank table's columns, of ``families`` (default
    all; wmbench.stats.statistics)."""
    from wmbench.stats import statistics

    return [(s.name, s.label, s.digits) for s in statistics.TABLE.values()
            if not families or s.family in families]


def _cell(row: dict, col: str, seed_boot: bool):
    """A statistic of a rank row, with its seed interval (a Pair) when there is one; digits
    and a count's whole-count bounds from the table of statistics."""
    from wmbench.cli.fit import Pair
    from wmbench.stats import statistics

    st = statistics.get(col)
    v = row.get(col)
    text = st.fmt(v)
    if seed_boot and row.get(f"{col}_lo") is not None:
        lo, hi = st.fmt_bounds(row[f"{col}_lo"], row[f"{col}_hi"])
        return Pair(text, f"[{lo}, {hi}]", " ")
    return text


def _print_summary(rows: list[dict], title: str, opts) -> None:
    """One row per metric, a column per statistic (wmbench.stats.statistics); stacked
    (wmbench.cli.fit) where the terminal is too narrow for every column."""
    from rich import box

    from wmbench.cli.fit import Column, Pair, print_fitted

    cols = _stat_cols()
    columns = [Column("metric", "left", key=True),
               *[Column(label.replace("\n", " ")) for _, label, _ in cols]]
    if opts.compare:
        columns += [Column(f"Δ mean regret vs {opts.compare}"), Column("p sign-flip")]
    out = []
    for r in rows:
        cells: list = [escape(r["metric"])]
        cells += [_cell(r, col, bool(opts.seed_bootstrap)) for col, _, _ in cols]
        if opts.compare:
            if r.get("diff_regret_mean") is None:
                cells += ["-", "-"]
            else:
                cells += [Pair(fmt(r["diff_regret_mean"], 4),
                               f"[{fmt(r['diff_lo'], 4)}, {fmt(r['diff_hi'], 4)}]", " "),
                          f"{r['p_signflip']:.4f}"]
        out.append(cells)
    print_fitted(escape(title), columns, out, box=box.SIMPLE_HEAD, collapse_padding=True,
                 pad_edge=False)


def _print_per_condition(rows: list[dict], names: list[str], conditions: list[str]) -> None:
    from wmbench.cli.fit import Column, print_fitted

    columns = [Column("condition", "left", key=True), Column("oracle", "left", key=True)]
    for m in names:
        columns += [Column(f"{m} pick", "left", group=m), Column(f"{m} regret", group=m),
                    Column(f"{m} ρ", group=m)]
    cell = {(r["metric"], r["condition"]): r for r in rows}
    out = []
    for c in conditions:
        first = next((cell[(m, c)] for m in names if (m, c) in cell), None)
        if first is None:
            continue
        cells = [escape(c), escape(first["oracle"])]
        for m in names:
            r = cell.get((m, c))
            if r is None:
                cells += ["-", "-", "-"]
                continue
            pick = r["chosen"] + ("" if r["top1_ok"] else " ✗") + ("*" if r["choice_tied"] else "")
            cells += [escape(pick), fmt(r["regret"], 4), fmt(r["rho"], 2)]
        out.append(cells)
    print_fitted("per condition: chosen observer, closed-loop oracle, regret", columns, out)


def _latex(rows: list[dict], title: str, opts) -> str:
    """The summary as a booktabs table (wmbench.tables.to_latex): one row per metric."""
    from wmbench.tables import to_latex

    cols = [(c, label.replace("\n", " ")) for c, label, _ in _stat_cols()]
    names = ["metric", *[label for _, label in cols]]
    if opts.compare:
        names += [f"mean regret minus {opts.compare}'s", "95% CI", "p sign-flip"]
    out = []
    for r in rows:
        cells = [r["metric"], *[r.get(c) for c, _ in cols]]
        if opts.compare:
            lo, hi = r.get("diff_lo"), r.get("diff_hi")
            cells += [r.get("diff_regret_mean"),
                      "" if lo is None else f"{fmt(lo, 4)} to {fmt(hi, 4)}", r.get("p_signflip")]
        out.append(cells)
    return to_latex(names, out, caption=title, label="tab:rank")


def _list_metrics(as_json: bool, as_csv: bool = False) -> None:
    from rich.table import Table

    from wmbench.runs.kinds import list_metrics

    ms = list_metrics()
    rows = [{"name": m.name, "source": m.source, "column": m.column, "aggregation": m.agg,
             "unit": m.unit, "description": m.description} for m in ms]
    if as_json:
        return emit_json(rows)
    if as_csv:
        return emit_records_csv(rows)
    t = Table(title="metrics (lower is better); rollout names follow the patterns "
              "rollout_<q>_H<H>_k<k|inf> and policy_<q>_H<H>[_k<k>], q in pos|head|posmean|headmean",
              title_justify="left")
    for c in ("name", "artifact", "column", "over seeds", "unit", "what"):
        t.add_column(c)
    for m in ms:
        agg = "mean" if m.agg == "mean" else ("RMSE, mean over h" if m.h_from == 1 and m.H != 1
                                              else "RMSE over forks")
        t.add_row(m.name, m.source, m.column, agg, m.unit, m.description)
    stdout.print(t)


@cli_command
def rank(metric: MetricOpt = None,
         target: Annotated[str, typer.Option(
             "--target", "-t", help="Closed-loop score the offline ones should agree "
             "with.")] = "closedloop_ct",
         observers: Observers = "core", conditions: Conditions = "sweep24",
         seeds: Seeds = "10", conditions_file: ConditionsFile = None,
         scenario: Scenario = None, steps: Steps = None, timing: Timing = "paper",
         controller: Controller = None,
         warmup: Annotated[int, typer.Option("--warmup", help="Rollout metrics: first "
                                             "fork after this step.")] = 10,
         stride: Annotated[int, typer.Option("--stride", help="Rollout metrics: steps "
                                             "between forks.")] = 10,
         compare: Annotated[str | None, typer.Option(
             "--compare", help="Metric B: paired bootstrap interval of the mean-regret "
             "difference (each metric minus B) and sign-flip p-value.")] = None,
         boot: Annotated[int, typer.Option("--boot", help="Bootstrap resamples of "
                                           "conditions (with --compare).")] = 10_000,
         perm: Annotated[int, typer.Option("--perm", help="Sign-flip resamples (with "
                                           "--compare).")] = 10_000,
         boot_seed: Annotated[int, typer.Option("--boot-seed", help="Seed of every "
                                                "resample (numpy default_rng).")] = 0,
         seed_bootstrap: Annotated[int, typer.Option(
             "--seed-bootstrap", help="N: resample the evaluation seeds N times (per "
             f"condition, with replacement) and give every statistic its {INTERVAL_LABEL}.")
         ] = 0,
         per_condition: Annotated[bool, typer.Option(
             "--per-condition", help="Also the per-condition detail (chosen observer, "
             "oracle, regret); with --csv, print that instead of the summary.")] = False,
         show_sql: Annotated[bool, typer.Option(
             "--show-sql", help="Print the SQL statements that produced the table.")] = False,
         compute: Annotated[bool, typer.Option(
             "--compute", help="Compute missing input artifacts instead of stopping.")] = False,
         dry_run: DryRun = False,
         list_metrics: Annotated[bool, typer.Option(
             "--list-metrics", help="List the available scores and exit.")] = False,
         json: Json = False, csv: Csv = False,
         latex: Annotated[bool, typer.Option(
             "--latex", help="The summary as a LaTeX (booktabs) table on stdout.")] = False,
         quiet: Quiet = False) -> None:
    """Does an offline score pick the observers closed loop prefers? Spearman rho, top-1,
    regret, CVaR, paired bootstrap and sign-flip test (see docs/statistics.md)."""
    one_output(json=json, csv=csv, latex=latex)
    if list_metrics:
        return _list_metrics(json, csv)
    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.runs.plan import MissingInputs

    store = get_store()
    ep = api.episode(scenario, steps, timing, controller, store=get_store())
    rep = RichReporter(quiet or json or csv or latex, warnings=not quiet)
    if dry_run:  # the rank table and, with --compute, the inputs it would compute
        return print_plan(api.rank(
            metric or "replay_pos", observers, conditions, seeds, target=target,
            compare=compare, boot=boot, perm=perm, boot_seed=boot_seed,
            seed_bootstrap=seed_bootstrap, episode=ep, warmup=warmup, stride=stride,
            compute=compute, force=show_sql, dry_run=True, conditions_file=conditions_file,
            store=store), json, quiet)
    try:
        run = api.rank(metric or "replay_pos", observers, conditions, seeds, target=target,
                       compare=compare, boot=boot, perm=perm, boot_seed=boot_seed,
                       seed_bootstrap=seed_bootstrap, episode=ep, warmup=warmup,
                       stride=stride, compute=compute, force=show_sql,
                       conditions_file=conditions_file, store=store, executor=get_executor(),
                       reporter=rep, budget=get_budget())
    except MissingInputs as e:
        raise WmbenchError(f"{e} (or rerun rank with --compute)") from None
    u = run.unit
    names = [m.name for m in u.metrics]
    tgt, opts = u.target, u.options
    seed_set = tuple(range(u.n_seeds))
    key, result, cached = run.key, run.result, run.cached
    obs_names, cond_names = [s.name for s in u.observers], [c.name for c in u.conditions]
    config = run.config
    summary = result.summary.to_pylist()
    detail = result.per_condition.to_pylist()
    if json:
        out = {"rank": {"key": key, "status": "cached" if cached else "computed",
                        "path": str(store.ref("rank", key).path)},
               "metrics": names, "target": tgt.name, "observers": obs_names,
               "conditions": cond_names, "seeds": len(seed_set),
               "options": config["options"], "summary": _clean(summary),
               "per_condition": _clean(detail), "notes": result.notes}
        if show_sql:
            out["sql"] = result.script
        return emit_json(out)
    title = (f"agreement with {tgt.name} ({len(cond_names)} conditions x "
             f"{len(obs_names)} observers, {seeds_title(seed_set)}, {ep.scenario.name}, "
             f"{ep.controller_name}, {ep.timing} timing)")
    if csv:
        table = result.per_condition if per_condition else result.summary
        return emit_records_csv(table.to_pylist(), table.column_names)
    if latex:
        machine_out().write(_latex(summary, title, opts))
        return
    if quiet:
        return
    for n in result.notes:
        stderr.print(f"note: {n}", highlight=False)
    _print_summary(summary, title, opts)
    k = summary[0]["cvar_k"] if summary else None
    foot = (f"lower is better for both scores; regret in {tgt.unit}; top-1 fail: conditions "
            "where the offline pick is not a closed-loop best (offline ties go to the "
            f"first listed observer); CVaR: mean regret of the {k} worst of "
            f"{len(cond_names)} conditions")
    if opts.compare:
        foot += (f"; Δ = mean regret minus {opts.compare}'s, paired bootstrap over "
                 f"conditions ({opts.boot} resamples), sign-flip p ({opts.perm}, +1 "
                 "corrected, two-sided)")
    if opts.seed_bootstrap:
        foot += (f"; [brackets]: {INTERVAL_LABEL} ({opts.seed_bootstrap} resamples of the "
                 "seeds per condition, with replacement; a count's bounds rounded outward "
                 "to whole counts)")
    stdout.print(foot + f"; rank/{key} ({'cached' if cached else 'written'})",
                 style="dim", highlight=False, markup=False)
    if per_condition:
        _print_per_condition(detail, names, cond_names)
        stdout.print("✗: not a closed-loop best; *: tie in the offline score", style="dim")
    if show_sql:
        sys.stdout.flush()
        sys.stdout.write(result.script)


def _clean(rows: list[dict]) -> list[dict]:
    from wmbench.cli.common import clean_number

    return [{k: clean_number(v) for k, v in r.items()} for r in rows]


def register(app: typer.Typer) -> None:
    app.command()(rank)
