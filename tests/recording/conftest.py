"""Recording tests: every recorder and replay thread a test starts has ended with it."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from tests.waiting import wait_for

OWNED = frozenset({"p3dx-recorder", "p3dx-replay", "p3dx-link", "p3dx-emulator"})


@pytest.fixture(autouse=True)
def no_leaked_threads() -> Iterator[None]:
    """Recorder, replay, link and emulator threads started by the test are gone after it."""
    before = set(threading.enumerate())

    def leaked() -> list[str]:
        return [t.name for t in threading.enumerate()
                if t not in before and t.name in OWNED and t.is_alive()]

    yield
    wait_for(lambda: not leaked(), timeout=10, what=f"threads to end: {leaked()}")
