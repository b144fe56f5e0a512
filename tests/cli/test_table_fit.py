"""Tables fit 80-, 100- and 120-column terminals without cutting text (wmbench.cli.fit):
every line within the width, no ellipsis, every identifying name and every number whole,
intervals beside their values (closedloop, replay, rollout, rank, proxies, artifacts list,
dry runs)."""

import json
import re

import pytest
from cliutil import wm
from rich.console import Console

from wmbench.cli import common
from wmbench.cli.fit import Column, Pair, fit, layout

WIDTHS = (80, 100, 120)
SCOPE = ["-o", "dr,ekf", "-c", "nominal,dropout_len=34,sig_r=0.5", "--seeds", "3"]
SCORES = "replay_pos,replay_lat,replay_cmd,rollout_pos_H20_kinf,policy_pos_H20_k5"
PROXY = [*SCOPE, "-m", SCORES, "--seed-bootstrap", "40", "--splits", "10"]


@pytest.fixture
def columns(request):
    """Set the width of wmbench's stdout console (as $COLUMNS does), restored after."""
    console = common.stdout.real()
    old = console._width

    def set_width(n: int) -> None:
        console.width = n

    yield set_width
    console._width = old


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("fitstore")
    for cmd in (["closedloop", *SCOPE], ["replay", *SCOPE],
                ["rollout", *SCOPE, "--H", "5,20,80", "--k", "1,5,20,inf"],
                ["proxies", *PROXY, "--compute"]):
        r = wm(root, *cmd, "--quiet")
        assert r.exit_code == 0, r.output
    return root


def _fits(text: str, width: int) -> None:
    lines = text.splitlines()
    assert lines
    too_long = [ln for ln in lines if len(ln) > width]
    assert not too_long, f"{len(too_long)} line(s) wider than {width}: {too_long[0]!r}"
    assert "…" not in text, "a cell was cut"


def _numbers(text: str) -> set[str]:
    return set(re.findall(r"-?\d+\.\d+", text))


@pytest.mark.parametrize("width", WIDTHS)
def test_closedloop_and_replay_keep_every_name_and_interval(store, columns, width):
    columns(width)
    for kind in ("closedloop", "replay"):
        r = wm(store, kind, *SCOPE)
        assert r.exit_code == 0, r.output
        _fits(r.stdout, width)
        summary = json.loads(wm(store, kind, *SCOPE, "--json").stdout)["summary"]
        shown = _numbers(r.stdout)
        for row in summary:
            assert row["observer"] in r.stdout and row["condition"] in r.stdout
            assert f"{row['mean']:.3f}" in shown, (kind, row["metric"])
            assert f"±{row['ci95']:.3f}" in r.stdout, (kind, row["metric"])


@pytest.mark.parametrize("width", WIDTHS)
def test_rollout_pivot_and_full_table_have_intervals(store, columns, width):
    columns(width)
    args = ["rollout", *SCOPE, "--H", "5,20,80", "--k", "1,5,20,inf"]
    rows = json.loads(wm(store, *args, "--json").stdout)["summary"]
    assert all(r["pos_ci95_m"] > 0 and r["head_ci95_rad"] > 0 for r in rows)
    r = wm(store, *args, "-c", "nominal")
    _fits(r.stdout, width)
    nominal = [x for x in rows if x["condition"] == "nominal"]
    for x in nominal:
        assert f"{x['pos_m']:.3f}" in r.stdout and f"±{x['pos_ci95_m']:.3f}" in r.stdout
    # k in numeric order (1, 5, 20, inf), not as text (1, 20, 5, inf)
    heads = re.findall(r"k=(\w+)", r.stdout)
    groups = "/".join(heads).replace("/1/", "|1/").split("|")  # one group per H
    assert groups[0].startswith("1") and len(groups) >= 3, heads
    for g in groups:
        ks = [float(k) for k in g.split("/")]
        assert ks == sorted(ks), heads
    assert "20/inf" in "/".join(heads)
    full = wm(store, *args, "--full")
    _fits(full.stdout, width)
    for x in rows:
        assert f"±{x['pos_ci95_m']:.3f}" in full.stdout
    assert "dropout_len=34" in full.stdout and "sig_r=0.5" in full.stdout


