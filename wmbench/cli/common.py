"""Shared CLI plumbing: options, error handling, rich output, the reporter."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from wmbench.errors import WmbenchError


def _console(stderr: bool = False) -> Console:
    # Pipes and CI logs get a wide fixed width instead of rich's 80-column fallback.
    c = Console(stderr=stderr)
    if not c.is_terminal and "COLUMNS" not in os.environ:
        c = Console(stderr=stderr, width=160)
    return c


stdout = _console()
stderr = _console(stderr=True)


@dataclass
class GlobalOpts:
    store: Path | None = None
    debug: bool = False


GLOBAL = GlobalOpts()

# -- option types used by several commands -------------------------------------------
Seeds = Annotated[int, typer.Option("--seeds", help="Evaluation seeds 0..N-1 per condition.")]
Force = Annotated[bool, typer.Option("--force", help="Recompute even if cached.")]
DryRun = Annotated[bool, typer.Option("--dry-run", help="Say what would run and why; run nothing.")]
Json = Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars or notes.")]
Conditions = Annotated[str, typer.Option(
    "--conditions", "-c", help="Condition names and groups, comma-separated "
    "(e.g. nominal,sweep24,compound).")]
ConditionsFile = Annotated[Path | None, typer.Option(
    "--conditions-file", help="A conditions TOML of your own (default configs/conditions.toml).")]
Observers = Annotated[str, typer.Option(
    "--observers", "-o", help="Observer names and groups, comma-separated (e.g. dr,ekf or "
    "core), or module:Class for your own.")]
Timing = Annotated[str, typer.Option("--timing", help="paper | causal (see docs/protocols.md).")]
Steps = Annotated[int, typer.Option("--steps", help="Episode length in steps (dt = 0.1 s).")]


def cli_command(fn: Callable) -> Callable:
    """Known errors -> one line on stderr and exit 2; Ctrl-C -> exit 130, nothing half-written."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except WmbenchError as e:
            if GLOBAL.debug:
                raise
            stderr.print(f"[bold red]error:[/] {e}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            stderr.print("interrupted: no partial artifact was written")
            raise typer.Exit(130) from None

    return wrapper


class RichReporter:
    """Progress bars (stderr, transient) and notes, silenced by --quiet/--json."""

    def __init__(self, quiet: bool):
        self.quiet = quiet

    def note(self, msg: str) -> None:
        if not self.quiet:
            stderr.print(msg, highlight=False)

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        if self.quiet:
            yield lambda n=1: None
            return
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn(
                "{task.completed}/{task.total}"), TimeElapsedColumn(), console=stderr,
                transient=True) as bar:
            task = bar.add_task(description, total=total)
            yield lambda n=1: bar.advance(task, n)


def get_store():
    from wmbench.store import Store

    return Store(GLOBAL.store)


def emit_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=1, default=_json_default, allow_nan=False) + "\n")


def _json_default(o: Any):
    if hasattr(o, "item"):
        v = o.item()
        return None if isinstance(v, float) and not math.isfinite(v) else v
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def clean_number(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def status_table(statuses, title: str = "artifacts") -> Table:
    t = Table(title=title, title_justify="left", show_edge=False)
    for c in ("kind", "unit", "key", "status"):
        t.add_column(c)
    for s in statuses:
        style = {"cached": "green", "computed": "cyan", "missing": "yellow"}.get(s.status, "")
        t.add_row(s.unit.kind, s.unit.label, s.unit.key, f"[{style}]{s.status}[/]")
    return t


def report_statuses(statuses, quiet: bool) -> None:
    if quiet:
        return
    n_hit = sum(s.status == "cached" for s in statuses)
    n_new = sum(s.status == "computed" for s in statuses)
    stderr.print(f"{n_hit} cached (cache hit), {n_new} computed", highlight=False)


def statuses_json(statuses) -> list[dict[str, Any]]:
    return [{"kind": s.unit.kind, "key": s.unit.key, "unit": s.unit.label, "status": s.status}
            for s in statuses]


def resolve_eval(conditions: str, conditions_file, seeds: int, steps: int, timing: str,
                 controller: str):
    """Validated (conditions, seeds, episode settings) from the common evaluation options."""
    from wmbench.config import load_conditions
    from wmbench.runs import EpisodeSettings, check_seeds

    conds = load_conditions(conditions_file).resolve(conditions)
    ep = EpisodeSettings(n_steps=steps, timing=timing, controller=controller)
    return conds, check_seeds(seeds), ep


def dry_statuses(store, units, force, also=()):
    """What a run would do with each unit, without computing anything."""
    from wmbench.runs import UnitStatus

    out = []
    for u in units:
        present = all(store.exists(k, u.key) for k in (u.kind, *also))
        out.append(UnitStatus(u, "forced" if (present and force) else
                              ("cached" if present else "missing")))
    return out


def print_dry(statuses, as_json: bool) -> None:
    if as_json:
        emit_json({"dry_run": True, "artifacts": statuses_json(statuses)})
        return
    stdout.print(status_table(statuses, "dry run: nothing computed"))
    todo = sum(s.status != "cached" for s in statuses)
    stdout.print(f"{todo} unit(s) would be computed, {len(statuses) - todo} are cached.")
