"""Agreement between offline scores and a closed-loop target, computed by the rank SQL files.

Python only binds parameters, makes the resample tables with numpy and
assembles the result; every statistic is one of ``wmbench/stats/sql/*.sql``
(see docs/statistics.md). The statements run in order, each result kept as a
table of one DuckDB connection:

    seed_values   seed_values_run.sql / seed_values_rollout.sql, one per score
    seed_weights  seed_weights.sql (rep 0 = data, reps 1..N = seed bootstrap)
    scores        scores.sql         pairs      pairs.sql
    rho           spearman.sql       pairwise   pairwise.sql
    selection     selection.sql      rank_stats rank_stats.sql (+ a registered statistic's
                                     own SQL, joined in)
    seed_interval seed_interval.sql  (with a seed bootstrap)
    bootstrap     bootstrap.sql      signflip   signflip.sql  (with a comparison)
    per_condition per_condition.sql

``RankResult.script`` is the same sequence as a DuckDB script with the
parameters written in, for ``wmbench rank --show-sql``.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from wmbench.errors import WmbenchError
from wmbench.stats import statistics
from wmbench.stats.catalog import Metric
from wmbench.stats.intervals import seed_resample_counts_from
from wmbench.stats.sqlfiles import run_sql, sql_text
from wmbench.store.views import sql_arrow

VERSION = 3  # 2: the per-replicate statistics are stored (rank_replicates); 3: basic intervals
SQL_FILES = ("seed_values_run", "seed_values_rollout", "seed_weights", "scores", "pairs",
             "spearman", "pairwise", "selection", "rank_stats", "seed_interval", "bootstrap",
             "signflip", "per_condition")
MAX_RESAMPLES = 1_000_000
THREADS = 1  # one thread: sums in a fixed order, bit-identical results run to run


@dataclass(frozen=True)
class RankOptions:
    """Statistic options; all of them are hashed into the rank artifact key."""

    compare: str | None = None  # metric B of the paired bootstrap / sign-flip test
    boot: int = 10_000  # bootstrap resamples of conditions
    perm: int = 10_000  # sign-flip resamples
    boot_seed: int = 0
    seed_bootstrap: int = 0  # seed-bootstrap replicates (0 = none)
    cvar_pct: int = 20

    def __post_init__(self) -> None:
        for name in ("boot", "perm"):
            v = getattr(self, name)
            if not 1 <= v <= MAX_RESAMPLES:
                raise WmbenchError(f"--{name} must be in 1..{MAX_RESAMPLES}, got {v}")
        if not 0 <= self.seed_bootstrap <= 100_000:
            raise WmbenchError(f"--seed-bootstrap must be in 0..100000, got {self.seed_bootstrap}")
        if not 1 <= self.cvar_pct <= 100:
            raise WmbenchError(f"CVaR percent must be in 1..100, got {self.cvar_pct}")
        if self.boot_seed < 0:
            raise WmbenchError(f"--boot-seed must be >= 0, got {self.boot_seed}")


@dataclass(frozen=True)
class ScoreInput:
    """A score and the Parquet files that hold its per-seed rows."""

    metric: Metric
    files: tuple[str, ...]


@dataclass
class RankResult:
    summary: pa.Table  # one row per metric (the statistics, _lo/_hi, comparison columns)
    per_condition: pa.Table  # one row per (metric, condition)
    resamples: pa.Table | None  # the numpy resamples the SQL used (None without any)
    script: str  # the statements, parameters written in
    notes: list[str] = field(default_factory=list)
    # (metric, rep, statistics...) of every seed-bootstrap replicate (rep 0 = the data);
    # None without --seed-bootstrap. Paired differences between scores come from here.
    replicates: pa.Table | None = None


# ---------------------------------------------------------------------------- resamples
def bootstrap_indices(n_conditions: int, n_boot: int, boot_seed: int) -> np.ndarray:
    """(n_boot, C) condition indices drawn with replacement: default_rng(boot_seed)."""
    return np.random.default_rng(boot_seed).integers(0, n_conditions, size=(n_boot, n_conditions))


def signflip_signs(n_conditions: int, n_perm: int, boot_seed: int) -> np.ndarray:
    """(n_perm, C) signs +-1: default_rng([boot_seed, 1])."""
    rng = np.random.default_rng([boot_seed, 1])
    return rng.integers(0, 2, size=(n_perm, n_conditions)) * 2 - 1


def seed_resample_counts(n_conditions: int, n_seeds: int, n_reps: int,
                         boot_seed: int) -> np.ndarray:
    """(n_reps, C, S) times each seed is drawn when each condition's S seeds are
    resampled with replacement: default_rng([boot_seed, 2]).integers(0, S, (n_reps, C, S))."""
    return seed_resample_counts_from(np.random.default_rng([boot_seed, 2]), n_conditions,
                                     n_seeds, n_reps)


def _resample_tables(opts: RankOptions, n_conditions: int, n_seeds: int) -> dict[str, pa.Table]:
    i32 = pa.int32()
    out: dict[str, pa.Table] = {}
    if opts.compare:
        idx = bootstrap_indices(n_conditions, opts.boot, opts.boot_seed)
        out["boot_idx"] = pa.table({
            "rep": pa.array(np.repeat(np.arange(opts.boot), n_conditions), i32),
            "pos": pa.array(np.tile(np.arange(n_conditions), opts.boot), i32),
            "cond_idx": pa.array(idx.ravel(), i32)})
        sg = signflip_signs(n_conditions, opts.perm, opts.boot_seed)
        out["signs"] = pa.table({
            "rep": pa.array(np.repeat(np.arange(opts.perm), n_conditions), i32),
            "cond_idx": pa.array(np.tile(np.arange(n_conditions), opts.perm), i32),
            "sign": pa.array(sg.ravel(), i32)})
    if opts.seed_bootstrap:
        cnt = seed_resample_counts(n_conditions, n_seeds, opts.seed_bootstrap, opts.boot_seed)
        r, c, s = np.nonzero(cnt)
        out["seed_resamples"] = pa.table({
            "rep": pa.array(r + 1, i32), "cond_idx": pa.array(c, i32),
            "seed": pa.array(s, i32), "cnt": pa.array(cnt[r, c, s], i32)})
    else:
        out["seed_resamples"] = pa.table({k: pa.array([], i32)
                                          for k in ("rep", "cond_idx", "seed", "cnt")})
    return out


# Columns of the rank_resamples artifact: one long table for all three resample kinds.
_RESAMPLE_COLS = {"boot_idx": ("rep", "pos", "cond_idx"), "signs": ("rep", "cond_idx", "sign"),
                  "seed_resamples": ("rep", "cond_idx", "seed", "cnt")}
_RESAMPLE_LONG = {"pos": "pos", "cond_idx": "cond_idx", "seed": "seed",
                  "sign": "value", "cnt": "value"}


def _resamples_long(tables: dict[str, pa.Table]) -> pa.Table | None:
    parts = []
    for name, t in tables.items():
        if t.num_rows == 0:
            continue
        cols = {"resample": pa.array([name] * t.num_rows, pa.string()), "rep": t["rep"]}
        for c in ("pos", "cond_idx", "seed", "value"):
            src = next((k for k, v in _RESAMPLE_LONG.items() if v == c and k in t.column_names),
                       None)
            cols[c] = t[src] if src else pa.nulls(t.num_rows, pa.int32())
        parts.append(pa.table(cols))
    return pa.concat_tables(parts) if parts else None


# ---------------------------------------------------------------------------- script
_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def sql_literal(v) -> str:
    """A Python parameter value as a DuckDB literal (for the pasteable script)."""
    if v is None:
        return "NULL"
    if isinstance(v, bool):
        return "TRUE" if v else "FALSE"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        if math.isnan(v):
            return "'nan'::DOUBLE"
        if math.isinf(v):
            return "'inf'::DOUBLE" if v > 0 else "'-inf'::DOUBLE"
        return repr(float(v))
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    if isinstance(v, list | tuple):
        items = [sql_literal(x) for x in v]
        flat = "[" + ", ".join(items) + "]"
        if len(flat) <= 96:
            return flat
        lines, cur = [], ""
        for it in items:
            if cur and len(cur) + len(it) + 2 > 92:
                lines.append(cur + ",")
                cur = ""
            cur = f"{cur}, {it}" if cur else it
        lines.append(cur)
        return "[\n        " + "\n        ".join(lines) + "\n    ]"
    raise TypeError(f"cannot write {type(v).__name__} as SQL")


def inline_params(text: str, params: dict | None) -> str:
    """Replace $name by its literal outside -- comments."""
    params = params or {}
    out = []
    for line in text.splitlines():
        code, sep, comment = line.partition("--")

        def sub(m: re.Match) -> str:
            if m.group(1) not in params:
                raise WmbenchError(f"SQL parameter ${m.group(1)} is not bound")
            return sql_literal(params[m.group(1)])

        out.append(_PARAM.sub(sub, code) + sep + comment)
    return "\n".join(out)


def _body(name: str, params: dict | None) -> str:
    """A SQL file for the script: its first header line, then the query, parameters inlined."""
    lines = sql_text(name).strip().splitlines()
    i = 0
    while i < len(lines) and lines[i].lstrip().startswith("--"):
        i += 1
    first = lines[0] if lines and lines[0].startswith("--") else f"-- {name}.sql"
    return first + "\n" + inline_params("\n".join(lines[i:]), params).strip()


class _Session:
    """One DuckDB connection; each SQL file's result becomes a named table."""

    def __init__(self, resample_path: str | None):
        self.con = duckdb.connect(config={"threads": THREADS})
        self.tables: dict[str, pa.Table] = {}
        self.statements: list[str] = []
        self.resample_path = resample_path

    def run(self, table: str, name: str, params: dict | None = None) -> pa.Table:
        res = run_sql(name, params, self.con)
        self.put(table, res)
        self.statements.append(f"CREATE OR REPLACE TEMP TABLE {table} AS\n{_body(name, params)};")
        return res

    def put(self, table: str, res: pa.Table) -> None:
        self.tables[table] = res
        self.con.register(table, res)

    def join(self, table: str, other: str) -> pa.Table:
        """``table`` with the statistic column of ``other`` (metric, rep, <other>) added."""
        sql = (f"SELECT t.*, o.{other} FROM {table} t LEFT JOIN {other} o USING (metric, rep) "
               "ORDER BY list_position($metrics, t.metric), t.rep")
        metrics = list(dict.fromkeys(self.tables[table].column("metric").to_pylist()))
        res = sql_arrow(self.con, sql, {"metrics": metrics})
        self.con.unregister(table)
        self.put(table, res)
        self.statements.append(f"CREATE OR REPLACE TEMP TABLE {table} AS\n"
                               f"{inline_params(sql, {'metrics': metrics})};")
        return res

    def append(self, table: str, name: str, params: dict) -> None:
        res = run_sql(name, params, self.con)
        if table in self.tables:
            self.statements.append(f"INSERT INTO {table}\n{_body(name, params)};")
            self.con.unregister(table)
            res = pa.concat_tables([self.tables[table], res.cast(self.tables[table].schema)])
        else:
            self.statements.append(f"CREATE OR REPLACE TEMP TABLE {table} AS\n"
                                   f"{_body(name, params)};")
        self.put(table, res)

    def resample(self, table: str, data: pa.Table) -> None:
        self.put(table, data)
        cols = _RESAMPLE_COLS[table]
        if data.num_rows == 0:
            decl = ", ".join(f"{c} INTEGER" for c in cols)
            self.statements.append(f"CREATE OR REPLACE TEMP TABLE {table} ({decl});")
        elif self.resample_path is None:
            self.statements.append(f"-- {table} ({', '.join(cols)}): {data.num_rows} rows made "
                                   "with numpy in wmbench.stats.rank (not stored)")
        else:
            sel = ", ".join(f"{_RESAMPLE_LONG.get(c, c)} AS {c}" if _RESAMPLE_LONG.get(c, c) != c
                            else c for c in cols)
            self.statements.append(
                f"CREATE OR REPLACE TEMP TABLE {table} AS\nSELECT {sel}\n"
                f"FROM read_parquet({sql_literal(self.resample_path)})\n"
                f"WHERE resample = {sql_literal(table)};")

    def script(self, tail: Sequence[str]) -> str:
        head = ("-- wmbench rank: the statements that produced the table, in order; paste into\n"
                "-- `wmbench sql --unsafe --file -` (it reads the artifact files by path) or the\n"
                "-- duckdb CLI. Each SQL file is in wmbench/stats/sql/.")
        return "\n\n".join([head, *self.statements, *tail]) + "\n"


