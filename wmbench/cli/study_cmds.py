"""report and study: the paper pipeline's last stage and its config."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from wmbench.cli.common import (
    DryRun,
    Json,
    Quiet,
    RichReporter,
    cli_command,
    emit_json,
    get_budget,
    get_executor,
    get_store,
    jobs_count,
    stderr,
    stdout,
)

study_app = typer.Typer(help="The study config (paper.toml).", no_args_is_help=True)


StudyFile = Annotated[Path | None, typer.Argument(
    help="Study TOML (default: paper.toml of $WMBENCH_CONFIGS, ./configs or the package's "
    "defaults).", show_default=False)]
SeedsN = Annotated[str | None, typer.Option(
    "--seeds", metavar="N", help="Override the paper design's evaluation seeds: N for "
    "0..N-1 (or the range 0-(N-1)).")]


def study_file(study: Path | None) -> Path:
    from wmbench.config import find_config

    return find_config("paper.toml", study, "argument").path


@study_app.command("run")
@cli_command
def run(study: StudyFile = None,
        design: Annotated[str | None, typer.Option(
            "--design", "-d", help="Designs to run, comma-separated (default: every design "
            "of the study, e.g. paper,robust).")] = None,
        stage: Annotated[str | None, typer.Option(
            "--stage", help="Stages, comma-separated: models, sim, main, rollout, modes, "
            "extra, proxies, rank; of a generalization study models, eval, proxies, rank "
            "(default: all).")] = None,
        seeds: SeedsN = None, dry_run: DryRun = False,
        json: Json = False, quiet: Quiet = False) -> None:
    """Compute everything a study's report reads: train its models, run its evaluations
    and rank tables, design by design (or scenario by scenario for a generalization
    study), in one process (cache hits are free). --dry-run: the study's status, step by
    step (cached, stale with the reason, missing), computing nothing."""
    from wmbench import api
    from wmbench.cli.common import seed_count

    rep = RichReporter(quiet or json, warnings=not quiet)
    say = (lambda m: None) if (quiet or json) else (lambda m: stderr.print(m, highlight=False,
                                                                          markup=False))
    run = api.study(study, _split(design) or None, _split(stage) or None,
                    seeds=seed_count(seeds) if seeds is not None else None, store=get_store(),
                    executor=None if dry_run else get_executor(), reporter=rep,
                    budget=get_budget(), say=say, dry_run=dry_run)
    if dry_run:
        return _print_status(run, json, quiet)
    if json:
        what = "scenarios" if run.generalization else "designs"
        emit_json({"study": str(run.path), what: run.designs, "stages": run.stages,
                   "wall_s": run.wall_s})


def _print_status(status, as_json: bool, quiet: bool) -> None:
    """A study's dry run: per step its units by status, then every unit not cached (each
    once) with why, as `dvc status` lists what changed."""
    from wmbench.cli.common import STYLE, escape, print_status_table
    from wmbench.cli.fit import Column, print_fitted

    if as_json:
        return emit_json({"dry_run": True, "study": str(status.path),
                          ("scenarios" if status.generalization else "designs"): status.designs,
                          "stages": status.stages, "counts": status.counts(),
                          "steps": [{"step": name, "units": [
                              {"kind": s.unit.kind, "key": s.unit.key, "unit": s.unit.label,
                               "status": s.shown, "reason": s.reason,
                               "command": s.unit.command()} for s in steps]}
                              for name, steps in status.steps]})
    if quiet:
        return
    shown = ("cached", "stale", "missing", "damaged")
    rows = []
    for name, steps in status.steps:
        n = {k: sum(s.shown == k for s in steps) for k in shown}
        rows.append([escape(name), str(len(steps)),
                     *[f"[{STYLE[k]}]{n[k]}[/]" if n[k] else "0" for k in shown]])
    print_fitted(escape(f"study {status.path}: dry run, nothing computed"),
                 [Column("step", "left", key=True, wrap=True), Column("units"),
                  *[Column(k) for k in shown]], rows)
    todo: dict[str, tuple] = {}
    for _, steps in status.steps:
        for s in steps:
            if s.shown != "cached":
                todo.setdefault(s.unit.key, (s.unit, s.shown, s.reason))
    if todo:
        print_status_table(list(todo.values()), f"{len(todo)} unit(s) not cached")
    counts = status.counts()
    stdout.print(", ".join(f"{counts.get(k, 0)} {k}" for k in shown)
                 + (": `wmbench study run` would compute the stale and missing ones"
                    if todo else ": everything is cached"), highlight=False)


def _split(v: str | None) -> list[str]:
    return [x.strip() for x in (v or "").split(",") if x.strip()]


@cli_command
def report(study: Annotated[Path | None, typer.Option(
               "--study", help="Study TOML (default: paper.toml of $WMBENCH_CONFIGS, "
               "./configs or the package's defaults).", show_default=False)] = None,
           design: Annotated[str | None, typer.Option(
               "--design", "-d", help="Designs to report, comma-separated (default: every "
               "design of the study).")] = None,
           seeds: Annotated[str | None, typer.Option(
               "--seeds", metavar="N", help="Evaluation seeds of the paper design: N for "
               "0..N-1 (default: the study's).")] = None,
           out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("report"),
           json: Json = False, quiet: Quiet = False) -> None:
    """Tables, figures and claim checks of a study, from its artifacts (computes none)."""
    import matplotlib

    matplotlib.use("Agg")
    from wmbench import api
    from wmbench.cli.common import seed_count
    from wmbench.report.figures import FIGURE_CACHE, Renderer
    from wmbench.report.render import now, write_report
    from wmbench.store.store import _git_commit

    study = study_file(study)
    store = get_store()
    with Renderer(jobs_count()) as renderer:
        if not (out / "figures" / FIGURE_CACHE).is_file():  # nothing drawn there yet:
            renderer.start()  # its workers start while we read
        rep = api.report(study, _split(design) or None,
                         seeds=seed_count(seeds) if seeds is not None else None, store=store,
                         threads=jobs_count())
        paths = write_report(rep, out, {"study": str(study), "store": str(store.root),
                                        "git": _git_commit(), "created": now()}, renderer)
    if json:
        return emit_json({
            "report": {k: str(v) for k, v in paths.items()},
            "claims": [{"id": cid, "claim": next(iter(by.values())).spec.text,
                        "statistic": next(iter(by.values())).spec.statistic,
                        "paper": next(iter(by.values())).spec.paper,
                        "designs": {dn: {
                            "verdict": r.verdict,
                            "pooled": {"value": r.pooled.value, "lo": r.pooled.lo,
                                       "hi": r.pooled.hi},
                            "seeds_agree": r.agreeing,
                            "estimates": {str(ts): {"value": e.value, "lo": e.lo, "hi": e.hi,
                                                    "verdict": r.seed_verdicts[ts]}
                                          for ts, e in r.estimates.items()},
                            "details": {str(ts): v for ts, v in r.details.items()}}
                            for dn, r in by.items()}}
                       for cid, by in rep.claims.items()],
            "tables": [f"{s.design.name}:{t.id}" for s in rep.sections for t in s.tables],
            "figures": [f"{s.design.name}:{f.id}" for s in rep.sections for f in s.figures]})
    if not quiet:
        from rich.markup import escape

        style = {"holds": "green", "does not hold": "red", "not resolved": "yellow"}
        for by in rep.claims.values():
            first = next(iter(by.values()))
            marks = "  ".join(f"{dn}: [{style[r.verdict]}]{r.verdict}[/]"
                              + (f" ({r.agreeing}/{len(r.measured)})"
                                 if len(r.measured) > 1 and r.spec.kind != "exact" else "")
                              for dn, r in by.items())
            stdout.print(f"{marks}  {escape(first.spec.text)}", highlight=False)
        stderr.print(f"wrote {paths['md']}, {paths['html']} and {len(rep.figures)} figures "
                     f"in {paths['figures']}", highlight=False)


def register(app: typer.Typer) -> None:
    app.add_typer(study_app, name="study")
    app.command()(report)
