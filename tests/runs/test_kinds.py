"""The KINDS table: the one list of kinds, and what derives from it."""

from wmbench.runs.kinds import KINDS, computable_for, kinds_in, main_of, table_names
from wmbench.store.contract import contract_fn
from wmbench.store.store import contracts


def test_every_table_of_a_kind_has_a_contract():
    contracts()  # the built-in contracts load on first use
    missing = [t for t in table_names() if contract_fn(t) is None]
    assert missing == [], "a kind's table the store cannot check (add its Contract)"
    for t in table_names():
        key_kind, _ = contract_fn(t)
        assert key_kind == main_of()[t]  # a companion shares its unit's key


def test_tables_and_stages_come_from_the_table():
    names = table_names()
    assert len(names) == len(set(names))
    for k in KINDS.values():
        assert k.tables[-1] == k.name
    assert set(kinds_in("models")) == {"dataset", "checkpoint", "policy"}
    assert "rank" not in kinds_in("evaluation") and "rank" in kinds_in("statistics")
    assert set(kinds_in("evaluation", scores_only=True)) == {"trajectories", "replay",
                                                             "closedloop", "rollout"}
    assert computable_for("replay") == ("replay", "trajectories")
    assert computable_for("closedloop") == ("closedloop",)  # a checkpoint is a model's
