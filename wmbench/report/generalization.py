"""The generalization report: the offline-evaluation claims of the paper in each scenario
of a generalization study (wmbench.study.generalization), from its artifacts."""

from __future__ import annotations

from wmbench.errors import WmbenchError
from wmbench.report import figures as F
from wmbench.report import paper_numbers as P
from wmbench.report.build import (
    RANK_COLS,
    Report,
    Section,
    Table,
    _interval_note,
    _ksweep_rows,
    _rank_rows,
)
from wmbench.report.claims import ClaimResult, ClaimSpec, Measured, _rank_diff, _reps
from wmbench.runs.plan import MissingInputs
from wmbench.stats.intervals import INTERVAL_LABEL
from wmbench.study import Design
from wmbench.study.generalization import Generalization, ScenarioContext
from wmbench.vocabulary import CONTROLLERS


class ScenarioData:
    """What the claim measures need from one scenario: its rank tables."""

    def __init__(self, store, ctx: ScenarioContext):
        self.store, self.ctx, self.tseed = store, ctx, ctx.g.training_seed
        self._ranks: dict = {}
        self.used: dict[str, list[str]] = {}

    def rank(self, tag: str):
        if tag not in self._ranks:
            spec = next(r for r in self.ctx.g.rank_specs() if r.tag == tag)
            try:
                self._ranks[tag] = self.ctx.rank(self.store, spec)
            except MissingInputs as e:
                raise WmbenchError(
                    f"report: {e.what} for scenario {self.ctx.name}; run `wmbench study run "
                    f"{self.ctx.g.path}` (or `{e.commands[0]}`) first") from None
        run = self._ranks[tag]
        self.used.setdefault(tag, []).append(run.key)
        return run


def _regret(d: ScenarioData):
    g = d.ctx.g
    run = d.rank("selection")
    a = g.selection[0]
    r = next(x for x in run.result.summary.to_pylist() if x["metric"] == a)
    diff, lo, hi = r.get("diff_regret_mean"), r.get("diff_lo"), r.get("diff_hi")
    reps = _reps(run, g.compare, "regret_mean") - _reps(run, a, "regret_mean")
    if diff is None:
        return Measured(reps, "no comparison")
    return Measured(reps, f"{a} - {g.compare} mean regret {diff:+.4f} m; paired bootstrap "
                    f"over conditions [{lo:+.4f}, {hi:+.4f}], sign-flip p "
                    f"{r.get('p_signflip'):.4f}")


def claims(g: Generalization) -> list[ClaimSpec]:
    a, b = g.selection[0], g.compare
    H, k0, k1 = g.ksweep_H, g.ksweep_k[0], g.ksweep_k[-1]
    return [
        ClaimSpec("replay_rho", f"{a} ranks observers more like closed loop than {b} "
                  "(pooled Spearman rho).", "0.923 vs 0.774", f"rho({a}) - rho({b})",
                  _rank_diff("selection", a, b)),
        ClaimSpec("replay_top1", f"{a} picks the closed-loop best in more conditions than {b}.",
                  "5 vs 18 of 24", f"top-1 failures({b}) - top-1 failures({a})",
                  _rank_diff("selection", b, a, "top1_failures")),
        ClaimSpec("regret_diff", f"Selecting by {a} gives lower mean regret than by {b}.",
                  "-0.0214 m [-0.033, -0.011]", f"mean regret({b}) - mean regret({a}) (m)",
                  _regret),
        ClaimSpec("ksweep", f"At H = {H}, agreement falls as measurement updates get rarer "
                  f"(k = {k0} vs k = {k1}).", "0.916 -> 0.774",
                  f"rho(k={k0}) - rho(k={k1}) at H = {H}",
                  _rank_diff("ksweep", f"rollout_pos_H{H}_k{k0}", f"rollout_pos_H{H}_k{k1}")),
    ]


def build_generalization(store, g: Generalization) -> Report:
    """One section per scenario (selection and k-sweep tables, k-sweep figure, and the proxy
    leaderboard when the study has [proxies]) and the claim table with one column per
    scenario. Reads artifacts only."""
    rep = Report(title="wmbench generalization report",
                 intro=f"over {len(g.scenarios)} scenarios ({', '.join(g.scenarios)}), "
                 f"training seed {g.training_seed}, {g.seeds} evaluation seeds")
    specs = claims(g)
    for name in g.scenarios:
        ctx = ScenarioContext(g, name, store)
        d = ScenarioData(store, ctx)
        sc = ctx.scenario
        sec = Section(Design(name, g.seeds, (g.training_seed,), None,
                             sc.description or name), g.seeds)
        sel = d.rank("selection")
        sec.tables.append(Table(
            "selection", "Offline selection criteria", RANK_COLS,
            _rank_rows(sel, list(g.selection), paper=P.SELECTION, with_ci=True),
            sel.unit.cli().text(),
            f"{_interval_note(g.seed_bootstrap)}; the 'paper' columns are the paper's "
            "figure-eight numbers", list(dict.fromkeys(d.used["selection"]))))
        ks = d.rank("ksweep")
        by = {r["metric"]: r for r in ks.result.summary.to_pylist()}
        rows, fig_rows = _ksweep_rows(by, g.ksweep_H, g.ksweep_k)
        boot = ks.unit.options.seed_bootstrap
        sec.tables.append(Table(
            "ksweep", f"Measurement-update interval k at H = {g.ksweep_H}",
            ["k", "Spearman ρ", "top-1 failures", "mean regret (m)"], rows,
            ks.unit.cli().text(), _interval_note(boot) if boot else "", [ks.key]))
        from wmbench.report.build import Fig

        sec.figures.append(Fig("ksweep", f"Agreement with closed loop vs k ({name})",
                               F.agreement_vs_k(fig_rows, f"{name}, H = {g.ksweep_H}",
                                                INTERVAL_LABEL if boot else ""),
                               "Top: pooled Spearman ρ" + (f", whiskers: {INTERVAL_LABEL}"
                                                           if boot else "")
                               + "; bottom: top-1 failures.", ks.unit.cli().text(), [ks.key]))
        if g.policy_selection:  # replay vs measured vs policy-coupled rollouts
            pol = d.rank("policy")
            # a built-in controller's policy-coupled rollouts run the plant's time-indexed
            # law; a plug-in or learned controller's run its own (protocols.rollout)
            law = sc.plant.policy_controller if sc.controller in CONTROLLERS else sc.controller
            sec.tables.append(Table(
                "policy", "Replay vs rollouts vs policy-coupled rollouts "
                f"(closed loop: {sc.controller}; policy-coupled rollouts: {law})", RANK_COLS,
                _rank_rows(pol, list(g.policy_selection), with_ci=True),
                pol.unit.cli().text(), _interval_note(g.seed_bootstrap_rest), [pol.key]))
        if g.proxies is not None:
            from wmbench.report.build import proxy_section

            try:
                run = ctx.proxies(store)
            except MissingInputs as e:
                raise WmbenchError(
                    f"report: {e.what} for scenario {name}; run `wmbench study run {g.path}` (or "
                    f"`{e.commands[0]}`) first") from None
            proxy_section(sec, run, g.proxies,
                          f"wmbench proxies -s {name} -o {g.observers} -c {g.conditions} "
                          f"--seeds {g.seeds}")
        rep.sections.append(sec)
        for spec in specs:
            res = ClaimResult(spec, name, {g.training_seed: spec.measure(d)},
                              boot_seed=g.boot_seed)
            rep.claims.setdefault(spec.id, {})[name] = res
    rep.claim_columns = [(n, n) for n in g.scenarios]
    return rep
