"""Shared CLI plumbing: global options, error handling, rich output, the reporter."""

from __future__ import annotations

import functools
import inspect
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer

from wmbench.cli.fit import Column, print_fitted, set_default_console
from wmbench.errors import WmbenchError
from wmbench.progress import Reporter
from wmbench.vocabulary import CONTROLLERS, MODES, TIMINGS

if TYPE_CHECKING:
    from rich.console import Console


# C0 controls but tab and newline, DEL and C1: shown as \x1b etc., never sent to a terminal
# (an ESC in a scenario description or condition name would retitle or clear it).
_CONTROLS = {i: f"\\x{i:02x}" for i in (*range(0x20), 0x7F, *range(0x80, 0xA0))
             if i not in (0x09, 0x0A)}


def printable(text: str) -> str:
    """``text`` with control characters written out (``\\x1b``): safe on a terminal."""
    return text.translate(_CONTROLS)


def _console(stderr: bool = False) -> Console:
    from rich.console import Console
    from rich.segment import Segment

    class SafeConsole(Console):
        """Every character of text printed is printable (see :func:`printable`); the
        console's own styling and cursor control are unchanged."""

        def _render_buffer(self, buffer):
            return super()._render_buffer(
                seg if seg.control else Segment(printable(seg.text), seg.style)
                for seg in buffer)

    # Pipes and CI logs get a wide fixed width instead of rich's 80-column fallback.
    c = SafeConsole(stderr=stderr)
    if not c.is_terminal and "COLUMNS" not in os.environ:
        c = SafeConsole(stderr=stderr, width=160)
    return c


class _LazyConsole:
    """A rich Console made on first use: importing rich costs about 20 ms, and a quiet
    command prints nothing. Reads and writes of attributes go to the console; ``real()``
    is the console itself, for rich APIs that take one (a live progress display)."""

    def __init__(self, stderr: bool):
        object.__setattr__(self, "_stderr", stderr)
        object.__setattr__(self, "_made", None)

    def real(self) -> Console:
        if self._made is None:
            object.__setattr__(self, "_made", _console(self._stderr))
        return self._made

    def __getattr__(self, name: str):
        return getattr(self.real(), name)

    def __setattr__(self, name: str, value) -> None:
        setattr(self.real(), name, value)


stdout: Console = _LazyConsole(stderr=False)  # type: ignore[assignment]
stderr: Console = _LazyConsole(stderr=True)  # type: ignore[assignment]
set_default_console(lambda: stdout.real())  # type: ignore[attr-defined]


def escape(text: str) -> str:
    """rich.markup.escape, imported when first needed."""
    from rich.markup import escape as _escape

    return _escape(text)


@dataclass
class GlobalOpts:
    store: Path | str | None = None  # a str until cli_command checks it (store_path)
    debug: bool = False
    jobs: int | None = None
    scheduler: str | None = None
    max_memory: str | None = None
    # the store this command opened (get_store) and whether it existed then
    store_root: Path | None = None
    store_existed: bool = True
    # executors this command made (get_executor): closed when it ends (cli_command), so
    # no pool or Dask client is left for the garbage collector to close at a random time
    executors: list = field(default_factory=list)
    # the real standard output while a --json/--csv/--latex command runs (machine_stdout):
    # everything else written to stdout meanwhile (a plug-in's print) goes to stderr
    out: Any = None
    quiet: bool = False  # the running command's --quiet
    jobs_warned: bool = False  # the --jobs cap was said once

    def close_executors(self) -> None:
        made, self.executors = self.executors, []
        for ex in made:
            close = getattr(ex, "close", None)
            if close is not None:
                try:
                    close()
                except Exception:  # noqa: BLE001 - the command's own result comes first
                    pass


_OUTSIDE = GlobalOpts()  # the defaults, for a helper called outside a command


def opts() -> GlobalOpts:
    """The global options of the command being run: the root typer context's object (set
    by the root callback, one per invocation), or the defaults outside a command."""
    try:  # typer >= 0.2x vendors click
        from typer._click.globals import get_current_context
    except ImportError:  # pragma: no cover - typer on top of click
        from click import get_current_context

    ctx = get_current_context(silent=True)
    if ctx is None:
        return _OUTSIDE
    root = ctx.find_root()
    if not isinstance(root.obj, GlobalOpts):
        root.obj = GlobalOpts()
    return root.obj

