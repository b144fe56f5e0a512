"""A report folder's figures are reused when what draws them has not changed
(``figures.FigureCache``, keyed by ``figure_key``): a warm `wmbench report` draws
nothing, and a figure whose inputs changed, or whose file was edited, is drawn again."""

from dataclasses import dataclass
from pathlib import Path

from wmbench.report import figures as F
from wmbench.report.build import Fig, Report, Section
from wmbench.report.render import write_report
from wmbench.study import load_study

ROOT = Path(__file__).resolve().parents[2]


def _rows(shift: float = 0.0):
    return [{"observer": o, "x": x, "mean": 0.1 * (i + 1) * x + shift, "ci95": 0.01}
            for i, o in enumerate(("dr", "ekf")) for x in (1.0, 2.0, 4.0)]


def _lines(shift: float = 0.0):
    return F.lines_by_x(_rows(shift), ["dr", "ekf"], "x", "y", "title")


def _bars(v: float = 0.3):
    return F.bars(["nominal", "compound"], {"dr": [v, 0.5], "ekf": [0.2, 0.25]}, "m", "t")


def _report(figs) -> Report:
    d = load_study(ROOT / "tests/data/mini_study.toml").design("paper")
    return Report([Section(d, 2, figures=[Fig(i, i, f, "caption", "cmd") for i, f in figs])])


@dataclass
class Counting:
    """A renderer that counts the figures it is asked to draw."""

    drawn: int = 0

    def render(self, figs):
        self.drawn += len(figs)
        return F.Renderer(1).render(figs)


META = {"study": "s", "store": "st", "git": None, "created": "today"}


def test_keys_follow_the_inputs():
    assert F.figure_key(_lines()) == F.figure_key(_lines())
    assert F.figure_key(_lines()) != F.figure_key(_lines(1e-12))
    assert F.figure_key(_bars()) != F.figure_key(_lines())
    assert F.figure_key(_bars(0.3)) != F.figure_key(_bars(0.31))
    fig = _lines()
    fig._wmbench_built = (*fig._wmbench_built[:2], (object(),), {})  # not hashable by value
    assert F.figure_key(fig) is None
    from matplotlib.figure import Figure

    assert F.figure_key(Figure()) is None  # not built by a recorded builder


def test_a_warm_report_draws_nothing_and_writes_the_same_bytes(tmp_path):
    out = tmp_path / "report"
    r = Counting()
    write_report(_report([("a", _lines()), ("b", _bars())]), out, META, r)
    assert r.drawn == 2
    files = {p.name: p.read_bytes() for p in (out / "figures").iterdir()}
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "figures").iterdir()}
    assert F.FIGURE_CACHE in files and len(files) == 1 + 2 * len(F.FORMATS)

    r2 = Counting()
    write_report(_report([("a", _lines()), ("b", _bars())]), out, META, r2)
    assert r2.drawn == 0
    assert {p.name: p.read_bytes() for p in (out / "figures").iterdir()} == files
    assert {p.name: p.stat().st_mtime_ns for p in (out / "figures").iterdir()} == mtimes
    html = (out / "index.html").read_text()
    assert html.count("data:image/png;base64,") == 2  # reused PNGs still go inline

    # one input changed: that figure only is drawn again, with new bytes
    r3 = Counting()
    write_report(_report([("a", _lines(0.05)), ("b", _bars())]), out, META, r3)
    assert r3.drawn == 1
    assert (out / "figures/paper-a.png").read_bytes() != files["paper-a.png"]
    assert (out / "figures/paper-b.png").read_bytes() == files["paper-b.png"]


def test_an_edited_or_missing_file_is_drawn_again(tmp_path):
    out = tmp_path / "report"
    write_report(_report([("a", _lines()), ("b", _bars())]), out, META, Counting())
    good = (out / "figures/paper-a.svg").read_bytes()
    (out / "figures/paper-a.svg").write_bytes(good[:-10])  # edited after it was written
    (out / "figures/paper-b.pdf").unlink()
    r = Counting()
    write_report(_report([("a", _lines()), ("b", _bars())]), out, META, r)
    assert r.drawn == 2
    assert (out / "figures/paper-a.svg").read_bytes() == good
    assert (out / "figures/paper-b.pdf").is_file()


def test_a_damaged_cache_record_is_a_miss_not_an_error(tmp_path):
    out = tmp_path / "report"
    write_report(_report([("a", _lines())]), out, META, Counting())
    for junk in (b"{not json", b"[1, 2]", b'{"paper-a": {"key": 3}}'):
        (out / "figures" / F.FIGURE_CACHE).write_bytes(junk)
        r = Counting()
        write_report(_report([("a", _lines())]), out, META, r)
        assert r.drawn == 1


def test_same_key_in_a_fresh_process():
    """The key hashes values, not object identities: another process gets the same one."""
    import subprocess
    import sys

    here = str(Path(__file__).parent)
    code = (f"import sys; sys.path.insert(0, {here!r}); import test_figure_cache as t; "
            "from wmbench.report import figures as F; print(F.figure_key(t._lines()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == F.figure_key(_lines())
