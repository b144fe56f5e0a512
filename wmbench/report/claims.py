"""The paper's conclusions as checkable claims, each tested at every design of a study.

A claim is measured by one statistic whose sign says whether it holds (positive: as the
paper claims). Each training seed of a design gives the statistic on its data and its
evaluation-seed bootstrap replicates (the rank tables' stored replicates for agreement
claims; a stratified, paired seed bootstrap of closed-loop means for performance
claims), hence a per-training-seed interval (``wmbench.stats.intervals.INTERVAL_LABEL``).
One interval per claim covers both sources of variation: the two-level studentized
bootstrap over training seeds and, within each, evaluation seeds
(``wmbench.stats.intervals.two_level_interval``, ``POOLED_LABEL``; with one training seed
it is that seed's interval). The verdict is read off that one interval:

* **holds**: it lies above zero (on the claimed side);
* **does not hold**: it lies entirely below zero;
* **not resolved**: it covers zero.

A "no gain" claim (the paper says a change does *not* help) holds unless the interval
lies entirely below zero (a gain). An "exact" claim has no sampling variation (a
deterministic computation, the same at every training seed); its verdict is the sign of
its value. Beside the pooled verdict: how many training seeds, each judged by its own
interval, reach the same verdict.

``verdict`` is a pure function; the specs of ``claims(study)`` measure a ``StudyData``
(one design, one training seed) and return a :class:`Measured`.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from wmbench.report import paper_numbers as P
from wmbench.report.names import observer as display_name
from wmbench.stats.intervals import (
    Estimate,
    replicate_estimate,
    seed_bootstrap,
    two_level_interval,
)

HOLDS, FAILS, OPEN = "holds", "does not hold", "not resolved"
KINDS = ("positive", "no_gain", "exact")
N_BOOT = 2000  # paired seed-bootstrap replicates of closed-loop means, per training seed
N_POOLED = 4000  # two-level bootstrap replicates of a claim over training seeds


def verdict(estimate: Estimate, kind: str = "positive") -> str:
    """The verdict of one claim from its interval (see the module doc)."""
    if kind not in KINDS:
        raise ValueError(f"unknown claim kind {kind!r}")
    if kind == "exact":
        v = estimate.value
        return OPEN if not np.isfinite(v) else HOLDS if v > 0 else FAILS
    side = estimate.excludes_zero()
    if kind == "no_gain":
        return FAILS if side == -1 else HOLDS
    return HOLDS if side == 1 else FAILS if side == -1 else OPEN


@dataclass(frozen=True)
class Measured:
    """A claim's statistic at one training seed: ``replicates`` (R + 1,), rep 0 on the data,
    reps 1.. over resampled evaluation seeds (size 1: no interval), and what was measured."""

    replicates: np.ndarray
    detail: str

    @property
    def value(self) -> float:
        return float(self.replicates[0])


@dataclass(frozen=True)
class ClaimSpec:
    id: str
    text: str
    paper: str  # the authors' numbers
    statistic: str  # what is measured; positive means as the paper claims
    measure: Callable  # (StudyData) -> Measured
    kind: str = "positive"


def pooled_rng(boot_seed: int, claim_id: str, design: str) -> np.random.Generator:
    """The two-level bootstrap's generator of one claim at one design."""
    return np.random.default_rng([boot_seed, 4, zlib.crc32(f"{design}:{claim_id}".encode())])


