"""artifacts list|show|verify|gc, sql: look inside the store (and keep it sound)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from wmbench import jsonsafe
from wmbench.cli.common import (
    Csv,
    Json,
    cli_command,
    complete_conditions,
    complete_kinds,
    complete_observers,
    emit_json,
    emit_records_csv,
    escape,
    fmt,
    get_store,
    machine_out,
    one_output,
    opts,
    stderr,
    stdout,
)
from wmbench.errors import WmbenchError

if TYPE_CHECKING:
    from rich.table import Table

artifacts_app = typer.Typer(help="List, inspect, verify and remove stored artifacts.",
                            no_args_is_help=True)

Kind = Annotated[str | None, typer.Option(
    "--kind", help="Only this kind (trajectories, replay, closedloop, ...).",
    autocompletion=complete_kinds)]
Kinds = Annotated[str | None, typer.Option(
    "--kind", help="Only these kinds, comma-separated (trajectories, replay, closedloop, "
    "...).", autocompletion=complete_kinds)]
Keys = Annotated[str | None, typer.Option(
    "--key", help="Only these keys, comma-separated (a unique prefix works).")]
ObserverNames = Annotated[str | None, typer.Option(
    "--observer", help="Only artifacts of these observers (names, comma-separated; a "
    "checkpoint's observer is its model).", autocompletion=complete_observers)]
ConditionNames = Annotated[str | None, typer.Option(
    "--condition", help="Only artifacts of these conditions (names, comma-separated).",
    autocompletion=complete_conditions)]
DryRunRm = Annotated[bool, typer.Option(
    "--dry-run", help="Say what would be removed and why; remove nothing.")]
LIST_COLS = ("kind", "key", "created", "rows", "bytes", "wall_s", "label", "scenario",
             "controller")


def plain_errors(fn: Callable) -> Callable:
    """Like cli_command's handler, but the message is printed literally (never as rich
    markup), so a name such as ``[/]`` in an error cannot break the error line."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except WmbenchError as e:
            if opts().debug:
                raise
            from rich.text import Text

            stderr.print(Text.assemble(("error:", "bold red"), " ", str(e)), highlight=False,
                         soft_wrap=True)
            raise typer.Exit(2) from None

    return wrapper


def _split(v: str | None) -> list[str]:
    return [x.strip() for x in (v or "").split(",") if x.strip()]


def _kinds(v: str | None) -> list[str]:
    """--kind names, each checked (an empty --kind is an error, not 'every kind')."""
    from wmbench.store.store import check_kind

    if v is None:
        return []
    return [check_kind(k) for k in (_split(v) or [v])]


def say(msg: str) -> None:
    """One line on stdout, literally (no markup, no wrapping)."""
    from rich.text import Text

    stdout.print(Text(msg), highlight=False, soft_wrap=True)


def warn_problem(p) -> None:
    from rich.text import Text

    stderr.print(Text(p.warning()), highlight=False, soft_wrap=True)


def _what(m: dict[str, Any]) -> str:
    if m.get("label") is not None:
        return str(m["label"])
    cfg = m.get("config")
    if not isinstance(cfg, dict):
        return ""
    names = []
    for part in ("observer", "condition"):
        v = cfg.get(part)
        if isinstance(v, dict) and v.get("name") is not None:
            names.append(str(v["name"]))
    if "seeds" in cfg:
        names.append(f"{cfg['seeds']} seeds")
    return ", ".join(names)


def _settings(m: dict[str, Any], by_key: dict[str, dict], depth: int = 0
              ) -> tuple[str | None, str | None]:
    """(scenario, controller) of an artifact: its episode's, else its config's scenario,
    else those of its first input (a replay's trajectories, a rank table's scores)."""
    cfg = m.get("config") if isinstance(m.get("config"), dict) else {}
    ep = cfg.get("episode")
    if isinstance(ep, dict):
        sc = ep.get("scenario")
        return (sc.get("name") if isinstance(sc, dict) else sc), ep.get("controller")
    sc = cfg.get("scenario")
    if sc is not None:
        name = sc.get("name") if isinstance(sc, dict) else sc
        ctrl = cfg.get("controller")
        return (None if name is None else str(name)), (None if ctrl is None else str(ctrl))
    inputs = m.get("inputs")
    if depth < 4 and isinstance(inputs, dict):
        for key in inputs.values():
            up = by_key.get(key) if isinstance(key, str) else None
            if up is not None:
                return _settings(up, by_key, depth + 1)
    return None, None


