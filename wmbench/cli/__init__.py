"""The wmbench command line (typer + rich). Heavy imports happen inside commands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from wmbench.cli import (
    errorshape_cmds,
    eval_cmds,
    rank_cmds,
    rollout_cmds,
    store_cmds,
    study_cmds,
    train_cmds,
)
from wmbench.cli.common import GLOBAL

app = typer.Typer(
    name="wmbench", no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
    help="Does better open-loop prediction mean better closed-loop control?",
)


@app.callback()
def _global(
    store: Annotated[Path | None, typer.Option(
        "--store", envvar="WMBENCH_STORE", help="Artifact store root (default ./artifacts).")] = None,
    debug: Annotated[bool, typer.Option("--debug", help="Full tracebacks on errors.")] = False,
) -> None:
    GLOBAL.store = store
    GLOBAL.debug = debug


eval_cmds.register(app)
rollout_cmds.register(app)
store_cmds.register(app)
train_cmds.register(app)
errorshape_cmds.register(app)
rank_cmds.register(app)
study_cmds.register(app)


def main() -> None:
    app()
