"""rollout: H-step rollouts from forks of the replay (measured k-interval or policy-coupled)."""

from __future__ import annotations

from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    ControllerChoice,
    Csv,
    DryRun,
    Force,
    Full,
    Json,
    ModeChoice,
    Observers,
    Quiet,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    complete_controllers,
    emit_json,
    emit_records_csv,
    escape,
    eval_options,
    fmt,
    one_output,
    parse_seeds,
    print_plan,
    report_statuses,
    run_kwargs,
    seeds_title,
    statuses_json,
    stdout,
)

Controller = Annotated[ControllerChoice | None, typer.Option(
    "--controller", help="Controller of the logged trajectories (default: the scenario's; "
    "the paper's policy comparison uses pure_pursuit_time).",
    autocompletion=complete_controllers)]
Horizons = Annotated[str, typer.Option(
    "--H", help="Rollout horizons in steps, comma-separated (e.g. 5,20,80).")]
Intervals = Annotated[str, typer.Option(
    "--k", help="Measurement-update intervals, comma-separated: whole numbers >= 1 or inf "
    "(e.g. 1,5,20,inf); every H x k pair is computed in one pass; k > H is the same as inf.")]
Mode = Annotated[ModeChoice, typer.Option(
    "--mode", help="measured (logged odometry, measurements every k-th step) | policy "
    "(predicted pose drives the time-indexed pure pursuit; the plant copy is measured every "
    "k-th step, none with k = inf).")]
Warmup = Annotated[int, typer.Option("--warmup", help="First fork after this step.")]
Stride = Annotated[int, typer.Option("--stride", help="Steps between forks.")]


CSV_COLS = ("observer", "condition", "mode", "H", "k", "seeds", "n_forks", "pos_m",
            "pos_ci95_m", "pospool_m", "posmean_m", "head_rad", "head_ci95_rad", "headpool_rad",
            "headmean_rad")


def _pm(mean: float | None, ci: float | None):
    from wmbench.cli.fit import Pair

    if mean is None:
        return "-"
    return Pair(fmt(mean), f"±{fmt(ci)}") if ci is not None else fmt(mean)


def _pivot_rows(rows) -> tuple[list, list[list]]:
    """Observers x (H, k): pos@H averaged over the conditions, with the half-width of that
    average (the conditions' half-widths combined as independent: sqrt(sum h^2) / C)."""
    from wmbench.vocabulary import k_sort_key

    cells = sorted(dict.fromkeys((r["H"], r["k"]) for r in rows),
                   key=lambda c: (c[0], k_sort_key(c[1])))
    observers = list(dict.fromkeys(r["observer"] for r in rows))
    vals: dict[tuple, list[tuple[float, float | None]]] = {}
    for r in rows:
        if r["pos_m"] is not None:
            vals.setdefault((r["observer"], r["H"], r["k"]), []).append(
                (r["pos_m"], r.get("pos_ci95_m")))
    out = []
    for o in observers:
        line: list = [escape(o)]
        for H, k in cells:
            v = vals.get((o, H, k))
            if not v:
                line.append("-")
                continue
            mean = sum(m for m, _ in v) / len(v)
            ci = None if any(c is None for _, c in v) else \
                (sum(c * c for _, c in v) ** 0.5) / len(v)  # type: ignore[operator]
            line.append(_pm(mean, ci))
        out.append(line)
    return cells, out


def _print_pivot(rows, title: str) -> None:
    from wmbench.cli.fit import Column, print_fitted

    cells, out = _pivot_rows(rows)
    print_fitted(escape(title), [Column("observer", "left", key=True),
                                 *[Column(f"H={H}\nk={k}") for H, k in cells]], out)


