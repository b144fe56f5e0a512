"""Figures (wmbench.report.figures) from small hand-made inputs: display names in every
legend, a model and its † variant told apart, one quantity per axis, a legend entry for
every axis (twin axes too), legends outside the data, no empty panels, the three file
formats, and no change to matplotlib's global rcParams."""

import io
import xml.etree.ElementTree as ET

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from wmbench.report import figures as F
from wmbench.report import names as N


def legend_texts(fig) -> list[str]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for lg in legends for t in lg.get_texts()]


def drawn(fig):
    FigureCanvasAgg(fig).draw()
    return fig.canvas.get_renderer()


def assert_legends_clear_of_axes(fig):
    r = drawn(fig)
    for lg in fig.legends:
        box = lg.get_window_extent(r)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(r)), (legend_texts(fig), ax)


def data_axes(fig):
    """Axes that show data (not colour bars)."""
    return [ax for ax in fig.axes if not hasattr(ax, "_colorbar")]


def assert_no_empty_panel(fig):
    for ax in data_axes(fig):
        assert ax.lines or ax.collections or ax.patches or ax.images, f"empty panel {ax}"


@pytest.mark.parametrize("name,shown", [
    ("gru_ekf", "GRU-EKF"), ("gru_ekf+lb", "GRU-EKF†"), ("ssm_dr", "SSM-DR"), ("dr", "DR"),
    ("ekf", "EKF"), ("gru_ekf+lb@1", "GRU-EKF† (seed 1)"), ("ssm_ekf@2", "SSM-EKF (seed 2)"),
    ("ssm_dr-nosel", "SSM-DR (no selectivity)"),
    ("gru_ekf+dm300", "GRU-EKF (deployment-matched-300)"),
    ("my_observer", "my_observer"), ("pkg.mod:Cls(a=1)", "pkg.mod:Cls(a=1)"),
])
def test_display_names(name, shown):
    assert N.observer(name) == shown


def test_conditions_and_axes_by_mathtext():
    assert N.condition("sig_r=0.5") == r"$\sigma_r$ = 0.5 m"
    assert N.condition("sig_r=0.5", math=False) == "σ_r = 0.5 m"
    assert N.condition("dropout_len=34") == "outage 34 steps"
    assert N.condition("compound") == "compound"
    assert N.axis("sig_r") == r"range noise $\sigma_r$ (m)"
    assert N.k("inf") == r"$\infty$" and N.k(5) == "5"
    assert N.metric("rollout_pos_H20_kinf") == \
        "measurement-free rollout position RMSE at H = 20 (m)"


def test_a_model_and_its_dagger_variant_look_different():
    a, b = F.look("gru_ekf"), F.look("gru_ekf+lb")
    assert a.color != b.color and a.hatch != b.hatch and a.ls != b.ls
    # another training seed of the same model: the same canonical look, told apart in a figure
    assert F.look("gru_ekf@1") == a
    lk = F.looks(["gru_ekf", "gru_ekf@1", "gru_ekf@2"])
    assert len({(v.color, v.ls, v.hatch) for v in lk.values()}) == 3


def test_seed_bars_use_display_names_and_hatch_the_dagger_variant():
    models = ["ssm_ekf", "gru_ekf", "ssm_ekf+lb", "gru_ekf+lb"]
    series = {m: [0.2 + 0.01 * i, 0.3] for i, m in enumerate(models)}
    fig = F.bars(["nominal", "dropout_len=34"], series, "cross-track RMSE (m)", "t",
                 errors={m: ([v - 0.01 for v in s], [v + 0.01 for v in s])
                         for m, s in series.items()})
    assert legend_texts(fig) == ["SSM-EKF", "GRU-EKF", "SSM-EKF†", "GRU-EKF†"]
    (ax,) = fig.axes
    bars = {m: ax.patches[2 * i] for i, m in enumerate(models)}  # two groups per series
    assert bars["gru_ekf"].get_facecolor() != bars["gru_ekf+lb"].get_facecolor()
    assert not bars["gru_ekf"].get_hatch() and bars["gru_ekf+lb"].get_hatch()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["nominal", "outage 34 steps"]
    assert_legends_clear_of_axes(fig)


def test_modes_one_quantity_per_axis():
    fig = F.metric_bars(["Replay", "Policy-coupled (H=20)"],
                        [(r"Spearman $\rho$", [0.9, 0.7]), ("mean regret (m)", [0.01, 0.05])])
    axes = data_axes(fig)
    assert [ax.get_xlabel() for ax in axes] == [r"Spearman $\rho$", "mean regret (m)"]
    assert [p.get_width() for p in axes[1].patches] == [0.01, 0.05]  # not scaled
    assert_no_empty_panel(fig)


