"""Firmware misalignment (protocol.md): one byte lost or added on the way to the board."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from protocol import MessageType
from tests.reliability.conftest import WATCHDOG_MS
from tests.reliability.faults import add_stray_byte, lose_one_byte
from tests.reliability.scenarios import logged, misalignment, to_run, truth_mode
from tests.web.conftest import controller_of, running_client, sent, server_settings, wait_for

INJECTIONS: dict[str, tuple[Callable[[EmulatorHandle], Any], int]] = {
    "lost_byte": (lose_one_byte, 1),  # the board holds 40 bytes: one filler completes it
    # The board one byte ahead on an unpaced line (no overrun): two single-filler steps, then
    # filler after filler, 40 in all.
    "stray_byte": (add_stray_byte, 40),
}


@pytest.mark.parametrize("how", sorted(INJECTIONS))
def test_one_byte_off_is_detected_realigned_and_the_link_carries_on(
    pty_board: EmulatorHandle, how: str
) -> None:
    board = pty_board
    inject, fillers = INJECTIONS[how]
    with running_client(server_settings(board)) as client:
        to_run(client)
        recovery = misalignment(client, board, inject)
        print(f"\n{how}: recovered in {recovery.seconds * 1000:.0f} ms "
              f"with {recovery.fillers} fillers")
        state = client.get("/api/state").json()
        # It carries on: a command after the recovery is the board's.
        answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        assert answer.status_code == 200, answer.text
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="the command to arrive")
    assert recovery.realigns == 1
    assert recovery.fillers == fillers and recovery.fillers <= 40
    assert state["link"]["realigns"] == 1 and state["link"]["board_crc_errors"] >= 1
    assert state["mode"] == "run" == truth_mode(board)
    with board.lock:
        assert board.emulator.pending_bytes == 0
    # Nothing but zeros and the ramp towards our one command ever reached the board.
    velocities = sent(board, MessageType.Run_SetVelocity)
    assert all(v.angular == 0.0 and 0.0 <= v.linear <= 0.1 for v in velocities)


def test_two_or_more_bytes_off_heal_by_themselves_and_the_overrun_is_no_answer() -> None:
    """Off by 5: the next frame draws Error_UART_Crc, then a type-0 Overrun (firmware.md item
    2); the board is aligned again, so no filler is sent and no answer is the type-0 frame.
    The line is paced at 115200 baud: the overrun needs an answer that takes time to send."""
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS)), baud=115200)
    with board, running_client(server_settings(board)) as client:
        to_run(client)
        controller, log = logged(client)
        stats = controller.link.stats
        with board.lock:
            board.emulator.feed(b"\x00" * 5)
        # Usually the next frame draws Error_UART_Crc, then the Overrun; when the bytes land
        # while the board is answering, the Overrun alone re-arms it (the window starts empty).
        wait_for(lambda: stats.self_realigns >= 1 or stats.uart_errors >= 1, timeout=20.0,
                 what="the board healing itself")
        answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="the command to arrive")
        state = client.get("/api/state").json()
    assert answer.status_code == 200, answer.text
    assert state["link"]["realigns"] == 0 and state["link"]["fillers"] == 0
    assert state["link"]["uart_errors"] >= 1
    assert all(a.type is MessageType.Response for _, _, a in log.answers)
    assert state["mode"] == "run" == truth_mode(board)
    with board.lock:
        assert board.emulator.pending_bytes == 0


def test_one_byte_ahead_on_a_paced_line_realigns_and_stays_aligned() -> None:
    """At 115200 baud a byte sent while the board answers is held over and a second one
    overruns (docs/firmware.md, the UART): one filler puts the window two bytes off, the next
    frame heals it, one realignment is enough and no CRC error follows it."""
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS)), baud=115200)
    with board, running_client(server_settings(board)) as client:
        to_run(client)
        recovery = misalignment(client, board, add_stray_byte)
        stats = controller_of(client).link.stats
        errors = stats.board_crc_errors
        answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="the command to arrive")
        time.sleep(0.5)  # some 20 polls
        state = client.get("/api/state").json()
    assert answer.status_code == 200, answer.text
    assert recovery.realigns == 1 and recovery.fillers == 1
    assert state["link"]["board_crc_errors"] == errors  # aligned, and it stayed so
    assert state["mode"] == "run" == truth_mode(board)
