"""Write a built Report as report/index.md, a self-contained index.html, its figures
(figures/*.png at 200 dpi, *.pdf, *.svg) and its tables (tables/*.csv, *.tex: every
table of every design and the claim table)."""

from __future__ import annotations

import base64
import html
import os
import re
from datetime import UTC, datetime
from pathlib import Path

import wmbench
from wmbench import tables as T
from wmbench.report import figures as F
from wmbench.report.build import Report, Table
from wmbench.stats.intervals import INTERVAL_LABEL, POOLED_LABEL


def _md_table(columns: list[str], rows: list[list]) -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(_md_cell(c) for c in r) + " |\n" for r in rows)


def _md_cell(c) -> str:
    return str(c).replace("|", "\\|")


def _md_commands(cmds: list[str]) -> str:
    return "  \n".join(f"`{c}`" for c in cmds) if cmds else "-"


def observer_names(rep: Report) -> list[tuple[str, str]]:
    """(display name, id) of every observer a table of the report shows, in order."""
    seen: dict[str, str] = {}
    for t in rep.tables:
        for r in t.rows:
            for c in r:
                if isinstance(c, T.Name):
                    seen.setdefault(c.id, c.shown)
    return [(shown, i) for i, shown in seen.items()]


VERDICT_CLASS = {"holds": "ok", "does not hold": "no", "not resolved": "open"}


def _est(e, d: int = 3) -> str:
    if e is None or e.value is None or e.value != e.value:
        return "-"
    if e.lo is None:
        return f"{e.value:+.{d}f}"
    return f"{e.value:+.{d}f} [{e.lo:+.{d}f}, {e.hi:+.{d}f}]"


def claim_cell(r) -> tuple[str, str, list[str]]:
    """A claim at one design: its verdict, the pooled estimate with the agreement count
    ("4/5 training seeds agree"; empty with one training seed or an exact claim), and one
    string per training seed (empty with one)."""
    pooled = _est(r.pooled)
    n = len(r.measured)
    if r.spec.kind == "exact":
        return r.verdict, f"{pooled} (exact)", []
    if n == 1:
        return r.verdict, pooled, []
    agree = f"{r.agreeing}/{n} training seeds agree"
    return r.verdict, f"{pooled}; {agree}", [f"seed {ts}: {_est(e)}"
                                             for ts, e in r.estimates.items()]


def claim_rows(rep: Report) -> tuple[list[str], list[list[str]]]:
    """The claim table: one row per claim, per design its pooled verdict and estimate,
    how many training seeds agree, and each training seed's estimate."""
    names = claim_names(rep)
    if rep.claim_columns:
        cols = ["claim", "the paper reports"] + [h for _, h in rep.claim_columns]
    else:
        sec = {s.design.name: s for s in rep.sections}
        cols = ["claim", "the paper reports"] + [
            f"{n} design ({len(sec[n].design.training_seeds)} training x {sec[n].seeds} "
            "evaluation seeds)" for n in names]
    rows = []
    for by in rep.claims.values():
        first = next(iter(by.values()))
        row = [f"{first.spec.text} ({first.spec.statistic})", first.spec.paper]
        for n in names:
            r = by.get(n)
            if r is None:
                row.append("-")
                continue
            v, pooled, seeds = claim_cell(r)
            row.append(f"**{v}**: {pooled}" + (f" ({'; '.join(seeds)})" if seeds else ""))
        rows.append(row)
    return cols, rows


VERDICT_RULE = (
    "Each claim is measured by one statistic (positive: as the paper claims). A design "
    f"with several training seeds pools them: the mean over training seeds with a {POOLED_LABEL} "
    "(training seeds resampled, and for each drawn seed its evaluation seeds, resampled "
    "within conditions and paired across observers); with one training seed, the "
    f"{INTERVAL_LABEL}. **holds**: the interval lies above zero; **does not hold**: it lies "
    "below zero; **not resolved**: it covers zero (a no-gain claim holds unless the "
    "interval lies below zero). Beside it: how many training seeds, each judged by its own "
    f"{INTERVAL_LABEL} (in brackets after 'seed N'), reach the same verdict. An exact claim "
    "has no sampling variation and is judged on its sign. See docs/statistics.md.")


def claim_names(rep: Report) -> list[str]:
    """The columns of the claim table: designs (a study) or scenarios (generalization)."""
    if rep.claim_columns:
        return [n for n, _ in rep.claim_columns]
    return [s.design.name for s in rep.sections]


