"""Reliability-test fixtures: the server fixtures of tests/web plus fault hooks on the emulator."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty, serve_tcp
from tests.web.conftest import no_leaked_threads

__all__ = ["no_leaked_threads"]

WATCHDOG_MS = 5000
"""Long enough that a second of unplugging does not trip the firmware watchdog."""


@pytest.fixture(params=["pty", "tcp"])
def any_board(request: pytest.FixtureRequest) -> Iterator[EmulatorHandle]:
    """The emulated board behind a real pty, then behind a real TCP socket."""
    emulator = Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS))
    handle = serve_pty(emulator) if request.param == "pty" else serve_tcp(emulator=emulator)
    yield handle
    handle.close()


@pytest.fixture
def pty_board() -> Iterator[EmulatorHandle]:
    """The emulated board behind a real pty."""
    handle = serve_pty(Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS)))
    yield handle
    handle.close()