@dataclass
class ClaimResult:
    spec: ClaimSpec
    design: str
    measured: dict[int, Measured] = field(default_factory=dict)  # training seed -> Measured
    boot_seed: int = 0

    @property
    def estimates(self) -> dict[int, Estimate]:
        """Per training seed: its statistic with its evaluation-seed interval."""
        if self.spec.kind == "exact":
            return {ts: Estimate(m.value) for ts, m in self.measured.items()}
        return {ts: replicate_estimate(m.replicates) for ts, m in self.measured.items()}

    @property
    def details(self) -> dict[int, str]:
        return {ts: m.detail for ts, m in self.measured.items()}

    @property
    def pooled(self) -> Estimate:
        """The claim's one estimate over every training seed (mean) and its interval over
        training and evaluation seeds."""
        if not self.measured:
            return Estimate(float("nan"))
        if self.spec.kind == "exact":
            return Estimate(float(np.mean([m.value for m in self.measured.values()])))
        if "_pooled" not in self.__dict__:
            self.__dict__["_pooled"] = two_level_interval(
                [m.replicates for m in self.measured.values()], N_POOLED,
                pooled_rng(self.boot_seed, self.spec.id, self.design))
        return self.__dict__["_pooled"]

    @property
    def verdict(self) -> str:
        if not self.measured:
            return OPEN
        return verdict(self.pooled, self.spec.kind)

    @property
    def seed_verdicts(self) -> dict[int, str]:
        """Each training seed's verdict from its own interval."""
        return {ts: verdict(e, self.spec.kind) for ts, e in self.estimates.items()}

    @property
    def agreeing(self) -> int:
        """How many training seeds, each judged alone, reach the pooled verdict."""
        v = self.verdict
        return sum(sv == v for sv in self.seed_verdicts.values())

    def spread(self) -> tuple[float, float] | None:
        vals = [m.value for m in self.measured.values()]
        return (min(vals), max(vals)) if len(vals) > 1 else None


def evaluate(datas: Sequence, design: str) -> list[ClaimResult]:
    """Every claim at one design; ``datas``: one StudyData per training seed."""
    out = []
    for spec in claims(datas[0].study):
        res = ClaimResult(spec, design, boot_seed=datas[0].study.boot_seed)
        for d in datas:
            res.measured[d.tseed] = spec.measure(d)
        out.append(res)
    return out


# ---------------------------------------------------------------------------- measures
def _reps(run, metric: str, stat: str) -> np.ndarray:
    """Replicates (rep 0 = the data) of one statistic of one metric of a rank run."""
    t = run.result.replicates
    if t is None:
        row = next(r for r in run.result.summary.to_pylist() if r["metric"] == metric)
        return np.array([np.nan if row[stat] is None else float(row[stat])])
    rows = [r for r in t.to_pylist() if r["metric"] == metric]
    rows.sort(key=lambda r: r["rep"])
    return np.array([np.nan if r[stat] is None else float(r[stat]) for r in rows])


def _rank_diff(tag: str, a: str, b: str, stat: str = "rho", sign: float = 1.0):
    def measure(d):
        run = d.rank(tag)
        ra, rb = _reps(run, a, stat), _reps(run, b, stat)
        return Measured(sign * (ra - rb), f"{stat} {a} {ra[0]:.3f} vs {b} {rb[0]:.3f}")
    return measure


def _modes_lowest(d):
    st = d.study
    run = d.rank("modes")
    pol, others = st.modes_metrics[-1], st.modes_metrics[:-1]
    reps = np.stack([_reps(run, m, "rho") for m in others])
    rp = _reps(run, pol, "rho")
    vals = ", ".join(f"{m} {r[0]:.3f}" for m, r in zip(others, reps, strict=True))
    return Measured(reps.min(axis=0) - rp, f"rho {pol} {rp[0]:.3f}; {vals}")


def _regret_diff(d):
    """Mean regret of picking by the rollout score minus by replay, over the seed
    bootstrap's replicates; the paper's test (paired bootstrap over conditions, sign-flip
    p) in the detail."""
    st = d.study
    run = d.rank("selection")
    a, b = st.rank_compare[0]
    r = next(x for x in run.result.summary.to_pylist() if x["metric"] == a)
    diff, lo, hi = r.get("diff_regret_mean"), r.get("diff_lo"), r.get("diff_hi")
    reps = _reps(run, b, "regret_mean") - _reps(run, a, "regret_mean")
    if diff is None:
        return Measured(reps, "no comparison")
    return Measured(reps, f"{a} - {b} mean regret {diff:+.4f} m; the paper's test, a paired "
                    f"bootstrap over conditions: [{lo:+.4f}, {hi:+.4f}], sign-flip p "
                    f"{r.get('p_signflip'):.4f}")


