"""Checks of generated Markdown, for the report tests (a plain helper, not a fixture)."""

from __future__ import annotations


def check_markdown(text: str) -> list[list[str]]:
    """Assert that ``text`` has no template syntax left and that every table is well formed (a header,
    a rule of ``-``/``:`` second, every row with the header's number of cells); returns the tables."""
    assert "{{" not in text and "{%" not in text and "}}" not in text, "template syntax left in the text"
    tables, block = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            block.append(line)
            continue
        if block:
            cells = len(block[0].strip("|").split(" | "))
            assert len(block) >= 2 and set(block[1].replace("|", "")) <= set("-:"), block[:2]
            assert len(block[1].strip("|").split("|")) == cells, block[:2]
            for row in block[2:]:
                assert row.endswith("|") and row.count("|") - row.count("\\|") >= cells + 1, (block[0], row)
            tables.append(block)
        block = []
    return tables