@artifacts_app.command("list")
@cli_command
@plain_errors
def list_artifacts(kind: Kinds = None, key: Keys = None, observer: ObserverNames = None,
                   condition: ConditionNames = None, json: Json = False,
                   csv: Csv = False) -> None:
    """Every valid artifact in the store, oldest first (damaged ones: one warning each),
    with the scenario and controller it was made in; the filters select as `artifacts rm`
    does."""
    from wmbench.runs.kinds import kind_info
    from wmbench.store.cleanup import select

    one_output(json=json, csv=csv)
    store = get_store()
    kinds = _kinds(kind)
    scan = store.scan(kinds[0] if len(kinds) == 1 else None)
    for p in scan.problems:
        warn_problem(p)
    rows = [v.manifest for v in scan.artifacts]
    if kinds or key or observer or condition:
        chosen = {(d.kind, d.key) for d in select(scan, kinds, _split(key), _split(observer),
                                                 _split(condition), kind_info())}
        rows = [m for m in rows if (m["kind"], m["key"]) in chosen
                and (not kinds or m["kind"] in kinds)]
    by_key = {v.manifest["key"]: v.manifest for v in scan.artifacts}
    rows = [dict(zip(("scenario", "controller"), _settings(m, by_key), strict=True)) | m
            for m in rows]
    if json:
        return emit_json({"artifacts": [{k: m.get(k) for k in LIST_COLS} for m in rows]})
    if csv:
        return emit_records_csv([{**m, "label": _what(m)} for m in rows], LIST_COLS)
    from wmbench.cli.fit import Column, print_fitted

    columns = [Column("kind", "left", key=True), Column("key", "left", key=True),
               Column("what", "left", key=True, wrap=True), Column("scenario", "left"),
               Column("controller", "left"), Column("rows"), Column("wall s"),
               Column("created", "left", wrap=True)]
    print_fitted(escape(f"artifacts in {store.root}"), columns, [
        [escape(str(x)) for x in (m["kind"], m["key"], _what(m), m["scenario"] or "-",
                                  m["controller"] or "-", m["rows"])]
        + [fmt(m.get("wall_s")), escape(str(m.get("created")).replace("T", " "))]
        for m in rows])
    say(f"{len(rows)} artifact(s)")


@artifacts_app.command("show")
@cli_command
@plain_errors
def show_artifact(key: Annotated[str, typer.Argument(
        help="Artifact key (a unique prefix works), KIND/KEY as commands print it "
        "(rank/KEY, rank_conditions/KEY) or the artifact's file path.")],
                  json: Json = False, csv: Annotated[bool, typer.Option(
                      "--csv", help="The artifact's whole table as CSV on stdout.")] = False,
                  ) -> None:
    """Manifest and first rows of one artifact (verified first)."""
    from rich.table import Table
    from rich.text import Text

    one_output(json=json, csv=csv)
    store = get_store()
    kind, full = _find(store, key)
    store.check(kind, full)
    man = store.manifest(kind, full)
    if json:
        return emit_json(man)
    if csv:
        table = store.read(kind, full)
        return emit_records_csv(table.to_pylist(), table.column_names)
    stdout.print_json(data=jsonsafe.to_jsonable(man))
    head = store.read(kind, full).slice(0, 5).to_pylist()
    t = Table(title=Text(f"{kind}/{full}: first rows"), title_justify="left")
    cols = list(head[0]) if head else []
    for c in cols[:12]:
        t.add_column(Text(c))
    for r in head:
        t.add_row(*[Text(fmt(r[c])) for c in cols[:12]])
    stdout.print(t)


