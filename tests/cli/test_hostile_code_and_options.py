"""Hostile config files, plug-ins, executors and options (issue 25, themes 5-9): nothing is
called from a config file that is not an observer, plug-in output never corrupts --json or
--csv, executors neither hang nor leak workers, config fields have one validator and no
escape sequence reaches a terminal, no integer option overflows. Fixtures built here."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from cliutil import one_error_line, wm
from storeutil import CLI

REPO = Path(__file__).resolve().parents[2]
PAPER = (REPO / "configs" / "scenarios" / "paper.toml").read_text()


def run(tmp_path: Path, *args, env=None, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, "--store", str(tmp_path / "store"), *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def only_error_line(res: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith("error:"), \
        res.stderr
    return lines[0]


# ---------------------------------------------------------------- theme 5: config is code
def test_a_callable_that_is_not_an_observer_is_never_called(tmp_path):
    """Cause: a `module:callable` name was called before its interface was checked, so a
    study file (or -o) naming os:system ran a shell command."""
    marker = tmp_path / "PWNED"
    name = f"os:system(command='touch {marker}')"
    study = (REPO / "tests" / "data" / "mini_study.toml").read_text().replace(
        'example = "dr,ekf,gru_ekf"', f'example = "{name}"').replace(
        'primary = "core"', f'primary = "dr,{name}"')
    (tmp_path / "study.toml").write_text(study)
    for args in (("study", "run", "study.toml"),
                 ("closedloop", "-o", name, "-c", "nominal", "--seeds", "2"),
                 ("check", "os:system")):
        line = only_error_line(run(tmp_path, *args,
                                   env={"WMBENCH_MODELS": str(REPO / "tests/data/tiny_models.toml")}))
        assert "is not an observer class" in line and "nothing was called" in line, line
        assert not marker.exists()


def test_a_marked_factory_and_a_class_still_work(tmp_path, monkeypatch):
    (tmp_path / "facts.py").write_text(textwrap.dedent('''
        import numpy as np
        from wmbench.observers.registry import observer_factory
        from wmbench.sim.geometry import unicycle_step

        class DR:
            def __init__(self, gain=1.0):
                self.gain = gain
            def init(self, pose0, ctx):
                return {"pose": np.array(pose0, dtype=float), "dt": np.full(len(pose0), ctx.dt)}
            def step(self, state, u_odo, z, mask):
                pose = unicycle_step(state["pose"], u_odo[:, 0], self.gain * u_odo[:, 1],
                                     state["dt"])
                return {**state, "pose": pose}, pose

        @observer_factory
        def make(gain=1.0):
            return DR(gain)

        def unmarked(gain=1.0):
            return DR(gain)
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("facts:make(gain=0.9)", "facts:DR(gain=0.9)"):
        res = wm(tmp_path / "store", "closedloop", "-o", name, "-c", "nominal", "--seeds", "2")
        assert res.exit_code == 0, res.output
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "facts:unmarked",
                             "-c", "nominal", "--seeds", "2"))
    assert "is not an observer class" in line


# ---------------------------------------------------------------- theme 7: plug-ins
NOISY = '''
import os, sys
import numpy as np
from wmbench.sim.geometry import unicycle_step
print("noise at import")
os.write(1, b"fd-level noise at import\\n")

class Noisy:
    def __init__(self):
        print("noise in __init__")
    def init(self, pose0, ctx):
        print("noise in init")
        return {"pose": np.array(pose0, dtype=float)}
    def step(self, state, u_odo, z, mask):
        print("noise in step")
        os.write(1, b"fd-level noise in step\\n")
        sys.stdout.flush()
        pose = unicycle_step(state["pose"], u_odo[:, 0], u_odo[:, 1])
        return {"pose": pose}, pose
'''


@pytest.mark.parametrize("out,jobs", [("--json", ()), ("--csv", ()),
                                      ("--json", ("--jobs", "2"))])
def test_plugin_output_never_reaches_machine_stdout(tmp_path, out, jobs):
    """Cause: a plug-in's print (at import, in its constructor, in step; Python-level or
    straight to fd 1; in this process or a worker) went to the stdout of --json/--csv."""
    (tmp_path / "noisy.py").write_text(NOISY)
    res = subprocess.run([*CLI, *jobs, "--store", str(tmp_path / "store"), "closedloop", "-o",
                          "dr,noisy:Noisy", "-c", "nominal", "--seeds", "2", out],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "noise" not in res.stdout and "noise in step" in res.stderr
    if out == "--json":
        assert {a["unit"] for a in json.loads(res.stdout)["artifacts"]} == {
            "dr @ nominal", "noisy:Noisy @ nominal"}
    else:
        rows = list(csv.DictReader(io.StringIO(res.stdout)))
        assert rows and {r["observer"] for r in rows} == {"dr", "noisy:Noisy"}


@pytest.mark.parametrize("where", ["import", "constructor", "init", "step"])
def test_any_base_exception_of_a_plugin_is_one_line(tmp_path, monkeypatch, where):
    """Cause: only Exception and SystemExit were caught around plug-in code; GeneratorExit
    (any other BaseException) was a traceback."""
    body = {"import": ("raise GeneratorExit('at import')", "", "", ""),
            "constructor": ("", "raise GeneratorExit('in __init__')", "", ""),
            "init": ("", "", "raise GeneratorExit('in init')", ""),
            "step": ("", "", "", "raise GeneratorExit('in step')")}[where]
    mod = f"gen_{where}"
    (tmp_path / f"{mod}.py").write_text(textwrap.dedent(f'''
        import numpy as np
        {body[0]}
        class G:
            def __init__(self):
                {body[1] or "pass"}
            def init(self, pose0, ctx):
                {body[2] or "pass"}
                return {{"pose": np.array(pose0, dtype=float)}}
            def step(self, state, u_odo, z, mask):
                {body[3] or "pass"}
                return state, state["pose"]
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", f"dr,{mod}:G", "-c",
                             "nominal", "--seeds", "2"))
    assert "GeneratorExit" in line and f"{mod}:G" in line
    assert not (tmp_path / "store").exists() or not any((tmp_path / "store").rglob("*.parquet"))


@pytest.mark.parametrize("kwargs", [
    "gain={[1]: 2}", "gain=" + "-" * 100_000 + "1", "gain={1, 2}", "gain=1j", "gain=b'x'",
    "gain={1: 2}", "gain=" + "[" * 30 + "]" * 30, "gain=" + "9" * 40, "gain=(" * 300,
])
def test_keyword_arguments_that_break_literal_eval_are_one_line(tmp_path, kwargs):
    """Cause: parse_call caught only SyntaxError/ValueError of ast.literal_eval (TypeError
    for unhashable keys, RecursionError/MemoryError for deep input were tracebacks) and took
    values JSON cannot hold (sets, complex, bytes) into artifact keys."""
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", f"nope:Obs({kwargs})",
                             "-c", "nominal", "--seeds", "2"))
    assert "bad keyword arguments" in line or "longer than" in line, line
    assert len(line) < 400


# ---------------------------------------------------------------- theme 6: executors
def _silent_server():
    """A TCP server that accepts and never says a word (as an HTTP server to Dask)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []

    def serve():
        while True:
            try:
                conns.append(srv.accept()[0])
            except OSError:
                return

    threading.Thread(target=serve, daemon=True).start()
    return srv


