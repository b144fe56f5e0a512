"""The one planner: for every unit a command needs, cached, missing, stale or damaged, and why.

``plan(store, targets)`` walks the units a request names and, for every unit
that must be computed, the upstream units it needs (a cached unit's upstream is
never needed again). Each unit gets a ``Step``:

* ``cached``: its artifact (and companions) exist and verify;
* ``missing``: no artifact with its key; ``reason`` says whether nothing like it
  was ever made (``absent``) or an artifact of the same *slot* exists with another
  key (``stale: code changed``, ``weights changed``, ``settings changed (...)``,
  ``upstream changed``, ``wmbench changed``), DVC ``status`` style;
* ``damaged``: present but failing verification (recomputed, saying so);
* ``forced``: present, recomputed because of ``--force``;
* ``blocked``: needs a unit this command may not compute (a learned model's
  checkpoint: ``wmbench train --model NAME`` first).

Learned observers' weights are bound here: a unit of a learned observer hashes
the tensor hash of its checkpoint, read from the checkpoint's manifest, so a
retrained model changes every downstream key. Every command, ``--dry-run``,
``rank --compute``, the report's "missing -> run this" and the study ask this
module; ``wmbench.runs.execute`` computes what a plan says is to do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from wmbench.errors import WmbenchError

TODO = ("missing", "damaged", "forced")


@dataclass(frozen=True)
class Step:
    unit: Any
    status: str  # cached | missing | damaged | forced | blocked
    reason: str = ""
    level: int = 0  # dependency depth: a unit's upstream still to compute has a lower level

    @property
    def stale(self) -> bool:
        return self.status == "missing" and self.reason not in ("", "absent")

    @property
    def shown(self) -> str:
        """The status as ``--dry-run`` prints it."""
        if self.status == "missing" and self.stale:
            return "stale"
        return self.status


@dataclass
class Plan:
    steps: list[Step] = field(default_factory=list)
    store_hint: str = ""

    def by_key(self) -> dict[str, Step]:
        return {s.unit.key: s for s in self.steps}

    @property
    def todo(self) -> list[Step]:
        return [s for s in self.steps if s.status in TODO]

    @property
    def blocked(self) -> list[Step]:
        return [s for s in self.steps if s.status == "blocked"]

    def levels(self) -> list[list[Any]]:
        """Units to compute, grouped by dependency level (lowest first), each unit in the
        latest level its downstream allows: a level waits for the whole level before it,
        so a unit nothing downstream waits for (a closed loop beside the trajectories a
        replay needs) runs in the last level, with the most work to balance the workers."""
        todo = self.todo
        top = max((s.level for s in todo), default=0)
        keys = {s.unit.key for s in todo}
        slack: dict[str, int] = {}  # levels between a unit and its last todo dependant
        for s in sorted(todo, key=lambda s: -s.level):  # dependants (higher levels) first
            d = slack.setdefault(s.unit.key, 0)
            for up in s.unit.needs():
                if up.key in keys:
                    slack[up.key] = max(slack.get(up.key, 0), d + 1)
        out: dict[int, list] = {}
        for s in todo:
            out.setdefault(top - slack[s.unit.key], []).append(s.unit)
        return [out[k] for k in sorted(out)]

    def command(self, step: Step) -> str:
        cmd = step.unit.command()
        if self.store_hint and cmd.startswith("wmbench "):
            cmd = f"wmbench {self.store_hint}" + cmd[len("wmbench "):]
        return cmd

    def raise_blocked(self) -> None:
        """One line naming what must be made first (learned checkpoints), or repaired."""
        roots = [s for s in self.blocked if s.reason.startswith("needs")]
        if not roots:
            return
        damaged = [s for s in roots if s.reason.startswith("needs") and "damaged" in s.reason]
        if damaged:
            s = damaged[0]
            raise WmbenchError(f"artifact {s.unit.kind}/{s.unit.key} ({s.unit.label}) is "
                               f"damaged ({s.reason.split(': ', 1)[-1]}); rebuild it with "
                               f"`{self.command(s)} --force`")
        names = list(dict.fromkeys(s.unit.label for s in roots))
        more = f" (and {len(names) - 1} more)" if len(names) > 1 else ""
        raise WmbenchError(
            f"no checkpoint for {names[0]}{more} in the store; run `{self.command(roots[0])}`"
            + (f" for each, or `wmbench {self.store_hint}train --zoo paper` for the paper's "
               "models" if len(names) > 1 else ""))


# ---------------------------------------------------------------------------- binding
def _weights(store, ckpt) -> str | None:
    """The tensor hash of a stored checkpoint, None when it is absent."""
    if not (store.exists("checkpoint", ckpt.key) and store.exists("train_history", ckpt.key)):
        return None
    man = store.manifest("checkpoint", ckpt.key)
    w = man.get("weights_sha256")
    if not isinstance(w, str):
        raise WmbenchError(f"artifact checkpoint/{ckpt.key} ({ckpt.label}) has no weights hash "
                           f"(written by an older wmbench); retrain with `{ckpt.command()} "
                           "--force`")
    return w


def bind(store, unit, weights: dict[str, str | None] | None = None):
    """``unit`` with its learned observer's weights hash bound (unchanged if none).
    ``weights``: checkpoint key -> weights hash already read (filled in here)."""
    spec = getattr(unit, "observer", None)
    if spec is None or spec.model is None or spec.weights is not None:
        return unit
    from wmbench.runs.kinds.learned import CheckpointUnit

    ckpt = CheckpointUnit(spec.model)
    if weights is None:
        w = _weights(store, ckpt)
    elif ckpt.key in weights:
        w = weights[ckpt.key]
    else:
        w = weights[ckpt.key] = _weights(store, ckpt)
    return unit if w is None else dataclasses.replace(unit, observer=spec.with_weights(w))


def bind_all(store, units: Iterable) -> list:
    weights: dict[str, str | None] = {}  # each checkpoint's manifest read once
    return [bind(store, u, weights) for u in units]


# ---------------------------------------------------------------------------- status
class _Slots:
    """Manifests of the store by kind and slot, read once per kind and only when a unit
    of that kind is missing (an artifact of the same slot has the same kind)."""

    def __init__(self, store):
        self.store = store
        self._index: dict[str, dict[str, list[dict]]] = {}

    def get(self, kind: str, slot: str) -> list[dict]:
        if kind not in self._index:
            idx = self._index[kind] = {}
            for m in self.store.list(kind, verify=False):  # manifests only: cheap
                s = m.get("slot")
                if isinstance(s, str):
                    idx.setdefault(s, []).append(m)
        return self._index[kind].get(slot, [])


def why_stale(old: dict, unit) -> str:
    """Why ``unit`` differs from an artifact ``old`` (manifest) of the same slot."""
    oc, nc = old.get("config") or {}, unit.config
    ob_o, ob_n = oc.get("observer"), nc.get("observer")
    if isinstance(ob_o, dict) and isinstance(ob_n, dict):
        if ob_o.get("version") != ob_n.get("version") or ob_o.get("entry") != ob_n.get("entry"):
            return "code changed"
        if ob_o.get("weights") != ob_n.get("weights"):
            return "weights changed"
        if ob_o.get("kwargs") != ob_n.get("kwargs"):
            return "settings changed (observer arguments)"
    if oc.get("version") != nc.get("version") or oc.get("protocol") != nc.get("protocol"):
        return "wmbench changed (computation version)"
    changed = sorted(k for k in set(oc) | set(nc) if k != "observer" and oc.get(k) != nc.get(k))
    if changed:
        return f"settings changed ({', '.join(changed)})"
    if (old.get("inputs") or {}) != unit.inputs:
        ups = sorted(k for k in set(old.get("inputs") or {}) | set(unit.inputs)
                     if (old.get("inputs") or {}).get(k) != unit.inputs.get(k))
        return f"upstream changed ({', '.join(ups)})"
    return "wmbench changed (schema)"


def _verify(store, kind: str, key: str) -> str | None:
    """None if the artifact verifies as the unit's (its config hashes to the unit's key and
    it keeps its kind's contract: wmbench.store.contract), else why not."""
    verify = getattr(store, "verify", None)
    if verify is not None:
        return verify(kind, key, require_contract=True)
    try:
        store.check(kind, key)
    except WmbenchError as e:
        return str(e)
    return None


