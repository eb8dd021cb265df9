"""Shared timing helpers and the result row every benchmark returns."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Row:
    """One measured figure: what, its value, the unit, and how to read it."""

    name: str
    value: float
    unit: str
    note: str = ""


def per_call(fn: Callable[[], object], *, number: int, repeat: int = 5) -> float:
    """Best-of-repeat seconds per call of fn (the minimum is the least noisy estimate)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) of values, by linear interpolation."""
    if not values:
        return float("nan")
    if len(values) == 1:
        return values[0]
    return statistics.quantiles(values, n=100, method="inclusive")[min(98, max(0, int(q) - 1))]