def sql_fingerprint() -> str:
    """Hash of the rank SQL files (part of the rank artifact key)."""
    h = hashlib.sha256()
    for name in SQL_FILES:
        h.update(name.encode() + b"\0" + sql_text(name).encode() + b"\0")
    for stat in statistics.extra():  # a registered statistic's own SQL (none by default)
        h.update(stat.name.encode() + b"\0" + sql_text(stat.sql).encode() + b"\0")
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------- compute
def compute_rank(metrics: Sequence[ScoreInput], target: ScoreInput, observers: Sequence[str],
                 conditions: Sequence[str], n_seeds: int, opts: RankOptions = RankOptions(),
                 extra: Sequence[ScoreInput] = (), resample_path: str | None = None) -> RankResult:
    """Ranking statistics of each offline score in ``metrics`` against ``target``.

    ``extra``: scores needed but not reported (the --compare metric when it is not
    in ``metrics``). Observers and conditions give the tie-break order (first
    wins) and the condition index of the resamples. Per-seed rows must use seeds
    0..n_seeds-1. Raises WmbenchError when a score and the target do not cover the
    same observer-condition pairs.
    """
    names = [s.metric.name for s in metrics]
    if not names:
        raise WmbenchError("no metric given")
    if len(set(names)) != len(names):
        raise WmbenchError("a metric is listed twice")
    by_name: dict[str, ScoreInput] = {}
    for s in [*metrics, target, *extra]:
        by_name.setdefault(s.metric.name, s)
    stat_names = list(dict.fromkeys([*names, *(e.metric.name for e in extra)]))
    if opts.compare and opts.compare not in by_name:
        raise WmbenchError(f"--compare {opts.compare}: its score was not loaded")
    observers, conditions = list(observers), list(conditions)
    C = len(conditions)

    ses = _Session(resample_path)
    for s in by_name.values():
        if not s.files:
            raise WmbenchError(f"metric {s.metric.name}: no input files")
        try:
            ses.append("seed_values", s.metric.sql_file,
                       s.metric.sql_params(list(s.files), observers, conditions))
        except WmbenchError as e:
            raise WmbenchError(f"metric {s.metric.name}: cannot read column {s.metric.column!r} "
                               f"from its {s.metric.source} artifacts ({e})") from None
    res = _resample_tables(opts, C, n_seeds)
    ses.resample("seed_resamples", res["seed_resamples"])
    ses.run("seed_weights", "seed_weights")
    ses.run("scores", "scores")
    pairs = ses.run("pairs", "pairs", {"metrics": stat_names, "target": target.metric.name})
    _check_coverage(pairs, stat_names, target.metric.name, observers, conditions)
    ses.run("rho", "spearman")
    ses.run("pairwise", "pairwise")
    ses.run("selection", "selection")
    stats = ses.run("rank_stats", "rank_stats", {"cvar_pct": opts.cvar_pct,
                                                 "metrics": stat_names})
    for extra_stat in statistics.extra():  # a registered statistic: its SQL, joined in
        ses.run(extra_stat.name, extra_stat.sql)
        stats = ses.join("rank_stats", extra_stat.name)
    interval = None
    if opts.seed_bootstrap:
        interval = ses.run("seed_interval", "seed_interval", {"compare": opts.compare})
    boot = flip = None
    if opts.compare:
        ses.resample("boot_idx", res["boot_idx"])
        ses.resample("signs", res["signs"])
        boot = ses.run("bootstrap", "bootstrap", {"compare": opts.compare})
        flip = ses.run("signflip", "signflip", {"compare": opts.compare})
    per_cond = ses.run("per_condition", "per_condition", {"metrics": stat_names})
    tail = ["SELECT * FROM rank_stats WHERE rep = 0;"]
    if interval is not None:
        tail.append("SELECT * FROM seed_interval ORDER BY metric, statistic;")
    if opts.compare:
        tail += ["SELECT * FROM bootstrap;", "SELECT * FROM signflip;"]
    tail.append("SELECT * FROM per_condition;")

    summary = _assemble(names, target.metric.name, n_seeds, stats, interval, boot, flip, opts)
    per_cond = per_cond.filter(pc.is_in(per_cond["metric"], pa.array(names)))
    notes = stored_notes(summary) + _seed_notes(pairs, target.metric.name, n_seeds)
    replicates = None
    if opts.seed_bootstrap:
        cols = ["metric", "rep", *statistics.names()]
        replicates = (stats.select(cols).filter(pc.is_in(stats["metric"], pa.array(names)))
                      .sort_by([("metric", "ascending"), ("rep", "ascending")]))
    return RankResult(summary, per_cond, _resamples_long(res), ses.script(tail), notes,
                      replicates)


