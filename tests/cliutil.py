"""CLI helpers shared by the tests: run wmbench in-process and check error output."""

import re

from typer.testing import CliRunner

from wmbench.cli import app

runner = CliRunner()


def wm(store, *args):
    """Run ``wmbench --store STORE ARGS...`` in-process."""
    return runner.invoke(app, ["--store", str(store), *args])


# the line a finished unit prints when no progress bar can be drawn (work that was done
# and kept before the error)
PROGRESS = re.compile(r"^\[\d+/\d+\] \S+ .* written \(\d+\.\d s\)$")


def one_error_line(res):
    """Assert exit code 2 with exactly one 'error:' line on stderr (beside the progress
    lines of units finished before it) and no traceback."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and not PROGRESS.match(ln)]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    assert "Traceback" not in res.output
    return lines[0]


def artifacts(store):
    """Every file under the store, relative paths, sorted."""
    return sorted(p.relative_to(store).as_posix() for p in store.rglob("*") if p.is_file())
