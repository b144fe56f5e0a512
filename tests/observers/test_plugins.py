"""Plug-ins: entry points, module:Class(kwargs), code identity, the passive checker."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from cliutil import artifacts, one_error_line, wm

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "wmbench-example-observer"

SCALED = '''
import numpy as np
from wmbench.sim.geometry import unicycle_step


class Scaled:
    """Dead reckoning with the gyro scaled by a constant."""

    def __init__(self, c=1.0):
        self.c = c

    def init(self, pose0, ctx):
        return {"pose": np.array(pose0, dtype=float)}

    def step(self, state, u_odo, z, mask):
        pose = unicycle_step(state["pose"], u_odo[:, 0], SCALE * self.c * u_odo[:, 1])
        return {"pose": pose}, pose
'''


def cli(cwd, store, *args, env=None):
    """wmbench in a fresh process (so that edited plug-in modules are re-imported)."""
    code = "from wmbench.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, "--store", str(store), *args], cwd=cwd,
                          capture_output=True, text=True, env=env or os.environ.copy())


def write_plugin(d: Path, scale: float) -> None:
    (d / "myobs.py").write_text(f"SCALE = {scale!r}\n" + SCALED)


def test_edited_plugin_recomputes_identical_is_a_cache_hit(tmp_path):
    store = tmp_path / "store"
    write_plugin(tmp_path, 0.5)
    args = ["closedloop", "-o", "myobs:Scaled(c=2.0)", "-c", "nominal", "--seeds", "2",
            "--json"]
    r1 = cli(tmp_path, store, *args)
    assert r1.returncode == 0, r1.stderr
    a1 = json.loads(r1.stdout)["artifacts"][0]
    assert a1["status"] == "computed" and a1["unit"] == "myobs:Scaled(c=2.0) @ nominal"
    r2 = cli(tmp_path, store, *args)  # another process, same source: cache hit
    assert json.loads(r2.stdout)["artifacts"][0] == {**a1, "status": "cached"}
    write_plugin(tmp_path, 0.95)  # the user edits a constant
    r3 = cli(tmp_path, store, *args[:-1], "--dry-run", "--json")
    (step,) = [a for a in json.loads(r3.stdout)["artifacts"] if a["kind"] == "closedloop"]
    assert step["status"] == "stale" and step["reason"] == "code changed"
    r4 = cli(tmp_path, store, *args)
    a4 = json.loads(r4.stdout)["artifacts"][0]
    assert a4["status"] == "computed" and a4["key"] != a1["key"]
    # both versions stay addressable, told apart by observer_id in the view
    assert (store / "closedloop" / f"{a1['key']}.parquet").is_file()
    r5 = cli(tmp_path, store, "sql", "SELECT count(DISTINCT observer_id) AS n FROM closedloop",
             "--json")
    assert json.loads(r5.stdout) == [{"n": 2}]
    # keyword arguments are part of the identity too
    r6 = cli(tmp_path, store, "closedloop", "-o", "myobs:Scaled(c=3.0)", "-c", "nominal",
             "--seeds", "2", "--json")
    assert json.loads(r6.stdout)["artifacts"][0]["key"] not in (a1["key"], a4["key"])


SCALED_EKF = '''
from wmbench.observers.analytic import EKF


class ScaledEKF(EKF):
    """The EKF with its measurement noise scaled."""
{version}
    def __init__(self, r_scale=2.0):
        self.r_scale = r_scale

    def init(self, pose0, ctx):
        state = super().init(pose0, ctx)
        return {{**state, "R": state["R"] * self.r_scale{power}}}
'''


def _dry_status(tmp_path, store, args):
    r = cli(tmp_path, store, *args, "--dry-run", "--json")
    assert r.returncode == 0, r.stderr
    (step,) = [a for a in json.loads(r.stdout)["artifacts"] if a["kind"] == "closedloop"]
    return step["status"], step.get("reason")


@pytest.mark.parametrize("version", ["", "    version = 2  # copied from docs/observers.md\n"])
def test_edited_subclass_of_a_builtin_is_stale_whatever_version_says(tmp_path, version):
    """ScaledEKF(EKF) inherits EKF.version = 2 (or declares one): editing its code must
    still change its key (the issue's stale cache hit)."""
    store = tmp_path / "store"
    (tmp_path / "scaled.py").write_text(SCALED_EKF.format(version=version, power="**2"))
    args = ["closedloop", "-o", "scaled:ScaledEKF", "-c", "nominal", "--seeds", "2"]
    r = cli(tmp_path, store, *args, "--json")
    assert r.returncode == 0, r.stderr
    key = json.loads(r.stdout)["artifacts"][0]["key"]
    assert _dry_status(tmp_path, store, args) == ("cached", "")
    (tmp_path / "scaled.py").write_text(SCALED_EKF.format(version=version, power="**3"))
    assert _dry_status(tmp_path, store, args) == ("stale", "code changed")
    r = cli(tmp_path, store, *args, "--json")
    a = json.loads(r.stdout)["artifacts"][0]
    assert a["status"] == "computed" and a["key"] != key


def test_edited_base_class_outside_wmbench_is_stale(tmp_path):
    """The fingerprint covers the source of every class inherited from outside wmbench:
    an edit to the user's own base class (another module) changes the subclass's key."""
    store = tmp_path / "store"
    (tmp_path / "mybase.py").write_text(SCALED.replace("class Scaled", "class Base")
                                        .replace("SCALE *", "0.5 *"))
    (tmp_path / "mysub.py").write_text("from mybase import Base\n\n\nclass Sub(Base):\n"
                                       "    version = 1\n")
    args = ["closedloop", "-o", "mysub:Sub", "-c", "nominal", "--seeds", "2"]
    assert cli(tmp_path, store, *args, "--quiet").returncode == 0
    assert _dry_status(tmp_path, store, args) == ("cached", "")
    (tmp_path / "mybase.py").write_text((tmp_path / "mybase.py").read_text()
                                        .replace("0.5 *", "0.75 *"))
    assert _dry_status(tmp_path, store, args) == ("stale", "code changed")


def test_builtin_identities_are_their_versions_exactly():
    """wmbench's own observers keep the identity every stored key hashes: their version,
    nothing else (no source hash that would change every paper artifact's key)."""
    from wmbench.observers import analytic, registry

    dr, ekf = registry.resolve("dr,ekf")
    assert dr.version == {"version": analytic.DeadReckoning.version} == {"version": 1}
    assert ekf.version == {"version": analytic.EKF.version} == {"version": 2}
    assert dr.identity() == {"name": "dr", "entry": "wmbench.observers.analytic:DeadReckoning",
                             "kwargs": {}, "version": {"version": 1}}
    assert (dr.id, ekf.id) == ("b6520e39103f", "a94fd92f6f09")
    # a subclass of one inherits its version but not its identity
    sub = type("Sub", (analytic.EKF,), {"__module__": __name__})
    v = registry.code_version(sub)
    assert v["wmbench_bases"] == {"wmbench.observers.analytic:EKF": 2}
    assert "source_sha256" in v and v["version"] == 2


def test_declared_version_and_fingerprint_add_to_the_source_hash(tmp_path, monkeypatch):
    from wmbench.observers import registry

    (tmp_path / "declared.py").write_text(textwrap.dedent('''
        class A:
            version = 7

            @staticmethod
            def fingerprint():
                return "weights-abc"
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    import declared

    v = registry.code_version(declared.A)
    assert v["version"] == 7 and v["fingerprint"] == "weights-abc"
    assert v["module"] == "declared" and len(v["source_sha256"]) == 16


BAD = {
    "wrong_shape": ("return state, state['pose'][:1]", "shape (1, 3); expected (2, 3)"),
    "nan": ("return state, state['pose'] * np.nan", "non-finite poses"),
    "raises": ("raise ValueError('boom')", "step 0 raised ValueError: boom"),
    "exits": ("raise SystemExit(0)", "step 0 raised SystemExit"),
    "none": ("return None", "step must return (state, pose)"),
    "strings": ("return state, np.array([['a', 'b', 'c']] * len(u_odo))", "dtype <U1"),
    "bad_state": ("return {'pose': 1.0}, state['pose']", "not a numpy array"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_misbehaving_plugin_is_one_line_and_writes_nothing(tmp_path, case, monkeypatch):
    body, needle = BAD[case]
    (tmp_path / f"bad_{case}.py").write_text(textwrap.dedent(f'''
        import numpy as np

        class Bad:
            def init(self, pose0, ctx):
                return {{"pose": np.array(pose0, dtype=float)}}

            def step(self, state, u_odo, z, mask):
                {body}
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    store = tmp_path / "store"
    for cmd in (["closedloop", "-o", f"dr,bad_{case}:Bad"],
                ["replay", "-o", f"dr,bad_{case}:Bad"],
                ["rollout", "-o", f"bad_{case}:Bad", "--H", "5"]):
        line = one_error_line(wm(store, *cmd, "-c", "nominal", "--seeds", "2"))
        assert f"bad_{case}:Bad" in line and needle in line, line
        assert artifacts(store) == [], cmd


def test_plugin_that_fails_to_import_or_build(tmp_path, monkeypatch):
    (tmp_path / "broken.py").write_text("raise RuntimeError('no GPU here')\n")
    (tmp_path / "picky.py").write_text(textwrap.dedent('''
        class Picky:  # an observer (init, step) whose constructor refuses its arguments
            def __init__(self, width=1):
                raise ValueError(f"width {width} is too small")

            def init(self, pose0, ctx):
                return {}

            def step(self, state, u_odo, z, mask):
                return state, None
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    store = tmp_path / "store"
    line = one_error_line(wm(store, "closedloop", "-o", "broken:Thing", "--seeds", "2"))
    assert "cannot load observer 'broken:Thing'" in line and "no GPU here" in line
    line = one_error_line(wm(store, "closedloop", "-o", "picky:Picky(width=3)", "--seeds", "2"))
    assert "picky:Picky(width=3)" in line and "width 3 is too small" in line
    line = one_error_line(wm(store, "closedloop", "-o", "picky:Picky(depth=3)", "--seeds", "2"))
    assert "unknown keyword argument 'depth'" in line and "Picky takes width" in line
    line = one_error_line(wm(store, "closedloop", "-o", "picky:Picky(3)", "--seeds", "2"))
    assert "only keyword arguments" in line
    assert artifacts(store) == []


@pytest.fixture(scope="module")
def example_site(tmp_path_factory):
    """The example plug-in package installed (with its entry point) into a private dir."""
    target = tmp_path_factory.mktemp("site")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                        "--no-build-isolation", "--no-index", "--target", str(target),
                        str(EXAMPLE)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.fail(f"cannot install the example plug-in: {r.stderr[-800:]}")
    return target


def test_example_package_plugs_in_through_its_entry_point(example_site, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(example_site)}
    store = tmp_path / "store"
    r = cli(tmp_path, store, "closedloop", "-o", "ekf,tiny_torch(hidden=4)", "-c", "nominal",
            "--seeds", "2", "--json", env=env)
    assert r.returncode == 0, r.stderr
    rows = {(s["observer"], s["metric"]): s["mean"] for s in json.loads(r.stdout)["summary"]}
    assert rows[("tiny_torch(hidden=4)", "ct_rmse_m")] > 0
    r = cli(tmp_path, store, "check", "tiny_torch(hidden=4)", "--json", env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert all(c["ok"] for c in json.loads(r.stdout)["tiny_torch(hidden=4)"])
    # without the package on the path the name is unknown, with a clear line
    r = cli(tmp_path, store, "closedloop", "-o", "tiny_torch", "--seeds", "2")
    assert r.returncode == 2 and "unknown observer 'tiny_torch'" in r.stderr


def test_check_command_reports_named_failures(tmp_path, monkeypatch):
    (tmp_path / "mut.py").write_text(textwrap.dedent('''
        import numpy as np

        class Mutates:
            def init(self, pose0, ctx):
                return {"pose": np.array(pose0, dtype=float)}

            def step(self, state, u_odo, z, mask):
                state["pose"][:, 0] += 0.1 * u_odo[:, 0]
                return state, state["pose"].copy()
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    r = wm(tmp_path / "s", "check", "dr,mut:Mutates", "--json")
    assert r.exit_code == 1
    res = json.loads(r.stdout)
    assert all(c["ok"] for c in res["dr"])
    bad = {c["check"]: c for c in res["mut:Mutates"]}
    assert not bad["no_mutation"]["ok"] and "mutated" in bad["no_mutation"]["message"]


def test_wmbench_testing_is_the_plugin_authors_import():
    """Plug-in authors import the checks as wmbench.testing; they live in
    wmbench.observers.testing."""
    import wmbench.observers.testing as checks
    import wmbench.testing as public

    assert public.__all__ == checks.__all__
    for name in checks.__all__:
        assert getattr(public, name) is getattr(checks, name)
    from wmbench.observers import registry

    public.check_observer(registry.resolve("dr")[0].make())


MUTATES_INPUT = '''
import numpy as np

class Writes:
    def init(self, pose0, ctx):
        return {{"pose": np.array(pose0, dtype=float)}}

    def step(self, state, u_odo, z, mask):
        {body}
        pose = state["pose"] + 0.0
        return {{"pose": pose}}, pose
'''


@pytest.mark.parametrize("name,body", [("u_odo", "u_odo[:, 0] *= 2.0"),
                                       ("z", "z[..., 0] += 1.0"),
                                       ("mask", "mask[:] = False")])
def test_no_mutation_covers_every_input_array(tmp_path, monkeypatch, name, body):
    (tmp_path / f"writes_{name}.py").write_text(MUTATES_INPUT.format(body=body))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    r = wm(tmp_path / "s", "check", f"writes_{name}:Writes", "--json")
    assert r.exit_code == 1, r.output
    res = {c["check"]: c for c in json.loads(r.stdout)[f"writes_{name}:Writes"]}
    assert res["no_mutation"]["status"] == "FAIL"
    assert f"mutated its input {name}" in res["no_mutation"]["message"]
    assert all(c["ok"] for k, c in res.items() if k != "no_mutation")


def test_check_shows_skipped_checks_as_skipped_and_takes_several_arguments(tmp_path,
                                                                           monkeypatch):
    (tmp_path / "noshape.py").write_text(textwrap.dedent('''
        import numpy as np

        class NoShape:
            def init(self, pose0, ctx):
                return {"pose": np.array(pose0, dtype=float)}

            def step(self, state, u_odo, z, mask):
                return state, state["pose"][:, :2]
    '''))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    r = wm(tmp_path / "s", "check", "dr", "noshape:NoShape", "--json")  # two arguments
    assert r.exit_code == 1, r.output
    res = json.loads(r.stdout)
    assert list(res) == ["dr", "noshape:NoShape"]
    status = {c["check"]: c["status"] for c in res["noshape:NoShape"]}
    assert status["state"] == "ok" and status["shapes"] == "FAIL"
    later = ["finite", "no_mutation", "deterministic", "batch_invariance", "fork"]
    assert [status[c] for c in later] == ["skipped"] * 5
    skipped = [c for c in res["noshape:NoShape"] if c["status"] == "skipped"]
    assert all(c["message"] == "not run: shapes failed first" for c in skipped)
    r = wm(tmp_path / "s", "check", "noshape:NoShape")
    lines = {ln.split("│")[2].strip(): ln for ln in r.stdout.splitlines() if "│" in ln
             and ln.count("│") >= 4}
    assert "skipped" in lines["fork"] and "FAIL" not in lines["fork"]
    assert "FAIL" in lines["shapes"]
