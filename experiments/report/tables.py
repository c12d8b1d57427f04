"""The Markdown's small pieces every section of the report uses: a number (:func:`_fmt`), a
mean with its 95 % CI half-width over seeds (:func:`_cell`) and a table (:func:`_md_table`)."""

from __future__ import annotations

import math

from avsignal.measures.metrics import ci95


def _fmt(x: float, digits: int) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    if abs(x) >= 1e5 or (0 < abs(x) < 1e-3):
        return f"{x:.3g}"
    return f"{x:.{digits}f}"


def _cell(values, digits: int) -> str:
    m, h = ci95(values)
    if not math.isfinite(m):
        return "-"
    return _fmt(m, digits) + ("" if not math.isfinite(h) else f" ± {_fmt(h, digits)}")


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