def score_pairs(metrics: Sequence[ScoreInput], target: ScoreInput, observers: Sequence[str],
                conditions: Sequence[str]) -> tuple[list[dict], dict[str, float | None]]:
    """The numbers behind a rank table's pooled rho, for plots: per metric and
    (observer, condition) the offline score x beside the target score y (rows: metric,
    observer, condition, x, y), and each metric's pooled Spearman rho. The same SQL as
    ``compute_rank`` (seed_values, scores, pairs, spearman), no resampling."""
    names = [s.metric.name for s in metrics]
    ses = _Session(None)
    by_name: dict[str, ScoreInput] = {}
    for s in [*metrics, target]:
        by_name.setdefault(s.metric.name, s)
    for s in by_name.values():
        if not s.files:
            raise WmbenchError(f"metric {s.metric.name}: no input files")
        ses.append("seed_values", s.metric.sql_file,
                   s.metric.sql_params(list(s.files), list(observers), list(conditions)))
    ses.resample("seed_resamples", _resample_tables(RankOptions(), len(conditions), 1)[
        "seed_resamples"])
    ses.run("seed_weights", "seed_weights")
    ses.run("scores", "scores")
    pairs = ses.run("pairs", "pairs", {"metrics": names, "target": target.metric.name})
    _check_coverage(pairs, names, target.metric.name, list(observers), list(conditions))
    rho = {r["metric"]: _num(r["rho"]) for r in ses.run("rho", "spearman").to_pylist()
           if r["rep"] == 0 and r["condition"] is None}
    rows = sorted((r for r in pairs.to_pylist() if r["rep"] == 0),
                  key=lambda r: (names.index(r["metric"]), r["obs_idx"], r["cond_idx"]))
    return ([{k: r[k] for k in ("metric", "observer", "condition", "x", "y")} for r in rows],
            {m: rho.get(m) for m in names})


