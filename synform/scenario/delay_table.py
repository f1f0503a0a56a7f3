"""Measured delays from a CSV file, for the ``empirical`` delay distribution."""

from __future__ import annotations

import csv
import math
from pathlib import Path

MAX_TABLE_SAMPLES = 1_000_000  # rows of an empirical delay table


def read_delay_table(path: Path) -> tuple[float, ...]:
    """Delays in seconds from a CSV file: a ``delay_s`` column under a header, or a
    single unlabelled column. Blank lines and lines starting with ``#`` are skipped."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"file: {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"file: {path}: cannot read ({type(exc).__name__})") from None
    rows = [
        (n, row)
        for n, row in enumerate(csv.reader(text.splitlines()), start=1)
        if row and row[0].strip() and not row[0].lstrip().startswith("#")
    ]
    column = 0
    if rows and not _is_number(rows[0][1][0]):
        header = [cell.strip() for cell in rows[0][1]]
        if "delay_s" not in header:
            raise ValueError(f"file: {path}: line {rows[0][0]}: no delay_s column in the header")
        column, rows = header.index("delay_s"), rows[1:]
    if len(rows) > MAX_TABLE_SAMPLES:
        raise ValueError(f"file: {path}: more than {MAX_TABLE_SAMPLES} delays")
    out = []
    for n, row in rows:
        cell = row[column].strip() if column < len(row) else ""
        value = float(cell) if _is_number(cell) else math.nan
        if not (math.isfinite(value) and 0.0 <= value <= 1e6):
            raise ValueError(f"file: {path}: line {n}: {cell!r} is not a delay in seconds")
        out.append(value)
    if not out:
        raise ValueError(f"file: {path}: no delays")
    return tuple(out)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