def _find(store, text: str) -> tuple[str, str]:
    """(kind, key) of ``KEY``, ``KIND/KEY`` (what ``rank`` and the report print: the kind
    picks one of the tables sharing a key) or a path ``.../KIND/KEY.parquet|json``."""
    from wmbench.store.store import check_kind

    t = text.strip()
    for suffix in (".parquet", ".json"):
        t = t.removesuffix(suffix)
    from wmbench.store.store import PREFIX_RE

    head, sep, tail = t.rstrip("/").rpartition("/")
    if not sep or not PREFIX_RE.fullmatch(tail):
        return store.find(t if not sep else text)  # the store's own "bad artifact key"
    from wmbench.errors import did_you_mean
    from wmbench.runs.kinds import table_names

    kind = check_kind(head.rpartition("/")[2])
    if kind not in table_names():
        raise WmbenchError(f"unknown artifact kind {kind!r} in {text!r}"
                           f"{did_you_mean(kind, table_names())}; known: "
                           f"{', '.join(table_names())}")
    found_kind, full = store.find(tail)
    if kind != found_kind and not store.exists(kind, full):
        raise WmbenchError(f"no {kind} artifact with key {tail!r} in {store.root} (key "
                           f"{full} is a {found_kind} artifact)")
    return kind, full


def _still_bad(store, p) -> bool:
    """Re-check a problem just before quarantining it: a concurrent write may have
    completed or replaced the artifact since the scan."""
    from wmbench.store.store import KEY_RE

    if not KEY_RE.fullmatch(p.key):
        return True
    if store.exists(p.kind, p.key):
        try:  # every byte read again (the journal is no reason to trust it here)
            store.check(p.kind, p.key)
        except WmbenchError:
            return True
        return False
    return True


@artifacts_app.command("verify")
@cli_command
@plain_errors
def verify_artifacts(
        repair: Annotated[bool, typer.Option(
            "--repair", help="Move damaged artifacts and orphan files to "
            "<store>/.quarantine/<kind>/ (nothing is deleted); the next run of the command "
            "that made them recomputes them.")] = False,
        json: Json = False, csv: Annotated[bool, typer.Option(
            "--csv", help="The problems as CSV on stdout.")] = False,
        kind: Kind = None) -> None:
    """Check every artifact: manifest, size, sha256, Parquet footer, row count.

    Exit code 1 when something is damaged (and --repair was not given). Also removes
    temp files left by killed writes (as `artifacts gc --temp`).
    """
    from rich.table import Table
    from rich.text import Text

    one_output(json=json, csv=csv)
    store = get_store()
    if repair:
        store.require_store()
    try:
        removed = store.clean_temp()
    except WmbenchError:  # not a store (store.require_store): nothing of it is touched
        removed = []
    scan = store.scan(kind)
    problems = scan.problems
    moved: list[Path] = []
    fixed = []
    if repair:
        for p in problems:
            if _still_bad(store, p):
                moved.extend(store.quarantine(p))
                fixed.append(p)
    n_bytes = sum(v.manifest["bytes"] for v in scan.artifacts)
    kinds = sorted({v.ref.kind for v in scan.artifacts} | {p.kind for p in problems})
    if json:
        emit_json({"root": str(store.root), "ok": len(scan.artifacts), "bytes": n_bytes,
                   "kinds": kinds,
                   "problems": [{"kind": p.kind, "key": p.key, "reason": p.reason,
                                 "files": [f.name for f in p.files]} for p in problems],
                   "quarantined": [str(f) for f in moved], "temp_removed": [str(f) for f in removed]})
    elif csv:
        emit_records_csv([{"kind": p.kind, "key": p.key, "problem": p.reason,
                           "files": ", ".join(f.name for f in p.files)} for p in problems],
                         ("kind", "key", "problem", "files"))
    else:
        if problems:
            t = Table(title=Text(f"problems in {store.root}"), title_justify="left")
            for c in ("kind", "key", "problem", "files"):
                t.add_column(c)
            for p in problems:
                t.add_row(Text(p.kind), Text(p.key), Text(p.reason),
                          Text(", ".join(f.name for f in p.files)))
            stdout.print(t)
        say(f"{len(scan.artifacts)} artifact(s) intact ({n_bytes / 1e6:.1f} MB) in "
            f"{len(kinds)} kind(s); {len(problems)} damaged"
            + (f"; removed {len(removed)} temp file(s) left by killed writes" if removed else ""))
        if fixed:
            say(f"moved {len(fixed)} damaged artifact(s) ({len(moved)} file(s)) to "
                f"{store.root / '.quarantine'}; the next run of the command that made them "
                "recomputes them")
        elif problems:
            say("run wmbench artifacts verify --repair to quarantine them (nothing is deleted)")
    if problems and not repair:
        raise typer.Exit(1)


