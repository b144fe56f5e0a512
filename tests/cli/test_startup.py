"""What a small command imports and how it ends: a quiet closed loop (compute, write, no
summary shown) loads none of the heavy libraries it does not use, not even rich
(docs/performance.md, "Start-up and cache hits"), and its summary, when shown, comes from
DuckDB and is drawn by rich; the entry point's quick exit still runs the exit handlers,
flushes what was printed and keeps the exit code."""

import json
import subprocess
import sys

import pytest

from wmbench.cli import _command_named, _narrowed, app

HEAVY = ("duckdb", "torch", "matplotlib", "scipy", "rich")


def _main(tmp_path, *args, after: str = "") -> subprocess.CompletedProcess:
    """The entry point in a fresh process; ``after`` runs at exit (an atexit handler)."""
    code = ("import atexit, sys\nfrom wmbench.cli import main\n"
            f"sys.argv = ['wmbench', '--store', {str(tmp_path / 'store')!r}, *{list(args)!r}]\n"
            f"atexit.register(lambda: {after or 'None'})\nmain()\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)


def _modules_after(tmp_path, *args) -> set[str]:
    out = _main(tmp_path, *args, after="print('MODULES:' + ','.join(m for m in "
                f"{HEAVY!r} if m in sys.modules))")
    assert out.returncode == 0, out.stderr[-2000:]
    line = next(x for x in out.stdout.splitlines() if x.startswith("MODULES:"))
    return set(filter(None, line.removeprefix("MODULES:").split(",")))


def test_a_quiet_closed_loop_imports_no_heavy_library(tmp_path):
    args = ("closedloop", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2")
    assert _modules_after(tmp_path, *args, "-q") == set()
    assert _modules_after(tmp_path, *args, "-q") == set()  # and on a cache hit
    # the shown summary is SQL, drawn by rich
    assert _modules_after(tmp_path, *args) == {"duckdb", "rich"}


def test_the_quick_exit_keeps_output_exit_code_and_exit_handlers(tmp_path):
    args = ("closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2", "--json")
    ok = _main(tmp_path, *args)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["artifacts"][0]["status"] == "computed"  # all flushed
    # the store's journal is written by an exit handler
    assert "closedloop " in (tmp_path / "store" / ".verified").read_text()
    bad = _main(tmp_path, "closedloop", "-o", "nope", "-c", "nominal")
    assert bad.returncode == 2 and bad.stderr.startswith("error: unknown observer 'nope'")
    typo = _main(tmp_path, "closedlop")
    assert typo.returncode == 2 and "Did you mean 'closedloop'?" in typo.stderr


@pytest.mark.parametrize("argv, name", [
    (["closedloop", "-o", "dr"], "closedloop"),
    (["--store", "x", "-j", "2", "--max-memory=1G", "--debug", "rollout"], "rollout"),
    (["--scheduler", "tcp://h:1", "artifacts", "ls"], "artifacts"),
    (["--help"], None), (["--version"], None), ([], None), (["--store", "x"], None),
    (["--unknown", "closedloop"], None),
])
def test_the_command_named_on_the_command_line(argv, name):
    assert _command_named(argv) == name


def test_only_the_named_command_is_built(monkeypatch):
    one = _narrowed(["--store", "x", "closedloop", "--help"])
    assert [c.callback.__name__ for c in one.registered_commands] == ["closedloop"]
    assert not one.registered_groups and len(app.registered_commands) > 1  # app unchanged
    assert [g.name for g in _narrowed(["artifacts", "ls"]).registered_groups] == ["artifacts"]
    assert _narrowed(["closedlop"]) is app and _narrowed(["--help"]) is app
    monkeypatch.setenv("_WMBENCH_COMPLETE", "complete_bash")  # shell completion: every name
    assert _narrowed(["closedloop"]) is app
