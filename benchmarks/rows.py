"""Printing a benchmark's rows: JSON lines, or a fixed-width table."""

from __future__ import annotations

import json


def emit(rows: list[dict], as_json: bool, columns: list[tuple]) -> None:
    """``rows`` as one JSON object a line, or as a table of ``columns``: (header, width,
    function of a row giving the cell's text)."""
    if as_json:
        for row in rows:
            print(json.dumps(row))
        return
    print(" ".join(f"{head:>{width}}" for head, width, _ in columns))
    for row in rows:
        print(" ".join(f"{cell(row):>{width}}" for _, width, cell in columns))
