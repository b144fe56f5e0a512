"""train, models: the learned zoo through the planner (torch is imported only to train)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from wmbench import environment
from wmbench.cli.common import (
    STYLE,
    Csv,
    DryRun,
    Force,
    Json,
    Quiet,
    RichReporter,
    Scenario,
    cli_command,
    complete_model_names,
    emit_json,
    emit_records_csv,
    escape,
    fmt,
    get_executor,
    get_store,
    one_output,
    opts,
    print_plan,
    stderr,
    stdout,
)
from wmbench.errors import WmbenchError

ModelsFile = Annotated[Path | None, typer.Option(
    "--models-file", help="A models TOML of your own (default: $WMBENCH_MODELS, else "
    "models.toml of $WMBENCH_CONFIGS, ./configs or the package's defaults).")]
MODEL_CSV = ("model", "key", "status", "arch", "anchor", "curriculum", "seed", "best_epoch",
             "epochs", "best_is_last", "init_val_loss", "best_val_loss", "wall_s",
             "stack_size", "stack_wall_s", "weights_sha256", "train_dataset", "val_dataset")
LAST_NOTE = ("⚑: the best validation loss came at the last epoch (the model may still be "
             "improving when training stops)")


def _entries(zoo, model: str | None, zoo_group: str | None, curriculum: str | None,
             seed: int | None, scenario=None):
    if (model is None) == (zoo_group is None):
        raise WmbenchError("give exactly one of --model NAME or --zoo GROUP "
                           f"(groups: {', '.join(zoo.groups)})")
    if zoo_group is not None:
        if curriculum is not None or seed is not None:
            raise WmbenchError("--curriculum and --seed go with --model, not --zoo")
        if zoo_group not in zoo.groups:
            raise WmbenchError(f"unknown model group {zoo_group!r}; known: "
                               f"{', '.join(zoo.groups)}")
        return zoo.resolve(zoo_group, scenario)
    items = [s.strip() for s in model.split(",") if s.strip()]
    if not items:
        raise WmbenchError("no models given")
    out = {}
    for item in items:
        for n in zoo.expand(item):
            e = zoo.entry(n, curriculum=curriculum, seed=seed, scenario=scenario)
            out.setdefault(e.name, e)
    return list(out.values())


def model_rows(store, units, statuses) -> list[dict]:
    """One row per checkpoint unit: the model, its key, status and training summary (with
    its validation curve, ``val_loss`` per epoch, and whether the best epoch is the last)."""
    from wmbench import api

    hist = api.train_histories([u for u, s in zip(units, statuses, strict=True)
                                if s in ("cached", "computed")], store=store)
    rows = []
    for u, s in zip(units, statuses, strict=True):
        e = u.entry
        man = store.manifest("checkpoint", u.key) if s in ("cached", "computed") else {}
        h = hist.get(u.key)
        rows.append({"model": e.name, "key": u.key, "status": s, "arch": e.arch.arch,
                     "anchor": e.arch.anchor, "curriculum": e.curriculum.name, "seed": e.seed,
                     "best_epoch": man.get("best_epoch"),
                     "epochs": None if h is None else h.epochs,
                     "best_is_last": None if h is None else h.best_is_last,
                     "val_loss": None if h is None else list(h.val_loss),
                     "init_val_loss": man.get("init_val_loss"),
                     "best_val_loss": man.get("best_val_loss"), "wall_s": man.get("wall_s"),
                     **_stack(man),
                     "weights_sha256": man.get("weights_sha256"),
                     "train_dataset": u.inputs["train"], "val_dataset": u.inputs["val"]})
    return rows


def _stack(man: dict) -> dict:
    """How a checkpoint was trained: alone or in a stack of models trained together
    (wmbench.learned.train.train_stack: one batched loop), and that stack's wall seconds
    (each stacked model's ``wall_s`` is its share, the stack's over its size)."""
    stack = man.get("trained_with")
    n = len(stack) if isinstance(stack, list) and stack else (1 if man else None)
    wall = man.get("wall_s")
    return {"stack_size": n, "stack_wall_s": None if wall is None or n is None else
            round(wall * n, 3)}


def _print_table(rows: list[dict], title: str) -> None:
    from wmbench.cli.fit import Column, print_fitted

    columns = [Column("model", "left", key=True), Column("curriculum", "left"),
               Column("seed"), Column("key", "left"), Column("status", "left"),
               Column("best epoch"), Column("init val"), Column("best val"),
               Column("s (share)"), Column("stack", "left")]
    print_fitted(escape(title), columns, [
        [escape(r["model"]), r["curriculum"], str(r["seed"]), r["key"],
         f"[{STYLE.get(r['status'], '')}]{r['status']}[/]", best_epoch(r),
         fmt(r["init_val_loss"], 5), fmt(r["best_val_loss"], 5), fmt(r["wall_s"], 1),
         "-" if not r.get("stack_size") else "alone" if r["stack_size"] == 1 else
         f"{r['stack_size']} models, {fmt(r['stack_wall_s'], 1)} s"] for r in rows])


def best_epoch(r: dict) -> str:
    """'27/32', or '32/32 ⚑' when the best epoch is the last; '-' untrained."""
    if r.get("best_epoch") is None:
        return "-"
    of = f"/{r['epochs']}" if r.get("epochs") is not None else ""
    return f"{r['best_epoch']}{of}" + (" ⚑" if r.get("best_is_last") else "")


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


@cli_command
def train(
    model: Annotated[str | None, typer.Option(
        "--model", help="Model name(s) or group(s), comma-separated, e.g. gru_ekf, "
        "gru_ekf+lb@1 (see `wmbench models`).", autocompletion=complete_model_names)] = None,
    zoo_group: Annotated[str | None, typer.Option(
        "--zoo", help="Train a whole group of the models file, e.g. paper.")] = None,
    curriculum: Annotated[str | None, typer.Option(
        "--curriculum", help="Training curriculum for --model (e.g. longblackout-300).")
    ] = None,
    seed: Annotated[int | None, typer.Option(
        "--seed", help="Training seed for --model (default 0).")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Parallel training processes (default: the global --jobs, else "
        "min(2, cores)).")] = None,
    policy: Annotated[str | None, typer.Option(
        "--policy", help="Train behaviour-cloned policies instead ([policy.NAME] of the "
        "models file, e.g. bc), comma-separated; then `--controller NAME` drives with one."
    )] = None,
    models_file: ModelsFile = None, scenario: Scenario = None,
    force: Force = False, dry_run: DryRun = False, json: Json = False, csv: Csv = False,
    quiet: Quiet = False,
) -> None:
    """Train learned residual observers (or, with --policy, behaviour-cloned controllers)
    in a scenario (cached by checkpoint key)."""
    from wmbench import api
    from wmbench.learned.zoo import load_zoo
    from wmbench.runs.execute import make_executor

    one_output(json=json, csv=csv)
    if policy is not None:
        if model is not None or zoo_group is not None or curriculum is not None \
                or seed is not None:
            raise WmbenchError("--policy trains policies only: leave out --model, --zoo, "
                               "--curriculum and --seed")
        return _train_policy(policy, scenario, models_file, force, dry_run, json, csv, quiet)
    zoo = load_zoo(models_file)
    entries = _entries(zoo, model, zoo_group, curriculum, seed, api.load(scenario))
    if workers is not None and not 1 <= workers <= 64:
        raise WmbenchError(f"--workers must be in 1..64, got {workers}")
    store = get_store()
    if workers is not None:
        executor = make_executor(workers)
    elif opts().jobs is not None or opts().scheduler or environment.get(environment.SCHEDULER):
        executor = get_executor()
    else:
        executor = make_executor(default_workers())
    res = api.train(entries, store=store, force=force, dry_run=dry_run, executor=executor,
                    reporter=RichReporter(quiet or json or csv, warnings=not quiet))
    if dry_run:
        print_plan(res.plan, json, quiet)
        if not (json or quiet):
            n = sum(s.status != "cached" for s in res.plan.steps if s.unit.kind == "checkpoint")
            stdout.print(f"{n} model(s) would be trained, {len(res.units) - n} are cached.")
        return
    rows = model_rows(store, res.units, res.status)
    if json:
        return emit_json({"models": rows, "wall_s": round(res.wall_s, 3)})
    if csv:
        return emit_records_csv(rows, MODEL_CSV)
    if not quiet:
        _print_table(rows, f"checkpoints in {store.root}")
        if any((r.get("stack_size") or 0) > 1 for r in rows):
            stdout.print("stack: models trained together in one batched loop; s (share): "
                         "the stack's wall seconds over the models in it", style="dim",
                         highlight=False)
        if any(r.get("best_is_last") for r in rows):
            stdout.print(LAST_NOTE, style="dim", highlight=False)
        stderr.print(f"{res.n_cached} cached (cache hit), {res.n_computed} trained "
                     f"in {res.wall_s:.1f} s", highlight=False)


POLICY_CSV = ("policy", "scenario", "key", "status", "expert", "samples", "epochs",
              "final_loss", "wall_s", "weights_sha256")


def _train_policy(names: str, scenario, models_file, force: bool, dry_run: bool, json: bool,
                  csv: bool, quiet: bool) -> None:
    from wmbench import api

    store = get_store()
    res = api.train_policy(names, scenario=scenario, models_file=models_file, store=store,
                           force=force,
                           dry_run=dry_run, executor=get_executor(),
                           reporter=RichReporter(quiet or json or csv, warnings=not quiet))
    if dry_run:
        return print_plan(res.plan, json, quiet)
    rows = []
    for u, s in zip(res.units, res.status, strict=True):
        man = store.manifest("policy", u.key)
        rows.append({"policy": u.entry.name, "scenario": u.entry.scenario.name, "key": u.key,
                     "status": s, "expert": u.entry.expert, "samples": man.get("samples"),
                     "epochs": u.entry.epochs, "final_loss": man.get("final_loss"),
                     "wall_s": man.get("wall_s"), "weights_sha256": man.get("weights_sha256")})
    if json:
        return emit_json({"policies": rows, "wall_s": round(res.wall_s, 3)})
    if csv:
        return emit_records_csv(rows, POLICY_CSV)
    if not quiet:
        from wmbench.cli.fit import Column, print_fitted

        print_fitted(escape(f"policies in {store.root}"), [
            Column("policy", "left", key=True), Column("scenario", "left"),
            Column("key", "left"), Column("status", "left"), Column("expert", "left"),
            Column("samples"), Column("final loss")], [
            [escape(r["policy"]), escape(r["scenario"]), r["key"],
             f"[{STYLE.get(r['status'], '')}]{r['status']}[/]", r["expert"],
             str(r["samples"]), fmt(r["final_loss"], 5)] for r in rows])
        stderr.print(f"{res.n_cached} cached (cache hit), {res.n_computed} trained "
                     f"in {res.wall_s:.1f} s", highlight=False)


@cli_command
def models(
    zoo_group: Annotated[str | None, typer.Option(
        "--zoo", help="Only this group (default: every listed name).")] = None,
    models_file: ModelsFile = None, scenario: Scenario = None, json: Json = False,
    csv: Csv = False,
) -> None:
    """List the model zoo, its groups, and which checkpoints the store holds (trained in the
    scenario)."""
    from wmbench import api
    from wmbench.learned.zoo import load_zoo, models_config
    from wmbench.runs.base import dedupe
    from wmbench.runs.kinds.learned import CheckpointUnit
    from wmbench.runs.plan import plan

    one_output(json=json, csv=csv)
    used = models_config(models_file)
    zoo = load_zoo(used.path)
    if zoo_group is not None and zoo_group not in zoo.groups:
        raise WmbenchError(f"unknown model group {zoo_group!r}; known: "
                           f"{', '.join(zoo.groups)}")
    sc = api.load(scenario)
    entries = zoo.resolve(zoo_group, sc) if zoo_group else [zoo.entry(n, scenario=sc)
                                                             for n in zoo.names()]
    store = get_store()
    units = dedupe(CheckpointUnit(e) for e in entries)
    by = plan(store, units, computable=()).by_key()
    status = ["trained" if by[u.key].status == "cached" else "missing" for u in units]
    rows = model_rows(store, units, ["cached" if s == "trained" else s for s in status])
    for r, s, u in zip(rows, status, units, strict=True):
        r["status"] = s
        r["train_command"] = u.command()
        r["scenario"] = u.entry.scenario.name
    if json:
        return emit_json({"models": rows, "groups": zoo.groups, "source": zoo.source,
                          "models_file": used.to_json()})
    if csv:
        return emit_records_csv(rows, (*MODEL_CSV, "scenario", "train_command"))
    from wmbench.cli.fit import Column, print_fitted

    print_fitted(escape(f"models of {zoo.source} (store {store.root})"), [
        Column("model", "left", key=True), Column("arch", "left"), Column("anchor", "left"),
        Column("curriculum", "left"), Column("seed"), Column("key", "left"),
        Column("checkpoint", "left"), Column("best epoch"), Column("best val")], [
        [escape(r["model"]), r["arch"], r["anchor"], r["curriculum"], str(r["seed"]), r["key"],
         f"[{'green' if r['status'] == 'trained' else 'yellow'}]{r['status']}[/]",
         best_epoch(r), fmt(r["best_val_loss"], 5)] for r in rows])
    last = [r["model"] for r in rows if r.get("best_is_last")]
    if last:
        stdout.print(f"{len(last)} of {sum(r['status'] == 'trained' for r in rows)} trained "
                     f"models: {LAST_NOTE}; `--json` has every validation curve",
                     highlight=False)
    stdout.print("groups: " + "; ".join(f"{g} ({len(zoo.resolve(g))})" for g in zoo.groups),
                 highlight=False)
    missing = [r for r in rows if r["status"] == "missing"]
    if missing:
        stdout.print(f"{len(missing)} missing; e.g. `{missing[0]['train_command']}`",
                     highlight=False)
    stderr.print(f"models file: {escape(used.describe())}", style="dim", highlight=False,
                 soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command()(train)
    app.command()(models)
