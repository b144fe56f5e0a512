"""The worked plug-in of docs/controllers.md (examples/wmbench-example-controller) passes
the checks and drives closed loops and policy-coupled rollouts by its own law; a plug-in
without a time-indexed law cannot drive policy-coupled rollouts (one error line)."""

import json
from pathlib import Path

import pytest

from tests.cliutil import artifacts, one_error_line, wm
from wmbench import api

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "wmbench-example-controller"
NAME = "wmbench_example_controller:HeadingTracker"


@pytest.fixture(autouse=True)
def example_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))


def test_the_example_passes_every_check():
    assert all(r.ok for r in api.check_controller(NAME))


def test_the_example_drives_closed_loop_and_policy_rollouts(tmp_path):
    store = tmp_path / "s"
    r = wm(store, "rollout", "-o", "dr,ekf", "-c", "nominal", "--seeds", "2", "--H", "20",
           "--k", "inf", "--mode", "policy", "--controller", f"{NAME}(gain=2.5)", "--json")
    assert r.exit_code == 0, r.output
    cfgs = [json.loads(p.read_text())["config"] for p in (store / "rollout").glob("*.json")]
    assert {c["controller"] for c in cfgs} == {f"{NAME}(gain=2.5)"}
    # the built-in episode: other logs and the plant's own law, other numbers
    r2 = wm(store, "rollout", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--H", "20",
            "--k", "inf", "--mode", "policy", "--json")
    assert r2.exit_code == 0, r2.output

    def pos(res):
        return [m["pos_m"] for m in json.loads(res.stdout)["summary"]
                if m["observer"] == "ekf" and m["mode"] == "policy"]

    assert pos(r) and pos(r2) and pos(r) != pos(r2)


def test_a_plug_in_without_a_law_cannot_drive_policy_rollouts(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    store = tmp_path / "s"
    r = wm(store, "rollout", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--H", "20",
           "--k", "inf", "--mode", "policy", "--controller", "plugin_ctrl:Tracker")
    assert "has no time-indexed law" in one_error_line(r)
    assert [a for a in artifacts(store) if a.startswith("rollout/")] == []


def test_the_installed_example_plugs_in_through_its_entry_point(tmp_path):
    """pip-installed (its `wmbench.controllers` entry point), the example is found by its
    short name in a fresh process; without the package that name is one error line."""
    import os
    import subprocess
    import sys

    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                        "--no-build-isolation", "--no-index", "--target", str(site),
                        str(EXAMPLE)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.fail(f"cannot install the example plug-in: {r.stderr[-800:]}")
    code = "from wmbench.cli import main; main()"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def cli(*args, path=None):
        e = env | ({"PYTHONPATH": str(path)} if path else {})
        return subprocess.run([sys.executable, "-c", code, "--store", str(tmp_path / "s"),
                               *args], cwd=tmp_path, capture_output=True, text=True, env=e)

    r = cli("closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2",
            "--controller", "heading(gain=2.5)", "--json", path=site)
    assert r.returncode == 0, r.stderr
    rows = {s["metric"]: s["mean"] for s in json.loads(r.stdout)["summary"]}
    assert 0 < rows["ct_rmse_m"] < 1.0
    r = cli("closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2",
            "--controller", "heading")
    assert r.returncode == 2 and "unknown controller 'heading'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
