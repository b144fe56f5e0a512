"""check: the full observer conformance suite (wmbench.observers.testing) from the command
line."""

from __future__ import annotations

from typing import Annotated

import typer

from wmbench.cli.common import (
    Csv,
    Json,
    Scenario,
    cli_command,
    complete_controllers,
    complete_observers,
    emit_json,
    emit_records_csv,
    escape,
    get_store,
    one_output,
)


@cli_command
def check(observers: Annotated[list[str] | None, typer.Argument(
        help="Observer names, groups or module:Class(key=value): comma-separated, or as "
        "several arguments.", autocompletion=complete_observers)] = None,
        controller: Annotated[list[str] | None, typer.Option(
            "--controller", help="Check a controller instead (repeatable): a built-in "
            "family, a learned policy, a plug-in's name or module:Class(key=value).",
            autocompletion=complete_controllers)] = None,
        scenario: Scenario = None, json: Json = False, csv: Csv = False) -> None:
    """Run the conformance checks on observers (shapes, finiteness, no mutation of the state,
    u_odo, z or mask, determinism, batch invariance, forks) or, with --controller, on
    controllers (state, shapes of act's command, finiteness, no mutation of the state or
    the pose, determinism, batch invariance) in a scenario's world and plant (default:
    paper). Exit code 1 when a check fails; a check that could not run because an earlier
    one failed is shown as skipped."""
    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.observers import registry
    from wmbench.observers.testing import run_checks
    from wmbench.runs.kinds.learned import CheckpointUnit
    from wmbench.runs.kinds.learned import observer_params as _params

    one_output(json=json, csv=csv)
    if bool(observers) == bool(controller):
        raise WmbenchError("give observers or --controller NAME (one of them)")
    store = get_store()
    out = {}
    sc = api.load(scenario)
    what = "observer"
    if controller:
        what = "controller"
        for name in controller:
            out[name] = api.check_controller(name, scenario=sc, store=store)
    for spec in registry.resolve(",".join(observers), sc) if observers else []:
        params = None
        if spec.model is not None:
            ck = CheckpointUnit(spec.model)
            if not store.exists("checkpoint", ck.key):
                raise WmbenchError(f"no checkpoint for {spec.name}; run `{ck.command()}` first")
            params = _params(store, spec)
        out[spec.name] = run_checks(spec.make(params), scenario=sc)
    failed = any(r.status == "FAIL" for rs in out.values() for r in rs)
    if json:  # keyed by observer name: no "store" key mixed in
        emit_json({name: [{"check": r.name, "ok": r.ok, "status": r.status,
                           "message": r.message} for r in rs]
                   for name, rs in out.items()}, with_store=False)
    elif csv:
        emit_records_csv([{what: name, "check": r.name, "ok": r.ok, "status": r.status,
                           "message": r.message} for name, rs in out.items() for r in rs])
    else:
        from wmbench.cli.fit import Column, print_fitted

        print_fitted(f"{what} conformance", [
            Column(what, "left", key=True), Column("check", "left", key=True),
            Column("result", "left"), Column("message", "left", wrap=True)],
            [[escape(name), r.name, _STATUS[r.status], escape(r.message)]
             for name, rs in out.items() for r in rs])
    if failed:
        raise typer.Exit(1)


_STATUS = {"ok": "[green]ok[/]", "FAIL": "[red]FAIL[/]", "skipped": "[dim]skipped[/]"}


def register(app: typer.Typer) -> None:
    app.command()(check)
