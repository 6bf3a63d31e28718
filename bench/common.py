"""Shared helpers for the benchmarks: timing and table printing (not part of the library)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any


def best_time(function: Callable[[], Any], repeats: int = 5, number: int = 1) -> float:
    """Best wall time of ``number`` calls, over ``repeats`` tries, per call (seconds)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            function()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def timed(function: Callable[[], Any]) -> tuple[Any, float]:
    """Call once; return (result, seconds)."""
    start = time.perf_counter()
    result = function()
    return result, time.perf_counter() - start


def print_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Print a plain-text table with right-aligned columns."""
    cells = [[_format(value) for value in row] for row in rows]
    widths = [max(len(str(h)), *(len(row[i]) for row in cells)) for i, h in enumerate(headers)]
    print("  ".join(str(h).rjust(w) for h, w in zip(headers, widths, strict=True)))
    for row in cells:
        print("  ".join(value.rjust(w) for value, w in zip(row, widths, strict=True)))


def _format(value: Any) -> str:
    if isinstance(value, float):
        if value == 0 or 1e-3 <= abs(value) < 1e5:
            return f"{value:.4g}"
        return f"{value:.3e}"
    return str(value)
