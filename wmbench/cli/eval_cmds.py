"""simulate, replay, closedloop: thin wrappers over wmbench.runs."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    DryRun,
    Force,
    Json,
    Observers,
    Quiet,
    RichReporter,
    Seeds,
    Steps,
    Timing,
    cli_command,
    dry_statuses,
    emit_json,
    fmt,
    get_store,
    print_dry,
    report_statuses,
    resolve_eval,
    status_table,
    statuses_json,
    stdout,
)

Controller = Annotated[str, typer.Option(
    "--controller", help="pure_pursuit | pure_pursuit_time | kanayama.")]

CLOSEDLOOP_COLS = [("ct_rmse_m", "ct RMSE m"), ("ct_max_m", "ct max m"),
                   ("diverged_frac", "diverged"), ("recovery_s", "recovery s"),
                   ("effort_rad2_s2", "effort"), ("pos_rmse_m", "est pos m"),
                   ("head_rmse_rad", "est head rad")]
REPLAY_COLS = [("pos_rmse_m", "pos RMSE m"), ("head_rmse_rad", "head RMSE rad")]


def _summary(store, statuses, observers, conds, cols, title, as_json):
    from wmbench.stats.summary import summarize

    files = [str(store.ref(s.unit.kind, s.unit.key).path) for s in statuses]
    table = summarize(files, observers, [c.name for c in conds]).to_pylist()
    if as_json:
        emit_json({"artifacts": statuses_json(statuses), "summary": table})
        return
    cell = {(r["observer"], r["condition"], r["metric"]): r for r in table}
    t = Table(title=title, title_justify="left")
    t.add_column("observer")
    t.add_column("condition")
    t.add_column("n", justify="right")
    for _, label in cols:
        t.add_column(label, justify="right")
    for o in observers:
        for c in conds:
            rows = [cell.get((o, c.name, m)) for m, _ in cols]
            if not any(rows):
                continue
            n = next(r["n"] for r in rows if r)
            t.add_row(o, c.name, str(n), *[
                "-" if r is None or r["mean"] is None else
                f"{fmt(r['mean'])}±{fmt(r['ci95'])}" if r["ci95"] is not None else fmt(r["mean"])
                for r in rows])
    stdout.print(t)
    stdout.print("mean ± 95% half-width over seeds (1.96 sd / sqrt(n))", style="dim")


def register(app: typer.Typer) -> None:
    @app.command()
    @cli_command
    def simulate(conditions: Conditions = "nominal", seeds: Seeds = 10,
                 conditions_file: ConditionsFile = None, steps: Steps = 220,
                 timing: Timing = "paper",
                 controller: Controller = "pure_pursuit",
                 force: Force = False, dry_run: DryRun = False, json: Json = False,
                 quiet: Quiet = False) -> None:
        """Log expert trajectories (true-pose controller) per condition and seed."""
        from wmbench.runs import ensure_trajectories, trajectory_unit

        conds, seeds, ep = resolve_eval(conditions, conditions_file, seeds, steps, timing, controller)
        store = get_store()
        units = [trajectory_unit(c, seeds, ep) for c in conds]
        if dry_run:
            return print_dry(dry_statuses(store, units, force), json)
        st = ensure_trajectories(store, units, force, RichReporter(quiet or json))
        if json:
            return emit_json({"artifacts": statuses_json(st)})
        if not quiet:
            stdout.print(status_table(st, "trajectories"))
        report_statuses(st, quiet)

    @app.command()
    @cli_command
    def replay(observers: Observers = "analytic", conditions: Conditions = "nominal",
               seeds: Seeds = 10, conditions_file: ConditionsFile = None, steps: Steps = 220,
               timing: Timing = "paper", controller: Controller = "pure_pursuit",
               force: Force = False, dry_run: DryRun = False, json: Json = False,
               quiet: Quiet = False) -> None:
        """Run observers over the logged expert trajectories: position/heading RMSE."""
        from wmbench.observers import registry
        from wmbench.runs import ensure_replay, ensure_trajectories, replay_unit, trajectory_unit
        from wmbench.runs.base import load_needed

        conds, seeds, ep = resolve_eval(conditions, conditions_file, seeds, steps, timing, controller)
        store = get_store()
        specs = registry.resolve(observers, context=store)
        trajs = [trajectory_unit(c, seeds, ep) for c in conds]
        rep = RichReporter(quiet or json)
        if dry_run:
            units = [replay_unit(s, t) for s in specs for t in trajs]
            return print_dry(dry_statuses(store, trajs, False) + dry_statuses(store, units, force,
                                                                ("replay_steps",)), json)
        load_needed(store, specs, [replay_unit(s, t) for s in specs for t in trajs], force,
                    ("replay_steps",))
        tst = ensure_trajectories(store, trajs, False, rep)
        if any(s.status == "computed" for s in tst):
            rep.note(f"simulated {sum(s.status == 'computed' for s in tst)} missing trajectory "
                     "log(s) first")
        st = ensure_replay(store, specs, trajs, force, rep)
        report_statuses(st, quiet or json)
        _summary(store, st, [s.name for s in specs], conds, REPLAY_COLS,
                 f"replay ({seeds} seeds, {ep.timing} timing)", json)

    @app.command()
    @cli_command
    def closedloop(observers: Observers = "analytic", conditions: Conditions = "nominal",
                   seeds: Seeds = 10, conditions_file: ConditionsFile = None,
                   steps: Steps = 220, timing: Timing = "paper",
                   controller: Controller = "pure_pursuit",
                   traces: Annotated[bool, typer.Option(
                       "--traces", help="Also store per-step traces (closedloop_steps).")] = False,
                   force: Force = False, dry_run: DryRun = False, json: Json = False,
                   quiet: Quiet = False) -> None:
        """Track the figure-eight with each observer's estimate driving the controller."""
        from wmbench.observers import registry
        from wmbench.runs import closedloop_unit, ensure_closedloop

        conds, seeds, ep = resolve_eval(conditions, conditions_file, seeds, steps, timing, controller)
        store = get_store()
        specs = registry.resolve(observers, context=store)
        if dry_run:
            units = [closedloop_unit(s, c, seeds, ep) for s in specs for c in conds]
            also = ("closedloop_steps",) if traces else ()
            return print_dry(dry_statuses(store, units, force, also), json)
        st = ensure_closedloop(store, specs, conds, seeds, ep, force, traces,
                               RichReporter(quiet or json))
        report_statuses(st, quiet or json)
        _summary(store, st, [s.name for s in specs], conds, CLOSEDLOOP_COLS,
                 f"closed loop ({seeds} seeds, {ep.controller}, {ep.timing} timing)", json)
