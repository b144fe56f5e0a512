"""CSV and LaTeX table text (wmbench.tables)."""

import csv
import io
import math

from wmbench.tables import Name, Num, cell, csv_columns, latex_escape, to_csv, to_latex


def test_cells():
    assert cell(None) == "" and cell(math.nan) == "" and cell(math.inf) == ""
    assert cell(0.123456, 3) == "0.123" and cell(5) == "5" and cell("a") == "a"


def test_csv_round_trip_with_awkward_text():
    rows = [["gru_ekf+lb", 1.5, None], ['say "hi", ok', math.nan, 3]]
    text = to_csv(["observer", "ct", "n"], rows)
    back = list(csv.reader(io.StringIO(text)))
    assert back == [["observer", "ct", "n"], ["gru_ekf+lb", "1.500000", ""],
                    ['say "hi", ok', "", "3"]]


def test_latex_booktabs_and_escaping():
    t = to_latex(["score", "ρ", "regret (m)"], [["replay_pos", 0.9234, "0.01 ± 0.002"]],
                 caption="Selection 100% & more", label="tab:sel")
    assert r"\toprule" in t and r"\midrule" in t and r"\bottomrule" in t
    assert r"\begin{tabular}{lrr}" in t and r"\label{tab:sel}" in t
    assert r"replay\_pos & 0.9234 & 0.01 $\pm$ 0.002 \\" in t
    assert r"$\rho$" in t and r"Selection 100\% \& more" in t
    assert latex_escape("a_b{c}~") == r"a\_b\{c\}\textasciitilde{}"


def test_latex_column_spec_for_wrapping_text():
    t = to_latex(["claim", "verdict"], [["a long claim", "holds"]], spec="p{5cm}p{2cm}")
    assert r"\begin{tabular}{p{5cm}p{2cm}}" in t


def test_a_paper_column_is_named_after_the_column_before_it():
    cols, rows = csv_columns(["observer", "ct (m)", "paper", "div", "paper"],
                             [["dr", Num(1.0), Num(1.1), Num(2, count=True), Num(3, count=True)]])
    assert cols == ["observer", "ct (m)", "ct, paper (m)", "div (count)", "div, paper (count)"]
    assert rows == [["dr", 1.0, 1.1, 2, 3]]


def test_csv_columns_give_one_full_precision_column_per_quantity():
    cols, rows = csv_columns(
        ["observer", "cross-track RMSE (m)", "rho", "top-1 failures", "share"],
        [[Name("gru_ekf+lb", "GRU-EKF†"), Num(1.0412345, ci95=0.2751, paper=1.045),
          Num(0.9123456, lo=0.78, hi=0.94), Num(3, count=True, lo=1.2, hi=5.8, of=24),
          Num(0.8333, pct=True)],
         [Name("ekf", "EKF"), Num(None), Num(0.5), Num(0, count=True, of=24),
          Num(None, pct=True)]])
    assert cols == ["observer", "cross-track RMSE (m)", "cross-track RMSE 95% half-width (m)",
                    "cross-track RMSE paper (m)", "rho", "rho lo", "rho hi",
                    "top-1 failures (count)", "top-1 failures lo (count)",
                    "top-1 failures hi (count)", "top-1 failures: out of (count)", "share (%)"]
    # the id, not the display name; numbers unrounded; a percentage in percent
    assert rows[0] == ["gru_ekf+lb", 1.0412345, 0.2751, 1.045, 0.9123456, 0.78, 0.94, 3, 1.2,
                       5.8, 24, 83.33]
    assert rows[1] == ["ekf", None, None, None, 0.5, None, None, 0, None, None, 24, None]
    back = list(csv.reader(io.StringIO(to_csv(cols, rows, digits=None))))
    assert len({len(r) for r in back}) == 1 and back[2][1] == "" and back[1][1] == "1.0412345"


def test_num_shows_counts_rounded_outward_and_text_for_html():
    assert str(Num(3, count=True, lo=1.2, hi=5.8, of=24)) == "3/24 [1, 6]"
    assert str(Num(1.0412345, ci95=0.2751, paper=1.045)) == "1.041 ± 0.275 (paper 1.045)"
    assert str(Num(0.8333, pct=True, digits=0)) == "83%"
    assert str(Num(None)) == "-"
