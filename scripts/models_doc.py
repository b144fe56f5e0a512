"""Write (``--write``) or check docs/learned.md's block generated from configs/models.toml.

    python scripts/models_doc.py          # exit 1 and a diff when the block is stale
    python scripts/models_doc.py --write  # rewrite the block in place

tests/learned/test_learned_doc.py runs the check, so the doc cannot drift from the config.
"""

from __future__ import annotations

import difflib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "learned.md"
CONFIG = ROOT / "configs" / "models.toml"


def generated() -> str:
    from wmbench.learned.zoo import load_zoo, zoo_markdown

    return zoo_markdown(load_zoo(CONFIG), "configs/models.toml")


def current(text: str) -> str | None:
    from wmbench.learned.zoo import DOC_BEGIN, DOC_END

    if DOC_BEGIN not in text or DOC_END not in text:
        return None
    return text[text.index(DOC_BEGIN):text.index(DOC_END) + len(DOC_END)]


def main(argv: list[str]) -> int:
    text = DOC.read_text()
    block, want = current(text), generated()
    if block is None:
        print(f"{DOC}: no generated block (markers missing)", file=sys.stderr)
        return 2
    if "--write" in argv:
        DOC.write_text(text.replace(block, want))
        return 0
    if block != want:
        sys.stdout.writelines(difflib.unified_diff(block.splitlines(True),
                                                   want.splitlines(True), "docs/learned.md",
                                                   "generated"))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
