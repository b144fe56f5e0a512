"""Write a built Report as report/index.md, a self-contained index.html and PNG figures."""

from __future__ import annotations

import base64
import html
import io
import os
from datetime import UTC, datetime
from pathlib import Path

import wmbench
from wmbench.report.build import Report


def _md_table(columns: list[str], rows: list[list[str]]) -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(str(c) for c in r) + " |\n" for r in rows)


def _verdict(v: bool | None) -> str:
    return {True: "supported", False: "NOT supported", None: "undetermined"}[v]


def write_report(rep: Report, out: Path, meta: dict) -> dict[str, Path]:
    """Save figures and write index.md and index.html under ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    pngs: dict[str, bytes] = {}
    for f in rep.figures:
        buf = io.BytesIO()
        f.figure.savefig(buf, format="png", dpi=130)
        pngs[f.id] = buf.getvalue()
        _atomic_write(figdir / f"{f.id}.png", pngs[f.id])

    md = [f"# wmbench study report\n\nStudy `{meta['study']}`, {meta['seeds']} evaluation seeds "
          f"per condition; wmbench {wmbench.__version__}, git {meta.get('git') or '-'}, "
          f"made {meta['created']}. Store `{meta['store']}`. Every table and figure names "
          "the command behind it and the artifact keys it read.\n"]
    md.append("\n## The paper's conclusions, checked on our measurements\n")
    for c in rep.claims:
        md.append(f"- **{_verdict(c.supported)}**: {c.text} {c.evidence}\n")
    for t in rep.tables:
        md.append(f"\n## {t.title}\n\n{_md_table(t.columns, t.rows)}")
        if t.note:
            md.append(f"\n{t.note}\n")
        md.append(f"\nCommand: `{t.command}`  \nArtifacts: {_keys(t.keys)}\n")
    md.append("\n## Figures\n")
    for f in rep.figures:
        md.append(f"\n### {f.title}\n\n![{f.title}](figures/{f.id}.png)\n\n{f.caption}\n\n"
                  f"Command: `{f.command}`  \nArtifacts: {_keys(f.keys)}\n")
    for n in rep.notes:
        md.append(f"\n> {n}\n")
    md_text = "".join(md)
    _atomic_write(out / "index.md", md_text.encode())

    h = ["<!doctype html><html><head><meta charset='utf-8'><title>wmbench study report</title>"
         "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
         "line-height:1.45}table{border-collapse:collapse;margin:.5em 0;font-size:90%}"
         "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
         "td:first-child,th:first-child{text-align:left}code{background:#f4f4f4;padding:0 3px}"
         ".ok{color:#1a7f37}.no{color:#cf222e}img{max-width:100%}.keys{color:#666;"
         "font-size:80%}</style></head><body>",
         f"<h1>wmbench study report</h1><p>Study <code>{_e(meta['study'])}</code>, "
         f"{meta['seeds']} evaluation seeds per condition; wmbench {wmbench.__version__}, git "
         f"{_e(meta.get('git') or '-')}, made {_e(meta['created'])}.</p>",
         "<h2>The paper's conclusions, checked on our measurements</h2><ul>"]
    for c in rep.claims:
        cls = "ok" if c.supported else "no"
        h.append(f"<li><b class='{cls}'>{_verdict(c.supported)}</b>: {_e(c.text)} "
                 f"{_e(c.evidence)}</li>")
    h.append("</ul>")
    for t in rep.tables:
        h.append(f"<h2>{_e(t.title)}</h2><table><tr>"
                 + "".join(f"<th>{_e(c)}</th>" for c in t.columns) + "</tr>")
        for r in t.rows:
            h.append("<tr>" + "".join(f"<td>{_e(str(c))}</td>" for c in r) + "</tr>")
        h.append("</table>")
        if t.note:
            h.append(f"<p>{_e(t.note)}</p>")
        h.append(f"<p class='keys'>Command: <code>{_e(t.command)}</code><br>Artifacts: "
                 f"{_e(', '.join(t.keys[:12]))}{' ...' if len(t.keys) > 12 else ''}</p>")
    h.append("<h2>Figures</h2>")
    for f in rep.figures:
        b64 = base64.b64encode(pngs[f.id]).decode()
        h.append(f"<h3>{_e(f.title)}</h3><img alt='{_e(f.title)}' "
                 f"src='data:image/png;base64,{b64}'><p>{_e(f.caption)}</p>"
                 f"<p class='keys'>Command: <code>{_e(f.command)}</code></p>")
    h.append("</body></html>")
    _atomic_write(out / "index.html", "".join(h).encode())
    return {"md": out / "index.md", "html": out / "index.html", "figures": figdir}


def _keys(keys: list[str]) -> str:
    if not keys:
        return "-"
    shown = ", ".join(f"`{k}`" for k in keys[:6])
    return shown + (f" (+{len(keys) - 6} more)" if len(keys) > 6 else "")


def _e(s: str) -> str:
    return html.escape(str(s), quote=True)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