def _axis(rep: Report) -> str:
    return "scenario" if rep.claim_columns else "design"


def write_report(rep: Report, out: Path, meta: dict, renderer: F.Renderer | None = None
                 ) -> dict[str, Path]:
    """Save figures and write index.md and index.html under ``out``; returns the paths.
    ``renderer``: draws the figures (default: here, one after the other)."""
    out.mkdir(parents=True, exist_ok=True)
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    pngs: dict[tuple[str, str], bytes] = {}
    widths: dict[tuple[str, str], int] = {}
    # a figure whose inputs and drawing code are those of the files already there is
    # not drawn again (F.FigureCache); the others are drawn, on the renderer's workers
    cache = F.FigureCache(figdir)
    figs = [(f"{sec.design.name}-{f.id}", f.figure) for sec in rep.sections
            for f in sec.figures]
    keys = [F.figure_key(fig) for _, fig in figs]
    files = [cache.get(stem, k) for (stem, _), k in zip(figs, keys, strict=True)]
    todo = [i for i, got in enumerate(files) if got is None]
    for i, got in zip(todo, (renderer or F.Renderer()).render([figs[i][1] for i in todo]),
                      strict=True):
        stem = figs[i][0]
        for fmt, data in got.items():
            _atomic_write(figdir / f"{stem}.{fmt}", data)
        cache.put(stem, keys[i], got)
        files[i] = got
    if todo:
        _atomic_write(cache.path, cache.encode())
    drawn = iter(files)
    for sec in rep.sections:
        for f in sec.figures:
            for fmt, data in next(drawn).items():
                if fmt == "png":
                    pngs[(sec.design.name, f.id)] = data
            # shown a third above print size (CSS px are 1/96 inch: 8 pt text is 14 px,
            # as legible as the page's), from a 200-dpi image: sharp on dense screens too
            widths[(sec.design.name, f.id)] = round(f.figure.get_figwidth() * 128)
    tabdir = write_tables(rep, out / "tables")

    designs = ", ".join(f"{s.design.name} ({len(s.design.training_seeds)} training x "
                        f"{s.seeds} evaluation seeds)" for s in rep.sections)
    ax = _axis(rep)
    what = rep.intro or f"at the designs {designs}"
    md = [f"# {rep.title}\n\nStudy `{meta['study']}` {what}; "
          f"wmbench {wmbench.__version__}, git {meta.get('git') or '-'}, made "
          f"{meta['created']}. Store `{meta['store']}`. Every table and figure names the "
          "command behind it and the artifact keys it read.\n"]
    cols, rows = claim_rows(rep)
    md.append(f"\n## The paper's conclusions, checked at each {ax}\n\n{VERDICT_RULE}\n\n")
    md.append(_md_table(cols, rows))
    md.append(f"\nClaim table as [CSV](tables/claims.csv) (one row per claim, {ax} and "
              "training seed), [LaTeX](tables/claims.tex)\n")
    names = observer_names(rep)
    if names:
        md.append("\nObservers are shown by the paper's names; commands and CSV files use "
                  "the ids: " + ", ".join(f"{a} = `{b}`" for a, b in names) + ".\n")
    for sec in rep.sections:
        d = sec.design
        md.append(f"\n# The {d.name} {ax}\n\n{_section_intro(sec, ax)}\n")
        for t in sec.tables:
            md.append(f"\n## {t.title} ({d.name} {ax})\n\n{_md_table(t.columns, t.rows)}")
            if t.note:
                md.append(f"\n{t.note}\n")
            stem = f"tables/{d.name}-{t.id}"
            md.append(f"\n{_plural('Command', t.commands)}: {_md_commands(t.commands)}  \n"
                      + (f"Artifacts: {_keys(t.keys)}  \n" if t.keys else "")
                      + f"Table as [CSV]({stem}.csv), [LaTeX]({stem}.tex)\n")
        md.append(f"\n## Figures ({d.name} {ax})\n")
        for f in sec.figures:
            stem = f"figures/{d.name}-{f.id}"
            md.append(f"\n### {f.title}\n\n![{f.title}]({stem}.png)\n\n"
                      + (f"{f.caption}\n\n" if f.caption else "")
                      + f"{_plural('Command', f.commands)}: {_md_commands(f.commands)}  \n"
                      + (f"Artifacts: {_keys(f.keys)}  \n" if f.keys else "")
                      + f"Figure as [PNG]({stem}.png), [PDF]({stem}.pdf), "
                      f"[SVG]({stem}.svg)\n")
        for n in sec.notes:
            md.append(f"\n> {n}\n")
    _atomic_write(out / "index.md", "".join(md).encode())

    _atomic_write(out / "index.html", _html(rep, meta, designs, pngs, widths).encode())
    return {"md": out / "index.md", "html": out / "index.html", "figures": figdir,
            "tables": tabdir}


