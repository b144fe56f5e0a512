"""simulate, replay, closedloop: build a request, make one api call, render."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    Controller,
    Csv,
    DryRun,
    Force,
    Full,
    Json,
    Observers,
    Quiet,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    emit_json,
    emit_records_csv,
    escape,
    eval_options,
    fmt,
    one_output,
    parse_seeds,
    print_plan,
    print_status_table,
    report_statuses,
    run_kwargs,
    seeds_title,
    statuses_json,
    stdout,
)

CLOSEDLOOP_COLS = [("ct_rmse_m", "ct RMSE m"), ("ct_max_m", "ct max m"),
                   ("diverged_frac", "diverged"), ("recovery_s", "recovery s"),
                   ("effort_rad2_s2", "effort"), ("pos_rmse_m", "est pos m"),
                   ("head_rmse_rad", "est head rad")]
REPLAY_COLS = [("pos_rmse_m", "pos RMSE m"), ("head_rmse_rad", "head RMSE rad")]
RECOVERY_NOTE = ("; recovery: a restricted mean, censored at the episode's end (an outage "
                 "never recovered counts the time to the end: a lower bound)")
# More (observer, condition) rows than this: a compact table (one row per observer,
# each metric's mean over conditions) unless --full.
COMPACT_ROWS = 30
SUMMARY_COLS = ("observer", "condition", "metric", "n", "mean", "sd", "ci95")


def configs_json(conditions_file, ep) -> dict:
    """The config files a run used (conditions file, scenario file)."""
    from wmbench.config import find_config

    return {"conditions": find_config(ep.scenario.axes.conditions_file, conditions_file,
                                      "--conditions-file").to_json(),
            "scenario": {"name": ep.scenario.name, "path": ep.scenario.source or None}}


def render_summary(res, cols, title: str, as_json: bool, as_csv: bool = False,
                   full: bool = False, configs: dict | None = None) -> None:
    table = res.summary.to_pylist() if res.summary is not None else []
    if as_json:
        out = {"artifacts": statuses_json(res), "summary": table}
        if configs is not None:
            out["configs"] = configs
        return emit_json(out)
    if as_csv:
        return emit_records_csv(table, SUMMARY_COLS)
    cell = {(r["observer"], r["condition"], r["metric"]): r for r in table}
    observers = list(dict.fromkeys(u.observer.name for u in res.units))
    conditions = list(dict.fromkeys(u.condition.name for u in res.units))
    if not full and len(conditions) > 1 and len(observers) * len(conditions) > COMPACT_ROWS:
        return _compact(cell, cols, observers, conditions, title)
    from wmbench.cli.fit import Column, Pair, print_fitted

    # never cut a name: a model evaluated outside its training scenario is told apart
    # only by its ~SCENARIO suffix (wmbench.cli.fit stacks the table rather than cut it)
    columns = [Column("observer", "left", key=True), Column("condition", "left", key=True),
               Column("n"), *[Column(label) for _, label in cols]]
    out = []
    for o in observers:
        for c in conditions:
            rows = [cell.get((o, c, m)) for m, _ in cols]
            if not any(rows):
                continue
            n = next(r["n"] for r in rows if r)
            out.append([escape(o), escape(c), str(n), *[
                "-" if r is None or r["mean"] is None else
                Pair(fmt(r["mean"]), f"±{fmt(r['ci95'])}") if r["ci95"] is not None
                else fmt(r["mean"]) for r in rows]])
    print_fitted(escape(title), columns, out)
    stdout.print("mean ± 95% half-width over seeds (Student t: t(0.975, n-1) sd / sqrt(n))"
                 + (RECOVERY_NOTE if any(m == "recovery_s" for m, _ in cols) else ""),
                 style="dim")


def _compact(cell, cols, observers, conditions, title: str) -> None:
    """One row per observer: each metric's mean over the conditions (of its seed means)."""
    from wmbench.cli.fit import Column, print_fitted

    columns = [Column("observer", "left", key=True), Column("conditions"),
               *[Column(label) for _, label in cols]]
    out = []
    for o in observers:
        vals = []
        n_cond = 0
        for m, _ in cols:
            v = [cell[(o, c, m)]["mean"] for c in conditions
                 if (o, c, m) in cell and cell[(o, c, m)]["mean"] is not None]
            n_cond = max(n_cond, len(v))
            vals.append(fmt(sum(v) / len(v)) if v else "-")
        out.append([escape(o), str(n_cond), *vals])
    print_fitted(escape(f"{title}: mean over {len(conditions)} conditions"), columns, out)
    stdout.print(f"each cell: the mean over conditions of the per-condition mean over seeds; "
                 f"--full for the {len(observers) * len(conditions)}-row per-condition table "
                 "(with 95% half-widths), --json or --csv for every number", style="dim")


@cli_command
def simulate(conditions: Conditions = "nominal", seeds: Seeds = "10",
             conditions_file: ConditionsFile = None, scenario: Scenario = None,
             steps: Steps = None, timing: Timing = "paper", controller: Controller = None,
             force: Force = False, dry_run: DryRun = False, json: Json = False,
             csv: Csv = False, quiet: Quiet = False) -> None:
    """Log expert trajectories (true-pose controller) per condition and seed."""
    from wmbench import api

    one_output(json=json, csv=csv)
    ep = eval_options(steps, timing, controller, scenario)
    res = api.simulate(conditions, parse_seeds(seeds), episode=ep,
                       conditions_file=conditions_file, force=force, dry_run=dry_run,
                       **run_kwargs(quiet, json or csv))
    if dry_run:
        return print_plan(res.plan, json, quiet)
    if json:
        return emit_json({"artifacts": statuses_json(res),
                          "configs": configs_json(conditions_file, ep)})
    if csv:
        return emit_records_csv(statuses_json(res), ("kind", "unit", "key", "status"))
    if not quiet:
        print_status_table([(u, s, "") for u, s in zip(res.units, res.status, strict=True)],
                           "trajectories")
    report_statuses(res, quiet)


