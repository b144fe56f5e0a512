"""The controller checker: the conformance checks catch a controller that mutates its
input, is not deterministic or depends on the other runs of its batch; the passive guard
turns a misbehaving plug-in into one error line with nothing written."""

import pytest

from tests.cliutil import artifacts, one_error_line, wm
from wmbench import api
from wmbench.controllers.testing import CHECKS, check_controller, run_checks


def failed(name: str) -> dict[str, str]:
    return {r.name: r.message for r in api.check_controller(name) if r.status == "FAIL"}


def test_a_good_plug_in_and_the_builtins_pass_every_check():
    for name in ("plugin_ctrl:Tracker", "kanayama", "pure_pursuit"):
        rs = api.check_controller(name)
        assert [r.name for r in rs] == list(CHECKS)
        assert all(r.ok for r in rs), (name, rs)


def test_the_checker_catches_a_controller_that_mutates_its_input():
    bad = failed("plugin_ctrl:Mutating")
    assert list(bad) == ["no_mutation"] and "mutated its input pose" in bad["no_mutation"]


def test_the_checker_catches_a_non_deterministic_controller():
    bad = failed("plugin_ctrl:Noisy")
    assert "deterministic" in bad and "different commands" in bad["deterministic"]


def test_the_checker_catches_a_batch_variant_controller():
    bad = failed("plugin_ctrl:BatchVariant")
    assert list(bad) == ["batch_invariance"]
    with pytest.raises(AssertionError, match="batch_invariance"):
        from wmbench.runs.base import Episode

        check_controller(Episode(controller="plugin_ctrl:BatchVariant").controller)


def test_check_command_reports_and_exits_1(tmp_path):
    r = wm(tmp_path / "s", "check", "--controller", "plugin_ctrl:Noisy")
    assert r.exit_code == 1, r.output
    assert "deterministic" in r.stdout and "FAIL" in r.stdout
    ok = wm(tmp_path / "s", "check", "--controller", "plugin_ctrl:Tracker", "--json")
    assert ok.exit_code == 0, ok.output


@pytest.mark.parametrize("cls, words", [
    ("Raising", "act at step 3 raised RuntimeError: boom in act"),
    ("WrongShape", "returned a command of shape (2, 1); expected (2, 2)"),
    ("Nan", "returned non-finite commands"),
])
def test_a_misbehaving_plug_in_is_one_error_line_and_nothing_written(tmp_path, cls, words):
    store = tmp_path / "s"
    for cmd in ("closedloop", "simulate"):
        args = [cmd, "-c", "nominal", "--seeds", "3", "--steps", "40", "--controller",
                f"plugin_ctrl:{cls}"]
        if cmd == "closedloop":
            args[1:1] = ["-o", "dr,ekf"]
        r = wm(store, *args)
        line = one_error_line(r)
        assert f"controller 'plugin_ctrl:{cls}'" in line and words in line, line
        assert [a for a in artifacts(store) if a.endswith(".parquet")] == []


def test_run_checks_takes_a_spec_in_another_scenario():
    from wmbench.runs.base import Episode
    from wmbench.scenario import load_scenario

    sc = load_scenario("paper-kanayama")
    rs = run_checks(Episode(controller="plugin_ctrl:Tracker", scenario=sc).controller, sc)
    assert all(r.ok for r in rs)


def test_check_needs_observers_or_a_controller(tmp_path):
    assert "give observers or --controller" in one_error_line(wm(tmp_path / "s", "check"))
    r = wm(tmp_path / "s", "check", "ekf", "--controller", "kanayama")
    assert "give observers or --controller" in one_error_line(r)