def _check_coverage(pairs: pa.Table, metrics: list[str], target: str, observers: list[str],
                    conditions: list[str]) -> None:
    rows = [r for r in pairs.to_pylist() if r["rep"] == 0]
    want = {(o, c) for o in observers for c in conditions}
    problems = []
    for m in metrics:
        have_x = {(r["observer"], r["condition"]) for r in rows
                  if r["metric"] == m and r["x"] is not None}
        have_y = {(r["observer"], r["condition"]) for r in rows
                  if r["metric"] == m and r["y"] is not None}
        for who, have in ((m, have_x), (target, have_y)):
            lack = sorted(want - have, key=lambda oc: (observers.index(oc[0]),
                                                       conditions.index(oc[1])))
            if lack:
                shown = ", ".join(f"{o}@{c}" for o, c in lack[:4])
                more = f" (+{len(lack) - 4} more)" if len(lack) > 4 else ""
                problems.append(f"{who} has no value for {shown}{more}")
    problems = list(dict.fromkeys(problems))
    if problems:
        raise WmbenchError("offline scores and target do not cover the same observer-condition "
                           "pairs: " + "; ".join(problems) + ". Fix the inputs or narrow "
                           "--observers/--conditions; nothing is dropped silently")


def _assemble(names, target, n_seeds, stats, interval, boot, flip, opts) -> pa.Table:
    base = {r["metric"]: r for r in stats.to_pylist() if r["rep"] == 0}
    iv = {(r["metric"], r["statistic"]): r for r in interval.to_pylist()} if interval else {}
    bt = {r["metric"]: r for r in boot.to_pylist()} if boot is not None else {}
    fl = {r["metric"]: r for r in flip.to_pylist()} if flip is not None else {}
    rows = []
    for m in names:
        b = base[m]
        row = {"metric": m, "target": target, "n_observers": b["n_observers"],
               "n_conditions": b["n_conditions"], "n_seeds": n_seeds}
        for s in statistics.names():
            row[s] = _int(b[s]) if s == "top1_failures" else _num(b[s])
            if opts.seed_bootstrap:
                row[f"{s}_lo"] = _num(iv.get((m, s), {}).get("lo"))
                row[f"{s}_hi"] = _num(iv.get((m, s), {}).get("hi"))
        row |= {"n_rho_cond": b["n_rho_cond"], "n_pairs": _int(b["n_pairs"]),
                "cvar_k": _int(b["cvar_k"]), "n_choice_tied": b["n_choice_tied"]}
        if opts.compare:
            row["compare"] = opts.compare
            bm, fm = bt.get(m, {}), fl.get(m, {})
            row |= {"diff_regret_mean": _num(bm.get("diff_regret_mean")),
                    "diff_lo": _num(bm.get("diff_lo")), "diff_hi": _num(bm.get("diff_hi")),
                    "n_boot": bm.get("n_boot"), "p_signflip": _num(fm.get("p_signflip")),
                    "n_perm": fm.get("n_perm")}
            if opts.seed_bootstrap:
                row["diff_regret_mean_seed_lo"] = _num(iv.get((m, "diff_regret_mean"), {})
                                                       .get("lo"))
                row["diff_regret_mean_seed_hi"] = _num(iv.get((m, "diff_regret_mean"), {})
                                                       .get("hi"))
        row["seed_bootstrap"] = opts.seed_bootstrap
        rows.append(row)
    return pa.Table.from_pylist(rows)


