"""Read a study's artifacts for the report: exactly the units its config names.

Nothing here computes observations. The planner says whether each unit the
report needs is cached; a missing one is an error naming the `wmbench study run`
command (and the single command) that produces it (``wmbench.runs.execute.ensure``,
nothing computable). Rank tables are units too (``wmbench.runs.scores.rank_tables``):
cached by key, computed from the stored observations when new.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from wmbench.config import Condition
from wmbench.errors import WmbenchError
from wmbench.runs import requests
from wmbench.runs.base import Episode, seed_range
from wmbench.runs.execute import ensure
from wmbench.runs.kinds.errorshape import ErrorShapeUnit
from wmbench.runs.plan import MissingInputs, bind_all
from wmbench.stats.sqlfiles import run_sql
from wmbench.stats.summary import CLOSEDLOOP_METRICS, REPLAY_METRICS, summarize
from wmbench.store import Store
from wmbench.study import StudyContext, rank_specs, run_rank


@dataclass
class StudyData:
    """The artifacts of one study at one design and one training seed."""

    store: Store
    ctx: StudyContext
    tseed: int = 0
    threads: int = 1  # for the proxy leaderboard's reads
    used: dict[str, list[str]] = field(default_factory=dict)  # table id -> artifact keys
    # table id -> what makes its artifacts: a unit's Command (merged into the fewest command
    # lines, wmbench.runs.base.merge_commands) or a command's text
    cmds: dict[str, list] = field(default_factory=dict)
    _ranks: dict = field(default_factory=dict, repr=False)  # tag -> RankRun

    @property
    def study(self):
        return self.ctx.study

    @property
    def design(self):
        return self.ctx.design

    @property
    def seeds(self) -> int:
        return self.ctx.n_seeds

    @property
    def seed_set(self):
        return self.ctx.seed_set

    @property
    def scenario(self):
        return self.ctx.scenario

    def specs(self, obs: str | list[str]):
        """Observer specs at this training seed (learned models get @tseed)."""
        return self.ctx.specs(obs, self.tseed)

    def names(self, obs: str | list[str]) -> list[str]:
        return [s.name for s in self.specs(obs)]

    def conds(self, spec: str) -> list[Condition]:
        return self.ctx.conds(spec)

    def ep(self, controller: str | None = None) -> Episode:
        return self.ctx.ep(controller)

    def _hint(self) -> str:
        return f"wmbench study run {self.study.path} --design {self.design.name}"

    def _missing(self, e: MissingInputs) -> WmbenchError:
        s = e.steps[0]
        return WmbenchError(
            f"report: {len(e.steps)} artifact(s) of the {self.design.name} design missing "
            f"(first: {s.unit.kind} {s.unit.label}, {s.shown}: {e.what}); run "
            f"`{self._hint()}` (or `{e.commands[0]}`) first")

    def need(self, units, tag: str) -> list:
        """The units bound and checked by the planner; missing ones name what to run."""
        units = bind_all(self.store, units)
        try:
            ensure(self.store, units, computable=())
        except MissingInputs as e:
            raise self._missing(e) from None
        self.used.setdefault(tag, []).extend(u.key for u in units)
        self.cmds.setdefault(tag, []).extend(u.cli() or u.command() for u in units)
        return units

    def keys(self, *tags: str) -> list[str]:
        """The artifact keys the tables ``tags`` read, each once, in order."""
        return list(dict.fromkeys(k for t in tags for k in self.used.get(t, [])))

    def commands(self, *tags: str) -> list[str]:
        """The command lines that make what ``tags`` read: runnable as printed, the fewest
        (units that differ only in their observers or conditions share one)."""
        from wmbench.runs.base import merge_commands

        return merge_commands([c for t in tags for c in self.cmds.get(t, [])])

    def files(self, units) -> list[str]:
        return [str(self.store.ref(u.kind, u.key).path) for u in units]

    def _units(self, kind: str, obs, conds: str, controller: str | None, seeds: int | None):
        specs, cs, ep = self.specs(obs), self.conds(conds), self.ep(controller)
        seed_set = seed_range(seeds) if seeds else self.seed_set
        make = requests.closedloops if kind == "closedloop" else requests.replays
        return specs, cs, make(specs, cs, seed_set, ep)

    def summary(self, kind: str, obs: str | list[str], conds: str, tag: str,
                controller: str | None = None, seeds: int | None = None) -> list[dict]:
        """Seed summaries (observer, condition, metric, n, mean, sd, ci95) of a kind."""
        specs, cs, units = self._units(kind, obs, conds, controller, seeds)
        units = self.need(units, tag)
        metrics = CLOSEDLOOP_METRICS if kind == "closedloop" else REPLAY_METRICS
        return summarize(self.files(units), [s.name for s in specs], [c.name for c in cs],
                         metrics).to_pylist()

    def seed_values(self, kind: str, obs: str | list[str], cond: str, column: str,
                    tag: str, controller: str | None = None) -> dict[str, np.ndarray]:
        """observer -> per-seed values of one per-run column at one condition (seed order)."""
        specs, cs, units = self._units(kind, obs, cond, controller, None)
        units = self.need(units, tag)
        names, cnames = [s.name for s in specs], [c.name for c in cs]
        rows = run_sql("seed_values_run", {"metric": column, "files": self.files(units),
                                           "column": column, "agg": "mean",
                                           "observers": names, "conditions": cnames})
        out: dict[str, list] = {n: [np.nan] * self.seeds for n in names}
        for r in rows.to_pylist():
            out[r["observer"]][r["seed"]] = r["value"]
        return {n: np.asarray(v, dtype=float) for n, v in out.items()}

    def growth(self, obs: str, cond: str, H: int, k: int | None, tag: str,
               boot: int = 0) -> dict:
        """observer -> (h list, position RMSE list) pooled over forks and seeds; with
        ``boot`` seed resamples, (h, rmse, lo, hi): the 2.5-97.5% range of the pooled RMSE
        over resampled seeds (the same draws for every observer and h; the study's
        boot_seed)."""
        specs = self.specs(obs)
        units = self.need(requests.rollouts(specs, self.conds(cond), self.seed_set, self.ep(),
                                            [(H, k)]), tag)
        rows = run_sql("growth", {"files": self.files(units),
                                  "observers": [s.name for s in specs]})
        out: dict[str, tuple] = {}
        for r in rows.to_pylist():
            h, e = out.setdefault(r["observer"], ([], []))
            h.append(r["h"])
            e.append(r["pos_rmse_m"])
        if boot <= 0:
            return out
        bands = self._growth_bands(units, H, boot)
        return {o: (h, e, [bands[o][0][i - 1] for i in h], [bands[o][1][i - 1] for i in h])
                if o in bands else (h, e) for o, (h, e) in out.items()}

    def _growth_bands(self, units, H: int, boot: int) -> dict[str, tuple[list, list]]:
        """Per observer, the 2.5% and 97.5% quantiles over ``boot`` seed resamples of the
        pooled RMSE at each h = 1..H (sqrt of the fork-weighted mean MSE)."""
        from wmbench.stats.intervals import percentile_interval
        from wmbench.stats.rank import seed_resample_counts_from

        S = self.seeds
        counts = seed_resample_counts_from(np.random.default_rng([self.study.boot_seed, 7]),
                                           1, S, boot)[:, 0]  # (R, S)
        out = {}
        for u in units:
            t = self.store.read(u.kind, u.key, columns=["seed", "h", "n_forks", "pos_mse_m2"])
            seed, h = t.column("seed").to_numpy(), t.column("h").to_numpy()
            w = np.zeros((S, H))
            m = np.zeros((S, H))
            w[seed, h - 1] = t.column("n_forks").to_numpy()
            m[seed, h - 1] = t.column("pos_mse_m2").to_numpy()
            num, den = counts @ (w * m), counts @ w  # (R, H)
            with np.errstate(invalid="ignore", divide="ignore"):
                rmse = np.sqrt(num / den)
            lo, hi = zip(*(percentile_interval(rmse[:, j]) for j in range(H)), strict=True)
            out[u.observer.name] = (list(lo), list(hi))
        return out

    def rollout_scores(self, obs: str, conds: str, H: int, k: int | None, tag: str) -> list[dict]:
        """(observer, condition, pos_m) step-H scores, the mean over seeds of per-seed RMSE."""
        units = self.need(requests.rollouts(self.specs(obs), self.conds(conds), self.seed_set,
                                            self.ep(), [(H, k)]), tag)
        return run_sql("rollout_step_scores", {"files": self.files(units)}).to_pylist()

    def rank(self, tag: str):
        """The study's rank table ``tag`` (see wmbench.study.rank_specs) at this seed."""
        if tag in self._ranks:
            self.used.setdefault(tag, []).append(self._ranks[tag].key)
            self.cmds.setdefault(tag, []).append(self._ranks[tag].unit.cli())
            return self._ranks[tag]
        spec = next((r for r in rank_specs(self.study) if r.tag == tag), None)
        if spec is None:
            raise WmbenchError(f"report: the study has no rank table {tag!r}")
        try:
            run = run_rank(self.store, self.ctx, spec, self.tseed)
        except MissingInputs as e:
            raise self._missing(e) from None
        self._ranks[tag] = run
        self.used.setdefault(tag, []).append(run.key)
        self.cmds.setdefault(tag, []).append(run.unit.cli())
        return run

    def proxies(self, tag: str):
        """The study's proxy leaderboard at this design (a ProxyRun; computes statistics
        only, from stored per-seed rows)."""
        from wmbench.runs.kinds import get_metric
        from wmbench.runs.scores import ProxyRequest, proxies_from_store
        from wmbench.stats.proxies import ProxyOptions

        px, st = self.study.proxies, self.study
        req = ProxyRequest(tuple(px.metrics()), get_metric("closedloop_ct"),
                           tuple(self.specs(st.obs_primary)), tuple(self.conds(st.c_sweep)),
                           self.seed_set, self.ep(),
                           ProxyOptions(px.seed_bootstrap, px.splits, px.criterion,
                                        px.baseline), st.boot_seed, px.split_seed)
        try:
            run = proxies_from_store(self.store, req, threads=self.threads)
        except MissingInputs as e:
            raise self._missing(e) from None
        self.used.setdefault(tag, []).extend(dict.fromkeys(run.inputs.values()))
        return run

    def train_histories(self, tag: str) -> list:
        """The TrainHistory (validation curve, best epoch) of every model this design
        trains (the study's zoo and the design's), in zoo order."""
        from wmbench.runs.kinds.learned import read_history
        from wmbench.study import stage_units

        return [read_history(self.store, u)
                for u in self.need(stage_units(self.ctx, "models"), tag)]

    def errorshape(self, tag: str) -> list[dict]:
        from wmbench.runs.kinds.errorshape import ErrorShapeSettings

        (u,) = self.need([ErrorShapeUnit(ErrorShapeSettings(n_steps=self.study.steps),
                                         self.scenario)], tag)
        return self.store.read(u.kind, u.key).to_pylist()

    def traces(self, obs: str, cond: str, tag: str) -> pa.Table:
        units = requests.closedloops(self.specs(obs), self.conds(cond), seed_range(1),
                                     self.ep(), traces=True)
        units = self.need(units, tag)
        return pa.concat_tables([self.store.read("closedloop_steps", u.key) for u in units],
                                promote_options="default")
