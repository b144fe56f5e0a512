"""Views that cannot be misread: settings columns separate configurations, and a seed
held by two artifacts with identical settings appears once."""

import json

import pytest

from tests.cliutil import wm

README_QUERY = ("SELECT observer, condition, controller, count(*) AS n, avg(ct_rmse_m) AS ct "
                "FROM closedloop GROUP BY ALL ORDER BY ALL")


def _sql(store, q):
    res = wm(store, "sql", q, "--json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def _mean(store, *args):
    res = wm(store, "closedloop", "-o", "dr,ekf", "-c", "nominal", "--json", *args)
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)["summary"]
    return {r["observer"]: r["mean"] for r in rows if r["metric"] == "ct_rmse_m"}


def test_kanayama_and_pure_pursuit_rows_stay_apart_and_seeds_count_once(tmp_path):
    store = tmp_path / "s"
    kan = _mean(store, "--seeds", "3", "--controller", "kanayama")
    _mean(store, "--seeds", "10")
    pp = _mean(store, "--seeds", "20")  # seeds 0..9 are now in two artifacts
    rows = _sql(store, README_QUERY)
    got = {(r["observer"], r["controller"]): (r["n"], r["ct"]) for r in rows}
    assert set(got) == {(o, c) for o in ("dr", "ekf") for c in ("kanayama", "pure_pursuit")}
    for o in ("dr", "ekf"):
        assert got[(o, "kanayama")][0] == 3
        assert got[(o, "pure_pursuit")][0] == 20
        assert got[(o, "kanayama")][1] == pytest.approx(kan[o], rel=1e-12)
        assert got[(o, "pure_pursuit")][1] == pytest.approx(pp[o], rel=1e-12)
    # every copy is still there for whoever asks
    (r,) = _sql(store, "SELECT count(*) AS n FROM closedloop_all WHERE controller = "
                "'pure_pursuit'")
    assert r["n"] == 2 * (10 + 20)
    # each row names its unit's settings and artifact
    (r,) = _sql(store, "SELECT count(DISTINCT artifact) AS a, min(n_seeds) AS lo, "
                "max(n_seeds) AS hi, any_value(timing) AS t, any_value(steps) AS st "
                "FROM closedloop WHERE controller = 'pure_pursuit'")
    assert (r["a"], r["lo"], r["hi"], r["t"]) == (2, 20, 20, "paper") and r["st"] > 0


def test_every_view_has_a_plant_column_the_unicycles_from_the_view(tmp_path):
    """A unicycle's tables are written without a plant column (their bytes are what they
    were before the plant seam); the views give them the plant ``unicycle``."""
    import pyarrow.parquet as pq

    store = tmp_path / "s"
    _mean(store, "--seeds", "2", "--traces")
    assert wm(store, "replay", "-o", "dr", "-c", "nominal", "--seeds", "2").exit_code == 0
    for view in ("closedloop", "closedloop_steps", "replay", "replay_steps", "trajectories"):
        assert _sql(store, f"SELECT DISTINCT plant FROM {view}") == [{"plant": "unicycle"}]
    assert not any("plant" in pq.read_schema(f).names for f in store.rglob("*.parquet"))
