"""The built report's text reads as it should (issue 26), on the mini study's report:
every command line it prints is one the CLI accepts as written, no `Artifacts:` line is
empty or repeats a key, no heading stutters, the error-shape table's `none` row carries
its explanation, observers are named alike in the Markdown, HTML and LaTeX tables, and
the interval figures (matched-data bars, rollout modes, k sweep) say what their whiskers
are."""

from __future__ import annotations

import html
import re
import shlex

import pytest
import typer

from wmbench.cli import app
from wmbench.tables import latex_escape

try:  # typer >= 0.2x vendors click
    from typer._click.exceptions import ClickException
except ImportError:  # pragma: no cover - typer on top of click
    from click.exceptions import ClickException

ROOT_CMD = typer.main.get_command(app)
KEY = r"[0-9a-f]{20}"


def parse_command(line: str) -> str:
    """The command path of a `wmbench ...` line as the CLI parses it (options, choices,
    arguments checked, nothing run); ClickException when a user could not run it."""
    args = shlex.split(line)
    assert args[0] == "wmbench", line
    ctx = ROOT_CMD.make_context("wmbench", args[1:])
    cmd = ROOT_CMD
    while hasattr(cmd, "resolve_command"):  # a group: resolve the subcommand, parse it
        rest = [*ctx._protected_args, *ctx.args]
        name, cmd, rest = cmd.resolve_command(ctx, rest)
        ctx = cmd.make_context(name, rest, parent=ctx)
    return ctx.command_path


def test_parse_command_refuses_what_cannot_run():
    assert parse_command("wmbench --jobs 2 closedloop -o dr,ekf -c nominal --seeds 2") \
        == "wmbench closedloop"
    assert parse_command("wmbench study run configs/paper.toml --design paper") \
        == "wmbench study run"
    for bad in ("wmbench replay|closedloop -o dr", "wmbench closedloop --bogus 1",
                "wmbench closedloop --timing nope", "wmbench artifacts shw x"):
        with pytest.raises(ClickException):
            parse_command(bad)


@pytest.fixture(scope="module")
def texts(mini_chain):
    out = mini_chain.out
    return (out / "index.md").read_text(), (out / "index.html").read_text(), out


def test_every_printed_command_runs_as_written(texts):
    md, page, _ = texts
    cmds = set(re.findall(r"`(wmbench [^`]*)`", md))
    cmds |= {html.unescape(c) for c in re.findall(r"<code>(wmbench [^<]*)</code>", page)}
    assert len(cmds) > 20
    bad = {}
    for c in sorted(cmds):
        try:
            parse_command(c)
        except ClickException as e:
            bad[c] = e.format_message()
    assert not bad, bad


def test_artifact_lines_are_never_empty_or_repeated(texts):
    md, page, _ = texts
    lines = [ln for ln in md.splitlines() if ln.startswith("Artifacts:")]
    assert lines
    for ln in lines:
        keys = re.findall(rf"`({KEY})`", ln)
        assert keys, ln
        assert len(keys) == len(set(keys)), ln
    for shown in re.findall(r"Artifacts: ([^<]*)<br>", page):
        keys = re.findall(KEY, shown)
        assert keys and len(keys) == len(set(keys)), shown


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower().replace("'s", ""))


def test_headings_do_not_stutter(texts):
    md, _, _ = texts
    for ln in md.splitlines():
        if not ln.startswith("#"):
            continue
        w = _words(ln)
        pairs = list(zip(w, w[1:], strict=False))
        assert len(pairs) == len(set(pairs)), ln  # "the paper design: the paper's design"
    # a design's section opens with its description once, not a heading repeated
    for sec in re.findall(r"^# The (\w+) design\n\n(.*)$", md, re.M):
        name, intro = sec
        assert f"{name} design" not in intro.lower(), intro


def test_errorshape_none_row_is_explained_beside_it(texts):
    md, _, _ = texts
    for part in md.split("## Equal position RMSE")[1:]:
        table = part.split("\nCommand")[0]
        assert "| none |" in table
        note = table.split("\n\n")[-1]
        assert "`none`" in note and "path.end = stop" in note, note


