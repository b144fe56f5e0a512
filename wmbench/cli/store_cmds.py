"""artifacts list|show, sql: look inside the store."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from wmbench.cli.common import Json, cli_command, emit_json, fmt, get_store, stdout
from wmbench.errors import WmbenchError

artifacts_app = typer.Typer(help="List and inspect stored artifacts.", no_args_is_help=True)


@artifacts_app.command("list")
@cli_command
def list_artifacts(kind: Annotated[str | None, typer.Option(
        "--kind", help="Only this kind (trajectories, replay, closedloop, ...).")] = None,
        json: Json = False) -> None:
    """Every complete artifact in the store, oldest first."""
    store = get_store()
    rows = store.list(kind)
    if json:
        return emit_json([{k: m.get(k) for k in ("kind", "key", "created", "rows", "wall_s")}
                          for m in rows])
    t = Table(title=f"artifacts in {store.root}", title_justify="left")
    for c in ("kind", "key", "created", "rows", "wall s", "what"):
        t.add_column(c)
    for m in rows:
        cfg = m.get("config") or {}
        what = m.get("label") or ", ".join(str(v) for v in (
            (cfg.get("observer") or {}).get("name"), (cfg.get("condition") or {}).get("name"),
            f"{cfg['seeds']} seeds" if "seeds" in cfg else None) if v)
        t.add_row(m.get("kind"), m.get("key"), str(m.get("created")), str(m.get("rows")),
                  fmt(m.get("wall_s")), what)
    stdout.print(t)
    stdout.print(f"{len(rows)} artifact(s)")


@artifacts_app.command("show")
@cli_command
def show_artifact(key: Annotated[str, typer.Argument(help="Artifact key (a unique prefix works).")],
                  json: Json = False) -> None:
    """Manifest and first rows of one artifact."""
    store = get_store()
    kind, full = store.find(key)
    man = store.manifest(kind, full)
    store.check(kind, full)
    if json:
        return emit_json(man)
    stdout.print_json(data=man)
    head = store.read(kind, full).slice(0, 5).to_pylist()
    t = Table(title=f"{kind}/{full}: first rows", title_justify="left")
    cols = list(head[0]) if head else []
    for c in cols[:12]:
        t.add_column(c)
    for r in head:
        t.add_row(*[fmt(r[c]) for c in cols[:12]])
    stdout.print(t)


def register(app: typer.Typer) -> None:
    app.add_typer(artifacts_app, name="artifacts")

    @app.command()
    @cli_command
    def sql(query: Annotated[str | None, typer.Argument(
                help="SQL; each artifact kind is a view.")] = None,
            file: Annotated[Path | None, typer.Option(
                "--file", "-f", help="Read the SQL from a file ('-' for stdin).")] = None,
            json: Json = False, csv: Annotated[bool, typer.Option("--csv")] = False,
            limit: Annotated[int, typer.Option("--limit", help="Rows to print.")] = 50) -> None:
        """Query the artifacts with DuckDB: views trajectories, replay, closedloop, ... ."""
        from wmbench.store.views import query as run_query

        if (query is None) == (file is None):
            raise WmbenchError("give the SQL either as an argument or with --file, not both")
        if file is not None:
            try:
                query = sys.stdin.read() if str(file) == "-" else file.read_text()
            except OSError as e:
                raise WmbenchError(f"cannot read {file}: {e}") from None
        res = run_query(get_store(), query)
        rows = res.to_pylist()
        if json:
            return emit_json(rows)
        if csv:
            import pyarrow.csv as pacsv

            pacsv.write_csv(res, sys.stdout.buffer)
            return
        t = Table(show_edge=False)
        for c in res.column_names:
            t.add_column(c)
        for r in rows[:limit]:
            t.add_row(*[fmt(v, 4) for v in r.values()])
        stdout.print(t)
        if len(rows) > limit:
            stdout.print(f"({len(rows)} rows, {limit} shown; --limit N for more)")