def _status(store, unit, force: bool, slots: _Slots) -> tuple[str, str]:
    present = all(store.exists(k, unit.key) for k in unit.kinds)
    if present:
        for k in unit.kinds:
            why = _verify(store, k, unit.key)
            if why is not None:
                return "damaged", why
        return ("forced", "--force") if force else ("cached", "")
    same = [m for m in slots.get(unit.kind, unit.slot) if m.get("key") != unit.key]
    if same:
        newest = max(same, key=lambda m: str(m.get("created")))
        return "missing", why_stale(newest, unit)
    return "missing", "absent"


def plan(store, targets: Sequence, force: bool = False,
         computable: Iterable[str] | None = None, store_hint: str = "") -> Plan:
    """Status of every target and of the upstream units that computing them needs.

    ``force`` recomputes the targets (never their upstream); ``computable``: the
    artifact kinds this command may compute (others missing -> ``blocked``).
    """
    allowed = None if computable is None else set(computable)
    slots = _Slots(store)
    steps: dict[str, Step] = {}
    order: list[str] = []

    def visit(unit, is_target: bool) -> Step:
        unit = bind(store, unit)
        k = unit.key
        if k in steps:
            return steps[k]
        status, reason = _status(store, unit, force and is_target, slots)
        level = 0
        if status in TODO:
            if allowed is not None and unit.kind not in allowed:
                why = "damaged: " + reason if status == "damaged" else "missing"
                status, reason = "blocked", f"needs `{unit.command()}` ({why})"
            else:
                ups = [visit(up, False) for up in unit.needs()]
                # only upstream units still to compute order the levels: a unit whose
                # inputs are cached (a learned observer's checkpoint) runs in the first
                # level, in the same tasks as the analytic observers
                level = max([s.level + 1 for s in ups if s.status in TODO], default=0)
                if any(s.status == "blocked" for s in ups):
                    status, reason = "blocked", "an upstream unit is blocked"
        steps[k] = Step(unit, status, reason, level)
        order.append(k)
        return steps[k]

    for t in targets:
        visit(t, True)
    return Plan([steps[k] for k in order], store_hint)


