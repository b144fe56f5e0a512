"""The whole study chain (make/paper.mk: `study run` + `report`) on a miniature study
with two designs: every table, figure and claim of both is produced, and a second run
is all cache hits (the chain itself: conftest.mini_chain)."""


def test_mini_study_end_to_end(mini_chain):
    out = mini_chain.out
    md, html = (out / "index.md").read_text(), (out / "index.html").read_text()
    for title in ("Nominal performance", "Offline selection criteria",
                  "Condition-level ranking statistics", "Paired bootstrap",
                  "Combined sensing degradation", "Measurement-update interval",
                  "Horizon x update-interval grid", "Four offline protocols",
                  "Sensitivity to the training seed", "Matched-data controls",
                  "SSM ablations", "Training: the best validation epoch", "Equal position RMSE"):
        for design in ("paper", "robust"):
            assert any(line.startswith(f"## {title}") and line.endswith(f"({design} design)")
                       for line in md.splitlines()), (title, design)
        assert title in html, title
    # the proxy leaderboard: in the paper design only, as the study asks
    assert "## Proxy leaderboard: every offline score against closed loop (paper design)" in md
    assert "Proxy leaderboard" not in md.split("# The robust design")[1]
    board = md.split("## Proxy leaderboard")[1].split("\n## ")[0]
    assert sum(r.startswith("| ") for r in board.splitlines()) == 1 + 6  # header, six scores
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    per_design = ("sweeps", "lb_sweep", "proxy_scatter", "growth", "ksweep", "grid", "modes",
                  "seeds", "matched", "training", "errorshape", "example")
    assert figs == sorted([f"{d}-{n}.png" for d in ("paper", "robust") for n in per_design]
                          + ["paper-proxies.png", "paper-proxies_aggregate.png",
                             "paper-proxies_profile.png"])
    assert all((out / "figures" / f).stat().st_size > 5000 for f in figs)
    assert html.count("data:image/png;base64,") == len(figs)  # self-contained
    assert "Command: `wmbench" in md
    # the claim table: one row per claim, per design the pooled verdict, how many
    # training seeds agree, and each training seed's estimate
    claims = md.split("## The paper's conclusions")[1].split("\n# ")[0]
    assert "two-level studentized bootstrap" in claims and "basic bootstrap" in claims
    rows = [r for r in claims.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert len(rows) == 15
    for r in rows:
        cells = r.split(" | ")
        for c in cells[2:4]:
            assert any(f"**{v}**" in c for v in ("holds", "does not hold", "not resolved")), r
        assert "training seeds agree" not in cells[2]  # one training seed: nothing to pool
    robust = [r.split(" | ")[3] for r in rows]
    assert sum("/2 training seeds agree" in c and "seed 1:" in c for c in robust) == 14
    assert sum("(exact)" in c for c in robust) == 1  # the error shapes: no seeds at all

    store = mini_chain.store
    before = {p: p.stat().st_mtime_ns for p in store.rglob("*.parquet")}
    figs = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "figures").iterdir()}
    second = mini_chain.rerun()
    assert second.returncode == 0, second.stderr[-3000:]
    after = {p: p.stat().st_mtime_ns for p in store.rglob("*.parquet")}
    assert after == before, "the second run rewrote or added artifacts"
    # and the report drew no figure again: same inputs, same code (figures.FigureCache)
    assert {p: (p.stat().st_mtime_ns, p.read_bytes())
            for p in (out / "figures").iterdir()} == figs