def test_ksweep_axis_fits_the_data_and_shows_intervals():
    """rho on an axis that spans the data (0.76-0.90, not -1..1), top-1 failures below it on
    the same k, whiskers over the intervals (counts in whole counts), one legend."""
    rows = [{"k_label": k, "rho": r, "rho_lo": r - 0.03, "rho_hi": r + 0.01,
             "top1_failures": t, "top1_failures_lo": t - 1.6, "top1_failures_hi": t + 0.2,
             "n_conditions": 24}
            for k, r, t in (("1", 0.9, 5), ("5", 0.8, 19), ("inf", 0.77, 18))]
    fig = F.agreement_vs_k(rows, "H = 20", "95% interval")
    texts = legend_texts(fig)
    assert len(texts) == 3 and any("rho" in t for t in texts) and \
        any("top-1" in t for t in texts) and "95% interval" in texts
    ax, ax2 = fig.axes
    lo, hi = ax.get_ylim()
    assert 0.70 < lo < 0.74 and 0.91 < hi < 0.95, (lo, hi)
    assert ax2.get_ylabel().startswith("top-1 failures") and "rho" in ax.get_ylabel()
    assert ax2.get_ylim() == (0.0, 24.0)
    assert [t.get_text() for t in ax2.get_xticklabels()] == ["1", "5", r"$\infty$"]
    # whiskers: the count interval [3.4, 5.2] of k=1 drawn as whole counts [3, 6]
    segs = [seg for c in ax2.collections for seg in c.get_segments()]
    assert any(np.allclose([seg[0][1], seg[1][1]], [3.0, 6.0]) for seg in segs), segs
    assert any(len(c.get_segments()) == 3 for c in ax.collections)  # rho whiskers
    assert_legends_clear_of_axes(fig)
    bare = F.agreement_vs_k([{k: v for k, v in r.items() if not k.endswith(("_lo", "_hi"))}
                             for r in rows], "H = 20")
    assert len(legend_texts(bare)) == 2


def test_observers_differ_by_more_than_colour():
    """Every primary observer its own marker (no two share one, whatever their colour);
    a curriculum variant is dashed with a hollow marker of its base model's shape; the
    palette is Okabe & Ito's colour-blind-safe one."""
    base = ["dr", "ekf", "gru_dr", "ssm_dr", "gru_ekf", "ssm_ekf"]
    lk = F.looks(base + ["gru_ekf+lb", "ssm_ekf+lb"])
    assert len({lk[o].marker for o in base}) == len(base)
    assert {lk[o].color for o in base} <= {"#999999", "#000000", "#E69F00", "#D55E00",
                                           "#0072B2", "#009E73"}
    for o in ("gru_ekf", "ssm_ekf"):
        v = lk[f"{o}+lb"]
        assert v.marker == lk[o].marker and v.ls == "--" and not v.filled and v.mfc == "white"
    # a figure draws them so
    rows = [{"observer": o, "x": x, "mean": 0.1 + x, "ci95": 0.01} for o in base
            for x in (1.0, 2.0)]
    fig = F.lines_by_x(rows, base, "x", "y", "t")
    markers = {ln.get_label(): ln.get_marker() for ln in fig.axes[0].lines}
    assert len(set(markers.values())) == len(base)


def test_growth_bands_and_matched_bars_whiskers():
    curves = {"ekf": ([1, 2, 3], [0.1, 0.2, 0.3], [0.08, 0.15, 0.2], [0.12, 0.26, 0.4]),
              "dr": ([1, 2, 3], [1.0, 1.1, 1.2])}
    fig = F.growth([{"title": "t", "curves": curves}])
    ax = data_axes(fig)[0]
    assert len(ax.collections) == 1  # one band: the curve that has an interval
    fig = F.bars(["nominal", "compound"], {"ekf": [0.2, 2.0], "gru_ekf+lb": [0.18, 1.9]},
                 "m", "t", errors={"ekf": ([0.1, 1.0], [0.3, 3.0]),
                                   "gru_ekf+lb": ([-0.5, 1.0], [0.4, 2.5])}, log=True)
    ax = data_axes(fig)[0]
    segs = [seg for c in ax.collections for seg in c.get_segments()]
    assert len(segs) == 4 and all(seg[0][1] > 0 for seg in segs)  # clamped on a log axis
    fig = F.metric_bars(["a", "b"], [("rho", [0.9, 0.7], ([0.85, 0.6], [0.95, 0.75])),
                                      ("regret (m)", [0.01, 0.05], None)])
    assert sum(len(c.get_segments()) for c in data_axes(fig)[0].collections) == 2