# -- choices (typer shows them in --help and completes them; tests check they equal the
# shared vocabulary: wmbench.vocabulary) --------------------------------------------
TimingChoice = Literal[TIMINGS]  # type: ignore[valid-type]
# A built-in family (CONTROLLERS), a plug-in's or a learned policy's name, or
# module:Class(key=value): any text, resolved by wmbench.controllers.registry.
ControllerChoice = str
ModeChoice = Literal[MODES]  # type: ignore[valid-type]


# -- completion of comma-separated names (observers, conditions, metrics, ...) --------
def _complete_items(incomplete: str, names: Iterable[str]) -> list[str]:
    head, sep, last = incomplete.rpartition(",")
    prefix = head + sep
    return [prefix + n for n in dict.fromkeys(names) if n.startswith(last)]


def _quietly(fn: Callable[[], Iterable[str]]) -> list[str]:
    try:
        return list(fn())
    except Exception:  # completion must never print a traceback into the shell
        return []


def complete_observers(incomplete: str) -> list[str]:
    def names():
        from wmbench.observers import registry

        return [*registry.groups(), *registry.known_names()]

    return _complete_items(incomplete, _quietly(names))


def complete_controllers(incomplete: str) -> list[str]:
    def names():
        from wmbench.controllers import registry

        return registry.known_names()

    return _complete_items(incomplete, _quietly(names))


def complete_conditions(incomplete: str) -> list[str]:
    def names():
        from wmbench.config import load_conditions

        t = load_conditions()
        return [*t.groups, *t.conditions]

    return _complete_items(incomplete, _quietly(names))


def complete_metrics(incomplete: str) -> list[str]:
    def names():
        from wmbench.runs.kinds import list_metrics

        return [m.name for m in list_metrics()]

    return _complete_items(incomplete, _quietly(names))


def complete_scenarios(incomplete: str) -> list[str]:
    def names():
        from wmbench.scenario import scenario_names

        return scenario_names()

    return [n for n in _quietly(names) if n.startswith(incomplete)]


def complete_model_names(incomplete: str) -> list[str]:
    def names():
        from wmbench.learned.zoo import load_zoo

        zoo = load_zoo()
        return [*zoo.groups, *zoo.names()]

    return _complete_items(incomplete, _quietly(names))


def complete_kinds(incomplete: str) -> list[str]:
    from wmbench.runs.kinds import table_names

    return [k for k in table_names() if k.startswith(incomplete)]


# -- seeds: N (0..N-1) or an explicit list / ranges ------------------------------------
def parse_seeds(text: str | int) -> tuple[int, ...]:
    """--seeds: N (0..N-1) or a list of seeds and ranges (wmbench.runs.base.parse_seeds)."""
    from wmbench.runs.base import parse_seeds as parse

    return parse(text)


def seeds_text(seeds: Sequence[int]) -> str:
    """The --seeds value that gives ``seeds``: 'N' for 0..N-1, else ranges ('0-9,20')."""
    from wmbench.runs.base import seeds_label

    s = tuple(seeds)
    return str(len(s)) if s == tuple(range(len(s))) else seeds_label(s)


def seeds_title(seeds: Sequence[int]) -> str:
    """'10 seeds', '11 seeds 0-9,20' (for table titles)."""
    s = tuple(seeds)
    text = seeds_text(s)
    return f"{len(s)} seeds" + ("" if text == str(len(s)) else f" {text}")


def seed_count(text: str | int, option: str = "--seeds") -> int:
    """A seed set that must be 0..N-1 (a study design, the report): N."""
    s = parse_seeds(text)
    if s != tuple(range(len(s))):
        raise WmbenchError(f"{option} must be the seeds 0..N-1 here (a count N or 0-(N-1)), "
                           f"got {str(text)!r}")
    return len(s)


# -- option types used by several commands -------------------------------------------
Seeds = Annotated[str, typer.Option(
    "--seeds", metavar="N|LIST", help="Evaluation seeds per condition: N for 0..N-1, or a "
    "list of seeds and ranges such as 0-9,20.")]
Force = Annotated[bool, typer.Option("--force", help="Recompute even if cached.")]
DryRun = Annotated[bool, typer.Option(
    "--dry-run", help="Say what would run and why (cached, missing, stale: reason); run "
    "nothing.")]
Json = Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout (JSON).")]
Csv = Annotated[bool, typer.Option("--csv", help="The table as CSV on stdout.")]
Full = Annotated[bool, typer.Option(
    "--full", help="The full per-condition table (default: a compact summary when the "
    "result is large; --json always has everything).")]
