"""diff STORE_A STORE_B: which artifacts and which summary numbers differ (as dvc metrics diff)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from wmbench.cli.common import (
    Json,
    Quiet,
    cli_command,
    emit_csv,
    emit_json,
    escape,
    one_output,
    opts,
    stderr,
)

if TYPE_CHECKING:
    from wmbench.store.diff import StoreDiff

CSV_COLS = ("status", "kind", "key_a", "key_b", "label", "where", "number", "a", "b",
            "delta")


def _rows(d: StoreDiff) -> list[dict[str, Any]]:
    """One flat record per difference (the CSV, and the JSON's ``rows``)."""
    out: list[dict[str, Any]] = []
    for status, arts in (("only_a", d.only_a), ("only_b", d.only_b)):
        for x in arts:
            out.append({"status": status, "kind": x.kind,
                        "key_a": x.key if status == "only_a" else None,
                        "key_b": x.key if status == "only_b" else None, "label": x.label})
    for c in d.changed:
        base = {"kind": c.kind, "key_a": c.key_a, "key_b": c.key_b, "label": c.label}
        for n in c.numbers:
            out.append({"status": "changed", **base, "where": n.where, "number": n.number,
                        "a": n.a, "b": n.b, "delta": n.delta})
        for status, wheres in (("row_only_a", c.rows_only_a), ("row_only_b", c.rows_only_b)):
            out += [{"status": status, **base, "where": w} for w in wheres]
        if not (c.numbers or c.rows_only_a or c.rows_only_b):
            out.append({"status": "bytes_differ", **base})
    return out


def _short(where: str) -> str:
    """``observer=ekf, condition=nominal`` as ``ekf, nominal`` (the table's header says
    which columns; --json and --csv keep the names)."""
    return ", ".join(p.split("=", 1)[-1] for p in where.split(", "))


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.6g}"


def _print(d: StoreDiff) -> None:
    from wmbench.cli.fit import Column, print_fitted

    if d.only_a or d.only_b:
        cols = [Column("in", "left", key=True), Column("kind", "left", key=True),
                Column("key", "left", key=True), Column("what", "left", wrap=True)]
        print_fitted("artifacts in one store only", cols, [
            [side, x.kind, x.key, escape(x.label)]
            for side, arts in (("A", d.only_a), ("B", d.only_b)) for x in arts], show_edge=False)
    if d.changed:
        # the row names the unit (observer, condition, metric, ...): no label column
        cols = [Column("kind", "left", key=True), Column("key", "left", key=True),
                Column("row", "left", wrap=True),
                Column("number", "left", key=True), Column("A"), Column("B"),
                Column("change")]
        rows = []
        for c in d.changed:
            key = c.key_a if c.key_a == c.key_b else f"{c.key_a} -> {c.key_b}"
            for n in c.numbers:
                delta = n.delta
                rows.append([c.kind, key, escape(_short(n.where)), escape(n.number),
                             _num(n.a), _num(n.b),
                             "-" if delta is None else f"{delta:+.3g}"])
            for side, wheres in (("A", c.rows_only_a), ("B", c.rows_only_b)):
                rows += [[c.kind, key, escape(_short(w)), f"(row in {side} only)",
                          "", "", ""] for w in wheres]
            if not (c.numbers or c.rows_only_a or c.rows_only_b):
                rows.append([c.kind, key, escape(c.label), "(bytes differ; no summary "
                             "number changed)", "", "", ""])
        print_fitted("numbers that changed (A -> B; means over seeds; row: observer, "
                     "condition, metric, ... as the kind has them)", cols, rows, show_edge=False)


def register(app: typer.Typer) -> None:
    @app.command()
    @cli_command
    def diff(store_a: Annotated[Path, typer.Argument(help="The first store's folder (A).")],
             store_b: Annotated[Path, typer.Argument(help="The second store's folder (B).")],
             tol: Annotated[float, typer.Option(
                 "--tol", min=0.0, help="Report a number only when it changed by more than "
                 "this (absolute).")] = 0.0,
             json: Json = False,
             csv: Annotated[bool, typer.Option(
                 "--csv", help="Every difference as a CSV row on stdout (numbers at full "
                 "precision).")] = False,
             quiet: Quiet = False,
             ) -> None:
        """Which artifacts are in one store and not the other, and for units in both
        whose bytes differ (same key, or the same unit under another key), which summary
        numbers changed: per kind, the means over seeds of every number per observer x
        condition (metric for rank tables, H and k for rollouts: pos@H). Both stores are
        read through verified reads; nothing is written."""
        from wmbench import api

        one_output(json=json, csv=csv)
        d = api.diff(store_a, store_b, tolerance=tol)
        for side, probs in (("A", d.damaged_a), ("B", d.damaged_b)):
            for p in probs:
                stderr.print(f"warning: {side}: skipping damaged {escape(p)}",
                             highlight=False, soft_wrap=True)
        rows = _rows(d)
        if json:
            return emit_json({"store_a": str(d.store_a), "store_b": str(d.store_b),
                              "same": d.same, "only_a": len(d.only_a),
                              "only_b": len(d.only_b), "changed": len(d.changed),
                              "rows": rows}, with_store=False)
        if csv:
            return emit_csv(CSV_COLS, [[r.get(c) for c in CSV_COLS] for r in rows])
        if quiet or opts().quiet:
            return
        _print(d)
        stderr.print(f"{d.same} identical, {len(d.changed)} changed, {len(d.only_a)} only "
                     f"in A ({escape(str(d.store_a))}), {len(d.only_b)} only in B "
                     f"({escape(str(d.store_b))})", highlight=False, soft_wrap=True)
