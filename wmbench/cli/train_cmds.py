"""train, models: thin wrappers over wmbench.learned (torch is imported inside commands)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from wmbench.cli.common import (
    DryRun,
    Force,
    Json,
    Quiet,
    RichReporter,
    cli_command,
    emit_json,
    fmt,
    get_store,
    stderr,
    stdout,
)
from wmbench.errors import WmbenchError

ModelsFile = Annotated[Path | None, typer.Option(
    "--models-file", help="A models TOML of your own (default $WMBENCH_MODELS or "
    "configs/models.toml).")]


class RichTrainReporter(RichReporter):
    """Dataset progress bars, then one line per model: epoch bar and train/val loss."""

    def __init__(self, quiet: bool):
        super().__init__(quiet)
        self._bar: Progress | None = None
        self._tasks: dict[str, int] = {}

    def started(self, names: list[str], epochs: int) -> None:
        if self.quiet:
            return
        self._bar = Progress(TextColumn("{task.description:<18}"), BarColumn(bar_width=24),
                             TextColumn("epoch {task.completed:>2}/{task.total}"),
                             TextColumn("{task.fields[losses]}"), TimeElapsedColumn(),
                             console=stderr, transient=True)
        self._bar.start()
        self._tasks = {n: self._bar.add_task(n, total=epochs, losses="") for n in names}

    def epoch(self, name, epoch, epochs, train_loss, val_loss, best) -> None:
        if self._bar is None or name not in self._tasks:
            return
        self._bar.update(self._tasks[name], completed=epoch,
                         losses=f"train {train_loss:.5f}  val {val_loss:.5f}"
                                + ("  [green]best[/]" if best else ""))

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


def _entries(zoo, model: str | None, zoo_group: str | None, curriculum: str | None,
             seed: int | None):
    if (model is None) == (zoo_group is None):
        raise WmbenchError("give exactly one of --model NAME or --zoo GROUP "
                           f"(groups: {', '.join(zoo.groups)})")
    if zoo_group is not None:
        if curriculum is not None or seed is not None:
            raise WmbenchError("--curriculum and --seed go with --model, not --zoo")
        if zoo_group not in zoo.groups:
            raise WmbenchError(f"unknown model group {zoo_group!r}; known: "
                               f"{', '.join(zoo.groups)}")
        return zoo.resolve(zoo_group)
    items = [s.strip() for s in model.split(",") if s.strip()]
    if not items:
        raise WmbenchError("no models given")
    out = {}
    for item in items:
        for n in zoo.expand(item):
            e = zoo.entry(n, curriculum=curriculum, seed=seed)
            out.setdefault(e.name, e)
    return list(out.values())


def _status_rows(statuses) -> list[dict]:
    return [{"model": s.job.name, "key": s.job.key, "status": s.status,
             "arch": s.job.entry.arch.arch, "anchor": s.job.entry.arch.anchor,
             "curriculum": s.job.entry.curriculum.name, "seed": s.job.entry.seed,
             "best_epoch": s.best_epoch, "init_val_loss": s.init_val, "best_val_loss": s.best_val,
             "wall_s": s.wall_s, "train_dataset": s.job.train.key, "val_dataset": s.job.val.key}
            for s in statuses]


def _table(rows: list[dict], title: str) -> Table:
    t = Table(title=title, title_justify="left")
    for c, j in (("model", "left"), ("curriculum", "left"), ("seed", "right"), ("key", "left"),
                 ("status", "left"), ("best epoch", "right"), ("init val", "right"),
                 ("best val", "right"), ("s", "right")):
        t.add_column(c, justify=j)
    for r in rows:
        style = {"cached": "green", "computed": "cyan", "missing": "yellow"}.get(r["status"], "")
        t.add_row(r["model"], r["curriculum"], str(r["seed"]), r["key"],
                  f"[{style}]{r['status']}[/]", fmt(r["best_epoch"]),
                  fmt(r["init_val_loss"], 5), fmt(r["best_val_loss"], 5), fmt(r["wall_s"], 1))
    return t


def register(app: typer.Typer) -> None:
    @app.command()
    @cli_command
    def train(
        model: Annotated[str | None, typer.Option(
            "--model", "-m", help="Model name(s) or group(s), comma-separated, e.g. gru_ekf, "
            "gru_ekf+lb@1 (see `wmbench models`).")] = None,
        zoo_group: Annotated[str | None, typer.Option(
            "--zoo", help="Train a whole group of configs/models.toml, e.g. paper.")] = None,
        curriculum: Annotated[str | None, typer.Option(
            "--curriculum", help="Training curriculum for --model (e.g. longblackout-300).")
        ] = None,
        seed: Annotated[int | None, typer.Option(
            "--seed", help="Training seed for --model (default 0).")] = None,
        workers: Annotated[int | None, typer.Option(
            "--workers", help="Parallel training processes (default: min(2, cores)).")] = None,
        models_file: ModelsFile = None,
        force: Force = False, dry_run: DryRun = False, json: Json = False, quiet: Quiet = False,
    ) -> None:
        """Train learned residual observers (cached by checkpoint key)."""
        from wmbench.learned.zoo import load_zoo

        zoo = load_zoo(models_file)
        entries = _entries(zoo, model, zoo_group, curriculum, seed)
        if workers is not None and not 1 <= workers <= 64:
            raise WmbenchError(f"--workers must be in 1..64, got {workers}")
        store = get_store()
        if dry_run:
            return _dry_run(store, entries, force, json)
        from wmbench.learned.train import train_models

        rep = RichTrainReporter(quiet or json)
        t0 = time.perf_counter()
        try:
            statuses = train_models(store, entries, force, workers, rep)
        finally:
            rep.stop()
        wall = time.perf_counter() - t0
        order = {e.name: i for i, e in enumerate(entries)}
        statuses.sort(key=lambda s: order.get(s.job.name, len(order)))
        rows = _status_rows(statuses)
        n_new = sum(s.status == "computed" for s in statuses)
        if json:
            return emit_json({"models": rows, "wall_s": round(wall, 3)})
        if not quiet:
            stdout.print(_table(rows, f"checkpoints in {store.root}"))
            stderr.print(f"{len(rows) - n_new} cached (cache hit), {n_new} trained "
                         f"in {wall:.1f} s", highlight=False)

    @app.command()
    @cli_command
    def models(
        zoo_group: Annotated[str | None, typer.Option(
            "--zoo", help="Only this group (default: every listed name).")] = None,
        models_file: ModelsFile = None, json: Json = False,
    ) -> None:
        """List the model zoo, its groups, and which checkpoints the store holds."""
        from wmbench.learned.train import cached_status, checkpoint_present, make_job
        from wmbench.learned.zoo import load_zoo

        zoo = load_zoo(models_file)
        if zoo_group is not None and zoo_group not in zoo.groups:
            raise WmbenchError(f"unknown model group {zoo_group!r}; known: "
                               f"{', '.join(zoo.groups)}")
        entries = zoo.resolve(zoo_group) if zoo_group else [zoo.entry(n) for n in zoo.names()]
        store = get_store()
        statuses = []
        for e in entries:
            j = make_job(e)
            if checkpoint_present(store, j.key):
                statuses.append(cached_status(store, j))
            else:
                from wmbench.learned.train import TrainStatus

                statuses.append(TrainStatus(j, "missing"))
        rows = _status_rows(statuses)
        for r, s in zip(rows, statuses, strict=True):
            r["status"] = "trained" if s.status == "cached" else "missing"
            r["train_command"] = s.job.entry.train_command()
        if json:
            return emit_json({"models": rows, "groups": zoo.groups, "source": zoo.source})
        t = Table(title=f"models of {zoo.source} (store {store.root})", title_justify="left")
        for c in ("model", "arch", "anchor", "curriculum", "seed", "key", "checkpoint",
                  "best val"):
            t.add_column(c)
        for r in rows:
            style = "green" if r["status"] == "trained" else "yellow"
            t.add_row(r["model"], r["arch"], r["anchor"], r["curriculum"], str(r["seed"]),
                      r["key"], f"[{style}]{r['status']}[/]", fmt(r["best_val_loss"], 5))
        stdout.print(t)
        stdout.print("groups: " + "; ".join(f"{g} ({len(zoo.resolve(g))})" for g in zoo.groups),
                     highlight=False)
        missing = [r for r in rows if r["status"] == "missing"]
        if missing:
            stdout.print(f"{len(missing)} missing; e.g. `{missing[0]['train_command']}`",
                         highlight=False)


def _dry_run(store, entries, force: bool, as_json: bool) -> None:
    from wmbench.learned.train import checkpoint_present, make_job

    jobs = {}
    for e in entries:
        j = make_job(e)
        jobs.setdefault(j.key, j)
    rows = []
    for j in jobs.values():
        present = checkpoint_present(store, j.key)
        rows.append({"kind": "checkpoint", "unit": j.name, "key": j.key,
                     "status": "forced" if present and force else
                     ("cached" if present else "missing")})
    todo = [j for j, r in zip(jobs.values(), rows, strict=True) if r["status"] != "cached"]
    seen = set()
    for j in todo:
        for u in (j.train, j.val):
            if u.key in seen:
                continue
            seen.add(u.key)
            present = store.exists("dataset", u.key)
            rows.append({"kind": "dataset", "unit": u.label, "key": u.key,
                         "status": "forced" if present and force else
                         ("cached" if present else "missing")})
    if as_json:
        return emit_json({"dry_run": True, "artifacts": rows})
    t = Table(title="dry run: nothing computed", title_justify="left", show_edge=False)
    for c in ("kind", "unit", "key", "status"):
        t.add_column(c)
    for r in rows:
        t.add_row(r["kind"], r["unit"], r["key"], r["status"])
    stdout.print(t)
    n = sum(r["status"] != "cached" for r in rows if r["kind"] == "checkpoint")
    stdout.print(f"{n} model(s) would be trained, {len(jobs) - n} are cached.")