@pytest.mark.parametrize("width", WIDTHS)
def test_proxies_and_rank_keep_score_names_and_count_intervals(store, columns, width):
    columns(width)
    r = wm(store, "proxies", *PROXY)
    assert r.exit_code == 0, r.output
    _fits(r.stdout, width)
    board = json.loads(wm(store, "proxies", *PROXY, "--json").stdout)["leaderboard"]
    for row in board:
        assert re.search(rf"\b{row['score']}\b", r.stdout), row["score"]
        assert f"{row['rho']:.3f}" in r.stdout
    # every bracket of the top-1 column holds whole counts
    assert re.search(r"\s\[\d+, \d+\]", r.stdout)
    r = wm(store, "rank", *SCOPE, "-m", SCORES, "--seed-bootstrap", "40", "--compare",
           "replay_pos", "--per-condition")
    assert r.exit_code == 0, r.output
    _fits(r.stdout, width)
    for m in SCORES.split(","):
        assert re.search(rf"\b{m}\b", r.stdout)
        assert f"{m} pick" in r.stdout.replace("\n", " ") or m in r.stdout


@pytest.mark.parametrize("width", WIDTHS)
def test_artifacts_list_and_dry_run_fit(store, columns, width):
    columns(width)
    r = wm(store, "artifacts", "list")
    assert r.exit_code == 0, r.output
    _fits(r.stdout, width)
    listed = json.loads(wm(store, "artifacts", "list", "--json").stdout)["artifacts"]
    for a in listed:
        assert a["key"] in r.stdout
        assert a["scenario"] == "paper"
    assert {a["controller"] for a in listed} == {"pure_pursuit"}
    assert "pure_pursuit" in r.stdout and "scenario" in r.stdout
    r = wm(store, "closedloop", *SCOPE, "--dry-run")
    _fits(r.stdout, width)
    assert r.stdout.count("cached") >= 6


def test_fit_wraps_then_stacks_and_never_cuts():
    cols = [Column("observer", "left", key=True), Column("condition", "left", key=True),
            *[Column(f"metric {i} m") for i in range(8)]]
    name = "mymodels:LongObserver(gain=0.5, hidden=16)"
    rows = [[name, "dropout_len=34", *[Pair(f"{i}.123", f"±0.{i}45") for i in range(8)]],
            ["dr", "nominal", *[Pair("1.000", "±0.010") for _ in range(8)]]]
    console = Console(width=200, record=True)
    seen = {}
    for width in (200, 150, 120, 100, 80):
        lay = layout(cols, rows, width, console)
        seen[width] = (len(lay.parts), lay.two_lines)
        console = Console(width=width, record=True)
        for t in fit("t", cols, rows, console):
            console.print(t)
        text = console.export_text()
        _fits(text, width)
        assert name in text
        for i in range(8):
            assert f"{i}.123" in text and f"±0.{i}45" in text
    assert seen[200] == (1, False)  # everything on one line
    assert seen[150] == (1, True)  # the intervals under their values
    assert seen[80][0] > 1  # stacked, each part with the key columns


def test_count_intervals_are_whole_counts_rounded_outward():
    """A resampled count's quantiles (6.975, 10.2) print as counts (6, 11), never
    '6.975 – 11'; other statistics keep their digits (wmbench.stats.statistics)."""
    from wmbench.cli.proxies_cmds import _pair
    from wmbench.cli.rank_cmds import _cell
    from wmbench.stats import statistics
    from wmbench.stats.proxies import Estimate

    top1 = statistics.get("top1_failures")
    assert top1.fmt_bounds(6.975, 10.2) == ("6", "11")
    assert top1.fmt_bounds(7.0, 11.0) == ("7", "11")
    assert statistics.get("rho").fmt_bounds(0.88612, 0.9111) == ("0.886", "0.911")
    assert _pair(Estimate(9.0, 6.975, 10.2), "top1_failures").text(False) == "9 [6, 11]"
    row = {"top1_failures": 9, "top1_failures_lo": 6.975, "top1_failures_hi": 10.2}
    assert _cell(row, "top1_failures", True).text(True) == "9\n[6, 11]"


def test_a_title_wider_than_its_table_is_printed_whole():
    """rich cut a title wider than its table (`study /long/path/study.toml...`, losing
    "dry run, nothing computed"): it goes on its own lines, wrapped, never cut."""
    console = Console(width=60, record=True)
    title = ("study /tmp/a/very/long/path/to/some/study/file/deep/study.toml: dry run, "
             "nothing computed")
    for part in fit(title, [Column("step", "left", key=True), Column("units")],
                    [["models", "3"]], console):
        console.print(part)
    text = console.export_text()
    assert "…" not in text and "..." not in text
    assert "".join(text.split()).startswith("".join(title.split()))
