"""scenarios: the worlds and tasks wmbench knows (configs/scenarios/*.toml)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from wmbench.cli.common import (
    Csv,
    Json,
    cli_command,
    complete_scenarios,
    emit_json,
    emit_records_csv,
    escape,
    one_output,
    stderr,
    stdout,
)


@cli_command
def scenarios(name: Annotated[str | None, typer.Argument(
        help="Show one scenario in full (a name or a TOML path).",
        autocompletion=complete_scenarios)] = None,
        json: Json = False, csv: Csv = False) -> None:
    """List the scenarios (world, path, controller, conventions) with a one-line description
    and the file each is read from (./configs/scenarios overrides the package's)."""
    from rich.table import Table

    from wmbench.scenario import DEFAULT, load_scenario, scenario_dirs, scenario_names

    one_output(json=json, csv=csv)

    if name is not None:
        sc = load_scenario(name)
        out = {"name": sc.name, "key": sc.key, "description": sc.description,
               "source": sc.source, **sc.to_json()}
        if json:
            return emit_json(out)
        if csv:
            return emit_records_csv([{"field": k, "value": v} for k, v in out.items()])
        stdout.print_json(data=out)
        stderr.print(f"scenario file: {escape(sc.source)}", style="dim", highlight=False,
                     soft_wrap=True)
        return
    rows = []
    for n in scenario_names():
        sc = load_scenario(n)
        rows.append({"name": sc.name, "default": sc.name == DEFAULT, "key": sc.key,
                     "path": sc.path_family, "controller": sc.controller, "speed": sc.speed,
                     "steps": sc.steps, "end": sc.path_end, "cross_track": sc.cross_track,
                     "outage": sc.outage, "landmarks": sc.K, "description": sc.description,
                     "source": sc.source})
    if json:
        return emit_json(rows)
    if csv:
        return emit_records_csv(rows)
    dirs = scenario_dirs()
    t = Table(title="scenarios", title_justify="left")
    for c in ("name", "path", "controller", "m/s", "steps", "end", "cross-track", "outage",
              "K", "description"):
        t.add_column(c)
    for r in rows:
        t.add_row(escape(r["name"]) + (" (default)" if r["default"] else ""), r["path"],
                  r["controller"], f"{r['speed']:g}", str(r["steps"]), r["end"],
                  r["cross_track"], r["outage"], str(r["landmarks"]), escape(r["description"]))
    stdout.print(t)
    stdout.print("use one with --scenario NAME (or --scenario path/to/file.toml); "
                 "docs/scenarios.md describes the format", style="dim")
    by_dir: dict[str, list[str]] = {}
    for r in rows:
        by_dir.setdefault(str(Path(r["source"]).parent), []).append(r["name"])
    stderr.print("scenario files: " + "; ".join(
        f"{escape(d)} ({', '.join(map(escape, ns))})" for d, ns in by_dir.items())
        + f"; searched: {', '.join(escape(str(d)) for d in dirs)}", style="dim",
        highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command()(scenarios)