def test_a_scheduler_that_is_not_dask_fails_in_bounded_time(tmp_path):
    """Cause: distributed bounds the TCP connect by --scheduler's timeout, not the
    handshake read after it: a server that accepts and never answers hung for good."""
    pytest.importorskip("distributed")
    srv = _silent_server()
    try:
        t0 = time.monotonic()
        res = run(tmp_path, "--scheduler", f"tcp://127.0.0.1:{srv.getsockname()[1]}",
                  "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2",
                  env={"WMBENCH_SCHEDULER_TIMEOUT": "2"}, timeout=120)
        assert time.monotonic() - t0 < 60
        assert "no Dask scheduler answered" in only_error_line(res)
    finally:
        srv.close()


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _gone(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] \
            in ("Z", "X")
    except OSError:
        return True


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_end_with_their_client(tmp_path, sig):
    """Cause: SIGTERM to a --jobs run killed the client only (no handler); its workers and
    the resource tracker kept running. Now SIGTERM stops the run as Ctrl-C does (exit 143),
    and a worker also exits when its client is gone for any reason (SIGKILL)."""
    p = subprocess.Popen([*CLI, "--jobs", "2", "--store", str(tmp_path / "store"),
                          "closedloop", "-o", "dr,ekf", "-c", "sweep24", "--seeds", "400", "-q"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        deadline = time.monotonic() + 120
        kids: list[int] = []
        while time.monotonic() < deadline and len(kids) < 3 and p.poll() is None:
            time.sleep(0.3)
            kids = _children(p.pid)
        assert len(kids) >= 3, "the workers (and the resource tracker) did not start"
        time.sleep(1.0)
        os.kill(p.pid, sig)
        p.wait(timeout=60)
        if sig == signal.SIGTERM:
            assert p.returncode == 143, p.stderr.read()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(_gone(k) for k in kids):
            time.sleep(0.2)
        assert all(_gone(k) for k in kids), [k for k in kids if not _gone(k)]
    finally:
        if p.poll() is None:
            p.kill()


def test_jobs_are_validated_and_capped(tmp_path):
    """Cause: --jobs had no cap (1000 workers: a process limit's BlockingIOError) and no
    check of its range (99999999999999999999: an OverflowError)."""
    for bad in ("-1", "99999999999999999999"):
        line = one_error_line(wm(tmp_path / "store", "--jobs", bad, "closedloop", "-o", "dr",
                                 "-c", "nominal", "--seeds", "2"))
        assert "--jobs must be a whole number" in line
    from wmbench.runs.execute import worker_count

    assert worker_count(1000) == (os.cpu_count() or 1) and worker_count(0) == worker_count(1000)
    res = run(tmp_path, "--jobs", "1000", "closedloop", "-o", "dr", "-c", "nominal",
              "--seeds", "2", "-q")
    assert res.returncode == 0 and "Traceback" not in res.stderr
    res = run(tmp_path, "--jobs", "1000", "closedloop", "-o", "ekf", "-c", "nominal",
              "--seeds", "2")
    assert res.returncode == 0 and f"--jobs 1000 is more than the {os.cpu_count()} cores" \
        in res.stderr


# ---------------------------------------------------------------- theme 8: config fields
def _scenario(tmp_path: Path, old: str, new: str, name="s.toml") -> Path:
    assert old in PAPER
    f = tmp_path / name
    f.write_text(PAPER.replace(old, new))
    return f


@pytest.mark.parametrize("old,new,needle", [
    ("sig_r = [0.05, 0.35]", "sig_r = [-1, -0.5]", "sig_r must be >= 0"),
    ("dropout_len = [6, 27]", "dropout_len = [-30, -20]", "dropout_len must be >= 0"),
    ("dropout_period = [30, 69]", "dropout_period = [10, 69]",
     "dropout_period must be >= dropout_len + 1"),
])
def test_one_validator_for_condition_fields(tmp_path, old, new, needle):
    """Cause: a scenario's expert.randomization had a validator of its own, which took
    negative noise levels and outage lengths (and `train` trained on them)."""
    f = _scenario(tmp_path, old, new)
    for args in (("closedloop", "-o", "dr", "-c", "nominal", "--scenario", str(f)),
                 ("train", "--model", "ssm_dr", "--scenario", str(f), "--dry-run")):
        line = one_error_line(wm(tmp_path / "store", *args))
        assert "expert.randomization" in line and needle in line, line
    field = new.split(" =")[0]
    value = new.split("[")[1].split(",")[0]
    conds = tmp_path / "c.toml"
    conds.write_text((REPO / "configs" / "conditions.toml").read_text()
                     + f"\n[condition.hostile]\n{field} = {value}\n")
    if field != "dropout_period":
        line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c",
                                 "hostile", "--conditions-file", str(conds)))
        assert needle in line  # the very same rule


