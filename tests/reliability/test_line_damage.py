"""Lost and flipped bytes, each direction, through the real emulator: nothing damaged gets in."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from emulator.transport import EmulatorHandle
from protocol import MessageType
from tests.reliability.faults import ProducedFrames
from tests.reliability.scenarios import damage_window, logged, to_run
from tests.web.conftest import received_types, running_client, sent, server_settings, wait_for

RATE = {"drop": 0.003, "corrupt": 0.004}
"""Per byte: about one frame in eight damaged."""
EXPECTED_COUNTER = {
    ("to_host", "drop"): ("timeouts",),  # a short answer never completes: the wait times out
    ("to_host", "corrupt"): ("crc_errors", "timeouts"),  # the damaged answer is dropped
    ("to_board", "drop"): ("timeouts", "realigns"),
    ("to_board", "corrupt"): ("board_crc_errors",),
}


def rate_setter(board: EmulatorHandle, direction: str, kind: str) -> Callable[[float], None]:
    """Set the drop or corrupt rate of one direction of the line only."""
    faults = getattr(board, direction)

    def set_rate(rate: float) -> None:
        setattr(faults, f"{kind}_rate", rate)

    return set_rate


@pytest.mark.parametrize("direction", ["to_host", "to_board"])
@pytest.mark.parametrize("kind", ["drop", "corrupt"])
def test_damaged_bytes_are_counted_and_never_accepted(
    pty_board: EmulatorHandle, direction: str, kind: str
) -> None:
    board = pty_board
    produced = ProducedFrames(board)
    counters = EXPECTED_COUNTER[(direction, kind)]
    faults = getattr(board, direction)
    with running_client(server_settings(board)) as client:
        to_run(client)
        controller, _ = logged(client)
        stats = controller.link.stats

        def enough() -> bool:
            hits = faults.dropped + faults.corrupted
            return hits >= 6 and all(getattr(stats, c) > 0 for c in counters)

        run = damage_window(client, board, produced, rate_setter(board, direction, kind),
                            RATE[kind], enough)
    assert run.injected >= 6
    assert run.accepted_not_produced == 0  # every answer taken is byte-for-byte the board's
    assert run.poses_not_produced == 0  # every odometry published is one the board sent
    for counter in counters:
        assert run.stats[counter] > 0, (counter, run.stats)
    assert run.stats["connected"] is True and run.stats["stalled"] is False
    # The board never saw a velocity we did not send: damage cannot forge a valid frame.
    velocities = sent(board, MessageType.Run_SetVelocity)
    assert velocities and all((v.linear, v.angular) == (0.0, 0.0) for v in velocities)
    assert set(received_types(board)) <= {
        MessageType.Run_SetVelocity, MessageType.Run_GetStatus, MessageType.ModeChange_Run,
        MessageType.Config_Robot, MessageType.Config_PID, MessageType.Config_LED,
        MessageType.ModeChange_Config}
    with board.lock:
        assert board.emulator.pending_bytes == 0  # the board's window is aligned again


def test_both_directions_at_once_keep_the_link_in_run(pty_board: EmulatorHandle) -> None:
    board = pty_board
    produced = ProducedFrames(board)
    with running_client(server_settings(board)) as client:
        to_run(client)
        stats = client.app.state.controller.link.stats  # type: ignore[attr-defined]

        def set_rates(rate: float) -> None:
            board.set_faults(drop_rate=rate, corrupt_rate=rate)

        run = damage_window(client, board, produced, set_rates, 0.002,
                            lambda: stats.crc_errors + stats.timeouts >= 8)
        wait_for(lambda: client.get("/api/odometry").status_code == 200, what="odometry")
    assert run.accepted_not_produced == 0 and run.poses_not_produced == 0
    assert run.exchanged > run.stats["timeouts"]