def _removal_table(doomed, title: str) -> Table:
    from rich.table import Table
    from rich.text import Text

    t = Table(title=Text(title), title_justify="left")
    for c in ("kind", "key", "what", "MB", "why"):
        t.add_column(c, justify="right" if c == "MB" else "left")
    for d in doomed:
        t.add_row(Text(d.kind), Text(d.key), Text(d.label), f"{d.bytes / 1e6:.2f}",
                  Text(d.reason))
    return t


def _remove(store, doomed, dry_run: bool, as_json: bool, extra: dict | None = None,
            verb: str = "removed", as_csv: bool = False) -> None:
    """Delete (unless dry_run) and report: a table of what and why, a count line."""
    removed = []
    if not dry_run:
        for d in doomed:
            if (store.remove_problem(d.problem) if d.problem is not None
                    else store.remove(d.kind, d.key)):
                removed.append(d)
    shown = doomed if dry_run else removed
    n_bytes = sum(d.bytes for d in shown)
    if as_json:
        return emit_json({"dry_run": dry_run, ("would_remove" if dry_run else "removed"): [
            {"kind": d.kind, "key": d.key, "label": d.label, "bytes": d.bytes,
             "reason": d.reason} for d in shown], **(extra or {})})
    if as_csv:
        return emit_records_csv([{"kind": d.kind, "key": d.key, "label": d.label,
                                  "bytes": d.bytes, "reason": d.reason} for d in shown])
    if shown:
        stdout.print(_removal_table(shown, ("would remove (dry run)" if dry_run else verb)
                                    + f" from {store.root}"))
    say(f"{'would remove' if dry_run else verb} {len(shown)} artifact(s) "
        f"({n_bytes / 1e6:.1f} MB)" + (" (dry run: nothing removed)" if dry_run else ""))


@artifacts_app.command("rm")
@cli_command
@plain_errors
def rm_artifacts(
        kind: Kinds = None, key: Keys = None, observer: ObserverNames = None,
        condition: ConditionNames = None,
        everything: Annotated[bool, typer.Option(
            "--all", help="Every artifact in the store (and damaged ones, orphan and temp "
            "files); what `make clean-store` runs.")] = False,
        dry_run: DryRunRm = False, json: Json = False, csv: Annotated[bool, typer.Option(
            "--csv", help="What was (or would be) removed, as CSV on stdout.")] = False,
        ) -> None:
    """Remove artifacts by kind, key, observer and condition (all filters must match).

    A unit's companion tables (replay_steps of a replay, ...) go with it; manifest and
    Parquet file are removed together under the store's lock, never one without the other.
    The next command that needs a removed artifact recomputes it.
    """
    from wmbench.runs.kinds import kind_info
    from wmbench.store.cleanup import Doomed, select

    one_output(json=json, csv=csv)
    kinds, keys = _kinds(kind), _split(key)
    if not (everything or kinds or keys or observer or condition):
        raise WmbenchError("say what to remove: --kind, --key, --observer, --condition "
                           "(all must match), or --all")
    if everything and (kinds or keys or observer or condition):
        raise WmbenchError("--all removes everything: give it without filters")
    for k in keys:
        from wmbench.store.store import PREFIX_RE

        if not PREFIX_RE.fullmatch(k):
            raise WmbenchError(f"bad artifact key {k!r}: keys are 20 hex digits (a unique "
                               "prefix works)")
    store = get_store()
    store.require_store()  # --store . in a project folder removes nothing of the user's
    scan = store.scan(verify=False)  # every kind: a selected unit's companions go with it
    doomed = select(scan, kinds, keys, _split(observer), _split(condition), kind_info())
    extra = {}
    if everything:
        doomed += [Doomed(p.kind, p.key, f"damaged: {p.reason}", problem=p)
                   for p in scan.problems]
        temp = store.stale_temp() if dry_run else store.clean_temp()
        extra = {("temp_would_remove" if dry_run else "temp_removed"): [str(f) for f in temp]}
    _remove(store, doomed, dry_run, json, extra, as_csv=csv)
    if everything and not dry_run:
        store.remove_empty_kind_dirs()  # known kinds only: never the user's own folders


