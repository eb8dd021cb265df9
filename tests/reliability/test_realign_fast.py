"""Realignment on the real firmware's line timing (115200 baud, answers sent blocking).

A byte arriving while the board answers is held and a second one overruns (docs/firmware.md,
the UART), so a window off by one needs one filler and one frame, and a window off by two or
more heals on the next frame. These tests count what went over the line, never how long it
took (the figures are in bench/realign.py).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from protocol import MessageType
from tests.reliability.conftest import WATCHDOG_MS
from tests.reliability.scenarios import to_run, truth_mode
from tests.web.conftest import controller_of, running_client, server_settings, wait_for


@pytest.fixture
def paced_board() -> Iterator[EmulatorHandle]:
    """The emulated board behind a pty paced at the real board's 115200 baud."""
    handle = serve_pty(Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS)), baud=115200)
    yield handle
    handle.close()


def windows(board: EmulatorHandle) -> int:
    """How many 41-byte windows the board has taken in so far."""
    with board.lock:
        return len(board.emulator.received)


def windows_after(board: EmulatorHandle, start: int) -> list[MessageType | None]:
    """The type of each window taken in since the start-th (None: CRC failed)."""
    with board.lock:
        frames = list(board.emulator.received)[start:]
    return [None if f.message is None else f.message.type for f in frames]


def stray(board: EmulatorHandle, count: int) -> int:
    """count stray bytes reach the board's UART now; the window count before them."""
    with board.lock:
        before = len(board.emulator.received)
        board.emulator.feed(b"\x00" * count)
    return before


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5])
def test_stray_bytes_heal_with_at_most_one_filler_and_three_bad_windows(
    paced_board: EmulatorHandle, count: int
) -> None:
    board = paced_board
    with running_client(server_settings(board)) as client:
        to_run(client)
        stats = controller_of(client).link.stats
        fillers, realigns = stats.fillers, stats.realigns
        start = stray(board, count)
        # Healed: the board decodes frames again.
        wait_for(lambda: any(t is not None for t in windows_after(board, start)),
                 what="a good window after the stray bytes")
        seen = windows_after(board, start)
        bad = seen.index(next(t for t in seen if t is not None))
        answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="the command to arrive")
        sent_fillers, sent_realigns = stats.fillers - fillers, stats.realigns - realigns
    assert answer.status_code == 200, answer.text
    # Off by one: a CRC error, one filler, the healing frame. Off by more: one frame heals.
    assert sent_fillers == (1 if count == 1 else 0)
    assert sent_realigns == (1 if count == 1 else 0)
    assert bad <= (2 if count == 1 else 1)
    assert truth_mode(board) == "run"
    with board.lock:
        assert board.emulator.pending_bytes == 0


@pytest.mark.parametrize("when", ["with_the_stray_byte", "after_the_first_crc_error"])
def test_an_estop_during_realignment_reaches_the_board_within_a_few_windows(
    paced_board: EmulatorHandle, when: str
) -> None:
    """Driving at 0.3 m/s, one byte ahead: the e-stop's zero and Emergency_Begin are the
    frames that realign the window (a poll is not sent again ahead of them)."""
    board = paced_board
    with running_client(server_settings(board)) as client:
        to_run(client)
        driving = client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0})
        assert driving.status_code == 200, driving.text
        wait_for(lambda: board.emulator.setpoints[0] > 0.25, what="the robot driving")
        stats = controller_of(client).link.stats
        fillers, errors = stats.fillers, stats.board_crc_errors
        start = stray(board, 1)
        if when == "after_the_first_crc_error":
            wait_for(lambda: stats.board_crc_errors > errors, timeout=5.0,
                     what="the first Error_UART_Crc answer")
        asked = windows(board)
        stop = client.post("/api/emergency", json={"active": True})
        wait_for(lambda: MessageType.Emergency_Begin in windows_after(board, start),
                 what="Emergency_Begin on the board")
        after = windows_after(board, asked)
        sent_fillers = stats.fillers - fillers
    assert stop.status_code == 200, stop.text
    assert truth_mode(board) == "emergency"
    # From the request on: at most a poll in flight, a CRC error, the healing frame, the
    # zero, then Emergency_Begin; no more than two fillers (not forty).
    assert after.index(MessageType.Emergency_Begin) <= 5
    assert sent_fillers <= 2
    with board.lock:
        frames = list(board.emulator.received)[asked:]
    velocities = [f.message for f in frames
                  if f.message is not None and f.message.type is MessageType.Run_SetVelocity]
    assert velocities and velocities[-1].linear == 0.0  # the zero went out before it
    with board.lock:
        assert board.emulator.setpoints == (0.0, 0.0)
