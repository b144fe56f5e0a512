"""The Gymnasium environment's tests need the ``gym`` extra; a tiny trained zoo for the
learned observer (as tests/learned/conftest.py: 40-step trajectories, 2 epochs)."""

import pytest

TINY = """
schema = 1
[defaults]
curriculum = "tiny"
epochs = 2
batch = 4
steps = 40
[curriculum.tiny]
suffix = ""
train = 8
val = 4
[model.ssm_dr]
arch = "ssm"
anchor = "dr"
"""


@pytest.fixture(scope="session")
def tiny_trained(tmp_path_factory):
    """(models file, store) with the tiny ssm_dr trained."""
    from wmbench import api
    from wmbench.learned.zoo import load_zoo
    from wmbench.store import Store

    p = tmp_path_factory.mktemp("gymzoo") / "models.toml"
    p.write_text(TINY)
    store = Store(tmp_path_factory.mktemp("gymstore"))
    api.train(load_zoo(p).resolve("ssm_dr"), store=store)
    return p, store
