from pathlib import Path

import pytest

HERE = Path(__file__).parent


@pytest.fixture(autouse=True)
def plugin_path(monkeypatch):
    """tests/controllers importable: ``plugin_ctrl:Tracker`` names the fixtures' classes."""
    monkeypatch.syspath_prepend(str(HERE))
