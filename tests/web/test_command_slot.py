"""A new velocity goes out at the link's next free slot, not at the next status poll."""

from __future__ import annotations

import time

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty

from .conftest import running_client, server_settings, wait_for

POLL_HZ = 1.0


def received(board: EmulatorHandle) -> int:
    with board.lock:
        return len(board.emulator.received)


def test_velocity_does_not_wait_for_the_poll_tick() -> None:
    board = serve_pty(Emulator(EmulatorConfig()))  # the real 2 s watchdog: 1 Hz polls feed it
    try:
        _check_slot(board)
    finally:
        board.close()


def _check_slot(board: EmulatorHandle) -> None:
    with running_client(server_settings(board, poll_hz=POLL_HZ)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        # Just after a poll: the next one is a whole period (1 s) away.
        count = received(board)
        wait_for(lambda: received(board) > count, timeout=3.0, what="a poll")
        start = time.monotonic()
        response = client.post("/api/velocity", json={"linear": 0.2, "angular": 0.0})
        took = time.monotonic() - start
        assert response.status_code == 200  # answered by the board: the frame went out
        print(f"velocity answered {took * 1000:.1f} ms after the request")
        # Bound: half the poll period, so waiting for the tick (≈ 1 s) cannot pass.
        assert took < 0.5 / POLL_HZ
