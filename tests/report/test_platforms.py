"""The platforms study (configs/platforms.toml, `make platforms`) in miniature: every
protocol, the rank tables, the proxy leaderboard and the report on the three robots."""

import json
import os

import pytest

from tests.cliutil import wm

MINI = "tests/data/mini_platforms.toml"


@pytest.fixture
def tiny_models(monkeypatch):
    monkeypatch.setenv("WMBENCH_MODELS", os.path.join("tests", "data", "tiny_models.toml"))


def test_platforms_end_to_end(tmp_path, tiny_models):
    store = tmp_path / "store"
    res = wm(store, "study", "run", MINI, "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["scenarios"] == ["paper", "car", "quadrotor"]
    res = wm(store, "sql", "SELECT plant, count(*) AS n FROM closedloop GROUP BY 1 ORDER BY 1",
             "--json")
    assert [r["plant"] for r in json.loads(res.stdout)] == ["bicycle", "quadrotor2d",
                                                            "unicycle"]
    out = tmp_path / "report"
    res = wm(store, "report", "--study", MINI, "--out", str(out), "--json")
    assert res.exit_code == 0, res.output
    text = (out / "index.md").read_text()
    assert "car" in text and "quadrotor" in text
