"""Every benchmark runs in its quick mode, so none of them can rot (no timing is asserted)."""

import importlib
import math

import pytest

from bench.__main__ import BENCHMARKS


@pytest.mark.parametrize("name", BENCHMARKS)
def test_benchmark_quick_mode_produces_finite_figures(name: str) -> None:
    module = importlib.import_module(f"bench.{name}")
    rows = module.run(quick=True)
    assert rows, f"{name} measured nothing"
    for row in rows:
        assert row.name and row.unit
        assert math.isfinite(row.value), f"{name}: {row.name} is {row.value}"