def target_units(store, targets: Sequence) -> list:
    """The targets as the plan sees them (learned weights bound)."""
    return bind_all(store, targets)


def bind_specs(store, specs: Sequence) -> list:
    """Observer specs with their learned weights bound (each checkpoint's manifest read
    once): what a unit that names many observers' units (a rank table) is built from."""
    from wmbench.runs.kinds.learned import CheckpointUnit

    out, seen = [], {}
    for s in specs:
        if s.model is None or s.weights is not None:
            out.append(s)
            continue
        ck = CheckpointUnit(s.model).key
        if ck not in seen:
            seen[ck] = _weights(store, CheckpointUnit(s.model))
        out.append(s if seen[ck] is None else s.with_weights(seen[ck]))
    return out


# ---------------------------------------------------------------------------- ensure
class MissingInputs(WmbenchError):
    """Units a command needs are missing and it may not compute them. ``steps``: their
    plan steps; ``commands``: the fewest command lines that make them, from the units
    themselves (``UnitBase.cli``, merged by ``merge_commands``)."""

    def __init__(self, steps: list[Step], commands: list[str]):
        self.steps, self.commands = steps, commands
        by_kind: dict[str, int] = {}
        for s in steps:
            by_kind[s.unit.kind] = by_kind.get(s.unit.kind, 0) + 1
        self.what = "missing input artifacts (" + ", ".join(
            f"{n} {k}" for k, n in by_kind.items()) + " unit(s))"
        super().__init__(f"{self.what}; make them with: " + " ; ".join(commands))


def missing_inputs(pl: Plan) -> MissingInputs | None:
    """The units a plan is blocked on that a command could make (not a learned model's
    checkpoint: ``Plan.raise_blocked`` says to train it), as MissingInputs; None if none."""
    from wmbench.runs.base import merge_commands
    from wmbench.runs.kinds import KINDS

    roots = [s for s in pl.blocked if s.reason.startswith("needs")
             and KINDS[s.unit.kind].stage != "models" and "damaged" not in s.reason]
    if not roots:
        return None
    cmds = merge_commands([s.unit.cli() or s.unit.command() for s in roots], pl.store_hint)
    return MissingInputs(roots, cmds)