def _num(v):
    return None if v is None else float(v)


def _int(v):
    return None if v is None else int(v)


def _seed_notes(pairs: pa.Table, target: str, n_seeds: int) -> list[str]:
    short: dict[str, int] = {}
    seen = set()
    for r in pairs.to_pylist():
        if r["rep"] != 0:
            continue
        for name, n in ((r["metric"], r["n_seeds_x"]), (target, r["n_seeds_y"])):
            key = (name, r["observer"], r["condition"])
            if n is not None and n < n_seeds and key not in seen:
                seen.add(key)
                short[name] = short.get(name, 0) + 1
    return [f"{m}: {k} (observer, condition) score(s) use fewer than {n_seeds} seeds "
            "(non-finite per-seed values are left out)" for m, k in short.items()]


def stored_notes(summary: pa.Table) -> list[str]:
    """The notes a rank summary's own rows give (ties, undefined per-condition rho)."""
    notes = []
    for r in summary.to_pylist():
        if r["n_choice_tied"]:
            notes.append(f"{r['metric']}: {r['n_choice_tied']} condition(s) with a tie for the "
                         "best offline score (the earliest listed observer is chosen)")
        if r["n_rho_cond"] < r["n_conditions"]:
            notes.append(f"{r['metric']}: per-condition rho undefined in "
                         f"{r['n_conditions'] - r['n_rho_cond']} condition(s) (a constant score); "
                         "left out of the median and min")
    return notes


