"""Unsolicited frames (fault pin, type-0 UART error) while an answer is awaited.

The board's lock is held while the frame is raised and at least one poll goes out, so the
unsolicited frame reaches the host ahead of that poll's answer — inside its wait.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from emulator import Emulator, EmulatorConfig
from emulator.transport import serve_pty
from protocol import MessageType, Result
from tests.reliability.conftest import WATCHDOG_MS
from tests.reliability.scenarios import logged, to_run, truth_mode
from tests.web.conftest import running_client, server_settings, wait_for

TRIGGERS: dict[str, tuple[Callable[[Emulator], None], str]] = {
    "fault_pin": (Emulator.trigger_motor_fault, "Error_FaultPinTriggered"),
    "uart_error": (lambda e: e.trigger_uart_error(Result.Error_UART_Noise), "Error_UART_Noise"),
}


def next_event(socket: object) -> dict[str, object]:
    """Skip teleop messages up to the next event."""
    while True:
        message = socket.receive_json()  # type: ignore[attr-defined]
        if message.get("type") == "event":
            return dict(message)


@pytest.mark.parametrize("kind", sorted(TRIGGERS))
def test_unsolicited_frame_is_an_event_not_the_next_answer(kind: str) -> None:
    # A fixed firmware: the stock one never raises its fault pin (firmware.md item 9).
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=WATCHDOG_MS, firmware="fixed")))
    trigger, result = TRIGGERS[kind]
    settings = server_settings(board, transaction_timeout=1.0)  # the lock must not time out
    with board, running_client(settings) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        controller, log = logged(client)
        assert client.post("/api/velocity", json={"linear": 0.2, "angular": 0}).status_code == 200
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
        tx = controller.link.stats.tx_frames
        with board.lock:
            trigger(board.emulator)
            wait_for(lambda: controller.link.stats.tx_frames > tx, what="a poll in flight")
            time.sleep(0.05)
        wait_for(lambda: controller.link.events, what="the event")  # then the socket has it
        event = next_event(teleop)
        state = client.get("/api/state").json()
        wait_for(lambda: board.emulator.setpoints == (0.0, 0.0), what="zero after the event")
        # A request with a result-only answer (Run → Config needs a reset on this firmware).
        stop = client.post("/api/emergency", json={"active": True})
    assert (event["kind"], event["result"]) == (kind, result)
    assert state["link"]["events"][-1]["kind"] == kind
    counter = "faults" if kind == "fault_pin" else "uart_errors"
    assert state["link"][counter] == 1
    # No answer the link took was the unsolicited frame, and the next request got its own.
    assert all(a.type is MessageType.Response for _, _, a in log.answers)
    assert all(a.result != Result[result] for _, _, a in log.answers)
    assert stop.status_code == 200 and stop.json()["result"] == "Ok"
    assert truth_mode(board) == "emergency"
    # The held command was dropped when the board stopped its motors: nothing resumed.
    assert controller.arbiter.active_source(time.monotonic()) is None
