"""CLI habits (issue 15): --version, completion, choices, flags, help on every option,
--store after the command, one meaning per short flag, --csv/--json, seed lists, the store
footer, --quiet, compact output, piped output."""

import csv
import io
import json
import os
import pty
import subprocess
import sys
from pathlib import Path

import pytest
from cliutil import artifacts, one_error_line, runner, wm
from storeutil import keys, scratch

from wmbench.cli import app
from wmbench.cli.common import parse_seeds

WM = Path(sys.executable).parent / "wmbench"  # the installed entry point
EVAL = ("-o", "dr,ekf", "-c", "nominal", "--seeds", "2")


def run_wm(*args, cwd=None, env=None, **kw):
    return subprocess.run([str(WM), *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})}, timeout=300, **kw)


def commands():
    """(path, click command) of every command, subcommands of groups included."""
    from typer.main import get_command

    root = get_command(app)
    out = []

    def walk(cmd, path):
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, (*path, name))
        else:
            out.append((" ".join(path), cmd))

    walk(root, ())
    return root, out


# ---------------------------------------------------------------- version, completion
def test_version_through_the_entry_point():
    from wmbench import __version__

    r = run_wm("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"wmbench {__version__}"


def test_shell_completion_script_and_choices(tmp_path):
    # typer's --show-completion detects the shell from the process's ancestors (none
    # under an orphaned background job); the script itself is what the completion
    # instruction prints, whatever the ancestors
    r = run_wm(env={"_WMBENCH_COMPLETE": "source_bash"})
    assert r.returncode == 0 and "_WMBENCH_COMPLETE" in r.stdout and "complete " in r.stdout

    def complete(line: str) -> list[str]:
        words = line.split(" ")
        r = run_wm(env={"_WMBENCH_COMPLETE": "complete_bash", "COMP_WORDS": line,
                        "COMP_CWORD": str(len(words) - 1)}, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        return r.stdout.split()

    assert complete("wmbench closedloop --timing ") == ["paper", "causal"]
    assert complete("wmbench rollout --mode p") == ["policy"]
    assert "kanayama" in complete("wmbench replay --controller ")
    assert "core" in complete("wmbench closedloop --observers ")
    assert "dr,ekf" in complete("wmbench closedloop --observers dr,e")
    assert "sweep24" in complete("wmbench rank --conditions sw")
    assert "replay_pos" in complete("wmbench rank --metric replay_p")
    assert "closed-lap" in complete("wmbench closedloop --scenario clo")


def test_choices_are_the_librarys():
    from wmbench import vocabulary
    from wmbench.cli import common

    assert common.TIMINGS == vocabulary.TIMINGS
    assert common.CONTROLLERS == vocabulary.CONTROLLERS
    assert common.MODES == vocabulary.MODES
    for cmd, needle in (("closedloop", "paper|causal"), ("replay",
                        "pure_pursuit|pure_pursuit_time|kanayama|stanley"),
                        ("rollout", "measured|policy")):
        r = runner.invoke(app, [cmd, "--help"], env={"COLUMNS": "200"})
        assert needle in r.stdout, (cmd, r.stdout)


# ---------------------------------------------------------------- every option
def test_every_option_has_help_and_booleans_are_flags():
    root, cmds = commands()
    missing, not_flags = [], []
    for path, cmd in [("", root), *cmds]:
        for p in cmd.params:
            if not (getattr(p, "help", None) or "").strip():
                missing.append(f"{path} {p.opts}")
            desc = getattr(p, "type_descriptor", None)
            if getattr(p, "is_flag", False) or getattr(desc, "annotation", None) is bool:
                if not (p.is_flag and not p.secondary_opts):
                    not_flags.append(f"{path} {p.opts}")
    assert len(cmds) >= 19
    assert missing == [] and not_flags == []


def test_help_shows_flags_without_a_type():
    _, cmds = commands()
    for path, _ in cmds:
        r = runner.invoke(app, [*path.split(), "--help"], env={"COLUMNS": "200"})
        assert r.exit_code == 0, (path, r.output)
        assert "<bool>" not in r.stdout, path


def test_one_meaning_per_short_flag():
    root, cmds = commands()
    meaning: dict[str, set[str]] = {}
    for _, cmd in [("", root), *cmds]:
        for p in cmd.params:
            # one meaning: `-c` is --conditions, or --condition where a command takes one
            longs = [o.removesuffix("s") for o in p.opts if o.startswith("--")]
            for o in p.opts:
                if not o.startswith("--"):
                    meaning.setdefault(o, set()).update(longs)
    assert {k: v for k, v in meaning.items() if len(v) > 1} == {}
    assert meaning["-m"] == {"--metric"} and meaning["-o"] == {"--observer"}
    assert meaning["-c"] == {"--condition"}


def test_every_command_takes_store_after_its_name():
    _, cmds = commands()
    lacking = [path for path, cmd in cmds
               if not any("--store" in p.opts for p in cmd.params)]
    assert lacking == []


# ---------------------------------------------------------------- --store, footer
def test_store_after_the_subcommand_is_the_global_one(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    r1 = runner.invoke(app, ["--store", str(a), "closedloop", *EVAL, "--json"])
    r2 = runner.invoke(app, ["closedloop", "--store", str(b), *EVAL, "--json"])
    assert r1.exit_code == 0 and r2.exit_code == 0, r2.output
    j1, j2 = json.loads(r1.stdout), json.loads(r2.stdout)
    assert j1["store"]["path"] == str(a.absolute()) and j2["store"]["path"] == str(b.absolute())
    assert artifacts(a) == artifacts(b) and j1["summary"] == j2["summary"]
    # given after the command it wins over the global one (and over $WMBENCH_STORE)
    r3 = runner.invoke(app, ["--store", str(tmp_path / "c"), "artifacts", "list", "--store",
                             str(a), "--json"])
    assert r3.exit_code == 0 and len(json.loads(r3.stdout)["artifacts"]) == 2
    assert not (tmp_path / "c").exists()


def test_footer_names_the_store_and_warns_when_missing(tmp_path):
    r = wm(tmp_path / "s", "closedloop", *EVAL)
    assert r.exit_code == 0
    assert r.stderr.splitlines()[-1] == f"store: {(tmp_path / 's').absolute()} (new)"
    r = wm(tmp_path / "s", "closedloop", *EVAL)
    assert r.stderr.splitlines()[-1] == f"store: {(tmp_path / 's').absolute()}"
    # from an empty directory the default store ./artifacts does not exist: say so
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "WMBENCH_STORE"}
    res = subprocess.run([str(WM), "artifacts", "list"], cwd=empty, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "0 artifact(s)" in res.stdout
    assert f"warning: store {empty / 'artifacts'} does not exist" in res.stderr
    res = subprocess.run([str(WM), "artifacts", "list", "--json"], cwd=empty, env=env,
                         capture_output=True, text=True, timeout=120)
    assert json.loads(res.stdout)["store"] == {"path": str(empty / "artifacts"), "exists": False}
    assert list(empty.iterdir()) == []  # nothing created


# ---------------------------------------------------------------- usage errors
def test_usage_errors_are_one_line(tmp_path):
    for args, needle in ((["closedloop", "--timing", "late"], "'late' is not one of"),
                         (["closedloop", "--no-such-option"], "No such option"),
                         (["rollout", "--mode", "open"], "--mode"),
                         (["compare", "ekf"], "Missing argument")):
        line = one_error_line(wm(tmp_path, *args))
        assert needle in line and "--help" in line
    r = run_wm("closedloop", "--timing", "late", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("error:")
    assert artifacts(tmp_path) == []


# ---------------------------------------------------------------- seeds
def test_parse_seeds():
    from wmbench import api
    from wmbench.errors import WmbenchError
    from wmbench.runs.base import seed_range

    assert parse_seeds("3") == (0, 1, 2) == parse_seeds("0-2") == parse_seeds("2,0-1,1")
    assert parse_seeds("0-4,20") == (0, 1, 2, 3, 4, 20)
    assert parse_seeds("7") == tuple(range(7)) == parse_seeds(7)
    # the API takes the same text (a str is never iterated digit by digit)
    assert api.seeds_of("10") == tuple(range(10)) and api.seeds_of("0-1,5") == (0, 1, 5)
    assert api.seeds_of([4, 2]) == (4, 2) and api.seeds_of(3) == (0, 1, 2)
    with pytest.raises(WmbenchError, match="expected a count"):
        seed_range("0-9")


def test_seed_lists_and_ranges_keep_the_count_keys(tmp_path):
    def run(seeds):
        r = wm(tmp_path, "closedloop", "-o", "dr", "-c", "nominal", "--seeds", seeds, "--json")
        assert r.exit_code == 0, r.output
        return json.loads(r.stdout)

    n3, r3 = run("3"), run("0-2")
    assert [a["key"] for a in n3["artifacts"]] == [a["key"] for a in r3["artifacts"]]
    assert r3["artifacts"][0]["status"] == "cached"
    odd = run("4,1")
    assert odd["artifacts"][0]["key"] != n3["artifacts"][0]["key"]
    assert odd["artifacts"][0]["key"] == run("1,4")["artifacts"][0]["key"]
    r = wm(tmp_path, "sql", "SELECT seed FROM closedloop_all WHERE artifact = "
           f"'{odd['artifacts'][0]['key']}' ORDER BY seed", "--json")
    assert [x["seed"] for x in json.loads(r.stdout)] == [1, 4]
    assert next(s for s in odd["summary"] if s["metric"] == "ct_rmse_m")["n"] == 2
    # a study design or the report needs 0..N-1
    line = one_error_line(wm(tmp_path, "study", "run", "--seeds", "1,4"))
    assert "--seeds must be the seeds 0..N-1" in line


# ---------------------------------------------------------------- --csv / --latex
def _csv(res):
    assert res.exit_code == 0, res.output
    return list(csv.DictReader(io.StringIO(res.stdout)))


def test_csv_wherever_a_table_is_printed(tmp_path):
    store = scratch(tmp_path / "store", full=True)
    j = json.loads(wm(store, "closedloop", *EVAL, "--json").stdout)
    rows = _csv(wm(store, "closedloop", *EVAL, "--csv"))
    assert len(rows) == len(j["summary"]) == 14
    assert {(r["observer"], r["metric"]): float(r["mean"]) for r in rows} == {
        (s["observer"], s["metric"]): s["mean"] for s in j["summary"]}  # full precision
    assert len(_csv(wm(store, "replay", *EVAL, "--csv"))) == 4
    roll = _csv(wm(store, "rollout", *EVAL, "--H", "5", "--k", "1,inf", "--csv"))
    assert {(r["observer"], r["k"]) for r in roll} == {(o, k) for o in ("dr", "ekf")
                                                      for k in ("1", "inf")}
    assert [r["status"] for r in _csv(wm(store, "simulate", "-c", "nominal", "--seeds", "2",
                                         "--csv"))] == ["cached"]
    listed = _csv(wm(store, "artifacts", "list", "--csv"))
    assert sorted(r["key"] for r in listed if r["kind"] == "closedloop") == keys(store)
    shown = _csv(wm(store, "artifacts", "show", keys(store)[0], "--csv"))
    assert len(shown) == 2 and {"ct_rmse_m", "seed"} <= set(shown[0])
    assert _csv(wm(store, "artifacts", "verify", "--csv")) == []
    assert {r["check"] for r in _csv(wm(store, "check", "dr", "--csv"))} >= {"shapes"}
    assert "paper" in {r["name"] for r in _csv(wm(store, "scenarios", "--csv"))}
    assert len(_csv(wm(store, "models", "--csv"))) > 5
    assert {r["name"] for r in _csv(wm(store, "rank", "--list-metrics", "--csv"))} >= {
        "replay_pos"}
    line = one_error_line(wm(store, "closedloop", *EVAL, "--csv", "--json"))
    assert "--json or --csv" in line


def test_rank_csv_latex_and_errorshape_csv(tmp_path):
    store = scratch(tmp_path / "store", full=True)
    scope = ("-o", "dr,ekf", "-c", "nominal", "--seeds", "2")
    rows = _csv(wm(store, "rank", *scope, "-m", "replay_pos,replay_head", "--csv"))
    assert [r["metric"] for r in rows] == ["replay_pos", "replay_head"]
    res = wm(store, "rank", *scope, "-m", "replay_pos,replay_head", "--latex")
    assert res.exit_code == 0, res.output
    tex = res.stdout
    assert tex.startswith(r"\begin{table}") and r"\toprule" in tex and r"\bottomrule" in tex
    assert r"replay\_pos &" in tex and r"$\rho$" in tex
    shapes = _csv(wm(tmp_path / "es", "errorshape", "--steps", "40", "--csv"))
    assert len(shapes) >= 3 and "ct_rmse_m" in shapes[0]


# ---------------------------------------------------------------- --quiet
TINY_ZOO = """
schema = 1
[defaults]
curriculum = "tiny"
epochs = 1
batch = 4
steps = 40
[curriculum.tiny]
suffix = ""
train = 4
val = 2
[model.gru_dr]
arch = "gru"
anchor = "dr"
"""


def test_quiet_prints_nothing_on_every_computing_command(tmp_path, monkeypatch):
    zoo = tmp_path / "zoo.toml"
    zoo.write_text(TINY_ZOO)
    monkeypatch.setenv("WMBENCH_MODELS", str(zoo))
    study = Path(__file__).resolve().parents[1] / "data" / "mini_study.toml"
    store = tmp_path / "store"
    runs = [
        ("simulate", "-c", "nominal", "--seeds", "2"),
        ("replay", *EVAL), ("closedloop", *EVAL),
        ("rollout", *EVAL, "--H", "5", "--k", "1,inf"),
        ("errorshape", "--steps", "40"),
        ("rank", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2", "-m", "replay_pos"),
        ("compare", "ekf", "dr", "-c", "nominal", "--seeds", "2", "--boot", "50",
         "--perm", "50"),
        ("train", "--model", "gru_dr", "--workers", "1"),
        ("study", "run", str(study), "--design", "paper", "--stage", "sim"),
        ("closedloop", *EVAL, "--dry-run"),
    ]
    for args in runs:
        for _ in range(2):  # computed, then cached
            res = wm(store, *args, "-q")
            assert res.exit_code == 0, (args, res.output)
            assert res.stdout == "" and res.stderr == "", (args, res.output)


# ---------------------------------------------------------------- compact output
def test_large_results_are_compact_unless_full(tmp_path, monkeypatch):
    from wmbench.cli import eval_cmds

    monkeypatch.setattr(eval_cmds, "COMPACT_ROWS", 2)
    args = ("closedloop", "-o", "dr,ekf", "-c", "nominal,compound", "--seeds", "2")
    r = wm(tmp_path, *args)
    assert r.exit_code == 0, r.output
    body = [ln for ln in r.stdout.splitlines() if ln.startswith("│")]
    assert len(body) == 2 and "mean over 2 conditions" in r.stdout
    r = wm(tmp_path, *args, "--full")
    assert len([ln for ln in r.stdout.splitlines() if ln.startswith("│")]) == 4


# ---------------------------------------------------------------- piped output
def test_piped_stdout_has_no_progress_lines(tmp_path):
    """stderr a terminal (bars drawn there), stdout a pipe: the table arrives clean; with
    stderr a pipe that rich is told to treat as a terminal, no bar is drawn at all."""
    args = [str(WM), "--store", str(tmp_path / "s"), "rollout", *EVAL, "--H", "5,20",
            "--k", "1,inf", "--full"]
    master, slave = pty.openpty()
    try:
        res = subprocess.run(args, stdout=subprocess.PIPE, stderr=slave, text=True,
                             timeout=300)
    finally:
        os.close(slave)
        os.close(master)
    assert res.returncode == 0
    lines = res.stdout.splitlines()
    assert lines and all(ln.strip() for ln in lines), res.stdout
    assert "\x1b" not in res.stdout and "\r" not in res.stdout
    assert len([ln for ln in lines if ln.startswith("│")]) == 8
    res = run_wm("--store", str(tmp_path / "t"), "closedloop", *EVAL,
                 env={"FORCE_COLOR": "1", "TTY_COMPATIBLE": "1", "COLUMNS": "120"})
    assert res.returncode == 0 and "\r" not in res.stderr and "━" not in res.stderr


@pytest.mark.parametrize("cmd", ["closedloop", "replay", "rollout", "rank", "compare"])
def test_help_mentions_seed_lists(cmd):
    r = runner.invoke(app, [cmd, "--help"], env={"COLUMNS": "200"})
    assert "0-9,20" in r.stdout
