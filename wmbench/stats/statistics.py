"""The ranking statistics, each once: name, direction, display label and digits, the SQL
that computes it and its numpy mirror.

``STATISTICS`` (display order), ``HIGHER_IS_BETTER``, the fields of the numpy
``Agreement`` and of a leaderboard row (``wmbench.stats.proxies.ScoreSummary``), the
columns of every table (``rank``, ``proxies``, the report) and the labels of every
figure derive from this table; the seed-interval SQL lists the statistics from it
(``interval_columns``). A statistic that is not wmbench's own is added with
:func:`register_statistic`: its SQL file (wmbench/stats/sql/ or a path) computes
``(metric, rep, <name>)`` from the rank pipeline's tables (``pairs``, ``rho``,
``pairwise``, ``selection``; docs/statistics.md), and its numpy mirror computes the same
from the :class:`Parts` (the pieces ``wmbench.stats.agreement`` computes).
docs/architecture.md, "Adding a statistic", walks through one (Kendall's tau).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

FAMILIES = ("rank", "top1", "regret")  # rank agreement, top-1 selection, selection regret


@dataclass(frozen=True)
class Parts:
    """What the statistics are made of (``wmbench.stats.agreement.agreement``), for offline
    scores x against target y, both (..., O, C) broadcast: the built-in statistics (each
    of the leading shape) and the pieces a new statistic's mirror may need.
    ``per_cond_rho`` (..., C); ``regret``, ``top1_ok``, ``chosen`` (..., C): the
    selection per condition."""

    x: np.ndarray
    y: np.ndarray
    rho: np.ndarray
    rho_cond_median: np.ndarray
    rho_cond_min: np.ndarray
    pairwise_acc: np.ndarray
    top1_failures: np.ndarray
    top1_acc: np.ndarray
    regret_mean: np.ndarray
    regret_median: np.ndarray
    regret_max: np.ndarray
    regret_cvar: np.ndarray
    per_cond_rho: np.ndarray
    regret: np.ndarray
    top1_ok: np.ndarray
    chosen: np.ndarray


@dataclass(frozen=True)
class Statistic:
    """One ranking statistic of an offline score against the closed-loop target.

    ``label``: a table header (``\\n`` where it may break); ``axis``: a figure's axis
    label; ``digits``: decimals shown (0: a count); ``family``: rank agreement, top-1
    selection or selection regret (tables and the interval SQL group by it);
    ``leaderboard``: a column of the proxy leaderboard's table; ``sql``: None for the
    statistics ``rank_stats.sql`` computes, else the SQL file that computes this one;
    ``mirror(parts)``: the numpy statistic over the leading axes of ``parts``."""

    name: str
    higher_is_better: bool
    label: str
    axis: str
    digits: int
    family: str
    mirror: Callable[[Parts], np.ndarray]
    description: str
    leaderboard: bool = False
    sql: str | None = None
    # the statistic's range, to which its interval is clipped (a basic interval can
    # reach past it): a number, a column of rank_stats (``n_conditions``), or None
    lower: float | str | None = None
    upper: float | str | None = None

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"statistic {self.name!r}: family must be one of {FAMILIES}")
        if not self.name.isidentifier():
            raise ValueError(f"statistic {self.name!r}: the name must be an identifier")

    @property
    def better(self) -> str:
        """'higher' or 'lower': the direction in which it favours an offline score."""
        return "higher" if self.higher_is_better else "lower"

    @property
    def is_count(self) -> bool:
        return self.digits == 0

    def bounds(self, n_conditions: int) -> tuple[float | None, float | None]:
        """(lower, upper) as numbers for C = ``n_conditions`` conditions (None: unbounded)."""
        def num(b):
            return float(n_conditions) if b == "n_conditions" else None if b is None else \
                float(b)
        return num(self.lower), num(self.upper)

    def fmt(self, v: float | None) -> str:
        """The value as tables show it ('-' for none)."""
        if v is None or v != v:
            return "-"
        return f"{v:g}" if self.is_count else f"{v:.{self.digits}f}"

    def fmt_bounds(self, lo: float | None, hi: float | None) -> tuple[str, str]:
        """An interval's bounds as tables show them. A count's bounds are whole counts,
        rounded outward (a resampled quantile such as 6.975 is shown as 6, the upper 10.2
        as 11), so the interval shown contains the one computed."""
        if lo is None or hi is None or lo != lo or hi != hi:
            return "-", "-"
        if self.is_count:
            import math

            return f"{math.floor(lo + 1e-9):d}", f"{math.ceil(hi - 1e-9):d}"
        return f"{lo:.{self.digits}f}", f"{hi:.{self.digits}f}"


def _p(name: str) -> Callable[[Parts], np.ndarray]:
    def mirror(parts: Parts) -> np.ndarray:
        return getattr(parts, name)

    mirror.__name__ = f"parts_{name}"
    return mirror


TABLE: dict[str, Statistic] = {s.name: s for s in [
    Statistic("rho", True, "ρ", "Spearman ρ (pooled)", 3, "rank", _p("rho"),
              "pooled Spearman rho over every (observer, condition) pair", leaderboard=True,
              lower=-1.0, upper=1.0),
    Statistic("rho_cond_median", True, "ρ cond\nmedian", "median per-condition ρ", 3, "rank",
              _p("rho_cond_median"), "median of the per-condition Spearman rho", lower=-1.0,
              upper=1.0),
    Statistic("rho_cond_min", True, "ρ cond\nmin", "min per-condition ρ", 3, "rank",
              _p("rho_cond_min"), "minimum of the per-condition Spearman rho", lower=-1.0,
              upper=1.0),
    Statistic("pairwise_acc", True, "pairwise\nacc", "pairwise accuracy", 3, "rank",
              _p("pairwise_acc"), "share of within-condition observer pairs ordered as "
              "closed loop orders them", leaderboard=True, lower=0.0, upper=1.0),
    Statistic("top1_failures", False, "top-1\nfail", "top-1 failures", 0, "top1",
              _p("top1_failures"), "conditions where the offline pick is not a closed-loop "
              "best", leaderboard=True, lower=0.0, upper="n_conditions"),
    Statistic("top1_acc", True, "top-1\nacc", "top-1 accuracy", 3, "top1", _p("top1_acc"),
              "share of conditions where the offline pick is a closed-loop best", lower=0.0,
              upper=1.0),
    Statistic("regret_mean", False, "regret\nmean", "mean regret", 4, "regret",
              _p("regret_mean"), "mean over conditions of the pick's closed-loop excess",
              leaderboard=True, lower=0.0),
    Statistic("regret_median", False, "regret\nmedian", "median regret", 4, "regret",
              _p("regret_median"), "median over conditions of the selection regret", lower=0.0),
    Statistic("regret_max", False, "regret\nmax", "max regret", 4, "regret",
              _p("regret_max"), "worst condition's selection regret", lower=0.0),
    Statistic("regret_cvar", False, "CVaR\nregret", "CVaR-20% regret", 4, "regret",
              _p("regret_cvar"), "mean regret of the worst 20% of conditions",
              leaderboard=True, lower=0.0),
]}
BUILTIN = tuple(TABLE)  # the statistics rank_stats.sql computes, in display order


def names() -> tuple[str, ...]:
    """Every statistic, in display order (wmbench's, then registered ones)."""
    return tuple(TABLE)


def get(name: str) -> Statistic:
    try:
        return TABLE[name]
    except KeyError:
        raise ValueError(f"unknown statistic {name!r}; known: {', '.join(TABLE)}") from None


def higher_is_better() -> frozenset[str]:
    return frozenset(n for n, s in TABLE.items() if s.higher_is_better)


def extra() -> tuple[Statistic, ...]:
    """Registered statistics (with their own SQL), in order."""
    return tuple(s for s in TABLE.values() if s.sql is not None)


def register_statistic(stat: Statistic) -> None:
    """Add a statistic to every rank table, leaderboard and interval (a plug-in's, a
    test's). It needs its own SQL file (``sql``)."""
    if stat.name in TABLE:
        raise ValueError(f"statistic {stat.name!r} exists already")
    if stat.sql is None:
        raise ValueError(f"statistic {stat.name!r}: a registered statistic names its SQL file")
    TABLE[stat.name] = stat


def unregister_statistic(name: str) -> None:
    """Remove a registered statistic (tests); wmbench's own stay."""
    if name in TABLE and name not in BUILTIN:
        del TABLE[name]


def interval_columns(indent: str = "           ") -> str:
    """The statistic columns of seed_interval.sql's replicates, one line per family (a
    count cast to DOUBLE so that every value unpivots into one column)."""
    lines = []
    for fam in FAMILIES:
        cols = [f"{s.name}::DOUBLE AS {s.name}" if s.is_count else s.name
                for s in TABLE.values() if s.family == fam]
        if cols:
            lines.append(", ".join(cols))
    return (",\n" + indent).join(lines)


def _bound_sql(b: float | str | None) -> str:
    if b is None:
        return "NULL::DOUBLE"
    if isinstance(b, str):
        if not b.isidentifier():
            raise ValueError(f"a statistic's bound must be a number or a column, got {b!r}")
        return f"{b}::DOUBLE"
    return f"{float(b)!r}"


def bounds_rows(indent: str = "    ") -> str:
    """seed_interval.sql's ``{{bounds}}``: one row (metric, statistic, lower, upper) per
    metric and statistic, from rank_stats' rep 0 (a bound may be one of its columns)."""
    rows = [f"SELECT metric, '{s.name}' AS statistic, {_bound_sql(s.lower)} AS lower, "
            f"{_bound_sql(s.upper)} AS upper FROM rank_stats WHERE rep = 0"
            for s in TABLE.values()]
    return ("\n" + indent + "UNION ALL ").join(rows)
