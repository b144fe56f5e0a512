"""`wmbench study run --dry-run`: the study-wide status (dvc status style) on the mini
chain's store: every unit cached after the chain, stale units named with their reason
when the study changes, missing ones when the seeds do; nothing written."""

import json
import subprocess

from conftest import ROOT, WM


def _status(chain, study, *args):
    r = subprocess.run([str(WM), "study", "run", str(study), "--dry-run", "--json", *args],
                       cwd=ROOT, env=chain.env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _files(store):
    return sorted(p.relative_to(store).as_posix() for p in store.rglob("*")
                  if p.is_file() and not p.name.startswith("."))


def test_dry_run_after_the_chain_is_all_cached(mini_chain):
    before = _files(mini_chain.store)
    j = _status(mini_chain, mini_chain.study)
    assert j["dry_run"] and j["designs"] == ["paper", "robust"]
    assert set(j["counts"]) == {"cached"} and j["counts"]["cached"] > 100
    names = [s["step"] for s in j["steps"]]
    assert names[0] == "paper,robust models" and "paper ranks" in names
    assert _files(mini_chain.store) == before  # nothing computed, nothing written


def test_dry_run_names_stale_and_missing_units(mini_chain, tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(mini_chain.study.read_text().replace("seed_bootstrap = 20\n",
                                                          "seed_bootstrap = 10\n", 1))
    j = _status(mini_chain, study, "--design", "paper", "--stage", "rank")
    units = [u for s in j["steps"] for u in s["units"]]
    stale = [u for u in units if u["status"] == "stale"]
    assert stale and all(u["kind"] == "rank" for u in stale)
    assert all(u["reason"] == "settings changed (options)" for u in stale), stale
    assert all(u["command"].startswith("wmbench rank ") for u in stale)
    j = _status(mini_chain, mini_chain.study, "--design", "paper", "--seeds", "4",
                "--stage", "sim")
    assert j["counts"].get("missing", 0) > 0 and "cached" not in j["counts"]
    # the text form: a table per step and the units not cached, each once
    r = subprocess.run([str(WM), "study", "run", str(study), "--dry-run", "--design", "paper",
                        "--stage", "rank"], cwd=ROOT, env={**mini_chain.env, "COLUMNS": "100"},
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())  # a title longer than the terminal wraps whole
    assert "dry run, nothing computed" in text and "not cached" in text
    # at 100 columns the reason may wrap inside its cell, never be cut
    assert "settings changed" in r.stdout and "(options)" in r.stdout