@cli_command
def replay(observers: Observers = "analytic", conditions: Conditions = "nominal",
           seeds: Seeds = "10", conditions_file: ConditionsFile = None,
           scenario: Scenario = None, steps: Steps = None, timing: Timing = "paper",
           controller: Controller = None,
           log: Annotated[Path | None, typer.Option(
               "--log", help="A logged run of your own (a folder: wmbench's log layout or "
               "UTIAS MRCLAM's; docs/integrations.md) instead of simulated trajectories.")
           ] = None,
           robot: Annotated[int, typer.Option(
               "--robot", help="With an MRCLAM --log: which robot (1-5).")] = 1,
           dt: Annotated[float | None, typer.Option(
               "--dt", help="With --log: the fixed step to align it to, s (default: the "
               "log's; MRCLAM 0.02).")] = None,
           force: Force = False, dry_run: DryRun = False, json: Json = False,
           csv: Csv = False, full: Full = False, quiet: Quiet = False) -> None:
    """Run observers over the logged expert trajectories (or, with --log, over a run you
    logged): position/heading RMSE, and NIS where the observer reports innovations."""
    from wmbench import api

    one_output(json=json, csv=csv)
    if log is not None:
        res = api.replay_log(observers, log, robot=robot, dt=dt, scenario=scenario,
                             force=force, dry_run=dry_run, **run_kwargs(quiet, json or csv))
        if dry_run:
            return print_plan(res.plan, json, quiet)
        report_statuses(res, quiet or json or csv)
        return _log_table(res.rows, json, csv, quiet)
    seed_set = parse_seeds(seeds)
    ep = eval_options(steps, timing, controller, scenario)
    res = api.replay(observers, conditions, seed_set, episode=ep,
                     conditions_file=conditions_file, force=force, dry_run=dry_run,
                     **run_kwargs(quiet, json or csv))
    if dry_run:
        return print_plan(res.plan, json, quiet)
    report_statuses(res, quiet or json or csv)
    if quiet and not (json or csv):
        return
    render_summary(res, REPLAY_COLS, f"replay ({seeds_title(seed_set)}, {ep.scenario.name}, "
                   f"{ep.timing} timing)", json, csv, full, configs_json(conditions_file, ep))


LOG_COLS = ("observer", "log", "n_steps", "pos_rmse_m", "head_rmse_rad", "nis_per_dof",
            "nis_in_95", "n_updates")


def _log_table(rows: list[dict], as_json: bool, as_csv: bool, quiet: bool) -> None:
    from rich.table import Table

    rows = [{k: r.get(k) for k in LOG_COLS} for r in rows]
    if as_json:
        return emit_json({"rows": rows})
    if as_csv:
        return emit_records_csv(rows, LOG_COLS)
    if quiet:
        return
    t = Table(title=f"replay of log {escape(str(rows[0]['log']))}" if rows else "replay",
              title_justify="left")
    for c, label in (("observer", "observer"), ("n_steps", "steps"), ("pos_rmse_m", "pos RMSE m"),
                     ("head_rmse_rad", "head RMSE rad"), ("nis_per_dof", "NIS / dof"),
                     ("nis_in_95", "NIS in 95%"), ("n_updates", "updates")):
        t.add_column(label, justify="left" if c == "observer" else "right")
    for r in rows:
        t.add_row(escape(str(r["observer"])), str(r["n_steps"]), fmt(r["pos_rmse_m"], 3),
                  fmt(r["head_rmse_rad"], 3), fmt(r["nis_per_dof"], 2),
                  fmt(r["nis_in_95"], 2), str(r["n_updates"]))
    stdout.print(t)
    stdout.print("RMSE against the log's ground truth (- without one); NIS / dof: mean "
                 "normalized innovation squared per degree of freedom (1 for a consistent "
                 "filter; - for an observer that reports no innovations); NIS in 95%: share "
                 "of updates inside the two-sided 95% chi-square interval", style="dim",
                 highlight=False)


@cli_command
def closedloop(observers: Observers = "analytic", conditions: Conditions = "nominal",
               seeds: Seeds = "10", conditions_file: ConditionsFile = None,
               scenario: Scenario = None, steps: Steps = None, timing: Timing = "paper",
               controller: Controller = None,
               traces: Annotated[bool, typer.Option(
                   "--traces", help="Also store per-step traces (closedloop_steps).")] = False,
               force: Force = False, dry_run: DryRun = False, json: Json = False,
               csv: Csv = False, full: Full = False, quiet: Quiet = False) -> None:
    """Track the scenario's path with each observer's estimate driving the controller."""
    from wmbench import api

    one_output(json=json, csv=csv)
    seed_set = parse_seeds(seeds)
    ep = eval_options(steps, timing, controller, scenario)
    res = api.closedloop(observers, conditions, seed_set, episode=ep, traces=traces,
                         conditions_file=conditions_file, force=force, dry_run=dry_run,
                         **run_kwargs(quiet, json or csv))
    if dry_run:
        return print_plan(res.plan, json, quiet)
    report_statuses(res, quiet or json or csv)
    if quiet and not (json or csv):
        return
    render_summary(res, CLOSEDLOOP_COLS,
                   f"closed loop ({seeds_title(seed_set)}, {ep.scenario.name}, {ep.controller_name}, "
                   f"{ep.timing} timing)", json, csv, full, configs_json(conditions_file, ep))


def register(app: typer.Typer) -> None:
    for fn in (simulate, replay, closedloop):
        app.command()(fn)