def _plural(word: str, items: list) -> str:
    return word + ("s" if len(items) > 1 else "")


def _section_intro(sec, ax: str) -> str:
    """What a design (or scenario) is, once: its description and its seeds."""
    d = sec.design
    seeds = d.training_seeds
    desc = (d.description or "").strip().rstrip(".")
    every = (f"at each of its training seeds ({', '.join(map(str, seeds))})"
             if len(seeds) > 1 else f"at training seed {seeds[0]} too")
    return ((desc[0].upper() + desc[1:] + ". ") if desc else "") + (
        f"Its tables and figures are at training seed {seeds[0]} with {sec.seeds} "
        f"evaluation seeds; the claims are checked {every}.")


def table_files(t: Table, design: str) -> dict[str, str]:
    """A report table as CSV (every number at full precision, one column per quantity,
    units in the headers; observers by id) and booktabs LaTeX (the numbers as shown)."""
    caption = f"{t.title} ({design} design)" + (f". {t.note}" if t.note else "")
    return {"csv": T.to_csv(*T.csv_columns(t.columns, t.rows), digits=None),
            "tex": T.to_latex(t.columns, [[str(c) for c in r] for r in t.rows],
                              caption=caption, label=f"tab:{design}-{t.id.replace('_', '-')}")}


def claim_files(rep: Report) -> dict[str, str]:
    """The claim table: CSV one row per claim and design with the pooled verdict, estimate
    and interval (training_seed "pooled") and one per training seed with its own;
    LaTeX as in the report."""
    long_cols = ["claim_id", "claim", "statistic", "kind", "paper", "design", "training_seed",
                 "verdict", "seeds_agree", "value", "lo", "hi", "interval", "detail"]
    long_rows = []
    for cid, by in rep.claims.items():
        for dn, r in by.items():
            p, n = r.pooled, len(r.measured)
            label = "exact" if r.spec.kind == "exact" else (
                POOLED_LABEL if n > 1 else INTERVAL_LABEL)
            long_rows.append([cid, r.spec.text, r.spec.statistic, r.spec.kind, r.spec.paper,
                              dn, "pooled", r.verdict, f"{r.agreeing}/{n}", p.value, p.lo,
                              p.hi, label, ""])
            seed_label = "exact" if r.spec.kind == "exact" else INTERVAL_LABEL
            for ts, e in r.estimates.items():
                long_rows.append([cid, r.spec.text, r.spec.statistic, r.spec.kind,
                                  r.spec.paper, dn, ts, r.seed_verdicts[ts], "", e.value,
                                  e.lo, e.hi, seed_label, r.details.get(ts, "")])
    cols, rows = claim_rows(rep)
    rows = [[c.replace("**", "") for c in r] for r in rows]
    return {"csv": T.to_csv(long_cols, long_rows, digits=None),
            "tex": T.to_latex(cols, rows, caption="The paper's conclusions, checked at each "
                              f"design: pooled verdict and estimate [{POOLED_LABEL}], "
                              "training seeds agreeing, and each training seed's estimate "
                              f"[{INTERVAL_LABEL}]",
                              label="tab:claims",
                              spec="p{0.3\\linewidth}p{0.16\\linewidth}"
                              + f"p{{{0.5 / max(len(cols) - 2, 1):.2f}\\linewidth}}"
                              * (len(cols) - 2))}


def write_tables(rep: Report, tabdir: Path) -> Path:
    """tables/<design>-<id>.csv|tex for every table, tables/claims.csv|tex."""
    tabdir.mkdir(parents=True, exist_ok=True)
    for sec in rep.sections:
        for t in sec.tables:
            for ext, text in table_files(t, sec.design.name).items():
                _atomic_write(tabdir / f"{sec.design.name}-{t.id}.{ext}", text.encode())
    for ext, text in claim_files(rep).items():
        _atomic_write(tabdir / f"claims.{ext}", text.encode())
    return tabdir


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:1180px;
  margin:2em auto;padding:0 1.2em;line-height:1.45;color:#1f2328}