def _md_tables(md: str) -> list[list[list[str]]]:
    out, cur = [], []
    for ln in md.splitlines():
        if ln.startswith("|---"):
            continue
        if ln.startswith("| "):
            cur.append([c.strip().replace("\\|", "|")
                        for c in re.split(r"(?<!\\)\|", ln.strip())[1:-1]])
        elif cur:
            out.append(cur)
            cur = []
    return out


def test_observer_names_alike_in_markdown_html_and_latex(texts):
    md, page, out = texts
    tables = _md_tables(md)
    # HTML: every table's first cells are the Markdown's, character for character
    html_first = {html.unescape(c) for c in re.findall(r"<tr><td[^>]*>([^<]*)</td>", page)}
    # the claim table aside (its text is the claims' own, report/claims.py)
    md_first = {r[0] for t in tables if t[0][0] != "claim" for r in t[1:]}
    assert md_first <= html_first, md_first - html_first
    # LaTeX: the same names, escaped for LaTeX (GRU-EKF† as GRU-EKF$^\dagger$)
    tex_first = set()
    for f in (out / "tables").glob("*.tex"):
        body = f.read_text().split(r"\midrule")[-1]
        tex_first |= {ln.split(" & ")[0] for ln in body.splitlines() if " & " in ln}
    names = {c for c in md_first if "†" in c or "-EKF" in c or "-DR" in c}
    assert names, md_first
    assert {latex_escape(c) for c in names} <= tex_first


def test_interval_figures_say_what_their_whiskers_are(texts):
    md, _, _ = texts
    figs = dict(re.findall(r"^### (.+?)\n\n!\[[^\]]*\]\([^)]*\)\n\n(.+?)\n", md, re.M))
    assert "whiskers: 95% Student-t half-width" in figs["Matched-data controls"]
    # seed_bootstrap_rest > 0 in the mini study: modes and the k sweep carry intervals
    assert "whiskers:" in figs["Rollout modes"], figs["Rollout modes"]
    assert "resamples" in figs["Rollout modes"]


def test_errorshape_none_bar_carries_its_note():
    """The `none` bar is annotated where it stands, and the note is part of the figure's
    cache key (a cached figure without it is never reused)."""
    from wmbench.report import figures as F
    from wmbench.report.build import NONE_LABEL

    groups = ["none", "hf oscillation", "heading bias"]
    series = {"cross-track RMSE (m)": [0.357, 0.223, 0.132]}
    fig = F.bars(groups, series, "m", "t", notes={"none": NONE_LABEL})
    (text,) = fig.axes[0].texts
    assert text.get_text() == NONE_LABEL and text.xy == (0.0, 0.357)
    assert fig.axes[0].get_ylim()[1] > 0.357 * 1.1  # room for it above the bar
    plain = F.bars(groups, series, "m", "t")
    assert len(plain.axes[0].texts) == 0
    assert F.figure_key(fig) != F.figure_key(plain)


def test_whiskers_of_an_interval_that_excludes_its_estimate():
    """A seed-bootstrap interval need not contain its estimate (rho 0.910 in [0.886,
    0.905]): the figures draw [lo, hi] as it is instead of failing on a negative extent
    (the mini study's k sweep, grid and modes intervals did)."""
    import numpy as np

    from wmbench.report import figures as F

    rows = [{"k_label": "1", "rho": 0.91, "rho_lo": 0.886, "rho_hi": 0.905,
             "top1_failures": 20, "top1_failures_lo": 15, "top1_failures_hi": 19,
             "n_conditions": 24},
            {"k_label": "inf", "rho": 0.8, "rho_lo": 0.7, "rho_hi": 0.85,
             "top1_failures": 10, "top1_failures_lo": 8, "top1_failures_hi": 12,
             "n_conditions": 24}]
    fig = F.agreement_vs_k(rows, "t")
    segs = [s for c in fig.axes[0].collections for s in c.get_segments()]
    assert [(round(s[0][1], 3), round(s[1][1], 3)) for s in segs] == [(0.886, 0.905),
                                                                        (0.7, 0.85)]
    fig = F.metric_bars(["a"], [("rho", [0.91], ([0.886], [0.905]))])
    (seg,) = [s for c in fig.axes[0].collections for s in c.get_segments()]
    assert np.allclose(sorted(p[0] for p in seg), [0.886, 0.905])
    F.bars(["n"], {"ekf": [0.3]}, "m", "t", errors={"ekf": ([0.31], [0.4])})