def test_a_time_step_that_overflows_is_refused(tmp_path):
    f = _scenario(tmp_path, "dt = 0.1", "dt = 1e-300")
    line = one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal",
                             "--scenario", str(f)))
    assert "dt must be >= 0.0001" in line
    f = _scenario(tmp_path, "speed = 1.0", "speed = 1e300", "speed.toml")
    assert "within" in one_error_line(wm(tmp_path / "store", "closedloop", "-o", "dr",
                                         "--scenario", str(f)))


ESC = "\x1b]0;pwned\x07\x1b[2J"


def test_no_escape_sequence_reaches_the_terminal(tmp_path, monkeypatch):
    """Cause: text from config files and data (a scenario's description, a condition's
    name, SQL values, names in error lines) was written raw to the terminal."""
    d = tmp_path / "scenarios"
    d.mkdir()
    (d / "evil.toml").write_text(PAPER.replace('name = "paper"', 'name = "evil"').replace(
        PAPER.split("description = ")[1].split("\n")[0], json.dumps("a world " + ESC)))
    monkeypatch.setenv("WMBENCH_SCENARIOS", str(d))
    outputs = [wm(tmp_path / "store", "scenarios"),
               wm(tmp_path / "store", "sql", f"SELECT {json.dumps(ESC)[1:-1]!r} AS v".replace(
                   "\\x1b", "' || chr(27) || '").replace("\\x07", "' || chr(7) || '")),
               wm(tmp_path / "store", "closedloop", "-o", "dr" + ESC, "-c", "nominal"),
               wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal" + ESC)]
    conds = tmp_path / "c.toml"
    conds.write_text((REPO / "configs" / "conditions.toml").read_text()
                     + '\n[condition."evil\\u001b]0;pwned\\u0007"]\nsig_r = 0.2\n')
    outputs.append(wm(tmp_path / "store", "closedloop", "-o", "dr", "-c", "nominal",
                      "--conditions-file", str(conds)))
    assert "a world" in outputs[0].stdout and "\\x1b" in outputs[0].stdout
    for res in outputs:
        assert "\x1b" not in res.stdout and "\x1b" not in res.stderr, res.output
        assert "Traceback" not in res.output
    assert "printable" in one_error_line(outputs[-1])


def test_warnings_never_precede_an_error_line(tmp_path, monkeypatch):
    """Cause: numpy RuntimeWarnings of a computation on hostile input were printed (two
    lines each, 16 in the sweep) before the command's one error line."""
    (tmp_path / "warns.py").write_text(textwrap.dedent('''
        import numpy as np

        class W:
            def init(self, pose0, ctx):
                for _ in range(8):
                    np.log(np.zeros(2))  # RuntimeWarning: divide by zero
                    np.sqrt(-np.ones(2))  # RuntimeWarning: invalid value
                return {"pose": np.array(pose0, dtype=float)}
            def step(self, state, u_odo, z, mask):
                return state, state["pose"] * np.nan
    '''))
    res = run(tmp_path, "closedloop", "-o", "warns:W", "-c", "nominal", "--seeds", "2")
    assert "non-finite" in only_error_line(res)


# ---------------------------------------------------------------- theme 9: options
BIG = "99999999999999999999"


def _int_options():
    import typer

    from wmbench.cli import app

    out = []

    def walk(c, path):
        for name, sub in getattr(c, "commands", {}).items():
            walk(sub, [*path, name])
        args = [p for p in c.params if p.param_type_name == "argument" and p.required]
        for p in c.params:
            if p.param_type_name == "option" and type(p.type).__name__.startswith("Int"):
                out.append((path, p.opts[0], ["x"] * len(args)))

    walk(typer.main.get_command(app), [])
    return out


INT_OPTIONS = _int_options()


@pytest.mark.parametrize("path,opt,args", INT_OPTIONS,
                         ids=[" ".join([*p, o]) for p, o, _ in INT_OPTIONS])
def test_every_integer_option_is_bounded(tmp_path, path, opt, args):
    """Cause: integer options had no bounds; 99999999999999999999 reached numpy or the OS
    (OverflowError tracebacks, the rollout one after trajectories were written)."""
    argv = [opt, BIG, *path] if not path else [*path, *args, opt, BIG]
    if not path:  # a root option (--jobs): give it a command to run
        argv = [opt, BIG, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", "2"]
    res = wm(tmp_path / "store", *argv)
    line = one_error_line(res)
    assert opt in line or "--" in line, line
    assert not (tmp_path / "store").exists()


def test_a_figure_that_cannot_be_written_is_one_line(tmp_path, monkeypatch):
    """Cause: `plot --out` into a folder that cannot be written was a PermissionError
    traceback (simulated: the tests may run as root)."""
    import wmbench.report.figures as F

    def denied(self, data):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "write_bytes", denied)
    line = one_error_line(wm(tmp_path / "store", "plot", "trajectory", "-o", "dr", "-c",
                             "nominal", "--out", str(tmp_path / "t.png")))
    assert "cannot write the figure" in line and "Permission denied" in line
    assert F.FORMATS
    assert sys.getrecursionlimit() >= 1000
