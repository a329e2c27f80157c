"""The one markdown table writer (results tables, benchmark rows)."""

from __future__ import annotations

from typing import Any, Sequence

__all__ = ["markdown_table"]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub markdown table: ``header`` cells, then one line per row (cells through ``str``), no
    trailing newline. A row may have fewer cells than the header (the rest stay empty)."""
    lines = ["| " + " | ".join(str(c) for c in header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        if len(row) > len(header):
            raise ValueError(f"markdown_table: a row has {len(row)} cells, the header {len(header)}: {list(row)}")
        lines.append("| " + " | ".join(str(c) for c in row) + " |" + " |" * (len(header) - len(row)))
    return "\n".join(lines)
