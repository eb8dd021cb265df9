"""The one polling helper the tests share: wait for a condition, fail the test if it never holds."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest


def wait_for(predicate: Callable[[], Any], timeout: float = 5.0, what: str = "condition",
             *, interval: float = 0.01) -> Any:
    """Poll predicate until it is truthy and return that value; fail after timeout.

    A correctness bound, not a timing check: timeouts are generous."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what} (last: {value!r})")
        time.sleep(interval)