def _closedloop(obs: list[str], cond: str, fn, what: str, multi: bool = False):
    """A statistic of closed-loop mean cross-track errors of ``obs`` (names at training
    seed 0; the StudyData maps them to its training seed) at condition ``cond`` (``fn``
    maps means (..., O) to (...)) or, with ``multi``, at the conditions of the spec
    ``cond`` (``fn`` maps means (..., O, C) to (...)), over a paired seed bootstrap
    stratified by condition (``intervals.seed_bootstrap``)."""
    def measure(d):
        names = d.names(obs)
        conds = [c.name for c in d.conds(cond)] if multi else [cond]
        x = np.stack([np.stack([d.seed_values("closedloop", names, c, "ct_rmse_m",
                                              f"claim:{c}")[n] for c in conds])
                      for n in names])  # (O, C, S)
        rng = np.random.default_rng([d.study.boot_seed, 3, d.tseed])
        reps = seed_bootstrap(x if multi else x[:, 0], fn, N_BOOT, rng)
        if multi:
            return Measured(reps, f"{what} ({x.shape[2]} seeds per condition)")
        means = ", ".join(f"{n} {np.nanmean(v):.3f}" for n, v in zip(names, x[:, 0],
                                                                      strict=True))
        return Measured(reps, f"{what}: {means} (m, mean of {x.shape[2]} seeds)")
    return measure


def _lb_claims(study) -> list[ClaimSpec]:
    out = []
    for a, b in study.lb_pairs:
        pa_, pb = P.COMPOUND.get(a, float("nan")), P.COMPOUND.get(b, float("nan"))
        if "ekf" in a:
            out.append(ClaimSpec(
                f"lb_{a}", f"Long-blackout training improves {display_name(a)} under compound "
                "degradation.",
                f"{pa_:.3f} -> {pb:.3f} m", f"cross-track {a} - {b} at compound (m)",
                _closedloop([a, b], "compound", lambda m: m[..., 0] - m[..., 1],
                            "compound cross-track")))
        else:
            out.append(ClaimSpec(
                f"lb_{a}", f"Long-blackout training does not improve {display_name(a)} under "
                "compound "
                "degradation.", f"{pa_:.3f} -> {pb:.3f} m",
                f"cross-track {b} - {a} at compound (m)",
                _closedloop([a, b], "compound", lambda m: m[..., 1] - m[..., 0],
                            "compound cross-track"), kind="no_gain"))
    return out


def _errorshape(d):
    sh = {r["shape"]: r for r in d.errorshape("errorshape")}
    same = [sh[s]["ct_rmse_m"] for s in sh if s not in ("none", "heading_bias")]
    spread = max(same) - min(same)
    return Measured(np.array([spread - 0.05]),
                    f"cross-track of the five 0.30 m shapes spans {min(same):.3f}-"
                    f"{max(same):.3f} m (heading bias alone {sh['heading_bias']['ct_rmse_m']:.3f}"
                    " m); statistic = spread - 0.05 m; a deterministic shadow plant (no noise, "
                    "no seeds, no learned model): the value is exact")


def _matched(study):
    """Cells (architecture, condition) in which dm300 is not the best 300-trajectory
    curriculum, over the same paired seed bootstrap as the closed-loop claims."""
    st = study
    names = [f"{a}+{c}" for a in st.matched_arch for c in st.matched_curricula]
    nc = len(st.matched_curricula)
    dm = st.matched_curricula.index("dm300")

    def count(m):  # (..., O, C) means -> (...) cells where dm300 is not the best
        m = m.reshape(*m.shape[:-2], len(st.matched_arch), nc, m.shape[-1])
        best = np.argmin(m, axis=-2)  # (..., arch, C)
        return (best != dm).sum(axis=(-2, -1)).astype(float)

    inner = _closedloop(names, st.c_matched, count,
                        "cells where dm300 is not the best curriculum", multi=True)

    def measure(d):
        m = inner(d)
        cells = len(st.matched_arch) * len(d.conds(st.c_matched))
        return Measured(m.replicates, f"dm300 is the best 300-trajectory curriculum in "
                        f"{cells - int(m.value)} of {cells} (architecture, condition) cells "
                        f"({m.detail.split('(')[-1]}")
    return measure


