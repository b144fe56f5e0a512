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
        plot: Annotated[Path | None, typer.Option(
            "--plot", help="With NAME: draw its track, start and landmarks into this file "
            "(.png, .pdf or .svg).")] = None,
        json: Json = False, csv: Csv = False) -> None:
    """List the scenarios (world, path, controller, conventions) with a one-line description
    and the file each is read from (./configs/scenarios overrides the package's). With a
    NAME: a preview of it (track length, curvature, lap time at its speed, what an episode
    covers; --plot draws it) and, with --json, its whole definition."""
    from rich.table import Table

    from wmbench.errors import WmbenchError
    from wmbench.scenario import DEFAULT, load_scenario, scenario_dirs, scenario_names

    one_output(json=json, csv=csv)
    if plot is not None and name is None:
        raise WmbenchError("--plot draws one scenario: give its NAME (wmbench scenarios NAME "
                           "--plot track.png)")

    if name is not None:
        sc = load_scenario(name)
        pv = sc.preview()
        out = {"name": sc.name, "key": sc.key, "description": sc.description,
               "source": sc.source, **sc.to_json(), "preview": pv}
        if plot is not None:
            from wmbench import plots

            plots.save(plots.scenario(sc), plot)
        if json:
            return emit_json(out)
        if csv:
            return emit_records_csv([{"field": k, "value": v} for k, v in out.items()])
        _print_preview(sc, pv)
        if plot is not None:
            stderr.print(f"wrote {escape(str(plot))}", highlight=False)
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


def _print_preview(sc, pv: dict) -> None:
    """One scenario at a glance; its whole definition is --json's."""
    from wmbench.cli.fit import Column, print_fitted

    def f(v: float, d: int = 2) -> str:
        return f"{v:.{d}f}"

    rows = [
        ["track", f"{sc.path_family}, one lap {f(pv['lap_length_m'])} m"
         + (", closed" if sc.path_values().get("closed") else "")],
        ["curvature", f"{f(pv['curvature_min_1_m'], 3)} to {f(pv['curvature_max_1_m'], 3)} 1/m "
         f"(tightest radius {f(pv['tightest_radius_m'])} m)"],
        ["speed", f"commanded {sc.speed:g} m/s; the path's own {f(pv['path_speed_mean_m_s'])} "
         f"m/s on average, {f(pv['path_speed_max_m_s'])} at most"],
        ["lap time", f"{f(pv['lap_time_s'], 1)} s at {sc.speed:g} m/s"],
        ["episode", f"{pv['episode_steps']} steps of {sc.dt:g} s = {pv['episode_s']:g} s: "
         f"{f(pv['laps_per_episode'])} laps at the commanded speed"
         + (f" ({100 * pv['track_driven']:.0f}% of the track)" if "track_driven" in pv
            else "")],
        ["controller", f"{sc.controller} (path end: {sc.path_end})"],
        ["landmarks", f"{sc.K}, sensing range {sc.sensor_range:g} m"],
        ["conventions", f"cross-track {sc.cross_track}, outage {sc.outage}"],
        ["key", sc.key],
    ]
    title = sc.name + (f": {sc.description}" if sc.description else "")
    print_fitted(escape(title), [Column("", "left", key=True), Column("", "left", wrap=True)],
                 [[escape(a), escape(b)] for a, b in rows], show_header=False)
    stdout.print("the whole definition: wmbench scenarios NAME --json; a drawing: --plot "
                 "FILE.png", style="dim", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(scenarios)
