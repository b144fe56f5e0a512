"""What the report gives people to use elsewhere (conftest.mini_chain): every figure as
PNG (200 dpi), PDF and SVG; every table, and the claim table, as CSV and booktabs
LaTeX; figures of the built report whose legends use the paper's display names, sit
clear of the data and cover twin axes; building and saving leave matplotlib's rcParams
as they were."""

import csv
import io
import re
import xml.etree.ElementTree as ET

import matplotlib
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

RAW = re.compile(r"\b(gru|ssm)_(dr|ekf)\b|\+lb|@\d|\bdr\b|\bekf\b")  # CLI ids, not names


def test_every_figure_in_three_formats(mini_chain):
    figdir = mini_chain.out / "figures"
    md = (mini_chain.out / "index.md").read_text()
    stems = sorted(p.stem for p in figdir.glob("*.png"))
    # 12 per design (the training curves included), and the paper design's proxy
    # leaderboard: its interval plot, the aggregate view and the performance profiles
    assert len(stems) == 27
    for s in stems:
        with Image.open(figdir / f"{s}.png") as im:
            assert tuple(round(v) for v in im.info["dpi"]) == (200, 200), s
        assert (figdir / f"{s}.pdf").read_bytes().startswith(b"%PDF"), s
        assert ET.fromstring((figdir / f"{s}.svg").read_bytes()).tag.endswith("svg"), s
        for ext in ("png", "pdf", "svg"):
            assert f"(figures/{s}.{ext})" in md, (s, ext)


def test_every_table_as_csv_and_latex(mini_chain):
    out = mini_chain.out
    md = (out / "index.md").read_text()
    headings = [ln for ln in md.splitlines() if ln.startswith("## ") and ln.endswith(" design)")
                and not ln.startswith("## Figures")]
    links = re.findall(r"Table as \[CSV\]\((tables/[^)]+)\.csv\), \[LaTeX\]\(\1\.tex\)", md)
    assert len(links) == len(headings) == 28  # 13 per design, 2 proxy tables (paper)
    for stem in links:
        rows = list(csv.reader(io.StringIO((out / f"{stem}.csv").read_text())))
        header, body = rows[0], rows[1:]
        assert body and len(set(header)) == len(header), stem
        assert all(len(r) == len(header) for r in body), stem
        tex = (out / f"{stem}.tex").read_text()
        for part in (r"\begin{tabular}", r"\toprule", r"\midrule", r"\bottomrule", r"\caption"):
            assert part in tex, (stem, part)
        assert tex.split(r"\midrule")[1].count(r"\\") == len(body), stem
        assert "gru_ekf+lb" not in tex and "_" not in tex.replace(r"\_", ""), stem
    # numbers with intervals are split into full-precision columns, the unit last: the
    # nominal table's first rows
    nominal = list(csv.DictReader(io.StringIO((out / "tables/paper-nominal.csv").read_text())))
    assert float(nominal[0]["cross-track RMSE 95% half-width (m)"]) >= 0
    assert len(nominal[0]["cross-track RMSE (m)"].split(".")[-1]) > 3  # not rounded to 3
    assert float(nominal[0]["cross-track RMSE, paper (m)"]) == 1.045
    # the claim table: per claim and design a pooled row, then one per training seed
    claims = list(csv.DictReader(io.StringIO((out / "tables/claims.csv").read_text())))
    assert len(claims) == 15 * ((1 + 1) + (1 + 2))
    assert {c["verdict"] for c in claims} <= {"holds", "does not hold", "not resolved"}
    pooled = [c for c in claims if c["training_seed"] == "pooled"]
    assert len(pooled) == 30 and all(c["seeds_agree"] for c in pooled)
    robust = {c["claim_id"]: c for c in pooled if c["design"] == "robust"}
    assert robust["errorshape"]["interval"] == "exact"
    assert "two-level" in robust["replay_rho"]["interval"]
    assert r"\toprule" in (out / "tables/claims.tex").read_text()


@pytest.fixture(scope="module")
def built(mini_chain):
    """The report built in-process from the chain's store, and rcParams before it."""
    mp = pytest.MonkeyPatch()
    mp.setenv("WMBENCH_MODELS", str(mini_chain.models))
    from wmbench.report.build import build
    from wmbench.store import Store
    from wmbench.study import load_study

    before = dict(matplotlib.rcParams)
    rep = build(Store(mini_chain.store), load_study(mini_chain.study))
    yield rep, before
    mp.undo()


def test_built_figures_use_display_names_and_keep_legends_off_the_data(built):
    rep, before = built
    assert len(rep.figures) == 27
    seen = set()
    for f in rep.figures:
        fig = f.figure
        FigureCanvasAgg(fig).draw()
        r = fig.canvas.get_renderer()
        texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        texts += [t.get_text() for ax in fig.axes if ax.get_legend()
                  for t in ax.get_legend().get_texts()]
        assert not [t for t in texts if RAW.search(t)], (f.id, texts)
        seen.update(texts)
        for lg in fig.legends:
            box = lg.get_window_extent(r)
            assert not any(box.overlaps(ax.get_window_extent(r)) for ax in fig.axes), f.id
        for ax in fig.axes:  # no empty panel
            if not hasattr(ax, "_colorbar"):
                assert ax.lines or ax.collections or ax.patches or ax.images, f.id
        if f.id == "ksweep":
            # both axes in the legend, and the interval of rho (seed_bootstrap_rest)
            assert len(texts) == 3 and len(fig.axes) == 2
        if f.id == "modes":
            assert len({ax.get_xlabel() for ax in fig.axes}) == 2  # one quantity per axis
    assert {"GRU-EKF", "GRU-EKF†", "SSM-DR", "DR", "EKF", "SSM-EKF†"} <= seen


def test_building_and_saving_leave_rcparams_alone(built):
    from wmbench.report import figures as F

    rep, before = built
    for f in rep.figures[:4]:
        for fmt in F.FORMATS:
            F.to_bytes(f.figure, fmt)
    assert dict(matplotlib.rcParams) == before
