"""The worked example of docs/architecture.md: a new protocol (a replay scored after a
warm-up, its own artifact kind) and a new statistic (Kendall's tau), built from the files
in tests/fixtures/toy_protocol/ alone, planned, computed, cached and ranked like
wmbench's own."""

import json
import re
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from cliutil import wm
from scipy.stats import kendalltau, spearmanr

FIXTURE = Path(__file__).parent / "fixtures" / "toy_protocol"
DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
SCOPE = ["-o", "dr,ekf", "-c", "nominal,compound,sig_r=0.5", "--seeds", "3"]


@pytest.fixture
def toy(monkeypatch):
    """The toy kind, statistic and command registered; all three taken back after."""
    monkeypatch.syspath_prepend(str(FIXTURE))
    for name in ("late_replay", "late_replay_kind", "late_replay_cmds", "kendall_tau"):
        sys.modules.pop(name, None)
    from kendall_tau import KENDALL
    from late_replay_cmds import replaylate
    from late_replay_kind import KIND

    from wmbench.cli import app
    from wmbench.runs.kinds import register_kind, unregister_kind
    from wmbench.stats.statistics import register_statistic, unregister_statistic

    register_kind(KIND)
    register_statistic(KENDALL)
    app.command("replaylate")(replaylate)
    try:
        yield KIND
    finally:
        app.registered_commands.pop()
        unregister_statistic(KENDALL.name)
        unregister_kind(KIND.name)


def _means(store: Path, kind: str, column: str) -> dict[tuple[str, str], float]:
    out: dict[tuple[str, str], list[float]] = {}
    for f in sorted((store / kind).glob("*.parquet")):
        for r in pq.read_table(f).to_pylist():
            out.setdefault((r["observer"], r["condition"]), []).append(r[column])
    return {k: float(np.mean(v)) for k, v in out.items()}


def test_the_doc_names_the_files_of_the_example():
    text = DOC.read_text()
    named = set()
    for title in ("## Adding a protocol", "## Adding a statistic"):
        section = text.split(title, 1)[1].split("\n## ", 1)[0]
        named |= set(re.findall(r"tests/fixtures/toy_protocol/([\w.]+)", section))
    assert named == {p.name for p in FIXTURE.iterdir() if p.is_file()}


def test_a_new_kind_and_statistic_plan_compute_and_rank(tmp_path, toy):
    from wmbench.runs.kinds import table_names

    assert "replay_late" in table_names()
    r = wm(tmp_path, "replaylate", *SCOPE, "--warmup", "50")
    assert r.exit_code == 0, r.output
    assert "6 computed, 0 cached" in r.stdout
    assert len(list((tmp_path / "replay_late").glob("*.parquet"))) == 6
    r = wm(tmp_path, "replaylate", *SCOPE, "--warmup", "50")
    assert "0 computed, 6 cached" in r.stdout  # keyed like every other kind
    # a rank without its inputs names the toy's own command (from its unit)
    r = wm(tmp_path, "rank", *SCOPE, "-m", "late_pos", "--warmup", "80")
    assert r.exit_code == 2 and "wmbench" in r.stderr and "replaylate" in r.stderr
    assert "--warmup 80" in r.stderr
    r = wm(tmp_path, "rank", *SCOPE, "-m", "late_pos,replay_pos", "--warmup", "50",
           "--seed-bootstrap", "20", "--compute", "--json")
    assert r.exit_code == 0, r.output
    rows = {row["metric"]: row for row in json.loads(r.stdout)["summary"]}
    y = _means(tmp_path, "closedloop", "ct_rmse_m")
    for metric, kind in (("late_pos", "replay_late"), ("replay_pos", "replay")):
        x = _means(tmp_path, kind, "pos_rmse_m")
        keys = sorted(y)
        xs, ys = [x[k] for k in keys], [y[k] for k in keys]
        assert rows[metric]["kendall_tau"] == pytest.approx(kendalltau(xs, ys).statistic)
        assert rows[metric]["rho"] == pytest.approx(spearmanr(xs, ys).statistic)
        lo, hi = rows[metric]["kendall_tau_lo"], rows[metric]["kendall_tau_hi"]
        assert lo is not None and lo <= hi  # the interval SQL lists the new statistic
    # the leaderboard computes every statistic with its numpy mirror: the same number
    r = wm(tmp_path, "proxies", *SCOPE, "-m", "late_pos,replay_pos", "--warmup", "50",
           "--seed-bootstrap", "0", "--splits", "0", "--json")
    assert r.exit_code == 0, r.output
    board = {row["score"]: row for row in json.loads(r.stdout)["leaderboard"]}
    for metric in ("late_pos", "replay_pos"):
        assert board[metric]["kendall_tau"] == pytest.approx(rows[metric]["kendall_tau"])


def test_without_the_registration_nothing_changes():
    from wmbench.runs.kinds import table_names
    from wmbench.stats.rank import sql_fingerprint
    from wmbench.stats.statistics import names

    assert "replay_late" not in table_names() and "kendall_tau" not in names()
    # wmbench's own rank SQL, pinned: it moves only when that SQL does (issue 27's basic
    # bootstrap intervals moved it from 0543785f977a4524), never with a toy registration
    assert sql_fingerprint() == "dd74d9ab907ccad9"