def test_sweeps_leave_no_empty_panel():
    axes_def = {"dropout_len": [("dropout_len=10", 10.0), ("dropout_len=34", 34.0)],
                "sig_r": [("sig_r=0.1", 0.1), ("sig_r=0.5", 0.5)],
                "gyro_bias": [("gyro_bias=0.1", 0.1), ("gyro_bias=0.25", 0.25)]}
    rows = [{"observer": o, "condition": c, "mean": 0.3 + i, "ci95": 0.05}
            for i, o in enumerate(("ekf", "gru_ekf+lb")) for pts in axes_def.values()
            for c, _ in pts]
    fig = F.sweeps(rows, ["ekf", "gru_ekf+lb"], axes_def, "cross-track RMSE (m)")
    assert len(data_axes(fig)) == 3
    assert_no_empty_panel(fig)
    assert legend_texts(fig) == ["EKF", "GRU-EKF†"]
    assert data_axes(fig)[1].get_xlabel() == r"range noise $\sigma_r$ (m)"
    assert_legends_clear_of_axes(fig)


def test_trajectory_legend_covers_no_data():
    t = np.linspace(0, 2 * np.pi, 100)
    path = np.column_stack([np.cos(t), np.sin(2 * t)])
    runs = {o: (path + 0.05 * i, path + 0.1 * i) for i, o in enumerate(("dr", "gru_ekf+lb"))}
    fig = F.trajectory(path, runs, "example")
    assert sorted(legend_texts(fig)) == sorted([  # laid out row by row, any order here
        "reference path", "DR: true pose", "DR: estimate", "GRU-EKF†: true pose",
        "GRU-EKF†: estimate"])
    assert_legends_clear_of_axes(fig)


def test_growth_and_scatter_legends_by_display_name():
    h = np.arange(1, 21)
    fig = F.growth([{"title": "a", "curves": {"ekf": (h, 0.1 * h), "ssm_ekf+lb": (h, 0.09 * h)}},
                    {"title": "b", "curves": {"ekf": (h, 0.2 * h)}}])
    assert legend_texts(fig) == ["EKF", "SSM-EKF†"]  # one entry per observer
    assert_no_empty_panel(fig)
    fig = F.proxy_scatter([{"title": "replay", "xlabel": "x (m)", "rho": 0.5,
                            "points": [("dr", 1.0, 2.0), ("ssm_dr", 0.5, 1.0)]}])
    assert legend_texts(fig) == ["DR", "SSM-DR"]
    assert r"$\rho$ = 0.500" in fig.axes[0].get_title()
    assert_legends_clear_of_axes(fig)


def test_legend_reads_row_by_row():
    assert F._row_major(6, 3) == [0, 3, 1, 4, 2, 5]
    assert F._row_major(5, 3) == [0, 3, 1, 4, 2]
    assert F._row_major(3, 4) == [0, 1, 2]


def test_three_formats_at_200_dpi_and_stable_bytes():
    fig = F.lines_by_x([{"observer": "ekf", "x": 1.0, "mean": 0.2}], ["ekf"], "x", "y", "t")
    png, pdf, svg = (F.to_bytes(fig, f) for f in F.FORMATS)
    with Image.open(io.BytesIO(png)) as im:
        assert tuple(round(v) for v in im.info["dpi"]) == (200, 200)
        assert im.size == (round(fig.get_figwidth() * 200), round(fig.get_figheight() * 200))
    assert pdf.startswith(b"%PDF")
    assert ET.fromstring(svg).tag.endswith("svg")
    assert F.to_bytes(fig, "svg") == svg and F.to_bytes(fig, "pdf") == pdf  # no timestamps
    with pytest.raises(ValueError):
        F.to_bytes(fig, "gif")


def test_rcparams_untouched():
    before = dict(matplotlib.rcParams)
    figs = [F.bars(["a"], {"ekf": [1.0], "dr": [2.0]}, "y", "t"),
            F.heatmap(np.eye(2), ["5", "20"], ["1", "inf"], "t", cbar=r"$\rho$"),
            F.metric_bars(["a"], [("x", [1.0])])]
    for fig in figs:
        for fmt in F.FORMATS:
            F.to_bytes(fig, fmt)
    assert dict(matplotlib.rcParams) == before
