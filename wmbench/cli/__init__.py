"""The wmbench command line (typer + rich). Heavy imports happen inside commands."""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer
from typer.core import TyperGroup

from wmbench import environment
from wmbench.cli import (
    check_cmds,
    compare_cmds,
    diff_cmds,
    errorshape_cmds,
    eval_cmds,
    export_cmds,
    plot_cmds,
    proxies_cmds,
    rank_cmds,
    rollout_cmds,
    scenario_cmds,
    store_cmds,
    study_cmds,
    train_cmds,
)
from wmbench.cli.common import GlobalOpts


class _Group(TyperGroup):
    """The root command: usage errors (a bad option value, an unknown option, a missing
    argument) are one line on stderr and exit 2, like every other error (typer draws a
    box)."""

    def main(self, *args, standalone_mode: bool = True, **kwargs):
        try:  # typer >= 0.2x vendors click
            from typer._click.exceptions import ClickException
        except ImportError:  # pragma: no cover - typer on top of click
            from click.exceptions import ClickException

        if not standalone_mode:
            return super().main(*args, standalone_mode=False, **kwargs)
        try:
            rv = super().main(*args, standalone_mode=False, **kwargs)
        except ClickException as e:
            if type(e).__name__ != "NoArgsIsHelpError":
                from wmbench.cli.common import printable

                msg = " ".join(e.format_message().replace("Value error, ", "").split())
                ctx = getattr(e, "ctx", None)
                hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
                sys.stderr.write(printable(f"error: {msg}{hint}") + "\n")
            sys.exit(e.exit_code)
        except typer.Abort:
            sys.stderr.write("aborted\n")
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    name="wmbench", cls=_Group, no_args_is_help=True, add_completion=True,
    pretty_exceptions_enable=False,
    help="Does better open-loop prediction mean better closed-loop control?",
)


def _show_flags_as_flags() -> None:
    """Boolean flags (--force, --json, --help, ...) take no value: show them without the
    ``<bool>`` type column typer prints for them."""
    try:
        from typer.core import TyperOption
    except ImportError:  # pragma: no cover - another typer layout
        return
    shown = getattr(TyperOption, "display_type_rich", None)
    if shown is None or getattr(shown, "_wmbench", False):
        return

    def display_type_rich(self, ctx):
        if getattr(self, "is_bool_flag", False) and not getattr(self, "secondary_opts", ()):
            return None
        return shown(self, ctx)

    display_type_rich._wmbench = True  # type: ignore[attr-defined]
    TyperOption.display_type_rich = display_type_rich


_show_flags_as_flags()


def _version(value: bool) -> None:
    if value:
        from wmbench import __version__

        typer.echo(f"wmbench {__version__}")
        raise typer.Exit()


@app.callback()
def _global(
    ctx: typer.Context,
    store: Annotated[str | None, typer.Option(
        "--store", help="Artifact store root (default $WMBENCH_STORE, else ./artifacts); "
        "every command also takes --store after its name.")] = None,
    jobs: Annotated[int | None, typer.Option(
        "--jobs", "-j", help="Compute in N local worker processes (0 = every core; default: "
        "serial).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Compute on a running Dask cluster (tcp://HOST:PORT; needs the "
        "dask extra; default $WMBENCH_SCHEDULER).")] = None,
    max_memory: Annotated[str | None, typer.Option(
        "--max-memory", help="Working memory a task may hold, e.g. 512M, 2G (default 1G); "
        "larger jobs run in chunks, with identical results.")] = None,
    debug: Annotated[bool, typer.Option("--debug", help="Full tracebacks on errors.")] = False,
    version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    ctx.obj = GlobalOpts(store=store, debug=debug, jobs=jobs, scheduler=scheduler,
                         max_memory=max_memory)


for _mod in (eval_cmds, rollout_cmds, store_cmds, train_cmds, errorshape_cmds, rank_cmds,
             proxies_cmds, compare_cmds, study_cmds, check_cmds, scenario_cmds, plot_cmds,
             export_cmds, diff_cmds):
    _mod.register(app)


# the root options that take a value, skipped when looking for the command's name
_VALUED = ("--store", "--jobs", "-j", "--scheduler", "--max-memory")


def _command_named(argv: list[str]) -> str | None:
    """The (sub)command the command line names, or None where the whole tree is needed:
    no command, root help or version, or an option this does not know."""
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in _VALUED:
            i += 2
        elif a == "--debug" or (a.startswith("--") and a.split("=", 1)[0] in _VALUED):
            i += 1
        elif a.startswith("-"):
            return None
        else:
            return a
    return None


def _narrowed(argv: list[str]) -> typer.Typer:
    """``app`` holding only the command (or group) the command line names: typer builds
    the click command of every command it holds, about 30 ms for the whole tree, on every
    run. Help, completion and an unknown name get the whole tree (and its messages)."""
    import copy

    from typer.main import get_command_name

    name = _command_named(argv)
    if name is None or environment.completing():  # typer's completion request
        return app
    cmds = [c for c in app.registered_commands
            if (c.name or get_command_name(c.callback.__name__)) == name]
    groups = [g for g in app.registered_groups if g.name == name]
    if not cmds and not groups:
        return app
    one = copy.copy(app)
    one.registered_commands, one.registered_groups = cmds, groups
    return one


def _terminate_on_sigterm() -> None:
    """SIGTERM stops a command as Ctrl-C does (workers stopped, completed artifacts kept,
    exit code 143), where nothing else handles it; the default would leave the worker
    processes of --jobs and their resource tracker running."""
    import signal

    from wmbench.cli.common import Terminated

    def handler(signum, frame):
        raise Terminated()

    try:
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # not the main thread, or no SIGTERM here
        pass


def main() -> None:
    """The ``wmbench`` entry point."""
    _terminate_on_sigterm()
    try:
        _narrowed(sys.argv[1:])(prog_name="wmbench")
        code = 0
    except SystemExit as e:
        code = e.code
    _leave(code)


def _leave(code) -> None:
    """Exit with ``code`` (a SystemExit code) without tearing the interpreter down.

    Freeing every module (numpy, pyarrow, typer, ...) takes about 30 ms that the system
    does anyway, so the exit handlers run (the store's journal, temporary directories,
    logging), the standard streams are flushed, and the process ends (os._exit). Only
    where nothing else can be lost: no profiler or tracer (coverage) is attached and every
    other thread is a daemon; otherwise the ordinary exit."""
    import atexit
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):  # a message: what sys.exit(message) does
        sys.stderr.write(f"{code}\n")
        code = 1
    main_thread = threading.main_thread()
    if (sys.getprofile() is not None or sys.gettrace() is not None
            or any(t is not main_thread and not t.daemon for t in threading.enumerate())):
        sys.exit(code)
    atexit._run_exitfuncs()  # what the interpreter would run at exit, in the same order
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say
            pass
    os._exit(code)
