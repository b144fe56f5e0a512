"""compare: paired per-condition differences of two observers (or two offline scores)."""

from __future__ import annotations

from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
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
    escape,
    fmt,
    get_budget,
    get_executor,
    get_store,
    one_output,
    seeds_title,
    stdout,
)
from wmbench.cli.rank_cmds import Controller

Name = Annotated[str, typer.Argument(
    help="An observer name, or an offline score (see `wmbench rank --list-metrics`); A and B "
    "are both observers or both scores.")]


def _fmt_p(p: float | None) -> str:
    return "-" if p is None else f"{p:.4f}"


@cli_command
def compare(
    a: Name, b: Name,
    metric: Annotated[str | None, typer.Option(
        "--metric", "-m", help="Two observers: the score compared, per condition (default "
        "closedloop_ct).", autocompletion=complete_metrics)] = None,
    target: Annotated[str, typer.Option(
        "--target", "-t", help="Two scores: the closed-loop score whose selection regret is "
        "compared.", autocompletion=complete_metrics)] = "closedloop_ct",
    observers: Observers = "core", conditions: Conditions = "sweep24",
    seeds: Seeds = "10", conditions_file: ConditionsFile = None,
    scenario: Scenario = None, steps: Steps = None, timing: Timing = "paper",
    controller: Controller = None,
    warmup: Annotated[int, typer.Option("--warmup", help="Rollout scores: first fork after "
                                        "this step.")] = 10,
    stride: Annotated[int, typer.Option("--stride", help="Rollout scores: steps between "
                                        "forks.")] = 10,
    boot: Annotated[int, typer.Option("--boot", help="Paired bootstrap resamples of the "
                                      "conditions.")] = 10_000,
    perm: Annotated[int, typer.Option("--perm", help="Sign-flip resamples.")] = 10_000,
    boot_seed: Annotated[int, typer.Option("--boot-seed", help="Seed of every resample "
                                           "(numpy default_rng, as rank).")] = 0,
    compute: Annotated[bool, typer.Option(
        "--compute", help="Compute missing input artifacts instead of stopping.")] = False,
    json: Json = False, csv: Csv = False, quiet: Quiet = False,
) -> None:
    """Is A better than B? Paired differences per condition, bootstrap interval, sign-flip p.

    A - B per condition, their mean with a paired bootstrap interval over conditions and a
    two-sided sign-flip p-value.

    Two observers: their scores on --metric per condition (e.g. `compare ekf dr --metric
    closedloop_ct`). Two offline scores: the closed-loop regret of the observer each picks
    among --observers, per condition (`compare replay_pos rollout_pos_H20_kinf`; the numbers
    of `rank --compare`). Lower is better for every score. See docs/statistics.md.
    """
    from rich.table import Table

    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.runs.plan import MissingInputs

    one_output(json=json, csv=csv)
    store = get_store()
    ep = api.episode(scenario, steps, timing, controller, store=get_store())
    rep = RichReporter(quiet or json or csv, warnings=not quiet)
    try:
        got = api.compare(a, b, metric=metric, target=target, observers=observers,
                          conds=conditions, seeds=seeds, episode=ep, warmup=warmup,
                          stride=stride, boot=boot, perm=perm, boot_seed=boot_seed,
                          compute=compute, conditions_file=conditions_file, store=store,
                          executor=get_executor(), reporter=rep, budget=get_budget())
    except MissingInputs as e:
        raise WmbenchError(f"{e} (or rerun compare with --compute)") from None
    res, rows, picks = got.comparison, got.per_condition(), got.picks
    scores_mode, what, unit = got.kind == "scores", got.compared, got.unit
    cond_names, seed_set = got.conditions, got.seeds
    if json:
        return emit_json({"a": a, "b": b, "kind": "scores" if scores_mode else "observers",
                          "compared": what, "unit": unit, "seeds": len(seed_set),
                          "summary": res.summary(), "per_condition": rows,
                          "options": {"boot": boot, "perm": perm, "boot_seed": boot_seed,
                                      "observers": got.observers,
                                      "conditions": cond_names}})
    if csv:
        cols = ["condition", "a", "b", "diff"] + (["a_pick", "b_pick", "oracle"]
                                                  if picks is not None else [])
        return emit_records_csv(rows, cols)
    if quiet:
        return
    t = Table(title=escape(f"{a} - {b}: {what} ({unit}), {len(cond_names)} conditions, "
                           f"{seeds_title(seed_set)}, {ep.scenario.name}, {ep.controller_name}, "
                           f"{ep.timing} timing"), title_justify="left")
    t.add_column("condition")
    if picks is not None:
        t.add_column(f"{a}\npick", overflow="fold")
    t.add_column(a, justify="right", overflow="fold")
    if picks is not None:
        t.add_column(f"{b}\npick", overflow="fold")
    t.add_column(b, justify="right", overflow="fold")
    t.add_column(f"{a} - {b}", justify="right")
    for r in rows:
        cells = [escape(r["condition"])]
        if picks is not None:
            cells.append(escape(r["a_pick"]))
        cells.append(fmt(r["a"], 4))
        if picks is not None:
            cells.append(escape(r["b_pick"]))
        cells += [fmt(r["b"], 4), fmt(r["diff"], 4)]
        t.add_row(*cells)
    stdout.print(t)
    s = res.summary()
    interval = ("no interval (--boot 0)" if s["lo"] is None else
                f"95% paired bootstrap interval {fmt(s['lo'], 4)} to {fmt(s['hi'], 4)}"
                + (" (one condition: no spread to resample)" if len(rows) == 1 else ""))
    stdout.print(f"mean {a} - {b} = {fmt(s['mean_diff'], 4)} {unit}, {interval}; sign-flip "
                 f"p = {_fmt_p(s['p_signflip'])}; {a} lower in {s['n_a_lower']}, {b} lower "
                 f"in {s['n_b_lower']} of {s['n_conditions']} conditions", highlight=False)
    stdout.print(f"lower is better; bootstrap: {boot} resamples of the conditions, sign flip: "
                 f"{perm} (two-sided, +1 corrected), both seeded by --boot-seed "
                 f"{boot_seed} as in `wmbench rank --compare`", style="dim", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(compare)
