
import os

import pytest

# pytest-xdist's workers (make test runs two) start with COLUMNS=80 and LINES=24 in their
# environment; the CLI takes COLUMNS as the width of a piped console (wmbench.cli.common),
# so a worker would print 80-column tables where a serial run prints 160. Tests that want
# a width set it themselves.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _name in ("COLUMNS", "LINES"):
        os.environ.pop(_name, None)


@pytest.fixture(autouse=True)
def _isolated_store(tmp_path, monkeypatch):
    """Tests never touch ./artifacts: the default store is a temp dir."""
    monkeypatch.setenv("WMBENCH_STORE", str(tmp_path / "store"))
    yield
