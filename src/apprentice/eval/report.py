"""Result tables for people (rich)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from rich.table import Table


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def table(rows: Sequence[Mapping[str, Any]], title: str | None = None) -> Table:
    """A rich table with one column per key of the first row."""
    out = Table(title=title)
    columns = list(rows[0]) if rows else []
    for name in columns:
        out.add_column(
            name, justify="left" if name in ("policy", "env", "key", "metric") else "right"
        )
    for row in rows:
        out.add_row(*(_cell(row.get(name)) for name in columns))
    return out
