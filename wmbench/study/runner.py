"""The one runner of both study kinds (``wmbench study run``): timed steps, each one plan.

A study (``wmbench.study.paper``, ``wmbench.study.generalization``) decides which units a
step needs; the runner computes them and says so: ``[NAME] WHAT ...`` before a step and
``[NAME] WHAT done in X s (N units, M computed)`` after it, with the wall seconds of each
step kept in ``times``. The rank tables are a step of their own (:meth:`Runner.ranks`): rank
units, planned in one plan and computed on threads from the stored per-seed rows.

A dry runner (``dry_run=True``, ``wmbench study run --dry-run``) takes the same steps
and computes nothing: each step's units are planned and their statuses kept in
``planned`` (cached, stale with the reason, missing, damaged), as ``dvc status`` does.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from wmbench.progress import SILENT, Reporter

if TYPE_CHECKING:
    from wmbench.runs.dask_executor import DaskExecutor
    from wmbench.runs.execute import PoolExecutor, SerialExecutor
    from wmbench.runs.kinds.rank import RankUnit
    from wmbench.store import Store

    Executor = SerialExecutor | PoolExecutor | DaskExecutor


def _silent(msg: str) -> None:
    """A ``say`` that prints nothing."""


@dataclass
class Runner:
    """Computes a study's steps in ``store`` on ``executor``; ``say`` gets one line before
    and one after each step, ``times`` the wall seconds of each (by ``NAME:WHAT``, or the
    key a step names)."""

    store: Store
    executor: Executor | None = None
    rep: Reporter = SILENT
    budget: int | None = None  # bytes of working memory a task may hold (None: the default)
    say: Callable[[str], None] = _silent
    times: dict[str, float] = field(default_factory=dict)
    dry_run: bool = False
    # a dry run's steps: (step name, the statuses of its units: wmbench.runs.plan.Step)
    planned: list[tuple[str, list]] = field(default_factory=list)
    _step: str = ""

    def start_workers(self) -> None:
        """Start the executor's workers now, so that they import while the study plans."""
        if self.dry_run:
            return
        prepare = getattr(self.executor, "prepare", None)
        if prepare is not None:
            prepare()

    def step(self, name: str, what: str, fn: Callable[[], str], key: str | None = None
             ) -> None:
        """Run one step, ``fn`` returning what it did (``N units, M computed``)."""
        t0 = time.perf_counter()
        self._step = f"{name} {what}"
        if self.dry_run:
            fn()
            return
        self.say(f"[{name}] {what} ...")
        detail = fn()
        self.times[key or f"{name}:{what}"] = dt = time.perf_counter() - t0
        self.say(f"[{name}] {what} done in {dt:.1f} s" + (f" ({detail})" if detail else ""))

    def compute(self, units: Sequence, computable: Sequence[str]) -> str:
        """Plan ``units`` (learned weights bound from the store) and compute what is missing
        of the kinds ``computable``; says how many units there were and how many were made."""
        from wmbench.runs.execute import DEFAULT_BUDGET, execute
        from wmbench.runs.plan import bind_all

        bound = bind_all(self.store, units)
        if self.dry_run:
            return self._plan(bound)
        run = execute(self.store, bound, computable=computable, executor=self.executor,
                      rep=self.rep, budget_bytes=self.budget or DEFAULT_BUDGET)
        n_new = sum(v == "computed" for v in run.status.values())
        return f"{len(bound)} units, {n_new} computed"

    def ranks(self, units: Sequence[RankUnit]) -> str:
        """Make the rank tables ``units`` in one plan (``wmbench.runs.scores.rank_tables``:
        on one thread per worker the command was given), the longest (most seed
        resamples) first."""
        from wmbench.runs.execute import ExecOptions
        from wmbench.runs.scores import rank_tables

        if self.dry_run:
            return self._plan(list(units))
        todo = sorted(units, key=lambda u: -u.options.seed_bootstrap)
        rank_tables(self.store, todo, how=ExecOptions(self.executor, self.rep))
        return f"{len(todo)} rank tables"

    def _plan(self, units: Sequence) -> str:
        """A dry run's step: the status of each of ``units`` (not of their upstream units:
        a step before this one lists those)."""
        from wmbench.runs.plan import plan

        pl = plan(self.store, units)
        mine = {u.key for u in units}
        self.planned.append((self._step, [s for s in pl.steps if s.unit.key in mine]))
        return f"{len(mine)} units"
