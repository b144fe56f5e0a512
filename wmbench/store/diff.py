"""What differs between two stores (``wmbench diff``): artifacts and summary numbers.

Like ``dvc metrics diff``: an artifact is matched across the stores by its key (same
unit, same code and inputs) or, when its key is in one store only, by its slot (what a
user would call the same unit: kind, names, settings; e.g. a run after a version bump).
For a matched pair whose bytes differ, each table is summarised the same way on both
sides and the numbers compared: rows grouped by their identity columns (``IDENTITY``:
observer, condition, metric, ...), every numeric column averaged over what is left (the
seeds, and the steps of a per-step table); a table with a horizon keeps only the rows at
the horizon (a rollout's pos@H). Everything is read through the store's verified reads;
nothing is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from wmbench.errors import WmbenchError
from wmbench.store.store import Store, Verified

# the columns that name a row of a tidy table (a group of the summary)
IDENTITY = ("observer", "condition", "metric", "target", "score", "mode", "k_label",
            "model", "curriculum", "shape", "error")
# numeric columns that index rows rather than measure anything
INDEX = frozenset({"seed", "step", "h", "cond_idx", "rep", "epoch"})


@dataclass(frozen=True)
class DiffArtifact:
    """One artifact of one store."""

    kind: str
    key: str
    label: str
    slot: str


@dataclass(frozen=True)
class NumberChange:
    """One summary number that differs: ``where`` names its row (``observer=ekf, ...``)."""

    where: str
    number: str
    a: float | None
    b: float | None

    @property
    def delta(self) -> float | None:
        if self.a is None or self.b is None:
            return None
        return self.b - self.a


@dataclass(frozen=True)
class ChangedArtifact:
    """A unit in both stores whose bytes differ (same key, or same slot, other key)."""

    kind: str
    label: str
    key_a: str
    key_b: str
    numbers: tuple[NumberChange, ...]
    rows_only_a: tuple[str, ...] = ()
    rows_only_b: tuple[str, ...] = ()


@dataclass(frozen=True)
class StoreDiff:
    store_a: Path
    store_b: Path
    only_a: tuple[DiffArtifact, ...]
    only_b: tuple[DiffArtifact, ...]
    changed: tuple[ChangedArtifact, ...]
    same: int
    damaged_a: tuple[str, ...] = field(default=())
    damaged_b: tuple[str, ...] = field(default=())

    @property
    def empty(self) -> bool:
        return not (self.only_a or self.only_b or self.changed)


def open_store(root: str | Path, which: str) -> Store:
    """The store at ``root``; WmbenchError when it is missing or is not a store."""
    path = Path(root)
    if not str(root).strip():
        raise WmbenchError(f"{which}: the store path is empty")
    if not path.exists():
        raise WmbenchError(f"{which}: no store at {path} (no such folder)")
    if not path.is_dir():
        raise WmbenchError(f"{which}: {path} is not a folder")
    store = Store(path)
    try:
        store.require_store()
    except WmbenchError:
        raise WmbenchError(f"{which}: {path} is not a wmbench store (no artifact, no "
                           ".verified, no .quarantine)") from None
    return store


def _entry(v: Verified) -> DiffArtifact:
    m = v.manifest
    return DiffArtifact(v.ref.kind, v.ref.key, str(m.get("label") or ""),
                        str(m.get("slot") or ""))


def _number(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None if v is None else float(v)
    f = float(v)
    return f if math.isfinite(f) else None


def summarize(table: pa.Table) -> dict[str, dict[str, float | None]]:
    """``where`` -> {numeric column: mean}: the table's rows grouped by its IDENTITY
    columns, numbers averaged over the rest (rows at the horizon only, when it has one)."""
    names = table.column_names
    if "h" in names and "horizon" in names:
        table = table.filter(pc.equal(table["h"], table["horizon"]))
    keys = [c for c in IDENTITY if c in names]
    nums = [f.name for f in table.schema if f.name not in INDEX and f.name not in keys
            and (pa.types.is_integer(f.type) or pa.types.is_floating(f.type)
                 or pa.types.is_boolean(f.type))]
    if not nums:
        return {}
    cast = [pc.cast(table[c], pa.float64()) for c in nums]
    work = pa.table([*(table[k] for k in keys), *cast], names=[*keys, *nums])
    if keys:
        agg = work.group_by(keys).aggregate([(c, "mean") for c in nums])
    else:
        agg = pa.table({f"{c}_mean": [pc.mean(work[c]).as_py()] for c in nums})
    out: dict[str, dict[str, float | None]] = {}
    for row in agg.to_pylist():
        where = ", ".join(f"{k}={row[k]}" for k in keys) or "all rows"
        out[where] = {c: _number(row[f"{c}_mean"]) for c in nums}
    return dict(sorted(out.items()))


def _differs(a: float | None, b: float | None, tol: float) -> bool:
    if a is None or b is None:
        return (a is None) != (b is None)
    return abs(a - b) > tol


def compare_tables(ta: pa.Table, tb: pa.Table, tol: float = 0.0
                   ) -> tuple[tuple[NumberChange, ...], tuple[str, ...], tuple[str, ...]]:
    """(numbers that differ by more than ``tol``, rows only in a, rows only in b)."""
    sa, sb = summarize(ta), summarize(tb)
    changes = []
    for where in sa.keys() & sb.keys():
        for col in sa[where].keys() & sb[where].keys():
            a, b = sa[where][col], sb[where][col]
            if _differs(a, b, tol):
                changes.append(NumberChange(where, col, a, b))
    changes.sort(key=lambda c: (c.where, c.number))
    return (tuple(changes), tuple(sorted(sa.keys() - sb.keys())),
            tuple(sorted(sb.keys() - sa.keys())))


def diff(store_a: Store, store_b: Store, tolerance: float = 0.0) -> StoreDiff:
    """Every artifact in one store and not the other, and the summary numbers of the
    units in both whose bytes differ (see the module's docstring)."""
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise WmbenchError(f"the tolerance must be a number >= 0, got {tolerance}")
    scan_a, scan_b = store_a.scan(), store_b.scan()
    by_a = {(v.ref.kind, v.ref.key): v for v in scan_a.artifacts}
    by_b = {(v.ref.kind, v.ref.key): v for v in scan_b.artifacts}
    pairs: list[tuple[Verified, Verified]] = [(by_a[k], by_b[k]) for k in sorted(by_a)
                                              if k in by_b]
    left_a = [by_a[k] for k in sorted(by_a) if k not in by_b]
    left_b = [by_b[k] for k in sorted(by_b) if k not in by_a]

    def slots(vs: list[Verified]) -> dict[tuple[str, str], list[Verified]]:
        out: dict[tuple[str, str], list[Verified]] = {}
        for v in vs:
            if v.manifest.get("slot"):
                out.setdefault((v.ref.kind, str(v.manifest["slot"])), []).append(v)
        return out

    slot_a, slot_b = slots(left_a), slots(left_b)
    moved = [(slot_a[s][0], slot_b[s][0]) for s in sorted(slot_a.keys() & slot_b.keys())
             if len(slot_a[s]) == 1 and len(slot_b[s]) == 1]
    paired_a = {id(a) for a, _ in moved}
    paired_b = {id(b) for _, b in moved}
    changed, same = [], 0
    for va, vb in [*pairs, *moved]:
        if va.ref.key == vb.ref.key and va.manifest.get("sha256") == vb.manifest.get("sha256"):
            same += 1
            continue
        ta = store_a.read(va.ref.kind, va.ref.key)
        tb = store_b.read(vb.ref.kind, vb.ref.key)
        numbers, only_a, only_b = compare_tables(ta, tb, tolerance)
        changed.append(ChangedArtifact(va.ref.kind, str(va.manifest.get("label") or ""),
                                       va.ref.key, vb.ref.key, numbers, only_a, only_b))
    changed.sort(key=lambda c: (c.kind, c.label, c.key_a))
    return StoreDiff(
        store_a.root, store_b.root,
        tuple(_entry(v) for v in left_a if id(v) not in paired_a),
        tuple(_entry(v) for v in left_b if id(v) not in paired_b),
        tuple(changed), same,
        tuple(f"{p.name}: {p.reason}" for p in scan_a.problems),
        tuple(f"{p.name}: {p.reason}" for p in scan_b.problems))