@artifacts_app.command("gc")
@cli_command
@plain_errors
def gc_artifacts(
        temp: Annotated[bool, typer.Option(
            "--temp", help="Remove temp files left by killed writes (writer gone, or older "
            "than --max-age).")] = False,
        max_age: Annotated[float, typer.Option(
            "--max-age", min=0, help="Seconds after which a temp file is stale even if its "
            "writer's PID is alive.")] = 3600.0,
        old: Annotated[bool, typer.Option(
            "--old-versions", help="Remove artifacts of older protocol or schema versions "
            "(never a cache hit again) and everything made from them.")] = False,
        unreferenced: Annotated[bool, typer.Option(
            "--unreferenced", help="Remove artifacts that no unit of the --study files "
            "references (every design and stage, with their upstream units).")] = False,
        study: Annotated[list[Path] | None, typer.Option(
            "--study", help="A study TOML whose artifacts --unreferenced keeps (repeat for "
            "several).")] = None,
        seeds: Annotated[str | None, typer.Option(
            "--seeds", metavar="N", help="With --unreferenced: the paper design's "
            "evaluation seeds, if `study run` was given --seeds.")] = None,
        dry_run: DryRunRm = False, json: Json = False, csv: Annotated[bool, typer.Option(
            "--csv", help="What was (or would be) collected, as CSV on stdout.")] = False,
        ) -> None:
    """Collect garbage in the store: temp files, old versions, artifacts no study uses."""
    from wmbench.cli.common import seed_count

    one_output(json=json, csv=csv)
    if unreferenced and not study:
        raise WmbenchError("--unreferenced needs --study FILE: the study (or studies) whose "
                           "artifacts to keep")
    if study and not unreferenced:
        raise WmbenchError("--study goes with --unreferenced")
    if not (temp or old or unreferenced):
        raise WmbenchError("say what to collect: --temp (temp files left by killed writes), "
                           "--old-versions, --unreferenced --study FILE")
    n_seeds = seed_count(seeds) if seeds is not None else None
    store = get_store()
    store.require_store()
    temp_files: list[Path] = []
    if temp:
        temp_files = store.stale_temp(max_age) if dry_run else store.clean_temp(max_age)
    doomed = []
    if old or unreferenced:
        from wmbench.runs.kinds import kind_info
        from wmbench.store.cleanup import old_versions, with_companions
        from wmbench.store.cleanup import unreferenced as find_unreferenced
        from wmbench.study import referenced_keys

        info = kind_info()
        scan = store.scan(verify=False)
        if old:
            doomed += old_versions(scan, info)
        if unreferenced:
            keys = referenced_keys(store, [str(s) for s in study], n_seeds)
            seen = {(d.kind, d.key) for d in doomed}
            doomed += [d for d in find_unreferenced(scan, keys, [str(s) for s in study], info)
                       if (d.kind, d.key) not in seen]
        doomed = with_companions(scan, doomed, info)
    extra = {("temp_would_remove" if dry_run else "temp_removed"): [str(f) for f in temp_files]}
    if temp and not (json or csv):
        say(f"{'would remove' if dry_run else 'removed'} {len(temp_files)} temp file(s) from "
            f"{store.root}")
    if old or unreferenced or json or csv:
        _remove(store, doomed, dry_run, json, extra, verb="collected", as_csv=csv)


