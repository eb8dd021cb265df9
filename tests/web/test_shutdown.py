"""Stopping the server commands zero before the port closes (the lifespan's reverse order)."""

from __future__ import annotations

from emulator.transport import EmulatorHandle
from protocol import RunSetVelocity

from .conftest import running_client, server_settings, wait_for


def test_shutdown_while_driving_commands_zero(board: EmulatorHandle) -> None:
    # A long command timeout, so only the shutdown can be what stops the robot here.
    with running_client(server_settings(board, command_timeout=5.0)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        assert client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0}).status_code \
            == 200
        wait_for(lambda: board.emulator.setpoints[0] > 0.2, what="the robot driving")
    with board.lock:
        last = [f.message for f in board.emulator.received
                if isinstance(f.message, RunSetVelocity)][-1]
        assert board.emulator.setpoints == (0.0, 0.0)
    assert (last.linear, last.angular) == (0.0, 0.0)
