"""rank: agreement between offline scores and the closed loop (wmbench.stats.rank)."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    ControllerChoice,
    Csv,
    Json,
    Observers,
    Quiet,
    RichReporter,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    complete_metrics,
    emit_json,
    emit_records_csv,
    fmt,
    get_budget,
    get_executor,
    get_store,
    machine_out,
    one_output,
    seeds_title,
    stderr,
    stdout,
)

if TYPE_CHECKING:
    from rich.table import Table

Controller = Annotated[ControllerChoice | None, typer.Option(
    "--controller", help="Controller of the episodes (closed loop and logged trajectories; "
    "default: the scenario's).")]
MetricOpt = Annotated[list[str] | None, typer.Option(
    "--metric", "-m", help="Offline score(s) to rank by; repeat or comma-separate for one row "
    "each (default replay_pos). See --list-metrics.", autocompletion=complete_metrics)]


def _stat_cols(*families: str) -> list[tuple[str, str, int]]:
    """(statistic, header, digits) of the rank table's columns, of ``families`` (default
    all; wmbench.stats.statistics)."""
    from wmbench.stats import statistics

    return [(s.name, s.label, s.digits) for s in statistics.TABLE.values()
            if not families or s.family in families]


def _cell(row: dict, col: str, digits: int, seed_boot: bool) -> str:
    v = row.get(col)
    text = str(v) if isinstance(v, int) else fmt(v, digits)
    if seed_boot and row.get(f"{col}_lo") is not None:
        lo, hi = row[f"{col}_lo"], row[f"{col}_hi"]
        text += f"\n{fmt(lo, digits)} – {fmt(hi, digits)}" if digits else f"\n{lo:g} – {hi:g}"
    return text


def _summary_table(rows: list[dict], title: str, opts, cols=None,
                   with_compare: bool = True) -> Table:
    from rich import box
    from rich.table import Table

    cols = cols or _stat_cols()
    t = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, collapse_padding=True,
              pad_edge=False)
    t.add_column("metric", no_wrap=True)
    for _, label, _ in cols:
        t.add_column(label, justify="right", no_wrap=True)
    compare = with_compare and opts.compare
    if compare:
        t.add_column("Δ mean regret\n95% CI", justify="right", no_wrap=True)
        t.add_column("p sign-\nflip", justify="right", no_wrap=True)
    for r in rows:
        cells = [r["metric"]]
        for col, _, d in cols:
            cells.append(_cell(r, col, d, bool(opts.seed_bootstrap)))
        if compare:
            if r.get("diff_regret_mean") is None:
                cells += ["-", "-"]
            else:
                cells.append(f"{fmt(r['diff_regret_mean'], 4)}\n"
                             f"{fmt(r['diff_lo'], 4)} – {fmt(r['diff_hi'], 4)}")
                cells.append(f"{r['p_signflip']:.4f}")
        t.add_row(*cells)
    return t


def _summary_tables(rows: list[dict], title: str, opts) -> list[Table]:
    """One table, one row per metric; with seed intervals (two lines a cell) it is split
    in two (rank agreement, selection regret) so that it fits the terminal."""
    if not opts.seed_bootstrap:
        return [_summary_table(rows, title, opts)]
    return [_summary_table(rows, "rank " + title, opts, _stat_cols("rank", "top1"), False),
            _summary_table(rows, "selection regret", opts, _stat_cols("regret"), True)]


def _per_condition_table(rows: list[dict], names: list[str], conditions: list[str]) -> Table:
    from rich.table import Table

    t = Table(title="per condition: chosen observer, closed-loop oracle, regret",
              title_justify="left")
    t.add_column("condition")
    t.add_column("oracle", overflow="fold")  # fold, never cut, a ~SCENARIO suffix
    for m in names:
        t.add_column(f"{m}\npick", overflow="fold")
        t.add_column("regret", justify="right")
        t.add_column("ρ", justify="right")
    cell = {(r["metric"], r["condition"]): r for r in rows}
    for c in conditions:
        first = next((cell[(m, c)] for m in names if (m, c) in cell), None)
        if first is None:
            continue
        cells = [c, first["oracle"]]
        for m in names:
            r = cell.get((m, c))
            if r is None:
                cells += ["-", "-", "-"]
                continue
            pick = r["chosen"] + ("" if r["top1_ok"] else " ✗") + ("*" if r["choice_tied"] else "")
            cells += [pick, fmt(r["regret"], 4), fmt(r["rho"], 2)]
        t.add_row(*cells)
    return t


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
             "condition, with replacement) and give a 95% interval for every "
             "statistic.")] = 0,
         per_condition: Annotated[bool, typer.Option(
             "--per-condition", help="Also the per-condition detail (chosen observer, "
             "oracle, regret); with --csv, print that instead of the summary.")] = False,
         show_sql: Annotated[bool, typer.Option(
             "--show-sql", help="Print the SQL statements that produced the table.")] = False,
         compute: Annotated[bool, typer.Option(
             "--compute", help="Compute missing input artifacts instead of stopping.")] = False,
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
    ep = api.episode(scenario, steps, timing, controller)
    rep = RichReporter(quiet or json or csv or latex, warnings=not quiet)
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
             f"{ep.controller}, {ep.timing} timing)")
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
    for table in _summary_tables(summary, title, opts):
        stdout.print(table)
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
        foot += (f"; second line: 2.5-97.5% over {opts.seed_bootstrap} seed resamples "
                 "(per condition, with replacement)")
    stdout.print(foot + f"; rank/{key} ({'cached' if cached else 'written'})",
                 style="dim", highlight=False)
    if per_condition:
        stdout.print(_per_condition_table(detail, names, cond_names))
        stdout.print("✗: not a closed-loop best; *: tie in the offline score", style="dim")
    if show_sql:
        sys.stdout.flush()
        sys.stdout.write(result.script)


def _clean(rows: list[dict]) -> list[dict]:
    from wmbench.cli.common import clean_number

    return [{k: clean_number(v) for k, v in r.items()} for r in rows]


def register(app: typer.Typer) -> None:
    app.command()(rank)