def _csv_table(res):
    """Columns CSV cannot hold (binary, nested, intervals) as strings (base64 / JSON)."""
    import pyarrow as pa

    t = pa.types
    arrays = []
    for col in res.columns:
        ty = col.type
        if (t.is_binary(ty) or t.is_large_binary(ty) or t.is_fixed_size_binary(ty)
                or t.is_nested(ty) or t.is_interval(ty) or t.is_duration(ty)):
            vals = [None if v is None else jsonsafe.to_jsonable(v) for v in col.to_pylist()]
            col = pa.array([v if v is None or isinstance(v, str) else jsonsafe.dumps(v, None)
                            for v in vals], pa.string())
        arrays.append(col)
    return pa.Table.from_arrays(arrays, names=res.column_names)


def register(app: typer.Typer) -> None:
    app.add_typer(artifacts_app, name="artifacts")

    @app.command()
    @cli_command
    @plain_errors
    def sql(query: Annotated[str | None, typer.Argument(
                help="SQL; each artifact kind is a view.")] = None,
            file: Annotated[Path | None, typer.Option(
                "--file", "-f", help="Read the SQL from a file ('-' for stdin).")] = None,
            json: Json = False, csv: Annotated[bool, typer.Option(
                "--csv", help="The result as CSV on stdout (Arrow's CSV writer: every "
                "column type, full precision).")] = False,
            limit: Annotated[int, typer.Option("--limit", min=0, help="Rows to print.")] = 50,
            unsafe: Annotated[bool, typer.Option(
                "--unsafe", help="Full DuckDB: file access by path (COPY TO, ATTACH, "
                "read_csv, glob, ...), extensions, settings. Off by default: the query can "
                "read only the store's views.")] = False) -> None:
        """Query the artifacts with DuckDB: views trajectories, replay, closedloop, ... .

        Read-only by default: one view per kind over the verified artifacts plus an
        `artifacts` catalogue; the query cannot read or write files by path, install or
        load extensions, or change settings (--unsafe lifts this). Damaged artifacts are
        skipped with a warning. --json writes NaN and +-inf as null.
        """
        from wmbench.store.views import query as run_query

        if query is None and file is None:
            raise WmbenchError("give the SQL as an argument or with --file")
        if query is not None and file is not None:
            raise WmbenchError("give the SQL either as an argument or with --file, not both")
        if file is not None:
            from wmbench.safeio import read_stdin, read_text

            try:  # a regular file of at most 16 MiB (never /dev/zero, never a FIFO)
                query = read_stdin("SQL") if str(file) == "-" else read_text(file, "SQL file")
            except WmbenchError as e:
                raise WmbenchError(f"cannot read --file: {e}") from None
        if not query.strip():
            raise WmbenchError("the SQL is empty")
        res = run_query(get_store(), query, unsafe=unsafe, on_problem=warn_problem)
        if json:
            return emit_json(res.to_pylist())
        if csv:
            import pyarrow.csv as pacsv

            out = machine_out()
            out.flush()
            pacsv.write_csv(_csv_table(res), out.buffer)
            return
        from rich.table import Table
        from rich.text import Text

        t = Table(show_edge=False)
        for c in res.column_names:
            t.add_column(Text(c))
        shown = res.slice(0, limit)
        for r in zip(*(c.to_pylist() for c in shown.columns), strict=True):
            t.add_row(*[Text(fmt(v, 4)) for v in r])
        stdout.print(t)
        if res.num_rows > limit:
            say(f"({res.num_rows} rows, {limit} shown; --limit N for more)")
