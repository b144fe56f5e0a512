"""Figures drawn on worker processes (``wmbench --jobs N report``): the bytes of drawing
them here, and a figure that cannot be pickled is drawn here."""

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from wmbench.report import figures as F


def _figs():
    out = []
    for i in range(3):
        fig = Figure(figsize=(3, 2), layout="constrained")
        ax = fig.add_subplot()
        x = np.linspace(0, 1, 50)
        ax.plot(x, np.sin(6 * x + i), label=f"run {i}")
        ax.scatter(x[::5], np.cos(x[::5]), s=8)
        ax.set_title("ρ over seeds")
        ax.legend()
        out.append(fig)
    unpicklable = Figure(figsize=(3, 2))
    ax = unpicklable.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.1f} s"))  # a lambda
    out.append(unpicklable)
    return out


def test_workers_draw_the_bytes_drawn_here():
    here = F.Renderer(1).render(_figs())
    with F.Renderer(2) as r:
        there = r.render(_figs())
    assert len(here) == len(there) == 4
    for a, b in zip(here, there, strict=True):
        assert set(a) == set(F.FORMATS)
        assert a == b
