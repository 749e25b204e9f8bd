"""How the benchmarks report: one JSON line per result as it is measured, the
results file rewritten after each (a run cut by a time limit keeps what it
measured), and a fixed-width table at the end."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence

# (header, width, cell, fmt): ``cell`` is a key of the row or a function of
# it; a width > 0 right-aligns, < 0 left-aligns; ``fmt`` is the format spec
# (a missing value prints as "-"). Columns are separated by one space.
Column = tuple[str, int, "str | Callable[[dict], object]", str]


def record(results: list[dict], r: dict, out: str | None = None) -> dict:
    """Appends ``r`` to ``results``, prints it, and rewrites ``out`` (JSON)."""
    results.append(r)
    print(json.dumps(r), flush=True)
    if out:
        with open(out, "w") as f:
            json.dump(results, f, indent=1)
    return r


def table(rows: Sequence[dict], columns: Sequence[Column]) -> str:
    """The rows as a fixed-width table under a header line."""

    def cell(value, width, fmt):
        text = format(value, fmt) if value is not None else "-"
        return text.rjust(width) if width > 0 else text.ljust(-width)

    def line(cells):
        return " ".join(cells).rstrip()

    head = line(cell(h, w, "") for h, w, _, _ in columns)
    body = [line(cell(c(r) if callable(c) else r.get(c), w, fmt) for _, w, c, fmt in columns)
            for r in rows]
    return "\n".join([head, *body])
