"""Every shell command printed in README.md and docs/*.md runs as written.

A block fenced ``bash`` is a list of commands; a block fenced ``console`` is a transcript
whose ``$ `` lines are the commands (an ``error:`` line right after one says that it must
fail with exit 2). Each command runs through bash in a temporary folder (one per Markdown
file, so the blocks of a file share one store, ``$WMBENCH_STORE``), with the venv's bin
first on PATH and with the rewrites below that keep it small (fewer seeds, two
conditions, two analytic observers). What cannot run here is in ``SKIP``, each with its
reason; a skip that matches no command fails, so the list cannot go stale. A block
without a language that looks like commands fails too: tag it ``bash``/``console`` (run
here) or ``text`` (a synopsis, not meant to be pasted).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
RUN_LANGS = {"bash", "sh", "shell"}

# (pattern, replacement): applied in order to every command before it runs.
REWRITES: list[tuple[str, str]] = [
    (r"--seeds \d+", "--seeds 2"),
    (r"(-c|--conditions) sweep24", r"\1 nominal,compound"),
    (r"(-o|--observers) core\b", r"\1 dr,ekf"),
    # commands that default to core x sweep24 x 10 seeds get the small set explicitly
    (r"^(wmbench proxies\b(?!.*-o ).*)$", r"\1 -o dr,ekf -c nominal,compound --seeds 2"),
    (r"^(wmbench compare \w+ \w+\b(?!.*-c ).*)$", r"\1 -c nominal,compound --seeds 2"),
    (r"^(wmbench (?:--\S+ \S+ )*(?:simulate|replay|closedloop|rollout)\b(?!.*--seeds).*)$",
     r"\1 --seeds 2"),
]

# command prefix -> why it does not run here (every entry must match some command).
SKIP: dict[str, str] = {
    "make paper": "the whole study, tens of minutes (tests/report/test_paper_chain.py runs "
                  "its steps on a mini study)",
    "DESIGN=paper make paper": "the paper's design, tens of minutes",
    "SEEDS=50 make paper": "the whole study, tens of minutes",
    "make generalization": "five scenarios' studies, tens of minutes",
    "make test": "the test suite itself",
    ". .venv/bin/activate": "this test puts the venv's bin first on PATH",
    "wmbench train --zoo paper": "trains 23 models (minutes; --dry-run below does run)",
    "wmbench train --model": "torch training, seconds to minutes per model "
                             "(tests/learned/test_learned_cli_train.py)",
    "wmbench --store kidney-store train": "torch training (tests/cli/test_user_scenario.py)",
    "wmbench --store kidney-store closedloop --scenario examples/scenarios/kidney.toml "
    "-o ekf,gru_ekf": "needs the two models trained just above",
    "wmbench closedloop --observers ekf,lb,gru_ekf": "needs the trained zoo",
    "wmbench --scheduler": "needs a running Dask scheduler (tests/runs/test_executors.py)",
    "dask scheduler": "a long-running server",
    "dask worker": "a long-running server",
    "evo_ape": "evo is a separate tool, not a dependency of wmbench",
    "wmbench replay -o dr,ekf --log": "a logged run of the reader's own / the downloaded "
                                      "UTIAS MRCLAM data (tests/test_logs.py)",
    'wmbench closedloop -o "ekf,mymodels:': "mymodels is the reader's own module",
    'wmbench check "tiny_torch': "needs `pip install examples/wmbench-example-observer` "
                                 "(tests/observers/test_plugins.py does exactly this)",
    'wmbench closedloop -o "ekf,tiny_torch': "needs the example plug-in installed "
                                             "(tests/observers/test_plugins.py)",
}

LOOKS_LIKE_COMMANDS = re.compile(r"^\s*(\$ |wmbench |make |\.venv/)")


def blocks(path: Path) -> list[tuple[int, str, str]]:
    """(line, language, body) of every fenced block of a Markdown file."""
    out, lang, start, body = [], None, 0, []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if lang is None and line.startswith("```"):
            lang, start, body = line[3:].strip(), i, []
        elif lang is not None and line.startswith("```"):
            out.append((start, lang, "\n".join(body)))
            lang = None
        elif lang is not None:
            body.append(line)
    return out


def _complete(text: str) -> bool:
    if text.rstrip().endswith("\\"):
        return False
    try:
        shlex.split(text, comments=True)
    except ValueError:  # an open quotation: the command goes on on the next line
        return False
    return True


def commands(lang: str, body: str) -> list[tuple[str, int]]:
    """(command, expected exit status) of a block: bash lines, or a transcript's $ lines."""
    lines = body.splitlines()
    if lang == "console":
        out = []
        for i, line in enumerate(lines):
            if line.startswith("$ "):
                nxt = lines[i + 1] if i + 1 < len(lines) else ""
                out.append((line[2:].strip(), 2 if nxt.startswith("error:") else 0))
        return out
    out, acc = [], ""
    for line in lines:
        acc = f"{acc}\n{line}" if acc else line
        if not _complete(acc):
            continue
        cmd = acc.strip()
        acc = ""
        if cmd and not cmd.startswith("#"):
            out.append((cmd, 0))
    assert not acc, f"an unfinished command: {acc!r}"
    return out


