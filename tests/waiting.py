"""What the tests share: the one polling helper (wait for a condition, fail the test if it never
holds) and a bus listener keeping every odometry message."""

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


class OdometryCollector:
    """A test-side bus listener: every odometry message the server published for a status
    answer, in order (not the held pose the keeper sends while none comes)."""

    def __init__(self) -> None:
        from p3dx_web.core import events

        self.accepts: tuple[type[events.Event], ...] = (events.Odometry,)
        self.messages: list[dict[str, Any]] = []

    def on_event(self, event: Any) -> None:
        """Keep the message."""
        if not event.held:
            self.messages.append(event.message)

    def stop(self) -> None:
        """Nothing to release."""