Quiet = Annotated[bool, typer.Option(
    "--quiet", "-q", help="Print nothing but errors (--json / --csv output is still "
    "written).")]
Conditions = Annotated[str, typer.Option(
    "--conditions", "-c", help="Condition names and groups, comma-separated "
    "(e.g. nominal,sweep24,compound).", autocompletion=complete_conditions)]
ConditionsFile = Annotated[Path | None, typer.Option(
    "--conditions-file", help="A conditions TOML of your own (default: conditions.toml of "
    "$WMBENCH_CONFIGS, ./configs or the package's defaults).")]
Observers = Annotated[str, typer.Option(
    "--observers", "-o", help="Observer names and groups, comma-separated (e.g. dr,ekf or "
    "core), or module:Class / module:Class(key=value) for your own.",
    autocompletion=complete_observers)]
Timing = Annotated[TimingChoice, typer.Option(
    "--timing", help="Timing convention of sensing and control (see docs/protocols.md).")]
Steps = Annotated[int | None, typer.Option(
    "--steps", help="Episode length in steps (default: the scenario's).")]
Controller = Annotated[ControllerChoice | None, typer.Option(
    "--controller", help="Controller of the episodes (default: the scenario's): a built-in "
    "family (" + "|".join(CONTROLLERS) + ") with the scenario's parameters, a learned "
    "policy (bc), a plug-in's name or module:Class(key=value).",
    autocompletion=complete_controllers)]
Scenario = Annotated[str | None, typer.Option(
    "--scenario", "-s", help="World and task: a scenario name (wmbench scenarios) or a TOML "
    "file (default: paper).", autocompletion=complete_scenarios)]
def store_path(value: str | Path | None) -> Path | None:
    """The --store value as a path; an empty one is an error (Path('') would be '.', the
    current folder: a project's files are no store)."""
    if value is None or isinstance(value, Path):
        return value
    if not value.strip():
        raise WmbenchError("the store path is empty: give --store PATH (or leave it out "
                           "for ./artifacts)")
    return Path(value)


StoreOpt = Annotated[str | None, typer.Option(
    "--store", help="Artifact store root; the same as the global --store (given here, it "
    "wins).")]


_STORE_PARAM = "store_after_command"


class Terminated(KeyboardInterrupt):
    """SIGTERM (see wmbench.cli.main): handled as Ctrl-C, exit code 143."""


def machine_out():
    """Where machine-readable output goes: the real standard output (see machine_stdout)."""
    return opts().out if opts().out is not None else sys.stdout


@contextmanager
def machine_stdout(active: bool) -> Iterator[None]:
    """While a --json/--csv/--latex command runs, standard output carries only what it
    emits (machine_out): anything else written to stdout, by Python (``print``) or below
    it (a C library, ``os.write(1)``; worker processes started meanwhile inherit it), goes
    to stderr."""
    if not active:
        yield
        return
    real = sys.stdout
    try:
        fd = real.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream (tests): no fd 1
        fd = None
    saved = None
    out = real
    if fd == 1:
        real.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
        out = open(saved, "w", encoding=getattr(real, "encoding", None) or "utf-8",
                   closefd=False)
    opts().out, sys.stdout = out, sys.stderr
    try:
        yield
    finally:
        sys.stdout, opts().out = real, None
        if saved is not None:
            try:
                out.flush()
            finally:
                os.dup2(saved, 1)
                os.close(saved)


def _internal(e: BaseException) -> str:
    """One line for an error no check named: what it was, and where to see more."""
    if isinstance(e, MemoryError):
        what = "out of memory"
    elif isinstance(e, RecursionError):
        what = "input nested too deeply (RecursionError)"
    elif isinstance(e, OSError) and e.strerror:
        what = f"{e.strerror}" + (f": {e.filename}" if e.filename else "")
    else:
        msg = " ".join(str(e).split())[:200]
        what = f"{type(e).__name__}: {msg}" if msg else type(e).__name__
    return f"{what} (rerun with --debug for the traceback)"


def _click_error(e: BaseException) -> bool:
    try:  # typer >= 0.2x vendors click
        from typer._click.exceptions import ClickException
    except ImportError:  # pragma: no cover - typer on top of click
        from click.exceptions import ClickException
    return isinstance(e, ClickException | typer.Exit | typer.Abort)