def strip_comments(cmd: str) -> str:
    """The command without its trailing ``# ...`` comments (quotes respected)."""
    out, quote = [], None
    for line in cmd.split("\n"):
        keep = len(line)
        for i, ch in enumerate(line):
            if quote:
                quote = None if ch == quote else quote
            elif ch in "'\"":
                quote = ch
            elif ch == "#" and (i == 0 or line[i - 1].isspace()):
                keep = i
                break
        out.append(line[:keep].rstrip())
    return "\n".join(out).strip()


def rewrite(cmd: str) -> str:
    cmd = strip_comments(cmd)
    for pattern, repl in REWRITES:
        cmd = re.sub(pattern, repl, cmd, flags=re.S)
    return cmd


def skip_reason(cmd: str) -> str | None:
    flat = " ".join(cmd.split())
    for prefix, reason in SKIP.items():
        if flat.startswith(prefix) and not (prefix == "wmbench train --zoo paper"
                                             and "--dry-run" in flat):
            return reason
    return None


def doc_commands(path: Path) -> list[tuple[int, str, int]]:
    out = []
    for line, lang, body in blocks(path):
        if lang in RUN_LANGS or lang == "console":
            out += [(line, c, rc) for c, rc in commands(lang, body)]
    return out


def test_command_blocks_are_tagged():
    """An untagged block of commands would escape this test: it must say what it is."""
    bad = [f"{p.relative_to(REPO)}:{line}" for p in DOCS for line, lang, body in blocks(p)
           if not lang and any(LOOKS_LIKE_COMMANDS.match(x) for x in body.splitlines()[:1])]
    assert not bad, f"tag these blocks bash/console (run) or text (synopsis): {bad}"


def test_every_skip_matches_a_command():
    used = {p for path in DOCS for _, c, _ in doc_commands(path) for p in SKIP
            if " ".join(c.split()).startswith(p)}
    assert set(SKIP) - used == set(), "skips that match no documented command"


def test_parser_and_rewrites():
    cmds = commands("bash", 'wmbench sql "SELECT a,\n   b FROM t"   # two lines\n'
                            "wmbench rollout -o core -c sweep24 --seeds 10 \\\n    --H 20\n")
    assert [c for c, _ in cmds] == ['wmbench sql "SELECT a,\n   b FROM t"   # two lines',
                                    "wmbench rollout -o core -c sweep24 --seeds 10 \\\n"
                                    "    --H 20"]
    assert rewrite(cmds[1][0]).startswith("wmbench rollout -o dr,ekf -c nominal,compound "
                                          "--seeds 2")
    assert commands("console", "$ wmbench x\nerror: no\n$ wmbench y\nout") == [
        ("wmbench x", 2), ("wmbench y", 0)]
    assert rewrite("wmbench --store s closedloop -s x -o dr  # one").endswith("-o dr --seeds 2")
    assert rewrite("wmbench proxies --compute  # all").endswith("-o dr,ekf -c nominal,compound "
                                                         "--seeds 2")


@pytest.mark.parametrize("doc", [p for p in DOCS
                                 if any(not skip_reason(c) for _, c, _ in doc_commands(p))],
                         ids=lambda p: p.name)
def test_doc_commands_run(doc, tmp_path):
    """Each command of the file, in order, in one folder with one store."""
    (tmp_path / "examples").symlink_to(REPO / "examples")
    env = {**os.environ, "WMBENCH_STORE": str(tmp_path / "store"),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("WMBENCH_CONFIGS", None)
    ran = 0
    for line, cmd, want in doc_commands(doc):
        if skip_reason(cmd):
            continue
        small = rewrite(cmd)
        proc = subprocess.run(["bash", "-c", f"set -o pipefail; {small}"], cwd=tmp_path,
                              env=env, capture_output=True, text=True, timeout=300)
        where = f"{doc.relative_to(REPO)}:{line}: {small}"
        assert proc.returncode == want, f"{where}\nexit {proc.returncode}\n{proc.stderr[-2000:]}"
        if want == 2:  # a documented refusal is one line, not a traceback
            assert "Traceback" not in proc.stderr and proc.stderr.startswith("error:"), where
        ran += 1
    assert ran