def claims(study) -> list[ClaimSpec]:
    """The paper's claims, with the study's rollout settings (k sweep, grid, lb pairs)."""
    H, ks = study.ksweep_H, study.ksweep_k
    Hmax, k1, kinf = max(study.grid_H), study.grid_k[0], study.grid_k[-1]
    return [
        ClaimSpec("replay_rho", "Replay position RMSE ranks observers more like closed loop than "
                  "the 20-step measurement-free rollout (pooled Spearman rho).", "0.923 vs 0.774",
                  "rho(replay_pos) - rho(rollout_pos_H20_kinf)",
                  _rank_diff("selection", "replay_pos", "rollout_pos_H20_kinf")),
        ClaimSpec("replay_top1", "Replay picks the closed-loop best observer in more conditions than "
                  "the measurement-free rollout (fewer top-1 failures).", "5 vs 18 of 24",
                  "top-1 failures(rollout_pos_H20_kinf) - top-1 failures(replay_pos)",
                  _rank_diff("selection", "rollout_pos_H20_kinf", "replay_pos",
                             "top1_failures")),
        ClaimSpec("regret_diff", "Selecting by replay gives lower mean regret than by the "
                  "measurement-free rollout.",
                  "-0.0214 m [-0.033, -0.011], p = 0.0001",
                  "mean regret(rollout_pos_H20_kinf) - mean regret(replay_pos) (m)",
                  _regret_diff),
        ClaimSpec("ksweep", f"At H = {H}, agreement with closed loop falls as measurement updates "
                  f"get rarer (k = {ks[0]} vs k = {ks[-1]}).", "0.916 -> 0.774 (H = 20)",
                  f"rho(k={ks[0]}) - rho(k={ks[-1]}) at H = {H}",
                  _rank_diff("ksweep", f"rollout_pos_H{H}_k{ks[0]}", f"rollout_pos_H{H}_k{ks[-1]}")),
        ClaimSpec("grid", "Long horizons stay informative with regular corrections: at the "
                  f"longest horizon (H = {Hmax}), k = {k1} agrees better than k = {kinf}.",
                  "0.90 vs 0.32 (H = 80)", f"rho(H={Hmax}, k={k1}) - rho(H={Hmax}, k={kinf})",
                  _rank_diff("grid", f"rollout_pos_H{Hmax}_k{k1}", f"rollout_pos_H{Hmax}_k{kinf}")),
        ClaimSpec("modes", "The policy-coupled rollout agrees least with closed loop of the four "
                  "protocols (time-indexed controller).", "0.743 vs 0.796-0.853",
                  "min rho(other protocols) - rho(policy-coupled)", _modes_lowest),
        *_lb_claims(study),
        ClaimSpec("nominal_gru_ekf", "At nominal, GRU-EKF tracks better than the EKF.",
                  "0.163 vs 0.212 m", "cross-track EKF - GRU-EKF at nominal (m)",
                  _closedloop(["ekf", "gru_ekf"], "nominal", lambda m: m[..., 0] - m[..., 1],
                              "nominal cross-track")),
        ClaimSpec("nominal_ssm_ekf", "At nominal, SSM-EKF tracks better than the EKF.",
                  "0.199 vs 0.212 m", "cross-track EKF - SSM-EKF at nominal (m)",
                  _closedloop(["ekf", "ssm_ekf"], "nominal", lambda m: m[..., 0] - m[..., 1],
                              "nominal cross-track")),
        ClaimSpec("nominal_dr_anchor", "At nominal, the DR-anchored residual models track far worse "
                  "than the EKF (the better of the two at least twice the EKF's error).",
                  "0.694 / 0.909 vs 0.212 m",
                  "min(GRU-DR, SSM-DR) - 2 x EKF cross-track at nominal (m)",
                  _closedloop(["ekf", "gru_dr", "ssm_dr"], "nominal",
                              lambda m: np.minimum(m[..., 1], m[..., 2]) - 2 * m[..., 0],
                              "nominal cross-track")),
        ClaimSpec("nominal_dr_worst", "At nominal, dead reckoning tracks worst of the six.",
                  "1.045 m (next 0.909)", "DR - max(other five) cross-track at nominal (m)",
                  _closedloop(["dr", "ekf", "gru_dr", "ssm_dr", "gru_ekf", "ssm_ekf"], "nominal",
                              lambda m: m[..., 0] - m[..., 1:].max(axis=-1),
                              "nominal cross-track")),
        ClaimSpec("errorshape", "Equal position RMSE does not mean equal tracking error (five error "
                  "shapes of 0.30 m RMSE).", "0.25-0.64 m", "spread of cross-track - 0.05 m",
                  _errorshape, kind="exact"),
        ClaimSpec("matched", "Matching the training outage distribution to the evaluation sweep "
                  "(deployment-matched-300) gives no consistent advantage.",
                  "dm300 worse than lb at compound", "cells where dm300 is not the best curriculum",
                  _matched(study)),
    ]