def _show_warnings(caught: list, quiet: bool) -> None:
    """Warnings a command's computation raised (numpy's RuntimeWarnings on a degenerate
    input, ...), once each, one line each; none when it failed (its error line says it)."""
    if quiet:
        return
    seen = set()
    for w in caught:
        line = f"warning: {_one_line(str(w.message))} ({w.category.__name__})"
        if line not in seen:
            seen.add(line)
            stderr.print(escape(line), highlight=False, soft_wrap=True)


INT64 = (-(2**63), 2**63 - 1)
# Upper bounds of integer options whose meaning bounds them (lower bounds: where each is
# used, with its own message); every other integer option: a 64-bit integer, so no value
# reaches numpy or the OS that they cannot hold (an OverflowError).
INT_BOUNDS = {"stride": 100_000, "warmup": 100_000, "H": 100_000, "limit": 1_000_000_000,
              "persist": 100_000}


def check_ints(kwargs: dict[str, Any]) -> None:
    """Every integer option within its bounds (see INT_BOUNDS), else one WmbenchError."""
    for name, v in kwargs.items():
        if not isinstance(v, int) or isinstance(v, bool):
            continue
        lo, hi = INT64[0], INT_BOUNDS.get(name, INT64[1])
        if not lo <= v <= hi:
            shown = str(v) if len(str(v)) <= 24 else str(v)[:21] + "..."
            flag = "--" + name.replace("_", "-")
            raise WmbenchError(f"{flag} must be {'<= ' + str(hi) if v > hi else '>= ' + str(lo)}"
                               f", got {shown}")


