"""Where long computations report progress and notes. The default is silent.

A neutral module (imports nothing from wmbench) so that every layer can take a
reporter without importing the layer that renders it (the CLI's rich bars).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


def _no_tick(n: int = 1) -> None:
    """A progress tick that shows nothing."""


class Reporter:
    """Progress and notes of a computation; subclasses render them (the CLI with rich)."""

    def note(self, msg: str) -> None:  # noqa: B027 - intentionally a no-op default
        """A one-line remark for the user."""

    def warn(self, msg: str) -> None:  # noqa: B027 - intentionally a no-op default
        """A one-line warning (e.g. 'recomputing a damaged artifact'): shown unless --quiet."""

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        """A progress context: yields ``tick(n=1)``; ``total`` ticks complete it."""
        yield _no_tick

    def epoch(self, name: str, epoch: int, epochs: int, train_loss: float, val_loss: float,
              best: bool) -> None:
        """One training epoch of model ``name`` finished."""

    def started(self, names: list[str], epochs: int) -> None:
        """Training of the models ``names`` started."""

    def finished(self, kind: str, label: str, done: int, total: int, wall_s: float) -> None:
        """A unit was written: the ``done``-th of the ``total`` a command computes (the CLI
        prints a line per unit where no progress bar can be drawn: a pipe, a log)."""


SILENT = Reporter()
