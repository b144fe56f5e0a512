"""Conditions file: the study's 24 + nominal + compound, groups, canonical names."""

import pytest

from wmbench.config import load_conditions, parse_int_list
from wmbench.errors import WmbenchError


def test_sweep24_and_named_conditions():
    tab = load_conditions()
    s24 = tab.resolve("sweep24")
    assert len(s24) == 24
    names = [c.name for c in s24]
    assert names[:6] == [f"dropout_len={v}" for v in (4, 10, 16, 22, 28, 34)]
    assert "sig_r=0.3" in names and "gyro_bias=0" in names and "n_landmarks=8" in names
    sr = {c.name: c for c in s24}["sig_r=0.3"]
    assert sr.sig_b == pytest.approx(0.15) and sr.dropout_len == 14  # nominal elsewhere
    comp = tab.conditions["compound"]
    assert (comp.slip, comp.gyro_bias, comp.sig_r, comp.sig_b, comp.dropout_len,
            comp.n_landmarks) == (0.85, 0.18, 0.35, 0.18, 26, 3)
    assert [c.name for c in tab.resolve("seedcheck")] == [
        "nominal", "dropout_len=34", "sig_r=0.5", "n_landmarks=2", "gyro_bias=0.25"]


def test_resolve_dedupes_keeps_order_and_canonicalizes():
    tab = load_conditions()
    got = [c.name for c in tab.resolve("compound, sig_r=0.30,nominal,compound,gyro_bias=0.0")]
    assert got == ["compound", "sig_r=0.3", "nominal", "gyro_bias=0"]
    assert len(tab.resolve("sweep24,nominal,compound")) == 26


def test_unknown_names_list_choices():
    with pytest.raises(WmbenchError, match="unknown condition or group 'sig_r=0.33'.*sweep24"):
        load_conditions().resolve("sig_r=0.33")
    with pytest.raises(WmbenchError, match="no conditions"):
        load_conditions().resolve(" , ")


def test_parse_int_list():
    assert parse_int_list("5, 20,80", "--H") == [5, 20, 80]
    with pytest.raises(WmbenchError, match="expected whole numbers, got 'x'"):
        parse_int_list("5,x", "--H")
    with pytest.raises(WmbenchError, match="0 is out of range"):
        parse_int_list("0", "--k", lo=1)