def _print_summary(rows, title: str) -> None:
    from wmbench.cli.fit import Column, print_fitted
    from wmbench.vocabulary import k_sort_key

    # never cut an observer name (a ~SCENARIO suffix tells where a model was trained)
    columns = [Column("observer", "left", key=True), Column("condition", "left", key=True),
               Column("H", key=True), Column("k", key=True), Column("seeds"), Column("forks"),
               Column("pos@H m"), Column("pooled m"), Column("pos mean(h) m"),
               Column("head@H rad"), Column("head mean(h) rad")]
    order = {o: i for i, o in enumerate(dict.fromkeys(r["observer"] for r in rows))}
    cond = {c: i for i, c in enumerate(dict.fromkeys(r["condition"] for r in rows))}
    rows = sorted(rows, key=lambda r: (order[r["observer"]], cond[r["condition"]], r["H"],
                                       k_sort_key(r["k"])))
    print_fitted(escape(title), columns, [
        [escape(r["observer"]), escape(r["condition"]), str(r["H"]), r["k"], str(r["seeds"]),
         str(r["n_forks"]), _pm(r["pos_m"], r.get("pos_ci95_m")), fmt(r["pospool_m"]),
         fmt(r["posmean_m"]), _pm(r["head_rad"], r.get("head_ci95_rad")),
         fmt(r["headmean_rad"])] for r in rows])


@cli_command
def rollout(observers: Observers = "analytic", conditions: Conditions = "nominal",
            seeds: Seeds = "10", conditions_file: ConditionsFile = None,
            H: Horizons = "20", k: Intervals = "inf", mode: Mode = "measured",
            warmup: Warmup = 10, stride: Stride = 10, scenario: Scenario = None,
            steps: Steps = None, timing: Timing = "paper", controller: Controller = None,
            force: Force = False, dry_run: DryRun = False, json: Json = False,
            csv: Csv = False, full: Full = False, quiet: Quiet = False) -> None:
    """H-step rollouts from forks of the replay: error at step H and its growth over h.

    Measured (logged odometry, logged measurements every k-th step) or policy-coupled (the
    prediction drives the time-indexed pure pursuit; measurements of the plant copy every
    k-th step); see docs/rollouts.md.
    """
    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.runs.requests import grid, parse_horizons, parse_intervals
    from wmbench.vocabulary import MODES

    one_output(json=json, csv=csv)
    seed_set = parse_seeds(seeds)
    if mode not in MODES:
        raise WmbenchError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
    if stride < 1:
        raise WmbenchError(f"--stride must be >= 1, got {stride}")
    ep = eval_options(steps, timing, controller, scenario)
    horizons = parse_horizons(H, ep.n_steps, warmup)
    intervals = parse_intervals(k)
    kw = run_kwargs(quiet, json or csv)
    if mode == "policy" and ep.builtin_controller and ep.controller != "pure_pursuit_time" \
            and not dry_run:
        kw["reporter"].note("note: policy rollouts drive the time-indexed pure pursuit; the "
                            "paper also generates the trajectories with it (--controller "
                            "pure_pursuit_time)")
    res = api.rollout(observers, conditions, seed_set, grid=grid(horizons, intervals), mode=mode,
                      warmup=warmup, stride=stride, episode=ep, conditions_file=conditions_file,
                      force=force, dry_run=dry_run, **kw)
    if dry_run:
        return print_plan(res.plan, json, quiet)
    report_statuses(res, quiet or json or csv)
    if json:
        return emit_json({"artifacts": statuses_json(res), "summary": res.rows})
    if csv:
        return emit_records_csv(res.rows, CSV_COLS)
    if quiet:
        return
    title = (f"{mode} rollouts ({seeds_title(seed_set)}, forks from step {warmup} every "
             f"{stride}, {ep.scenario.name}, {ep.controller_name} logs, {ep.timing} timing)")
    if not full:
        n_cond = len({r["condition"] for r in res.rows})
        where = f"mean over {n_cond} conditions" if n_cond > 1 else next(
            (r["condition"] for r in res.rows), "")
        _print_pivot(res.rows, f"{title}: pos@H m, {where}")
        stdout.print("pos@H: each seed's RMSE over its forks at step H, mean over seeds (the "
                     "paper's score)" + (", then over conditions" if n_cond > 1 else "")
                     + " ± its 95% Student-t half-width over seeds"
                     + (" (the conditions' combined as independent)" if n_cond > 1 else "")
                     + f"; --full for the {len(res.rows)}-row table per condition (pooled, "
                     "mean over h, heading), --json for every number and the growth curves",
                     style="dim")
        return
    _print_summary(res.rows, title)
    stdout.print("@H: each seed's RMSE over its forks at step H, mean over seeds (the paper's "
                 "score) ± its 95% Student-t half-width over seeds; pooled: the RMSE over all forks and seeds; mean(h): the pooled RMSE "
                 "averaged over h = 1..H", style="dim")


def register(app: typer.Typer) -> None:
    app.command()(rollout)
