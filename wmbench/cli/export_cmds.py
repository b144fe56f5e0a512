"""export: ground truth and estimates as files evo and other tools read."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from wmbench.cli.common import (
    Conditions,
    ConditionsFile,
    Controller,
    Json,
    Observers,
    Quiet,
    Scenario,
    Seeds,
    Steps,
    Timing,
    cli_command,
    emit_json,
    escape,
    eval_options,
    parse_seeds,
    run_kwargs,
    stderr,
)


@cli_command
def export(out: Annotated[Path, typer.Option("--out", help="Folder to write into (one "
                                             "subfolder per format).")],
           observers: Observers = "analytic", conditions: Conditions = "nominal",
           seeds: Seeds = "3",
           protocol: Annotated[str, typer.Option(
               "--protocol", help="Comma-separated: replay, closedloop, rollout.")] = "replay",
           format: Annotated[str, typer.Option(
               "--format", help="Comma-separated: tum, kitti, euroc, tidy (one Parquet + CSV "
               "of every pose).")] = "tum,kitti,euroc,tidy",
           H: Annotated[int, typer.Option("--H", help="Rollouts: the horizon.")] = 20,
           k: Annotated[str, typer.Option("--k", help="Rollouts: the update interval "
                                          "(a whole number or inf).")] = "inf",
           warmup: Annotated[int, typer.Option("--warmup", help="Rollouts: first fork after "
                                               "this step.")] = 10,
           stride: Annotated[int, typer.Option("--stride", help="Rollouts: steps between "
                                               "forks.")] = 10,
           conditions_file: ConditionsFile = None, scenario: Scenario = None,
           steps: Steps = None, timing: Timing = "paper", controller: Controller = None,
           json: Json = False, quiet: Quiet = False) -> None:
    """Write, per run, the ground truth and each observer's estimate (replay, closed loop,
    H-step rollouts per fork) as TUM, KITTI and EuRoC files and one tidy table; evo reads
    them: `evo_ape tum OUT/tum/..._gt.txt OUT/tum/..._est.txt` (docs/integrations.md)."""
    from wmbench import api
    from wmbench.runs.requests import parse_intervals

    ks = parse_intervals(k)
    if len(ks) != 1:
        raise typer.BadParameter("give one update interval", param_hint="--k")
    ep = eval_options(steps, timing, controller, scenario)
    res = api.export(observers, conditions, parse_seeds(seeds), out=out,
                     protocols=[p.strip() for p in protocol.split(",") if p.strip()],
                     formats=[f.strip() for f in format.split(",") if f.strip()],
                     H=H, k=ks[0], warmup=warmup, stride=stride, episode=ep,
                     conditions_file=conditions_file, **run_kwargs(quiet, json))
    if json:
        return emit_json({"out": str(res.out), "files": [str(f) for f in res.files],
                          "tracks": len(res.tracks)})
    if not quiet:
        stderr.print(f"wrote {len(res.files)} file(s) of {len(res.tracks)} track(s) to "
                     f"{escape(str(res.out))}", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(export)
