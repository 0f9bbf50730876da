"""The worked examples of docs/interfaces.md, read from the page so that its text is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "interfaces.md"


def example_blocks(section: str) -> dict[str, str]:
    """Return the ```python and ```yaml blocks of ``section`` (a heading line of the page), by language.

    The section runs to the next ``## `` heading and must hold exactly one block of each language.
    """
    text = PAGE.read_text(encoding="utf-8")
    assert section in text, f"{PAGE} has no section {section!r}"
    body = text.split(section, 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```(\w+)\n(.*?)^```$", body, flags=re.S | re.M)
    languages = [lang for lang, _ in blocks]
    assert sorted(languages) == ["python", "yaml"], languages
    return dict(blocks)
