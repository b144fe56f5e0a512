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
    parse_seeds,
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
    from wmbench.cli.rank_cmds import _make_commands
    from wmbench.config import load_conditions
    from wmbench.errors import WmbenchError
    from wmbench.observers import registry
    from wmbench.runs.execute import execute
    from wmbench.stats.catalog import FIXED, get_metric, parse_rollout
    from wmbench.stats.compare import metric_scores, paired_compare
    from wmbench.stats.rank import EVAL_KINDS, MissingInputs, RankOptions, rank_from_store

    one_output(json=json, csv=csv)

    def is_score(name: str) -> bool:
        return name in FIXED or parse_rollout(name) is not None

    scores_mode = is_score(a) and is_score(b)
    if is_score(a) != is_score(b):
        raise WmbenchError(f"compare two observers or two scores, not one of each ({a!r} is "
                           f"{'a score' if is_score(a) else 'not a score'}, {b!r} is "
                           f"{'a score' if is_score(b) else 'not a score'})")
    if a == b:
        raise WmbenchError(f"A and B are the same ({a!r})")
    if scores_mode and metric is not None:
        raise WmbenchError("--metric goes with two observers; two scores are compared by "
                           "their selection regret against --target")
    if warmup < 0 or stride < 1:
        raise WmbenchError("--warmup must be >= 0 and --stride >= 1")
    opts = RankOptions(boot=max(boot, 1), perm=max(perm, 1), boot_seed=boot_seed)  # validates
    conds = load_conditions(conditions_file).resolve(conditions)
    seed_set = parse_seeds(seeds)
    ep = api.episode(scenario, steps, timing, controller)
    store = get_store()
    rep = RichReporter(quiet or json or csv, warnings=not quiet)
    args = {"observers": f"{a},{b}" if not scores_mode else observers,
            "conditions": conditions, "seeds": seeds, "conditions_file": conditions_file,
            "scenario": scenario, "steps": steps, "timing": timing, "controller": controller,
            "warmup": warmup, "stride": stride}

    def compute_missing(units):
        execute(store, units, computable=EVAL_KINDS, executor=get_executor(), rep=rep,
                budget_bytes=get_budget(), store_hint=api.store_hint(store))

    cond_names = [c.name for c in conds]
    try:
        if scores_mode:
            specs = registry.resolve(observers, ep.scenario)
            if len(specs) < 2:
                raise WmbenchError("comparing scores needs at least two --observers to pick "
                                   "from")
            tgt = get_metric(target)
            run = rank_from_store(store, [get_metric(a), get_metric(b)], tgt, specs, conds,
                                  seed_set, ep, RankOptions(compare=b, boot=opts.boot,
                                                            perm=opts.perm,
                                                            boot_seed=boot_seed),
                                  warmup, stride, compute_missing if compute else None)
            detail = run.result.per_condition.to_pylist()
            by = {(r["metric"], r["condition"]): r for r in detail}
            va = [by[(a, c)]["regret"] for c in cond_names]
            vb = [by[(b, c)]["regret"] for c in cond_names]
            picks = {c: (by[(a, c)]["chosen"], by[(b, c)]["chosen"], by[(a, c)]["oracle"])
                     for c in cond_names}
            what, unit = f"selection regret in {tgt.name}", tgt.unit
        else:
            m = get_metric(metric or "closedloop_ct")
            specs = registry.resolve(f"{a},{b}", ep.scenario)
            if len(specs) != 2:
                raise WmbenchError(f"A and B must be one observer each ({a!r} and {b!r} give "
                                   f"{len(specs)}: {', '.join(s.name for s in specs)})")
            got = metric_scores(store, m, specs, conds, seed_set, ep, warmup, stride,
                                compute_missing if compute else None)
            na, nb = specs[0].name, specs[1].name
            va = [got.get((na, c), (None, 0))[0] for c in cond_names]
            vb = [got.get((nb, c), (None, 0))[0] for c in cond_names]
            picks = None
            what, unit = m.name, m.unit
    except MissingInputs as e:
        raise WmbenchError(f"{e}; make them with: " + " ; ".join(_make_commands(e.missing, args))
                           + " (or rerun compare with --compute)") from None
    res = paired_compare([float("nan") if v is None else v for v in va],
                         [float("nan") if v is None else v for v in vb], cond_names,
                         a=a, b=b, boot=boot, perm=perm, boot_seed=boot_seed)
    rows = res.per_condition()
    if picks is not None:
        for r in rows:
            r["a_pick"], r["b_pick"], r["oracle"] = picks[r["condition"]]
    if json:
        return emit_json({"a": a, "b": b, "kind": "scores" if scores_mode else "observers",
                          "compared": what, "unit": unit, "seeds": len(seed_set),
                          "summary": res.summary(), "per_condition": rows,
                          "options": {"boot": boot, "perm": perm, "boot_seed": boot_seed,
                                      "observers": [s.name for s in specs],
                                      "conditions": cond_names}})
    if csv:
        cols = ["condition", "a", "b", "diff"] + (["a_pick", "b_pick", "oracle"]
                                                  if picks is not None else [])
        return emit_records_csv(rows, cols)
    if quiet:
        return
    t = Table(title=escape(f"{a} - {b}: {what} ({unit}), {len(cond_names)} conditions, "
                           f"{seeds_title(seed_set)}, {ep.scenario.name}, {ep.controller}, "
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