def cli_command(fn: Callable) -> Callable:
    """Known errors -> one line on stderr and exit 2; Ctrl-C -> exit 130, nothing half-written.

    Every other error is one line too (exit 2): a traceback only with --debug. While
    --json/--csv/--latex output is asked for, stdout carries only that output
    (:func:`machine_stdout`). Warnings are shown once each after a command that succeeded,
    never before an error line.

    Also gives every command a ``--store`` option (the global one, accepted after the
    subcommand too) and the store footer: the store a command used, on stderr, with a
    warning when it does not exist (see :func:`store_footer`)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import warnings

        store = kwargs.pop(_STORE_PARAM, None)
        quiet = bool(kwargs.get("quiet"))
        opts().quiet = quiet
        machine = any(bool(kwargs.get(k)) for k in ("json", "csv", "latex"))
        caught: list = []
        try:
            if store is not None:
                opts().store = store_path(store)
            if isinstance(opts().store, str):  # the global option, checked here
                opts().store = store_path(opts().store)
            check_ints(kwargs)
            with machine_stdout(machine), warnings.catch_warnings(record=not opts().debug) \
                    as rec:
                out = fn(*args, **kwargs)
                caught = list(rec or [])
        except WmbenchError as e:
            if opts().debug:
                raise
            stderr.print(f"[bold red]error:[/] {escape(_one_line(str(e)))}", highlight=False,
                         soft_wrap=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt as e:
            what = "terminated" if isinstance(e, Terminated) else "interrupted"
            stderr.print(f"{what}: completed artifacts were kept, no partial artifact was "
                         "written")
            raise typer.Exit(143 if isinstance(e, Terminated) else 130) from None
        except typer.Exit as e:
            if e.exit_code in (0, 1):
                store_footer(quiet, machine)
            raise
        except SystemExit:
            raise
        except BaseException as e:  # a bug, or something no check foresaw: one line still
            if opts().debug or _click_error(e):
                raise
            stderr.print(f"[bold red]error:[/] {escape(_internal(e))}", highlight=False,
                         soft_wrap=True)
            raise typer.Exit(2) from None
        finally:
            opts().close_executors()
        _show_warnings(caught, quiet)
        store_footer(quiet, machine)
        return out

    sig = inspect.signature(fn, eval_str=True)
    if _STORE_PARAM not in sig.parameters:
        extra = inspect.Parameter(_STORE_PARAM, inspect.Parameter.KEYWORD_ONLY, default=None,
                                  annotation=StoreOpt)
        wrapper.__signature__ = sig.replace(parameters=[*sig.parameters.values(), extra])
    return wrapper


def store_footer(quiet: bool, machine: bool = False) -> None:
    """The store the command used (stderr): ``store: PATH``, ``(new)`` when this command
    created it; a warning when it does not exist. Nothing with --quiet; with --json/--csv
    only the warning (the JSON names the store itself)."""
    root = opts().store_root
    if root is None or quiet:
        return
    where = str(root.absolute())
    if not root.exists():
        stderr.print(f"warning: store {escape(where)} does not exist (nothing is stored there "
                     "yet); --store PATH or $WMBENCH_STORE names another", highlight=False,
                     soft_wrap=True)
    elif not machine:
        stderr.print(f"store: {escape(where)}" + ("" if opts().store_existed else " (new)"),
                     style="dim", highlight=False, soft_wrap=True)


def store_json() -> dict[str, Any] | None:
    root = opts().store_root
    if root is None:
        return None
    return {"path": str(root.absolute()), "exists": root.exists()}


def _one_line(s: str) -> str:
    return " ".join(s.split())


class RichReporter(Reporter):
    """Progress bars (stderr, transient) and notes, silenced by --quiet or --json; warnings
    (stderr), silenced by --quiet only."""

    def __init__(self, quiet: bool, warnings: bool | None = None):
        self.quiet = quiet
        self.warnings = (not quiet) if warnings is None else warnings

    def note(self, msg: str) -> None:
        if not self.quiet:
            stderr.print(escape(msg), highlight=False)

    def warn(self, msg: str) -> None:
        if self.warnings:
            stderr.print(f"warning: {escape(msg)}", highlight=False)

    def finished(self, kind: str, label: str, done: int, total: int, wall_s: float) -> None:
        # where a bar is drawn it shows the progress; into a pipe or a log, a line per
        # unit says that long work is moving (and what took the time)
        if self.quiet or self._bars():
            return
        stderr.print(f"[{done}/{total}] {kind} {escape(label)} written ({wall_s:.1f} s)",
                     highlight=False, soft_wrap=True)

    def _bars(self) -> bool:
        return bool(stderr.is_terminal and _isatty(sys.stderr))

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        # Bars only on a terminal (never into a pipe or a log), transient (erased when
        # done), and never capturing stdout: piped tables get no blank or bar lines.
        if self.quiet or not self._bars():
            yield lambda n=1: None
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn(
                "{task.completed}/{task.total}"), TimeElapsedColumn(), console=stderr.real(),
                transient=True, redirect_stdout=False, redirect_stderr=False) as bar:
            task = bar.add_task(escape(description), total=total)
            yield lambda n=1: bar.advance(task, n)


def _isatty(f) -> bool:
    """The real stream is a terminal (FORCE_COLOR or TTY_COMPATIBLE make rich treat a
    pipe as one; a bar drawn into a pipe or a make log leaves lines behind)."""
    try:
        return f.isatty()
    except (AttributeError, ValueError):
        return False


def get_store():
    from wmbench.store import Store

    store = Store(opts().store)
    if opts().store_root is None:
        opts().store_root = Path(store.root)
        opts().store_existed = opts().store_root.exists()
    return store


def get_executor():
    from wmbench import environment
    from wmbench.runs.execute import make_executor


    scheduler = opts().scheduler or environment.get(environment.SCHEDULER)
    jobs_count()  # checked (and capped, saying so) before anything starts
    ex = make_executor(opts().jobs, scheduler)
    opts().executors.append(ex)
    return ex


def jobs_count() -> int:
    """Workers of a command: ``--jobs N`` (0 = every core), at most the cores (a larger N
    gets one warning line), else one. The one rule for planned runs (get_executor) and for
    commands that are not (a report's figure processes and query threads)."""
    from wmbench.runs.execute import worker_count

    jobs = opts().jobs
    if jobs is None:
        return 1
    n = worker_count(jobs)
    if jobs > n and not opts().jobs_warned and not opts().quiet:
        opts().jobs_warned = True
        stderr.print(f"warning: --jobs {jobs} is more than the {n} cores here; using {n}",
                     highlight=False)
    return n


def get_budget() -> int:
    from wmbench.runs.execute import DEFAULT_BUDGET

    return parse_bytes(opts().max_memory) if opts().max_memory else DEFAULT_BUDGET


def parse_bytes(text: str) -> int:
    """'512M', '2G', '1.5GB', '1000000' -> bytes."""
    t = str(text).strip().upper().removesuffix("B").removesuffix("I")
    mult = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    try:
        v = float(t[:-1]) * mult[t[-1]] if t and t[-1] in mult else float(t)
    except ValueError:
        raise WmbenchError(f"--max-memory: expected a size like 512M or 2G, got {text!r}") from None
    if not 16 << 20 <= v <= 1 << 50:
        raise WmbenchError(f"--max-memory must be at least 16M, got {text!r}")
    return int(v)


def emit_json(obj: Any, with_store: bool = True) -> None:
    """JSON on stdout; NaN and +-inf are null (wmbench.jsonsafe). An object gets
    ``store`` (path, exists) when the command used a store (unless ``with_store`` is
    False: an object keyed by names)."""
    from wmbench.jsonsafe import dumps

    st = store_json()
    if with_store and isinstance(obj, dict) and st is not None and "store" not in obj:
        obj = {**obj, "store": st}
    machine_out().write(dumps(obj) + "\n")


def emit_csv(columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """CSV on stdout (wmbench.tables.to_csv; numbers at full precision)."""
    from wmbench.tables import to_csv

    out = machine_out()
    out.flush()
    out.write(to_csv(list(columns), list(rows), digits=None))


def emit_records_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None
                     ) -> None:
    """CSV of a list of dicts (columns: ``columns`` or the union of keys, in order);
    nested values (lists, dicts) as JSON text."""
    from wmbench.jsonsafe import dumps

    cols = list(columns) if columns is not None else list(dict.fromkeys(
        k for r in rows for k in r))

    def cell(v):
        return dumps(v, None) if isinstance(v, list | dict | tuple) else v

    emit_csv(cols, [[cell(r.get(c)) for c in cols] for r in rows])


def one_output(**flags: bool) -> None:
    """At most one machine-readable output flag (e.g. --json, --csv, --latex)."""
    given = [f"--{k}" for k, v in flags.items() if v]
    if len(given) > 1:
        raise WmbenchError(f"give {' or '.join(given)}, not "
                           + ("both" if len(given) == 2 else "several"))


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


STYLE = {"cached": "green", "computed": "cyan", "missing": "yellow", "stale": "yellow",
         "damaged": "red", "forced": "magenta", "blocked": "red", "failed": "red"}


def print_status_table(rows: list[tuple[Any, str, str]], title: str = "artifacts") -> None:
    """rows: (unit, status, reason); fitted to the terminal (wmbench.cli.fit: labels and
    reasons wrap, keys are never cut)."""
    why = any(r for _, _, r in rows)
    columns = [Column("kind", "left", key=True), Column("unit", "left", key=True, wrap=True),
               Column("key", "left", key=True), Column("status", "left")]
    if why:
        columns.append(Column("why", "left", wrap=True))
    out = []
    for u, status, reason in rows:
        cells = [u.kind, escape(u.label), u.key, f"[{STYLE.get(status, '')}]{status}[/]"]
        if why:
            cells.append(escape(reason))
        out.append(cells)
    print_fitted(escape(title), columns, out, show_edge=False)


def report_statuses(res, quiet: bool) -> None:
    if quiet:
        return
    stderr.print(f"{res.n_cached} cached (cache hit), {res.n_computed} computed", highlight=False)


def statuses_json(res) -> list[dict[str, Any]]:
    return [{"kind": u.kind, "key": u.key, "unit": u.label, "status": s}
            for u, s in zip(res.units, res.status, strict=True)]


def print_plan(pl, as_json: bool, quiet: bool = False) -> None:
    """--dry-run: every unit the command needs, its status and the reason (DVC status style)."""
    steps = pl.steps
    if as_json:
        emit_json({"dry_run": True, "artifacts": [
            {"kind": s.unit.kind, "key": s.unit.key, "unit": s.unit.label, "status": s.shown,
             "reason": s.reason, "command": pl.command(s)} for s in steps]})
        return
    if quiet:
        return
    print_status_table([(s.unit, s.shown, s.reason) for s in steps], "dry run: nothing computed")
    todo = sum(s.status not in ("cached", "blocked") for s in steps)
    blocked = sum(s.status == "blocked" for s in steps)
    stdout.print(f"{todo} unit(s) would be computed, {len(steps) - todo - blocked} are cached"
                 + (f", {blocked} blocked" if blocked else "") + ".", highlight=False)


def eval_options(steps: int | None, timing: str, controller: str | None,
                 scenario: str | None = None):
    from wmbench.api import episode

    return episode(scenario, steps, timing, controller, store=get_store())


def run_kwargs(quiet: bool, as_json: bool = False) -> dict[str, Any]:
    """Store, executor, reporter and memory budget from the global options."""
    return {"store": get_store(), "executor": get_executor(),
            "reporter": RichReporter(quiet or as_json, warnings=not quiet),
            "budget": get_budget()}
