"""Read a study's artifacts for the report: exactly the units its config names.

Nothing here computes observations; a missing artifact is an error that names
the make target that produces it. Ranks go through ``rank_from_store`` (cached
by key, computed from the stored observations when new).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import pyarrow as pa

from wmbench.config import Condition, load_conditions
from wmbench.errors import WmbenchError
from wmbench.observers import registry
from wmbench.runs import EpisodeSettings, closedloop_unit, replay_unit, trajectory_unit
from wmbench.stats.sqlfiles import run_sql
from wmbench.stats.summary import summarize
from wmbench.store import Store
from wmbench.study import Study


@dataclass
class StudyData:
    store: Store
    study: Study
    seeds: int
    used: dict[str, list[str]] = field(default_factory=dict)  # table id -> artifact keys

    @cached_property
    def table(self):
        return load_conditions()

    def specs(self, obs: str | list[str]):
        return registry.resolve(obs, context=self.store)

    def conds(self, spec: str) -> list[Condition]:
        return self.table.resolve(spec)

    def ep(self, controller: str = "pure_pursuit") -> EpisodeSettings:
        return EpisodeSettings(n_steps=self.study.steps, timing=self.study.timing,
                               controller=controller)

    def _files(self, units, target: str, tag: str) -> list[str]:
        missing = [u for u in units if not self.store.exists(u.kind, u.key)]
        if missing:
            raise WmbenchError(f"report: {len(missing)} {units[0].kind} artifact(s) missing "
                               f"(first: {missing[0].label}, {self.seeds} seeds); run "
                               f"`make {target}` (SEEDS={self.seeds}) first")
        for u in units:
            self.store.check(u.kind, u.key)
        self.used.setdefault(tag, []).extend(u.key for u in units)
        return [str(self.store.ref(u.kind, u.key).path) for u in units]

    def summary(self, kind: str, obs: str | list[str], conds: str, tag: str,
                controller: str = "pure_pursuit", seeds: int | None = None) -> list[dict]:
        """Seed summaries (observer, condition, metric, n, mean, sd, ci95) of a kind."""
        specs, cs, ep = self.specs(obs), self.conds(conds), self.ep(controller)
        n = seeds or self.seeds
        if kind == "closedloop":
            units = [closedloop_unit(s, c, n, ep) for s in specs for c in cs]
            target = "eval-extra" if tag in ("seeds", "matched", "ablations") else "eval-main"
        else:
            units = [replay_unit(s, trajectory_unit(c, n, ep)) for s in specs for c in cs]
            target = "eval-main"
        if controller != "pure_pursuit":
            target = "eval-modes"
        files = self._files(units, target, tag)
        return summarize(files, [s.name for s in specs], [c.name for c in cs]).to_pylist()

    def growth(self, obs: str, cond: str, H: int, k: int | None, tag: str) -> dict:
        """observer -> (h list, position RMSE list) pooled over forks and seeds."""
        from wmbench.runs.rollout import rollout_unit

        specs = self.specs(obs)
        (c,) = self.conds(cond)
        traj = trajectory_unit(c, self.seeds, self.ep())
        units = [rollout_unit(s, traj, H=H, k=k, mode="measured") for s in specs]
        files = self._files(units, "eval-rollout", tag)
        rows = run_sql("growth", {"files": files, "observers": [s.name for s in specs]})
        out: dict[str, tuple[list, list]] = {}
        for r in rows.to_pylist():
            h, e = out.setdefault(r["observer"], ([], []))
            h.append(r["h"])
            e.append(r["pos_rmse_m"])
        return out

    def rollout_scores(self, obs: str, conds: str, H: int, k: int | None, tag: str) -> list[dict]:
        """(observer, condition, pos_m) step-H scores pooled over seeds."""
        from wmbench.runs.rollout import rollout_unit

        specs, cs = self.specs(obs), self.conds(conds)
        units = [rollout_unit(s, trajectory_unit(c, self.seeds, self.ep()), H=H, k=k,
                              mode="measured") for s in specs for c in cs]
        files = self._files(units, "eval-rollout", tag)
        return run_sql("rollout_step_scores", {"files": files}).to_pylist()

    def rank(self, metrics: list[str], tag: str, controller: str = "pure_pursuit",
             compare: str | None = None, seed_bootstrap: int = 0):
        from wmbench.stats.catalog import get_metric
        from wmbench.stats.rank import MissingInputs, RankOptions, rank_from_store

        st = self.study
        opts = RankOptions(compare=compare, boot=st.boot, perm=st.perm, boot_seed=st.boot_seed,
                           seed_bootstrap=seed_bootstrap)
        try:
            run = rank_from_store(self.store, [get_metric(m) for m in metrics],
                                  get_metric("closedloop_ct"), self.specs(st.obs_primary),
                                  self.conds(st.c_sweep), self.seeds, self.ep(controller), opts)
        except MissingInputs as e:
            target = "eval-modes" if controller != "pure_pursuit" else "eval"
            raise WmbenchError(f"report: {e}; run `make {target}` (SEEDS={self.seeds})") from None
        self.used.setdefault(tag, []).append(run.key)
        return run

    def errorshape(self, tag: str) -> list[dict]:
        from wmbench.runs.errorshape import ErrorShapeSettings, errorshape_unit

        u = errorshape_unit(ErrorShapeSettings(n_steps=self.study.steps))
        self._files([u], "eval-extra", tag)
        return self.store.read(u.kind, u.key).to_pylist()

    def traces(self, obs: str, cond: str, tag: str) -> pa.Table:
        specs, (c,) = self.specs(obs), self.conds(cond)
        units = [closedloop_unit(s, c, 1, self.ep()) for s in specs]
        missing = [u for u in units if not self.store.exists("closedloop_steps", u.key)]
        if missing:
            raise WmbenchError("report: example traces missing; run `make eval-extra`")
        self.used.setdefault(tag, []).extend(u.key for u in units)
        return pa.concat_tables([self.store.read("closedloop_steps", u.key) for u in units])