h1{font-size:1.7em;margin:1.4em 0 .4em;border-bottom:2px solid #d0d7de;padding-bottom:.2em}
h1:first-child{margin-top:0}
h2{font-size:1.25em;margin:1.6em 0 .3em}h3{font-size:1.05em;margin:1.4em 0 .3em}
h2 small,h3 small{color:#656d76;font-weight:normal;font-size:.8em}
nav{background:#f6f8fa;border:1px solid #d0d7de;border-radius:6px;padding:.6em 1.2em;
  font-size:90%;columns:2 22em}
nav ul{margin:.2em 0;padding-left:1.2em}nav>ul{padding-left:0;list-style:none}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;margin:.5em 0;font-size:88%;font-variant-numeric:tabular-nums}
td,th{border:1px solid #d0d7de;padding:3px 8px;text-align:right;vertical-align:top}
th{background:#f6f8fa}
td:first-child,th:first-child{text-align:left;white-space:nowrap}
td.paper,th.paper{color:#656d76;background:#fafbfc}td.text,th.text{text-align:left}
table.claims td,table.claims th{text-align:left}
table.claims td:first-child{white-space:normal;min-width:18em}
.est{white-space:nowrap}
code{background:#f4f4f4;padding:0 3px;font-size:90%;overflow-wrap:anywhere}
.ok{color:#1a7f37}.no{color:#cf222e}.open{color:#9a6700}
figure{margin:1em 0}figure img{max-width:100%;height:auto;display:block}
figcaption{margin:.3em 0}
.keys{color:#656d76;font-size:80%;overflow-wrap:anywhere}
"""


def _anchor(*parts: str) -> str:
    return "-".join(p.replace("_", "-") for p in parts)


def _html(rep: Report, meta: dict, designs: str, pngs: dict, widths: dict) -> str:
    """index.html: one file, figures inline (data: URLs), a table of contents."""
    cols, _ = claim_rows(rep)
    ax = _axis(rep)
    what = rep.intro or f"at the designs {designs}"
    h = ["<!doctype html><html lang='en'><head><meta charset='utf-8'>"
         "<meta name='viewport' content='width=device-width, initial-scale=1'>"
         f"<title>{_e(rep.title)}</title><style>{CSS}</style></head><body>",
         f"<h1>{_e(rep.title)}</h1><p>Study <code>{_e(meta['study'])}</code> "
         f"{_e(what)}; wmbench {wmbench.__version__}, git "
         f"{_e(meta.get('git') or '-')}, made {_e(meta['created'])}. Every table and figure "
         "names the command behind it and the artifact keys it read; every table is also "
         "in <code>tables/</code> (CSV, LaTeX), every figure in <code>figures/</code> (PNG, "
         "PDF, SVG).</p>"]
    toc = ["<nav><ul><li><a href='#claims'>The paper's conclusions, checked at each "
           f"{ax}</a></li>"]
    for sec in rep.sections:
        d = sec.design.name
        toc.append(f"<li><a href='#{_anchor(d)}'>The {_e(d)} {ax}</a><ul>"
                   + "".join(f"<li><a href='#{_anchor(d, t.id)}'>{_e(t.title)}</a></li>"
                             for t in sec.tables)
                   + f"<li><a href='#{_anchor(d, 'figures')}'>Figures</a>: "
                   + ", ".join(f"<a href='#{_anchor(d, 'fig', f.id)}'>{_e(f.id)}</a>"
                               for f in sec.figures) + "</li></ul></li>")
    toc.append("</ul></nav>")
    h += toc
    rule = _e(VERDICT_RULE).replace("**holds**", "<b class='ok'>holds</b>").replace(
        "**does not hold**", "<b class='no'>does not hold</b>").replace(
        "**not resolved**", "<b class='open'>not resolved</b>")
    h.append(f"<h2 id='claims'>The paper's conclusions, checked at each {ax}</h2>"
             f"<p>{rule}</p><div class='scroll'><table class='claims'><tr>"
             + "".join(f"<th>{_e(c)}</th>" for c in cols) + "</tr>")
    for by in rep.claims.values():
        first = next(iter(by.values()))
        h.append(f"<tr><td>{_e(first.spec.text)}<br><small>{_e(first.spec.statistic)}</small>"
                 f"</td><td>{_e(first.spec.paper)}</td>")
        for n in claim_names(rep):
            r = by.get(n)
            if r is None:
                h.append("<td>-</td>")
                continue
            v, pooled, seeds = claim_cell(r)
            ests = "".join(f"<br><small class='est'>{_e(x)}</small>" for x in seeds)
            h.append(f"<td><b class='{VERDICT_CLASS[v]}'>{_e(v)}</b><br>"
                     f"<span class='est'>{_e(pooled)}</span>{ests}</td>")
        h.append("</tr>")
    h.append("</table></div><p class='keys'>Claim table as <a href='tables/claims.csv'>CSV"
             "</a>, <a href='tables/claims.tex'>LaTeX</a></p>")
    names = observer_names(rep)
    if names:
        h.append("<p>Observers are shown by the paper's names; commands and CSV files use "
                 "the ids: " + ", ".join(f"{_e(a)} = <code>{_e(b)}</code>" for a, b in names)
                 + ".</p>")
    for sec in rep.sections:
        d = sec.design
        tag = f" <small>({_e(d.name)} {ax})</small>"
        h.append(f"<h1 id='{_anchor(d.name)}'>The {_e(d.name)} {ax}</h1>"
                 f"<p>{_e(_section_intro(sec, ax))}</p>")
        for t in sec.tables:
            kinds = [_column_class(c, [str(r[j]) for r in t.rows])
                     for j, c in enumerate(t.columns)]
            h.append(f"<h2 id='{_anchor(d.name, t.id)}'>{_e(t.title)}{tag}</h2>"
                     "<div class='scroll'><table><tr>"
                     + "".join(f"<th{k}>{_e(c)}</th>" for c, k in zip(
                         t.columns, kinds, strict=True)) + "</tr>")
            for r in t.rows:
                h.append("<tr>" + "".join(f"<td{k}>{_e(str(c))}</td>" for c, k in zip(
                    r, kinds, strict=True)) + "</tr>")
            h.append("</table></div>")
            if t.note:
                h.append(f"<p>{_e(t.note)}</p>")
            stem = f"tables/{d.name}-{t.id}"
            h.append(f"<p class='keys'>{_html_commands(t.commands)}{_html_keys(t.keys)}"
                     f"Table as <a href='{stem}.csv'>CSV</a>, <a href='{stem}.tex'>LaTeX</a>"
                     "</p>")
        h.append(f"<h2 id='{_anchor(d.name, 'figures')}'>Figures{tag}</h2>")
        for f in sec.figures:
            b64 = base64.b64encode(pngs[(d.name, f.id)]).decode()
            stem = f"figures/{d.name}-{f.id}"
            h.append(f"<figure id='{_anchor(d.name, 'fig', f.id)}'><h3>{_e(f.title)}{tag}</h3>"
                     f"<img alt='{_e(f.title)}' width='{widths[(d.name, f.id)]}' "
                     f"src='data:image/png;base64,{b64}'><figcaption>{_e(f.caption)}"
                     f"</figcaption><p class='keys'>{_html_commands(f.commands)}"
                     f"{_html_keys(f.keys)}Figure as "
                     + ", ".join(f"<a href='{stem}.{x}'>{x.upper()}</a>" for x in F.FORMATS)
                     + "</p></figure>")
        for n in sec.notes:
            h.append(f"<blockquote>{_e(n)}</blockquote>")
    h.append("</body></html>")
    return "".join(h)


_NUMERIC = re.compile(r"^[-+]?(\d|\.\d|inf\b)|^-$")


def _column_class(name: str, cells: list) -> str:
    """paper: the paper's numbers (grey); text: a column of words (left-aligned)."""
    if name.startswith("paper"):
        return " class='paper'"
    if not any(_NUMERIC.match(str(c)) for c in cells if str(c) != "-"):
        return " class='text'"
    return ""


def _html_commands(cmds: list[str]) -> str:
    if not cmds:
        return ""
    return (f"{_plural('Command', cmds)}: " + "<br>".join(f"<code>{_e(c)}</code>" for c in cmds)
            + "<br>")


def _html_keys(keys: list[str]) -> str:
    if not keys:
        return ""
    return (f"Artifacts: {_e(', '.join(keys[:12]))}"
            + (f" (+{len(keys) - 12} more)" if len(keys) > 12 else "") + "<br>")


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
