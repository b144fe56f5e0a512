"""Hostile input files (issue 25, theme 4, and TOML nesting of theme 8): every file a command
reads is a regular file, read up to a cap, parsed with bounded nesting; a waypoint path is
capped in points. One line and exit code 2, fast, with bounded memory, for each."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cliutil import one_error_line, wm
from storeutil import CLI

REPO = Path(__file__).resolve().parents[2]
SCENARIO = (REPO / "configs" / "scenarios" / "paper.toml").read_text()


def _scenario_with_waypoints(d: Path, csv_name: str) -> Path:
    kidney = (REPO / "examples" / "scenarios" / "kidney.toml").read_text()
    f = d / "track.toml"
    f.write_text(kidney.replace('file = "kidney.csv"', f'file = "{csv_name}"'))
    return f


# (name, args with FILE standing for the hostile file)
INPUTS = [
    ("conditions", ("closedloop", "-o", "dr", "-c", "nominal", "--conditions-file", "FILE")),
    ("scenario", ("closedloop", "-o", "dr", "-c", "nominal", "--scenario", "FILE.toml")),
    ("sql", ("sql", "--file", "FILE")),
    ("study", ("study", "run", "FILE.toml")),
    ("models", ("train", "--zoo", "paper", "--models-file", "FILE")),
]


def _place(tmp_path: Path, kind: str, name: str) -> Path:
    """A hostile file named for an input (a FIFO, /dev/zero through a link, too large,
    nested too deeply)."""
    f = tmp_path / name
    if kind == "fifo":
        os.mkfifo(f)
    elif kind == "dev_zero":
        f.symlink_to("/dev/zero")
    elif kind == "too_large":
        with open(f, "w") as fh:
            fh.write(("# " + "x" * 1022 + "\n") * (17 * 1024))  # 17 MiB of comments
    elif kind == "too_deep":
        f.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    return f


EXPECT = {"fifo": "not a regular file", "dev_zero": "not a regular file",
          "too_large": "larger than the limit", "too_deep": "nested too deeply"}


@pytest.mark.parametrize("kind", sorted(EXPECT))
@pytest.mark.parametrize("name,args", INPUTS, ids=[n for n, _ in INPUTS])
def test_a_hostile_input_file_is_one_line(tmp_path, kind, name, args):
    """Cause: input files were read whole with a blocking open (FIFO: a hang; /dev/zero:
    memory until killed) and TOML was parsed with unbounded recursion."""
    if kind == "too_deep" and name == "sql":
        pytest.skip("SQL is not parsed by wmbench")
    fname = "hostile" + (".toml" if any(a.endswith(".toml") for a in args) else "")
    _place(tmp_path, kind, fname)
    argv = [str(tmp_path / fname) if a.startswith("FILE") else a for a in args]
    t0 = time.monotonic()
    res = subprocess.run([*CLI, "--store", str(tmp_path / "store"), *argv], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 30
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith("error:"), \
        res.stderr
    assert EXPECT[kind] in lines[0] or (kind == "too_deep" and "nested" in lines[0]), lines
    assert not (tmp_path / "store").exists()


def test_a_waypoint_file_is_capped(tmp_path):
    """Cause: a waypoint CSV of 2,000,000 rows was parsed whole into a path (20 GB)."""
    rows = "x,y\n" + "".join(f"{i * 1e-3:.3f},{(i % 7) * 1e-3:.3f}\n" for i in range(25_000))
    (tmp_path / "many.csv").write_text(rows)
    track = _scenario_with_waypoints(tmp_path, "many.csv")
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal",
                             "--scenario", str(track)))
    assert "more than 20000 waypoints" in line
    with open(tmp_path / "huge.csv", "w") as f:  # 2,000,000 rows: over the size cap
        f.write("x,y\n")
        for _ in range(200):
            f.write("1.000000,2.000000\n" * 10_000)
    track = _scenario_with_waypoints(tmp_path, "huge.csv")
    t0 = time.monotonic()
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal",
                             "--scenario", str(track)))
    assert "larger than the limit" in line and time.monotonic() - t0 < 10
    os.mkfifo(tmp_path / "pipe.csv")  # a FIFO as waypoints, even with --dry-run
    track = _scenario_with_waypoints(tmp_path, "pipe.csv")
    res = subprocess.run([*CLI, "--store", str(tmp_path / "store"), "closedloop", "-o", "dr",
                          "-c", "nominal", "--scenario", str(track), "--dry-run"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "not a regular file" in res.stderr


def test_inline_waypoints_are_capped(tmp_path):
    pts = ", ".join(f"[{i * 1e-3:.3f}, {(i % 5) * 1e-3:.3f}]" for i in range(20_001))
    kidney = (REPO / "examples" / "scenarios" / "kidney.toml").read_text()
    f = tmp_path / "inline.toml"
    f.write_text(kidney.replace('file = "kidney.csv"', f"points = [{pts}]"))
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal",
                             "--scenario", str(f)))
    assert "more than 20000" in line


def test_stdin_sql_is_capped(tmp_path):
    res = subprocess.run([*CLI, "--store", str(tmp_path), "sql", "--file", "-"],
                         input="-- " + "x" * (17 << 20), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and "larger than the limit" in res.stderr


def test_unchanged_for_honest_files(tmp_path):
    (tmp_path / "q.sql").write_text("SELECT 42 AS answer")
    res = wm(tmp_path, "sql", "--file", str(tmp_path / "q.sql"), "--json")
    assert res.exit_code == 0 and '"answer": 42' in res.stdout
    assert sys.getrecursionlimit() >= 1000  # nothing above changed it
