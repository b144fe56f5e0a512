"""docs/learned.md follows configs/models.toml: its settings, curricula and groups are a
block generated from the config (scripts/models_doc.py), and the prose outside the block
states no arithmetic or initialization of its own."""

import re
import subprocess
import sys
from pathlib import Path

from wmbench.learned.zoo import DOC_BEGIN, DOC_END, INIT_RULES, load_zoo, zoo_markdown

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "learned.md").read_text()


def test_the_generated_block_is_the_config_s():
    block = DOC[DOC.index(DOC_BEGIN):DOC.index(DOC_END) + len(DOC_END)]
    zoo = load_zoo(ROOT / "configs" / "models.toml")
    assert block == zoo_markdown(zoo, "configs/models.toml")
    d = zoo.defaults
    assert f"| arithmetic (`dtype`) | {d['dtype']}" in block
    assert INIT_RULES[d["init"]] in block
    for g in zoo.groups:
        assert f"| `{g}` | {len(zoo.resolve(g))} |" in block
    r = subprocess.run([sys.executable, "scripts/models_doc.py"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_prose_claims_no_dtype_or_init_of_its_own():
    outside = DOC[:DOC.index(DOC_BEGIN)] + DOC[DOC.index(DOC_END):]
    for rule in INIT_RULES.values():  # an initialization is only stated in the block
        assert rule not in outside
    assert "U(-1/sqrt(H)" not in outside and "N(0, 1/(H + F))" not in outside
    # "float32"/"float64" outside the block only where a measurement says which it was in
    for line in outside.splitlines():
        if re.search(r"float(32|64)", line):
            assert "measured" in line, line


def test_zoo_markdown_follows_an_edited_config(tmp_path):
    text = (ROOT / "configs" / "models.toml").read_text()
    text = text.replace('dtype = "float64"', 'dtype = "float32"').replace(
        'init = "normal"', 'init = "uniform"')
    p = tmp_path / "models.toml"
    p.write_text(text)
    md = zoo_markdown(load_zoo(p))
    assert "| arithmetic (`dtype`) | float32" in md and INIT_RULES["uniform"] in md
    assert md != DOC[DOC.index(DOC_BEGIN):DOC.index(DOC_END) + len(DOC_END)]
