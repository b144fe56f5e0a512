"""rollout: H-step rollouts from forks of the replay (measured k-interval or policy-coupled)."""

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
    emit_json,
    fmt,
    get_store,
    report_statuses,
    statuses_json,
    stdout,
)

Controller = Annotated[str, typer.Option(
    "--controller", help="Controller of the logged trajectories: pure_pursuit | "
    "pure_pursuit_time | kanayama (the paper's policy comparison uses pure_pursuit_time).")]
Horizons = Annotated[str, typer.Option(
    "--H", help="Rollout horizons in steps, comma-separated (e.g. 5,20,80).")]
Intervals = Annotated[str, typer.Option(
    "--k", help="Measurement-update intervals, comma-separated: whole numbers >= 1 or inf "
    "(e.g. 1,5,20,inf); every H x k pair is computed in one pass.")]
Mode = Annotated[str, typer.Option(
    "--mode", help="measured (logged odometry, measurements every k-th step) | policy "
    "(predicted pose drives the time-indexed pure pursuit; no measurements).")]
Warmup = Annotated[int, typer.Option("--warmup", help="First fork after this step.")]
Stride = Annotated[int, typer.Option("--stride", help="Steps between forks.")]


def _summary_table(rows, title: str) -> Table:
    t = Table(title=title, title_justify="left")
    for c in ("observer", "condition", "H", "k", "seeds", "forks"):
        t.add_column(c, justify="right" if c in ("H", "k", "seeds", "forks") else "left")
    for c in ("pos@H m", "pos mean(h) m", "head@H rad", "head mean(h) rad"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(r["observer"], r["condition"], str(r["H"]), r["k"], str(r["seeds"]),
                  str(r["n_forks"]), fmt(r["pos_m"]), fmt(r["posmean_m"]), fmt(r["head_rad"]),
                  fmt(r["headmean_rad"]))
    return t


def register(app: typer.Typer) -> None:
    @app.command()
    @cli_command
    def rollout(observers: Observers = "analytic", conditions: Conditions = "nominal",
                seeds: Seeds = 10, conditions_file: ConditionsFile = None,
                H: Horizons = "20", k: Intervals = "inf", mode: Mode = "measured",
                warmup: Warmup = 10, stride: Stride = 10, steps: Steps = 220,
                timing: Timing = "paper", controller: Controller = "pure_pursuit",
                force: Force = False, dry_run: DryRun = False, json: Json = False,
                quiet: Quiet = False) -> None:
        """H-step rollouts from forks of the replay: error at step H and its growth over h.

        Measured (logged odometry, logged measurements every k-th step) or policy-coupled (the prediction drives the time-indexed pure pursuit); see docs/rollouts.md.
        """
        from wmbench.cli.common import dry_statuses, print_dry, resolve_eval
        from wmbench.errors import WmbenchError
        from wmbench.observers import registry
        from wmbench.protocols.rollout import MODES
        from wmbench.runs import ensure_trajectories, trajectory_unit
        from wmbench.runs.base import load_needed
        from wmbench.runs.rollout import (
            ensure_rollout,
            parse_horizons,
            parse_intervals,
            rollout_scores,
            rollout_unit,
        )

        if mode not in MODES:
            raise WmbenchError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
        if stride < 1:
            raise WmbenchError(f"--stride must be >= 1, got {stride}")
        conds, seeds, ep = resolve_eval(conditions, conditions_file, seeds, steps, timing, controller)
        horizons = parse_horizons(H, ep.n_steps, warmup)
        intervals = parse_intervals(k)
        if mode == "policy" and intervals != [None]:
            raise WmbenchError("--mode policy delivers no measurements during the rollout: "
                               "use --k inf (the default)")
        grid = [(h, kk) for h in horizons for kk in intervals]
        store = get_store()
        specs = registry.resolve(observers, context=store)
        trajs = [trajectory_unit(c, seeds, ep) for c in conds]
        rep = RichReporter(quiet or json)
        if dry_run:
            units = [rollout_unit(s, t, H=h, k=kk, mode=mode, warmup=warmup, stride=stride)
                     for s in specs for t in trajs for h, kk in grid]
            return print_dry(dry_statuses(store, trajs, False) + dry_statuses(store, units, force), json)
        if mode == "policy" and ep.controller != "pure_pursuit_time":
            rep.note("note: policy rollouts drive the time-indexed pure pursuit; the paper also "
                     "generates the trajectories with it (--controller pure_pursuit_time)")
        load_needed(store, specs, [rollout_unit(s, t, H=h, k=kk, mode=mode, warmup=warmup,
                                                stride=stride)
                                   for s in specs for t in trajs for h, kk in grid], force)
        tst = ensure_trajectories(store, trajs, False, rep)
        if any(s.status == "computed" for s in tst):
            rep.note(f"simulated {sum(s.status == 'computed' for s in tst)} missing trajectory "
                     "log(s) first")
        st = ensure_rollout(store, specs, trajs, grid, mode, warmup, stride, force, rep)
        report_statuses(st, quiet or json)
        rows = rollout_scores(store, [s.unit for s in st])
        if json:
            return emit_json({"artifacts": statuses_json(st), "summary": rows})
        title = (f"{mode} rollouts ({seeds} seeds, forks from step {warmup} every {stride}, "
                 f"{ep.controller} logs, {ep.timing} timing)")
        stdout.print(_summary_table(rows, title))
        stdout.print("RMSE over forks and seeds at step H; mean(h): its mean over h = 1..H",
                     style="dim")