def options_identity(opts: RankOptions) -> dict:
    return {**asdict(opts), "version": VERSION, "sql": sql_fingerprint()}




def condition_scores(metric: Metric, files: Sequence[str], observers: Sequence[str],
                     conditions: Sequence[str], n_seeds: int
                     ) -> dict[tuple[str, str], tuple[float, int]]:
    """(observer, condition) -> (score, seeds in it) of ``metric`` over its artifacts'
    ``files``: the rank SQL's seed_values -> seed_weights -> scores, so a score here is
    exactly the score ``wmbench rank`` ranks by."""
    ses = _Session(None)
    try:
        ses.append("seed_values", metric.sql_file, metric.sql_params(
            list(files), list(observers), list(conditions)))
    except WmbenchError as e:
        raise WmbenchError(f"metric {metric.name}: cannot read column {metric.column!r} from "
                           f"its {metric.source} artifacts ({e})") from None
    ses.resample("seed_resamples", _resample_tables(RankOptions(), len(conditions), n_seeds)[
        "seed_resamples"])
    ses.run("seed_weights", "seed_weights")
    scores = ses.run("scores", "scores")
    return {(r["observer"], r["condition"]): (r["score"], int(r["n_seeds"] or 0))
            for r in scores.to_pylist() if r["rep"] == 0}
