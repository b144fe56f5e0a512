"""Controller plug-ins: found through an entry point or a module:Class spec, identified
by entry, keyword arguments and a fingerprint of their source in every key; the built-in
controllers keep their keys."""

import importlib.metadata
import json
import shutil

import pytest

from tests.cliutil import wm
from wmbench.config import load_conditions
from wmbench.controllers import registry
from wmbench.controllers.registry import ControllerSpec
from wmbench.errors import WmbenchError
from wmbench.observers import registry as observers
from wmbench.runs.base import Episode
from wmbench.runs.kinds.closedloop import ClosedLoopUnit
from wmbench.runs.kinds.trajectories import TrajectoriesUnit

NOMINAL = load_conditions().resolve("nominal")[0]
SEEDS = tuple(range(5))


def loop_key(controller) -> str:
    ep = Episode(controller=controller)
    return ClosedLoopUnit(observers.resolve("ekf")[0], NOMINAL, SEEDS, ep).key


def test_builtin_controllers_keep_their_keys_from_main():
    # computed at main (before controllers were plug-ins): the same units, the same keys
    assert loop_key(None) == "c2d8d9e68b0a35de18ee"
    assert loop_key("kanayama") == "ba568bc10b2f610d786c"
    assert loop_key("stanley") == "4584e1e7c8d4d8454570"
    assert TrajectoriesUnit(NOMINAL, SEEDS, Episode(controller="kanayama")).key == \
        "723b6326ae0eddc36e3a"
    assert Episode(controller="kanayama").to_json()["controller"] == "kanayama"


def test_a_module_class_spec_resolves_to_its_identity():
    spec = registry.resolve("plugin_ctrl:Tracker(gain=1.5)")
    assert isinstance(spec, ControllerSpec)
    assert spec.entry == "plugin_ctrl:Tracker" and spec.kwargs == {"gain": 1.5}
    assert "source_sha256" in spec.version
    ep = Episode(controller="plugin_ctrl:Tracker(gain=1.5)")
    assert ep.to_json()["controller"] == spec.identity()
    assert ep.controller_name == "plugin_ctrl:Tracker(gain=1.5)"
    assert loop_key(spec) != loop_key(registry.resolve("plugin_ctrl:Tracker(gain=2.5)"))
    with pytest.raises(WmbenchError, match="unexpected keyword|got an unexpected"):
        registry.resolve("plugin_ctrl:Tracker(gian=1)")
    with pytest.raises(WmbenchError, match="unknown controller 'no_such'"):
        registry.resolve("no_such")


def test_an_entry_point_plug_in_is_found(monkeypatch):
    real = importlib.metadata.entry_points

    def entry_points(**kw):
        if kw.get("group") == registry.ENTRY_POINT_GROUP:
            return [importlib.metadata.EntryPoint("mytracker", "plugin_ctrl:Tracker",
                                                  registry.ENTRY_POINT_GROUP)]
        return real(**kw)

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    registry.rediscover()
    try:
        assert "mytracker" in registry.known_names()
        spec = registry.resolve("mytracker(lead=3)")
        assert spec.entry == "plugin_ctrl:Tracker" and spec.kwargs == {"lead": 3}
        assert Episode(controller="mytracker").controller.entry == "plugin_ctrl:Tracker"
    finally:
        monkeypatch.undo()
        registry.rediscover()
    assert "mytracker" not in registry.known_names()


def test_editing_the_plug_ins_source_changes_the_keys(tmp_path, monkeypatch):
    shutil.copy(registry.__file__.replace("wmbench/controllers/registry.py",
                                          "tests/controllers/plugin_ctrl.py"),
                tmp_path / "edited_ctrl.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = loop_key("edited_ctrl:Tracker")
    assert loop_key("edited_ctrl:Tracker") == before  # stable while the source is
    with open(tmp_path / "edited_ctrl.py", "a") as f:
        f.write("\n# an edit\n")
    assert loop_key("edited_ctrl:Tracker") != before


def test_a_plug_in_drives_the_closed_loop_from_the_cli(tmp_path):
    store = tmp_path / "s"
    r = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--steps", "60",
           "--controller", "plugin_ctrl:Tracker(gain=1.5)", "--json")
    assert r.exit_code == 0, r.output
    (man,) = [json.loads(p.read_text()) for p in (store / "closedloop").glob("*.json")]
    ctrl = man["config"]["episode"]["controller"]
    assert ctrl["entry"] == "plugin_ctrl:Tracker" and ctrl["kwargs"] == {"gain": 1.5}
    assert "--controller" in man["command"]
    # the same command is a cache hit; another gain is another unit
    r2 = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--steps", "60",
            "--controller", "plugin_ctrl:Tracker(gain=1.5)", "--json")
    assert r2.exit_code == 0 and len(list((store / "closedloop").glob("*.json"))) == 1
    r3 = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--seeds", "2", "--steps", "60",
            "--controller", "plugin_ctrl:Tracker(gain=2.5)", "-q")
    assert r3.exit_code == 0 and len(list((store / "closedloop").glob("*.json"))) == 2


def test_a_scenario_may_name_a_plug_in_controller(tmp_path):
    from wmbench.scenario import load_scenario

    src = (registry.__file__.replace("wmbench/controllers/registry.py",
                                     "configs/scenarios/paper.toml"))
    text = open(src).read()
    assert '[controller]\ndefault = "pure_pursuit"' in text
    p = tmp_path / "plugged.toml"
    p.write_text(text.replace('name = "paper"', 'name = "plugged"').replace(
        '[controller]\ndefault = "pure_pursuit"',
        '[controller]\ndefault = "plugin_ctrl:Tracker(lead=4)"'))
    sc = load_scenario(str(p))
    ep = Episode(scenario=sc)
    assert isinstance(ep.controller, ControllerSpec) and ep.controller.kwargs == {"lead": 4}


@pytest.mark.parametrize("name, words", [
    ("nope:Thing", "cannot load controller 'nope:Thing': ModuleNotFoundError"),
    ("os:system", "is not a controller class"),
    ("mpc", "unknown controller 'mpc'"),
    ("plugin_ctrl:Tracker(1)", "controller 'plugin_ctrl:Tracker(1)': bad keyword arguments"),
])
def test_bad_controller_names_are_one_error_line(tmp_path, name, words):
    from tests.cliutil import artifacts, one_error_line

    store = tmp_path / "s"
    r = wm(store, "closedloop", "-o", "ekf", "-c", "nominal", "--controller", name)
    assert words in one_error_line(r)
    assert not store.exists() or [a for a in artifacts(store) if a.endswith(".parquet")] == []
